//! `mmcgan train`: PV-DM on the grammar corpus, E on the training split, x_real, then
//! D (and G) trials; writes a model directory with its manifest.

use anyhow::{Context, bail};

use mmcgan::dataset::format::Dataset;
use mmcgan::model::extractor::ExtractorTarget;
use mmcgan::model::predictor::{DatasetRef, MANIFEST};
use mmcgan::train::gan::{Trainer, TrainingRecord};
use mmcgan::train::models::{self, DPlan, DRequest};
use mmcgan::train::pipeline::Splitting;

use super::front::{FrontRequest, Variant, bar, calibrate_into, code_version, front};
use crate::cli::{TrainArgs, TrainerArg};

pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    let d = DPlan::new(&DRequest {
        method: a.method.clone(),
        inputs: a.inputs.clone(),
        structure: a.structure,
        trials: a.trials,
        epochs: a.epochs,
        ema_epochs: a.ema_epochs,
        improved: a.gan.improved(),
        wgan_clip: a.gan.wgan_clip,
        lambda: a.gan.lambda,
        wgan_clip_fan_in: a.gan.wgan_clip_fan_in,
        trainer: match a.trainer {
            TrainerArg::Fast => Trainer::Fast,
            TrainerArg::Candle => Trainer::Candle,
        },
        seed: a.seed,
    })?;
    let (method, inputs) = (d.spec.method, d.spec.inputs);
    let splitting = Splitting::parse(&a.splitting).with_context(|| {
        format!(
            "unknown splitting {:?}: standard or unseen-areas",
            a.splitting
        )
    })?;
    if a.extractor_epochs == 0 {
        bail!("--extractor-epochs must be at least 1");
    }
    if a.out.join(MANIFEST).exists() && !a.force {
        bail!(
            "{} already holds a model; pass --force to replace it",
            a.out.display()
        );
    }
    let ds = Dataset::open(&a.data)
        .with_context(|| format!("reading the data set {}", a.data.display()))?;
    ds.check_images()?;
    if ds.manifest.sensor != mmcgan::dataset::sensor::XtionModel::CALIBRATED {
        eprintln!(
            "warning: {} was not synthesised with the calibrated sensor model (`dataset synth --sensor ideal`?): a model trained on it has never seen the real sensor's noise and holes, so do not ship it",
            a.data.display()
        );
    }
    let request = FrontRequest {
        splitting,
        seed: a.seed,
        corpus_sentences: a.corpus_sentences,
        extractor_epochs: a.extractor_epochs,
        reuse: a.reuse.clone(),
        retrain_extractor: a.retrain_extractor,
        variant: Variant {
            real_corpus: a.real_corpus.clone(),
            height_plane: a.height_plane,
            kind_head: a.kind_head,
            space_head: a.space_head,
            plane_features: a.plane_features,
            extractor_target: ExtractorTarget::parse(&a.extractor_target).with_context(|| {
                format!(
                    "unknown --extractor-target {:?}: label or vision",
                    a.extractor_target
                )
            })?,
            infer_epochs: a.pvdm_infer_epochs,
            language_heads: a.language_heads,
            heads_only: a.heads_only,
            map_features: a.map_features,
            rule_features: a.rule_features,
            candle_extractor: a.trainer == TrainerArg::Candle,
            // The shipping command refits the heads on its own (larger) training split.
            models_heads: false,
            paper_inputs: a.paper_inputs,
        },
    };
    let f = front(request, &ds, a.quiet)?;
    let b = bar(a.trials as u64, "D trials", a.quiet);
    let training = d.spec.training;
    let trials = models::best_of(&d.specs, &training, &f.features, d.trainer, &mut |r| {
        b.set_message(format!(
            "D trials: last valid {:.1} % test {:.1} %",
            100.0 * r.valid_acc,
            100.0 * r.test_acc
        ));
        b.inc(1);
    })?;
    b.finish_and_clear();

    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let calibration = calibrate_into(&a.out, &trials.d, &f.features)?;
    let files = models::write_weights(&a.out, &f, &trials.d)?;
    let m = &ds.manifest;
    let dataset = DatasetRef {
        seed: m.seed,
        preset: m.preset.clone(),
        samples: m.samples,
        samples_sha256: m.samples_sha256.clone(),
        splitting: splitting.name().to_string(),
    };
    let manifest = models::manifest(
        &f,
        dataset,
        d.spec,
        &trials,
        calibration,
        files,
        models::Provenance {
            command: std::env::args().collect::<Vec<_>>().join(" "),
            code_version: code_version(),
        },
    );
    let r = &trials.chosen;
    let path = a.out.join(MANIFEST);
    std::fs::write(&path, serde_json::to_string_pretty(&manifest)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    let record = TrainingRecord {
        extractor: f.extractor_history,
        trials: trials.results,
    };
    let path = a.out.join("training.json");
    std::fs::write(&path, serde_json::to_string(&record)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    eprintln!(
        "calibration: {}",
        super::front::calibration_summary(&calibration)
    );
    eprintln!(
        "wrote {}: {} {} ({}) D, valid {:.1} %, test {:.1} % (binarised {:.1} %, by the top class {:.1} %)",
        a.out.display(),
        method.title(),
        inputs.name(),
        a.structure,
        100.0 * r.valid_acc,
        100.0 * r.test_acc,
        100.0
            * manifest
                .discriminator
                .test_binarised_sum_acc
                .unwrap_or(f64::NAN),
        100.0 * manifest.discriminator.test_binarised_acc
    );
    Ok(())
}
