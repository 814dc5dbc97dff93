//! One path from a topic to the [`Core`], for the live node and `mmcgan replay` (and so
//! for the bag tests, which replay): which topic plays which role once the node's
//! name, namespace and remaps are applied, how a message of each role becomes an
//! [`Event`], and what the core does with it. Only the transport differs: the node
//! gets messages from its DDS subscriptions (through the bounded lanes of
//! [`super::inbox`]), replay gets CDR from a bag.

use std::time::Instant;

use super::core::{Core, ECHO_BYTES, HeadJoints, clip};
use crate::bag::cdr;
use crate::depth::Metres;
use crate::model::predictor::MAX_SENTENCE_BYTES;
use crate::ros::args::{RosArgs, RosArgsError};
use crate::ros::msgs::{Float64, Image, JointState, TargetAreaLikelihoodArray as Answer};

/// The node's name unless remapped (`-r __node:=NAME`).
pub const DEFAULT_NODE_NAME: &str = "target_area_node";

/// What the node reads, by role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    Depth,
    Joints,
    CameraHeight,
    Instruction,
    Context,
    Capture,
}

impl Input {
    pub const ALL: [Input; 6] = [
        Input::Depth,
        Input::Joints,
        Input::CameraHeight,
        Input::Instruction,
        Input::Context,
        Input::Capture,
    ];

    /// The name in the code: relative names resolve against the node's namespace
    /// (`~` against the node), so `-r __ns:=/robot2` moves them all; in the root
    /// namespace they are today's `/head_rgbd_sensor/...`, `/joint_states`, ...
    pub fn default_name(self) -> &'static str {
        match self {
            Input::Depth => "head_rgbd_sensor/depth_registered/image_rect_raw",
            Input::Joints => "joint_states",
            Input::CameraHeight => "camera_height",
            Input::Instruction => "instruction",
            Input::Context => "context",
            Input::Capture => "~/capture",
        }
    }

    /// The ROS 2 type a topic of this role must have.
    pub fn type_name(self) -> &'static str {
        match self {
            Input::Depth => "sensor_msgs/msg/Image",
            Input::Joints => "sensor_msgs/msg/JointState",
            Input::CameraHeight => "std_msgs/msg/Float64",
            Input::Instruction | Input::Context | Input::Capture => "std_msgs/msg/String",
        }
    }
}

/// Output names in the code, resolved like the inputs'.
pub const ANSWER_TOPIC: &str = "target_area_likelihood";
pub const MARKERS_TOPIC: &str = "target_area_markers";
/// Absolute by ROS convention: one aggregator and one clock per system.
pub const DIAGNOSTICS_TOPIC: &str = "/diagnostics";
pub const CLOCK_TOPIC: &str = "/clock";
/// The planner's request/response entry (mmcgan_msgs/srv/RankAreas), under the node.
pub const RANK_AREAS_SERVICE: &str = "~/rank_areas";

/// Every topic name of the node, resolved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    inputs: Vec<(Input, String)>,
    pub answer: String,
    pub markers: String,
    pub diagnostics: String,
    pub clock: String,
    pub rank_areas: String,
}

impl Topics {
    /// The names for the node `node` in `namespace` under the remaps of `ros`.
    pub fn resolve(ros: &RosArgs, node: &str, namespace: &str) -> Result<Self, RosArgsError> {
        let r = |n: &str| ros.resolve_topic(n, node, namespace);
        Ok(Self {
            inputs: Input::ALL
                .iter()
                .map(|&i| Ok((i, r(i.default_name())?)))
                .collect::<Result<_, RosArgsError>>()?,
            answer: r(ANSWER_TOPIC)?,
            markers: r(MARKERS_TOPIC)?,
            diagnostics: r(DIAGNOSTICS_TOPIC)?,
            clock: r(CLOCK_TOPIC)?,
            rank_areas: r(RANK_AREAS_SERVICE)?,
        })
    }

    /// The remapping rules (`-r FROM:=TO`, for this node or all) whose FROM is none
    /// of the node's names: rclcpp ignores them silently, which hides a misspelt
    /// name (`joint_state` for `joint_states`), so the node warns and the
    /// documentation check fails on them.
    pub fn unmatched_remaps(
        ros: &RosArgs,
        node: &str,
        namespace: &str,
    ) -> Result<Vec<String>, RosArgsError> {
        let names: Vec<String> = Input::ALL
            .iter()
            .map(|i| i.default_name())
            .chain([
                ANSWER_TOPIC,
                MARKERS_TOPIC,
                DIAGNOSTICS_TOPIC,
                CLOCK_TOPIC,
                RANK_AREAS_SERVICE,
            ])
            .map(|n| crate::ros::args::expand(n, node, namespace))
            .collect::<Result<_, _>>()?;
        let mut out = Vec::new();
        for r in &ros.remaps {
            if r.from.starts_with("__") || r.node.as_deref().is_some_and(|n| n != node) {
                continue;
            }
            let from = crate::ros::args::expand(&r.from, node, namespace)?;
            if !names.contains(&from) {
                out.push(format!("{}:={}", r.from, r.to));
            }
        }
        Ok(out)
    }

