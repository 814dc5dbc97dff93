//! `mmcgan node` as a real process, talked to over DDS by a peer in this test, inside
//! a private network namespace the test makes itself (no packet leaves it). The outer
//! test re-runs this binary under `unshare -rn` with lo up; the inner run does the work.

use crate::common::peer::Peer;
use crate::common::{INNER, areas, depth_msg, root};

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use futures::StreamExt;
use ros2_client::qos::History;
use ros2_client::{Name, Node, Publisher, QosProfile};

use mmcgan::interfaces::msgs::{
    DiagnosticArray, DiagnosticStatus, Image, JointState, TargetAreaLikelihood as Tal,
    TargetAreaLikelihoodArray as Answer, time_from_secs,
};

fn in_netns(test: &str) {
    crate::common::in_netns(test, "17", &[]);
}

// The node's own commands profile: a peer that asks what the node offers.
use mmcgan::ros::dds::COMMANDS;

fn live_config(dir: &Path) -> PathBuf {
    areas::write(dir, &[areas::fixed_table(true), areas::live_desk("0.74")])
}

/// The node as a process; its log goes to a file, not a pipe, so that a test that
/// reads the log only at the end cannot fill a pipe and stall the node's logging.
struct Running {
    child: Child,
    log: tempfile::NamedTempFile,
}

impl Running {
    fn id(&self) -> u32 {
        self.child.id()
    }
}

fn start_node(args: &[&str]) -> Running {
    let log = tempfile::NamedTempFile::new().unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_mmcgan"))
        .arg("node")
        .args(args)
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(log.reopen().unwrap())
        .spawn()
        .unwrap();
    Running { child, log }
}

fn stop(mut node: Running) -> (bool, String) {
    // SIGINT, as Ctrl-C.
    let _ = Command::new("kill")
        .args(["-INT", &node.child.id().to_string()])
        .status();
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = node.child.try_wait().unwrap() {
            break Some(s);
        }
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = node.child.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let log = std::fs::read_to_string(node.log.path()).unwrap_or_default();
    (status.is_some_and(|s| s.success()), log)
}

