//! The node's logic on the shipped models and the default config, without DDS:
//! answers, ranking, live capture, metadata sources and bad input.

use crate::common::{areas, depth_msg, root};

use std::path::{Path, PathBuf};
use std::time::Instant;

use mmcgan::depth::DepthImage;
use mmcgan::interfaces::msgs::{
    DiagnosticStatus, Image, JointState, TargetAreaLikelihood as Tal,
    TargetAreaLikelihoodArray as Answer, UnscoredArea,
};
use mmcgan::model::predictor::Predictor;
use mmcgan::node::core::{Core, Settings};
use mmcgan::node::event;

fn core_with(areas: &Path) -> Core {
    let p = Predictor::load(&root().join("models")).unwrap();
    mmcgan::config::core_from_files(p, areas, Settings::default()).unwrap()
}

fn ask(core: &mut Core, text: &str, now: f64) -> Answer {
    core.on_instruction(Ok(text.to_string()), now, Instant::now())
}

fn joints(pan: f64, tilt: f64, lift: Option<f64>) -> JointState {
    let mut js = JointState {
        name: vec!["head_pan_joint".into(), "head_tilt_joint".into()],
        position: vec![pan, tilt],
        ..JointState::default()
    };
    if let Some(l) = lift {
        js.name.push("arm_lift_joint".into());
        js.position.push(l);
    }
    js
}

#[test]
fn default_config_ranks_every_area() {
    let mut core = core_with(&root().join("config/areas.toml"));
    let a = ask(
        &mut core,
        "Put the milk carton away on the table, please.",
        10.0,
    );
    assert_eq!(a.status, Answer::STATUS_OK, "{}", a.message);
    assert_eq!(a.sequence, 1);
    assert_eq!(a.areas.len(), 7);
    assert!(a.unscored.is_empty());
    assert!(a.context_defaulted);
    assert_eq!(a.header.stamp.sec, 10);
    for (i, t) in a.areas.iter().enumerate() {
        assert_eq!(t.rank as usize, i + 1);
        let sum: f32 = t.probabilities.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4, "{t:?}");
        assert!((t.binarised_score - t.probabilities[0] - t.probabilities[1]).abs() < 1e-6);
        let best = (0..4)
            .max_by(|&x, &y| t.probabilities[x].total_cmp(&t.probabilities[y]))
            .unwrap();
        assert_eq!(t.predicted_class as usize, best + 1);
        assert!(!t.live_capture);
    }
    assert!(
        a.areas
            .windows(2)
            .all(|w| w[0].binarised_score >= w[1].binarised_score)
    );
    // The "estimate" area: the generator's table is 0.95 m high.
    let t4 = a
        .areas
        .iter()
        .find(|t| t.area_id == "table-4/near-right")
        .unwrap();
    assert_eq!(t4.target_height_source, Tal::SOURCE_ESTIMATED);
    assert!(
        (t4.target_height - 0.95).abs() < 0.03,
        "{}",
        t4.target_height
    );
    // The same instruction gives the same ranking; a context changes the input.
    let b = ask(
        &mut core,
        "Put the milk carton away on the table, please.",
        11.0,
    );
    assert_eq!(b.sequence, 2);
    assert_eq!(
        a.areas.iter().map(|t| &t.area_id).collect::<Vec<_>>(),
        b.areas.iter().map(|t| &t.area_id).collect::<Vec<_>>()
    );
    core.on_context(Ok("The robot is holding the milk.".into()), 11.5);
    let c = ask(
        &mut core,
        "Put the milk carton away on the table, please.",
        12.0,
    );
    assert!(!c.context_defaulted);
    assert_eq!(c.context, "The robot is holding the milk.");
    assert_ne!(
        a.areas[0].probabilities,
        c.areas
            .iter()
            .find(|t| t.area_id == a.areas[0].area_id)
            .unwrap()
            .probabilities
    );
}

