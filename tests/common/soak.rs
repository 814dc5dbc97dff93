//! The soak driver (issue 12): `mmcgan node` on the default areas under 30 Hz depth
//! (5 % malformed: a wrong encoding, a lying step, cut data), 50 Hz joint states and
//! 10 Hz instructions, with the depth and joint topics falling silent for 5 s every
//! minute; it counts the instructions answered exactly once and measures the node's
//! resident memory, CPU share and p99 answer latency per minute. Its callers make the
//! private network namespace it runs in: `benches/soak.rs` (600 s) and the `dds`
//! tests (20 s).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use futures::StreamExt;
use ros2_client::{Publisher, QosProfile};

// Its includer has the peer at its root (`benches/soak.rs` by path, the `dds` tests
// from `common`).
use crate::peer::Peer;

use mmcgan::depth::DepthImage;
use mmcgan::interfaces::msgs::{Image, JointState, TargetAreaLikelihoodArray as Answer};

// The node's own commands profile: a peer that asks what the node offers.
use mmcgan::ros::dds::COMMANDS;

/// What a soak measured.
#[derive(Debug, Clone, Default)]
pub struct SoakReport {
    pub seconds: f64,
    pub instructions_sent: usize,
    pub answered_once: usize,
    pub answered_twice_or_more: usize,
    pub frames_sent: usize,
    pub malformed_sent: usize,
    pub rss_start_mb: f64,
    pub rss_1min_mb: Option<f64>,
    pub rss_end_mb: f64,
    pub cpu_share: f64,
    /// p99 answer latency inside the node (ms), per minute of the run.
    pub p99_ms_per_minute: Vec<f64>,
    pub node_exit_clean: bool,
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rss_mb(pid: u32) -> f64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        .unwrap_or(0.0)
        / 1024.0
}

fn cpu_ticks(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    f.get(11).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0)
        + f.get(12).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0)
}

