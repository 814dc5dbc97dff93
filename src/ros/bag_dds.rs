//! Bags over DDS (`mmcgan bag play` and `mmcgan bag record`). Messages travel as raw
//! CDR (RustDDS writers and readers with a pass-through adapter), so any type in a
//! bag can be played and any type on the wire recorded, byte for byte, without
//! decoding.

use std::convert::Infallible;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime};

use futures::StreamExt;
use ros2_client::{MessageTypeName, QosProfile};
use rustdds::{QosPolicies, RepresentationIdentifier, TopicKind};

use crate::bag::qos::QosError;
use crate::bag::{BagError, BagReader, BagWriter, OnDamage, RemapError, qos};
use crate::interfaces::msgs::{Clock, time_from_secs};
use crate::ros::dds::{self, CLOCK, COMMANDS, DIAGNOSTICS, DdsError, SENSOR};

/// What `play` does (the flags of `mmcgan bag play`).
#[derive(Debug, Clone)]
pub struct PlayArgs {
    pub bag: std::path::PathBuf,
    /// Speed factor: 2 plays twice as fast.
    pub rate: f64,
    /// Publish /clock at this rate (Hz) from the bag's time.
    pub clock: Option<f64>,
    /// Repeat until stopped.
    pub loop_: bool,
    /// Play only these topics (all when empty).
    pub topics: Vec<String>,
    /// Seconds to wait for discovery before the first message.
    pub delay: f64,
    pub on_damage: OnDamage,
    /// Write every message's scheduled and actual send time here.
    pub timing: Option<std::path::PathBuf>,
    /// `FROM:=TO` topic renames.
    pub remap: Vec<String>,
}

/// What `record` does (the flags of `mmcgan bag record`).
#[derive(Debug, Clone)]
pub struct RecordArgs {
    pub out: std::path::PathBuf,
    /// `TOPIC` or `TOPIC:=pkg/msg/Type`.
    pub topics: Vec<String>,
    pub duration: Option<f64>,
    pub max_messages: Option<u64>,
}

/// A message as CDR bytes: the body after the 4-byte encapsulation header.
pub struct RawCdr {
    little_endian: bool,
    body: Vec<u8>,
}

impl std::fmt::Debug for RawCdr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} bytes of CDR", self.body.len())
    }
}

pub struct RawAdapter;

impl rustdds::no_key::SerializerAdapter<RawCdr> for RawAdapter {
    type Error = Infallible;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &RawCdr) -> Result<rustdds::bytes::Bytes, Infallible> {
        Ok(rustdds::bytes::Bytes::copy_from_slice(&value.body))
    }
}

#[derive(Clone)]
pub struct RawDecoder;

impl<'de> rustdds::no_key::Decode<'de, RawCdr> for RawDecoder {
    type Error = Infallible;
    fn decode_bytes(
        self,
        input: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawCdr, Infallible> {
        Ok(RawCdr {
            little_endian: encoding != RepresentationIdentifier::CDR_BE,
            body: input.to_vec(),
        })
    }
}

impl rustdds::no_key::DeserializerAdapter<RawCdr> for RawAdapter {
    type Error = Infallible;
    type Decoded = RawCdr;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[
            RepresentationIdentifier::CDR_LE,
            RepresentationIdentifier::CDR_BE,
        ]
    }
    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl rustdds::no_key::DefaultDecoder<RawCdr> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

/// Why `bag play` or `bag record` stopped before its end.
#[derive(Debug, thiserror::Error)]
pub enum BagDdsError {
    /// A flag outside its range, with the range.
    #[error("{flag} {value}: {range}")]
    Flag {
        flag: &'static str,
        value: String,
        range: &'static str,
    },
    #[error(transparent)]
    Remap(#[from] RemapError),
    #[error("--remap: {topic} is not a topic of {}", bag.display())]
    RemapNotInBag { topic: String, bag: PathBuf },
    #[error("--topics: {topic} is not in {}", bag.display())]
    TopicNotInBag { topic: String, bag: PathBuf },
    #[error("--out {} already exists", .0.display())]
    OutExists(PathBuf),
    #[error("type {0:?} is not of the form pkg/msg/Type")]
    TypeName(String),
    #[error("topic {0:?}: give the absolute name, e.g. /instruction")]
    TopicName(String),
    #[error(
        "topic {0}: no publisher seen in 10 s and its type is unknown; give it as {0}:=pkg/msg/Type"
    )]
    UnknownType(String),
    #[error("{}: topic {topic}: {error}", bag.display())]
    Qos {
        bag: PathBuf,
        topic: String,
        error: QosError,
    },
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error(transparent)]
    Context(#[from] DdsError),
    /// RustDDS refused `what`; its errors print as Debug (not all implement Display).
    #[error("{what}: {detail}")]
    Dds { what: String, detail: String },
    #[error("the bag reader thread failed")]
    ReaderThread,
    #[error("writing {}: {error}", path.display())]
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("the recorder's runtime: {0}")]
    Runtime(std::io::Error),
}

