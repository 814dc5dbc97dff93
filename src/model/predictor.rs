//! The model directory (`models/`) and the one inference entry point the node and the
//! tools share: sentence vectors by PV-DM, x_v by the frozen E (computed once per
//! observation and kept), class probabilities by D.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::discriminator::FastD;
use super::discriminator::{Confusion, DiscriminatorConfig, GanTraining, Inputs, Layout, Method};
use super::extractor::FrozenExtractor;
use super::extractor::{ExtractorConfig, ExtractorTraining, VisualInput};
use super::heads::LanguageHeads;
use super::rule_features::{RULE_FEATURES, rule_features_read};
use crate::depth::Metres;
use crate::digest::sha256_hex;
use crate::domain::language::TextReading;
use crate::error::ModelError;
use crate::geometry::Meta;
use crate::measure::{AreaMap, MAP_FEATURES, MeasuredArea, map_features_of, measure};
use crate::text::pvdm::{Inference, Pvdm, PvdmConfig};

pub const MANIFEST: &str = "manifest.json";
pub const PVDM_FILE: &str = "pvdm.safetensors";
pub const EXTRACTOR_FILE: &str = "extractor.safetensors";
pub const DISCRIMINATOR_FILE: &str = "discriminator.safetensors";
/// Present when the model was trained with language heads (`model::heads`).
pub const HEADS_FILE: &str = "language_heads.safetensors";
pub const MANIFEST_VERSION: u32 = 2;
/// The oldest format this version reads: 1 differs only in lacking the calibration's
/// class bias (read as zero). A binary that reads only version 1 refuses version 2
/// rather than drop the bias and answer with the temperature alone.
pub const MANIFEST_VERSION_MIN: u32 = 1;

/// The context sentence used when none is given: the situation of every carry-and-place
/// task (the robot holds what it is to put down), in the grammar's words.
pub const DEFAULT_CONTEXT: &str = "The robot is holding the object.";

/// A file of the directory with its checksum.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    pub sha256: String,
    pub bytes: u64,
}

/// The data set a model was trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetRef {
    pub seed: u64,
    pub preset: String,
    pub samples: usize,
    pub samples_sha256: String,
    pub splitting: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PvdmPart {
    pub config: PvdmConfig,
    pub corpus_sentences: usize,
    pub corpus_seed: u64,
    /// Real sentences spread through the grammar corpus, by path (third-party data,
    /// not copied into the repository); absent when trained on the grammar alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub real_corpus: Option<RealCorpusRef>,
    pub vocab_size: usize,
    pub seconds: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtractorPart {
    pub config: ExtractorConfig,
    pub training: ExtractorTraining,
    pub best_epoch: usize,
    pub valid_acc: f64,
    pub test_acc: f64,
    pub seconds: f64,
    pub parameters: usize,
    /// The training loop: "fast" (`train::cnn`) or "candle" (its autograd), which
    /// take the same steps with other rounding. Files written before the field
    /// existed were trained on candle.
    #[serde(default = "candle_loop")]
    pub trainer: String,
}

fn candle_loop() -> String {
    "candle".into()
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscriminatorPart {
    pub method: Method,
    pub inputs: Inputs,
    pub structure: usize,
    pub training: GanTraining,
    /// (seed, best valid accuracy, its test accuracy, converged) of every trial.
    pub trials: Vec<(u64, f64, f64, bool)>,
    /// The trial kept: best validation accuracy.
    pub chosen_seed: u64,
    pub best_epoch: usize,
    pub valid_acc: f64,
    pub test_acc: f64,
    /// A1+A2 against A3+A4 on the test split, by the top class's side ...
    pub test_binarised_acc: f64,
    /// ... and by the sum of the probabilities, as the paper binarises (none in
    /// manifests written before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test_binarised_sum_acc: Option<f64>,
    pub test_confusion: Confusion,
    pub parameters: usize,
    /// The adversarial term of the kept trial, for the methods that have one (none
    /// for the baseline and in manifests written before it was kept).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adversarial: Option<AdversarialPart>,
}

/// How much the game took part in the kept D: a CGAN whose adversarial term is
/// silent is the DNN under another name.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdversarialPart {
    /// J_D = `source_weight` J_S + `lambda` J_C.
    pub source_weight: f64,
    pub lambda: f64,
    /// Share of fake rows in each of D's steps.
    pub fake_share: f64,
    /// At the kept epoch: the share of real and fake rows D's source head told apart,
    /// G's output spread over the real rows', and the mean p(real) (or critic value)
    /// of the fakes in G's steps.
    pub source_acc: Option<f64>,
    pub fake_spread: Option<f64>,
    pub d_fake: f64,
}

/// The language heads of a model: fitted on the training split, with their test
/// accuracies (the same facts as the probes of the raw vectors).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadsPart {
    pub config: super::heads::HeadsConfig,
    /// (head, test accuracy) of every head.
    pub test_accuracy: Vec<(String, f64)>,
}