#[test]
fn every_bad_instruction_gets_one_error_answer() {
    let mut core = core_with(&root().join("config/areas.toml"));
    let long = "put it on the table ".repeat(300);
    let cases: Vec<(Result<String, mmcgan::node::core::DecodeError>, &str)> = vec![
        (Ok(String::new()), "empty"),
        (Ok("   ".into()), "empty"),
        (Ok(long), "bytes"),
        (Ok("zzzq xxyyq".into()), "no word"),
        (
            Err(mmcgan::node::core::DecodeError(
                "invalid utf-8 sequence".into(),
            )),
            "could not be decoded",
        ),
    ];
    for (i, (text, want)) in cases.into_iter().enumerate() {
        let a = core.on_instruction(text, 1.0, Instant::now());
        assert_eq!(a.sequence as usize, i + 1);
        assert_eq!(a.status, Answer::STATUS_ERROR);
        assert!(a.message.contains(want), "{want}: {}", a.message);
        assert!(a.areas.is_empty());
    }
    assert_eq!(core.instructions_answered(), 5);
    let d = core.diagnostics("n", 1.0, "");
    let instr = d
        .status
        .iter()
        .find(|s| s.name.ends_with("instructions"))
        .unwrap();
    assert_eq!(instr.level, DiagnosticStatus::WARN);
    assert!(
        instr
            .values
            .iter()
            .any(|kv| kv.key == "errors" && kv.value == "5")
    );
}

fn live_config(dir: &Path) -> PathBuf {
    areas::write(
        dir,
        &[
            areas::fixed_table(false),
            areas::live_desk("\"estimate\""),
            areas::live_shelf(),
        ],
    )
}

#[test]
fn live_capture_follows_the_head() {
    let dir = tempfile::tempdir().unwrap();
    let mut core = core_with(&live_config(dir.path()));
    // Nothing captured: the fixed area is scored, the live ones are listed.
    let a = ask(&mut core, "Put the book on the desk.", 1.0);
    assert_eq!(a.status, Answer::STATUS_PARTIAL, "{}", a.message);
    assert_eq!(a.areas.len(), 1);
    assert_eq!(a.unscored.len(), 2);
    assert!(
        a.unscored
            .iter()
            .all(|u| u.reason == UnscoredArea::REASON_NO_OBSERVATION)
    );

    // The head turns to the desk; the frame arrives: captured, camera height from the
    // kinematics (arm lift 0.2, tilt -0.515 -> 0.752 + 0.1 + ...).
    let lift = 0.2;
    let tilt = -0.515294;
    event::on_joint_states(&mut core, &joints(0.5, tilt, Some(lift)), 2.0);
    // A frame 20 ms after the head moved is not taken: it has not settled.
    event::on_depth(&mut core, &depth_msg("desk-3-left.png", 2.01), 2.02);
    let a = ask(&mut core, "Put the book on the desk.", 2.03);
    assert!(a.unscored.iter().any(|u| u.area_id == "live-desk"), "{a:?}");
    event::on_depth(&mut core, &depth_msg("desk-3-left.png", 2.01), 2.12);
    let a = ask(&mut core, "Put the book on the desk.", 2.13);
    assert_eq!(a.status, Answer::STATUS_PARTIAL, "{}", a.message);
    let d = a
        .areas
        .iter()
        .find(|t| t.area_id == "live-desk")
        .expect("captured");
    assert!(d.live_capture);
    assert_eq!(d.camera_height_source, Tal::SOURCE_DERIVED);
    let want = mmcgan::geometry::hsr::camera_height(lift, tilt);
    assert!((d.camera_height - want).abs() < 1e-9);
    assert_eq!(d.camera_angle_source, Tal::SOURCE_MEASURED);
    assert_eq!(d.target_height_source, Tal::SOURCE_ESTIMATED);
    assert_eq!(d.observation_stamp.sec, 2);
    assert_eq!(d.observation_stamp.nanosec, 10_000_000);

    // A camera height topic wins over the kinematics once the area is captured again.
    core.on_camera_height(1.142363, 3.0);
    event::on_joint_states(&mut core, &joints(0.5, tilt, Some(lift)), 3.2);
    event::on_depth(&mut core, &depth_msg("desk-3-left.png", 3.21), 3.21);
    let a = ask(&mut core, "Put the book on the desk.", 3.3);
    let d = a.areas.iter().find(|t| t.area_id == "live-desk").unwrap();
    assert_eq!(d.camera_height_source, Tal::SOURCE_MEASURED);
    assert!((d.camera_height - 1.142363).abs() < 1e-9);
    assert!((d.target_height - 0.74).abs() < 0.03, "{}", d.target_height);

    // The shelf by explicit request while the head is elsewhere: refused with a stale
    // frame, accepted with a fresh one.
    let e = core
        .on_capture(Ok("live-shelf".into()), 10.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("s old"), "{e}");
    // The answer says why the shelf is not scored.
    let a = ask(&mut core, "Put the book on the desk.", 10.0);
    let u = a
        .unscored
        .iter()
        .find(|u| u.area_id == "live-shelf")
        .unwrap();
    assert_eq!(u.reason, UnscoredArea::REASON_BAD_OBSERVATION);
    assert!(u.message.contains("s old"), "{}", u.message);
    assert!(
        core.on_capture(Ok("nowhere".into()), 10.0)
            .unwrap_err()
            .to_string()
            .contains("no area")
    );
    event::on_joint_states(&mut core, &joints(-0.8, 0.195, Some(0.3)), 10.0);
    event::on_depth(&mut core, &depth_msg("shelf-2-level-2.png", 10.1), 10.11);
    let a = ask(&mut core, "Put the book on the desk.", 10.2);
    assert_eq!(a.status, Answer::STATUS_OK, "{}", a.message);
    assert_eq!(a.areas.len(), 3);
}

