//! Writing rosbag2 directories with MCAP storage, and what a bag is made of (its
//! topics, messages and metadata), which the reader shares.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use super::BagError;

/// A topic of a bag, as `metadata.yaml` lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    pub name: String,
    pub type_name: String,
    pub serialization_format: String,
    /// The YAML list of offered QoS profiles ("[]" when none were recorded).
    pub offered_qos_profiles: String,
    pub message_count: u64,
}

/// One message: topic index into [`BagInfo::topics`], receive time (ns since the
/// epoch) and its CDR bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct RawMessage {
    pub topic: usize,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// What `ros2 bag info` prints.
#[derive(Debug, Clone, PartialEq)]
pub struct BagInfo {
    pub dir: PathBuf,
    pub storage: String,
    pub files: Vec<PathBuf>,
    pub start_ns: u64,
    pub duration_ns: u64,
    pub message_count: u64,
    pub topics: Vec<TopicInfo>,
    pub ros_distro: String,
    /// `custom_data` of metadata.yaml (version 6 and later): string keys and values.
    pub custom_data: BTreeMap<String, String>,
}

impl std::fmt::Display for BagInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let size: u64 = self
            .files
            .iter()
            .filter_map(|p| std::fs::metadata(self.dir.join(p)).ok())
            .map(|m| m.len())
            .sum();
        writeln!(
            f,
            "Files:             {}",
            self.files
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )?;
        writeln!(f, "Bag size:          {:.1} KiB", size as f64 / 1024.0)?;
        writeln!(f, "Storage id:        {}", self.storage)?;
        writeln!(f, "ROS distro:        {}", self.ros_distro)?;
        writeln!(
            f,
            "Duration:          {:.9}s",
            self.duration_ns as f64 * 1e-9
        )?;
        // Whole nanoseconds: an f64 of seconds since the epoch cannot hold them.
        let secs = |ns: u64| format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000);
        writeln!(
            f,
            "Start:             {} (s since the epoch)",
            secs(self.start_ns)
        )?;
        writeln!(
            f,
            "End:               {}",
            secs(self.start_ns.saturating_add(self.duration_ns))
        )?;
        writeln!(f, "Messages:          {}", self.message_count)?;
        write!(f, "Topic information:")?;
        for (i, t) in self.topics.iter().enumerate() {
            let lead = if i == 0 { " " } else { "\n                   " };
            write!(
                f,
                "{lead}Topic: {} | Type: {} | Count: {} | Serialization Format: {}",
                t.name, t.type_name, t.message_count, t.serialization_format
            )?;
        }
        writeln!(f)
    }
}

/// Writes a bag directory: one MCAP file, then `metadata.yaml` on [`finish`].
pub struct BagWriter {
    dir: PathBuf,
    file: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<(TopicInfo, u16)>,
    start: Option<u64>,
    end: u64,
    custom_data: BTreeMap<String, String>,
}

impl BagWriter {
    /// Creates `dir`, which must not exist (as `ros2 bag record -o` refuses), with
    /// chunks of 4 MiB.
    pub fn create(dir: &Path) -> Result<Self, BagError> {
        Self::create_with_chunks(dir, 4 << 20)
    }

    /// As [`Self::create`] with chunks of about `chunk_bytes` (uncompressed).
    pub fn create_with_chunks(dir: &Path, chunk_bytes: u64) -> Result<Self, BagError> {
        Self::create_compressed(dir, chunk_bytes, Some(mcap::Compression::Zstd))
    }