#[test]
fn node_answers_over_dds() {
    if std::env::var_os(INNER).is_none() {
        return in_netns("node_answers_over_dds");
    }
    let dir = tempfile::tempdir().unwrap();
    let areas = live_config(dir.path());
    let node = start_node(&[
        "--ros-args",
        "-r",
        "__node:=placer",
        "-r",
        "instruction:=/speech/instruction",
        "-p",
        &format!("areas_file:={}", areas.display()),
        "-p",
        "max_frame_age_s:=2.0",
        "-p",
        "max_joint_age_s:=2.0",
        "-p",
        "diagnostics_period_s:=0.2",
    ]);
    let mut peer = Peer::new(17, "test_peer");
    let instr: Publisher<String> =
        peer.publisher("/speech/instruction", "std_msgs", "String", COMMANDS);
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
    let markers = peer.subscription::<mmcgan::interfaces::msgs::MarkerArray>(
        "/target_area_markers",
        "visualization_msgs",
        "MarkerArray",
        COMMANDS,
    );
    let diags = peer.subscription::<DiagnosticArray>(
        "/diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
        COMMANDS,
    );

    let node_ref = &peer.node;
    let result = peer.rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(60), async {
            instr.wait_for_subscription(node_ref).await;
            answers.wait_for_publisher(node_ref).await;
            markers.wait_for_publisher(node_ref).await;
            let mut got = std::pin::pin!(answers.async_stream());
            let mut next = async || got.next().await.unwrap().unwrap().0;

            // 1. No live capture yet: partial, the live area listed as unscored.
            instr
                .async_publish("Put the book on the desk.".into())
                .await
                .unwrap();
            let a = next().await;
            assert_eq!(a.sequence, 1);
            assert_eq!(a.status, Answer::STATUS_PARTIAL, "{}", a.message);
            assert_eq!(a.unscored.len(), 1);
            assert_eq!(a.unscored[0].area_id, "live-desk");
            // RViz markers for the area with a pose: clear, box, label.
            let mut ms = std::pin::pin!(markers.async_stream());
            let (m, _) = ms.next().await.unwrap().unwrap();
            assert_eq!(m.markers.len(), 3);
            assert!(m.markers[2].text.contains("fixed"), "{}", m.markers[2].text);

            // 2. The head looks at the desk while frames arrive: captured live, the
            // camera height from the kinematics.
            depth.wait_for_subscription(node_ref).await;
            joints.wait_for_subscription(node_ref).await;
            let js = JointState {
                name: vec![
                    "arm_lift_joint".into(),
                    "head_pan_joint".into(),
                    "head_tilt_joint".into(),
                ],
                position: vec![0.2, 0.5, -0.515],
                ..JointState::default()
            };
            for i in 0..10 {
                joints.async_publish(js.clone()).await.unwrap();
                depth
                    .async_publish(depth_msg("desk-3-left.png", 100.0 + f64::from(i) * 0.1))
                    .await
                    .unwrap();
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            instr
                .async_publish("Put the book on the desk.".into())
                .await
                .unwrap();
            let a = next().await;
            assert_eq!(a.sequence, 2);
            assert_eq!(a.status, Answer::STATUS_OK, "{}", a.message);
            let d = a.areas.iter().find(|t| t.area_id == "live-desk").unwrap();
            assert!(d.live_capture);
            assert_eq!(d.camera_height_source, Tal::SOURCE_DERIVED);
            assert!(
                (d.camera_height - mmcgan::geometry::hsr::camera_height(0.2, -0.515)).abs() < 1e-9
            );
            assert!(d.observation_stamp.sec >= 100);
            assert_eq!(a.areas.iter().map(|t| t.rank).collect::<Vec<_>>(), [1, 2]);

            // 3. Bad instructions get error answers, in order, one each.
            let long = "put the cup on the table ".repeat(400);
            for text in ["", "qqqz vvvx", long.as_str()] {
                instr.async_publish(text.to_string()).await.unwrap();
            }
            for seq in 3..=5 {
                let a = next().await;
                assert_eq!(a.sequence, seq);
                assert_eq!(a.status, Answer::STATUS_ERROR);
                assert!(!a.message.is_empty());
            }

            // 4. A frame in a wrong encoding: reported on /diagnostics.
            let mut bad = depth_msg("desk-3-left.png", 200.0);
            bad.encoding = "rgb8".into();
            depth.async_publish(bad).await.unwrap();
            let mut dstream = std::pin::pin!(diags.async_stream());
            let t0 = Instant::now();
            loop {
                let (d, _) = dstream.next().await.unwrap().unwrap();
                let st: Vec<&DiagnosticStatus> = d
                    .status
                    .iter()
                    .filter(|s| s.name == "placer: depth")
                    .collect();
                if st.first().is_some_and(|s| {
                    s.level == DiagnosticStatus::ERROR && s.message.contains("rgb8")
                }) {
                    break;
                }
                assert!(
                    t0.elapsed() < Duration::from_secs(10),
                    "no diagnostics about the bad frame"
                );
            }
            // 5. A burst of instructions: exactly one answer each.
            for i in 0..20 {
                instr
                    .async_publish(format!("Place the cup {i} on the table."))
                    .await
                    .unwrap();
            }
            for seq in 6..26 {
                let a = next().await;
                assert_eq!(a.sequence, seq);
                assert_eq!(a.status, Answer::STATUS_OK, "{}", a.message);
            }
        })
        .await
    });
    let (clean, log) = stop(node);
    assert!(result.is_ok(), "timed out; node log:\n{log}");
    assert!(clean, "the node did not exit cleanly on SIGINT:\n{log}");
    assert!(log.contains("node /placer on DDS domain 17"), "{log}");
    assert!(log.contains("captured live-desk"), "{log}");
    assert!(
        log.contains("shutting down after 25 instruction(s)"),
        "{log}"
    );
}

