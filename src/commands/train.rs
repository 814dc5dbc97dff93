//! `mmcgan train`: PV-DM on the grammar corpus, E on the training split, x_real, then
//! D (and G) trials; writes a model directory with its manifest.

use anyhow::{Context, bail};

use mmcgan::dataset::format::Dataset;
use mmcgan::model::extractor::ExtractorTarget;
use mmcgan::model::predictor::{DatasetRef, MANIFEST};
use mmcgan::train::gan::{Trainer, TrainingRecord};
use mmcgan::train::models::{self, DPlan, DRequest};
use mmcgan::train::pipeline::Splitting;

use mmcgan::eval::calibration::argmax;
use mmcgan::model::calibration::Calibration;
use mmcgan::model::discriminator::{GanOptions, Method};
use mmcgan::model::predictor::{AlternativeD, PairedComparison, PairedDifference, sha256_file};
use mmcgan::train::gan::FeatureSet;
use mmcgan::train::reference::gan::Discriminator;

use super::front::{
    FrontRequest, RELIABILITY_PNG, Variant, bar, calibrate_into, code_version, front,
};
use crate::cli::{TrainArgs, TrainerArg};

pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    let request = DRequest {
        method: a.method.clone(),
        inputs: a.inputs.clone(),
        structure: a.structure,
        trials: a.trials,
        epochs: a.epochs,
        ema_epochs: a.ema_epochs,
        gan: a.gan.options(),
        trainer: match a.trainer {
            TrainerArg::Fast => Trainer::Fast,
            TrainerArg::Candle => Trainer::Candle,
        },
        seed: a.seed,
    };
    let d = DPlan::new(&request)?;
    let (method, inputs) = (d.spec.method, d.spec.inputs);
    // The alternatives get the same inputs, structure, trials and epochs; the game's
    // options are the default's where they have one, and the paper's for a method
    // without the game (the DNN ignores them, and its record then says so).
    let mut alternatives = Vec::new();
    for name in &a.alternative {
        let game = Method::parse(name).is_none_or(Method::adversarial);
        let plan = DPlan::new(&DRequest {
            method: name.clone(),
            gan: if game { request.gan } else { GanOptions::PAPER },
            ..request.clone()
        })?;
        let taken =
            std::iter::once(method).chain(alternatives.iter().map(|p: &DPlan| p.spec.method));
        if taken.clone().any(|m| m == plan.spec.method) {
            bail!(
                "--alternative {name}: every D of a directory has its own method (taken: {})",
                taken.map(Method::name).collect::<Vec<_>>().join(", ")
            );
        }
        alternatives.push(plan);
    }
    let splitting = Splitting::parse(&a.splitting).with_context(|| {
        format!(
            "unknown splitting {:?}: standard or unseen-areas",
            a.splitting
        )
    })?;
    if a.extractor_epochs == 0 {
        bail!("--extractor-epochs must be at least 1");
    }
    let had_model = a.out.join(MANIFEST).exists();
    if had_model && !a.force {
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
            without_rule: a.without_rule_features,
            without_map: a.without_map_features,
        },
    };
    let f = front(request, &ds, a.quiet)?;
    let run_trials = |plan: &DPlan| {
        let b = bar(plan.specs.len() as u64, "D trials", a.quiet);
        let trials = models::best_of(
            &plan.specs,
            &plan.spec.training,
            &f.features,
            plan.trainer,
            &mut |r| {
                b.set_message(format!(
                    "{} D trials: last valid {:.1} % test {:.1} %",
                    plan.spec.method.title(),
                    100.0 * r.valid_acc,
                    100.0 * r.test_acc
                ));
                b.inc(1);
            },
        );
        b.finish_and_clear();
        trials
    };
    let trials = run_trials(&d)?;

    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let calibration = calibrate_into(&a.out, RELIABILITY_PNG, &trials.d, &f.features)?;
    let mut files = models::write_weights(&a.out, &f, &trials.d)?;
    // Stale alternatives of the model this --force run replaces must not stay beside
    // these (only a model directory is cleaned: --out may hold other things).
    if had_model {
        remove_alternative_files(&a.out)?;
    }
    let mut alternative_parts = Vec::new();
    let mut records = Vec::new();
    for plan in &alternatives {
        let t = run_trials(plan)?;
        let c = calibrate_into(
            &a.out,
            &models::alternative_reliability_png(plan.spec.method),
            &t.d,
            &f.features,
        )?;
        let file = models::alternative_file(plan.spec.method);
        let path = a.out.join(&file);
        t.d.save(&path)?;
        files.insert(file.clone(), sha256_file(&path)?);
        let comparison = PairedComparison {
            valid: paired(
                &trials.d,
                calibration,
                &t.d,
                c,
                &f.features,
                &f.features.valid,
            )?,
            test: paired(
                &trials.d,
                calibration,
                &t.d,
                c,
                &f.features,
                &f.features.test,
            )?,
        };
        eprintln!(
            "{} minus {}: valid {:+.2} points (95 % {:+.2} to {:+.2}), test {:+.2} ({:+.2} to {:+.2})",
            method.title(),
            plan.spec.method.title(),
            100.0 * comparison.valid.difference,
            100.0 * comparison.valid.low95,
            100.0 * comparison.valid.high95,
            100.0 * comparison.test.difference,
            100.0 * comparison.test.low95,
            100.0 * comparison.test.high95
        );
        alternative_parts.push(AlternativeD {
            file,
            discriminator: models::discriminator_part(plan.spec, &t),
            calibration: Some(c),
            default_minus_this: Some(comparison),
        });
        records.extend(t.results);
    }
    let m = &ds.manifest;
    let dataset = DatasetRef {
        seed: m.seed,
        preset: m.preset.clone(),
        samples: m.samples,
        samples_sha256: m.samples_sha256.clone(),
        splitting: splitting.name().to_string(),
    };
    let mut manifest = models::manifest(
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
    manifest.alternatives = alternative_parts;
    let r = &trials.chosen;
    let path = a.out.join(MANIFEST);
    std::fs::write(&path, serde_json::to_string_pretty(&manifest)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    let record = TrainingRecord {
        extractor: f.extractor_history,
        trials: trials.results.into_iter().chain(records).collect(),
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

/// The default D against an alternative on the samples `idx`, each by its calibrated
/// answer (what the node would say).
fn paired(
    first: &Discriminator,
    first_c: Calibration,
    second: &Discriminator,
    second_c: Calibration,
    f: &FeatureSet,
    idx: &[usize],
) -> anyhow::Result<PairedDifference> {
    let (l1, l2) = (f.logits(first, idx)?, f.logits(second, idx)?);
    let y = f.labels(idx);
    let right: Vec<(bool, bool)> = l1
        .iter()
        .zip(&l2)
        .zip(&y)
        .map(|((a, b), &y)| {
            (
                argmax(&first_c.probs(a)) == y as usize,
                argmax(&second_c.probs(b)) == y as usize,
            )
        })
        .collect();
    Ok(PairedDifference::of(&right))
}

/// Removes `discriminator-*.safetensors` and `reliability-*.png` from a directory
/// `train --force` writes over.
fn remove_alternative_files(dir: &std::path::Path) -> anyhow::Result<()> {
    for entry in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if models::is_alternative_file(&name) {
            std::fs::remove_file(entry.path())
                .with_context(|| format!("removing {}", entry.path().display()))?;
        }
    }
    Ok(())
}