#[test]
fn bad_frames_and_joints_are_reported_and_the_last_good_frame_kept() {
    let dir = tempfile::tempdir().unwrap();
    let mut core = core_with(&live_config(dir.path()));
    event::on_joint_states(&mut core, &joints(0.0, -0.5, None), 0.0);
    let good = depth_msg("desk-3-left.png", 1.0);
    let mut wrong_enc = good.clone();
    wrong_enc.encoding = "rgb8".into();
    let mut short = good.clone();
    short.data.truncate(1000);
    let mut bad_step = good.clone();
    bad_step.step = 100;
    let mut zeros = good.clone();
    zeros.data.iter_mut().for_each(|b| *b = 0);
    let nan = Image {
        encoding: "32FC1".into(),
        step: good.width * 4,
        data: std::iter::repeat_n(f32::NAN.to_le_bytes(), (good.width * good.height) as usize)
            .flatten()
            .collect(),
        ..good.clone()
    };
    let mut small = good.clone();
    small.width = 320;
    small.height = 240;
    small.step = 640;
    small.data.truncate(640 * 240);
    let mut absurd = good.clone();
    absurd.width = 1 << 30;
    let cases = [
        (wrong_enc, "rgb8"),
        (short, "bytes"),
        (bad_step, "step"),
        (zeros, "valid"),
        (nan, "valid"),
        (small, "320x240"),
        (absurd, "1073741824x480"),
    ];
    for (img, want) in cases {
        event::on_depth(&mut core, &img, 1.0);
        let d = core.diagnostics("n", 1.0, "");
        let depth = d.status.iter().find(|s| s.name.ends_with("depth")).unwrap();
        assert_eq!(depth.level, DiagnosticStatus::ERROR);
        assert!(
            depth.message.to_lowercase().contains(&want.to_lowercase()),
            "{want}: {}",
            depth.message
        );
    }
    let logs = core.drain_logs();
    assert!(!logs.is_empty());
    // Joint states whose arrays disagree, or NaN.
    let mut js = joints(0.5, -0.515294, Some(0.2));
    js.position.pop();
    event::on_joint_states(&mut core, &js, 1.0);
    let mut js = joints(0.5, f64::NAN, Some(0.2));
    event::on_joint_states(&mut core, &js, 1.0);
    js.position[1] = -0.515294;
    // No frame was ever good: the head on the desk captures nothing.
    event::on_joint_states(&mut core, &js, 1.0);
    let a = ask(&mut core, "Put the book on the desk.", 1.1);
    let u = a
        .unscored
        .iter()
        .find(|u| u.area_id == "live-desk")
        .unwrap();
    assert_eq!(u.reason, UnscoredArea::REASON_NO_OBSERVATION);
    // A good frame now, then a bad one: the good one stays and is captured.
    event::on_depth(&mut core, &good, 1.2);
    let mut wrong = good.clone();
    wrong.encoding = "bgr8".into();
    event::on_depth(&mut core, &wrong, 1.25);
    let a = ask(&mut core, "Put the book on the desk.", 1.3);
    assert!(a.areas.iter().any(|t| t.area_id == "live-desk"), "{a:?}");
    // A camera height that cannot be.
    core.on_camera_height(f64::NAN, 1.3);
    core.on_camera_height(-4.0, 1.3);
    let d = core.diagnostics("n", 1.3, "");
    let ch = d
        .status
        .iter()
        .find(|s| s.name.ends_with("camera height"))
        .unwrap();
    assert!(
        ch.values
            .iter()
            .any(|kv| kv.key == "topic_rejected" && kv.value == "2")
    );
}

