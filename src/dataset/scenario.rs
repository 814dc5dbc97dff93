//! Scenario bags from the data set generator (`mmcgan bag synth`): the robot stands among furniture, its
//! head visits several candidate areas in turn (depth at the camera's rate, joint
//! states, camera height, with the timing of a real HSR), and an operator sends
//! contexts and instructions. The generator knows the scene of every area, so the
//! rule's class of every area for every instruction is written beside the messages
//! (metadata.yaml `custom_data`, key [`EXPECTED_KEY`], JSON), with the areas file the
//! node needs (`areas.toml` inside the bag directory: capture poses, target heights).
//!
//! What is simplified, and why: each area's depth frame is rendered once (the
//! generator's sensor model, noise included) and repeated while the head rests on it,
//! so a scene does not flicker frame to frame as a real Xtion's would; it keeps the
//! committed test bags to a few megabytes (zstd finds the repeats) and makes live and
//! offline runs see the same pixels whichever frame they capture. The areas stand
//! around the robot at different head pans; each keeps the arm lift and tilt the
//! generator drew for it, and the depth image is the one rendered from that pose.
//! While the head turns, the first half of the move shows the area it leaves, the
//! second half the one it approaches.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::catalog::Catalog;
use super::generate::{GenOptions, Preset, draw_scene, scene_facts};
use super::language;
use super::scene::Scene;
use super::sensor::capture;
use crate::bag::expected::{EXPECTED_KEY, Expected};
use crate::bag::qos::{COMMANDS, SENSOR};
use crate::bag::{BagError, BagInfo, BagWriter, qos};
use crate::domain::furniture::FurnitureKind;
use crate::domain::rule::rule;
use crate::geometry::hsr;
use crate::interfaces::cdr;
use crate::interfaces::msgs::{
    Float64, Header, Image, JointState, XTION_DEPTH_FRAME, time_from_secs,
};
use crate::measure::AreaMap;
use crate::rng::{Rng, derive_seed};

/// metadata.yaml `custom_data` key of the scenario's description (JSON [`SynthOptions`]).
pub const SCENARIO_KEY: &str = "mmcgan.scenario";

pub use crate::interfaces::DEPTH_TOPIC;
pub const JOINTS_TOPIC: &str = "/joint_states";
pub const CAMERA_HEIGHT_TOPIC: &str = "/camera_height";
pub const INSTRUCTION_TOPIC: &str = "/instruction";
pub const CONTEXT_TOPIC: &str = "/context";