    pub fn name(&self, input: Input) -> &str {
        self.inputs
            .iter()
            .find(|(i, _)| *i == input)
            .map(|(_, n)| n.as_str())
            .expect("every input has a name")
    }

    /// The role of the resolved topic name `topic`, if the node reads it.
    pub fn input_of(&self, topic: &str) -> Option<Input> {
        self.inputs
            .iter()
            .find(|(_, n)| n == topic)
            .map(|(i, _)| *i)
    }
}

/// One input as the core takes it. Each holds a bounded amount whatever a peer sent:
/// joint states are read into three numbers, texts over [`MAX_SENTENCE_BYTES`] are
/// clipped where they enter (the core refuses them either way).
#[derive(Debug)]
pub enum Event {
    Frame(Box<Image>),
    Joints(Result<HeadJoints, String>),
    CameraHeight(f64),
    /// A message that could not be decoded: `count` of them on `topic`, the last
    /// one's error.
    Undecodable {
        topic: String,
        count: u64,
        error: String,
    },
    Context(Result<String, String>),
    Capture(Result<String, String>),
    Instruction(Result<String, String>, Instant),
    /// An instruction with its own context (a `rank_areas` service request; an empty
    /// context means the node's). Made by [`Event::request`], so both fit the models.
    Request {
        instruction: String,
        context: String,
        received: Instant,
    },
    /// An instruction refused where it entered (too long, or its request's context
    /// is): its clipped echo and the reason, so the queue holds a few hundred bytes.
    Refused {
        instruction: String,
        /// The request's own context, when it had one (clipped when too long).
        context: Option<String>,
        reason: String,
        received: Instant,
    },
}

/// A text from a peer as the queues hold it: whole up to what the models take, else
/// clipped (the clip says how long it was).
fn bounded(text: String) -> String {
    if text.len() > MAX_SENTENCE_BYTES {
        clip(&text, MAX_SENTENCE_BYTES)
    } else {
        text
    }
}

/// Reads head pan, head tilt and arm lift by name; a message whose names and
/// positions differ in count is refused (which position is which is unknown).
pub fn head_joints(js: &JointState) -> Result<HeadJoints, String> {
    if js.name.len() != js.position.len() {
        return Err(format!(
            "joint states rejected: {} names but {} positions",
            js.name.len(),
            js.position.len()
        ));
    }
    let get = |n: &str| js.name.iter().position(|x| x == n).map(|i| js.position[i]);
    Ok(HeadJoints {
        pan: get("head_pan_joint"),
        tilt: get("head_tilt_joint"),
        lift: get("arm_lift_joint"),
    })
}

/// A depth image message (16UC1 mm or 32FC1 m) in metres. Its size is compared with
/// `size` (what the extractor takes) before any decoding: a frame of another size
/// costs a comparison, not a conversion.
pub fn depth_metres(img: &Image, size: (u32, u32)) -> Result<Metres, String> {
    let (w, h) = size;
    if img.width != w || img.height != h {
        return Err(format!(
            "frame is {}x{}, the extractor takes {w}x{h}",
            img.width, img.height
        ));
    }
    Metres::from_image_msg(
        &img.encoding,
        img.width,
        img.height,
        img.step,
        img.is_bigendian != 0,
        &img.data,
    )
    .map_err(|e| e.to_string())
}

/// A depth image message to the core, decoded as the node decodes it.
pub fn on_depth(core: &mut Core, img: &Image, now: f64) {
    let frame = depth_metres(img, core.frame_size());
    core.on_depth_frame(frame, img.header.stamp.clone(), now);
}

/// A joint state message to the core, read as the node reads it.
pub fn on_joint_states(core: &mut Core, js: &JointState, now: f64) {
    core.on_head_joints(head_joints(js), now);
}

impl Event {
    pub fn joints(js: &JointState) -> Self {
        Event::Joints(head_joints(js))
    }

    pub fn undecodable(topic: &str, error: &str) -> Self {
        Event::Undecodable {
            topic: topic.to_string(),
            count: 1,
            error: clip(error, ECHO_BYTES),
        }
    }

    pub fn instruction(text: Result<String, String>, received: Instant) -> Self {
        match text {
            Ok(s) if s.len() > MAX_SENTENCE_BYTES => Event::too_long(&s, "instruction", received),
            r => Event::Instruction(r.map_err(|e| clip(&e, ECHO_BYTES)), received),
        }
    }