#[test]
fn an_areas_file_with_nothing_valid() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("areas.toml");
    std::fs::write(&p, "# nothing here\n").unwrap();
    let mut core = core_with(&p);
    let a = ask(&mut core, "Put the cup on the table.", 1.0);
    assert_eq!(a.status, Answer::STATUS_ERROR);
    assert!(
        a.message.contains("names none") && a.message.contains("areas.toml"),
        "{}",
        a.message
    );
}

/// Area "t": the default table observation with its map entry, then `extra` lines.
fn fixed_table(extra: &str) -> String {
    let obs = root().join("config/observations/table-1-near-left.png");
    format!(
        "[[area]]\nid = \"t\"\nfurniture = \"table\"\ntarget_height = 0.72\nsize = [0.45, 0.55]\nreach = 0.22\n\
         observation = {{ depth = {obs:?}, camera_height = 1.108915, camera_angle = -0.525594 }}\n{extra}"
    )
}

#[test]
fn an_area_without_its_map_entry_stops_start_up_by_name() {
    // The shipped models read the area's map entry; an area without size and reach
    // cannot be scored, and start-up says which and what to add.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("areas.toml");
    let bare = "[[area]]\nid = \"bare\"\nfurniture = \"table\"\ntarget_height = 0.74\n\
                capture = { head_pan = 0.5, head_tilt = -0.5 }\n";
    std::fs::write(&p, fixed_table("") + bare).unwrap();
    let predictor = Predictor::load(&root().join("models")).unwrap();
    assert!(predictor.needs_map());
    let Err(err) = mmcgan::config::core_from_files(predictor, &p, Settings::default()) else {
        panic!("an area without its map entry was accepted");
    };
    let err = err.to_string();
    assert!(
        err.contains("area[1] (bare)") && err.contains("size") && err.contains("reach"),
        "{err}"
    );
}

#[test]
fn the_core_reads_latency_off_the_clock_it_is_given() {
    // The core reads no clock of its own: an answer's latency is what its clock says
    // of the instruction's arrival, and the diagnostics' percentiles follow.
    let areas = root().join("config/areas.toml");
    let mut core = core_with(&areas).with_clock(|_| std::time::Duration::from_micros(7250));
    let a = ask(&mut core, "Put the cup on the table.", 1.0);
    assert_eq!(a.status, Answer::STATUS_OK, "{}", a.message);
    assert_eq!(a.latency_ms, 7.25);
    let d = core.diagnostics("/target_area_node", 2.0, "models");
    let p50 = d
        .status
        .iter()
        .flat_map(|s| &s.values)
        .find(|kv| kv.key == "latency_ms_p50")
        .map(|kv| kv.value.clone());
    assert_eq!(p50.as_deref(), Some("7.250"));
}

#[test]
fn markers_for_areas_with_a_pose() {
    use mmcgan::interfaces::msgs::Marker;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("areas.toml");
    let live = "[[area]]\nid = \"live\"\nfurniture = \"desk\"\ntarget_height = 0.74\nsize = [0.45, 0.55]\nreach = 0.22\n\
                capture = { head_pan = 0.5, head_tilt = -0.5 }\npose = { frame = \"odom\", x = 0.0, y = 1.0, z = 0.74 }\n";
    std::fs::write(
        &p,
        fixed_table("pose = { x = 1.0, y = 2.0, z = 0.72 }\n") + live,
    )
    .unwrap();
    let mut core = core_with(&p);
    let a = ask(&mut core, "Put the cup on the table.", 5.0);
    let m = mmcgan::node::markers::markers(&a, &core.areas).unwrap();
    assert_eq!(m.markers.len(), 5);
    assert_eq!(m.markers[0].action, Marker::DELETEALL);
    let cube = &m.markers[1];
    assert_eq!(
        (cube.type_, cube.header.frame_id.as_str()),
        (Marker::CUBE, "map")
    );
    assert_eq!((cube.pose.position.x, cube.pose.position.y), (1.0, 2.0));
    let s = a.areas[0].binarised_score;
    assert!((cube.color.g - s).abs() < 1e-6 && (cube.color.r - (1.0 - s)).abs() < 1e-6);
    assert!(
        m.markers[2].text.starts_with("#1 t"),
        "{}",
        m.markers[2].text
    );
    assert_eq!(m.markers[3].header.frame_id, "odom");
    assert!(m.markers[4].text.contains("not scored"));
    // No poses, no markers.
    let mut plain = core_with(&root().join("config/areas.toml"));
    let a = ask(&mut plain, "Put the cup on the table.", 5.0);
    assert!(mmcgan::node::markers::markers(&a, &plain.areas).is_none());
}

