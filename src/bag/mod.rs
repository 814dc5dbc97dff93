//! rosbag2 bags as Jazzy writes them: a directory with `metadata.yaml` (version 9)
//! and MCAP files (profile "ros2", schemas "ros2msg", CDR messages).

pub mod cdr;
pub mod mcap_bag;
pub mod qos;
pub mod reader;
pub mod schemas;
pub mod synth;

pub use mcap_bag::{BagError, BagInfo, BagWriter, RawMessage, TopicInfo};
pub use reader::{BagReader, OnDamage, ReadSummary};