/// `manifest.json` of a model directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelManifest {
    pub format_version: u32,
    /// The command line that wrote the directory.
    pub command: String,
    pub code_version: String,
    pub dataset: DatasetRef,
    /// The data set E was trained on (and its validation split chose E's epoch),
    /// where it is not `dataset`: E and PV-DM came from another model directory
    /// (`mmcgan train --reuse`), whose front data set this is. PV-DM learns from its
    /// grammar corpus and real sentences, never from a data set. Absent when the same
    /// data set (and splitting) trained every part.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub front_dataset: Option<DatasetRef>,
    pub pvdm: PvdmPart,
    pub extractor: ExtractorPart,
    pub discriminator: DiscriminatorPart,
    /// The temperature D's class logits are divided by and the class bias added
    /// after, fitted on validation (`model::calibration`); absent in directories
    /// written before it existed, whose probabilities are D's softmax as trained.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<super::calibration::Calibration>,
    /// The language heads on the sentence vectors, when the model has them
    /// ([`HEADS_FILE`]); absent for the paper's x_real.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub language_heads: Option<HeadsPart>,
    /// Whether x_v ends with the area's map features (`measure::map_features`:
    /// the map's furniture, extent, head room and reach, and free space measured inside
    /// the extent); every observation then needs its area's [`AreaMap`].
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub map_features: bool,
    /// Whether x_real ends with the labelling rule's factors
    /// (`model::rule_features`), computed per instruction and area from the language
    /// heads' values and the measured area; needs the heads and the map features.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub rule_features: bool,
    /// The grid cell (m) the map features' and E's plane features' free space was
    /// measured on (written always; checked where either is read); absent in
    /// manifests written before it, which measured on
    /// [`LEGACY_CELL_M`](crate::measure::LEGACY_CELL_M).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_cell_m: Option<f64>,
    /// The pixel stride of that measurement (written always; checked with the cell);
    /// absent in manifests written before it, which measured every
    /// [`LEGACY_STRIDE_PX`](crate::measure::LEGACY_STRIDE_PX)th pixel.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_stride_px: Option<u32>,
    /// The other constants of the build that shape the models' inputs
    /// ([`input_constants`]), checked on load; absent in manifests written before they
    /// were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_constants: Option<BTreeMap<String, serde_json::Value>>,
    pub files: BTreeMap<String, FileEntry>,
}

/// The constants of this build that shape what D and E are fed, beyond the grid that
/// `map_cell_m` and `map_stride_px` record: the placement rule's thresholds (D's rule
/// block and the baseline's verdict), the measurement's bands and windows (the map and
/// plane features), the rule block's clamp, and digests of the catalogue's objects and
/// furniture names (which the keyword reader and the heads map to indices). A model
/// trained under other values would read this build's inputs wrongly though every width
/// matched.
pub fn input_constants() -> BTreeMap<String, serde_json::Value> {
    use crate::domain::furniture::FurnitureKind;
    use crate::domain::objects::{CARRIED, UNKNOWN_OBJECT};
    let mut out = BTreeMap::new();
    for (k, v) in crate::domain::rule::constants() {
        out.insert(format!("rule.{k}"), v);
    }
    for (k, v) in crate::measure::constants() {
        out.insert(format!("measure.{k}"), v);
    }
    out.insert(
        "rule_features.ratio_max".into(),
        serde_json::json!(super::rule_features::RATIO_MAX),
    );
    out.insert(
        "objects.unknown_size_m".into(),
        serde_json::json!(UNKNOWN_OBJECT),
    );
    // Serialising a const table of literals cannot fail.
    let objects = serde_json::to_vec(&CARRIED).unwrap_or_default();
    out.insert(
        "objects.catalogue_sha256".into(),
        serde_json::json!(sha256_hex(&objects)),
    );
    let names: Vec<(&str, &[&str], &[&str])> = FurnitureKind::ALL
        .iter()
        .map(|k| (k.name(), k.names(), k.other_names()))
        .collect();
    let names = serde_json::to_vec(&names).unwrap_or_default();
    out.insert(
        "furniture.names_sha256".into(),
        serde_json::json!(sha256_hex(&names)),
    );
    out
}