/// The frozen (candle-free) extractor the node captures with gives the shipped E's
/// x_v: the same numbers as the candle forward used in training and evaluation.
#[test]
fn frozen_extractor_equals_candle_on_the_shipped_model() {
    use mmcgan::geometry::Meta;
    use mmcgan::model::extractor::VisualInput;
    let p = Predictor::load(&root().join("models")).unwrap();
    let candle = mmcgan::train::reference::extractor::Extractor::load(
        &root()
            .join("models")
            .join(mmcgan::model::predictor::EXTRACTOR_FILE),
    )
    .unwrap();
    let areas = mmcgan::config::load_areas(&root().join("config/areas.toml")).unwrap();
    for a in &areas.areas {
        let o = a.observation.as_ref().unwrap();
        let img = DepthImage::read_png(&o.depth).unwrap();
        let meta = Meta {
            camera_height_m: o.camera_height,
            target_height_m: 0.7,
            camera_angle_rad: o.camera_angle,
        };
        let input = VisualInput::new(p.extractor_config(), &img.to_metres(), meta).unwrap();
        let (xv, probs) = candle.features(&[&input]).unwrap();
        let (xv2, probs2) = p.extractor.features(&input).unwrap();
        let scale = xv.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        assert!(
            xv.iter()
                .zip(&xv2)
                .all(|(a, b)| (a - b).abs() <= 1e-4 * scale),
            "{}",
            a.id
        );
        assert!(
            probs
                .iter()
                .zip(&probs2)
                .all(|(a, b)| (a - b).abs() <= 1e-5),
            "{}",
            a.id
        );
    }
}

/// Issue 12: one absurd but finite joint reading (arm lift 1e16 m) used to size the
/// support-plane histogram from the derived camera height and abort the node. Joints
/// outside the HSR's ranges are refused where they enter; the head pose kept is the
/// last good one.
#[test]
fn absurd_joint_readings_are_refused_where_they_enter() {
    let dir = tempfile::tempdir().unwrap();
    let mut core = core_with(&live_config(dir.path()));
    let tilt = -0.515294;
    event::on_joint_states(&mut core, &joints(0.5, tilt, Some(0.2)), 1.0);
    for (pan, tilt, lift, name) in [
        (0.5, tilt, Some(1e16), "arm_lift_joint"),
        (0.5, tilt, Some(-0.5), "arm_lift_joint"),
        (100.0, tilt, Some(0.2), "head_pan_joint"),
        (0.5, -3.0, Some(0.2), "head_tilt_joint"),
    ] {
        event::on_joint_states(&mut core, &joints(pan, tilt, lift), 1.05);
        let d = core.diagnostics("n", 1.05, "");
        let j = d
            .status
            .iter()
            .find(|s| s.name.ends_with("joint states"))
            .unwrap();
        assert!(
            j.message.contains(name) && j.message.contains("outside"),
            "{name}: {}",
            j.message
        );
    }
    // The frame is captured with the last good reading (arm lift 0.2 m), and the
    // area whose height is estimated gets a plane fit, not an abort.
    event::on_depth(&mut core, &depth_msg("desk-3-left.png", 1.2), 1.2);
    let a = ask(&mut core, "Put the book on the desk.", 1.3);
    let d = a
        .areas
        .iter()
        .find(|t| t.area_id == "live-desk")
        .expect("captured with the good reading");
    let want = mmcgan::geometry::hsr::camera_height(0.2, tilt);
    assert!((d.camera_height - want).abs() < 1e-9, "{}", d.camera_height);
    assert_eq!(d.target_height_source, Tal::SOURCE_ESTIMATED);
    assert!(core.on_capture(Ok("live-desk".into()), 1.3).is_ok());
}

