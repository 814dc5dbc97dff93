//! The candidate areas file (`config/areas.toml`): which areas the robot chooses
//! among, and for each a pre-collected observation, a head pose for live capture, or
//! both.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

use crate::domain::furniture::FurnitureKind;
use crate::measure::AreaMap;
use crate::model::predictor::MAP_MAX_M;

/// What is wrong with the areas file; every variant names it (and the key, where one
/// is at fault).
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("areas file {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("areas file {path}: {error}")]
    Toml {
        path: PathBuf,
        error: toml::de::Error,
    },
    #[error("areas file {path}: {key}: {why}")]
    Key {
        path: PathBuf,
        key: String,
        why: String,
    },
}

/// The areas file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AreasFile {
    #[serde(default, rename = "area")]
    pub areas: Vec<AreaSpec>,
}

/// A target height: metres above the floor, or "estimate" (fit the supporting plane
/// in the depth image, with the camera pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TargetHeight {
    Metres(f64),
    Estimate,
}

impl<'de> Deserialize<'de> for TargetHeight {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            N(f64),
            S(String),
        }
        match Raw::deserialize(d)? {
            Raw::N(v) => Ok(Self::Metres(v)),
            Raw::S(s) if s == "estimate" => Ok(Self::Estimate),
            Raw::S(s) => Err(serde::de::Error::custom(format!(
                "target_height is metres or \"estimate\", not {s:?}"
            ))),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AreaSpec {
    pub id: String,
    /// table, shelf, desk, drawer, ... (reported with the answer).
    pub furniture: String,
    pub target_height: TargetHeight,
    pub observation: Option<ObservationSpec>,
    pub capture: Option<CaptureSpec>,
    /// Where the area is, for RViz markers (optional).
    pub pose: Option<PoseSpec>,
    /// The map's extent of the area, m: along the robot's view and across it. With
    /// `reach`, required by models that read the map (`train --map-features`).
    pub size: Option<[f64; 2]>,
    /// Free height above the surface, m (the board above a shelf level, a drawer's
    /// opening); omitted: open above.
    pub clearance: Option<f64>,
    /// Distance of the area's centre beyond the furniture's front edge, m.
    pub reach: Option<f64>,
    /// Where the furniture's side edges lie across the view from the area's centre,
    /// m: [right (negative or zero), left (positive or zero)]. Optional; on tables and
    /// desks the free-space measurement aligns to the edges the frame shows.
    pub side_edges: Option<[f64; 2]>,
}

impl AreaSpec {
    /// The area's map entry, when the file gives its size and reach and its furniture
    /// is a kind the models know (table, drawer, desk, shelf).
    pub fn map(&self) -> Option<AreaMap> {
        let furniture = FurnitureKind::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(self.furniture.trim()))?;
        Some(AreaMap {
            furniture,
            size_m: self.size?,
            clearance_m: self.clearance.unwrap_or(f64::INFINITY),
            reach_depth_m: self.reach?,
            side_edges_m: self.side_edges,
        })
    }
}

/// The centre of an area's surface in a fixed frame.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    #[serde(default = "default_frame")]
    pub frame: String,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

fn default_frame() -> String {
    "map".into()
}

/// A depth image taken earlier, with the camera pose it was taken from.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationSpec {
    /// 16-bit PNG in millimetres (0 = no data), relative to the areas file.
    pub depth: PathBuf,
    /// m above the floor.
    pub camera_height: f64,
    /// Head tilt, rad (negative looks down).
    pub camera_angle: f64,
}

/// Where the head looks when it sees the area: within the tolerances, the current
/// frame becomes the area's observation.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaptureSpec {
    pub head_pan: f64,
    pub head_tilt: f64,
}

