//! The node's topics by role, as the live node and `mmcgan replay` (and so the bag
//! tests) resolve them: which topic plays which role once the node's name, namespace
//! and remaps are applied, and how a message of each role, as CDR, becomes the core's
//! [`Event`]. Only the transport differs: the node gets messages from its DDS
//! subscriptions (through the bounded lanes of [`crate::ros::inbox`]), replay gets
//! CDR from a bag.

use std::time::Instant;

use crate::interfaces::cdr;
use crate::interfaces::msgs::{Float64, Image, JointState};
use crate::node::event::Event;
use crate::ros::args::{RosArgs, RosArgsError};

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

    /// The inputs' names in the order of [`Input::ALL`] (depth, joints, camera
    /// height, instruction, context, capture).
    pub fn input_names(&self) -> [&str; 6] {
        Input::ALL.map(|i| self.name(i))
    }

    pub fn name(&self, input: Input) -> &str {
        self.inputs
            .iter()
            .find(|(i, _)| *i == input)
            .map(|(_, n)| n.as_str())
            // `resolve` names every one of `Input::ALL`.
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

/// A message of role `input` as CDR (a bag's), received on `topic` at `received`, as
/// the core takes it.
pub fn decode(input: Input, topic: &str, data: &[u8], received: Instant) -> Event {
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
        Input::Instruction => {
            Event::instruction(cdr::decode::<String>(data).map_err(Into::into), received)
        }
        Input::Context => Event::context(cdr::decode::<String>(data).map_err(Into::into)),
        Input::Capture => Event::capture(cdr::decode::<String>(data).map_err(Into::into)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::predictor::MAX_SENTENCE_BYTES;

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
    fn decoding_bounds_what_a_message_holds() {
        let now = Instant::now();
        let huge = "put the cup on the table ".repeat(1000);
        match decode(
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
        match decode(
            Input::Context,
            "/context",
            &cdr::encode(&huge).unwrap(),
            now,
        ) {
            Event::Context(Ok(c)) => assert!(c.len() < MAX_SENTENCE_BYTES + 100),
            e => panic!("{e:?}"),
        }
        match decode(Input::Joints, "/joint_states", &[1, 2, 3], now) {
            Event::Undecodable { topic, count, .. } => {
                assert_eq!((topic.as_str(), count), ("/joint_states", 1));
            }
            e => panic!("{e:?}"),
        }
    }
}