impl BagDdsError {
    fn dds(what: impl Into<String>, detail: impl std::fmt::Debug) -> Self {
        Self::Dds {
            what: what.into(),
            detail: format!("{detail:?}"),
        }
    }
}

/// `pkg/msg/Type` as the DDS type name `pkg::msg::dds_::Type_`.
fn dds_type(ros: &str) -> Result<String, BagDdsError> {
    let parts: Vec<&str> = ros.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", ty] if !pkg.is_empty() && !ty.is_empty() => {
            Ok(MessageTypeName::new(pkg, ty).dds_msg_type())
        }
        _ => Err(BagDdsError::TypeName(ros.to_string())),
    }
}

/// The DDS topic name of an absolute ROS topic name.
fn dds_topic(ros: &str) -> Result<String, BagDdsError> {
    if !ros.starts_with('/') || ros.len() < 2 {
        return Err(BagDdsError::TopicName(ros.to_string()));
    }
    Ok(format!("rt{ros}"))
}

/// SIGINT or SIGTERM sets the flag (a small runtime on its own thread).
fn stop_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    std::thread::spawn(move || {
        let Ok(rt) = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
        else {
            return;
        };
        rt.block_on(async {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = async { match term.as_mut() { Some(t) => { t.recv().await; } None => std::future::pending().await } } => {}
            }
        });
        f.store(true, Ordering::SeqCst);
    });
    flag
}

/// Waits until `deadline` (or the stop flag): sleeps, then spins the last 200 µs, so a
/// message leaves within tens of microseconds of its time.
fn wait_until(deadline: Instant, stop: &AtomicBool) {
    loop {
        let now = Instant::now();
        if now >= deadline || stop.load(Ordering::Relaxed) {
            return;
        }
        let left = deadline - now;
        if left > Duration::from_micros(300) {
            std::thread::sleep((left - Duration::from_micros(200)).min(Duration::from_millis(50)));
        } else {
            std::hint::spin_loop();
        }
    }
}

struct Sent {
    topic: usize,
    scheduled_s: f64,
    actual_s: f64,
    /// How long the DDS write call took.
    write_s: f64,
}

