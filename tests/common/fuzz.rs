//! The fuzz harness (issue 12): mutation fuzzing on stable Rust of every decoder and
//! input handler the node and the bag tools expose to outside bytes, driven with
//! seeded mutations of real inputs (the shipped observations and config, bags written
//! here, CDR of real messages) and with generated values. `examples/fuzz.rs` is its
//! command line; the `cli` tests run every target briefly.
//!
//! Per target it reports executions, panics (caught and counted, the first inputs
//! saved under a crashes folder) and the process's peak resident memory. An abort (a
//! failed allocation) ends the process: finishing at all is the "0 aborts" result.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::Instant;

use mmcgan::bag::{BagReader, BagWriter, OnDamage};
use mmcgan::depth::{DepthImage, Metres};
use mmcgan::interfaces::cdr;
use mmcgan::interfaces::msgs::{Clock, Float64, Image, JointState};
use mmcgan::model::predictor::Predictor;
use mmcgan::node::core::{Core, Settings};
use mmcgan::node::event;
use mmcgan::rng::Rng;
use mmcgan::ros::args::RosArgs;

pub const TARGETS: [&str; 9] = [
    "cdr", "image", "mcap", "metadata", "db3", "areas", "params", "png", "core",
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Byte-level mutations: bit flips, interesting values, 32-bit lengths, inserted,
/// deleted and repeated spans, truncation. One to four per input.
fn mutate(rng: &mut Rng, seed: &[u8]) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let n = v.len();
        match rng.below(7) {
            0 if n > 0 => {
                let i = rng.below(n);
                v[i] ^= 1 << rng.below(8);
            }
            1 if n > 0 => {
                let i = rng.below(n);
                v[i] = [0u8, 0xff, 0x7f, 0x80, b'\n', b'"', b'['][rng.below(7)];
            }
            2 if n >= 4 => {
                let i = rng.below(n - 3);
                let x: u32 = [0, 1, 0x7fff_ffff, 0xffff_ffff, 0x4000_0000, 65_536][rng.below(6)];
                v[i..i + 4].copy_from_slice(&x.to_le_bytes());
            }
            3 => {
                let i = rng.below(n + 1);
                let k = 1 + rng.below(16);
                let bytes: Vec<u8> = (0..k).map(|_| rng.below(256) as u8).collect();
                v.splice(i..i, bytes);
            }
            4 if n > 0 => {
                let i = rng.below(n);
                let k = (1 + rng.below(64)).min(n - i);
                v.drain(i..i + k);
            }
            5 if n > 0 => {
                let i = rng.below(n);
                let k = (1 + rng.below(256)).min(n - i);
                let span = v[i..i + k].to_vec();
                let at = rng.below(v.len() + 1);
                v.splice(at..at, span);
            }
            _ => v.truncate(rng.below(n + 1)),
        }
    }
    v
}

fn text_of(rng: &mut Rng, seed: &str) -> String {
    String::from_utf8_lossy(&mutate(rng, seed.as_bytes())).into_owned()
}

/// Peak resident memory of this process, kB (Linux).
fn peak_rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

fn depth_msg() -> Image {
    let img = DepthImage::read_png(&root().join("config/observations/desk-3-left.png"))
        .expect("the shipped observation");
    Image::depth_16uc1(&img, 12.5)
}

fn joints() -> JointState {
    JointState {
        name: vec![
            "arm_lift_joint".into(),
            "head_pan_joint".into(),
            "head_tilt_joint".into(),
        ],
        position: vec![0.2, 0.5, -0.515],
        ..JointState::default()
    }
}

/// A small bag of every input topic's type, in small chunks, with `compression`.
fn small_bag(dir: &Path, name: &str, compression: Option<mcap::Compression>) -> PathBuf {
    let p = dir.join(name);
    let mut w = BagWriter::create_compressed(&p, 2048, compression).expect("bag");
    let s = w
        .add_topic("/instruction", "std_msgs/msg/String", "[]")
        .unwrap();
    let j = w
        .add_topic("/joint_states", "sensor_msgs/msg/JointState", "[]")
        .unwrap();
    let d = w
        .add_topic(
            "/head_rgbd_sensor/depth_registered/image_rect_raw",
            "sensor_msgs/msg/Image",
            "[]",
        )
        .unwrap();
    let small = Image {
        height: 4,
        width: 4,
        encoding: "16UC1".into(),
        step: 8,
        data: (0..32).collect(),
        ..Image::default()
    };
    for i in 0..20u64 {
        let t = 1_000_000 + i * 10_000;
        w.write(
            s,
            t,
            &cdr::encode(&format!("Put the cup {i} on the table.")).unwrap(),
        )
        .unwrap();
        w.write(j, t + 1, &cdr::encode(&joints()).unwrap()).unwrap();
        w.write(d, t + 2, &cdr::encode(&small).unwrap()).unwrap();
    }
    w.finish().unwrap();
    p
}

