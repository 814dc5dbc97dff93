//! The node's own messages (package `mmcgan_msgs`, `msg/` at the top of the
//! repository), as serde structs in the `.msg` field order so that their CDR is what a
//! rosidl-generated C++ or Python type reads. Standard types come from
//! ros2-interfaces-jazzy.

use serde::{Deserialize, Serialize};

pub use ros2_interfaces_jazzy::builtin_interfaces::msg::Time;
pub use ros2_interfaces_jazzy::diagnostic_msgs::msg::{
    DiagnosticArray, DiagnosticStatus, KeyValue,
};
pub use ros2_interfaces_jazzy::rosgraph_msgs::msg::Clock;
pub use ros2_interfaces_jazzy::sensor_msgs::msg::JointState;
pub use ros2_interfaces_jazzy::std_msgs::msg::{ColorRGBA, Float64, Header};

/// sensor_msgs/Image, field for field as ros2-interfaces-jazzy's, except that `data`
/// goes through serde as bytes ([`byte_seq`]): the CDR of `uint8[]` is a length and
/// the bytes, and the derived `Vec<u8>` path visits a 640x480 16-bit frame's 614,400
/// bytes one by one (most of a frame's decode time). The node's DDS subscription
/// and the bag replay both decode with this type, so they are one decoder.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    #[serde(with = "byte_seq")]
    pub data: Vec<u8>,
}

/// The optical frame the HSR's head Xtion stamps its registered depth with.
pub const XTION_DEPTH_FRAME: &str = "head_rgbd_sensor_rgb_frame";

impl Image {
    /// The `16UC1` message of a depth image (millimetres, little-endian, rows packed),
    /// stamped `stamp` s in the Xtion's depth frame, as the HSR's driver publishes it.
    pub fn depth_16uc1(img: &crate::depth::DepthImage, stamp: f64) -> Self {
        Self {
            header: Header {
                stamp: time_from_secs(stamp),
                frame_id: XTION_DEPTH_FRAME.into(),
            },
            height: img.height,
            width: img.width,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: img.width * 2,
            data: img.data.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
}

/// A `uint8[]` field as serde bytes: one copy with the CDR (de)serializer (the same
/// wire form as a sequence of u8), and still a sequence for formats without bytes.
pub mod byte_seq {
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        struct Bytes;
        impl<'de> Visitor<'de> for Bytes {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a byte sequence")
            }
            fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
                Ok(v.to_vec())
            }
            fn visit_byte_buf<E: Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
                Ok(v)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Vec<u8>, A::Error> {
                // The hint is the peer's claim: capped so it cannot size an allocation.
                let mut v = Vec::with_capacity(a.size_hint().unwrap_or(0).min(1 << 20));
                while let Some(b) = a.next_element()? {
                    v.push(b);
                }
                Ok(v)
            }
        }
        d.deserialize_byte_buf(Bytes)
    }
}
pub use ros2_interfaces_jazzy::visualization_msgs::msg::{Marker, MarkerArray};

/// The ROS package the messages belong to (the DDS type name is
/// `mmcgan_msgs::msg::dds_::TargetAreaLikelihoodArray_`).
pub const PACKAGE: &str = "mmcgan_msgs";

/// `msg/TargetAreaLikelihood.msg`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TargetAreaLikelihood {
    pub area_id: String,
    pub furniture: String,
    pub probabilities: [f32; 4],
    pub binarised_score: f32,
    pub predicted_class: u8,
    pub rank: u32,
    pub observation_stamp: Time,
    pub live_capture: bool,
    pub camera_height: f64,
    pub camera_height_source: u8,
    pub target_height: f64,
    pub target_height_source: u8,
    pub camera_angle: f64,
    pub camera_angle_source: u8,
}

impl TargetAreaLikelihood {
    pub const SOURCE_CONFIGURED: u8 = 0;
    pub const SOURCE_MEASURED: u8 = 1;
    pub const SOURCE_DERIVED: u8 = 2;
    pub const SOURCE_ESTIMATED: u8 = 3;
}

/// `msg/UnscoredArea.msg`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct UnscoredArea {
    pub area_id: String,
    pub furniture: String,
    pub reason: u8,
    pub message: String,
}

impl UnscoredArea {
    pub const REASON_NO_OBSERVATION: u8 = 0;
    pub const REASON_BAD_OBSERVATION: u8 = 1;
}

