//! Reading rosbag2 directories: `metadata.yaml` (versions 4 to 9), then MCAP files
//! (Jazzy's default) or SQLite3 files (`.db3`, Humble's default).
//!
//! Messages come out in receive-time order, streamed: an MCAP file is read chunk by
//! chunk and a message is released once no later chunk can hold an earlier one (the
//! chunk headers give each chunk's first log time), so memory stays near one chunk
//! for the bags rosbag2 writes, whose chunks follow each other in time.
//!
//! Damage (a cut file, a chunk whose CRC does not match, a record that does not
//! parse) either stops the read with an error naming the file, the record and how
//! many messages were read, or, with [`OnDamage::Skip`], is noted and the read goes
//! on with the next readable record. Either way the messages read are counted per
//! topic against `metadata.yaml`, so nothing is dropped silently.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::io::Read as _;
use std::path::{Path, PathBuf};

use yaml_rust2::{Yaml, YamlLoader};

use super::BagError;
use super::mcap_bag::{BagInfo, RawMessage, TopicInfo};

/// What to do when part of a bag cannot be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnDamage {
    /// Stop with an error that says where and how much was read.
    #[default]
    Stop,
    /// Note the damage, skip the unreadable record and go on.
    Skip,
}

/// What a read delivered.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReadSummary {
    /// Messages delivered per topic (index into [`BagInfo::topics`]).
    pub per_topic: Vec<u64>,
    /// One line per damaged record or disagreeing count (only with [`OnDamage::Skip`]).
    pub damage: Vec<String>,
}

impl ReadSummary {
    pub fn read(&self) -> u64 {
        self.per_topic.iter().sum()
    }
    pub fn complete(&self) -> bool {
        self.damage.is_empty()
    }
}

/// A bag directory, its metadata read and checked; the messages are read on demand.
pub struct BagReader {
    pub info: BagInfo,
    pub limits: ReadLimits,
}

/// What one read may hold in memory: a bag is input like any other, so its claimed
/// sizes are checked before they size an allocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// A chunk claiming more bytes uncompressed is refused (damage).
    pub max_chunk_bytes: u64,
    /// The reorder buffer holds at most this many message bytes; past it the oldest
    /// are released before their order is proven (counted; an error when strict).
    pub max_reorder_bytes: u64,
    /// An MCAP file without its end magic (still being written) is read into memory,
    /// not mapped, up to this size.
    pub max_incomplete_file_bytes: u64,
}

impl Default for ReadLimits {
    /// 256 MiB chunks (rosbag2 writes 768 KiB, our bags 64 MiB) and 1 GiB of
    /// reordering: a few chunks of depth frames.
    fn default() -> Self {
        Self {
            max_chunk_bytes: 256 << 20,
            max_reorder_bytes: 1 << 30,
            max_incomplete_file_bytes: 1 << 30,
        }
    }
}

/// metadata.yaml larger than this is not a bag's (a 1000-topic bag's is under 1 MiB).
const MAX_METADATA_BYTES: u64 = 16 << 20;

const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

