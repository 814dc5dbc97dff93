//! The on-disk data set format (documented in the README):
//! `manifest.json`, `samples.jsonl` (one [`SampleRecord`] per line) and
//! `depth/<id>.png` (640x480 16-bit grey PNG, millimetres, 0 = no data).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::label::{NoiseKind, NoiseModel};
use super::scene::Layout;
use super::sensor::XtionModel;
use crate::depth::DepthImage;
use crate::domain::class::Class;
use crate::domain::furniture::FurnitureKind;
use crate::domain::language::{ContextType, InstructionType};
use crate::domain::rule::Reason;
use crate::error::DatasetError;

pub const MANIFEST: &str = "manifest.json";
pub const SAMPLES: &str = "samples.jsonl";
pub const DEPTH_DIR: &str = "depth";
pub const FORMAT_VERSION: u32 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Valid,
    Test,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::Train, Split::Valid, Split::Test];
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Valid => "valid",
            Split::Test => "test",
        }
    }
}

/// The generative facts behind a sample's label.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleFacts {
    pub instruction_type: InstructionType,
    pub instruction_furniture: Option<FurnitureKind>,
    pub context_type: ContextType,
    pub context_furniture: Option<FurnitureKind>,
    /// Key of the carried object (see `domain::objects::CARRIED`).
    pub object: String,
    pub object_size_m: [f64; 3],
    pub free_square_m: f64,
    /// What the frame shows of the free square: its side with unseen cells counted
    /// occupied, and counted free (m). Absent in data sets written before it was
    /// recorded; nothing trains on it (it bounds what an image-based model can know).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free_square_in_view_m: Option<[f64; 2]>,
    pub space_needed_m: f64,
    pub space_ratio: f64,
    pub occupied_fraction: f64,
    /// Share of the area (surface or what stands on it) that the camera sees.
    pub area_visible_fraction: f64,
    /// Free height above the area; null when nothing is above it.
    pub clearance_m: Option<f64>,
    pub reach_depth_m: f64,
    pub standoff_m: f64,
    pub arm_lift_m: f64,
    pub camera_pan_rad: f64,
    pub layout: Layout,
    /// Names of the obstacles standing on the area.
    pub obstacles_on_area: Vec<String>,
    pub obstacles_elsewhere: usize,
    /// The factors that set the noise-free class.
    pub reasons: Vec<Reason>,
}

/// One line of `samples.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    pub id: String,
    pub split: Split,
    /// The split in which validation and test areas never occur in training.
    pub split_unseen_areas: Split,
    pub area_id: String,
    pub furniture: FurnitureKind,
    pub instance: String,
    pub target_height_m: f64,
    pub camera_height_m: f64,
    /// Head tilt joint, rad (negative = looking down).
    pub camera_tilt_rad: f64,
    pub instruction: String,
    pub context: String,
    pub label: Class,
    pub label_clean: Class,
    pub label_noise: NoiseKind,
    /// Path of the depth PNG, relative to the data set directory.
    pub depth: String,
    pub facts: SampleFacts,
}

/// Counts of one split by class (A1..A4).
pub type ClassCounts = [usize; 4];
/// Counts by split (ordered train, valid, test) and class.
pub type SplitCounts = std::collections::BTreeMap<Split, ClassCounts>;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AreaInfo {
    pub id: String,
    pub furniture: FurnitureKind,
    pub instance: String,
    pub height_m: f64,
    pub size_m: [f64; 2],
    pub clearance_m: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format_version: u32,
    pub generator: String,
    pub generator_version: String,
    pub seed: u64,
    pub preset: String,
    /// How sentences were paired with images (`independent` or `quota`); data sets
    /// written before the field existed were quota-paired.
    #[serde(default = "quota_pairing")]
    pub pairing: String,
    pub samples: usize,
    /// Samples per split and class: `{"train": [A1, A2, A3, A4], "valid": ..., "test": ...}`.
    pub counts: SplitCounts,
    pub counts_unseen_areas: SplitCounts,
    /// Areas held out for validation and test in the unseen-areas split.
    pub unseen_valid_areas: Vec<String>,
    pub unseen_test_areas: Vec<String>,
    pub areas: Vec<AreaInfo>,
    pub obstacle_kinds: Vec<String>,
    pub sensor: XtionModel,
    pub label_noise: NoiseModel,
    /// sha256 of samples.jsonl, so a reader can tell the records are the ones written.
    pub samples_sha256: String,
}

impl SampleRecord {
    /// The facts the rule labelled this sample from, as recorded.
    pub fn rule_facts(&self) -> crate::domain::rule::Facts {
        use crate::domain::language::LanguageSpec;
        crate::domain::rule::Facts {
            furniture: self.furniture,
            target_height_m: self.target_height_m,
            reach_depth_m: self.facts.reach_depth_m,
            free_square_m: self.facts.free_square_m,
            object_size_m: self.facts.object_size_m,
            clearance_m: self.facts.clearance_m.unwrap_or(f64::INFINITY),
            visible_fraction: self.facts.area_visible_fraction,
            language: LanguageSpec {
                object: crate::domain::objects::CARRIED
                    .iter()
                    .position(|o| o.key == self.facts.object)
                    .unwrap_or(0),
                instruction: self.facts.instruction_type,
                instruction_furniture: self.facts.instruction_furniture,
                context: self.facts.context_type,
                context_furniture: self.facts.context_furniture,
            },
        }
    }