pub fn play(a: PlayArgs) -> Result<(), BagDdsError> {
    let flag = |flag, value: f64, range| BagDdsError::Flag {
        flag,
        value: value.to_string(),
        range,
    };
    if !(a.rate.is_finite() && a.rate > 0.0 && a.rate <= 1000.0) {
        return Err(flag("--rate", a.rate, "a positive factor up to 1000"));
    }
    if let Some(hz) = a.clock
        && !(hz.is_finite() && hz > 0.0 && hz <= 1000.0)
    {
        return Err(flag("--clock", hz, "a rate in Hz, up to 1000"));
    }
    if !(a.delay.is_finite() && (0.0..=3600.0).contains(&a.delay)) {
        return Err(flag("--delay", a.delay, "0 to 3600 s"));
    }
    let remaps = crate::bag::parse_remaps(&a.remap)?;
    let reader = BagReader::open(&a.bag)?;
    let info = reader.info.clone();
    for from in remaps.keys() {
        if !info.topics.iter().any(|t| &t.name == from) {
            return Err(BagDdsError::RemapNotInBag {
                topic: from.clone(),
                bag: a.bag.clone(),
            });
        }
    }
    for t in &a.topics {
        if !info.topics.iter().any(|x| &x.name == t) {
            return Err(BagDdsError::TopicNotInBag {
                topic: t.clone(),
                bag: a.bag.clone(),
            });
        }
    }
    let ctx = dds::context()?;
    let dp = ctx.domain_participant();
    let publisher = dp
        .create_publisher(&QosPolicies::qos_none())
        .map_err(|e| BagDdsError::dds("DDS publisher", e))?;
    let mut writers = Vec::new();
    for t in &info.topics {
        if !a.topics.is_empty() && !a.topics.contains(&t.name) {
            writers.push(None);
            continue;
        }
        let profile = qos::parse_offered(&t.offered_qos_profiles)
            .map_err(|error| BagDdsError::Qos {
                bag: a.bag.clone(),
                topic: t.name.clone(),
                error,
            })?
            .unwrap_or(QosProfile {
                history: ros2_client::qos::History::KeepLast { depth: 10 },
                ..COMMANDS
            });
        let q: QosPolicies = (&profile).into();
        let topic = dp
            .create_topic(
                dds_topic(remaps.get(&t.name).unwrap_or(&t.name))?,
                dds_type(&t.type_name)?,
                &q,
                TopicKind::NoKey,
            )
            .map_err(|e| BagDdsError::dds(format!("DDS topic {}", t.name), e))?;
        let w = publisher
            .create_datawriter_no_key::<RawCdr, RawAdapter>(&topic, Some(q))
            .map_err(|e| BagDdsError::dds(format!("DDS writer for {}", t.name), e))?;
        writers.push(Some(w));
    }
    let stop = stop_flag();
    let clock_writer = match a.clock {
        None => None,
        Some(_) => {
            let q: QosPolicies = (&CLOCK).into();
            let topic = dp
                .create_topic(
                    "rt/clock".into(),
                    dds::clock_type().dds_msg_type(),
                    &q,
                    TopicKind::NoKey,
                )
                .map_err(|e| BagDdsError::dds("DDS topic /clock", e))?;
            Some(
                publisher
                    .create_datawriter_no_key_cdr::<Clock>(&topic, Some(q))
                    .map_err(|e| BagDdsError::dds("DDS writer for /clock", e))?,
            )
        }
    };
    println!(
        "playing {} ({} messages, {:.2} s) at rate {}{}",
        a.bag.display(),
        info.message_count,
        info.duration_ns as f64 * 1e-9,
        a.rate,
        a.clock
            .map_or(String::new(), |hz| format!(", /clock at {hz} Hz"))
    );
    std::thread::sleep(Duration::from_secs_f64(a.delay));

    // The bag time being played, for /clock: (wall start, bag start ns).
    let position = Arc::new(std::sync::Mutex::new(None::<(Instant, u64)>));
    let clock_thread = clock_writer.map(|w| {
        let hz = a.clock.unwrap_or(40.0);
        let pos = position.clone();
        let stop = stop.clone();
        let rate = a.rate;
        std::thread::spawn(move || {
            let period = Duration::from_secs_f64(1.0 / hz);
            let mut next = Instant::now();
            while !stop.load(Ordering::Relaxed) {
                let now_pos = *pos.lock().unwrap_or_else(|e| e.into_inner());
                if let Some((wall, bag_ns)) = now_pos {
                    let t = bag_ns as f64 * 1e-9 + wall.elapsed().as_secs_f64() * rate;
                    let _ = w.write(
                        Clock {
                            clock: time_from_secs(t),
                        },
                        None,
                    );
                }
                next += period;
                wait_until(next, &stop);
            }
        })
    });

    let mut sent: Vec<Sent> = Vec::new();
    let mut skipped_be = 0u64;
    let mut loops = 0u64;
    let on_damage = a.on_damage;
    let started = Instant::now();
    loop {
        loops += 1;
        // Reading runs on its own thread, up to 64 messages ahead, so that
        // decompressing a chunk does not delay the messages around it.
        let (tx, rx) = std::sync::mpsc::sync_channel::<crate::bag::RawMessage>(64);
        let dir = a.bag.clone();
        let reading = std::thread::spawn(move || -> Result<crate::bag::ReadSummary, BagError> {
            let r = BagReader::open(&dir)?;
            r.for_each(on_damage, |m| {
                // A closed channel means playing stopped: stop reading too.
                tx.send(m).map_err(|_| BagError::Usage {
                    path: dir.clone(),
                    why: "playing stopped".into(),
                })
            })
        });
        // The schedule starts when the first message is at hand (its chunk read).
        let mut queue = rx.iter().peekable();
        let _ = queue.peek();
        let t0 = Instant::now();
        *position.lock().unwrap_or_else(|e| e.into_inner()) = Some((t0, info.start_ns));
        for m in queue {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            let Some(w) = &writers[m.topic] else { continue };
            let at = (m.log_time_ns.saturating_sub(info.start_ns)) as f64 * 1e-9 / a.rate;
            wait_until(t0 + Duration::from_secs_f64(at), &stop);
            if m.data.len() < 4 || m.data[..2] != [0, 1] {
                // Only little-endian CDR is written (the usual case for ROS 2).
                skipped_be += 1;
                continue;
            }
            let actual = t0.elapsed().as_secs_f64();
            let msg = RawCdr {
                little_endian: true,
                body: m.data[4..].to_vec(),
            };
            if let Err(e) = w.write(msg, None) {
                eprintln!("{}: write failed: {e:?}", info.topics[m.topic].name);
            }
            let write_s = t0.elapsed().as_secs_f64() - actual;
            if loops == 1 {
                sent.push(Sent {
                    topic: m.topic,
                    scheduled_s: at,
                    actual_s: actual,
                    write_s,
                });
            }
        }
        drop(rx);
        let summary = match reading.join() {
            Ok(Ok(s)) => s,
            Ok(Err(_)) if stop.load(Ordering::Relaxed) => break,
            Ok(Err(e)) => return Err(e.into()),
            Err(_) => return Err(BagDdsError::ReaderThread),
        };
        for d in &summary.damage {
            println!("damage: {d}");
        }
        if !a.loop_ || stop.load(Ordering::Relaxed) {
            println!(
                "played {} message(s) in {:.2} s{}",
                summary.read(),
                started.elapsed().as_secs_f64(),
                if loops > 1 {
                    format!(" ({loops} loops)")
                } else {
                    String::new()
                }
            );
            break;
        }
    }
    if skipped_be > 0 {
        println!("{skipped_be} big-endian CDR message(s) not played");
    }
    print_jitter(&info.topics, &sent);
    if let Some(path) = &a.timing {
        write_timing(path, &info.topics, &sent)?;
    }
    // Reliable writers may still hold unacknowledged samples: give them a moment.
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::SeqCst);
    if let Some(t) = clock_thread {
        let _ = t.join();
    }
    Ok(())
}