/// Issue 12: a peer floods the node with frames and joint states, sends joint
/// readings no HSR gives (arm lift 1e16 m: the node used to abort), a 1 MB context and
/// a 1 MB instruction. The node stays up; the huge instruction gets one error answer
/// with a clipped echo, the next one is answered with the default context; the frames
/// it had no time for are counted on /diagnostics.
#[test]
fn a_flooding_peer_cannot_stop_or_starve_the_node() {
    if std::env::var_os(INNER).is_none() {
        return in_netns("a_flooding_peer_cannot_stop_or_starve_the_node");
    }
    let dir = tempfile::tempdir().unwrap();
    let areas = live_config(dir.path());
    let node = start_node(&[
        "--ros-args",
        "-p",
        &format!("areas_file:={}", areas.display()),
        "-p",
        "diagnostics_period_s:=0.2",
    ]);
    let pid = node.id();
    let mut peer = Peer::new(17, "test_peer");
    let instr: Publisher<String> = peer.publisher("/instruction", "std_msgs", "String", COMMANDS);
    let context: Publisher<String> = peer.publisher("/context", "std_msgs", "String", COMMANDS);
    let depth: Publisher<Image> = peer.publisher(
        "/head_rgbd_sensor/depth_registered/image_rect_raw",
        "sensor_msgs",
        "Image",
        QosProfile::subscription_default(),
    );
    let joints: Publisher<JointState> =
        peer.publisher("/joint_states", "sensor_msgs", "JointState", COMMANDS);
    let height: Publisher<mmcgan::interfaces::msgs::Float64> =
        peer.publisher("/camera_height", "std_msgs", "Float64", COMMANDS);
    // Wrong types on known names: a String where joint states are read, joint states
    // where instructions are (the node either does not match them or counts them
    // undecodable).
    let wrong_joints: Publisher<String> =
        peer.publisher("/joint_states", "std_msgs", "String", COMMANDS);
    let wrong_instr: Publisher<JointState> =
        peer.publisher("/instruction", "sensor_msgs", "JointState", COMMANDS);
    let capture: Publisher<String> =
        peer.publisher("/target_area_node/capture", "std_msgs", "String", COMMANDS);
    let wrong_capture: Publisher<JointState> = peer.publisher(
        "/target_area_node/capture",
        "sensor_msgs",
        "JointState",
        COMMANDS,
    );
    let clock: Publisher<mmcgan::interfaces::msgs::Clock> =
        peer.publisher("/clock", "rosgraph_msgs", "Clock", COMMANDS);
    let wrong_clock: Publisher<String> = peer.publisher("/clock", "std_msgs", "String", COMMANDS);
    // Deep enough for every answer of the run: the test reads them only after it
    // has sent its bursts.
    let answers = peer.subscription::<Answer>(
        "/target_area_likelihood",
        "mmcgan_msgs",
        "TargetAreaLikelihoodArray",
        QosProfile {
            history: History::KeepLast { depth: 2000 },
            ..COMMANDS
        },
    );
    let diags = peer.subscription::<DiagnosticArray>(
        "/diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
        COMMANDS,
    );
    let node_ref = &peer.node;
    let result = peer.rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(90), async {
            // Matched first, or the volatile writers drop what they send; a
            // wrong-typed writer may never match, so its wait is bounded.
            height.wait_for_subscription(node_ref).await;
            depth.wait_for_subscription(node_ref).await;
            let bounded = Duration::from_secs(3);
            let _ =
                tokio::time::timeout(bounded, wrong_joints.wait_for_subscription(node_ref)).await;
            let _ =
                tokio::time::timeout(bounded, wrong_instr.wait_for_subscription(node_ref)).await;
            for v in [f64::NAN, f64::INFINITY, -1e300, 1e300] {
                height
                    .async_publish(mmcgan::interfaces::msgs::Float64 { data: v })
                    .await
                    .unwrap();
            }
            for _ in 0..50 {
                wrong_joints
                    .async_publish("not joints".into())
                    .await
                    .unwrap();
                wrong_instr
                    .async_publish(JointState::default())
                    .await
                    .unwrap();
            }
            let mut lying = depth_msg("desk-3-left.png", 40.0);
            lying.step = u32::MAX;
            depth.async_publish(lying).await.unwrap();
            let mut lying = depth_msg("desk-3-left.png", 41.0);
            lying.height = u32::MAX;
            depth.async_publish(lying).await.unwrap();
            let mut colour = depth_msg("desk-3-left.png", 42.0);
            colour.encoding = "rgb8".into();
            depth.async_publish(colour).await.unwrap();
            let mut cut = depth_msg("desk-3-left.png", 43.0);
            cut.data.truncate(1000);
            depth.async_publish(cut).await.unwrap();
            depth.async_publish(Image::default()).await.unwrap();
            // Capture requests: an unknown area, 1 MB of name, an area without a
            // capture pose, the wrong type; /clock: an absurd time, the wrong type.
            capture.wait_for_subscription(node_ref).await;
            clock.wait_for_subscription(node_ref).await;
            let _ =
                tokio::time::timeout(bounded, wrong_capture.wait_for_subscription(node_ref)).await;
            let _ =
                tokio::time::timeout(bounded, wrong_clock.wait_for_subscription(node_ref)).await;
            for c in [
                "no-such-area".to_string(),
                "x".repeat(1 << 20),
                "fixed".into(),
            ] {
                capture.async_publish(c).await.unwrap();
            }
            for _ in 0..20 {
                wrong_capture
                    .async_publish(JointState::default())
                    .await
                    .unwrap();
                wrong_clock
                    .async_publish("not a time".into())
                    .await
                    .unwrap();
                clock
                    .async_publish(mmcgan::interfaces::msgs::Clock {
                        clock: mmcgan::interfaces::msgs::Time {
                            sec: i32::MIN,
                            nanosec: u32::MAX,
                        },
                    })
                    .await
                    .unwrap();
            }
            instr.wait_for_subscription(node_ref).await;
            context.wait_for_subscription(node_ref).await;
            depth.wait_for_subscription(node_ref).await;
            joints.wait_for_subscription(node_ref).await;
            answers.wait_for_publisher(node_ref).await;
            let mut got = std::pin::pin!(answers.async_stream());
            let absurd = JointState {
                name: vec![
                    "arm_lift_joint".into(),
                    "head_pan_joint".into(),
                    "head_tilt_joint".into(),
                ],
                position: vec![1e16, 0.5, -0.515],
                ..JointState::default()
            };
            let frame = depth_msg("desk-3-left.png", 50.0);
            for i in 0..200 {
                joints.async_publish(absurd.clone()).await.unwrap();
                if i % 2 == 0 {
                    depth.async_publish(frame.clone()).await.unwrap();
                }
            }
            context
                .async_publish("The robot is holding the cup. ".repeat(35_000))
                .await
                .unwrap();
            let huge = "put the cup on the table ".repeat(40_000);
            instr.async_publish(huge.clone()).await.unwrap();
            instr
                .async_publish("Put the cup on the table.".into())
                .await
                .unwrap();
            // A burst at about 1 kHz. What the node receives it answers, once each, in
            // order; whether all 200 reach it is the publisher's QoS (keep last 100
            // drops unacknowledged samples), so the test checks order and count
            // rather than that none was lost on the wire.
            for i in 0..200 {
                instr
                    .async_publish(format!("Put the cup {i} on the desk."))
                    .await
                    .unwrap();
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
            instr
                .async_publish("Put the cup on the table.".into())
                .await
                .unwrap();
            // Instructions of the wrong type may be counted as undecodable (an error
            // answer each) or never matched: their answers, if any, are skipped.
            let mut next_real = async || {
                loop {
                    let (a, _) = got.next().await.unwrap().unwrap();
                    // A JointState read as a String decodes as "" (or not at all).
                    if !a.message.contains("could not be decoded") && !a.instruction.is_empty() {
                        return a;
                    }
                }
            };
            let a = next_real().await;
            assert_eq!(a.status, Answer::STATUS_ERROR);
            assert!(
                a.message.contains(&format!("{} bytes", huge.len())),
                "{}",
                a.message
            );
            assert!(
                a.instruction.len() < 300,
                "{} bytes echoed",
                a.instruction.len()
            );
            // Sequence numbers only rise (answers to the wrong-typed messages, if
            // any, take numbers in between).
            let first = a.sequence;
            let a = next_real().await;
            assert!(a.sequence > first);
            assert_ne!(a.status, Answer::STATUS_ERROR, "{}", a.message);
            assert!(a.context_defaulted, "{}", a.context);
            let mut seq = a.sequence;
            let mut last_i = None;
            let mut burst = 0;
            let a = loop {
                let a = next_real().await;
                assert!(a.sequence > seq, "{} after {seq}", a.sequence);
                seq = a.sequence;
                let Some(i) = a
                    .instruction
                    .strip_prefix("Put the cup ")
                    .and_then(|r| r.strip_suffix(" on the desk."))
                    .and_then(|n| n.parse::<u64>().ok())
                else {
                    break a;
                };
                assert!(last_i.is_none_or(|l| i > l), "{i} after {last_i:?}");
                last_i = Some(i);
                burst += 1;
                assert_ne!(a.status, Answer::STATUS_ERROR, "{}", a.message);
            };
            assert!(
                burst >= 100,
                "only {burst} of the burst's 200 were answered"
            );
            // Alive and right after all of it: the named table ranks first.
            assert_eq!(a.instruction, "Put the cup on the table.");
            assert_eq!(a.areas[0].area_id, "fixed", "{:?}", a.areas);
            // The diagnostics count what the queues dropped and the joints refused.
            let mut ds = std::pin::pin!(diags.async_stream());
            loop {
                let (d, _) = ds.next().await.unwrap().unwrap();
                let Some(j) = d.status.iter().find(|s| s.name.ends_with("joint states")) else {
                    continue;
                };
                let value = |k: &str| {
                    j.values
                        .iter()
                        .find(|kv| kv.key == k)
                        .map(|kv| kv.value.clone())
                };
                assert!(value("sensor_messages_dropped").is_some());
                if value("rejected").is_some_and(|v| v != "0") {
                    assert!(j.message.contains("outside"), "{}", j.message);
                    break;
                }
            }
            // The three capture requests that decoded were refused, each counted.
            loop {
                let (d, _) = ds.next().await.unwrap().unwrap();
                let refused = d
                    .status
                    .iter()
                    .flat_map(|s| &s.values)
                    .find(|kv| kv.key == "capture_requests_refused")
                    .and_then(|kv| kv.value.parse::<u64>().ok());
                if refused.is_some_and(|n| n >= 3) {
                    break;
                }
            }
            // Ctrl-C while a burst is queued: what was queued is still handled in
            // order, so the last instruction is answered with the context sent just
            // before it (the drain used to answer instructions only).
            // 90 instructions (within the writer's keep-last 100, so none is dropped
            // unacknowledged) keep the node busy for longer than the 200 ms the
            // context is given to arrive before the last instruction (two topics are
            // two DDS writers, unordered between them).
            for i in 0..90 {
                instr
                    .async_publish(format!("Put the box {i} on the shelf."))
                    .await
                    .unwrap();
            }
            context
                .async_publish("The robot is holding the box.".into())
                .await
                .unwrap();
            tokio::time::sleep(Duration::from_millis(200)).await;
            instr
                .async_publish("Put the box away.".into())
                .await
                .unwrap();
            tokio::time::sleep(Duration::from_millis(100)).await;
            let _ = Command::new("kill")
                .args(["-INT", &pid.to_string()])
                .status();
            loop {
                let a = next_real().await;
                if a.instruction == "Put the box away." {
                    assert_eq!(a.context, "The robot is holding the box.");
                    break;
                }
            }
        })
        .await
    });
    let (clean, log) = stop(node);
    assert!(result.is_ok(), "timed out; node log:\n{log}");
    assert!(clean, "the node did not exit cleanly on SIGINT:\n{log}");
    assert!(log.contains("context rejected"), "{log}");
    assert!(log.contains("shutting down after"), "{log}");
    assert!(log.contains("capture: no area \"no-such-area\""), "{log}");
    assert!(log.contains("depth frame rejected"), "{log}");
    assert!(
        log.lines().all(|l| l.len() < 2000),
        "a log line repeats a peer's text in full"
    );
}