/// `msg/TargetAreaLikelihoodArray.msg`: the answer to one instruction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TargetAreaLikelihoodArray {
    pub header: Header,
    pub sequence: u64,
    pub instruction: String,
    pub context: String,
    pub context_defaulted: bool,
    pub unknown_words: Vec<String>,
    pub status: u8,
    pub message: String,
    pub areas: Vec<TargetAreaLikelihood>,
    pub unscored: Vec<UnscoredArea>,
    pub latency_ms: f32,
}

impl TargetAreaLikelihoodArray {
    pub const STATUS_OK: u8 = 0;
    pub const STATUS_PARTIAL: u8 = 1;
    pub const STATUS_ERROR: u8 = 2;

    pub fn status_name(&self) -> &'static str {
        match self.status {
            Self::STATUS_OK => "ok",
            Self::STATUS_PARTIAL => "partial",
            _ => "error",
        }
    }
}

/// mmcgan_msgs/srv/RankAreas request (`msg/srv/RankAreas.srv`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RankAreasRequest {
    pub instruction: String,
    /// For this request only; empty: the node's current context.
    pub context: String,
}

/// mmcgan_msgs/srv/RankAreas response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RankAreasResponse {
    pub answer: TargetAreaLikelihoodArray,
}

/// A `builtin_interfaces/Time` from seconds (negative or non-finite: zero).
pub fn time_from_secs(t: f64) -> Time {
    if !t.is_finite() || t <= 0.0 {
        return Time::default();
    }
    let sec = t.floor();
    let nanosec = (((t - sec) * 1e9).round() as u32).min(999_999_999);
    Time {
        sec: sec.min(f64::from(i32::MAX)) as i32,
        nanosec,
    }
}

pub fn secs_of(t: &Time) -> f64 {
    f64::from(t.sec) + f64::from(t.nanosec) * 1e-9
}

