//! From a data set to x_real: the grammar corpus for PV-DM, every sample's depth frame
//! preprocessed for E, and x_real = [x_inst, x_c, x_v] once E is frozen.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dataset::format::{Dataset, SampleRecord, Split};
use crate::dataset::language;
use crate::error::ModelError;
use crate::geometry::Meta;
use crate::measure::{AreaMap, MAP_FEATURES, MeasuredArea, map_features_of, measure};
use crate::model::discriminator::Layout;
use crate::model::extractor::{ExtractorConfig, VisualInput};
use crate::model::heads::LanguageHeads;
use crate::model::rule_features::{RULE_FEATURES, rule_features};
use crate::text::pvdm::Pvdm;
use crate::train::gan::FeatureSet;
use crate::train::reference::extractor::Extractor;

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

/// What the map knows of the area a sample shows, from the data set's manifest (the
/// extent and head room) and the sample's record (the kind and reach depth, constant
/// per area).
pub fn area_map(ds: &Dataset, rec: &SampleRecord) -> Result<AreaMap, ModelError> {
    let area = ds
        .manifest
        .areas
        .iter()
        .find(|x| x.id == rec.area_id)
        .ok_or_else(|| {
            ModelError::BadInput(format!(
                "sample {}: area {} not in the manifest",
                rec.id, rec.area_id
            ))
        })?;
    Ok(AreaMap {
        furniture: rec.furniture,
        size_m: area.size_m,
        clearance_m: area.clearance_m.unwrap_or(f64::INFINITY),
        reach_depth_m: rec.facts.reach_depth_m,
        side_edges_m: side_edges(ds, area),
    })
}