/// Two robots on one DDS domain, told apart by namespace only: each node reads its
/// own instruction topic and answers on its own answer topic.
#[test]
fn two_nodes_in_two_namespaces_answer_only_their_own() {
    if std::env::var_os(INNER).is_none() {
        return in_netns("two_nodes_in_two_namespaces_answer_only_their_own");
    }
    let nodes: Vec<Running> = ["/robot1", "/robot2"]
        .iter()
        .map(|ns| start_node(&["--ros-args", "-r", &format!("__ns:={ns}")]))
        .collect();
    let mut peer = Peer::new(17, "test_peer");
    let mut instr = Vec::new();
    let mut answers = Vec::new();
    for ns in ["/robot1", "/robot2"] {
        instr.push(peer.publisher::<String>(
            &format!("{ns}/instruction"),
            "std_msgs",
            "String",
            COMMANDS,
        ));
        answers.push(peer.subscription::<Answer>(
            &format!("{ns}/target_area_likelihood"),
            "mmcgan_msgs",
            "TargetAreaLikelihoodArray",
            COMMANDS,
        ));
    }
    let node_ref = &peer.node;
    let sent = ["Put the cup on the table.", "Put the book on the shelf."];
    let result = peer.rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(60), async {
            for (p, a) in instr.iter().zip(&answers) {
                p.wait_for_subscription(node_ref).await;
                a.wait_for_publisher(node_ref).await;
            }
            for (p, text) in instr.iter().zip(sent) {
                p.async_publish(text.to_string()).await.unwrap();
            }
            let mut got = Vec::new();
            for a in &answers {
                let mut st = std::pin::pin!(a.async_stream());
                let (ans, _) = st.next().await.unwrap().unwrap();
                got.push(ans);
            }
            // Nothing else arrives on either topic: the other robot's instruction
            // did not reach this node.
            tokio::time::sleep(Duration::from_millis(500)).await;
            let mut extra = 0;
            for a in &answers {
                let mut st = std::pin::pin!(a.async_stream());
                while let Ok(Some(_)) =
                    tokio::time::timeout(Duration::from_millis(100), st.next()).await
                {
                    extra += 1;
                }
            }
            (got, extra)
        })
        .await
    });
    let logs: Vec<String> = nodes.into_iter().map(|n| stop(n).1).collect();
    let (got, extra) = result.unwrap_or_else(|_| panic!("timed out; logs:\n{logs:?}"));
    for (ans, text) in got.iter().zip(sent) {
        assert_eq!(ans.instruction, text);
        assert_eq!(ans.sequence, 1, "each node answered one instruction");
        assert_ne!(ans.status, Answer::STATUS_ERROR, "{}", ans.message);
    }
    assert_eq!(extra, 0, "an answer arrived on the other robot's topic");
    assert!(
        logs[0].contains("/robot1/target_area_likelihood"),
        "{}",
        logs[0]
    );
    assert!(logs[1].contains("/robot2/instruction"), "{}", logs[1]);
}