/// Per topic: how late messages left against their schedule, and the spread of the
/// intervals between them.
fn print_jitter(topics: &[crate::bag::TopicInfo], sent: &[Sent]) {
    for (i, t) in topics.iter().enumerate() {
        let mut late: Vec<f64> = sent
            .iter()
            .filter(|s| s.topic == i)
            .map(|s| (s.actual_s - s.scheduled_s) * 1e3)
            .collect();
        if late.len() < 2 {
            continue;
        }
        let times: Vec<(f64, f64)> = sent
            .iter()
            .filter(|s| s.topic == i)
            .map(|s| (s.scheduled_s, s.actual_s))
            .collect();
        let mut dev: Vec<f64> = times
            .windows(2)
            .map(|w| ((w[1].1 - w[0].1) - (w[1].0 - w[0].0)).abs() * 1e3)
            .collect();
        late.sort_by(f64::total_cmp);
        dev.sort_by(f64::total_cmp);
        let q = |v: &[f64], p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        println!(
            "timing {}: {} msgs, lateness median {:.3} ms p99 {:.3} ms max {:.3} ms; interval error median {:.3} ms p99 {:.3} ms max {:.3} ms",
            t.name,
            late.len(),
            q(&late, 0.5),
            q(&late, 0.99),
            late[late.len() - 1],
            q(&dev, 0.5),
            q(&dev, 0.99),
            dev[dev.len() - 1]
        );
    }
}

fn write_timing(
    path: &Path,
    topics: &[crate::bag::TopicInfo],
    sent: &[Sent],
) -> Result<(), BagDdsError> {
    let rows: Vec<serde_json::Value> = sent
        .iter()
        .map(|s| {
            serde_json::json!({
                "topic": topics[s.topic].name,
                "scheduled_s": s.scheduled_s,
                "actual_s": s.actual_s,
                "write_s": s.write_s,
            })
        })
        .collect();
    // A JSON array of plain numbers and names always serialises.
    let text = serde_json::Value::Array(rows).to_string() + "\n";
    std::fs::write(path, text).map_err(|error| BagDdsError::Write {
        path: path.to_path_buf(),
        error,
    })
}

