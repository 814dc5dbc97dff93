//! Offline replay speed: a 20 s bag of 30 Hz 640x480 16UC1 depth and joint states
//! with an instruction every second, and a scenario bag from `mmcgan bag synth` (six
//! areas, 30 Hz depth, 50 Hz joints, 20 instructions), each replayed three times by
//! `target/release/mmcgan replay` (which reads, decompresses, decodes and runs the
//! node's logic, captures included).
//!
//! `cargo build --release && cargo bench --bench replay`

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use mmcgan::depth::DepthImage;
use mmcgan::interfaces::msgs::Image;

#[path = "../tests/common/areas.rs"]
mod areas;
#[path = "../tests/common/bags.rs"]
mod bags;
use bags::{BagBuilder, DEPTH, IMAGE, JOINT_STATE, at, hsr_joints};

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let exe = root.join("target/release/mmcgan");
    assert!(exe.is_file(), "build first: cargo build --release");
    let dir = tempfile::tempdir().unwrap();
    let areas = areas::write(dir.path(), &[areas::live_desk("0.74")]);
    let img = DepthImage::read_png(&root.join("config/observations/desk-3-left.png")).unwrap();
    let bag = dir.path().join("bag");
    let t = Instant::now();
    let mut b = BagBuilder::create(&bag);
    let seconds = 20;
    for k in 0..seconds * 30 {
        let s = f64::from(k) / 30.0;
        // The head alternates between the desk and elsewhere every 2 s.
        let pan = if (k / 60) % 2 == 0 { 0.5 } else { -1.0 };
        b.message(
            "/joint_states",
            JOINT_STATE,
            at(s),
            &hsr_joints(0.2, pan, -0.515),
        );
        let msg = Image::depth_16uc1(&img, 1000.0 + s);
        b.message(DEPTH, IMAGE, at(s + 0.001), &msg);
        if k % 30 == 15 {
            b.string("/instruction", at(s + 0.002), "Put the book on the desk.");
        }
    }
    let info = b.finish();
    let size: u64 = std::fs::read_dir(&bag)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    println!(
        "wrote {} messages ({seconds} s at 30 Hz) in {:.2} s, {:.1} MB on disk (zstd)",
        info.message_count,
        t.elapsed().as_secs_f64(),
        size as f64 / 1e6
    );
    let synth = dir.path().join("synth");
    let o = Command::new(&exe)
        .args(["bag", "synth", "--out"])
        .arg(&synth)
        .args(["--seed", "5", "--areas", "6", "--instructions", "20"])
        .current_dir(&root)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (name, b, a) in [
        ("20 s alternating", &bag, areas.clone()),
        ("synth tour", &synth, synth.join("areas.toml")),
    ] {
        for run in 0..3 {
            let out = dir.path().join(format!("out-{run}-{}", name.len()));
            let o = Command::new(&exe)
                .arg("replay")
                .arg(b)
                .arg("--out")
                .arg(&out)
                .arg("--areas")
                .arg(&a)
                .current_dir(&root)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let text = String::from_utf8_lossy(&o.stdout);
            let line = text
                .lines()
                .find(|l| l.starts_with("replayed"))
                .unwrap_or("");
            println!("{name}, run {run}: {line}");
        }
    }
}