/// The planner's service: two clients call at once, each gets the answer to its own
/// instruction (with its own context, or the node's), and both answers are also
/// published on the answer topic.
#[test]
fn rank_areas_serves_two_clients_at_once() {
    use mmcgan::interfaces::msgs::{RankAreasRequest, RankAreasResponse};
    use ros2_client::{ServiceMapping, ServiceTypeName};
    if std::env::var_os(INNER).is_none() {
        return in_netns("rank_areas_serves_two_clients_at_once");
    }
    let node = start_node(&["--ros-args", "-r", "__node:=placer"]);
    let mut peer = Peer::new(17, "test_peer");
    let answers = peer.subscription::<Answer>(
        "/target_area_likelihood",
        "mmcgan_msgs",
        "TargetAreaLikelihoodArray",
        COMMANDS,
    );
    let clients: Vec<_> = (0..2)
        .map(|_| {
            peer.node
                .create_client::<RankAreasRequest, RankAreasResponse>(
                    ServiceMapping::Enhanced,
                    &Name::new("/placer", "rank_areas").unwrap(),
                    &ServiceTypeName::new("mmcgan_msgs", "RankAreas"),
                    COMMANDS,
                    COMMANDS,
                )
                .unwrap()
        })
        .collect();
    let requests = [
        RankAreasRequest {
            instruction: "Put the cup on the table.".into(),
            context: "The robot is holding the cup.".into(),
        },
        RankAreasRequest {
            instruction: "Put the book on the shelf.".into(),
            context: String::new(),
        },
    ];
    let node_ref = &peer.node;
    let result = peer.rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(60), async {
            for c in &clients {
                c.wait_for_service(node_ref).await;
            }
            answers.wait_for_publisher(node_ref).await;
            let mut published = std::pin::pin!(answers.async_stream());
            let (a, b) = futures::join!(
                clients[0].async_call_service(requests[0].clone()),
                clients[1].async_call_service(requests[1].clone()),
            );
            let mut on_topic = Vec::new();
            for _ in 0..2 {
                on_topic.push(published.next().await.unwrap().unwrap().0);
            }
            (a.unwrap().answer, b.unwrap().answer, on_topic)
        })
        .await
    });
    // `mmcgan instruct` is a client of the same service.
    let out = Command::new(env!("CARGO_BIN_EXE_mmcgan"))
        .args([
            "instruct",
            "Put the cup on the desk.",
            "--context",
            "The robot is holding the cup.",
            "--node",
            "placer",
            "--json",
        ])
        .output()
        .unwrap();
    let (clean, log) = stop(node);
    assert!(
        out.status.success(),
        "{}\n{log}",
        String::from_utf8_lossy(&out.stderr)
    );
    let c: Answer = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (c.instruction.as_str(), c.context.as_str(), c.sequence),
        (
            "Put the cup on the desk.",
            "The robot is holding the cup.",
            3
        )
    );
    let (a, b, on_topic) = result.unwrap_or_else(|_| panic!("timed out; node log:\n{log}"));
    assert!(clean, "{log}");
    assert!(log.contains("serving: /placer/rank_areas"), "{log}");
    assert_eq!(a.instruction, requests[0].instruction);
    assert_eq!(a.context, requests[0].context);
    assert!(!a.context_defaulted);
    assert_eq!(b.instruction, requests[1].instruction);
    assert!(b.context_defaulted, "{}", b.context);
    for x in [&a, &b] {
        assert_eq!(x.status, Answer::STATUS_OK, "{}", x.message);
        assert_eq!(x.areas.len(), 7);
    }
    let mut seqs = [a.sequence, b.sequence];
    seqs.sort();
    assert_eq!(seqs, [1, 2]);
    // The same answers on the topic, in the node's order.
    let mut topic_seqs: Vec<u64> = on_topic.iter().map(|x| x.sequence).collect();
    topic_seqs.sort();
    assert_eq!(topic_seqs, [1, 2]);
    for x in &on_topic {
        let same = if x.sequence == a.sequence { &a } else { &b };
        assert_eq!(x.instruction, same.instruction);
        assert_eq!(x.areas, same.areas);
    }
}