/// Issue 12: what a peer sends is bounded before it is repeated. A huge instruction
/// gets its one error answer with a clipped echo; a huge context is refused (the
/// answers say which context they used); a capture request naming an area without a
/// capture pose is refused, and the area keeps its pre-collected observation.
#[test]
fn huge_strings_and_pose_less_captures_are_refused_with_a_reason() {
    let dir = tempfile::tempdir().unwrap();
    let mut core = core_with(&live_config(dir.path()));
    let huge = "put the cup on the table ".repeat(400_000);
    let a = core.on_instruction(Ok(huge.clone()), 1.0, Instant::now());
    assert_eq!(a.status, Answer::STATUS_ERROR);
    assert!(a.message.contains("bytes"), "{}", a.message);
    assert!(
        a.instruction.len() < 300,
        "{} bytes echoed",
        a.instruction.len()
    );
    assert!(a.instruction.contains(&format!("({} bytes)", huge.len())));
    // Multi-byte characters are clipped at a boundary.
    let wide = "é".repeat(10_000);
    let a = core.on_instruction(Ok(wide), 1.0, Instant::now());
    assert!(a.instruction.starts_with('é') && a.instruction.len() < 300);

    core.on_context(Ok("The robot is holding the cup.".into()), 1.1);
    core.on_context(Ok(huge.clone()), 1.2);
    let a = ask(&mut core, "Put the cup on the table.", 1.3);
    assert_eq!(a.context, "The robot is holding the cup.");
    let d = core.diagnostics("n", 1.3, "");
    let instr = d
        .status
        .iter()
        .find(|s| s.name.ends_with("instructions"))
        .unwrap();
    assert!(
        instr
            .values
            .iter()
            .any(|kv| kv.key == "contexts_rejected" && kv.value == "1")
    );

    let e = core
        .on_capture(Ok("fixed".into()), 1.4)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no capture pose"), "{e}");
    let e = core.on_capture(Ok(huge), 1.4).unwrap_err().to_string();
    assert!(e.contains("no area") && e.len() < 600, "{} bytes", e.len());
    let a = ask(&mut core, "Put the cup on the table.", 1.5);
    assert!(
        a.areas
            .iter()
            .any(|t| t.area_id == "fixed" && !t.live_capture)
    );
    let logs = core.drain_logs();
    assert!(
        logs.iter().all(|(_, m)| m.len() < 1000),
        "a log line repeats a huge input"
    );
}