impl BagReader {
    /// Reads and checks `metadata.yaml`; the files it lists must exist.
    pub fn open(dir: &Path) -> Result<Self, BagError> {
        let mpath = dir.join("metadata.yaml");
        let bad = |why: String| BagError::Metadata {
            path: dir.to_path_buf(),
            why,
        };
        let io = |error| BagError::Io {
            path: mpath.clone(),
            error,
        };
        let size = std::fs::metadata(&mpath).map_err(io)?.len();
        if size > MAX_METADATA_BYTES {
            return Err(bad(format!(
                "metadata.yaml is {size} bytes, more than {MAX_METADATA_BYTES}: not a rosbag2 metadata file"
            )));
        }
        let text = std::fs::read_to_string(&mpath).map_err(io)?;
        let docs = YamlLoader::load_from_str(&text).map_err(|e| bad(e.to_string()))?;
        let root = docs
            .first()
            .map(|d| &d["rosbag2_bagfile_information"])
            .ok_or_else(|| bad("empty".into()))?;
        if root.is_badvalue() {
            return Err(bad("no rosbag2_bagfile_information".into()));
        }
        let int = |y: &Yaml, what: &str| {
            y.as_i64()
                .filter(|v| *v >= 0)
                .map(|v| v as u64)
                .ok_or_else(|| bad(format!("{what} is missing or not a non-negative integer")))
        };
        let version = int(&root["version"], "version")?;
        if !(4..=9).contains(&version) {
            return Err(bad(format!(
                "version {version}: this reader knows versions 4 to 9 (Foxy to Jazzy)"
            )));
        }
        let storage = root["storage_identifier"]
            .as_str()
            .unwrap_or("")
            .to_string();
        if storage != "mcap" && storage != "sqlite3" {
            return Err(bad(format!(
                "storage_identifier {storage:?}: only mcap and sqlite3 bags are read"
            )));
        }
        let compression = root["compression_format"].as_str().unwrap_or("");
        if !compression.is_empty() {
            return Err(bad(format!(
                "compression_format {compression:?}: whole-file compressed bags are not read \
                 (decompress the files first, or record with storage-level compression)"
            )));
        }
        let mut topics = Vec::new();
        for t in root["topics_with_message_count"]
            .as_vec()
            .ok_or_else(|| bad("topics_with_message_count is not a list".into()))?
        {
            let m = &t["topic_metadata"];
            let s = |k: &str| {
                m[k].as_str()
                    .map(str::to_string)
                    .ok_or_else(|| bad(format!("topic_metadata.{k} missing")))
            };
            // Version 9 lists QoS profiles; version 8 and older kept a YAML string.
            let qos = match &m["offered_qos_profiles"] {
                Yaml::String(q) => q.clone(),
                Yaml::BadValue => "[]".into(),
                other => flow(other),
            };
            let name = s("name")?;
            if topics.iter().any(|t: &TopicInfo| t.name == name) {
                return Err(bad(format!("topic {name} is listed twice")));
            }
            topics.push(TopicInfo {
                name,
                type_name: s("type")?,
                serialization_format: s("serialization_format")?,
                offered_qos_profiles: qos,
                message_count: int(&t["message_count"], "message_count")?,
            });
        }
        let files: Vec<PathBuf> = root["relative_file_paths"]
            .as_vec()
            .ok_or_else(|| bad("relative_file_paths is not a list".into()))?
            .iter()
            .map(|p| {
                p.as_str()
                    .map(PathBuf::from)
                    .ok_or_else(|| bad("a relative file path is not a string".into()))
            })
            .collect::<Result<_, _>>()?;
        if files.is_empty() {
            return Err(bad("relative_file_paths is empty".into()));
        }
        for f in &files {
            if f.is_absolute() || f.components().any(|c| c == std::path::Component::ParentDir) {
                return Err(bad(format!(
                    "relative file path {} leaves the bag directory",
                    f.display()
                )));
            }
            if !dir.join(f).is_file() {
                return Err(BagError::Mismatch {
                    path: dir.join(f),
                    why: "listed in metadata.yaml but missing".into(),
                });
            }
        }
        let message_count = int(&root["message_count"], "message_count")?;
        let listed: u64 = topics.iter().map(|t| t.message_count).sum();
        if listed != message_count {
            return Err(bad(format!(
                "message_count {message_count} but the topics' counts add up to {listed}"
            )));
        }
        let mut custom_data = BTreeMap::new();
        if let Some(h) = root["custom_data"].as_hash() {
            for (k, v) in h {
                if let (Some(k), Some(v)) = (k.as_str(), v.as_str()) {
                    custom_data.insert(k.to_string(), v.to_string());
                }
            }
        }
        Ok(Self {
            info: BagInfo {
                dir: dir.to_path_buf(),
                storage,
                files,
                start_ns: int(
                    &root["starting_time"]["nanoseconds_since_epoch"],
                    "starting_time",
                )?,
                duration_ns: int(&root["duration"]["nanoseconds"], "duration")?,
                message_count,
                topics,
                ros_distro: root["ros_distro"].as_str().unwrap_or("").to_string(),
                custom_data,
            },
            limits: ReadLimits::default(),
        })
    }

    /// Every message, strictly: any damage or count that disagrees with
    /// `metadata.yaml` is an error. Holds the whole bag in memory; [`Self::for_each`]
    /// streams.
    pub fn messages(&self) -> Result<Vec<RawMessage>, BagError> {
        let mut out = Vec::new();
        self.for_each(OnDamage::Stop, |m| {
            out.push(m);
            Ok::<(), BagError>(())
        })?;
        Ok(out)
    }

    /// Streams every message to `f`, file by file in `metadata.yaml`'s order and in
    /// log-time order within a file (ties in file order).
    pub fn for_each<E: From<BagError>>(
        &self,
        on_damage: OnDamage,
        mut f: impl FnMut(RawMessage) -> Result<(), E>,
    ) -> Result<ReadSummary, E> {
        let mut summary = ReadSummary {
            per_topic: vec![0; self.info.topics.len()],
            damage: Vec::new(),
        };
        for file in &self.info.files {
            let path = self.info.dir.join(file);
            let mut emit = |m: RawMessage| {
                summary.per_topic[m.topic] += 1;
                f(m)
            };
            let mut damage = Vec::new();
            match self.info.storage.as_str() {
                "sqlite3" => read_sqlite(&path, &self.info.topics, &mut emit)?,
                _ => read_mcap(
                    &path,
                    &self.info.topics,
                    self.limits,
                    on_damage,
                    &mut damage,
                    &mut emit,
                )?,
            }
            summary.damage.extend(damage);
        }
        for (t, n) in self.info.topics.iter().zip(&summary.per_topic) {
            if *n != t.message_count {
                let why = format!(
                    "{} has {} messages in metadata.yaml, {n} were read from the files",
                    t.name, t.message_count
                );
                if on_damage == OnDamage::Stop {
                    return Err(BagError::Mismatch {
                        path: self.info.dir.join("metadata.yaml"),
                        why,
                    }
                    .into());
                }
                summary.damage.push(why);
            }
        }
        Ok(summary)
    }
}