/// The bag's start: 2026-01-01T00:00:00Z, fixed so that a seed gives the same bytes.
const T0_NS: u64 = 1_767_225_600_000_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Scenario {
    /// The head visits every area, one instruction comes mid-tour, the rest after.
    Tour,
    /// The tour with faults: an instruction before any observation, a gap of
    /// dropped frames, frames arriving late and out of order, a frame with a wrong
    /// encoding, a NaN camera height, then the camera height topic and finally the
    /// depth stream going silent while instructions keep coming.
    Faults,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SynthOptions {
    pub seed: u64,
    pub scenario: Scenario,
    /// Candidate areas the head visits (1 to 8).
    pub areas: usize,
    /// Instructions after the tour (1 to 100); the tour adds one mid-way.
    pub instructions: usize,
    /// Depth frame rate, Hz (the Xtion runs at 30).
    pub depth_hz: f64,
    /// Seconds the head rests on each area.
    pub dwell_s: f64,
}

/// A scenario option outside what a scenario can be made with, by its flag.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--{flag} {value}: {range}")]
pub struct OptionError {
    pub flag: &'static str,
    pub value: f64,
    pub range: &'static str,
}

impl SynthOptions {
    pub fn check(&self) -> Result<(), OptionError> {
        let bad = |flag, value, range| Err(OptionError { flag, value, range });
        if !(1..=8).contains(&self.areas) {
            return bad("areas", self.areas as f64, "1 to 8");
        }
        if !(1..=100).contains(&self.instructions) {
            return bad("instructions", self.instructions as f64, "1 to 100");
        }
        if !(self.depth_hz.is_finite() && (1.0..=60.0).contains(&self.depth_hz)) {
            return bad("depth-hz", self.depth_hz, "1 to 60");
        }
        if !(self.dwell_s.is_finite() && (0.5..=30.0).contains(&self.dwell_s)) {
            return bad("dwell", self.dwell_s, "0.5 to 30 s");
        }
        Ok(())
    }
}

/// One area of the scenario: its scene, where the head looks to see it, its frame.
struct Stop {
    id: String,
    kind: FurnitureKind,
    map: AreaMap,
    height: f64,
    scene: Scene,
    pan: f64,
    frame: Vec<u8>,
}

/// Head speed (rad/s) while turning, about the HSR's head joint limit.
const HEAD_SPEED: f64 = 0.8;

#[derive(Debug, Clone, Copy)]
struct Pose {
    pan: f64,
    tilt: f64,
    lift: f64,
}

/// The head's pose over time: rests and moves. During a move the lift and tilt reach
/// their targets at 60 % of it and the pan keeps turning to the end, so the camera
/// height is final before the head stops (what the node may read at capture).
struct Trajectory {
    /// (start, end, from, to): from == to while resting.
    segments: Vec<(f64, f64, Pose, Pose)>,
}

impl Trajectory {
    fn at(&self, t: f64) -> Pose {
        let seg = self
            .segments
            .iter()
            .find(|s| t < s.1)
            .or(self.segments.last())
            .copied();
        let Some((a, b, p, q)) = seg else {
            return Pose {
                pan: 0.0,
                tilt: 0.0,
                lift: 0.0,
            };
        };
        let u = if b > a {
            ((t - a) / (b - a)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let v = (u / 0.6).min(1.0);
        Pose {
            pan: p.pan + (q.pan - p.pan) * u,
            tilt: p.tilt + (q.tilt - p.tilt) * v,
            lift: p.lift + (q.lift - p.lift) * v,
        }
    }
}

fn image(frame: &[u8], stamp: f64, encoding: &str) -> Image {
    Image {
        header: Header {
            stamp: time_from_secs(stamp),
            frame_id: XTION_DEPTH_FRAME.into(),
        },
        height: 480,
        width: 640,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: 1280,
        data: frame.to_vec(),
    }
}

fn joints(p: Pose, stamp: f64) -> JointState {
    JointState {
        header: Header {
            stamp: time_from_secs(stamp),
            frame_id: String::new(),
        },
        name: vec![
            "arm_lift_joint".into(),
            "head_pan_joint".into(),
            "head_tilt_joint".into(),
        ],
        position: vec![p.lift, p.pan, p.tilt],
        velocity: vec![],
        effort: vec![],
    }
}

/// What [`synth`] wrote.
pub struct SynthReport {
    pub info: BagInfo,
    pub areas: Vec<String>,
    pub expected: Vec<Expected>,
}

/// Writes the scenario bag `out` (a directory that must not exist).
pub fn synth(out: &Path, o: &SynthOptions) -> Result<SynthReport, BagError> {
    o.check().map_err(|e| BagError::Usage {
        path: out.to_path_buf(),
        why: e.to_string(),
    })?;
    let opts = GenOptions::new(Preset::Paper, o.seed);
    let cat = Catalog::paper();
    let mut rng = Rng::for_stream(o.seed, &[0xBA65]);

    // Areas: distinct, of as many furniture kinds as there are areas to visit.
    let mut by_kind: Vec<Vec<usize>> = FurnitureKind::ALL
        .iter()
        .map(|k| cat.areas_of(*k).map(|(i, _)| i).collect())
        .collect();
    for v in &mut by_kind {
        rng.shuffle(v);
    }
    let mut chosen = Vec::new();
    let mut k = rng.below(4);
    while chosen.len() < o.areas {
        if let Some(a) = by_kind[k % 4].pop() {
            chosen.push(a);
        }
        k += 1;
    }
    let mut stops = Vec::new();
    for (j, &a) in chosen.iter().enumerate() {
        let count = rng.below(9);
        let scene = draw_scene(&cat, a, count, &mut rng);
        let img = capture(
            &cat,
            &scene,
            &opts.sensor,
            derive_seed(o.seed, &[0xF7A3, j as u64]),
        );
        let area = &cat.areas[a];
        stops.push(Stop {
            id: area.id.clone(),
            kind: area.kind,
            map: area.map_entry(&cat.instances[area.instance]),
            height: area.height,
            // The areas stand around the robot 0.8 rad apart, within the pan range.
            pan: (1.2 - 0.8 * j as f64 + scene.robot.head_pan)
                .clamp(hsr::HEAD_PAN_MIN, hsr::HEAD_PAN_MAX),
            frame: img.data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            scene,
        });
    }

    // The head's path: from a home pose to each area in turn.
    let mut segments = Vec::new();
    let home = Pose {
        pan: 1.6,
        tilt: 0.0,
        lift: 0.0,
    };
    let mut t = 0.0;
    let mut at = home;
    let settle = 0.6;
    segments.push((t, t + settle, at, at));
    t += settle;
    let mut rests = Vec::new();
    for s in &stops {
        let to = Pose {
            pan: s.pan,
            tilt: s.scene.robot.head_tilt,
            lift: s.scene.robot.arm_lift,
        };
        let d = ((to.pan - at.pan).abs().max((to.tilt - at.tilt).abs()) / HEAD_SPEED).max(0.5);
        segments.push((t, t + d, at, to));
        t += d;
        segments.push((t, t + o.dwell_s, to, to));
        rests.push((t, t + o.dwell_s));
        t += o.dwell_s;
        at = to;
    }
    let tour_end = t;
    // Instructions: one mid-tour (after the first area), the rest after the tour,
    // each with its context 0.2 s before.
    let mut times = Vec::new();
    if o.scenario == Scenario::Faults {
        times.push(0.2);
    }
    if stops.len() > 1 {
        times.push(rests[0].1 - 0.3);
    }
    for i in 0..o.instructions {
        times.push(tour_end + 0.5 + 0.7 * i as f64);
    }
    let end = times.last().copied().unwrap_or(tour_end) + 0.5;
    segments.push((t, end + 1.0, at, at));
    let path = Trajectory { segments };

    // Large chunks let zstd find the repeated frames of a resting head (its window
    // reaches back a few frames), which keeps scenario bags small.
    let mut bag = BagWriter::create_with_chunks(out, 64 << 20)?;
    let sensor_qos = qos::offered_yaml(&SENSOR);
    let command_qos = qos::offered_yaml(&COMMANDS);
    let state_qos = qos::offered_yaml(&ros2_client::QosProfile {
        history: ros2_client::qos::History::KeepLast { depth: 10 },
        ..COMMANDS
    });
    let t_depth = bag.add_topic(DEPTH_TOPIC, "sensor_msgs/msg/Image", &sensor_qos)?;
    let t_joints = bag.add_topic(JOINTS_TOPIC, "sensor_msgs/msg/JointState", &state_qos)?;
    let t_height = bag.add_topic(CAMERA_HEIGHT_TOPIC, "std_msgs/msg/Float64", &state_qos)?;
    let t_context = bag.add_topic(CONTEXT_TOPIC, "std_msgs/msg/String", &command_qos)?;
    let t_instr = bag.add_topic(INSTRUCTION_TOPIC, "std_msgs/msg/String", &command_qos)?;

    // Every message as (log time ns, order, topic, bytes), sorted at the end.
    let mut msgs: Vec<(u64, usize, usize, Vec<u8>)> = Vec::new();
    let ns = |s: f64| T0_NS + (s * 1e9).round() as u64;
    let enc_err = |e: crate::interfaces::cdr::CdrError| BagError::Usage {
        path: out.to_path_buf(),
        why: e.to_string(),
    };
    let push = |msgs: &mut Vec<_>, log: f64, topic: usize, data: Vec<u8>| {
        let n = msgs.len();
        msgs.push((ns(log), n, topic, data));
    };
    let stamp0 = T0_NS as f64 * 1e-9;
    let faults = o.scenario == Scenario::Faults;
    let rest_of = |j: usize| rests.get(j).copied().unwrap_or((f64::MAX, f64::MAX));

    // Depth: which area the camera sees at time t.
    let seen = |t: f64| -> usize {
        let mut idx = 0;
        for (j, (start, _)) in rests.iter().enumerate() {
            // The move into area j lasts from the previous rest's end to `start`.
            let move_start = if j == 0 { settle } else { rests[j - 1].1 };
            if t >= (move_start + start) / 2.0 {
                idx = j;
            }
        }
        idx
    };
    let period = 1.0 / o.depth_hz;
    let n_frames = (end / period).floor() as usize;
    let depth_silent_from = tour_end + 0.5 + 0.7 * (o.instructions as f64 / 2.0).floor();
    for f in 0..n_frames {
        let t = f as f64 * period;
        if faults {
            // A gap of dropped frames in the middle of the second area's rest.
            let (a, b) = rest_of(1.min(stops.len() - 1));
            let mid = (a + b) / 2.0;
            if stops.len() > 1 && (mid - 0.25..mid + 0.25).contains(&t) {
                continue;
            }
            if t >= depth_silent_from {
                break;
            }
        }
        let mut latency = 0.008 + 0.004 * ((f * 7919) % 13) as f64 / 13.0;
        if faults {
            // Late frames: the last 0.3 s of the last area's rest arrive 250 ms late,
            // after newer joint states.
            let (_, b) = rest_of(stops.len() - 1);
            if (b - 0.3..b).contains(&t) {
                latency += 0.25;
            }
        }
        let s = &stops[seen(t)];
        let mut encoding = "16UC1";
        if faults && (f == (rest_of(0).0 / period).ceil() as usize + 3) {
            encoding = "rgb8";
        }
        let data = cdr::encode(&image(&s.frame, stamp0 + t, encoding)).map_err(enc_err)?;
        push(&mut msgs, t + latency, t_depth, data);
    }
    // Joint states at 50 Hz, camera height at 10 Hz.
    let n_joints = (end / 0.02).floor() as usize;
    for i in 0..n_joints {
        let t = i as f64 * 0.02;
        let p = path.at(t);
        push(
            &mut msgs,
            t + 0.001,
            t_joints,
            cdr::encode(&joints(p, stamp0 + t)).map_err(enc_err)?,
        );
        if i % 5 == 0 {
            if faults && stops.len() > 1 && t >= rest_of(1).0 {
                continue;
            }
            let mut h = hsr::camera_height(p.lift, p.tilt);
            if faults && i == 25 {
                h = f64::NAN;
            }
            push(
                &mut msgs,
                t + 0.002,
                t_height,
                cdr::encode(&Float64 { data: h }).map_err(enc_err)?,
            );
        }
    }
    // Operator: contexts and instructions, and their expected classes.
    let mut expected = Vec::new();
    let mut text_rng = Rng::for_stream(o.seed, &[0x7E87]);
    for (i, &t) in times.iter().enumerate() {
        let mut spec = language::random_spec(&mut rng);
        if spec.instruction_furniture.is_some() && rng.chance(0.7) {
            spec.instruction_furniture = Some(stops[rng.below(stops.len())].kind);
        }
        let instruction = language::instruction(&spec, &mut text_rng);
        let context = language::context(&spec, &mut text_rng);
        push(
            &mut msgs,
            t - 0.2,
            t_context,
            cdr::encode(&context).map_err(enc_err)?,
        );
        push(
            &mut msgs,
            t,
            t_instr,
            cdr::encode(&instruction).map_err(enc_err)?,
        );
        let classes = stops
            .iter()
            .map(|s| {
                let v = rule(&scene_facts(&cat, &s.scene, spec, &opts));
                (s.id.clone(), v.class.name().to_string())
            })
            .collect();
        expected.push(Expected {
            index: i,
            log_time_ns: ns(t),
            instruction,
            context,
            classes,
        });
    }
    msgs.sort_by_key(|m| (m.0, m.1));
    for (log, _, topic, data) in &msgs {
        bag.write(*topic, *log, data)?;
    }
    let json_err = |e: serde_json::Error| BagError::Usage {
        path: out.to_path_buf(),
        why: e.to_string(),
    };
    bag.set_custom_data(
        EXPECTED_KEY,
        &serde_json::to_string(&expected).map_err(json_err)?,
    );
    bag.set_custom_data(SCENARIO_KEY, &serde_json::to_string(o).map_err(json_err)?);
    let info = bag.finish()?;

    // The areas file the node needs for this bag.
    let mut toml = format!(
        "# Candidate areas of the scenario bag made by `mmcgan bag synth --seed {} --scenario {}`.\n\
         # Live capture only: each area is observed when the head rests on its pose.\n",
        o.seed,
        serde_json::to_string(&o.scenario)
            .unwrap_or_default()
            .trim_matches('"')
    );
    for s in &stops {
        toml += &format!(
            "\n[[area]]\nid = {:?}\nfurniture = {:?}\ntarget_height = {:.6}\nsize = [{:.6}, {:.6}]\n{}reach = {:.6}\n{}capture = {{ head_pan = {:.6}, head_tilt = {:.6} }}\n",
            s.id,
            s.kind.name(),
            s.height,
            s.map.size_m[0],
            s.map.size_m[1],
            if s.map.clearance_m.is_finite() {
                format!("clearance = {:.6}\n", s.map.clearance_m)
            } else {
                String::new()
            },
            s.map.reach_depth_m,
            s.map
                .side_edges_m
                .map(|[r, l]| format!("side_edges = [{r:.6}, {l:.6}]\n"))
                .unwrap_or_default(),
            s.pan,
            s.scene.robot.head_tilt
        );
    }
    std::fs::write(out.join("areas.toml"), toml).map_err(|error| BagError::Io {
        path: out.join("areas.toml"),
        error,
    })?;
    Ok(SynthReport {
        info,
        areas: stops.iter().map(|s| s.id.clone()).collect(),
        expected,
    })
}