    /// As [`Self::create_with_chunks`] with another chunk compression (rosbag2 writes
    /// zstd, lz4 or none).
    pub fn create_compressed(
        dir: &Path,
        chunk_bytes: u64,
        compression: Option<mcap::Compression>,
    ) -> Result<Self, BagError> {
        if dir.exists() {
            return Err(BagError::Usage {
                path: dir.to_path_buf(),
                why: "already exists".into(),
            });
        }
        let io = |error| BagError::Io {
            path: dir.to_path_buf(),
            error,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        let stem = dir
            .file_name()
            .map_or("bag".to_string(), |n| n.to_string_lossy().into_owned());
        let file = PathBuf::from(format!("{stem}_0.mcap"));
        let f = File::create(dir.join(&file)).map_err(io)?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("mmcgan {}", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .chunk_size(Some(chunk_bytes.max(1024)))
            .create(BufWriter::new(f))
            .map_err(|error| BagError::McapWrite {
                path: dir.join(&file),
                error,
            })?;
        Ok(Self {
            dir: dir.to_path_buf(),
            file,
            writer: Some(writer),
            topics: Vec::new(),
            start: None,
            end: 0,
            custom_data: BTreeMap::new(),
        })
    }

    /// Sets a `custom_data` entry of metadata.yaml.
    pub fn set_custom_data(&mut self, key: &str, value: &str) {
        self.custom_data.insert(key.into(), value.into());
    }

    /// The writer's error, named by its file (a function of the paths alone, so it
    /// can be built while the writer is borrowed).
    fn mcap_err(dir: &Path, file: &Path) -> impl FnOnce(mcap::McapError) -> BagError {
        let path = dir.join(file);
        move |error| BagError::McapWrite { path, error }
    }

    /// Adds a topic of a type [`super::schemas::schema`] knows; returns its index.
    pub fn add_topic(
        &mut self,
        name: &str,
        type_name: &str,
        offered_qos_profiles: &str,
    ) -> Result<usize, BagError> {
        let text = super::schemas::schema(type_name).ok_or_else(|| BagError::Usage {
            path: self.dir.clone(),
            why: format!("no message definition for type {type_name}"),
        })?;
        self.add_topic_with(name, type_name, offered_qos_profiles, &text)
    }

    /// Adds a topic of any type; one the project has no definition for gets an empty
    /// schema text (as a recorder that could not look the type up).
    pub fn add_topic_any(
        &mut self,
        name: &str,
        type_name: &str,
        offered_qos_profiles: &str,
    ) -> Result<usize, BagError> {
        let text = super::schemas::schema(type_name).unwrap_or_default();
        self.add_topic_with(name, type_name, offered_qos_profiles, &text)
    }

    fn add_topic_with(
        &mut self,
        name: &str,
        type_name: &str,
        offered_qos_profiles: &str,
        text: &str,
    ) -> Result<usize, BagError> {
        // Only `finish`, which takes `self`, takes the writer out.
        let w = self.writer.as_mut().expect("open until finish");
        let schema = w
            .add_schema(type_name, "ros2msg", text.as_bytes())
            .map_err(Self::mcap_err(&self.dir, &self.file))?;
        // The channel's QoS must equal metadata.yaml's, or rosbags' reader yields no
        // messages (../shared/FIELD-NOTES.md).
        let meta = BTreeMap::from([(
            "offered_qos_profiles".to_string(),
            offered_qos_profiles.to_string(),
        )]);
        let channel = w
            .add_channel(schema, name, "cdr", &meta)
            .map_err(Self::mcap_err(&self.dir, &self.file))?;
        self.topics.push((
            TopicInfo {
                name: name.into(),
                type_name: type_name.into(),
                serialization_format: "cdr".into(),
                offered_qos_profiles: offered_qos_profiles.into(),
                message_count: 0,
            },
            channel,
        ));
        Ok(self.topics.len() - 1)
    }

    pub fn write(&mut self, topic: usize, log_time_ns: u64, cdr: &[u8]) -> Result<(), BagError> {
        let Some((info, channel)) = self.topics.get_mut(topic) else {
            return Err(BagError::Usage {
                path: self.dir.clone(),
                why: format!("no topic {topic}"),
            });
        };
        let header = mcap::records::MessageHeader {
            channel_id: *channel,
            sequence: info.message_count as u32,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        info.message_count += 1;
        self.start = Some(self.start.map_or(log_time_ns, |s| s.min(log_time_ns)));
        self.end = self.end.max(log_time_ns);
        // Only `finish`, which takes `self`, takes the writer out.
        let w = self.writer.as_mut().expect("open until finish");
        w.write_to_known_channel(&header, cdr)
            .map_err(Self::mcap_err(&self.dir, &self.file))
    }

    /// Closes the MCAP file and writes `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagInfo, BagError> {
        // Set in `create`, taken only here.
        let mut w = self.writer.take().expect("open until finish");
        w.finish().map_err(Self::mcap_err(&self.dir, &self.file))?;
        drop(w);
        let start = self.start.unwrap_or(0);
        let info = BagInfo {
            dir: self.dir.clone(),
            storage: "mcap".into(),
            files: vec![self.file.clone()],
            start_ns: start,
            duration_ns: self.end.saturating_sub(start),
            message_count: self.topics.iter().map(|(t, _)| t.message_count).sum(),
            topics: self.topics.iter().map(|(t, _)| t.clone()).collect(),
            ros_distro: "jazzy".into(),
            custom_data: self.custom_data.clone(),
        };
        std::fs::write(self.dir.join("metadata.yaml"), metadata_yaml(&info)).map_err(|error| {
            BagError::Io {
                path: self.dir.join("metadata.yaml"),
                error,
            }
        })?;
        Ok(info)
    }
}

fn metadata_yaml(b: &BagInfo) -> String {
    let file = b.files[0].display();
    let mut s = format!(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: {}\n  duration:\n    nanoseconds: {}\n  \
         starting_time:\n    nanoseconds_since_epoch: {}\n  message_count: {}\n  topics_with_message_count:\n",
        b.storage, b.duration_ns, b.start_ns, b.message_count
    );
    for t in &b.topics {
        s += &format!(
            "    - topic_metadata:\n        name: {}\n        type: {}\n        serialization_format: {}\n        \
             offered_qos_profiles: {}\n        type_description_hash: \"\"\n      message_count: {}\n",
            t.name, t.type_name, t.serialization_format, t.offered_qos_profiles, t.message_count
        );
    }
    s += &format!(
        "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    - {file}\n  files:\n    - path: {file}\n      \
         starting_time:\n        nanoseconds_since_epoch: {}\n      duration:\n        nanoseconds: {}\n      message_count: {}\n  \
         custom_data:",
        b.start_ns, b.duration_ns, b.message_count
    );
    if b.custom_data.is_empty() {
        s += " ~\n";
    } else {
        s.push('\n');
        for (k, v) in &b.custom_data {
            // JSON strings are YAML double-quoted scalars.
            let q = |x: &str| serde_json::to_string(x).unwrap_or_default();
            s += &format!("    {}: {}\n", q(k), q(v));
        }
    }
    s += &format!("  ros_distro: {}\n", b.ros_distro);
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::BagReader;
    use crate::interfaces::cdr;

    #[test]
    fn round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("b");
        let mut w = BagWriter::create(&bag).unwrap();
        let t = w
            .add_topic("/instruction", "std_msgs/msg/String", "[]")
            .unwrap();
        let h = w
            .add_topic("/camera_height", "std_msgs/msg/Float64", "[]")
            .unwrap();
        for i in 0..5u64 {
            w.write(
                t,
                1_000 + i,
                &cdr::encode(&format!("put it away {i}")).unwrap(),
            )
            .unwrap();
        }
        w.write(h, 999, &cdr::encode(&1.25f64).unwrap()).unwrap();
        assert!(w.add_topic("/x", "foo_msgs/msg/Bar", "[]").is_err());
        let info = w.finish().unwrap();
        assert_eq!(
            (info.message_count, info.start_ns, info.duration_ns),
            (6, 999, 5)
        );
        assert!(BagWriter::create(&bag).is_err());
        let r = BagReader::open(&bag).unwrap();
        assert_eq!(r.info, info);
        let m = r.messages().unwrap();
        assert_eq!(m.len(), 6);
        assert_eq!(m[0].topic, h);
        assert_eq!(cdr::decode::<f64>(&m[0].data).unwrap(), 1.25);
        assert_eq!(cdr::decode::<String>(&m[5].data).unwrap(), "put it away 4");
        assert!(
            info.to_string()
                .contains("Topic: /instruction | Type: std_msgs/msg/String | Count: 5")
        );
        // A truncated MCAP file, a missing file, a count that disagrees.
        let f = bag.join(&info.files[0]);
        let bytes = std::fs::read(&f).unwrap();
        std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
        let e = BagReader::open(&bag)
            .unwrap()
            .messages()
            .unwrap_err()
            .to_string();
        assert!(e.contains("b_0.mcap"), "{e}");
        std::fs::remove_file(&f).unwrap();
        let e = BagReader::open(&bag).err().unwrap().to_string();
        assert!(e.contains("missing"), "{e}");
        std::fs::write(&f, &bytes).unwrap();
        let y = std::fs::read_to_string(bag.join("metadata.yaml")).unwrap();
        std::fs::write(
            bag.join("metadata.yaml"),
            y.replace("message_count: 5", "message_count: 7"),
        )
        .unwrap();
        let e = BagReader::open(&bag).err().unwrap().to_string();
        assert!(e.contains("counts add up to 8"), "{e}");
        std::fs::write(
            bag.join("metadata.yaml"),
            y.replace("message_count: 5", "message_count: 7")
                .replace("message_count: 6", "message_count: 8"),
        )
        .unwrap();
        let e = BagReader::open(&bag)
            .unwrap()
            .messages()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("7 messages in metadata.yaml, 5 were read from the files"),
            "{e}"
        );
    }
}
