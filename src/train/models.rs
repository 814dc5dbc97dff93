//! A model directory as `mmcgan train` writes it: D's trials and the one chosen on
//! validation, the weights files beside their checksums, and the manifest that
//! records where every part came from (what `Predictor::load` checks).

use std::collections::BTreeMap;
use std::path::Path;

use super::front::Front;
use super::gan::{FeatureSet, Trainer, TrialResult, TrialSpec};
use super::reference::gan::Discriminator;
use crate::domain::class::{binarised, binary_accuracy};
use crate::error::ModelError;
use crate::model::calibration::Calibration;
use crate::model::discriminator::{GanTraining, Inputs, Method};
use crate::model::predictor::{
    DISCRIMINATOR_FILE, DatasetRef, DiscriminatorPart, EXTRACTOR_FILE, FileEntry, HEADS_FILE,
    MANIFEST_VERSION, ModelManifest, PVDM_FILE, input_constants, sha256_file,
};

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
