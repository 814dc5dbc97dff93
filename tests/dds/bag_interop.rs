//! Our bags open in rosbags (an independent rosbag2 implementation, PyPI) and its
//! bags open here: standard types and the node's own answer type, whose definition
//! travels in the bag's schema. rosbags is installed into target/pydeps when missing
//! (`cargo test -- --skip interop` leaves these tests out).

use crate::common::bags::{BagBuilder, DEPTH, IMAGE, JOINT_STATE};
use crate::common::python_deps;

use std::path::PathBuf;
use std::process::Command;

use mmcgan::bag::BagReader;
use mmcgan::interfaces::cdr;
use mmcgan::interfaces::msgs::{
    Clock, Header, Image, JointState, TargetAreaLikelihood, TargetAreaLikelihoodArray,
    UnscoredArea, time_from_secs,
};

fn script(args: &[&str]) -> String {
    let out = Command::new("python3")
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/interop/rosbags_check.py"))
        .args(args)
        .env(
            "PYTHONPATH",
            python_deps("rosbags.highlevel, numpy", "rosbags==0.11.9"),
        )
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn rosbags_reads_our_bag() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("ours");
    let mut b = BagBuilder::create(&bag);
    let t0 = 1_700_000_000_000_000_000u64;
    b.string("/instruction", t0, "Put the milk away.");
    let img = Image {
        header: Header {
            stamp: time_from_secs(1.5),
            frame_id: "cam".into(),
        },
        height: 2,
        width: 3,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: 6,
        data: vec![1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
    };
    b.message(DEPTH, IMAGE, t0 + 1, &img);
    let js = JointState {
        name: vec!["head_tilt_joint".into()],
        position: vec![-0.5],
        ..JointState::default()
    };
    b.message("/joint_states", JOINT_STATE, t0 + 2, &js);
    let clock = Clock {
        clock: time_from_secs(12.25),
    };
    b.message("/clock", "rosgraph_msgs/msg/Clock", t0 + 3, &clock);
    let ans = TargetAreaLikelihoodArray {
        sequence: 3,
        status: TargetAreaLikelihoodArray::STATUS_PARTIAL,
        instruction: "Put the milk away.".into(),
        areas: vec![TargetAreaLikelihood {
            area_id: "table-1".into(),
            probabilities: [0.5, 0.25, 0.125, 0.125],
            rank: 1,
            ..TargetAreaLikelihood::default()
        }],
        unscored: vec![UnscoredArea {
            area_id: "shelf".into(),
            ..UnscoredArea::default()
        }],
        ..TargetAreaLikelihoodArray::default()
    };
    let answer_type = "mmcgan_msgs/msg/TargetAreaLikelihoodArray";
    b.message("/target_area_likelihood", answer_type, t0 + 4, &ans);
    b.finish();

    let lines: Vec<serde_json::Value> = script(&["read", bag.to_str().unwrap()])
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 5);
    assert_eq!(lines[0]["msg"]["data"], "Put the milk away.");
    assert_eq!(lines[0]["t"], t0);
    assert_eq!(lines[1]["msg"]["first"], serde_json::json!([1, 2, 3, 4]));
    assert_eq!(lines[1]["msg"]["bytes"], 12);
    assert_eq!(lines[2]["msg"]["position"], serde_json::json!([-0.5]));
    assert_eq!(lines[3]["msg"]["nanosec"], 250_000_000);
    let a = &lines[4]["msg"];
    assert_eq!(
        lines[4]["type"],
        "mmcgan_msgs/msg/TargetAreaLikelihoodArray"
    );
    assert_eq!(
        (a["sequence"].as_u64(), a["status"].as_u64()),
        (Some(3), Some(1))
    );
    assert_eq!(
        a["areas"][0],
        serde_json::json!(["table-1", [0.5, 0.25, 0.125, 0.125], 1])
    );
    assert_eq!(a["unscored"], serde_json::json!(["shelf"]));
}

#[test]
fn we_read_a_rosbags_bag() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("theirs");
    script(&["write", bag.to_str().unwrap()]);
    let r = BagReader::open(&bag).unwrap();
    assert_eq!(r.info.message_count, 2);
    let m = r.messages().unwrap();
    let img: Image = cdr::decode(&m[0].data).unwrap();
    assert_eq!(
        (img.width, img.height, img.step, img.encoding.as_str()),
        (4, 3, 8, "16UC1")
    );
    assert_eq!(img.data, (0..24).collect::<Vec<u8>>());
    assert_eq!((img.header.stamp.sec, img.header.stamp.nanosec), (5, 7));
    assert_eq!(m[0].log_time_ns, 5_000_000_007);
    let s: String = cdr::decode(&m[1].data).unwrap();
    assert_eq!(s, "Put the cup on the table.");
    assert_eq!(r.info.topics[m[1].topic].type_name, "std_msgs/msg/String");
    // And `mmcgan bag info` on it.
    let out = Command::new(env!("CARGO_BIN_EXE_mmcgan"))
        .args(["bag", "info"])
        .arg(&bag)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("Messages:          2") && text.contains("Type: sensor_msgs/msg/Image"),
        "{text}"
    );
}
