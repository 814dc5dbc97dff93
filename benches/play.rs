//! `mmcgan bag play` timing at 30 Hz of 640x480 16UC1 depth: a 20 s scenario bag
//! (`mmcgan bag synth`, six areas) is played over DDS while `mmcgan bag record`
//! records the depth topic in the same private network namespace (made here with
//! `unshare -rn`; nothing leaves it). Reported: the player's own schedule error, and
//! at the subscriber the spacing of arrivals against the bag's spacing, and losses.
//! First, as a baseline of what this machine allows, a bare loop that sleeps to 30 Hz
//! deadlines for 20 s (the same sleep-then-spin wait as the player) reports its own
//! lateness.
//!
//! `cargo build --release && cargo bench --bench play`

use std::path::PathBuf;
use std::process::{Command, Stdio};

use mmcgan::bag::BagReader;

const INNER: &str = "MMCGAN_BENCH_IN_NETNS";
const DEPTH: &str = "/head_rgbd_sensor/depth_registered/image_rect_raw";

fn quantiles(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    format!(
        "median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        q(0.5),
        q(0.99),
        v[v.len() - 1]
    )
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let exe = root.join("target/release/mmcgan");
    assert!(exe.is_file(), "build first: cargo build --release");
    if std::env::var_os(INNER).is_none() {
        let o = Command::new("timeout")
            .args([
                "300",
                "unshare",
                "-rn",
                "sh",
                "-c",
                "ip link set lo up && exec \"$0\"",
            ])
            .arg(std::env::current_exe().unwrap())
            .env(INNER, "1")
            .env("ROS_DOMAIN_ID", "29")
            .status()
            .unwrap();
        assert!(o.success());
        return;
    }
    let t0 = std::time::Instant::now();
    let mut late = Vec::new();
    for i in 0..600u32 {
        let deadline = t0 + std::time::Duration::from_secs_f64(f64::from(i) / 30.0);
        loop {
            let now = std::time::Instant::now();
            if now >= deadline {
                break;
            }
            let left = deadline - now;
            if left > std::time::Duration::from_micros(300) {
                std::thread::sleep(left - std::time::Duration::from_micros(200));
            } else {
                std::hint::spin_loop();
            }
        }
        late.push(deadline.elapsed().as_secs_f64() * 1e3);
    }
    println!(
        "baseline: bare 30 Hz sleep loop lateness {}",
        quantiles(late)
    );
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("synth");
    let o = Command::new(&exe)
        .args(["bag", "synth", "--out"])
        .arg(&bag)
        .args(["--seed", "5", "--areas", "6", "--instructions", "12"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = dir.path().join("rec");
    let recorder = Command::new(&exe)
        .args(["bag", "record", "--out"])
        .arg(&rec)
        .args([DEPTH, "--duration", "40"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let play = Command::new(&exe)
        .args(["bag", "play"])
        .arg(&bag)
        .args(["--delay", "2", "--topics", DEPTH])
        .output()
        .unwrap();
    assert!(
        play.status.success(),
        "{}",
        String::from_utf8_lossy(&play.stderr)
    );
    print!("{}", String::from_utf8_lossy(&play.stdout));
    std::thread::sleep(std::time::Duration::from_secs(1));
    let _ = Command::new("kill")
        .args(["-INT", &recorder.id().to_string()])
        .status();
    let out = recorder.wait_with_output().unwrap();
    assert!(out.status.success());
    let sent = BagReader::open(&bag).unwrap();
    let t = sent
        .info
        .topics
        .iter()
        .position(|t| t.name == DEPTH)
        .unwrap();
    let sent_t: Vec<u64> = sent
        .messages()
        .unwrap()
        .iter()
        .filter(|m| m.topic == t)
        .map(|m| m.log_time_ns)
        .collect();
    let got_t: Vec<u64> = BagReader::open(&rec)
        .unwrap()
        .messages()
        .unwrap()
        .iter()
        .map(|m| m.log_time_ns)
        .collect();
    println!(
        "subscriber: {} of {} depth frames received",
        got_t.len(),
        sent_t.len()
    );
    if got_t.len() == sent_t.len() && got_t.len() > 2 {
        // Arrival spacing against the bag's spacing, frame by frame.
        let err: Vec<f64> = got_t
            .windows(2)
            .zip(sent_t.windows(2))
            .map(|(g, s)| ((g[1] - g[0]) as f64 - (s[1] - s[0]) as f64).abs() * 1e-6)
            .collect();
        println!("subscriber interval error: {}", quantiles(err));
    }
    if got_t.len() > 2 {
        let gaps: Vec<f64> = got_t
            .windows(2)
            .map(|g| (g[1] - g[0]) as f64 * 1e-6)
            .collect();
        println!("subscriber inter-arrival: {}", quantiles(gaps));
    }
}
