//! rosbag2 bags as Jazzy writes them: a directory with `metadata.yaml` (version 9)
//! and MCAP files (profile "ros2", schemas "ros2msg", CDR messages).

pub mod expected;
pub mod mcap_bag;
pub mod qos;
pub mod reader;
pub mod schemas;

pub use mcap_bag::{BagError, BagInfo, BagWriter, RawMessage, TopicInfo};
pub use reader::{BagReader, OnDamage, ReadSummary};

/// A `--remap` of the bag tools that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RemapError {
    #[error("--remap {0:?}: expected FROM:=TO")]
    NoSeparator(String),
    #[error(
        "--remap {0:?}: both names must be absolute topic names, e.g. /hsrb/joint_states:=/joint_states"
    )]
    NotAbsolute(String),
    #[error("--remap: {0} is remapped twice")]
    Twice(String),
}

/// Parses `FROM:=TO` topic remappings (absolute names) for the bag tools.
pub fn parse_remaps(
    args: &[String],
) -> Result<std::collections::HashMap<String, String>, RemapError> {
    let mut out = std::collections::HashMap::new();
    for a in args {
        let Some((from, to)) = a.split_once(":=") else {
            return Err(RemapError::NoSeparator(a.clone()));
        };
        if !from.starts_with('/') || !to.starts_with('/') || from.len() < 2 || to.len() < 2 {
            return Err(RemapError::NotAbsolute(a.clone()));
        }
        if out.insert(from.to_string(), to.to_string()).is_some() {
            return Err(RemapError::Twice(from.to_string()));
        }
    }
    Ok(out)
}