    /// A service request: the instruction with its own context.
    pub fn request(instruction: String, context: String, received: Instant) -> Self {
        if instruction.len() > MAX_SENTENCE_BYTES {
            Event::too_long(&instruction, "instruction", received)
        } else if context.len() > MAX_SENTENCE_BYTES {
            Event::Refused {
                reason: format!(
                    "context is {} bytes, more than {MAX_SENTENCE_BYTES}",
                    context.len()
                ),
                instruction,
                context: Some(clip(&context, ECHO_BYTES)),
                received,
            }
        } else {
            Event::Request {
                instruction,
                context,
                received,
            }
        }
    }

    fn too_long(text: &str, what: &str, received: Instant) -> Self {
        Event::Refused {
            instruction: clip(text, ECHO_BYTES),
            context: None,
            reason: format!(
                "{what} is {} bytes, more than {MAX_SENTENCE_BYTES}",
                text.len()
            ),
            received,
        }
    }

    pub fn context(text: Result<String, String>) -> Self {
        Event::Context(text.map(bounded).map_err(|e| clip(&e, ECHO_BYTES)))
    }

    pub fn capture(text: Result<String, String>) -> Self {
        Event::Capture(text.map(bounded).map_err(|e| clip(&e, ECHO_BYTES)))
    }

    /// A message of role `input` as CDR (a bag's), received on `topic` at `received`.
    pub fn decode(input: Input, topic: &str, data: &[u8], received: Instant) -> Self {
        match input {
            Input::Depth => match cdr::decode::<Image>(data) {
                Ok(img) => Event::Frame(Box::new(img)),
                Err(e) => Event::undecodable(topic, &e),
            },
            Input::Joints => match cdr::decode::<JointState>(data) {
                Ok(js) => Event::joints(&js),
                Err(e) => Event::undecodable(topic, &e),
            },
            Input::CameraHeight => match cdr::decode::<Float64>(data) {
                Ok(h) => Event::CameraHeight(h.data),
                Err(e) => Event::undecodable(topic, &e),
            },
            Input::Instruction => Event::instruction(cdr::decode::<String>(data), received),
            Input::Context => Event::context(cdr::decode::<String>(data)),
            Input::Capture => Event::capture(cdr::decode::<String>(data)),
        }
    }
}

/// Why an instruction received after the shutdown drain is not scored.
pub const SHUTTING_DOWN: &str = "not scored: the node is shutting down";

/// Hands `event` to the core at time `now`; an instruction gets its answer. With
/// `stopping` (the node is past its shutdown drain) frames are dropped and
/// instructions are answered unscored, so that every one still gets its one answer;
/// contexts and capture requests still apply, in order.
pub fn apply(core: &mut Core, event: Event, now: f64, stopping: bool) -> Option<Answer> {
    match event {
        Event::Frame(img) => {
            if !stopping {
                on_depth(core, &img, now);
            }
            None
        }
        Event::Joints(j) => {
            core.on_head_joints(j, now);
            None
        }
        Event::CameraHeight(h) => {
            core.on_camera_height(h, now);
            None
        }
        Event::Undecodable {
            topic,
            count,
            error,
        } => {
            core.on_undecodable_count(&topic, &error, count, now);
            None
        }
        Event::Context(c) => {
            core.on_context(c, now);
            None
        }
        Event::Capture(c) => {
            // The outcome is logged and counted by the core; nobody waits for it.
            let _ = core.on_capture(c, now);
            None
        }
        Event::Instruction(text, received) if stopping => {
            Some(core.refuse_instruction(text, now, received, SHUTTING_DOWN))
        }
        Event::Instruction(text, received) => Some(core.on_instruction(text, now, received)),
        Event::Request {
            instruction,
            context,
            received,
        } if stopping => {
            Some(core.refuse_request(Ok(instruction), Some(context), now, received, SHUTTING_DOWN))
        }
        Event::Request {
            instruction,
            context,
            received,
        } => Some(core.on_request(Ok(instruction), Some(context), now, received)),
        Event::Refused {
            instruction,
            context,
            reason,
            received,
        } => Some(core.refuse_request(Ok(instruction), context, now, received, &reason)),
    }
}

