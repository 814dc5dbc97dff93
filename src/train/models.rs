//! A model directory as `mmcgan train` writes it: D's trials and the one chosen on
//! validation, the weights files beside their checksums, and the manifest that
//! records where every part came from (what `Predictor::load` checks).

use std::collections::BTreeMap;
use std::path::Path;

use super::front::{Front, trial_seed};
use super::gan::{FeatureSet, Trainer, TrialResult, TrialSpec};
use super::reference::gan::Discriminator;
use crate::domain::class::{binarised, binary_accuracy};
use crate::error::ModelError;
use crate::model::calibration::Calibration;
use crate::model::discriminator::{GanTraining, Improved, Inputs, Method, structure_hidden};
use crate::model::predictor::{
    AdversarialPart, DISCRIMINATOR_FILE, DatasetRef, DiscriminatorPart, EXTRACTOR_FILE, FileEntry,
    HEADS_FILE, MANIFEST_VERSION, ModelManifest, PVDM_FILE, input_constants, sha256_file,
};

/// D's part of a `train` run, as given.
#[derive(Debug, Clone)]
pub struct DRequest {
    pub method: String,
    pub inputs: String,
    pub structure: usize,
    pub trials: usize,
    pub epochs: usize,
    pub ema_epochs: Option<f64>,
    /// GAN's and CGAN's semi-supervised techniques; WGAN's clip.
    pub improved: Improved,
    pub wgan_clip: f64,
    pub wgan_clip_fan_in: bool,
    /// Weight of J_C in J_D.
    pub lambda: f64,
    pub trainer: Trainer,
    pub seed: u64,
}

/// D's part of a `train` run that holds together: what D is, how it trains, and its
/// trials' seeds.
#[derive(Debug, Clone)]
pub struct DPlan {
    pub spec: DiscriminatorSpec,
    pub trainer: Trainer,
    pub specs: Vec<TrialSpec>,
}

#[derive(Debug, thiserror::Error)]
pub enum DPlanError {
    #[error("--ema-epochs needs the fast trainer (--trainer fast)")]
    EmaNeedsFast,
    #[error("unknown method {0:?}: baseline, gan, cgan, wgan or wgan-gp")]
    Method(String),
    #[error("unknown inputs {0:?}: I, I+C, V or I+C+V")]
    Inputs(String),
    #[error("no D structure ({0}): 1 to 5 exist")]
    Structure(usize),
    #[error("--trials and --epochs must be at least 1")]
    NoTrials,
    #[error("D's training: {0}")]
    Training(String),
    #[error("--trainer candle cannot train {method}: {what} is only in the fast trainer")]
    CandleCannot { method: String, what: String },
}

impl DPlan {
    pub fn new(req: &DRequest) -> Result<Self, DPlanError> {
        if req.ema_epochs.is_some() && req.trainer == Trainer::Candle {
            return Err(DPlanError::EmaNeedsFast);
        }
        let method =
            Method::parse(&req.method).ok_or_else(|| DPlanError::Method(req.method.clone()))?;
        let inputs =
            Inputs::parse(&req.inputs).ok_or_else(|| DPlanError::Inputs(req.inputs.clone()))?;
        if structure_hidden(req.structure).is_none() {
            return Err(DPlanError::Structure(req.structure));
        }
        if req.trials == 0 || req.epochs == 0 {
            return Err(DPlanError::NoTrials);
        }
        let specs = (0..req.trials)
            .map(|t| TrialSpec {
                method,
                inputs,
                structure: req.structure,
                seed: trial_seed(req.seed, method, inputs, req.structure, t),
            })
            .collect();
        let training = GanTraining {
            epochs: req.epochs,
            ema_epochs: req.ema_epochs,
            improved: req.improved,
            wgan_clip: req.wgan_clip,
            wgan_clip_fan_in: req.wgan_clip_fan_in,
            lambda: req.lambda,
            ..GanTraining::paper()
        };
        training.check().map_err(DPlanError::Training)?;
        if req.trainer == Trainer::Candle
            && let Some(what) = training.candle_refuses(method)
        {
            return Err(DPlanError::CandleCannot {
                method: method.title().into(),
                what,
            });
        }
        Ok(Self {
            spec: DiscriminatorSpec {
                method,
                inputs,
                structure: req.structure,
                training,
            },
            trainer: req.trainer,
            specs,
        })
    }
}