impl TargetAreaLikelihoodArray {
    /// The answer without what depends on timing (header stamp, latency, observation
    /// stamps), with probabilities and angles as integers in units of 1e-4 and lengths
    /// in units of 0.1 mm (integers, so a JSON round trip cannot move them): what two
    /// runs over the same bag must agree on, offline or live.
    pub fn comparable(&self) -> serde_json::Value {
        let r = |x: f64, q: f64| (x / q).round() as i64;
        let areas: Vec<serde_json::Value> = self
            .areas
            .iter()
            .map(|a| {
                serde_json::json!({
                    "area_id": a.area_id,
                    "furniture": a.furniture,
                    "rank": a.rank,
                    "predicted_class": a.predicted_class,
                    "probabilities": a.probabilities.map(|p| r(f64::from(p), 1e-4)),
                    "live_capture": a.live_capture,
                    "camera_height": r(a.camera_height, 1e-4),
                    "camera_height_source": a.camera_height_source,
                    "target_height": r(a.target_height, 1e-4),
                    "target_height_source": a.target_height_source,
                    "camera_angle": r(a.camera_angle, 1e-4),
                    "camera_angle_source": a.camera_angle_source,
                })
            })
            .collect();
        serde_json::json!({
            "sequence": self.sequence,
            "instruction": self.instruction,
            "context": self.context,
            "context_defaulted": self.context_defaulted,
            "unknown_words": self.unknown_words,
            "status": self.status,
            "message": self.message,
            "areas": areas,
            "unscored": self.unscored.iter().map(|u| serde_json::json!({
                "area_id": u.area_id, "reason": u.reason, "message": u.message,
            })).collect::<Vec<_>>(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Field names and types of a `.msg` file, constants and comments left out.
    fn msg_fields(text: &str) -> Vec<(String, String)> {
        text.lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty() && !l.contains('='))
            .map(|l| {
                let mut it = l.split_whitespace();
                (
                    it.next().unwrap_or("").to_string(),
                    it.next().unwrap_or("").to_string(),
                )
            })
            .collect()
    }

    fn msg_constants(text: &str) -> Vec<(String, u8)> {
        text.lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| l.contains('='))
            .map(|l| {
                let (lhs, v) = l.split_once('=').unwrap();
                let name = lhs.split_whitespace().nth(1).unwrap().to_string();
                (name, v.trim().parse().unwrap())
            })
            .collect()
    }

    fn read(name: &str) -> String {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("msg/msg")
            .join(name);
        std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    }

    // The wire format is the field order; a field renamed, moved or retyped in one
    // place and not the other breaks every C++ and Python subscriber.
    #[test]
    fn rust_structs_follow_the_msg_files() {
        let cases: [(&str, &[(&str, &str)]); 3] = [
            (
                "TargetAreaLikelihood.msg",
                &[
                    ("string", "area_id"),
                    ("string", "furniture"),
                    ("float32[4]", "probabilities"),
                    ("float32", "binarised_score"),
                    ("uint8", "predicted_class"),
                    ("uint32", "rank"),
                    ("builtin_interfaces/Time", "observation_stamp"),
                    ("bool", "live_capture"),
                    ("float64", "camera_height"),
                    ("uint8", "camera_height_source"),
                    ("float64", "target_height"),
                    ("uint8", "target_height_source"),
                    ("float64", "camera_angle"),
                    ("uint8", "camera_angle_source"),
                ],
            ),
            (
                "UnscoredArea.msg",
                &[
                    ("string", "area_id"),
                    ("string", "furniture"),
                    ("uint8", "reason"),
                    ("string", "message"),
                ],
            ),
            (
                "TargetAreaLikelihoodArray.msg",
                &[
                    ("std_msgs/Header", "header"),
                    ("uint64", "sequence"),
                    ("string", "instruction"),
                    ("string", "context"),
                    ("bool", "context_defaulted"),
                    ("string[]", "unknown_words"),
                    ("uint8", "status"),
                    ("string", "message"),
                    ("TargetAreaLikelihood[]", "areas"),
                    ("UnscoredArea[]", "unscored"),
                    ("float32", "latency_ms"),
                ],
            ),
        ];
        for (file, want) in cases {
            let got = msg_fields(&read(file));
            let want: Vec<(String, String)> = want
                .iter()
                .map(|(t, n)| (t.to_string(), n.to_string()))
                .collect();
            assert_eq!(got, want, "{file}");
        }
        // The same order, from the Rust side: serde_json keeps a struct's field order
        // in its output text.
        let json = serde_json::to_string(&TargetAreaLikelihoodArray::default()).unwrap();
        let order = [
            "header",
            "sequence",
            "instruction",
            "context",
            "context_defaulted",
            "unknown_words",
            "status",
            "message",
            "areas",
            "unscored",
            "latency_ms",
        ];
        let pos: Vec<usize> = order
            .iter()
            .map(|k| json.find(&format!("\"{k}\"")).unwrap())
            .collect();
        assert!(pos.windows(2).all(|w| w[0] < w[1]), "{json}");
        let json = serde_json::to_string(&TargetAreaLikelihood::default()).unwrap();
        let names: Vec<String> = msg_fields(&read("TargetAreaLikelihood.msg"))
            .into_iter()
            .map(|(_, n)| n)
            .collect();
        let pos: Vec<usize> = names
            .iter()
            .map(|k| json.find(&format!("\"{k}\"")).unwrap())
            .collect();
        assert!(pos.windows(2).all(|w| w[0] < w[1]), "{json}");
    }

    #[test]
    fn constants_match_the_msg_files() {
        assert_eq!(
            msg_constants(&read("TargetAreaLikelihood.msg")),
            vec![
                (
                    "SOURCE_CONFIGURED".into(),
                    TargetAreaLikelihood::SOURCE_CONFIGURED
                ),
                (
                    "SOURCE_MEASURED".into(),
                    TargetAreaLikelihood::SOURCE_MEASURED
                ),
                (
                    "SOURCE_DERIVED".into(),
                    TargetAreaLikelihood::SOURCE_DERIVED
                ),
                (
                    "SOURCE_ESTIMATED".into(),
                    TargetAreaLikelihood::SOURCE_ESTIMATED
                ),
            ]
        );
        assert_eq!(
            msg_constants(&read("UnscoredArea.msg")),
            vec![
                (
                    "REASON_NO_OBSERVATION".into(),
                    UnscoredArea::REASON_NO_OBSERVATION
                ),
                (
                    "REASON_BAD_OBSERVATION".into(),
                    UnscoredArea::REASON_BAD_OBSERVATION
                ),
            ]
        );
        assert_eq!(
            msg_constants(&read("TargetAreaLikelihoodArray.msg")),
            vec![
                ("STATUS_OK".into(), TargetAreaLikelihoodArray::STATUS_OK),
                (
                    "STATUS_PARTIAL".into(),
                    TargetAreaLikelihoodArray::STATUS_PARTIAL
                ),
                (
                    "STATUS_ERROR".into(),
                    TargetAreaLikelihoodArray::STATUS_ERROR
                ),
            ]
        );
    }

    #[test]
    fn time_conversion() {
        let t = time_from_secs(12.25);
        assert_eq!((t.sec, t.nanosec), (12, 250_000_000));
        assert_eq!(time_from_secs(f64::NAN), Time::default());
        assert!((secs_of(&t) - 12.25).abs() < 1e-9);
    }
}
