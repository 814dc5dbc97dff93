//! The candidate areas file (`config/areas.toml`): which areas the robot chooses
//! among, and for each a pre-collected observation, a head pose for live capture, or
//! both.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("areas file {path}: {why}")]
    Read { path: PathBuf, why: String },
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
    /// Reads and checks the file; observation paths become absolute. Every error names
    /// the file and the key.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
            path: path.to_path_buf(),
            why: e.to_string(),
        })?;
        let mut file: AreasFile = toml::from_str(&text).map_err(|e| ConfigError::Read {
            path: path.to_path_buf(),
            why: e.to_string(),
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
                if !o.depth.is_file() {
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
        AreasFile::load(&p)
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
        ];
        for (text, want) in cases {
            let e = load(text).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("areas.toml"), "{want}: {e}");
        }
        // No areas is not a start-up error: the node runs and says so in every answer.
        assert!(load("").unwrap().areas.is_empty());
    }
}