/// D's trials of one configuration, and the one of best validation accuracy (the
/// first of equals).
pub struct Trials {
    pub results: Vec<TrialResult>,
    pub chosen: TrialResult,
    pub d: Discriminator,
}

/// Trains D on `features` once per spec (in order), telling `each` of every record,
/// and keeps the trial of best validation accuracy.
pub fn best_of(
    specs: &[TrialSpec],
    training: &GanTraining,
    features: &FeatureSet,
    trainer: Trainer,
    each: &mut dyn FnMut(&TrialResult),
) -> Result<Trials, ModelError> {
    let mut best: Option<(TrialResult, Discriminator)> = None;
    let mut results = Vec::new();
    for &spec in specs {
        let (r, d) = trainer.train(spec, training, features)?;
        each(&r);
        if best.as_ref().is_none_or(|(b, _)| r.valid_acc > b.valid_acc) {
            best = Some((r.clone(), d));
        }
        results.push(r);
    }
    let (chosen, d) =
        best.ok_or_else(|| ModelError::BadInput("no D trial to choose from".into()))?;
    Ok(Trials { results, chosen, d })
}

/// Writes PV-DM, E, D and (when the front has them) the language heads into `dir`,
/// removing a heads file a model without heads would otherwise leave beside it, and
/// returns each file's checksum.
pub fn write_weights(
    dir: &Path,
    front: &Front,
    d: &Discriminator,
) -> Result<BTreeMap<String, FileEntry>, ModelError> {
    front.pvdm.save(&dir.join(PVDM_FILE))?;
    front.extractor.save(&dir.join(EXTRACTOR_FILE))?;
    d.save(&dir.join(DISCRIMINATOR_FILE))?;
    let heads = dir.join(HEADS_FILE);
    match &front.heads {
        Some((h, _)) => h.save(&heads)?,
        // A --force over a model that had heads must not leave them beside one that
        // has none.
        None if heads.exists() => std::fs::remove_file(&heads).map_err(|error| ModelError::Io {
            path: heads.clone(),
            error,
        })?,
        None => {}
    }
    let names = [PVDM_FILE, EXTRACTOR_FILE, DISCRIMINATOR_FILE]
        .into_iter()
        .chain(front.heads.as_ref().map(|_| HEADS_FILE));
    names
        .map(|name| Ok((name.to_string(), sha256_file(&dir.join(name))?)))
        .collect()
}

/// Where a model directory came from, beyond its parts: the command that wrote it
/// and the code it ran.
pub struct Provenance {
    pub command: String,
    pub code_version: String,
}

/// What D was asked to be, and how it was trained.
#[derive(Debug, Clone, Copy)]
pub struct DiscriminatorSpec {
    pub method: Method,
    pub inputs: Inputs,
    pub structure: usize,
    pub training: GanTraining,
}

