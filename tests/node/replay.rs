//! `mmcgan replay` over a bag made here: live capture from the depth stream, answers
//! in order with their statuses, deterministic across runs.

use crate::common::{areas, depth_msg, root};

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::bags::{BagBuilder, DEPTH, IMAGE, JOINT_STATE, at, hsr_joints};
use mmcgan::bag::BagReader;
use mmcgan::interfaces::cdr;
use mmcgan::interfaces::msgs::{TargetAreaLikelihoodArray as Answer, time_from_secs};

fn scenario(dir: &Path) -> (PathBuf, PathBuf) {
    scenario_in(dir, "")
}

/// The scenario with every topic under the namespace `ns` ("" for the root).
fn scenario_in(dir: &Path, ns: &str) -> (PathBuf, PathBuf) {
    let areas = areas::write(dir, &[areas::fixed_table(false), areas::live_desk("0.74")]);
    let frame = depth_msg("desk-3-left.png", 0.0);
    let bag = dir.join(format!("scenario{}", ns.replace('/', "-")));
    let mut b = BagBuilder::create(&bag);
    let (depth, joints) = (format!("{ns}{DEPTH}"), format!("{ns}/joint_states"));
    let (instruction, context) = (format!("{ns}/instruction"), format!("{ns}/context"));
    // The head is turned away for the first second, then on the desk.
    for k in 0..60 {
        let s = f64::from(k) / 30.0;
        let pan = if s < 1.0 { -1.0 } else { 0.5 };
        b.message(&joints, JOINT_STATE, at(s), &hsr_joints(0.2, pan, -0.515));
        let mut msg = frame.clone();
        msg.header.stamp = time_from_secs(1000.0 + s);
        if k == 40 {
            msg.encoding = "rgb8".into(); // a fault in the stream
        }
        b.message(&depth, IMAGE, at(s + 0.005), &msg);
    }
    b.string(&instruction, at(0.5), "Put the book on the desk.")
        .string(&context, at(1.4), "The robot is holding the book.")
        .string(&instruction, at(1.5), "Put the book on the desk.")
        .string(&instruction, at(1.6), "");
    b.finish();
    (bag, areas)
}

fn replay(bag: &Path, areas: &Path, out: &Path) -> Vec<Answer> {
    replay_with(bag, areas, out, &[])
}

fn run_replay(bag: &Path, areas: &Path, out: &Path, ros_args: &[&str]) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mmcgan"));
    c.arg("replay")
        .arg(bag)
        .arg("--out")
        .arg(out)
        .arg("--areas")
        .arg(areas)
        .current_dir(root());
    if !ros_args.is_empty() {
        c.arg("--ros-args").args(ros_args);
    }
    c.output().unwrap()
}

fn replay_with(bag: &Path, areas: &Path, out: &Path, ros_args: &[&str]) -> Vec<Answer> {
    let o = run_replay(bag, areas, out, ros_args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("3 instruction(s) answered, 1 ok, 1 partial, 1 error"),
        "{text}"
    );
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(log.contains("rgb8"), "{log}");
    std::fs::read_to_string(out.join("answers.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn replay_answers_like_the_node_and_repeats_itself() {
    let dir = tempfile::tempdir().unwrap();
    let (bag, areas) = scenario(dir.path());
    let a = replay(&bag, &areas, &dir.path().join("r1"));
    assert_eq!(a.len(), 3);
    assert_eq!(a[0].status, Answer::STATUS_PARTIAL);
    assert_eq!(a[0].unscored[0].area_id, "live-desk");
    assert!(a[0].context_defaulted);
    assert_eq!(a[1].status, Answer::STATUS_OK, "{}", a[1].message);
    assert_eq!(a[1].context, "The robot is holding the book.");
    let d = a[1]
        .areas
        .iter()
        .find(|t| t.area_id == "live-desk")
        .unwrap();
    assert!(d.live_capture && d.observation_stamp.sec == 1001);
    assert_eq!(a[1].header.stamp.sec, 1001);
    assert_eq!(a[2].status, Answer::STATUS_ERROR);
    assert_eq!(a.iter().map(|x| x.sequence).collect::<Vec<_>>(), [1, 2, 3]);
    // The answers bag holds the same messages.
    let r = BagReader::open(&dir.path().join("r1/answers")).unwrap();
    let m = r.messages().unwrap();
    assert_eq!(m.len(), 3);
    let first: Answer = cdr::decode(&m[0].data).unwrap();
    assert_eq!(first, a[0]);
    // A second run gives the same answers (the latency field aside).
    let mut b = replay(&bag, &areas, &dir.path().join("r2"));
    let mut a = a;
    for x in a.iter_mut().chain(b.iter_mut()) {
        x.latency_ms = 0.0;
    }
    assert_eq!(a, b);
}

/// Replay resolves the node's topics as the node does: a bag recorded from a node in
/// /robot2 replays the same with `-r __ns:=/robot2`, and not at all without it.
#[test]
fn replay_follows_the_node_namespace() {
    let dir = tempfile::tempdir().unwrap();
    let (root_bag, areas) = scenario(dir.path());
    let (ns_bag, _) = scenario_in(dir.path(), "/robot2");
    let mut a = replay(&root_bag, &areas, &dir.path().join("r-root"));
    let mut b = replay_with(
        &ns_bag,
        &areas,
        &dir.path().join("r-ns"),
        &["-r", "__ns:=/robot2"],
    );
    for x in a.iter_mut().chain(b.iter_mut()) {
        x.latency_ms = 0.0;
    }
    assert_eq!(a, b);
    let o = run_replay(&ns_bag, &areas, &dir.path().join("r-none"), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("0 instruction(s) answered"), "{text}");
    assert!(text.contains("not read by the node: /robot2/"), "{text}");
    let answers = BagReader::open(&dir.path().join("r-ns/answers")).unwrap();
    assert_eq!(
        answers.info.topics[0].name,
        "/robot2/target_area_likelihood"
    );
}
