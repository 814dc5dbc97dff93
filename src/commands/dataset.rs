//! `mmcgan dataset ...`: synth, stats, sensor-stats, corpus.

use std::io::{BufWriter, Write};

use anyhow::{Context, bail};
use rayon::prelude::*;

use crate::cli::{CorpusArgs, DatasetCommand, SensorStatsArgs, StatsArgs, SynthArgs};
use mmcgan::dataset::calibration::{self, FrameStats};
use mmcgan::dataset::format::Dataset;
use mmcgan::dataset::generate::{self, GenOptions, Preset};
use mmcgan::dataset::{language, stats};

pub fn run(cmd: DatasetCommand) -> anyhow::Result<()> {
    match cmd {
        DatasetCommand::Synth(a) => synth(a),
        DatasetCommand::Stats(a) => stats_cmd(a),
        DatasetCommand::SensorStats(a) => sensor_stats(a),
        DatasetCommand::Corpus(a) => corpus(a),
    }
}

fn synth(a: SynthArgs) -> anyhow::Result<()> {
    let preset = Preset::parse(&a.preset)?;
    let mut opts = GenOptions::new(preset, a.seed);
    if let Some(n) = a.samples {
        opts.samples = n;
    }
    opts.progress = !a.quiet;
    let report = generate::generate(&a.out, &opts, a.force)
        .with_context(|| format!("generating the data set in {}", a.out.display()))?;
    let m = &report.manifest;
    eprintln!(
        "wrote {} samples to {} in {:.1} s ({:.1} samples/s)",
        m.samples,
        a.out.display(),
        report.seconds,
        m.samples as f64 / report.seconds
    );
    let ds = Dataset::open(&a.out).with_context(|| format!("reading back {}", a.out.display()))?;
    println!("{}", stats::report(&ds));
    Ok(())
}

fn stats_cmd(a: StatsArgs) -> anyhow::Result<()> {
    let ds = Dataset::open(&a.dir)
        .with_context(|| format!("reading the data set {}", a.dir.display()))?;
    ds.check_images()
        .with_context(|| format!("checking the images of {}", a.dir.display()))?;
    println!("{}", stats::report(&ds));
    let sheet = a.sheet.unwrap_or_else(|| a.dir.join("contact_sheet.png"));
    let n = stats::contact_sheet(&ds, &sheet, a.sheet_samples)
        .with_context(|| format!("writing the contact sheet {}", sheet.display()))?;
    println!("contact sheet with {n} samples: {}", sheet.display());
    Ok(())
}

fn sensor_stats(a: SensorStatsArgs) -> anyhow::Result<()> {
    let real = calibration::load_reference(&a.real)
        .with_context(|| format!("reading the reference frames in {}", a.real.display()))?;
    if real.is_empty() {
        bail!("no reference frames found in {}", a.real.display());
    }
    let real_stats: Vec<(String, FrameStats)> = real
        .par_iter()
        .map(|f| (f.name.clone(), calibration::frame_stats(&f.image)))
        .collect();
    let synth: Vec<FrameStats> = match &a.synthetic {
        Some(dir) => {
            let ds = Dataset::open(dir).with_context(|| format!("reading {}", dir.display()))?;
            ds.samples
                .par_iter()
                .take(a.samples)
                .map(|r| ds.load_depth(r).map(|img| calibration::frame_stats(&img)))
                .collect::<Result<_, _>>()?
        }
        None => synthetic_stats(a.samples, a.seed)?,
    };
    println!("Real reference frames ({}):", a.real.display());
    println!("{}", calibration::frames_table(&real_stats));
    let raw: Vec<FrameStats> = real
        .iter()
        .zip(&real_stats)
        .map(|(f, s)| {
            let mut s = s.1;
            if !f.raw_values {
                s.quant_mm_per_m2 = f64::NAN; // resampled values say nothing of quantization
            }
            s
        })
        .collect();
    println!("Real against synthetic (median [min, max] over frames):");
    println!("{}", calibration::comparison_table(&raw, &synth));
    Ok(())
}

/// Statistics of freshly rendered frames of the paper preset.
pub fn synthetic_stats(n: usize, seed: u64) -> anyhow::Result<Vec<FrameStats>> {
    let mut opts = GenOptions::new(Preset::Paper, seed);
    opts.samples = n.max(generate::MIN_SAMPLES);
    let plan = generate::plan(&opts)?;
    Ok(plan
        .samples
        .par_iter()
        .take(n)
        .map(|p| calibration::frame_stats(&generate::render(&plan.catalog, p, &opts)))
        .collect())
}

fn corpus(a: CorpusArgs) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut w = BufWriter::new(file);
    language::write_corpus(&mut w, a.sentences, a.seed)
        .and_then(|_| w.flush())
        .with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!("wrote {} sentences to {}", a.sentences, a.out.display());
    Ok(())
}