/// The manifest of a model directory: its parts' records, D's trials and the chosen
/// one, the calibration, the inputs' constants this build measures with, and the
/// files' checksums.
pub fn manifest(
    front: &Front,
    dataset: DatasetRef,
    spec: DiscriminatorSpec,
    trials: &Trials,
    calibration: Calibration,
    files: BTreeMap<String, FileEntry>,
    provenance: Provenance,
) -> ModelManifest {
    let r = &trials.chosen;
    // An E taken from another directory keeps the record of where it learnt.
    let front_dataset = front.front_dataset.clone().filter(|d| *d != dataset);
    ModelManifest {
        format_version: MANIFEST_VERSION,
        command: provenance.command,
        code_version: provenance.code_version,
        dataset,
        front_dataset,
        pvdm: front.pvdm_part.clone(),
        extractor: front.extractor_part.clone(),
        discriminator: DiscriminatorPart {
            method: spec.method,
            inputs: spec.inputs,
            structure: spec.structure,
            training: spec.training,
            trials: trials
                .results
                .iter()
                .map(|t| (t.seed, t.valid_acc, t.test_acc, t.converged()))
                .collect(),
            chosen_seed: r.seed,
            best_epoch: r.best_epoch,
            valid_acc: r.valid_acc,
            test_acc: r.test_acc,
            test_binarised_acc: binarised(&r.confusion),
            test_binarised_sum_acc: r.binary.as_ref().map(binary_accuracy),
            test_confusion: r.confusion,
            parameters: trials.d.params.count(),
            adversarial: r
                .epochs
                .get(r.best_epoch)
                .filter(|_| spec.method.adversarial())
                .map(|e| AdversarialPart {
                    source_weight: 1.0,
                    lambda: spec.training.lambda,
                    // D steps on [real; fake], n rows each.
                    fake_share: 0.5,
                    source_acc: e.source_acc,
                    fake_spread: e.fake_spread,
                    d_fake: e.d_fake,
                }),
        },
        calibration: Some(calibration),
        language_heads: front.heads.as_ref().map(|h| h.1.clone()),
        map_features: front.map_features,
        rule_features: front.rule_features,
        map_cell_m: Some(crate::measure::CELL_M),
        map_stride_px: Some(crate::measure::GRID_STRIDE_PX),
        input_constants: Some(input_constants()),
        files,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::gan::tests::{quick, toy};

    #[test]
    fn the_trial_of_best_validation_accuracy_is_kept_and_every_record_heard() {
        let data = toy(200, 1);
        let training = GanTraining {
            epochs: 5,
            ..quick()
        };
        let specs: Vec<TrialSpec> = (0..3)
            .map(|t| TrialSpec {
                method: Method::Baseline,
                inputs: Inputs::ICV,
                structure: 1,
                seed: 10 + t,
            })
            .collect();
        let mut heard = Vec::new();
        let t = best_of(&specs, &training, &data, Trainer::Fast, &mut |r| {
            heard.push(r.seed)
        })
        .unwrap();
        assert_eq!(heard, vec![10, 11, 12]);
        assert_eq!(t.results.len(), 3);
        let best = t
            .results
            .iter()
            .map(|r| r.valid_acc)
            .fold(f64::MIN, f64::max);
        // The first of equals.
        let first = t.results.iter().find(|r| r.valid_acc == best).unwrap();
        assert_eq!(t.chosen.seed, first.seed);
        assert_eq!(t.d.config.input_dim, data.layout.width());
        let none = best_of(&[], &training, &data, Trainer::Fast, &mut |_| {});
        assert!(none.is_err());
    }

    #[test]
    fn d_requests_are_checked_and_the_trials_seeded() {
        let req = DRequest {
            method: "cgan".into(),
            inputs: "I+C+V".into(),
            structure: 1,
            trials: 3,
            epochs: 7,
            ema_epochs: None,
            improved: Improved::PAPER,
            wgan_clip: 0.01,
            wgan_clip_fan_in: false,
            lambda: 0.2,
            trainer: Trainer::Fast,
            seed: 4,
        };
        let p = DPlan::new(&req).unwrap();
        assert_eq!(
            (p.spec.method, p.spec.inputs, p.spec.structure),
            (Method::Cgan, Inputs::ICV, 1)
        );
        assert_eq!(p.spec.training.epochs, 7);
        assert_eq!(p.specs.len(), 3);
        assert_eq!(
            p.specs[2].seed,
            trial_seed(4, Method::Cgan, Inputs::ICV, 1, 2)
        );
        let bad = |r: DRequest| DPlan::new(&r).unwrap_err().to_string();
        assert!(
            bad(DRequest {
                method: "dnn".into(),
                ..req.clone()
            })
            .contains("unknown method \"dnn\"")
        );
        assert!(
            bad(DRequest {
                inputs: "X".into(),
                ..req.clone()
            })
            .contains("unknown inputs")
        );
        assert!(
            bad(DRequest {
                structure: 6,
                ..req.clone()
            })
            .contains("no D structure (6)")
        );
        assert!(
            bad(DRequest {
                trials: 0,
                ..req.clone()
            })
            .contains("at least 1")
        );
        let ema = DRequest {
            ema_epochs: Some(3.0),
            trainer: Trainer::Candle,
            ..req
        };
        assert!(bad(ema).contains("--ema-epochs needs the fast trainer"));
    }
}