#[test]
fn bad_configuration_stops_start_up_naming_the_file() {
    // No DDS traffic: the node stops before it creates a participant.
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("areas.toml");
    std::fs::write(
        &bad,
        "[[area]]\nid = \"x\"\nfurniture = \"table\"\ntarget_height = \"tall\"\n",
    )
    .unwrap();
    let cases = [
        (vec![format!("areas_file:={}", bad.display())], "areas.toml"),
        (
            vec!["models_dir:=/nonexistent/models".to_string()],
            "/nonexistent/models",
        ),
        (vec!["max_frame_age_s:=-1".to_string()], "max_frame_age_s"),
        (
            vec!["no_such_parameter:=1".to_string()],
            "no_such_parameter",
        ),
    ];
    for (params, want) in cases {
        let mut args = vec!["node".to_string(), "--ros-args".to_string()];
        for p in params {
            args.push("-p".into());
            args.push(p);
        }
        let out = Command::new(env!("CARGO_BIN_EXE_mmcgan"))
            .args(&args)
            .current_dir(root())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(err.contains(want), "{want}: {err}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_mmcgan"))
        .args(["node", "--ros-args", "--bogus"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("--bogus"));
}

async fn call<Req, Resp>(
    node: &Node,
    client: &ros2_client::service::Client<Req, Resp>,
    req: Req,
) -> Resp
where
    Req: ros2_client::Message + 'static,
    Resp: ros2_client::Message + 'static,
{
    client.wait_for_service(node).await;
    let id = client.async_send_request(req).await.unwrap();
    client.async_receive_response(id).await.unwrap()
}

#[test]
fn sim_time_parameters_and_rosout() {
    use ros2_client::rcl_interfaces::{
        GetParametersRequest, GetParametersResponse, SetParametersRequest, SetParametersResponse,
    };
    use ros2_client::{Parameter, ParameterValue, ServiceMapping, ServiceTypeName};
    if std::env::var_os(INNER).is_none() {
        return in_netns("sim_time_parameters_and_rosout");
    }
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("params.yaml");
    std::fs::write(
        &params,
        "/**:\n  ros__parameters:\n    use_sim_time: true\n\
         target_area_node:\n  ros__parameters:\n    default_context: The robot is holding the cup.\n",
    )
    .unwrap();
    let node = start_node(&["--ros-args", "--params-file", params.to_str().unwrap()]);
    let mut peer = Peer::new(17, "test_peer");
    let instr: Publisher<String> = peer.publisher("/instruction", "std_msgs", "String", COMMANDS);
    let clock: Publisher<mmcgan::interfaces::msgs::Clock> = peer.publisher(
        "/clock",
        "rosgraph_msgs",
        "Clock",
        QosProfile::subscription_default(),
    );
    let answers = peer.subscription::<Answer>(
        "/target_area_likelihood",
        "mmcgan_msgs",
        "TargetAreaLikelihoodArray",
        COMMANDS,
    );
    let diags = peer.subscription::<DiagnosticArray>(
        "/diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
        COMMANDS,
    );
    let rosout = peer.subscription::<ros2_client::Log>(
        "/rosout",
        "rcl_interfaces",
        "Log",
        QosProfile {
            history: History::KeepLast { depth: 1000 },
            ..QosProfile::subscription_default()
        },
    );
    let sq = QosProfile::publisher_default().history(History::KeepLast { depth: 1 });
    let get = peer
        .node
        .create_client::<GetParametersRequest, GetParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/target_area_node", "get_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "GetParameters"),
            sq.clone(),
            sq.clone(),
        )
        .unwrap();
    let set = peer
        .node
        .create_client::<SetParametersRequest, SetParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/target_area_node", "set_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
            sq.clone(),
            sq,
        )
        .unwrap();
    let node_ref = &peer.node;
    let result = peer.rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(60), async {
            instr.wait_for_subscription(node_ref).await;
            answers.wait_for_publisher(node_ref).await;
            clock.wait_for_subscription(node_ref).await;
            let mut got = std::pin::pin!(answers.async_stream());
            // Sim time: the answer is stamped with /clock's time.
            for _ in 0..5 {
                clock
                    .async_publish(mmcgan::interfaces::msgs::Clock {
                        clock: time_from_secs(1234.5),
                    })
                    .await
                    .unwrap();
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            instr
                .async_publish("Put the cup on the table.".into())
                .await
                .unwrap();
            let (a, _) = got.next().await.unwrap().unwrap();
            assert_eq!(
                (a.header.stamp.sec, a.header.stamp.nanosec),
                (1234, 500_000_000)
            );
            assert!(a.context_defaulted);
            assert_eq!(a.context, "The robot is holding the cup.");

            // Parameter services: read, a refused set, an accepted set that applies.
            let r = call(
                node_ref,
                &get,
                GetParametersRequest {
                    names: vec!["default_context".into(), "use_sim_time".into()],
                },
            )
            .await;
            let vals: Vec<ParameterValue> =
                r.values.into_iter().map(ParameterValue::from).collect();
            assert_eq!(
                vals,
                [
                    ParameterValue::String("The robot is holding the cup.".into()),
                    ParameterValue::Boolean(true)
                ]
            );
            let bad = Parameter {
                name: "max_frame_age_s".into(),
                value: ParameterValue::Double(-1.0),
            };
            let r = call(
                node_ref,
                &set,
                SetParametersRequest {
                    parameter: vec![bad.into()],
                },
            )
            .await;
            assert!(!r.results[0].successful);
            assert!(
                r.results[0].reason.contains("positive"),
                "{}",
                r.results[0].reason
            );
            let good = Parameter {
                name: "default_context".into(),
                value: ParameterValue::String("The robot is holding the bottle.".into()),
            };
            let r = call(
                node_ref,
                &set,
                SetParametersRequest {
                    parameter: vec![good.into()],
                },
            )
            .await;
            assert!(r.results[0].successful, "{}", r.results[0].reason);
            tokio::time::sleep(Duration::from_millis(200)).await;
            instr
                .async_publish("Put the cup on the table.".into())
                .await
                .unwrap();
            let (a, _) = got.next().await.unwrap().unwrap();
            assert_eq!(a.sequence, 2);
            assert_eq!(a.context, "The robot is holding the bottle.");

            // use_sim_time and the diagnostics period apply at once (both used to be
            // accepted and ignored): off sim time, answers carry the system clock.
            let sim = Parameter {
                name: "use_sim_time".into(),
                value: ParameterValue::Boolean(false),
            };
            let r = call(
                node_ref,
                &set,
                SetParametersRequest {
                    parameter: vec![sim.into()],
                },
            )
            .await;
            assert!(r.results[0].successful, "{}", r.results[0].reason);
            tokio::time::sleep(Duration::from_millis(200)).await;
            instr
                .async_publish("Put the cup on the table.".into())
                .await
                .unwrap();
            let (a, _) = got.next().await.unwrap().unwrap();
            assert_eq!(a.sequence, 3);
            assert!(a.header.stamp.sec > 1_600_000_000, "{:?}", a.header.stamp);
            let fast = Parameter {
                name: "diagnostics_period_s".into(),
                value: ParameterValue::Double(0.1),
            };
            let r = call(
                node_ref,
                &set,
                SetParametersRequest {
                    parameter: vec![fast.into()],
                },
            )
            .await;
            assert!(r.results[0].successful, "{}", r.results[0].reason);
            // At the default 1 s period, 1.5 s hold one or two; at 0.1 s, many.
            let mut dstream = std::pin::pin!(diags.async_stream());
            tokio::time::sleep(Duration::from_millis(300)).await;
            let t0 = Instant::now();
            let mut n = 0;
            while t0.elapsed() < Duration::from_millis(1500) {
                if let Ok(Some(Ok(_))) =
                    tokio::time::timeout(Duration::from_millis(200), dstream.next()).await
                {
                    n += 1;
                }
            }
            assert!(
                n >= 5,
                "{n} diagnostics in 1.5 s after diagnostics_period_s = 0.1"
            );

            // The node's log reaches /rosout.
            let mut logs = std::pin::pin!(rosout.async_stream());
            loop {
                let (l, _) = logs.next().await.unwrap().unwrap();
                if l.name() == "target_area_node" && l.get_msg().contains("instruction #3") {
                    break;
                }
            }
        })
        .await
    });
    let (clean, log) = stop(node);
    assert!(result.is_ok(), "timed out; node log:\n{log}");
    assert!(clean, "{log}");
    assert!(log.contains("use_sim_time: following /clock"), "{log}");
    assert!(log.contains("parameter default_context"), "{log}");
    assert!(log.contains("parameter use_sim_time = false"), "{log}");
    assert!(log.contains("parameter diagnostics_period_s"), "{log}");
}
