//! Instruction-to-answer latency of the node: inside the process (the node logic with
//! 37 cached areas) and over DDS on loopback (`mmcgan node` and a peer in a private
//! network namespace this benchmark makes itself), plus the cost of a live capture
//! (decode + preprocess + extractor) and the node's memory. Prints percentiles.
//!
//! `cargo bench --bench node`

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use futures::StreamExt;
use ros2_client::{Publisher, QosProfile};

#[path = "../tests/common/peer.rs"]
mod peer;
use peer::Peer;

use mmcgan::depth::DepthImage;
use mmcgan::interfaces::msgs::{Image, JointState, TargetAreaLikelihoodArray as Answer};
use mmcgan::model::predictor::Predictor;
use mmcgan::node::core::Settings;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

const INNER: &str = "MMCGAN_BENCH_IN_NETNS";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn pct(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn report(what: &str, v: &mut [f64]) {
    let n = v.len();
    let (p50, p99, max) = (pct(v, 0.5), pct(v, 0.99), pct(v, 1.0));
    println!("{what}: n {n}, median {p50:.3} ms, p99 {p99:.3} ms, max {max:.3} ms");
}

/// An areas file of 37 areas (the paper's count of target areas), cycling through
/// the six shipped observations.
fn areas37(dir: &std::path::Path) -> PathBuf {
    let shipped = mmcgan::config::load_areas(&root().join("config/areas.toml")).unwrap();
    let mut text = String::new();
    for i in 0..37 {
        let a = &shipped.areas[i % shipped.areas.len()];
        let o = a.observation.as_ref().unwrap();
        text += &format!(
            "[[area]]\nid = \"area-{i:02}\"\nfurniture = \"{}\"\ntarget_height = 0.72\nsize = [0.45, 0.55]\nreach = 0.22\n\
             observation = {{ depth = {:?}, camera_height = {}, camera_angle = {} }}\n",
            a.furniture, o.depth, o.camera_height, o.camera_angle
        );
    }
    let p = dir.join("areas37.toml");
    std::fs::write(&p, text).unwrap();
    p
}

const INSTRUCTIONS: [&str; 4] = [
    "Put the milk carton away on the table, please.",
    "Could you place the book on the shelf?",
    "Tidy up the cup, put it in the drawer.",
    "Leave the apple on the desk.",
];

fn in_process() {
    let dir = tempfile::tempdir().unwrap();
    let p = areas37(dir.path());
    let mut core = mmcgan::config::core_from_files(
        Predictor::load(&root().join("models")).unwrap(),
        &p,
        Settings::default(),
    )
    .unwrap();
    for i in 0..100 {
        core.on_instruction(Ok(INSTRUCTIONS[i % 4].into()), 0.0, Instant::now());
    }
    let mut v = Vec::new();
    for i in 0..2000 {
        let t0 = Instant::now();
        let a = core.on_instruction(Ok(INSTRUCTIONS[i % 4].into()), 0.0, t0);
        v.push(t0.elapsed().as_secs_f64() * 1e3);
        assert_eq!(a.areas.len(), 37);
    }
    report(
        "in process, 37 cached areas, instruction -> ranked answer",
        &mut v,
    );
    // Where the time goes: the two sentence vectors alone (no area to score).
    let mut v = Vec::new();
    for i in 0..2000 {
        let t0 = Instant::now();
        core.predictor
            .score(INSTRUCTIONS[i % 4], "The robot is holding the object.", &[])
            .unwrap();
        v.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    report("  of which the two PV-DM sentence vectors", &mut v);

    // Live capture: a 16UC1 frame message decoded, preprocessed and through E.
    let img = DepthImage::read_png(&root().join("config/observations/desk-3-left.png")).unwrap();
    let msg = Image::depth_16uc1(&img, 0.0);
    let mut v = Vec::new();
    let mut vdecode = Vec::new();
    for i in 0..300 {
        let t0 = Instant::now();
        let m = mmcgan::depth::Metres::from_image_msg(
            "16UC1", msg.width, msg.height, msg.step, false, &msg.data,
        )
        .unwrap();
        vdecode.push(t0.elapsed().as_secs_f64() * 1e3);
        let meta = mmcgan::geometry::Meta {
            camera_height_m: 1.1,
            target_height_m: 0.74,
            camera_angle_rad: -0.5 + f64::from(i) * 1e-4,
        };
        let map = mmcgan::measure::AreaMap {
            furniture: mmcgan::domain::furniture::FurnitureKind::Desk,
            size_m: [0.55, 0.5],
            clearance_m: f64::INFINITY,
            reach_depth_m: 0.3,
            // desk-3/left's edges, as config/areas.toml gives them: the capture's
            // measurement searches both.
            side_edges_m: Some([-0.75, 0.25]),
        };
        core.predictor.area_feature(&m, meta, Some(&map)).unwrap();
        v.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    report("capture: decode 640x480 16UC1", &mut vdecode);
    let m = mmcgan::depth::Metres::from_image_msg(
        "16UC1", msg.width, msg.height, msg.step, false, &msg.data,
    )
    .unwrap();
    let cfg = *core.predictor.extractor_config();
    let meta = mmcgan::geometry::Meta {
        camera_height_m: 1.1,
        target_height_m: 0.74,
        camera_angle_rad: -0.5,
    };
    // The same E on candle, which training runs (the node does not load it).
    let candle_e = mmcgan::train::reference::extractor::Extractor::load(
        &core
            .predictor
            .dir
            .join(mmcgan::model::predictor::EXTRACTOR_FILE),
    )
    .unwrap();
    let (mut vp, mut vi, mut ve, mut vf) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..300 {
        let t0 = Instant::now();
        std::hint::black_box(cfg.preprocess.apply(&m));
        vp.push(t0.elapsed().as_secs_f64() * 1e3);
        let t0 = Instant::now();
        let input = mmcgan::model::extractor::VisualInput::new(&cfg, &m, meta).unwrap();
        vi.push(t0.elapsed().as_secs_f64() * 1e3);
        let t0 = Instant::now();
        std::hint::black_box(candle_e.features(&[&input]).unwrap());
        ve.push(t0.elapsed().as_secs_f64() * 1e3);
        let t0 = Instant::now();
        std::hint::black_box(core.predictor.extractor.features(&input).unwrap());
        vf.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    report("capture: preprocess alone", &mut vp);
    report(
        "capture: network input (checks, preprocess, channels-last)",
        &mut vi,
    );
    report(
        "capture: extractor forward, candle (the training path)",
        &mut ve,
    );
    report(
        "capture: extractor forward, frozen (the node's path)",
        &mut vf,
    );
    report(
        "capture: decode + preprocess + frozen extractor (x_v), as the node does",
        &mut v,
    );
}

// The node's own commands profile: a peer that asks what the node offers.
use mmcgan::ros::dds::COMMANDS;

fn rss_kb(pid: u32, key: &str) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

fn over_dds() {
    let dir = tempfile::tempdir().unwrap();
    let p = areas37(dir.path());
    let exe = root().join("target/release/mmcgan");
    assert!(exe.is_file(), "build the node first: cargo build --release");
    let mut node = Command::new(&exe)
        .args(["node", "--ros-args", "--log-level", "warn", "-p"])
        .arg(format!("areas_file:={}", p.display()))
        .current_dir(root())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let pid = node.id();
    let mut peer = Peer::new(31, "bench_peer");
    let instr: Publisher<String> = peer.publisher("/instruction", "std_msgs", "String", COMMANDS);
    let depth: Publisher<Image> = peer.publisher(
        "/head_rgbd_sensor/depth_registered/image_rect_raw",
        "sensor_msgs",
        "Image",
        QosProfile::subscription_default(),
    );
    let joints: Publisher<JointState> =
        peer.publisher("/joint_states", "sensor_msgs", "JointState", COMMANDS);
    let answers = peer.subscription::<Answer>(
        "/target_area_likelihood",
        "mmcgan_msgs",
        "TargetAreaLikelihoodArray",
        COMMANDS,
    );
    let Peer { node: peer, rt } = peer;
    let peer_ref = &peer;
    let (mut rtt, mut inside) = rt.block_on(async {
        instr.wait_for_subscription(peer_ref).await;
        answers.wait_for_publisher(peer_ref).await;
        let mut s = std::pin::pin!(answers.async_stream());
        let (mut rtt, mut inside) = (Vec::new(), Vec::new());
        for i in 0..600 {
            let text = format!("{} ({i})", INSTRUCTIONS[i % 4]);
            let t0 = Instant::now();
            instr.async_publish(text.clone()).await.unwrap();
            loop {
                let (a, _) = tokio::time::timeout(Duration::from_secs(10), s.next())
                    .await
                    .expect("answer within 10 s")
                    .unwrap()
                    .unwrap();
                if a.instruction == text {
                    if i >= 100 {
                        rtt.push(t0.elapsed().as_secs_f64() * 1e3);
                        inside.push(f64::from(a.latency_ms));
                    }
                    break;
                }
            }
        }
        (rtt, inside)
    });
    let rss_instr = rss_kb(pid, "VmRSS:");
    report(
        "over DDS on loopback, 37 areas: publish instruction -> answer received",
        &mut rtt,
    );
    report(
        "  of which inside the node (latency_ms of the answers)",
        &mut inside,
    );

    // Depth at 30 Hz for 5 s with the head still (no capture pose configured: every
    // frame is decoded and checked), then the node's memory.
    let img = DepthImage::read_png(&root().join("config/observations/desk-3-left.png")).unwrap();
    let msg = Image::depth_16uc1(&img, 0.0);
    let cpu0 = cpu_ticks(pid);
    let t0 = Instant::now();
    rt.block_on(async {
        depth.wait_for_subscription(peer_ref).await;
        let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / 30.0));
        for _ in 0..150 {
            tick.tick().await;
            joints
                .async_publish(JointState {
                    name: vec![
                        "head_pan_joint".into(),
                        "head_tilt_joint".into(),
                        "arm_lift_joint".into(),
                    ],
                    position: vec![0.0, -0.5, 0.1],
                    ..JointState::default()
                })
                .await
                .unwrap();
            depth.async_publish(msg.clone()).await.unwrap();
        }
    });
    let secs = t0.elapsed().as_secs_f64();
    let cpu = (cpu_ticks(pid) - cpu0) as f64 / 100.0;
    println!(
        "30 Hz 640x480 depth + joint states for {secs:.1} s: node CPU {:.1} % of one core",
        100.0 * cpu / secs
    );
    println!(
        "node memory: RSS {} MB after 600 instructions, {} MB after the depth stream, peak {} MB",
        rss_instr / 1024,
        rss_kb(pid, "VmRSS:") / 1024,
        rss_kb(pid, "VmHWM:") / 1024
    );
    let _ = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status();
    let _ = node.wait();
}

fn cpu_ticks(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name: utime and stime are the 14th and 15th.
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    f.get(11).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0)
        + f.get(12).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0)
}

fn main() {
    // `cargo bench` passes --bench; a filter argument is not used here.
    if std::env::var_os(INNER).is_some() {
        over_dds();
        return;
    }
    in_process();
    let st = Command::new("timeout")
        .args([
            "300",
            "unshare",
            "-rn",
            "sh",
            "-c",
            "ip link set lo up && exec \"$0\" \"$@\"",
        ])
        .arg(std::env::current_exe().unwrap())
        .env(INNER, "1")
        .env("ROS_DOMAIN_ID", "31")
        .status()
        .unwrap();
    assert!(st.success(), "the DDS part failed");
}