    /// The rule's noise-free class with neither sentence naming a furniture (the
    /// object kept): what the image, its metadata and the object decide.
    pub fn vision_class(&self) -> Class {
        let mut f = self.rule_facts();
        f.language = crate::dataset::generate::without_furniture(f.language);
        crate::domain::rule::rule(&f).class
    }
}

fn quota_pairing() -> String {
    "quota".into()
}

/// A data set read back from disk, with its records validated.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub dir: PathBuf,
    pub manifest: Manifest,
    pub samples: Vec<SampleRecord>,
}

impl Dataset {
    /// Reads the manifest and every record; checks that the records are well formed,
    /// their ids unique and their count what the manifest says. Images are checked by
    /// [`Dataset::check_images`].
    pub fn open(dir: &Path) -> Result<Self, DatasetError> {
        let mpath = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&mpath).map_err(|e| DatasetError::io(&mpath, e))?;
        let manifest: Manifest =
            serde_json::from_str(&text).map_err(|e| DatasetError::BadManifest {
                path: mpath.clone(),
                message: e.to_string(),
            })?;
        if manifest.format_version != FORMAT_VERSION {
            return Err(DatasetError::BadManifest {
                path: mpath,
                message: format!(
                    "format_version {} is not {FORMAT_VERSION}, the one this program reads",
                    manifest.format_version
                ),
            });
        }
        let spath = dir.join(SAMPLES);
        let file = std::fs::File::open(&spath).map_err(|e| DatasetError::io(&spath, e))?;
        let mut samples = Vec::new();
        let mut ids = std::collections::HashSet::new();
        for (i, line) in BufReader::new(file).lines().enumerate() {
            let line = line.map_err(|e| DatasetError::io(&spath, e))?;
            if line.trim().is_empty() {
                continue;
            }
            let bad = |message: String| DatasetError::BadRecord {
                path: spath.clone(),
                line: i + 1,
                message,
            };
            let rec: SampleRecord = serde_json::from_str(&line).map_err(|e| bad(e.to_string()))?;
            if !ids.insert(rec.id.clone()) {
                return Err(bad(format!("duplicate sample id {}", rec.id)));
            }
            let depth = Path::new(&rec.depth);
            if depth.is_absolute()
                || depth
                    .components()
                    .any(|c| c == std::path::Component::ParentDir)
            {
                return Err(bad(format!("depth path {} leaves the data set", rec.depth)));
            }
            samples.push(rec);
        }
        if samples.len() != manifest.samples {
            return Err(DatasetError::BadManifest {
                path: dir.join(MANIFEST),
                message: format!(
                    "manifest says {} samples, {} has {}",
                    manifest.samples,
                    SAMPLES,
                    samples.len()
                ),
            });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest,
            samples,
        })
    }

    pub fn depth_path(&self, rec: &SampleRecord) -> PathBuf {
        self.dir.join(&rec.depth)
    }

    /// Checks that every depth image exists and is a 16-bit grey PNG of the sensor's
    /// size, naming the first sample that is not.
    pub fn check_images(&self) -> Result<(), DatasetError> {
        let k = self.manifest.sensor.intrinsics;
        for rec in &self.samples {
            let path = self.depth_path(rec);
            let bad = |message: String| DatasetError::BadSample {
                id: rec.id.clone(),
                message,
            };
            if !path.is_file() {
                return Err(bad(format!("depth image {} is missing", path.display())));
            }
            let (w, h, color) = DepthImage::probe_png(&path).map_err(|e| bad(e.to_string()))?;
            if color != image::ColorType::L16 {
                return Err(bad(format!(
                    "depth image {} is {color:?}, not 16-bit grey",
                    path.display()
                )));
            }
            if (w, h) != (k.width, k.height) {
                return Err(bad(format!(
                    "depth image {} is {w}x{h}, expected {}x{}",
                    path.display(),
                    k.width,
                    k.height
                )));
            }
        }
        Ok(())
    }

    /// Loads one sample's depth image, checked against the sensor size.
    pub fn load_depth(&self, rec: &SampleRecord) -> Result<DepthImage, DatasetError> {
        let k = self.manifest.sensor.intrinsics;
        DepthImage::read_png_checked(&self.depth_path(rec), k.width, k.height).map_err(|e| {
            DatasetError::BadSample {
                id: rec.id.clone(),
                message: e.to_string(),
            }
        })
    }
}

/// Counts by split and class, of the random split or of the unseen-areas split.
pub fn count_by_split(samples: &[SampleRecord], unseen: bool) -> SplitCounts {
    let mut counts: SplitCounts = Split::ALL.iter().map(|s| (*s, [0; 4])).collect();
    for r in samples {
        let split = if unseen {
            r.split_unseen_areas
        } else {
            r.split
        };
        if let Some(c) = counts.get_mut(&split) {
            c[r.label.index()] += 1;
        }
    }
    counts
}