/// Reads a bag both ways; the results do not matter, only that they come back.
fn read_bag(dir: &Path) {
    if let Ok(r) = BagReader::open(dir) {
        let _ = r.for_each(OnDamage::Skip, |m| {
            let _ = cdr::decode::<String>(&m.data);
            Ok::<(), mmcgan::bag::BagError>(())
        });
        let _ = r.messages();
    }
}

fn sqlite_bag(dir: &Path) -> PathBuf {
    let p = dir.join("h");
    std::fs::create_dir_all(&p).unwrap();
    let db = rusqlite::Connection::open(p.join("h_0.db3")).unwrap();
    db.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, \
         serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, \
         timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         INSERT INTO topics VALUES(1, '/instruction', 'std_msgs/msg/String', 'cdr', '');",
    )
    .unwrap();
    for i in 0..5i64 {
        db.execute(
            "INSERT INTO messages VALUES(?1, 1, ?2, ?3)",
            rusqlite::params![i + 1, 10 + i, cdr::encode(&format!("m{i}")).unwrap()],
        )
        .unwrap();
    }
    drop(db);
    std::fs::write(
        p.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n  \
         relative_file_paths:\n    - h_0.db3\n  duration:\n    nanoseconds: 4\n  \
         starting_time:\n    nanoseconds_since_epoch: 10\n  message_count: 5\n  \
         topics_with_message_count:\n    - topic_metadata:\n        name: /instruction\n        \
         type: std_msgs/msg/String\n        serialization_format: cdr\n        \
         offered_qos_profiles: \"\"\n      message_count: 5\n  compression_format: \"\"\n  \
         compression_mode: \"\"\n",
    )
    .unwrap();
    p
}

/// One target's inputs: called with the iteration's random stream; panics are the
/// findings.
type Step<'a> = Box<dyn FnMut(&mut Rng, &mut Vec<u8>) + 'a>;

