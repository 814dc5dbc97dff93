//! rosbag2 bags as Jazzy writes them: a directory with `metadata.yaml` (version 9)
//! and MCAP files (profile "ros2", schemas "ros2msg", CDR messages).

pub mod expected;
pub mod mcap_bag;
pub mod qos;
pub mod reader;
pub mod schemas;

use std::path::PathBuf;

pub use mcap_bag::{BagInfo, BagWriter, RawMessage, TopicInfo};
pub use reader::{BagReader, OnDamage, ReadSummary};

/// What went wrong with a bag. Variants that wrap a library's error hold it and print
/// it in their own message (not also as `source()`, as in `crate::error`); `why`
/// fields describe what this code found wrong in a file that read.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: metadata.yaml: {why}")]
    Metadata { path: PathBuf, why: String },
    /// Damage or a limit met in an MCAP file that read.
    #[error("{path}: MCAP: {why}")]
    Mcap { path: PathBuf, why: String },
    /// The MCAP writer failed.
    #[error("{path}: MCAP: {error}")]
    McapWrite {
        path: PathBuf,
        error: mcap::McapError,
    },
    /// The SQLite3 library failed on `at` (a table, a row).
    #[error("{path}: SQLite3: {at}: {error}")]
    Sqlite {
        path: PathBuf,
        at: String,
        error: rusqlite::Error,
    },
    /// A SQLite3 file that read holds what metadata.yaml contradicts.
    #[error("{path}: SQLite3: {why}")]
    SqliteContent { path: PathBuf, why: String },
    #[error("{path}: {why}")]
    Mismatch { path: PathBuf, why: String },
    #[error("bag {path}: {why}")]
    Usage { path: PathBuf, why: String },
}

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
