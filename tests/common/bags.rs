//! Building bags in tests and benches: topics are added on first use with their type
//! (and the QoS the builder offers), messages are CDR-encoded and written at a log time.
//! Included by path where `tests/common/mod.rs` is not (`benches/replay.rs`).

#![allow(dead_code)] // each test binary uses its own subset

use std::path::Path;

use mmcgan::bag::{BagInfo, BagWriter};
use mmcgan::interfaces::cdr;
use mmcgan::interfaces::msgs::JointState;

/// The node's depth topic in the root namespace.
pub const DEPTH: &str = "/head_rgbd_sensor/depth_registered/image_rect_raw";
pub const IMAGE: &str = "sensor_msgs/msg/Image";
pub const JOINT_STATE: &str = "sensor_msgs/msg/JointState";
pub const STRING: &str = "std_msgs/msg/String";

/// Log time of second 0 of a test bag, in ns (1,000 s: nonzero, so an off-by-origin
/// error shows).
pub const ORIGIN_NS: u64 = 1_000_000_000_000;

/// The log time `s` seconds after [`ORIGIN_NS`].
pub fn at(s: f64) -> u64 {
    ORIGIN_NS + (s * 1e9).round() as u64
}

/// The three joints the node reads, as the HSR publishes them.
pub fn hsr_joints(arm_lift: f64, head_pan: f64, head_tilt: f64) -> JointState {
    JointState {
        name: vec![
            "arm_lift_joint".into(),
            "head_pan_joint".into(),
            "head_tilt_joint".into(),
        ],
        position: vec![arm_lift, head_pan, head_tilt],
        ..JointState::default()
    }
}

pub struct BagBuilder {
    w: BagWriter,
    topics: Vec<(String, usize)>,
    qos: String,
}

impl BagBuilder {
    /// A new MCAP bag at `dir`; topics offer no recorded QoS (`[]`).
    pub fn create(dir: &Path) -> Self {
        Self {
            w: BagWriter::create(dir).expect("create the bag"),
            topics: Vec::new(),
            qos: "[]".into(),
        }
    }

    /// Topics added from now on offer this QoS (`mmcgan::bag::qos::offered_yaml`).
    pub fn offering(mut self, qos_yaml: String) -> Self {
        self.qos = qos_yaml;
        self
    }

    /// The topic's index, added on first use. A type the project has no definition
    /// for is added with an empty schema, as a recorder that could not look it up.
    pub fn topic(&mut self, name: &str, type_name: &str) -> usize {
        if let Some((_, i)) = self.topics.iter().find(|(n, _)| n == name) {
            return *i;
        }
        let i = self
            .w
            .add_topic_any(name, type_name, &self.qos)
            .expect("add the topic");
        self.topics.push((name.to_string(), i));
        i
    }

    /// Writes `msg` on `topic` (of `type_name`) at `log_ns`.
    pub fn message<T: serde::Serialize>(
        &mut self,
        topic: &str,
        type_name: &str,
        log_ns: u64,
        msg: &T,
    ) -> &mut Self {
        let bytes = cdr::encode(msg).expect("encode");
        self.raw(topic, type_name, log_ns, &bytes)
    }

    /// Writes CDR bytes as they are (garbage included) on `topic` at `log_ns`.
    pub fn raw(&mut self, topic: &str, type_name: &str, log_ns: u64, cdr: &[u8]) -> &mut Self {
        let t = self.topic(topic, type_name);
        self.w.write(t, log_ns, cdr).expect("write");
        self
    }

    /// A `std_msgs/String` on `topic`.
    pub fn string(&mut self, topic: &str, log_ns: u64, text: &str) -> &mut Self {
        self.message(topic, STRING, log_ns, &text.to_string())
    }

    pub fn set_custom_data(&mut self, key: &str, value: &str) -> &mut Self {
        self.w.set_custom_data(key, value);
        self
    }

    pub fn finish(self) -> BagInfo {
        self.w.finish().expect("finish the bag")
    }
}
