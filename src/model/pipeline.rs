//! From a data set to x_real: the grammar corpus for PV-DM, every sample's depth frame
//! preprocessed for E, and x_real = [x_inst, x_c, x_v] once E is frozen.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::extractor::{Extractor, ExtractorConfig, Meta, VisualInput};
use super::gan::FeatureSet;
use crate::dataset::format::{Dataset, SampleRecord, Split};
use crate::dataset::language;
use crate::error::ModelError;
use crate::text::pvdm::Pvdm;

/// Which of the data set's two splittings to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Splitting {
    /// The random split of the paper's tables (1070 / 106 / 106).
    Standard,
    /// Validation and test areas never seen in training.
    UnseenAreas,
}

impl Splitting {
    pub fn name(self) -> &'static str {
        match self {
            Splitting::Standard => "standard",
            Splitting::UnseenAreas => "unseen-areas",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        [Splitting::Standard, Splitting::UnseenAreas]
            .into_iter()
            .find(|x| x.name() == s)
    }

    pub fn of(self, rec: &SampleRecord) -> Split {
        match self {
            Splitting::Standard => rec.split,
            Splitting::UnseenAreas => rec.split_unseen_areas,
        }
    }
}

/// `n` grammar sentences (alternately instructions and contexts), the PV-DM corpus.
/// Its seed is kept apart from the data set's so no data set sentence is chosen for
/// the corpus on purpose; the grammar is small, so many recur anyway (PV-DM is
/// unsupervised and never sees a label).
pub fn corpus(n: usize, seed: u64) -> Vec<String> {
    let mut bytes = Vec::new();
    language::write_corpus(&mut bytes, n, seed).expect("writing to memory cannot fail");
    String::from_utf8(bytes)
        .expect("the grammar writes UTF-8")
        .lines()
        .map(str::to_string)
        .collect()
}

/// The metadata of a sample as E takes it.
pub fn meta_of(rec: &SampleRecord) -> Meta {
    Meta {
        camera_height_m: rec.camera_height_m,
        target_height_m: rec.target_height_m,
        camera_angle_rad: rec.camera_tilt_rad,
    }
}

/// Every sample's depth frame read and preprocessed (in parallel), in record order.
pub fn visual_inputs(
    ds: &Dataset,
    config: &ExtractorConfig,
) -> Result<Vec<VisualInput>, ModelError> {
    ds.samples
        .par_iter()
        .map(|rec| {
            let frame = ds.load_depth(rec)?.to_metres();
            VisualInput::new(config, &frame, meta_of(rec))
                .map_err(|e| ModelError::BadInput(format!("sample {}: {e}", rec.id)))
        })
        .collect()
}

/// Labels as class indices.
pub fn labels(ds: &Dataset) -> Vec<u32> {
    ds.samples.iter().map(|r| r.label.index() as u32).collect()
}

/// Indices of the samples in `split`.
pub fn indices(ds: &Dataset, splitting: Splitting, split: Split) -> Vec<usize> {
    ds.samples
        .iter()
        .enumerate()
        .filter(|(_, r)| splitting.of(r) == split)
        .map(|(i, _)| i)
        .collect()
}

/// x_real of every sample.
pub fn features(
    pvdm: &Pvdm,
    extractor: &Extractor,
    ds: &Dataset,
    visual: &[VisualInput],
    splitting: Splitting,
) -> Result<FeatureSet, ModelError> {
    let block = pvdm.config.dim;
    if extractor.config.feature_dim != block {
        return Err(ModelError::BadInput(format!(
            "x_v has {} dimensions and the sentence vectors {block}; x_real needs equal blocks",
            extractor.config.feature_dim
        )));
    }
    let refs: Vec<&VisualInput> = visual.iter().collect();
    let (xv, _) = extractor.features(&refs)?;
    let text: Vec<(Vec<f32>, Vec<f32>)> = ds
        .samples
        .par_iter()
        .map(|r| {
            (
                pvdm.infer(&r.instruction).vector,
                pvdm.infer(&r.context).vector,
            )
        })
        .collect();
    let mut x = Vec::with_capacity(ds.samples.len() * 3 * block);
    for (i, (xi, xc)) in text.iter().enumerate() {
        x.extend_from_slice(xi);
        x.extend_from_slice(xc);
        x.extend_from_slice(&xv[i * block..(i + 1) * block]);
    }
    Ok(FeatureSet {
        block,
        x,
        y: labels(ds),
        train: indices(ds, splitting, Split::Train),
        valid: indices(ds, splitting, Split::Valid),
        test: indices(ds, splitting, Split::Test),
    })
}