/// The answer to a request that arrived after the node stopped taking commands (past
/// its shutdown drain), made where the request arrived since the core takes no more:
/// an error with [`SHUTTING_DOWN`], sequence 0 (the node's count has ended), so that
/// a service caller still gets its one answer.
pub fn answer_after_stop(event: Event, now: f64) -> Answer {
    let (instruction, context) = match event {
        Event::Request {
            instruction,
            context,
            ..
        } => (instruction, context),
        Event::Refused {
            instruction,
            context,
            ..
        } => (instruction, context.unwrap_or_default()),
        Event::Instruction(text, _) => (text.unwrap_or_default(), String::new()),
        _ => (String::new(), String::new()),
    };
    Answer {
        header: crate::ros::msgs::Header {
            stamp: crate::ros::msgs::time_from_secs(now),
            frame_id: String::new(),
        },
        instruction: clip(&instruction, ECHO_BYTES),
        context_defaulted: context.is_empty(),
        context: clip(&context, ECHO_BYTES),
        status: Answer::STATUS_ERROR,
        message: SHUTTING_DOWN.to_string(),
        ..Answer::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn topics(args: &[&str]) -> Topics {
        let ros = RosArgs::parse(&args.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
        let (node, ns) = ros.node_identity("target_area_node", "/").unwrap();
        Topics::resolve(&ros, &node, &ns).unwrap()
    }

    #[test]
    fn the_root_namespace_keeps_the_names_users_know() {
        let t = topics(&[]);
        assert_eq!(
            t.name(Input::Depth),
            "/head_rgbd_sensor/depth_registered/image_rect_raw"
        );
        assert_eq!(t.name(Input::Joints), "/joint_states");
        assert_eq!(t.name(Input::Capture), "/target_area_node/capture");
        assert_eq!(t.answer, "/target_area_likelihood");
        assert_eq!(t.markers, "/target_area_markers");
        assert_eq!(t.rank_areas, "/target_area_node/rank_areas");
        assert_eq!(t.input_of("/instruction"), Some(Input::Instruction));
        assert_eq!(t.input_of("/target_area_likelihood"), None);
    }

    #[test]
    fn a_namespace_a_node_name_and_remaps_move_every_topic_but_the_global_ones() {
        let t = topics(&[
            "-r",
            "__ns:=/robot2",
            "-r",
            "__node:=placer",
            "-r",
            "joint_states:=/hsrb/joint_states",
        ]);
        assert_eq!(
            t.name(Input::Depth),
            "/robot2/head_rgbd_sensor/depth_registered/image_rect_raw"
        );
        assert_eq!(t.name(Input::Joints), "/hsrb/joint_states");
        assert_eq!(t.name(Input::Instruction), "/robot2/instruction");
        assert_eq!(t.name(Input::Capture), "/robot2/placer/capture");
        assert_eq!(t.answer, "/robot2/target_area_likelihood");
        assert_eq!(t.markers, "/robot2/target_area_markers");
        assert_eq!(t.diagnostics, "/diagnostics");
        assert_eq!(t.clock, "/clock");
        assert_eq!(t.rank_areas, "/robot2/placer/rank_areas");
        assert_eq!(t.input_of("/robot2/placer/capture"), Some(Input::Capture));
        assert_eq!(t.input_of("/target_area_node/capture"), None);
    }

    #[test]
    fn a_request_after_the_stop_still_gets_its_answer() {
        let e = Event::request(
            "Put the cup on the table.".into(),
            "The robot is holding the cup.".into(),
            Instant::now(),
        );
        let a = answer_after_stop(e, 12.5);
        assert_eq!(a.status, Answer::STATUS_ERROR);
        assert_eq!(a.message, SHUTTING_DOWN);
        assert_eq!(a.instruction, "Put the cup on the table.");
        assert_eq!(a.context, "The robot is holding the cup.");
        assert!(!a.context_defaulted);
        assert_eq!((a.sequence, a.header.stamp.sec), (0, 12));
        // A refused one keeps its clipped echo and its own context.
        let e = Event::request("x".repeat(10_000), "ctx".into(), Instant::now());
        let a = answer_after_stop(e, 1.0);
        assert!(a.instruction.len() < 300 && a.context.is_empty());
        let e = Event::request("Put it away.".into(), "c".repeat(10_000), Instant::now());
        let a = answer_after_stop(e, 1.0);
        assert!(a.instruction == "Put it away." && a.context.len() < 300);
    }

    #[test]
    fn decoding_bounds_what_a_message_holds() {
        let now = Instant::now();
        let huge = "put the cup on the table ".repeat(1000);
        match Event::decode(
            Input::Instruction,
            "/instruction",
            &cdr::encode(&huge).unwrap(),
            now,
        ) {
            Event::Refused {
                instruction,
                reason,
                ..
            } => {
                assert!(
                    reason.contains(&format!("{} bytes", huge.len())),
                    "{reason}"
                );
                assert!(instruction.len() < 300);
            }
            e => panic!("{e:?}"),
        }
        match Event::decode(
            Input::Context,
            "/context",
            &cdr::encode(&huge).unwrap(),
            now,
        ) {
            Event::Context(Ok(c)) => assert!(c.len() < MAX_SENTENCE_BYTES + 100),
            e => panic!("{e:?}"),
        }
        match Event::decode(Input::Joints, "/joint_states", &[1, 2, 3], now) {
            Event::Undecodable { topic, count, .. } => {
                assert_eq!((topic.as_str(), count), ("/joint_states", 1));
            }
            e => panic!("{e:?}"),
        }
    }
}