/// A YAML value on one line in flow style, so that a writer can put it after a key
/// in metadata.yaml and in an MCAP channel alike.
fn flow(y: &Yaml) -> String {
    match y {
        Yaml::Array(a) => format!("[{}]", a.iter().map(flow).collect::<Vec<_>>().join(", ")),
        Yaml::Hash(h) => format!(
            "{{{}}}",
            h.iter()
                .map(|(k, v)| format!("{}: {}", flow(k), flow(v)))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Yaml::String(s) => {
            let plain = !s.is_empty()
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.' || c == '-')
                && s.parse::<f64>().is_err()
                && !matches!(s.as_str(), "true" | "false" | "null" | "~");
            if plain {
                s.clone()
            } else {
                serde_json::to_string(s).unwrap_or_default()
            }
        }
        Yaml::Integer(i) => i.to_string(),
        Yaml::Real(r) => r.clone(),
        Yaml::Boolean(b) => b.to_string(),
        _ => "null".into(),
    }
}

/// A message waiting in the reorder buffer: ordered by log time, then by position in
/// the file.
struct Pending {
    log_time: u64,
    order: u64,
    msg: RawMessage,
}
impl PartialEq for Pending {
    fn eq(&self, o: &Self) -> bool {
        (self.log_time, self.order) == (o.log_time, o.order)
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Pending {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        (self.log_time, self.order).cmp(&(o.log_time, o.order))
    }
}

/// Per-file state of the MCAP walk: channels seen and the reorder buffer.
struct McapWalk<'a> {
    path: &'a Path,
    topics: &'a [TopicInfo],
    channels: HashMap<u16, usize>,
    heap: BinaryHeap<Reverse<Pending>>,
    /// Message bytes in `heap`.
    held: u64,
    /// Messages released early by [`ReadLimits::max_reorder_bytes`].
    forced: u64,
    order: u64,
    read: u64,
}

impl McapWalk<'_> {
    fn err(&self, why: String) -> BagError {
        BagError::Mcap {
            path: self.path.to_path_buf(),
            why: format!(
                "{why} ({} messages read from this file before it)",
                self.read
            ),
        }
    }

    /// Releases buffered messages older than `watermark` (all with `None`).
    fn release<E>(
        &mut self,
        watermark: Option<u64>,
        f: &mut impl FnMut(RawMessage) -> Result<(), E>,
    ) -> Result<(), E> {
        while let Some(Reverse(p)) = self.heap.peek() {
            if watermark.is_some_and(|w| p.log_time >= w) {
                break;
            }
            let Some(Reverse(p)) = self.heap.pop() else {
                break;
            };
            self.read += 1;
            self.held -= p.msg.data.len() as u64;
            f(p.msg)?;
        }
        Ok(())
    }

    /// Releases the oldest messages while the buffer holds more than `max` bytes
    /// (down to half of it, so that a long run of them does not release one by one).
    fn release_over<E>(
        &mut self,
        max: u64,
        f: &mut impl FnMut(RawMessage) -> Result<(), E>,
    ) -> Result<(), E> {
        if self.held <= max {
            return Ok(());
        }
        while self.held > max / 2 {
            let Some(Reverse(p)) = self.heap.pop() else {
                break;
            };
            self.read += 1;
            self.forced += 1;
            self.held -= p.msg.data.len() as u64;
            f(p.msg)?;
        }
        Ok(())
    }

    /// Handles one record (top level or inside a chunk); `at` names it in errors.
    fn record(&mut self, op: u8, body: &[u8], at: &str) -> Result<(), String> {
        match op {
            0x04 => match mcap::parse_record(op, body) {
                Ok(mcap::records::Record::Channel(c)) => {
                    let t = self
                        .topics
                        .iter()
                        .position(|t| t.name == c.topic)
                        .ok_or_else(|| {
                            format!("{at}: channel {} is not in metadata.yaml", c.topic)
                        })?;
                    if c.message_encoding != "cdr" {
                        return Err(format!(
                            "{at}: channel {} has message encoding {:?}, not cdr",
                            c.topic, c.message_encoding
                        ));
                    }
                    self.channels.insert(c.id, t);
                    Ok(())
                }
                Ok(_) => Ok(()),
                Err(e) => Err(format!("{at}: channel record: {e}")),
            },
            0x05 => {
                if body.len() < 22 {
                    return Err(format!("{at}: message record of {} bytes", body.len()));
                }
                let channel = u16::from_le_bytes([body[0], body[1]]);
                let log_time = u64::from_le_bytes(body[6..14].try_into().unwrap_or_default());
                let topic = *self.channels.get(&channel).ok_or_else(|| {
                    format!("{at}: message on channel {channel}, which no channel record defined")
                })?;
                self.order += 1;
                self.held += (body.len() - 22) as u64;
                self.heap.push(Reverse(Pending {
                    log_time,
                    order: self.order,
                    msg: RawMessage {
                        topic,
                        log_time_ns: log_time,
                        data: body[22..].to_vec(),
                    },
                }));
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

/// Walks the records of `data` (a file's data section or a chunk's records) from
/// `start`, calling `each(op, body, offset)` until it returns false or the data ends.
/// A record that runs past the end is an error: nothing after it can be found.
fn records<'a>(
    data: &'a [u8],
    start: usize,
    mut each: impl FnMut(u8, &'a [u8], usize) -> Result<bool, String>,
) -> Result<(), String> {
    let mut pos = start;
    while pos < data.len() {
        if data.len() - pos < 9 {
            return Err(format!(
                "cut at byte {pos}: {} bytes left, a record header needs 9",
                data.len() - pos
            ));
        }
        let op = data[pos];
        let len = u64::from_le_bytes(data[pos + 1..pos + 9].try_into().unwrap_or_default());
        let left = (data.len() - pos - 9) as u64;
        if len > left {
            return Err(format!(
                "cut at byte {pos}: record {} claims {len} bytes, only {left} follow",
                op_name(op)
            ));
        }
        let body = &data[pos + 9..pos + 9 + len as usize];
        if !each(op, body, pos)? {
            return Ok(());
        }
        pos += 9 + len as usize;
    }
    Ok(())
}

fn op_name(op: u8) -> String {
    let n = match op {
        0x01 => "header",
        0x02 => "footer",
        0x03 => "schema",
        0x04 => "channel",
        0x05 => "message",
        0x06 => "chunk",
        0x07 => "message index",
        0x08 => "chunk index",
        0x09 => "attachment",
        0x0A => "attachment index",
        0x0B => "statistics",
        0x0C => "metadata",
        0x0D => "metadata index",
        0x0E => "summary offset",
        0x0F => "data end",
        _ => "unknown",
    };
    format!("{n} (0x{op:02x})")
}

fn decompress_chunk(
    h: &mcap::records::ChunkHeader,
    data: &[u8],
    max: u64,
) -> Result<Vec<u8>, String> {
    if h.uncompressed_size > max {
        return Err(format!(
            "claims {} bytes uncompressed, more than the reader's cap of {max}",
            h.uncompressed_size
        ));
    }
    // Both decoders stop at the size the header claims (checked above): a chunk that
    // inflates further is caught below without having been held.
    let out = match h.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, h.uncompressed_size as usize)
            .map_err(|e| format!("zstd: {e}"))?,
        "lz4" => {
            let mut out = Vec::with_capacity(h.uncompressed_size as usize);
            lz4::Decoder::new(data)
                .and_then(|d| d.take(h.uncompressed_size + 1).read_to_end(&mut out))
                .map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => return Err(format!("compression {other:?} is not supported")),
    };
    if out.len() as u64 != h.uncompressed_size {
        return Err(format!(
            "decompressed to {} bytes, the header says {}",
            out.len(),
            h.uncompressed_size
        ));
    }
    if h.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&out);
        if crc != h.uncompressed_crc {
            return Err(format!(
                "CRC mismatch (stored {:08x}, computed {crc:08x})",
                h.uncompressed_crc
            ));
        }
    }
    Ok(out)
}

/// An MCAP file's bytes: mapped when the file is complete, read when it is not.
enum Bytes {
    Mapped(memmap2::Mmap),
    Read(Vec<u8>),
}

enum Held {
    Io(std::io::Error),
    TooBig(String),
}

/// A file that ends with the MCAP magic was closed by its writer and is mapped. One
/// that does not is still being written (or was cut): its writer may still change it,
/// and a mapping of a file that shrinks under it ends the process with SIGBUS, so it
/// is read into memory instead, up to [`ReadLimits::max_incomplete_file_bytes`].
fn hold_mcap(path: &Path, limits: ReadLimits) -> Result<Bytes, Held> {
    use std::io::{Seek, SeekFrom};
    let mut file = std::fs::File::open(path).map_err(Held::Io)?;
    let len = file.metadata().map_err(Held::Io)?.len();
    let mut tail = [0u8; 8];
    let complete = len >= 16
        && file.seek(SeekFrom::End(-8)).is_ok()
        && file.read_exact(&mut tail).is_ok()
        && &tail == MCAP_MAGIC;
    if complete {
        // SAFETY: read only, and the file is complete: its writer closed it (the end
        // magic is the last thing written), so nothing changes it while it is read.
        return unsafe { memmap2::Mmap::map(&file) }
            .map(Bytes::Mapped)
            .map_err(Held::Io);
    }
    if len > limits.max_incomplete_file_bytes {
        return Err(Held::TooBig(format!(
            "the file has no MCAP end magic (still being written, or cut) and is {len} bytes, more than the {} read into memory for such files; wait until the recording ends (or `ros2 bag reindex` a cut one)",
            limits.max_incomplete_file_bytes
        )));
    }
    file.seek(SeekFrom::Start(0)).map_err(Held::Io)?;
    let mut v = Vec::with_capacity(len as usize);
    // The file may still grow while it is read: the cap holds for what is read.
    file.take(limits.max_incomplete_file_bytes)
        .read_to_end(&mut v)
        .map_err(Held::Io)?;
    Ok(Bytes::Read(v))
}

fn read_mcap<E: From<BagError>>(
    path: &Path,
    topics: &[TopicInfo],
    limits: ReadLimits,
    on_damage: OnDamage,
    damage: &mut Vec<String>,
    f: &mut impl FnMut(RawMessage) -> Result<(), E>,
) -> Result<(), E> {
    let io = |error| BagError::Io {
        path: path.to_path_buf(),
        error,
    };
    let held = hold_mcap(path, limits).map_err(|e| match e {
        Held::Io(e) => io(e),
        Held::TooBig(why) => BagError::Mcap {
            path: path.to_path_buf(),
            why,
        },
    })?;
    let buf: &[u8] = match &held {
        Bytes::Mapped(m) => m,
        Bytes::Read(v) => v,
    };
    // Each chunk's first log time, in file order (a cheap pass over record headers):
    // a message may be released once no chunk still to come starts before it.
    // The summary section after the data repeats every channel record: taking them
    // first means a damaged chunk that held a channel's definition does not make
    // every later message of that channel unreadable.
    let mut starts = Vec::new();
    let mut summary_channels = Vec::new();
    let mut in_summary = false;
    let _ = records(buf, 8.min(buf.len()), |op, body, pos| {
        match op {
            0x06 if !in_summary && body.len() >= 8 => {
                starts.push(u64::from_le_bytes(body[..8].try_into().unwrap_or_default()));
            }
            0x0F => in_summary = true,
            0x04 if in_summary => summary_channels.push((pos, body)),
            0x02 => return Ok(false),
            _ => {}
        }
        Ok(true)
    });
    let mut later_min = vec![u64::MAX; starts.len() + 1];
    for i in (0..starts.len()).rev() {
        later_min[i] = later_min[i + 1].min(starts[i]);
    }
    let mut chunk_no = 0usize;
    let mut w = McapWalk {
        path,
        topics,
        channels: HashMap::new(),
        heap: BinaryHeap::new(),
        held: 0,
        forced: 0,
        order: 0,
        read: 0,
    };
    for (pos, body) in summary_channels {
        // A bad summary record is not fatal: the data section defines channels too.
        if let Err(e) = w.record(0x04, body, &format!("summary channel record at byte {pos}")) {
            damage.push(format!("{}: {e}", path.display()));
        }
    }
    if buf.len() < 8 || &buf[..8] != MCAP_MAGIC {
        return Err(w
            .err("not an MCAP file (no magic at the start)".into())
            .into());
    }
    let mut user_err: Option<E> = None;
    let mut ended = false;
    let mut skipped = 0usize;
    let walk = records(buf, 8, |op, body, pos| {
        let at = format!("{} record at byte {pos}", op_name(op));
        let result = match op {
            0x06 => {
                let parsed = match mcap::parse_record(op, body) {
                    Ok(mcap::records::Record::Chunk { header, data }) => Ok((header, data)),
                    Ok(_) => Err(format!("{at}: not a chunk")),
                    Err(e) => Err(format!("{at}: {e}")),
                };
                chunk_no += 1;
                let watermark = later_min.get(chunk_no - 1).copied().unwrap_or(0);
                parsed.and_then(|(h, data)| {
                    // Nothing in this chunk or a later one is older than the watermark.
                    if let Err(e) = w.release(Some(watermark.min(h.message_start_time)), f) {
                        user_err = Some(e);
                        return Ok(());
                    }
                    let inner =
                        decompress_chunk(&h, &data, limits.max_chunk_bytes).map_err(|e| {
                            format!(
                                "{at} (log times {:.3} to {:.3} s): {e}",
                                h.message_start_time as f64 * 1e-9,
                                h.message_end_time as f64 * 1e-9
                            )
                        })?;
                    records(&inner, 0, |op, body, p| {
                        w.record(op, body, &format!("inner {} at {p}", op_name(op)))
                            .map(|()| true)
                    })
                    .map_err(|e| format!("{at}: {e}"))
                })
            }
            0x05 => {
                // Unchunked messages come in write order: release what is older than
                // this one and than every chunk still to come.
                if body.len() >= 14 {
                    let t = u64::from_le_bytes(body[6..14].try_into().unwrap_or_default())
                        .min(later_min.get(chunk_no).copied().unwrap_or(0));
                    if let Err(e) = w.release(Some(t), f) {
                        user_err = Some(e);
                        return Ok(false);
                    }
                }
                w.record(op, body, &at)
            }
            0x0F => {
                ended = true;
                return Ok(false);
            }
            _ => w.record(op, body, &at),
        };
        // A chunk header whose start time lies (0, say) would hold every later
        // message back; memory stays bounded, and strict reads stop.
        if w.held > limits.max_reorder_bytes {
            if on_damage == OnDamage::Stop {
                return Err(format!(
                    "{at}: more than {} bytes of messages wait for an earlier chunk (a chunk header's start time is wrong?)",
                    limits.max_reorder_bytes
                ));
            }
            if let Err(e) = w.release_over(limits.max_reorder_bytes, f) {
                user_err = Some(e);
            }
        }
        if user_err.is_some() {
            return Ok(false);
        }
        match result {
            Ok(()) => Ok(true),
            Err(e) if on_damage == OnDamage::Skip => {
                // The first few in full; then only counted, so a badly damaged file
                // does not bury the summary.
                if skipped < 20 {
                    damage.push(format!("{}: {e}; skipped", path.display()));
                }
                skipped += 1;
                Ok(true)
            }
            Err(e) => Err(e),
        }
    });
    if skipped > 20 {
        damage.push(format!(
            "{}: {} more damaged records skipped",
            path.display(),
            skipped - 20
        ));
    }
    if let Some(e) = user_err {
        return Err(e);
    }
    if let Err(e) = walk {
        // Whatever was read before the damage is still delivered when skipping.
        if on_damage == OnDamage::Stop {
            return Err(w.err(e).into());
        }
        damage.push(format!(
            "{}: {e}; the rest of the file is unreadable",
            path.display()
        ));
    } else if !ended || buf.len() < 16 || &buf[buf.len() - 8..] != MCAP_MAGIC {
        let e = if ended {
            "the file does not end with the MCAP magic: its summary or footer is cut off \
             (the messages before it were all read)"
        } else {
            "the file ends without a data-end record (cut short?)"
        }
        .to_string();
        if on_damage == OnDamage::Stop {
            return Err(w.err(e).into());
        }
        damage.push(format!("{}: {e}", path.display()));
    }
    if w.forced > 0 {
        damage.push(format!(
            "{}: {} messages released before their log-time order was proven (over {} bytes waited for an earlier chunk; a chunk header's start time is wrong?)",
            path.display(),
            w.forced,
            limits.max_reorder_bytes
        ));
    }
    w.release(None, f)
}

fn read_sqlite<E: From<BagError>>(
    path: &Path,
    topics: &[TopicInfo],
    f: &mut impl FnMut(RawMessage) -> Result<(), E>,
) -> Result<(), E> {
    let err = |why: String| BagError::SqliteContent {
        path: path.to_path_buf(),
        why,
    };
    let lib = |at: String| {
        move |error| BagError::Sqlite {
            path: path.to_path_buf(),
            at,
            error,
        }
    };
    let db = rusqlite::Connection::open_with_flags(
        path,
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(lib("opening".into()))?;
    let mut ids: HashMap<i64, usize> = HashMap::new();
    {
        let mut q = db
            .prepare("SELECT id, name, type, serialization_format FROM topics")
            .map_err(lib("topics table".into()))?;
        let rows = q
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(lib("topics table".into()))?;
        for row in rows {
            let (id, name, ty, format) = row.map_err(lib("topics table".into()))?;
            let t = topics
                .iter()
                .position(|t| t.name == name)
                .ok_or_else(|| err(format!("topic {name} ({ty}) is not in metadata.yaml")))?;
            if topics[t].type_name != ty || format != "cdr" {
                return Err(err(format!(
                    "topic {name} is {ty} in {format} here, {} in {} in metadata.yaml",
                    topics[t].type_name, topics[t].serialization_format
                ))
                .into());
            }
            ids.insert(id, t);
        }
    }
    let mut q = db
        .prepare("SELECT id, topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(lib("messages table".into()))?;
    let mut rows = q.query([]).map_err(lib("messages table".into()))?;
    let mut read = 0u64;
    loop {
        let row = match rows.next() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) => return Err(lib(format!("messages table after {read} rows"))(e).into()),
        };
        let get = || -> rusqlite::Result<(i64, i64, i64, Vec<u8>)> {
            Ok((row.get(0)?, row.get(1)?, row.get(2)?, row.get(3)?))
        };
        let (id, topic_id, stamp, data) =
            get().map_err(lib(format!("messages row after {read} rows")))?;
        let topic = *ids.get(&topic_id).ok_or_else(|| {
            err(format!(
                "message id {id} names topic id {topic_id}, which the topics table lacks"
            ))
        })?;
        read += 1;
        f(RawMessage {
            topic,
            log_time_ns: stamp.max(0) as u64,
            data,
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::BagWriter;
    use crate::interfaces::cdr;

    /// A bag of `n` strings in small chunks (about five messages each), written in
    /// reverse time order within each group of three.
    fn bag(dir: &Path, n: u64) -> PathBuf {
        let p = dir.join("b");
        let mut w = BagWriter::create_with_chunks(&p, 200).unwrap();
        let t = w.add_topic("/s", "std_msgs/msg/String", "[]").unwrap();
        for i in 0..n {
            let time = 1_000 + (i / 3) * 3 + (2 - i % 3);
            w.write(
                t,
                time,
                &cdr::encode(&format!("message number {i:04}")).unwrap(),
            )
            .unwrap();
        }
        w.finish().unwrap();
        p
    }

    /// (offset, op) of the top-level records of an MCAP file.
    fn layout(buf: &[u8]) -> Vec<(usize, u8)> {
        let mut out = Vec::new();
        records(buf, 8, |op, _, pos| {
            out.push((pos, op));
            Ok(op != 0x0F)
        })
        .unwrap();
        out
    }

    fn read(p: &Path, on: OnDamage) -> Result<(Vec<u64>, ReadSummary), BagError> {
        let r = BagReader::open(p)?;
        let mut times = Vec::new();
        let s = r.for_each(on, |m| {
            times.push(m.log_time_ns);
            Ok::<(), BagError>(())
        })?;
        Ok((times, s))
    }

    #[test]
    fn ordered_streaming_and_damage() {
        let dir = tempfile::tempdir().unwrap();
        let p = bag(dir.path(), 60);
        let (times, s) = read(&p, OnDamage::Stop).unwrap();
        assert_eq!(times.len(), 60);
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "log-time order");
        assert!(s.complete());
        let file = p.join("b_0.mcap");
        let good = std::fs::read(&file).unwrap();
        let chunks: Vec<usize> = layout(&good)
            .into_iter()
            .filter(|(_, op)| *op == 0x06)
            .map(|(pos, _)| pos)
            .collect();
        assert!(chunks.len() >= 3, "{} chunks", chunks.len());

        // A flipped byte in the second chunk's compressed data.
        let mut bad = good.clone();
        let at = chunks[1] + 9 + 60;
        bad[at] ^= 0x5A;
        std::fs::write(&file, &bad).unwrap();
        let e = read(&p, OnDamage::Stop).unwrap_err().to_string();
        assert!(
            e.contains("b_0.mcap") && e.contains("chunk (0x06) record at byte"),
            "{e}"
        );
        assert!(e.contains("messages read from this file before it"), "{e}");
        let (times, s) = read(&p, OnDamage::Skip).unwrap();
        assert!(times.len() < 60 && times.len() >= 20, "{}", times.len());
        assert!(
            s.damage.iter().any(|d| d.contains("skipped")),
            "{:?}",
            s.damage
        );
        assert!(
            s.damage.iter().any(|d| d.contains(&format!(
                "60 messages in metadata.yaml, {} were read",
                times.len()
            ))),
            "{:?}",
            s.damage
        );

        // The first chunk, which defines the channel, unreadable: the summary's copy
        // of the channel record keeps the later chunks readable.
        let mut bad = good.clone();
        bad[chunks[0] + 9 + 60] ^= 0x5A;
        std::fs::write(&file, &bad).unwrap();
        let (times, s) = read(&p, OnDamage::Skip).unwrap();
        assert!(times.len() >= 20, "{} read, {:?}", times.len(), s.damage);
        assert!(
            !s.damage.iter().any(|d| d.contains("no channel record")),
            "{:?}",
            s.damage
        );

        // A chunk whose stored CRC does not match its (intact) records.
        let mut bad = good.clone();
        bad[chunks[0] + 9 + 24] ^= 0x01;
        std::fs::write(&file, &bad).unwrap();
        let e = read(&p, OnDamage::Stop).unwrap_err().to_string();
        assert!(e.contains("CRC mismatch (stored"), "{e}");

        // Cut in the middle of the third chunk.
        std::fs::write(&file, &good[..chunks[2] + 40]).unwrap();
        let e = read(&p, OnDamage::Stop).unwrap_err().to_string();
        assert!(e.contains("cut at byte") && e.contains("b_0.mcap"), "{e}");
        let (times, s) = read(&p, OnDamage::Skip).unwrap();
        assert!(!times.is_empty() && times.len() < 60);
        assert!(
            s.damage.iter().any(|d| d.contains("unreadable")),
            "{:?}",
            s.damage
        );

        // Not an MCAP file at all.
        std::fs::write(&file, b"hello, this is not a bag").unwrap();
        let e = read(&p, OnDamage::Skip).unwrap_err().to_string();
        assert!(e.contains("not an MCAP file"), "{e}");
    }

    /// Issue 12: a chunk's claimed size is capped before it sizes an allocation; an
    /// lz4 chunk that inflates past its claim is stopped there, not read to its end;
    /// a chunk header whose start time lies cannot make the reorder buffer hold the
    /// whole file.
    #[test]
    fn claimed_sizes_and_start_times_are_bounded() {
        let dir = tempfile::tempdir().unwrap();
        let p = bag(dir.path(), 60);
        let mut r = BagReader::open(&p).unwrap();
        r.limits.max_chunk_bytes = 100;
        let e = r.messages().unwrap_err().to_string();
        assert!(e.contains("more than the reader's cap of 100"), "{e}");

        // The last chunk claims to start at time 0: every earlier message waits for it.
        let file = p.join("b_0.mcap");
        let mut buf = std::fs::read(&file).unwrap();
        let last = layout(&buf)
            .into_iter()
            .rev()
            .find(|(_, op)| *op == 0x06)
            .map(|(pos, _)| pos)
            .unwrap();
        buf[last + 9..last + 17].copy_from_slice(&0u64.to_le_bytes());
        std::fs::write(&file, &buf).unwrap();
        // Within the default limits that is only a delay: all of it, in order.
        let (times, s) = read(&p, OnDamage::Stop).unwrap();
        assert_eq!(times.len(), 60);
        assert!(times.windows(2).all(|w| w[0] <= w[1]) && s.complete());
        let mut r = BagReader::open(&p).unwrap();
        r.limits.max_reorder_bytes = 300;
        let e = r.messages().unwrap_err().to_string();
        assert!(e.contains("wait for an earlier chunk"), "{e}");
        let mut n = 0;
        let s = r
            .for_each(OnDamage::Skip, |_| {
                n += 1;
                Ok::<(), BagError>(())
            })
            .unwrap();
        assert_eq!(n, 60);
        assert!(
            s.damage.iter().any(|d| d.contains("released before")),
            "{:?}",
            s.damage
        );

        // lz4: 100 kB of one repeated letter in one chunk, whose header then claims 100
        // bytes uncompressed.
        let q = dir.path().join("z");
        let mut w =
            BagWriter::create_compressed(&q, 1 << 20, Some(mcap::Compression::Lz4)).unwrap();
        let t = w.add_topic("/s", "std_msgs/msg/String", "[]").unwrap();
        w.write(t, 1, &cdr::encode(&"a".repeat(100_000)).unwrap())
            .unwrap();
        w.finish().unwrap();
        let file = q.join("z_0.mcap");
        let mut buf = std::fs::read(&file).unwrap();
        let chunk = layout(&buf)
            .into_iter()
            .find(|(_, op)| *op == 0x06)
            .unwrap()
            .0;
        buf[chunk + 9 + 16..chunk + 9 + 24].copy_from_slice(&100u64.to_le_bytes());
        std::fs::write(&file, &buf).unwrap();
        let e = BagReader::open(&q)
            .unwrap()
            .messages()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("decompressed to 101 bytes, the header says 100"),
            "{e}"
        );
    }

    /// Issue 12: a bag still being written (no end magic yet) is read, not mapped, so
    /// its writer changing the file under the reader cannot end the process with
    /// SIGBUS (a mapping of a file that shrinks does). Here the file is cut to a
    /// third, then emptied while its messages are delivered.
    #[test]
    fn a_bag_being_written_is_not_mapped() {
        let dir = tempfile::tempdir().unwrap();
        let p = bag(dir.path(), 60);
        let file = p.join("b_0.mcap");
        let good = std::fs::read(&file).unwrap();
        std::fs::write(&file, &good[..good.len() / 3]).unwrap();
        let r = BagReader::open(&p).unwrap();
        let mut n = 0;
        let s = r
            .for_each(OnDamage::Skip, |_| {
                if n == 0 {
                    std::fs::File::create(&file).unwrap();
                }
                n += 1;
                Ok::<(), BagError>(())
            })
            .unwrap();
        assert!(n > 0 && n < 60, "{n}");
        assert!(!s.complete());
        // Over the cap for such files: a clear error, not a read.
        std::fs::write(&file, &good[..good.len() / 3]).unwrap();
        let mut r = BagReader::open(&p).unwrap();
        r.limits.max_incomplete_file_bytes = 100;
        let e = r.messages().unwrap_err().to_string();
        assert!(e.contains("still being written"), "{e}");
    }

    /// A Humble-style bag: metadata.yaml version 5 and a .db3 with rosbag2's tables.
    #[test]
    fn sqlite3_bags() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h");
        std::fs::create_dir(&p).unwrap();
        let db = rusqlite::Connection::open(p.join("h_0.db3")).unwrap();
        db.execute_batch(
            "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, \
             serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
             CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, \
             timestamp INTEGER NOT NULL, data BLOB NOT NULL);
             INSERT INTO topics VALUES(1, '/instruction', 'std_msgs/msg/String', 'cdr', '');",
        )
        .unwrap();
        for (i, t) in [(1, 30), (2, 10), (3, 20)] {
            db.execute(
                "INSERT INTO messages VALUES(?1, 1, ?2, ?3)",
                rusqlite::params![i, t, cdr::encode(&format!("m{i}")).unwrap()],
            )
            .unwrap();
        }
        drop(db);
        let meta = |count: u64| {
            format!(
                "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n  \
                 relative_file_paths:\n    - h_0.db3\n  duration:\n    nanoseconds: 20\n  \
                 starting_time:\n    nanoseconds_since_epoch: 10\n  message_count: {count}\n  \
                 topics_with_message_count:\n    - topic_metadata:\n        name: /instruction\n        \
                 type: std_msgs/msg/String\n        serialization_format: cdr\n        \
                 offered_qos_profiles: \"- history: 3\\n  depth: 0\\n  reliability: 1\\n\"\n      \
                 message_count: {count}\n  compression_format: \"\"\n  compression_mode: \"\"\n"
            )
        };
        std::fs::write(p.join("metadata.yaml"), meta(3)).unwrap();
        let r = BagReader::open(&p).unwrap();
        let m = r.messages().unwrap();
        let texts: Vec<String> = m.iter().map(|m| cdr::decode(&m.data).unwrap()).collect();
        assert_eq!(texts, ["m2", "m3", "m1"]);
        assert_eq!(m[0].log_time_ns, 10);
        std::fs::write(p.join("metadata.yaml"), meta(4)).unwrap();
        let e = BagReader::open(&p)
            .unwrap()
            .messages()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("4 messages in metadata.yaml, 3 were read"),
            "{e}"
        );
        std::fs::write(p.join("h_0.db3"), b"not a database, just bytes of text").unwrap();
        let e = BagReader::open(&p)
            .unwrap()
            .messages()
            .unwrap_err()
            .to_string();
        assert!(e.contains("h_0.db3") && e.contains("SQLite3"), "{e}");
    }
}