fn target<'a>(name: &str, work: &'a Path, core: &'a mut Option<Core>) -> Step<'a> {
    match name {
        "cdr" => {
            let seeds: Vec<Vec<u8>> = vec![
                cdr::encode(&"Put the cup on the table.".to_string()).unwrap(),
                cdr::encode(&joints()).unwrap(),
                cdr::encode(&depth_msg()).unwrap(),
                cdr::encode(&Float64 { data: 1.1 }).unwrap(),
                cdr::encode(&Clock::default()).unwrap(),
            ];
            Box::new(move |rng, last| {
                let s = &seeds[rng.below(seeds.len())];
                *last = mutate(rng, s);
                let _ = cdr::decode::<String>(last);
                let _ = cdr::decode::<JointState>(last);
                let _ = cdr::decode::<Image>(last);
                let _ = cdr::decode::<Float64>(last);
                let _ = cdr::decode::<Clock>(last);
            })
        }
        "image" => {
            let good = depth_msg();
            Box::new(move |rng, last| {
                let mut m = good.clone();
                match rng.below(5) {
                    0 => m.width = rng.next_u64() as u32,
                    1 => m.height = rng.next_u64() as u32 >> rng.below(32),
                    2 => m.step = rng.next_u64() as u32 >> rng.below(32),
                    3 => {
                        m.encoding =
                            ["16UC1", "32FC1", "mono16", "rgb8", "", "16uc1"][rng.below(6)].into()
                    }
                    _ => m.data.truncate(rng.below(m.data.len() + 1)),
                }
                m.is_bigendian = rng.below(3) as u8;
                *last = format!(
                    "{}x{} step {} {} be {} {} bytes",
                    m.width,
                    m.height,
                    m.step,
                    m.encoding,
                    m.is_bigendian,
                    m.data.len()
                )
                .into_bytes();
                let _ = Metres::from_image_msg(
                    &m.encoding,
                    m.width,
                    m.height,
                    m.step,
                    m.is_bigendian != 0,
                    &m.data,
                );
            })
        }
        "mcap" => {
            let bags = [
                small_bag(work, "zstd", Some(mcap::Compression::Zstd)),
                small_bag(work, "lz4", Some(mcap::Compression::Lz4)),
                small_bag(work, "none", None),
            ];
            let seeds: Vec<(PathBuf, Vec<u8>)> = bags
                .iter()
                .map(|b| {
                    let f = std::fs::read_dir(b)
                        .unwrap()
                        .filter_map(|e| e.ok().map(|e| e.path()))
                        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
                        .unwrap();
                    let bytes = std::fs::read(&f).unwrap();
                    (f, bytes)
                })
                .collect();
            Box::new(move |rng, last| {
                let i = rng.below(seeds.len());
                let (f, s) = &seeds[i];
                *last = mutate(rng, s);
                std::fs::write(f, &*last).unwrap();
                read_bag(&bags[i]);
                std::fs::write(f, s).unwrap();
            })
        }
        "metadata" => {
            let bag = small_bag(work, "meta", Some(mcap::Compression::Zstd));
            let m = bag.join("metadata.yaml");
            let seed = std::fs::read(&m).unwrap();
            Box::new(move |rng, last| {
                *last = mutate(rng, &seed);
                std::fs::write(&m, &*last).unwrap();
                read_bag(&bag);
            })
        }
        "db3" => {
            let bag = sqlite_bag(work);
            let f = bag.join("h_0.db3");
            let seed = std::fs::read(&f).unwrap();
            Box::new(move |rng, last| {
                *last = mutate(rng, &seed);
                std::fs::write(&f, &*last).unwrap();
                read_bag(&bag);
            })
        }
        "areas" => {
            let seed = std::fs::read_to_string(root().join("config/areas.toml")).unwrap();
            let dir = work.join("areas");
            std::fs::create_dir_all(&dir).unwrap();
            let p = dir.join("areas.toml");
            Box::new(move |rng, last| {
                let t = text_of(rng, &seed);
                std::fs::write(&p, &t).unwrap();
                *last = t.into_bytes();
                let _ = mmcgan::config::load_areas(&p);
            })
        }
        "params" => {
            let seed = "/**:\n  ros__parameters:\n    use_sim_time: true\n\
                        target_area_node:\n  ros__parameters:\n    max_frame_age_s: 0.5\n    \
                        default_context: The robot is holding the cup.\n    capture:\n      \
                        settle_s: 0.1\n    list: [1, 2.5, \"x\"]\n";
            let p = work.join("params.yaml");
            Box::new(move |rng, last| {
                let t = text_of(rng, seed);
                std::fs::write(&p, &t).unwrap();
                *last = t.into_bytes();
                let args = vec!["--params-file".to_string(), p.display().to_string()];
                if let Ok(r) = RosArgs::parse(&args) {
                    let _ = r.parameters("target_area_node", "/");
                }
            })
        }
        "png" => {
            let seed =
                std::fs::read(root().join("config/observations/table-1-near-left.png")).unwrap();
            let p = work.join("frame.png");
            Box::new(move |rng, last| {
                // Mutations near the header reach the size and format fields.
                let mut s = seed.clone();
                if rng.chance(0.7) {
                    s.truncate(64 + rng.below(4096));
                }
                *last = mutate(rng, &s);
                std::fs::write(&p, &*last).unwrap();
                let _ = DepthImage::read_png_checked(&p, 640, 480);
                let _ = DepthImage::probe_png(&p);
            })
        }
        "core" => {
            let c = core.get_or_insert_with(|| {
                let areas = root().join("config/areas.toml");
                let p = Predictor::load(&root().join("models")).expect("shipped models");
                mmcgan::config::core_from_files(p, &areas, Settings::default()).expect("core")
            });
            let frame = depth_msg();
            let words = [
                "put", "the", "cup", "on", "table", "shelf", "drawer", "desk", "milk", "é",
                "\u{0}", "\u{202e}", "zzqx", ",", "!", "bottle", "",
            ];
            let mut t = 0.0;
            Box::new(move |rng, last| {
                t += 0.01;
                match rng.below(7) {
                    0 => {
                        let mut m = frame.clone();
                        if rng.chance(0.5) {
                            let b = cdr::encode(&m).unwrap();
                            if let Ok(x) = cdr::decode::<Image>(&mutate(rng, &b)) {
                                m = x;
                            }
                        }
                        event::on_depth(c, &m, t);
                    }
                    1 => {
                        let mut j = joints();
                        for p in j.position.iter_mut() {
                            *p = [
                                f64::NAN,
                                f64::INFINITY,
                                -1e300,
                                1e16,
                                0.0,
                                rng.range(-4.0, 4.0),
                            ][rng.below(6)];
                        }
                        if rng.chance(0.3) {
                            j.position.pop();
                        }
                        event::on_joint_states(c, &j, t);
                    }
                    2 => c.on_camera_height(
                        [f64::NAN, -1.0, 1e308, 1.1, rng.range(-5.0, 5.0)][rng.below(5)],
                        t,
                    ),
                    3 => {
                        let n = rng.below(40);
                        let s: Vec<&str> = (0..n).map(|_| words[rng.below(words.len())]).collect();
                        let s = if rng.chance(0.05) {
                            "put ".repeat(3000)
                        } else {
                            s.join(" ")
                        };
                        *last = s.clone().into_bytes();
                        let before = c.instructions_answered();
                        let a = c.on_instruction(Ok(s), t, Instant::now());
                        // Exactly one answer, numbered in order.
                        assert_eq!(a.sequence, before + 1);
                        assert_eq!(c.instructions_answered(), before + 1);
                    }
                    4 => {
                        let s = text_of(rng, "The robot is holding the milk.");
                        *last = s.clone().into_bytes();
                        c.on_context(Ok(s), t);
                    }
                    5 => {
                        // A rank_areas request, as the node dispatches it (now and then
                        // past the shutdown drain): one answer, numbered in order.
                        let i = text_of(rng, "Put the milk on the shelf.");
                        let ctx = text_of(rng, "The robot is holding the milk.");
                        *last = format!("{i}\n{ctx}").into_bytes();
                        let before = c.instructions_answered();
                        let e = event::Event::request(i, ctx, Instant::now());
                        let a = event::apply(c, e, t, rng.chance(0.1));
                        assert_eq!(a.map(|a| a.sequence), Some(before + 1));
                    }
                    _ => {
                        let s = text_of(rng, "table-4/near-right");
                        *last = s.clone().into_bytes();
                        let _ = c.on_capture(Ok(s), t);
                    }
                }
                let _ = c.drain_logs();
            })
        }
        other => unreachable!("target {other} is checked in parse_args"),
    }
}