impl AreasFile {
    /// Parses and checks the text of the areas file at `path`; observation paths
    /// become absolute, from the file's folder, and `is_file` says whether each is a
    /// file. Every error names the file and the key. It reads nothing itself:
    /// [`crate::config::load_areas`] reads the file and passes the file system's check.
    pub fn parse(
        text: &str,
        path: &Path,
        is_file: impl Fn(&Path) -> bool,
    ) -> Result<Self, ConfigError> {
        let mut file: AreasFile = toml::from_str(text).map_err(|error| ConfigError::Toml {
            path: path.to_path_buf(),
            error,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mut seen = std::collections::HashSet::new();
        for (i, a) in file.areas.iter_mut().enumerate() {
            let key = |k: &str| format!("area[{i}] ({}).{k}", a.id);
            let err = |k: String, why: String| ConfigError::Key {
                path: path.to_path_buf(),
                key: k,
                why,
            };
            if a.id.trim().is_empty() {
                return Err(err(format!("area[{i}].id"), "empty".into()));
            }
            if !seen.insert(a.id.clone()) {
                return Err(err(key("id"), "used by an earlier area".into()));
            }
            if a.furniture.trim().is_empty() {
                return Err(err(key("furniture"), "empty".into()));
            }
            if let TargetHeight::Metres(h) = a.target_height
                && !(h.is_finite() && (0.0..=3.0).contains(&h))
            {
                return Err(err(
                    key("target_height"),
                    format!("{h} m is outside [0, 3] m"),
                ));
            }
            if let Some(size) = a.size
                && !size.iter().all(|v| *v > 0.0 && *v <= MAP_MAX_M)
            {
                return Err(err(
                    key("size"),
                    format!("{size:?} m: each extent must be in (0, {MAP_MAX_M}] m"),
                ));
            }
            if let Some(c) = a.clearance
                && !(c.is_finite() && c > 0.0 && c <= MAP_MAX_M)
            {
                return Err(err(
                    key("clearance"),
                    format!("{c} m is outside (0, {MAP_MAX_M}] m (omit it for open above)"),
                ));
            }
            if let Some(r) = a.reach
                && !(r.is_finite() && (0.0..=MAP_MAX_M).contains(&r))
            {
                return Err(err(
                    key("reach"),
                    format!("{r} m is outside [0, {MAP_MAX_M}] m"),
                ));
            }
            if let Some([r, l]) = a.side_edges
                && !(r.is_finite()
                    && l.is_finite()
                    && (-MAP_MAX_M..=0.0).contains(&r)
                    && (0.0..=MAP_MAX_M).contains(&l))
            {
                return Err(err(
                    key("side_edges"),
                    format!(
                        "[{r}, {l}] m: the right edge must be in [-{MAP_MAX_M}, 0] m, the left in [0, {MAP_MAX_M}] m"
                    ),
                ));
            }
            if a.observation.is_none() && a.capture.is_none() {
                return Err(err(
                    key("observation"),
                    "an area needs an observation, a capture pose, or both".into(),
                ));
            }
            if let Some(o) = &mut a.observation {
                if !(o.camera_height.is_finite() && (0.0..=3.0).contains(&o.camera_height)) {
                    return Err(err(
                        key("observation.camera_height"),
                        format!("{} m is outside [0, 3] m", o.camera_height),
                    ));
                }
                if !(o.camera_angle.is_finite() && o.camera_angle.abs() <= std::f64::consts::PI) {
                    return Err(err(
                        key("observation.camera_angle"),
                        format!("{} rad is outside [-pi, pi]", o.camera_angle),
                    ));
                }
                if o.depth.is_relative() {
                    o.depth = base.join(&o.depth);
                }
                if !is_file(&o.depth) {
                    return Err(err(
                        key("observation.depth"),
                        format!("{} is not a file", o.depth.display()),
                    ));
                }
            }
            if let Some(p) = &a.pose
                && !(p.x.is_finite()
                    && p.y.is_finite()
                    && p.z.is_finite()
                    && !p.frame.trim().is_empty())
            {
                return Err(err(
                    key("pose"),
                    "x, y, z must be finite and frame non-empty".into(),
                ));
            }
            if let Some(c) = &a.capture
                && !(c.head_pan.is_finite() && c.head_tilt.is_finite())
            {
                return Err(err(
                    key("capture"),
                    "head_pan and head_tilt must be finite".into(),
                ));
            }
        }
        Ok(file)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<AreasFile, ConfigError> {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.png"), b"x").unwrap();
        let p = dir.path().join("areas.toml");
        std::fs::write(&p, text).unwrap();
        crate::config::load_areas(&p)
    }

    #[test]
    fn reads_both_kinds_of_area() {
        let f = load(
            "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = 0.7\n\
             observation = { depth = \"a.png\", camera_height = 1.0, camera_angle = -0.5 }\n\
             [[area]]\nid = \"s\"\nfurniture = \"shelf\"\ntarget_height = \"estimate\"\n\
             capture = { head_pan = 0.3, head_tilt = -0.4 }\n",
        )
        .unwrap();
        assert_eq!(f.areas.len(), 2);
        assert_eq!(f.areas[1].target_height, TargetHeight::Estimate);
        assert!(f.areas[0].observation.as_ref().unwrap().depth.is_absolute());
    }

    #[test]
    fn the_map_entry_needs_size_reach_and_a_known_kind() {
        let area = |furniture: &str, extra: &str| {
            load(&format!(
                "[[area]]\nid = \"t\"\nfurniture = \"{furniture}\"\ntarget_height = 0.7\n{extra}\
                 capture = {{ head_pan = 0.0, head_tilt = 0.0 }}\n"
            ))
            .unwrap()
            .areas
            .remove(0)
        };
        let m = area(
            "Shelf",
            "size = [0.3, 0.8]\nclearance = 0.35\nreach = 0.15\n",
        )
        .map()
        .unwrap();
        assert_eq!(m.furniture, FurnitureKind::Shelf);
        assert_eq!(m.size_m, [0.3, 0.8]);
        assert_eq!(m.clearance_m, 0.35);
        // Open above when no clearance is given.
        let m = area("table", "size = [0.5, 0.6]\nreach = 0.25\n")
            .map()
            .unwrap();
        assert!(m.clearance_m.is_infinite());
        assert_eq!(m.side_edges_m, None);
        let m = area(
            "table",
            "size = [0.5, 0.6]\nreach = 0.25\nside_edges = [-0.9, 0.3]\n",
        )
        .map()
        .unwrap();
        assert_eq!(m.side_edges_m, Some([-0.9, 0.3]));
        assert!(area("table", "size = [0.5, 0.6]\n").map().is_none());
        assert!(
            area("counter", "size = [0.5, 0.6]\nreach = 0.25\n")
                .map()
                .is_none()
        );
    }

    #[test]
    fn errors_name_the_key() {
        let cases = [
            (
                "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = \"high\"\n",
                "estimate",
            ),
            (
                "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = 0.7\n",
                "area[0] (t).observation",
            ),
            (
                "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = 9.0\ncapture = { head_pan = 0.0, head_tilt = 0.0 }\n",
                "target_height",
            ),
            (
                "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = 0.7\n\
                 observation = { depth = \"missing.png\", camera_height = 1.0, camera_angle = -0.5 }\n",
                "observation.depth",
            ),
            ("[[area]]\nid = \"t\"\nfurnitur = \"table\"\n", "furnitur"),
            (
                "[[area]]\nid = \"t\"\nfurniture = \"a\"\ntarget_height = 0.7\ncapture = { head_pan = 0.0, head_tilt = 0.0 }\n\
                 [[area]]\nid = \"t\"\nfurniture = \"a\"\ntarget_height = 0.7\ncapture = { head_pan = 0.0, head_tilt = 0.0 }\n",
                "earlier area",
            ),
            (
                "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = 0.7\nsize = [0.5, -1.0]\ncapture = { head_pan = 0.0, head_tilt = 0.0 }\n",
                "area[0] (t).size",
            ),
            (
                "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = 0.7\nclearance = 0.0\ncapture = { head_pan = 0.0, head_tilt = 0.0 }\n",
                "area[0] (t).clearance",
            ),
            (
                "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = 0.7\nreach = nan\ncapture = { head_pan = 0.0, head_tilt = 0.0 }\n",
                "area[0] (t).reach",
            ),
            (
                "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = 0.7\nside_edges = [0.2, 0.3]\ncapture = { head_pan = 0.0, head_tilt = 0.0 }\n",
                "area[0] (t).side_edges",
            ),
        ];
        for (text, want) in cases {
            let e = load(text).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("areas.toml"), "{want}: {e}");
        }
        // No areas is not a start-up error: the node runs and says so in every answer.
        assert!(load("").unwrap().areas.is_empty());
    }
}
