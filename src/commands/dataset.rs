//! `mmcgan dataset ...`: synth, stats, sensor-stats, corpus.

use std::io::{BufWriter, Write};

use anyhow::{Context, bail};
use rayon::prelude::*;

use mmcgan::dataset::calibration::{self, FrameStats};
use mmcgan::dataset::format::Dataset;
use mmcgan::dataset::generate::{self, GenOptions, Pairing, Preset};
use mmcgan::dataset::sensor::XtionModel;
use mmcgan::dataset::{language, stats};

use crate::cli::{
    CalibrateArgs, CorpusArgs, DatasetCommand, LanguageStatsArgs, SensorStatsArgs, StatsArgs,
    SynthArgs,
};

pub fn run(cmd: DatasetCommand) -> anyhow::Result<()> {
    match cmd {
        DatasetCommand::Synth(a) => synth(a),
        DatasetCommand::Stats(a) => stats_cmd(a),
        DatasetCommand::SensorStats(a) => sensor_stats(a),
        DatasetCommand::Corpus(a) => corpus(a),
        DatasetCommand::LanguageStats(a) => language_stats(a),
        DatasetCommand::Calibrate(a) => calibrate(a),
    }
}

fn synth(a: SynthArgs) -> anyhow::Result<()> {
    let preset = Preset::parse(&a.preset)?;
    let mut opts = GenOptions::new(preset, a.seed);
    opts.pairing = Pairing::parse(&a.pairing)?;
    opts.sensor = XtionModel::by_name(&a.sensor)
        .with_context(|| format!("unknown sensor {:?} (calibrated or ideal)", a.sensor))?;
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
    let ds = Dataset::open(&report.dir)
        .with_context(|| format!("reading back {}", report.dir.display()))?;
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

/// The reference frames' statistics, or an error naming the directory.
fn real_stats(dir: &std::path::Path) -> anyhow::Result<Vec<(String, FrameStats)>> {
    let real = calibration::load_reference(dir)
        .with_context(|| format!("reading the reference frames in {}", dir.display()))?;
    if real.is_empty() {
        bail!("no reference frames found in {}", dir.display());
    }
    Ok(calibration::reference_stats(&real))
}

fn sensor_stats(a: SensorStatsArgs) -> anyhow::Result<()> {
    let real = real_stats(&a.real)?;
    let synth: Vec<FrameStats> = match &a.synthetic {
        Some(dir) => {
            let ds = Dataset::open(dir).with_context(|| format!("reading {}", dir.display()))?;
            ds.samples
                .par_iter()
                .take(a.samples)
                .map(|r| ds.load_depth(r).map(|img| calibration::frame_stats(&img)))
                .collect::<Result<_, _>>()?
        }
        None => synthetic_stats(a.samples, a.seed, &XtionModel::CALIBRATED)?,
    };
    println!("Real reference frames ({}):", a.real.display());
    println!("{}", calibration::frames_table(&real));
    let real: Vec<FrameStats> = real.into_iter().map(|r| r.1).collect();
    println!("Real against synthetic (median [min, max] over frames):");
    println!("{}", calibration::comparison_table(&real, &synth));
    Ok(())
}

fn calibrate(a: CalibrateArgs) -> anyhow::Result<()> {
    let real: Vec<FrameStats> = real_stats(&a.real)?.into_iter().map(|r| r.1).collect();
    let mut opts = GenOptions::new(Preset::Paper, a.seed);
    opts.samples = a.samples.max(generate::MIN_SAMPLES);
    let plan = generate::plan(&opts)?;
    let render = |m: &XtionModel| -> Vec<FrameStats> {
        let o = GenOptions {
            sensor: *m,
            ..opts.clone()
        };
        plan.samples
            .par_iter()
            .take(a.samples)
            .map(|p| calibration::frame_stats(&generate::render(&plan.catalog, p, &o)))
            .collect()
    };
    let (best, loss, log) =
        calibration::fit_sensor(&real, XtionModel::CALIBRATED, a.rounds, render);
    for step in &log {
        println!(
            "{:<20} {:>10.5}  loss {:.4}",
            step.parameter, step.value, step.loss
        );
    }
    println!("best loss {loss:.4} with:");
    println!(
        "  blob_fraction {}, edge_blob_fraction {}, blob_scale_px {}, edge_band_px {}, \
         edge_speckle {}, axial_a_m {}, axial_b_per_m {}",
        best.blob_fraction,
        best.edge_blob_fraction,
        best.blob_scale_px,
        best.edge_band_px,
        best.edge_speckle,
        best.axial_a_m,
        best.axial_b_per_m
    );
    println!("{}", calibration::comparison_table(&real, &render(&best)));
    Ok(())
}

/// Statistics of freshly rendered frames of the paper preset.
pub fn synthetic_stats(
    n: usize,
    seed: u64,
    sensor: &XtionModel,
) -> anyhow::Result<Vec<FrameStats>> {
    let mut opts = GenOptions::new(Preset::Paper, seed);
    opts.sensor = *sensor;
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

fn language_stats(a: LanguageStatsArgs) -> anyhow::Result<()> {
    let tsv = std::fs::read_to_string(&a.alfred)
        .with_context(|| format!("reading {}", a.alfred.display()))?;
    let real = language::read_alfred_goals(&tsv);
    if real.is_empty() {
        bail!(
            "{}: no pick-and-place goals found (is it alfred_goals.tsv?)",
            a.alfred.display()
        );
    }
    let c = language::coverage(&real);
    println!(
        "Grammar against {} real pick-and-place goals ({}):",
        c.sentences,
        a.alfred.display()
    );
    println!(
        "  leading verb used by the grammar:        {:.1} %",
        100.0 * c.leading_verb
    );
    println!(
        "  target furniture named in our words:     {:.1} % of {} goals whose receptacle is a table, desk, drawer or shelf",
        100.0 * c.furniture_found,
        c.furniture_sentences
    );
    println!(
        "  words also in the grammar's vocabulary:  {:.1} %",
        100.0 * c.word_coverage
    );
    let missing: Vec<String> = c
        .missing_verbs
        .iter()
        .map(|(w, n)| format!("{w} ({n})"))
        .collect();
    println!(
        "  most frequent leading words it lacks:    {}",
        missing.join(", ")
    );
    Ok(())
}