/// Models measured on another grid than this build's, in words: "on 2 cm cells at a
/// pixel stride of 1 ..., and this build measures on 1 cm cells at a stride of 1".
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct GridMismatch {
    /// What the models were measured on (the legacy values where not recorded).
    pub cell_m: f64,
    pub stride_px: u32,
    pub cell_recorded: bool,
    pub stride_recorded: bool,
}

impl std::fmt::Display for GridMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use crate::measure::{CELL_M, GRID_STRIDE_PX};
        let unrecorded = match (self.cell_recorded, self.stride_recorded) {
            (false, false) => {
                " (neither recorded: models written before they were measured on 2 cm cells, \
                 every second pixel)"
            }
            (false, true) => {
                " (the cell not recorded: models written before it was measured on 2 cm cells)"
            }
            (true, false) => {
                " (the stride not recorded: models written before it was measured every second \
                 pixel)"
            }
            (true, true) => "",
        };
        write!(
            f,
            "on {} cm cells at a pixel stride of {}{unrecorded}, and this build measures on {} \
             cm cells at a stride of {GRID_STRIDE_PX}",
            100.0 * self.cell_m,
            self.stride_px,
            100.0 * CELL_M,
        )
    }
}

/// The recorded input constants that differ from this build's, each in words.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}", differ.join("; "))]
pub struct ConstantsMismatch {
    pub differ: Vec<String>,
}

/// Free space measured otherwise than this build measures it, in words that follow
/// "measured" or "features": on another grid, or with other input constants.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeasuredOtherwise {
    #[error("measured {0}")]
    Grid(GridMismatch),
    #[error("measured with other input constants ({0})")]
    Constants(ConstantsMismatch),
}

