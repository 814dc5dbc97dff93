//! `mmcgan pvdm ...`: train, infer, check.

use std::time::Instant;

use anyhow::{Context, bail};

use mmcgan::text::pvdm::{Pvdm, PvdmConfig, cosine};

use crate::cli::{PvdmCommand, PvdmInferArgs, PvdmTrainArgs};

pub fn run(cmd: PvdmCommand) -> anyhow::Result<()> {
    match cmd {
        PvdmCommand::Train(a) => train(a, false),
        PvdmCommand::Check(a) => train(a, true),
        PvdmCommand::Infer(a) => infer(a),
    }
}

fn train(a: PvdmTrainArgs, check: bool) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&a.corpus)
        .with_context(|| format!("reading {}", a.corpus.display()))?;
    let mut lines: Vec<String> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(str::to_string)
        .collect();
    if let Some(n) = a.lines {
        lines.truncate(n);
    }
    if lines.is_empty() {
        bail!("{}: no sentences", a.corpus.display());
    }
    let config = PvdmConfig {
        dim: a.dim,
        epochs: a.epochs,
        infer_epochs: a.epochs,
        min_count: a.min_count,
        seed: a.seed,
        ..PvdmConfig::paper()
    };
    let t0 = Instant::now();
    let (model, report) = Pvdm::train(&lines, config)
        .with_context(|| format!("training on {}", a.corpus.display()))?;
    let train_s = t0.elapsed().as_secs_f64();
    eprintln!(
        "trained on {} sentences, {} words in the vocabulary, {} predictions, in {train_s:.1} s",
        report.sentences, report.vocab_size, report.predictions
    );
    if let Some(out) = &a.out {
        model
            .save(out)
            .with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    if check {
        let d = config.dim;
        let probes = a.probes.min(lines.len());
        let (mut top1, mut top10) = (0usize, 0usize);
        let mut infer_s = 0.0;
        for (i, sentence) in lines.iter().enumerate().take(probes) {
            let t = Instant::now();
            let v = model.infer(sentence).vector;
            infer_s += t.elapsed().as_secs_f64();
            let own = cosine(&v, &report.sentence_vectors[i * d..(i + 1) * d]);
            let better = (0..lines.len())
                .filter(|&j| cosine(&v, &report.sentence_vectors[j * d..(j + 1) * d]) > own)
                .count();
            top1 += usize::from(better == 0);
            top10 += usize::from(better < 10);
        }
        println!(
            "{{\"sentences\": {}, \"probes\": {probes}, \"self_top1\": {:.4}, \"self_top10\": {:.4}, \"train_s\": {train_s:.3}, \"infer_ms_per_sentence\": {:.4}}}",
            lines.len(),
            top1 as f64 / probes as f64,
            top10 as f64 / probes as f64,
            1000.0 * infer_s / probes as f64
        );
    }
    Ok(())
}

fn infer(a: PvdmInferArgs) -> anyhow::Result<()> {
    let model = Pvdm::load(&a.model).with_context(|| format!("loading {}", a.model.display()))?;
    let r = model.infer(&a.text);
    let json = serde_json::json!({
        "vector": r.vector,
        "known_tokens": r.known_tokens,
        "unknown": r.unknown,
        "truncated": r.truncated,
        "empty": r.is_empty(),
    });
    println!("{json}");
    Ok(())
}