/// Types and QoS of the topics this project knows, so recording them needs no
/// discovery: the node's names in any namespace (`/robot2/instruction`, a node's
/// `.../capture`), from the node's own role table.
fn known(topic: &str) -> Option<(&'static str, QosProfile)> {
    use crate::ros::topics::{ANSWER_TOPIC, CLOCK_TOPIC, DIAGNOSTICS_TOPIC, Input, MARKERS_TOPIC};
    // A relative name in the code matches itself under any namespace.
    let under_ns = |relative: &str| {
        // `~/x` is the node's own: `.../target_area_node/x` (a renamed node's topics
        // are given with their type, or found in discovery).
        let relative = match relative.strip_prefix("~/") {
            Some(r) => format!("{}/{r}", crate::ros::topics::DEFAULT_NODE_NAME),
            None => relative.to_string(),
        };
        topic
            .strip_suffix(relative.as_str())
            .is_some_and(|ns| ns.ends_with('/'))
    };
    if topic == CLOCK_TOPIC {
        return Some(("rosgraph_msgs/msg/Clock", CLOCK));
    }
    if topic == DIAGNOSTICS_TOPIC {
        return Some(("diagnostic_msgs/msg/DiagnosticArray", DIAGNOSTICS));
    }
    if under_ns(ANSWER_TOPIC) {
        return Some(("mmcgan_msgs/msg/TargetAreaLikelihoodArray", COMMANDS));
    }
    if under_ns(MARKERS_TOPIC) {
        return Some(("visualization_msgs/msg/MarkerArray", DIAGNOSTICS));
    }
    let input = Input::ALL
        .into_iter()
        .find(|i| under_ns(i.default_name()))?;
    let qos = match input {
        Input::Depth | Input::Joints | Input::CameraHeight => SENSOR,
        Input::Instruction | Input::Context | Input::Capture => COMMANDS,
    };
    Some((input.type_name(), qos))
}

/// `pkg::msg::dds_::Type_` back to `pkg/msg/Type`.
fn ros_type(dds: &str) -> Option<String> {
    let parts: Vec<&str> = dds.split("::").collect();
    match parts.as_slice() {
        [pkg, "msg", "dds_", ty] => Some(format!("{pkg}/msg/{}", ty.strip_suffix('_')?)),
        _ => None,
    }
}