/// The furniture's side edges across the view from the area's centre (the map's
/// [`AreaMap::side_edges_m`]): the generator's catalogue, rebuilt from the manifest's
/// preset and seed (once per data set: it is asked for every sample). None when the
/// catalogue does not hold the area with the manifest's instance, kind and extent (a
/// data set from another generator), so the measurement keeps its aim; said once.
fn side_edges(ds: &Dataset, area: &crate::dataset::format::AreaInfo) -> Option<[f64; 2]> {
    use crate::dataset::catalog::Catalog;
    use std::sync::{Arc, Mutex};
    type Cached = Option<((String, u64), Arc<Option<Catalog>>)>;
    static CATALOGUE: Mutex<Cached> = Mutex::new(None);
    static WARNED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    let key = (ds.manifest.preset.clone(), ds.manifest.seed);
    let cat = {
        let mut c = CATALOGUE
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match c.as_ref() {
            Some((k, cat)) if *k == key => cat.clone(),
            _ => {
                let cat = Arc::new(
                    crate::dataset::generate::Preset::parse(&ds.manifest.preset)
                        .ok()
                        .map(|p| p.catalog(ds.manifest.seed)),
                );
                *c = Some((key, cat.clone()));
                cat
            }
        }
    };
    let found = cat.as_ref().as_ref().and_then(|cat| {
        let a = cat.areas.iter().find(|a| a.id == area.id)?;
        let inst = &cat.instances[a.instance];
        let (d, w) = a.size();
        let same = inst.id == area.instance
            && a.kind == area.furniture
            && (d - area.size_m[0]).abs() <= 1e-5
            && (w - area.size_m[1]).abs() <= 1e-5;
        same.then(|| a.map_entry(inst).side_edges_m)?
    });
    if found.is_none() && !WARNED.swap(true, std::sync::atomic::Ordering::Relaxed) {
        eprintln!(
            "warning: area {} of this data set is not in the generator's catalogue for preset {:?}, seed {}: its free space is measured without the furniture's side edges",
            area.id, ds.manifest.preset, ds.manifest.seed
        );
    }
    found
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

/// PV-DM's vectors of every sample's instruction and context, record order.
#[derive(Debug, Clone)]
pub struct SentenceVectors {
    pub dim: usize,
    /// n x dim.
    pub instruction: Vec<f32>,
    /// n x dim.
    pub context: Vec<f32>,
}

/// Infers both sentences of every sample (in parallel).
pub fn sentence_vectors(pvdm: &Pvdm, ds: &Dataset) -> SentenceVectors {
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
    SentenceVectors {
        dim: pvdm.config.dim,
        instruction: text.iter().flat_map(|t| t.0.iter().copied()).collect(),
        context: text.iter().flat_map(|t| t.1.iter().copied()).collect(),
    }
}

/// Fits the language heads on the training split of `splitting`.
pub fn fit_heads(
    sv: &SentenceVectors,
    ds: &Dataset,
    splitting: Splitting,
    keep_vectors: bool,
) -> Result<LanguageHeads, ModelError> {
    LanguageHeads::fit(
        &sv.instruction,
        &sv.context,
        sv.dim,
        &ds.samples,
        &indices(ds, splitting, Split::Train),
        keep_vectors,
    )
}

/// Every sample's area measured (its area's map entry from the manifest and the free
/// space inside the area's extent), record order.
pub fn map_rows(ds: &Dataset) -> Result<Vec<MeasuredArea>, ModelError> {
    ds.samples
        .par_iter()
        .map(|rec| {
            let map = area_map(ds, rec)?;
            let frame = ds.load_depth(rec)?.to_metres();
            Ok(measure(&frame, meta_of(rec), &map))
        })
        .collect()
}

/// x_real of every sample: [x_inst, x_c, x_v], the sentence blocks as `heads` (when
/// given) make them, x_v followed by the map features when `maps` are given, and
/// with `rule` the labelling rule's factors ([`rule_features`], which need both).
#[allow(clippy::too_many_arguments)]
pub fn features(
    sv: &SentenceVectors,
    heads: Option<&LanguageHeads>,
    maps: Option<&[MeasuredArea]>,
    rule: bool,
    extractor: &Extractor,
    ds: &Dataset,
    visual: &[VisualInput],
    splitting: Splitting,
) -> Result<FeatureSet, ModelError> {
    let block = sv.dim;
    if extractor.config.feature_dim != block {
        return Err(ModelError::BadInput(format!(
            "x_v has {} dimensions and the sentence vectors {block}; x_real needs equal blocks",
            extractor.config.feature_dim
        )));
    }
    let n = ds.samples.len();
    if sv.instruction.len() != n * block || sv.context.len() != n * block || visual.len() != n {
        return Err(ModelError::BadInput(format!(
            "x_real of {n} samples from {} sentence and {} visual rows",
            sv.instruction.len() / block.max(1),
            visual.len()
        )));
    }
    if maps.is_some_and(|m| m.len() != n) {
        return Err(ModelError::BadInput(format!(
            "x_real of {n} samples with map features of {}",
            maps.map_or(0, <[_]>::len)
        )));
    }
    if rule && (heads.is_none() || maps.is_none()) {
        return Err(ModelError::BadInput(
            "the rule features read the language heads and the areas' map entries; both are needed"
                .into(),
        ));
    }
    let refs: Vec<&VisualInput> = visual.iter().collect();
    let (xv, _) = extractor.features(&refs)?;
    let layout = Layout {
        instruction: heads.map_or(block, LanguageHeads::instruction_width),
        context: heads.map_or(block, LanguageHeads::context_width),
        visual: block + maps.map_or(0, |_| MAP_FEATURES),
        rule: if rule { RULE_FEATURES } else { 0 },
    };
    let mut x = Vec::with_capacity(n * layout.width());
    for i in 0..n {
        let (xi, xc) = (
            &sv.instruction[i * block..(i + 1) * block],
            &sv.context[i * block..(i + 1) * block],
        );
        let mut values = None;
        match heads {
            Some(h) => {
                let (bi, vi) = h.instruction_block(xi)?;
                let (bc, vc) = h.context_block(xc)?;
                x.extend(bi);
                x.extend(bc);
                values = Some((vi, vc, h));
            }
            None => {
                x.extend_from_slice(xi);
                x.extend_from_slice(xc);
            }
        }
        x.extend_from_slice(&xv[i * block..(i + 1) * block]);
        if let Some(m) = maps {
            x.extend_from_slice(&map_features_of(&m[i]));
            if rule {
                // Checked above: rule features come with heads, so values is set.
                let Some((vi, vc, h)) = &values else {
                    return Err(ModelError::BadInput(
                        "the rule features need the language heads' values".into(),
                    ));
                };
                let r = &ds.samples[i];
                x.extend(rule_features(
                    &m[i],
                    vi,
                    vc,
                    h.object_sizes(),
                    &r.instruction,
                    &r.context,
                )?);
            }
        }
    }
    Ok(FeatureSet {
        layout,
        x,
        y: labels(ds),
        train: indices(ds, splitting, Split::Train),
        valid: indices(ds, splitting, Split::Valid),
        test: indices(ds, splitting, Split::Test),
    })
}