/// The node's shutdown path through the one event path it shares with replay: past the
/// drain, a context still applies in order, an instruction gets one unscored answer
/// that says why and uses that context, and frames are no longer captured.
#[test]
fn past_the_shutdown_drain_instructions_are_answered_unscored_in_order() {
    use mmcgan::node::event::{Event, SHUTTING_DOWN};
    let dir = tempfile::tempdir().unwrap();
    let mut core = core_with(&live_config(dir.path()));
    let now = Instant::now();
    let first = event::apply(
        &mut core,
        Event::instruction(Ok("Put the cup on the table.".into()), now),
        1.0,
        false,
    )
    .unwrap();
    assert_ne!(first.status, Answer::STATUS_ERROR, "{}", first.message);
    // The head on the live desk, settled, then frames while stopping: not captured.
    event::apply(
        &mut core,
        Event::joints(&joints(0.5, -0.515, Some(0.2))),
        1.0,
        true,
    );
    event::apply(
        &mut core,
        Event::joints(&joints(0.5, -0.515, Some(0.2))),
        3.0,
        true,
    );
    let frame = Event::Frame(Box::new(depth_msg("desk-3-left.png", 3.0)));
    assert!(event::apply(&mut core, frame, 3.0, true).is_none());
    let ctx = Event::context(Ok("The robot is holding the book.".into()));
    assert!(event::apply(&mut core, ctx, 3.1, true).is_none());
    let late = event::apply(
        &mut core,
        Event::instruction(Ok("Put the book on the desk.".into()), now),
        3.2,
        true,
    )
    .unwrap();
    assert_eq!(late.status, Answer::STATUS_ERROR);
    assert_eq!(late.message, SHUTTING_DOWN);
    assert_eq!(late.context, "The robot is holding the book.");
    assert_eq!(late.instruction, "Put the book on the desk.");
    assert_eq!(late.sequence, first.sequence + 1);
    // A service request past the drain: unscored, with its own context.
    let req = Event::request(
        "Put the cup on the desk.".into(),
        "The robot is holding the cup.".into(),
        now,
    );
    let r = event::apply(&mut core, req, 3.22, true).unwrap();
    assert_eq!(
        (r.status, r.message.as_str()),
        (Answer::STATUS_ERROR, SHUTTING_DOWN)
    );
    assert_eq!(r.context, "The robot is holding the cup.");
    // Refused for its context's length: the answer says so and shows the clip.
    let req = Event::request("Put the cup on the desk.".into(), "c".repeat(5000), now);
    let r = event::apply(&mut core, req, 3.23, false).unwrap();
    assert!(r.message.contains("context is 5000 bytes"), "{}", r.message);
    assert!(r.context.starts_with("ccc") && r.context.len() < 300);
    // Neither changed the node's context.
    assert_eq!(
        event::apply(
            &mut core,
            Event::instruction(Ok("Put it away.".into()), now),
            3.24,
            true
        )
        .unwrap()
        .context,
        "The robot is holding the book."
    );
    let before = event::apply(
        &mut core,
        Event::instruction(Ok("Put the book on the desk.".into()), now),
        3.25,
        false,
    )
    .unwrap();
    assert!(
        before.unscored.iter().any(|u| u.area_id == "live-desk"),
        "{before:?}"
    );
    // Still running, the same frame is captured: the stop was what kept it out.
    let frame = Event::Frame(Box::new(depth_msg("desk-3-left.png", 3.3)));
    event::apply(&mut core, frame, 3.3, false);
    let a = event::apply(
        &mut core,
        Event::instruction(Ok("Put the book on the desk.".into()), now),
        3.4,
        false,
    )
    .unwrap();
    let live = a.areas.iter().find(|t| t.area_id == "live-desk");
    assert!(live.is_some_and(|t| t.live_capture), "{a:?}");
}

#[test]
fn the_shipped_models_run_a_cgan_with_the_dnn_beside_it() {
    use mmcgan::model::discriminator::Method;
    // The design card's D is a CGAN whose game took part: a CGAN with a silent source
    // term, or one whose D rejects every fake, would be the DNN under another name.
    let dir = root().join("models");
    let cgan = Predictor::load(&dir).unwrap();
    assert_eq!(cgan.chosen.part.method, Method::Cgan);
    assert!(cgan.chosen.default);
    let game = cgan
        .chosen
        .part
        .adversarial
        .expect("the CGAN's game is recorded");
    assert!(game.source_weight >= 1.0 && game.lambda <= 1.0, "{game:?}");
    assert!(game.fake_share >= 0.5, "{game:?}");
    let told = game.source_acc.expect("D's real/fake accuracy");
    assert!(told > 0.5 && told <= 0.99, "{game:?}");
    assert!(game.fake_spread.expect("G's spread") >= 0.1, "{game:?}");
    // The DNN beside it, by parameter, and the comparison that made the CGAN the
    // default: non-inferior within a point on validation.
    let dnn = Predictor::load_with(&dir, "baseline").unwrap();
    assert_eq!(dnn.chosen.part.method, Method::Baseline);
    assert!(!dnn.chosen.default);
    let alt = &cgan.manifest.alternatives[0];
    let c = alt.default_minus_this.expect("the paired comparison");
    assert!(c.valid.low95 > -0.01, "{c:?}");
    // Two Ds, two answers to the same question.
    let areas = root().join("config/areas.toml");
    let answer = |p: Predictor| {
        let mut core = mmcgan::config::core_from_files(p, &areas, Settings::default()).unwrap();
        ask(&mut core, "Put the milk away on the table.", 1.0)
    };
    let (a, b) = (answer(cgan), answer(dnn));
    assert_eq!(a.status, Answer::STATUS_OK, "{}", a.message);
    assert_eq!(b.status, Answer::STATUS_OK, "{}", b.message);
    assert_ne!(
        a.areas.iter().map(|t| t.probabilities).collect::<Vec<_>>(),
        b.areas.iter().map(|t| t.probabilities).collect::<Vec<_>>()
    );
    // Both put a table first for an instruction that names one.
    for x in [&a, &b] {
        assert_eq!(x.areas[0].furniture, "table", "{:?}", x.areas[0]);
    }
}