pub fn sha256_file(path: &Path) -> Result<FileEntry, ModelError> {
    let bytes = std::fs::read(path).map_err(|error| ModelError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    Ok(FileEntry {
        sha256: sha256_hex(&bytes),
        bytes: bytes.len() as u64,
    })
}

impl ModelManifest {
    /// Whether the free space these models read (map features, E's plane features) was
    /// measured on this build's grid cell and pixel stride; if not, what was measured.
    pub fn measurement_grid_matches(&self) -> Result<(), GridMismatch> {
        use crate::measure::{CELL_M, GRID_STRIDE_PX, LEGACY_CELL_M, LEGACY_STRIDE_PX};
        let cell = self.map_cell_m.unwrap_or(LEGACY_CELL_M);
        let stride = self.map_stride_px.unwrap_or(LEGACY_STRIDE_PX);
        if (cell - CELL_M).abs() <= 1e-9 && stride == GRID_STRIDE_PX {
            return Ok(());
        }
        Err(GridMismatch {
            cell_m: cell,
            stride_px: stride,
            cell_recorded: self.map_cell_m.is_some(),
            stride_recorded: self.map_stride_px.is_some(),
        })
    }

    /// Whether the free space these models read was measured as this build measures
    /// it: on its grid ([`Self::measurement_grid_matches`]) and with its input
    /// constants ([`Self::input_constants_match`]), checked in that order.
    pub fn measured_as_this_build(&self) -> Result<(), MeasuredOtherwise> {
        self.measurement_grid_matches()
            .map_err(MeasuredOtherwise::Grid)?;
        self.input_constants_match()
            .map_err(MeasuredOtherwise::Constants)
    }

    /// Whether the recorded input constants are this build's; if not, which differ.
    /// Manifests that record none pass (they predate the record).
    pub fn input_constants_match(&self) -> Result<(), ConstantsMismatch> {
        let Some(recorded) = &self.input_constants else {
            return Ok(());
        };
        let now = input_constants();
        let mut differ = Vec::new();
        for (k, v) in &now {
            match recorded.get(k) {
                Some(r) if r == v => {}
                Some(r) => differ.push(format!("{k} {r} (this build {v})")),
                None => differ.push(format!("{k} not recorded (this build {v})")),
            }
        }
        for k in recorded.keys().filter(|k| !now.contains_key(*k)) {
            differ.push(format!("{k} unknown to this build"));
        }
        if differ.is_empty() {
            Ok(())
        } else {
            Err(ConstantsMismatch { differ })
        }
    }

    pub fn read(dir: &Path) -> Result<Self, ModelError> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|error| ModelError::Io {
            path: path.clone(),
            error,
        })?;
        let m: ModelManifest = serde_json::from_str(&text).map_err(|e| ModelError::Mismatch {
            dir: dir.to_path_buf(),
            message: format!("{MANIFEST}: {e}"),
        })?;
        if !(MANIFEST_VERSION_MIN..=MANIFEST_VERSION).contains(&m.format_version) {
            return Err(ModelError::Mismatch {
                dir: dir.to_path_buf(),
                message: format!(
                    "{MANIFEST}: format_version {} is not {MANIFEST_VERSION_MIN}-{MANIFEST_VERSION}",
                    m.format_version
                ),
            });
        }
        Ok(m)
    }

    /// Checks that each weights file is present with the size and sha256 recorded.
    pub fn verify_files(&self, dir: &Path) -> Result<(), ModelError> {
        let heads = self.language_heads.as_ref().map(|_| HEADS_FILE);
        for name in [PVDM_FILE, EXTRACTOR_FILE, DISCRIMINATOR_FILE]
            .into_iter()
            .chain(heads)
        {
            let want = self.files.get(name).ok_or_else(|| ModelError::Mismatch {
                dir: dir.to_path_buf(),
                message: format!("{MANIFEST} lists no {name}"),
            })?;
            let got = sha256_file(&dir.join(name))?;
            if got.bytes != want.bytes {
                return Err(ModelError::Mismatch {
                    dir: dir.to_path_buf(),
                    message: format!(
                        "{name} has {} bytes, {MANIFEST} says {} (truncated or replaced?)",
                        got.bytes, want.bytes
                    ),
                });
            }
            if got.sha256 != want.sha256 {
                return Err(ModelError::Mismatch {
                    dir: dir.to_path_buf(),
                    message: format!(
                        "{name} has sha256 {}, {MANIFEST} says {} (corrupt or replaced?)",
                        got.sha256, want.sha256
                    ),
                });
            }
        }
        Ok(())
    }
}

/// x_v of one observation, computed once by the frozen E.
#[derive(Debug, Clone, PartialEq)]
pub struct AreaFeature {
    pub x_v: Vec<f32>,
    /// The area as measured in the frame, for models that read the map
    /// ([`Predictor::needs_map`]); the rule features are computed from it per
    /// instruction.
    pub measured: Option<MeasuredArea>,
    /// E's own class probabilities (diagnostic; D decides).
    pub extractor_probs: [f32; 4],
}

/// What PV-DM made of a sentence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SentenceReport {
    pub text: String,
    pub known_tokens: usize,
    pub unknown: Vec<String>,
    pub truncated: bool,
}

/// Scores of several areas for one instruction.
#[derive(Debug, Clone, PartialEq)]
pub struct Scores {
    /// p(A1)..p(A4) per area, in the order given.
    pub probs: Vec<[f32; 4]>,
    pub instruction: SentenceReport,
    pub context: SentenceReport,
    /// What the language heads read from the two sentences (models with heads).
    pub language: Vec<super::heads::HeadReading>,
}