fn pct(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Runs the node binary `exe` for `seconds` under the load described above, on DDS
/// domain `domain`; must run inside a network namespace (the caller makes it).
pub fn soak(exe: &Path, seconds: f64, domain: u16) -> SoakReport {
    let mut node = Command::new(exe)
        .args(["node", "--ros-args", "--log-level", "error"])
        .current_dir(root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stderr(Stdio::null())
        .spawn()
        .expect("the node binary");
    let pid = node.id();
    let mut peer = Peer::new(domain, "soak_peer");
    let instr: Publisher<String> = peer.publisher("/instruction", "std_msgs", "String", COMMANDS);
    let depth: Publisher<Image> = peer.publisher(
        "/head_rgbd_sensor/depth_registered/image_rect_raw",
        "sensor_msgs",
        "Image",
        QosProfile::subscription_default(),
    );
    let joints: Publisher<JointState> = peer.publisher(
        "/joint_states",
        "sensor_msgs",
        "JointState",
        QosProfile::subscription_default(),
    );
    let answers = peer.subscription::<Answer>(
        "/target_area_likelihood",
        "mmcgan_msgs",
        "TargetAreaLikelihoodArray",
        COMMANDS,
    );
    let Peer { node: peer, rt } = peer;
    let img = DepthImage::read_png(&root().join("config/observations/desk-3-left.png")).unwrap();
    let frame = Image::depth_16uc1(&img, 0.0);
    let js = JointState {
        name: vec![
            "head_pan_joint".into(),
            "head_tilt_joint".into(),
            "arm_lift_joint".into(),
        ],
        position: vec![0.0, -0.5, 0.1],
        ..JointState::default()
    };
    let sentences = [
        "Put the cup on the table.",
        "Put the book on the shelf, please.",
        "Can you put the bottle in the drawer?",
        "Leave the notebook on the desk.",
    ];
    let peer_ref = &peer;
    let mut report = rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(30), async {
            instr.wait_for_subscription(peer_ref).await;
            answers.wait_for_publisher(peer_ref).await;
        })
        .await
        .expect("the node matched within 30 s");
        let mut report = SoakReport::default();
        let mut seen: HashMap<String, usize> = HashMap::new();
        // (elapsed s, latency ms) of each answer.
        let mut lat: Vec<(f64, f64)> = Vec::new();
        let mut got = std::pin::pin!(answers.async_stream());
        let t0 = Instant::now();
        let cpu0 = cpu_ticks(pid);
        report.rss_start_mb = rss_mb(pid);
        // One tick of 10 ms: depth every 3rd (about 30 Hz), joints every 2nd
        // (50 Hz), an instruction every 10th (10 Hz).
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut k: u64 = 0;
        while t0.elapsed().as_secs_f64() < seconds {
            tokio::select! {
                _ = tick.tick() => {
                    k += 1;
                    let t = t0.elapsed().as_secs_f64();
                    // Sensors fall silent for 5 s of every minute (from 30 s on).
                    let silent = t % 60.0 >= 30.0 && t % 60.0 < 35.0;
                    if !silent && k.is_multiple_of(3) {
                        let mut f = frame.clone();
                        report.frames_sent += 1;
                        if k.is_multiple_of(60) {
                            report.malformed_sent += 1;
                            match (k / 60) % 3 {
                                0 => f.encoding = "rgb8".into(),
                                1 => f.step = 7,
                                _ => f.data.truncate(1000),
                            }
                        }
                        let _ = depth.async_publish(f).await;
                    }
                    if !silent && k.is_multiple_of(2) {
                        let _ = joints.async_publish(js.clone()).await;
                    }
                    if k.is_multiple_of(10) {
                        let n = report.instructions_sent;
                        let text = format!("{} ({n})", sentences[n % sentences.len()]);
                        seen.insert(text.clone(), 0);
                        report.instructions_sent += 1;
                        let _ = instr.async_publish(text).await;
                    }
                    if report.rss_1min_mb.is_none() && t >= 60.0 {
                        report.rss_1min_mb = Some(rss_mb(pid));
                    }
                }
                a = got.next() => {
                    if let Some(Ok((a, _))) = a {
                        if let Some(n) = seen.get_mut(&a.instruction) {
                            *n += 1;
                        }
                        lat.push((t0.elapsed().as_secs_f64(), f64::from(a.latency_ms)));
                    }
                }
            }
        }
        // The last answers: up to 10 s more.
        let end = Instant::now() + Duration::from_secs(10);
        while seen.values().any(|n| *n == 0) && Instant::now() < end {
            if let Ok(Some(Ok((a, _)))) =
                tokio::time::timeout(Duration::from_millis(200), got.next()).await
                && let Some(n) = seen.get_mut(&a.instruction)
            {
                *n += 1;
            }
        }
        report.seconds = t0.elapsed().as_secs_f64();
        report.cpu_share = cpu_ticks(pid).saturating_sub(cpu0) as f64 / 100.0 / report.seconds;
        report.rss_end_mb = rss_mb(pid);
        report.answered_once = seen.values().filter(|n| **n == 1).count();
        report.answered_twice_or_more = seen.values().filter(|n| **n > 1).count();
        // Minutes of the load itself (the tail waiting for the last answers is not one).
        let minutes = (seconds / 60.0).ceil().max(1.0) as usize;
        for m in 0..minutes {
            let mut v: Vec<f64> = lat
                .iter()
                .filter(|(t, _)| (*t / 60.0) as usize == m)
                .map(|(_, l)| *l)
                .collect();
            report.p99_ms_per_minute.push(pct(&mut v, 0.99));
        }
        report
    });
    let _ = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status();
    let t = Instant::now();
    report.node_exit_clean = loop {
        if let Ok(Some(s)) = node.try_wait() {
            break s.success();
        }
        if t.elapsed() > Duration::from_secs(10) {
            let _ = node.kill();
            break false;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    report
}

pub fn print(r: &SoakReport) {
    println!(
        "soak {:.0} s: {} instructions, {} answered exactly once ({:.2} %), {} more than once; {} frames ({} malformed)",
        r.seconds,
        r.instructions_sent,
        r.answered_once,
        100.0 * r.answered_once as f64 / r.instructions_sent.max(1) as f64,
        r.answered_twice_or_more,
        r.frames_sent,
        r.malformed_sent
    );
    let growth = r
        .rss_1min_mb
        .map(|m| {
            format!(
                "{:+.1} % after the first minute",
                100.0 * (r.rss_end_mb / m - 1.0)
            )
        })
        .unwrap_or_else(|| "run under a minute".into());
    println!(
        "node RSS: start {:.1} MB, 1 min {}, end {:.1} MB ({growth}); CPU {:.1} % of one core; clean exit {}",
        r.rss_start_mb,
        r.rss_1min_mb.map_or("n/a".into(), |m| format!("{m:.1} MB")),
        r.rss_end_mb,
        100.0 * r.cpu_share,
        r.node_exit_clean
    );
    let p99: Vec<String> = r
        .p99_ms_per_minute
        .iter()
        .map(|v| format!("{v:.2}"))
        .collect();
    println!(
        "p99 answer latency inside the node per minute (ms): {}",
        p99.join(", ")
    );
}