pub fn record(a: RecordArgs) -> Result<(), BagDdsError> {
    if let Some(d) = a.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(BagDdsError::Flag {
            flag: "--duration",
            value: d.to_string(),
            range: "a positive number of seconds",
        });
    }
    if a.out.exists() {
        return Err(BagDdsError::OutExists(a.out.clone()));
    }
    let ctx = dds::context()?;
    let dp = ctx.domain_participant();
    let stop = stop_flag();
    // Topics: the given type, a known one, or the one discovery reports (waiting for
    // the topic to appear, as `ros2 bag record` does, for up to 10 s).
    let mut specs: Vec<(String, String, QosProfile)> = Vec::new();
    for t in &a.topics {
        let (name, ty) = match t.split_once(":=") {
            Some((n, ty)) => (n.to_string(), Some(ty.to_string())),
            None => (t.clone(), None),
        };
        dds_topic(&name)?;
        let (ty, profile) = match (ty, known(&name)) {
            (Some(ty), k) => (ty, k.map_or(SENSOR, |k| k.1)),
            (None, Some((ty, q))) => (ty.to_string(), q),
            (None, None) => {
                let want = format!("rt{name}");
                let deadline = Instant::now() + Duration::from_secs(10);
                let found = loop {
                    if let Some(t) = ctx.discovered_topics().into_iter().find(|t| t.name == want) {
                        break ros_type(&t.type_name);
                    }
                    if Instant::now() > deadline || stop.load(Ordering::Relaxed) {
                        break None;
                    }
                    std::thread::sleep(Duration::from_millis(50));
                };
                let ty = found.ok_or_else(|| BagDdsError::UnknownType(name.clone()))?;
                // A best-effort reader matches reliable and best-effort writers.
                (ty, SENSOR)
            }
        };
        dds_type(&ty)?;
        specs.push((name, ty, profile));
    }
    let subscriber = dp
        .create_subscriber(&QosPolicies::qos_none())
        .map_err(|e| BagDdsError::dds("DDS subscriber", e))?;
    let mut readers = Vec::new();
    let mut bag = BagWriter::create(&a.out)?;
    let mut ids = Vec::new();
    for (name, ty, profile) in &specs {
        let q: QosPolicies = profile.into();
        let topic = dp
            .create_topic(dds_topic(name)?, dds_type(ty)?, &q, TopicKind::NoKey)
            .map_err(|e| BagDdsError::dds(format!("DDS topic {name}"), e))?;
        let r = subscriber
            .create_simple_datareader_no_key::<RawCdr, RawAdapter>(&topic, Some(q))
            .map_err(|e| BagDdsError::dds(format!("DDS reader for {name}"), e))?;
        readers.push(r);
        if crate::bag::schemas::schema(ty).is_none() {
            let _ = writeln!(
                std::io::stderr(),
                "{name}: no message definition known for {ty}; the bag's schema for it is empty"
            );
        }
        ids.push(bag.add_topic_any(name, ty, &qos::offered_yaml(profile))?);
    }
    // The recorder's messages are written, not println!ed: SIGPIPE stays ignored for
    // it (src/main.rs), and a log reader that has gone must not end it before the bag
    // is finished.
    let _ = writeln!(
        std::io::stdout(),
        "recording {} topic(s) to {}: {}",
        specs.len(),
        a.out.display(),
        specs
            .iter()
            .map(|(n, t, _)| format!("{n} ({t})"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(BagDdsError::Runtime)?;
    let started = Instant::now();
    let mut count = 0u64;
    let result: Result<(), BagDdsError> = rt.block_on(async {
        let streams = readers
            .iter()
            .enumerate()
            .map(|(i, r)| r.as_async_stream().map(move |s| (i, s)).boxed());
        let mut all = futures::stream::select_all(streams);
        let mut tick = tokio::time::interval(Duration::from_millis(50));
        loop {
            tokio::select! {
                item = all.next() => {
                    let Some((i, sample)) = item else { break };
                    let sample = match sample {
                        Ok(s) => s,
                        Err(e) => {
                            let _ = writeln!(std::io::stderr(), "{}: read failed: {e:?}", specs[i].0);
                            continue;
                        }
                    };
                    let now = SystemTime::now()
                        .duration_since(SystemTime::UNIX_EPOCH)
                        .map_or(0, |d| d.as_nanos() as u64);
                    let raw = sample.sample;
                    let mut data = Vec::with_capacity(raw.body.len() + 4);
                    data.extend_from_slice(if raw.little_endian { &[0, 1, 0, 0] } else { &[0, 0, 0, 0] });
                    data.extend_from_slice(&raw.body);
                    bag.write(ids[i], now, &data)?;
                    count += 1;
                    if a.max_messages.is_some_and(|m| count >= m) {
                        break;
                    }
                }
                _ = tick.tick() => {}
            }
            if stop.load(Ordering::Relaxed)
                || a.duration.is_some_and(|d| started.elapsed().as_secs_f64() >= d)
            {
                break;
            }
        }
        Ok(())
    });
    drop(readers);
    let info = bag.finish()?;
    result?;
    let _ = writeln!(
        std::io::stdout(),
        "recorded {} message(s) in {:.2} s to {}",
        info.message_count,
        started.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_topics_are_found_in_any_namespace() {
        let ty = |t: &str| known(t).map(|(ty, _)| ty);
        assert_eq!(ty("/instruction"), Some("std_msgs/msg/String"));
        assert_eq!(ty("/robot2/instruction"), Some("std_msgs/msg/String"));
        assert_eq!(
            ty("/robot2/head_rgbd_sensor/depth_registered/image_rect_raw"),
            Some("sensor_msgs/msg/Image")
        );
        assert_eq!(ty("/a/b/joint_states"), Some("sensor_msgs/msg/JointState"));
        assert_eq!(
            ty("/robot2/target_area_node/capture"),
            Some("std_msgs/msg/String")
        );
        assert_eq!(
            ty("/robot2/target_area_likelihood"),
            Some("mmcgan_msgs/msg/TargetAreaLikelihoodArray")
        );
        assert_eq!(ty("/clock"), Some("rosgraph_msgs/msg/Clock"));
        // A suffix that is not a whole name, and absolute names moved, are not known.
        assert_eq!(ty("/myinstruction"), None);
        assert_eq!(ty("/robot2/clock"), None);
        assert_eq!(ty("/odom"), None);
        // Another node's capture topic is not the node's.
        assert_eq!(ty("/camera/capture"), None);
        let (_, qos) = known("/robot2/joint_states").unwrap();
        assert_eq!(qos, SENSOR);
    }
}