/// The frozen models.
#[derive(Debug)]
pub struct Predictor {
    pub dir: PathBuf,
    pub manifest: ModelManifest,
    pub pvdm: Pvdm,
    /// E, one observation at a time (captures).
    pub extractor: FrozenExtractor,
    pub discriminator_config: DiscriminatorConfig,
    /// D (its buffers need a lock: `score` takes `&self`, and one caller at a time
    /// holds it).
    discriminator: std::sync::Mutex<FastD>,
    pub heads: Option<LanguageHeads>,
    /// The widths of x_real's blocks D was trained on.
    pub layout: Layout,
}

/// Sentences longer than this are refused (the node answers them with an error).
pub const MAX_SENTENCE_BYTES: usize = 4096;

impl Predictor {
    /// Loads a model directory: manifest, checksums, the three files with their names,
    /// shapes and dtypes, and that their dimensions fit together.
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let manifest = ModelManifest::read(dir)?;
        manifest.verify_files(dir)?;
        let pvdm = Pvdm::load(&dir.join(PVDM_FILE))?;
        let extractor = FrozenExtractor::load(&dir.join(EXTRACTOR_FILE))?;
        let (discriminator_config, discriminator) = FastD::load(&dir.join(DISCRIMINATOR_FILE))?;
        let mismatch = |message: String| ModelError::Mismatch {
            dir: dir.to_path_buf(),
            message,
        };
        let block = pvdm.config.dim;
        if extractor.config().feature_dim != block {
            return Err(mismatch(format!(
                "x_v is {}-d, the sentence vectors {block}-d",
                extractor.config().feature_dim
            )));
        }
        let heads = match &manifest.language_heads {
            Some(part) => {
                let h = LanguageHeads::load(&dir.join(HEADS_FILE))?;
                if h.config != part.config || h.config.dim != block {
                    return Err(mismatch(format!(
                        "{HEADS_FILE} has config {:?}, {MANIFEST} says {:?} and the sentence vectors are {block}-d",
                        h.config, part.config
                    )));
                }
                Some(h)
            }
            None => None,
        };
        let layout = Layout {
            instruction: heads
                .as_ref()
                .map_or(block, LanguageHeads::instruction_width),
            context: heads.as_ref().map_or(block, LanguageHeads::context_width),
            visual: block
                + if manifest.map_features {
                    MAP_FEATURES
                } else {
                    0
                },
            rule: if manifest.rule_features {
                RULE_FEATURES
            } else {
                0
            },
        };
        if manifest.rule_features && (heads.is_none() || !manifest.map_features) {
            return Err(mismatch(
                "the manifest has rule features without the language heads and map features they read: retrain with --heads-only (or --language-heads) --map-features --rule-features"
                    .into(),
            ));
        }
        let measured = manifest.map_features || extractor.config().plane_features;
        if measured && let Err(other) = manifest.measurement_grid_matches() {
            // The same widths, other values: loading it would answer from misread inputs.
            return Err(mismatch(format!(
                "these models were trained on free space measured {other}: retrain them \
                 with this build (models/README.md has the command)"
            )));
        }
        if let Err(which) = manifest.input_constants_match() {
            return Err(mismatch(format!(
                "these models were trained with other input constants: {which}; retrain \
                 them with this build (models/README.md has the command)"
            )));
        }
        let c = &discriminator_config;
        if c.input_dim != c.inputs.dim(layout) {
            // The map and rule blocks grew with the flat holes (12 -> 13, 28 -> 33): a D
            // of that width is from before them, and the fix is a retrain, not a file.
            let before = Layout {
                visual: layout.visual - usize::from(manifest.map_features),
                rule: if manifest.rule_features { 28 } else { 0 },
                ..layout
            };
            let hint = if manifest.map_features && c.input_dim == c.inputs.dim(before) {
                format!(
                    " (this build computes {MAP_FEATURES} map and {RULE_FEATURES} rule features; \
                     models trained before the flat holes had 12 and 28: retrain D with this \
                     build, models/README.md has the command)"
                )
            } else {
                String::new()
            };
            return Err(mismatch(format!(
                "D takes {} inputs, {} of x_real laid out as {layout:?} is {}{hint}",
                c.input_dim,
                c.inputs.name(),
                c.inputs.dim(layout)
            )));
        }
        if let Some(c) = &manifest.calibration {
            let (lo, hi) = super::calibration::TEMPERATURE_RANGE;
            if !(c.temperature.is_finite() && (lo..=hi).contains(&c.temperature)) {
                return Err(mismatch(format!(
                    "the manifest's calibration temperature {} is outside [{lo}, {hi}]",
                    c.temperature
                )));
            }
            let b = super::calibration::BIAS_MAX;
            if !c.bias.iter().all(|v| v.is_finite() && v.abs() <= b) {
                return Err(mismatch(format!(
                    "the manifest's calibration bias {:?} is not finite or beyond +-{b}",
                    c.bias
                )));
            }
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest,
            pvdm,
            extractor,
            discriminator_config,
            discriminator: std::sync::Mutex::new(discriminator),
            heads,
            layout,
        })
    }

    pub fn extractor_config(&self) -> &ExtractorConfig {
        self.extractor.config()
    }

    /// Whether observations need their area's map entry ([`Self::area_feature`]).
    pub fn needs_map(&self) -> bool {
        self.manifest.map_features
    }

    /// x_v of an observation (frame in metres, NaN = no data); `map` is the area's
    /// map entry, required when [`Self::needs_map`] and ignored otherwise.
    pub fn area_feature(
        &self,
        frame: &Metres,
        meta: Meta,
        map: Option<&AreaMap>,
    ) -> Result<AreaFeature, ModelError> {
        let input = VisualInput::new(self.extractor.config(), frame, meta)?;
        let (mut x_v, extractor_probs) = self.extractor.features(&input)?;
        let mut measured = None;
        if self.manifest.map_features {
            let map = map.ok_or_else(|| {
                ModelError::BadInput(
                    "these models read the area's map entry (furniture, size, head room, reach) and the area has none"
                        .into(),
                )
            })?;
            check_map(map)?;
            let m = measure(frame, meta, map);
            x_v.extend(map_features_of(&m));
            measured = Some(m);
        }
        Ok(AreaFeature {
            x_v,
            measured,
            extractor_probs,
        })
    }

    fn sentence(&self, what: &str, text: &str) -> Result<(Inference, SentenceReport), ModelError> {
        if text.len() > MAX_SENTENCE_BYTES {
            return Err(ModelError::BadInput(format!(
                "{what} is {} bytes, more than {MAX_SENTENCE_BYTES}",
                text.len()
            )));
        }
        if text.trim().is_empty() {
            return Err(ModelError::BadInput(format!("{what} is empty")));
        }
        let inf = self.pvdm.infer(text);
        if inf.is_empty() {
            return Err(ModelError::BadInput(format!(
                "{what} {text:?} has no word the language model knows"
            )));
        }
        let report = SentenceReport {
            text: text.to_string(),
            known_tokens: inf.known_tokens,
            unknown: inf.unknown.clone(),
            truncated: inf.truncated,
        };
        Ok((inf, report))
    }

    /// p(A1)..p(A4) of each area for an instruction and a context (empty context: the
    /// [`DEFAULT_CONTEXT`]). Costs two sentence vectors and one batched pass of D.
    pub fn score(
        &self,
        instruction: &str,
        context: &str,
        areas: &[&AreaFeature],
    ) -> Result<Scores, ModelError> {
        let (xi, ri) = self.sentence("instruction", instruction)?;
        let context = if context.trim().is_empty() {
            DEFAULT_CONTEXT
        } else {
            context
        };
        let (xc, rc) = self.sentence("context", context)?;
        let block = self.layout.visual;
        let range = self.discriminator_config.inputs.range(self.layout);
        // The sentence blocks as D was trained on them: PV-DM's vector and/or what the
        // language heads read from it.
        let (x_inst, x_c, language, values) = match &self.heads {
            Some(h) => {
                let (bi, vi) = h.instruction_block(&xi.vector)?;
                let (bc, vc) = h.context_block(&xc.vector)?;
                let reading = h.reading(&vi, &vc);
                (bi, bc, reading, Some((vi, vc, h)))
            }
            None => (xi.vector.clone(), xc.vector.clone(), Vec::new(), None),
        };
        let mut x: Vec<f32> = Vec::with_capacity(areas.len() * range.len());
        // The keyword reading of the sentences, once for all areas.
        let text = (self.layout.rule > 0).then(|| TextReading::of(instruction, context));
        for a in areas {
            if a.x_v.len() != block {
                return Err(ModelError::BadInput(format!(
                    "area feature has {} values, expected {block}",
                    a.x_v.len()
                )));
            }
            let mut rule = Vec::new();
            if self.layout.rule > 0 {
                let (Some(m), Some((vi, vc, h))) = (&a.measured, &values) else {
                    return Err(ModelError::BadInput(
                        "these models read the rule features and the area feature has no measured area (captured without its map entry?)"
                            .into(),
                    ));
                };
                // Read above whenever the layout has rule features, as here.
                let text = text
                    .as_ref()
                    .expect("read when the layout has rule features");
                rule.extend(rule_features_read(m, vi, vc, h.object_sizes(), text)?);
            }
            // The columns D takes of [x_inst, x_c, x_v, rule], without building the row.
            let row = x_inst.iter().chain(&x_c).chain(&a.x_v).chain(&rule);
            x.extend(row.skip(range.start).take(range.len()).copied());
        }
        if x.len() != areas.len() * range.len() {
            return Err(ModelError::BadInput(format!(
                "{} values for {} areas of {} columns",
                x.len(),
                areas.len(),
                range.len()
            )));
        }
        let probs = if areas.is_empty() {
            Vec::new()
        } else {
            let calibration = self.manifest.calibration;
            // A poisoned lock only means another caller panicked mid-pass; the
            // buffers are rewritten by every pass, so they are still good.
            let mut d = self.discriminator.lock().unwrap_or_else(|e| e.into_inner());
            d.class_logits(&x, areas.len())
                .iter()
                .map(|l| {
                    calibration
                        .map_or_else(|| super::calibration::softmax_t(l, 1.0), |c| c.probs(l))
                })
                .collect()
        };
        Ok(Scores {
            probs,
            instruction: ri,
            context: rc,
            language,
        })
    }
}

