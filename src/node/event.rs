//! The core's inputs as events: a depth frame, joint states, a camera height, a
//! context, a capture request or an instruction, each holding a bounded amount
//! whatever a peer sent, and what the core does with each ([`apply`]). The live node
//! and replay make them (`ros::topics` decodes a message of each role) and hand them
//! over the same way.

use std::time::Instant;

use super::core::{Core, DecodeError, ECHO_BYTES, FrameError, HeadJoints, JointsError, clip};
use crate::depth::Metres;
use crate::interfaces::msgs::{Image, JointState, TargetAreaLikelihoodArray as Answer};
use crate::model::predictor::MAX_SENTENCE_BYTES;

/// One input as the core takes it. Each holds a bounded amount whatever a peer sent:
/// joint states are read into three numbers, texts over [`MAX_SENTENCE_BYTES`] are
/// clipped where they enter (the core refuses them either way).
#[derive(Debug)]
pub enum Event {
    Frame(Box<Image>),
    Joints(Result<HeadJoints, JointsError>),
    CameraHeight(f64),
    /// A message that could not be decoded: `count` of them on `topic`, the last
    /// one's error.
    Undecodable {
        topic: String,
        count: u64,
        error: String,
    },
    Context(Result<String, DecodeError>),
    Capture(Result<String, DecodeError>),
    Instruction(Result<String, DecodeError>, Instant),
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
pub fn head_joints(js: &JointState) -> Result<HeadJoints, JointsError> {
    if js.name.len() != js.position.len() {
        return Err(JointsError {
            names: js.name.len(),
            positions: js.position.len(),
        });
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
pub fn depth_metres(img: &Image, size: (u32, u32)) -> Result<Metres, FrameError> {
    let (w, h) = size;
    if img.width != w || img.height != h {
        return Err(FrameError::Size {
            width: img.width,
            height: img.height,
            want_width: w,
            want_height: h,
        });
    }
    Metres::from_image_msg(
        &img.encoding,
        img.width,
        img.height,
        img.step,
        img.is_bigendian != 0,
        &img.data,
    )
    .map_err(FrameError::Depth)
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

    pub fn undecodable(topic: &str, error: &impl std::fmt::Display) -> Self {
        Event::Undecodable {
            topic: topic.to_string(),
            count: 1,
            error: clip(&error.to_string(), ECHO_BYTES),
        }
    }

    pub fn instruction(text: Result<String, DecodeError>, received: Instant) -> Self {
        match text {
            Ok(s) if s.len() > MAX_SENTENCE_BYTES => Event::too_long(&s, "instruction", received),
            r => Event::Instruction(r.map_err(|e| DecodeError(clip(&e.0, ECHO_BYTES))), received),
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

    pub fn context(text: Result<String, DecodeError>) -> Self {
        Event::Context(
            text.map(bounded)
                .map_err(|e| DecodeError(clip(&e.0, ECHO_BYTES))),
        )
    }

    pub fn capture(text: Result<String, DecodeError>) -> Self {
        Event::Capture(
            text.map(bounded)
                .map_err(|e| DecodeError(clip(&e.0, ECHO_BYTES))),
        )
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
        header: crate::interfaces::msgs::Header {
            stamp: crate::interfaces::msgs::time_from_secs(now),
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
}