/// One target's result.
#[derive(Debug, Clone)]
pub struct Report {
    pub target: String,
    pub executions: u64,
    pub panics: u64,
    pub seconds: f64,
    pub peak_rss_mb: f64,
}

/// Runs `targets` for `iterations` each from `seed`; inputs that panicked are saved
/// under `crashes` when given. Panics are caught and counted (the panic hook is
/// silenced while it runs, so a finding does not flood the terminal).
pub fn run(targets: &[String], iterations: u64, seed: u64, crashes: Option<&Path>) -> Vec<Report> {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let work = tempfile::tempdir().expect("temp dir");
    let mut core = None;
    let mut out = Vec::new();
    for name in targets {
        let dir = work.path().join(name);
        std::fs::create_dir_all(&dir).unwrap();
        let mut step = target(name, &dir, &mut core);
        let mut rng = Rng::for_stream(seed, &[mmcgan::rng::hash_str(name)]);
        let t0 = Instant::now();
        let mut panics = 0u64;
        for i in 0..iterations {
            let mut last = Vec::new();
            let r = catch_unwind(AssertUnwindSafe(|| step(&mut rng, &mut last)));
            if r.is_err() {
                panics += 1;
                if let Some(d) = crashes {
                    let _ = std::fs::create_dir_all(d);
                    let _ = std::fs::write(d.join(format!("{name}-{i}.bin")), &last);
                }
            }
        }
        out.push(Report {
            target: name.clone(),
            executions: iterations,
            panics,
            seconds: t0.elapsed().as_secs_f64(),
            peak_rss_mb: peak_rss_kb() as f64 / 1024.0,
        });
    }
    std::panic::set_hook(hook);
    out
}

pub fn all_targets() -> Vec<String> {
    TARGETS.iter().map(|t| t.to_string()).collect()
}