/// Largest area extent, head room and reach accepted from a map entry, m.
pub const MAP_MAX_M: f64 = 5.0;

/// A map entry's values are finite and plausible: extents in (0, [`MAP_MAX_M`]], head
/// room positive (infinite: open above), reach in [0, [`MAP_MAX_M`]].
pub fn check_map(map: &AreaMap) -> Result<(), ModelError> {
    let bad = |what: &str, v: f64, range: &str| {
        ModelError::BadInput(format!("the area's {what} {v} m is not {range}"))
    };
    for v in map.size_m {
        if !(v > 0.0 && v <= MAP_MAX_M) {
            return Err(bad("size", v, &format!("in (0, {MAP_MAX_M}] m")));
        }
    }
    if map.clearance_m.is_nan() || map.clearance_m <= 0.0 {
        return Err(bad(
            "head room",
            map.clearance_m,
            "positive (infinite: open above)",
        ));
    }
    if !(0.0..=MAP_MAX_M).contains(&map.reach_depth_m) {
        return Err(bad(
            "reach depth",
            map.reach_depth_m,
            &format!("in [0, {MAP_MAX_M}] m"),
        ));
    }
    if let Some([r, l]) = map.side_edges_m {
        if !(-MAP_MAX_M..=0.0).contains(&r) {
            return Err(bad(
                "right side edge",
                r,
                &format!("in [-{MAP_MAX_M}, 0] m"),
            ));
        }
        if !(0.0..=MAP_MAX_M).contains(&l) {
            return Err(bad("left side edge", l, &format!("in [0, {MAP_MAX_M}] m")));
        }
    }
    Ok(())
}

/// A real-sentence corpus a PV-DM model was trained with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealCorpusRef {
    /// As given on the command line (e.g. `../shared/data/instructions/alfred/...`).
    pub path: String,
    pub sha256: String,
    /// Sentences of it in the corpus (its training split's goals and steps).
    pub sentences: usize,
    /// Sentences held out (goals and steps of its other splits).
    pub held_out: usize,
}
