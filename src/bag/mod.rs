//! rosbag2 bags as Jazzy writes them: a directory with `metadata.yaml` (version 9)
//! and MCAP files (profile "ros2", schemas "ros2msg", CDR messages).

pub mod cdr;
pub mod mcap_bag;
pub mod schemas;

pub use mcap_bag::{BagError, BagInfo, BagReader, BagWriter, RawMessage, TopicInfo};
