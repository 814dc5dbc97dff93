//! The node's logic without DDS: inputs in (depth frames, joint states, camera height,
//! contexts, capture requests, instructions), answers, logs and diagnostics out. The
//! DDS wiring (`mmcgan node`) and offline replay feed the same [`Core`], so what a
//! test sees here is what the robot gets.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::depth::{DepthImage, Metres};
use crate::domain::class;
use crate::error::{CaptureError, InstructionError, ModelError};
use crate::geometry::{Intrinsics, Meta, hsr};
use crate::interfaces::msgs::{
    DiagnosticArray, DiagnosticStatus, Header, KeyValue, TargetAreaLikelihood as Tal,
    TargetAreaLikelihoodArray as Answer, Time, UnscoredArea, time_from_secs,
};
use crate::model::predictor::{AreaFeature, DEFAULT_CONTEXT, MAX_SENTENCE_BYTES, Predictor};

use super::config::{AreaSpec, AreasFile, TargetHeight};
use super::plane::estimate_support;

/// Tunable behaviour (the node's ROS parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// A depth frame older than this (s, node clock, since it was received) is not
    /// captured.
    pub max_frame_age_s: f64,
    /// Joint states older than this are not used for capture.
    pub max_joint_age_s: f64,
    /// A camera height message older than this gives way to the kinematics.
    pub max_camera_height_age_s: f64,
    pub pan_tolerance_rad: f64,
    pub tilt_tolerance_rad: f64,
    /// While the head stays on an area, its observation is renewed this often (s).
    pub recapture_period_s: f64,
    /// A frame is captured only if it arrived this long (s) after the joint states
    /// last showed the head moving: joint states come every 10-20 ms, so without a
    /// settling time a frame arriving between two of them while the head turns (at
    /// the start of a move off an area, say) would count as still.
    pub settle_s: f64,
    /// Used when no context has been received (or the last one was empty).
    pub default_context: String,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            max_frame_age_s: 0.5,
            max_joint_age_s: 0.5,
            max_camera_height_age_s: 2.0,
            pan_tolerance_rad: 0.05,
            tilt_tolerance_rad: 0.05,
            recapture_period_s: 1.0,
            settle_s: 0.1,
            default_context: DEFAULT_CONTEXT.to_string(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    Debug,
    Info,
    Warn,
    Error,
}

/// One area's cached observation: x_v from the frozen extractor and where it came from.
#[derive(Debug, Clone)]
pub struct Observation {
    pub feature: AreaFeature,
    pub meta: Meta,
    pub stamp: Time,
    pub live: bool,
    pub camera_height_source: u8,
    pub target_height_source: u8,
    pub camera_angle_source: u8,
    /// Node clock when it was taken (s).
    pub taken_at: f64,
}

#[derive(Debug, Clone)]
pub struct Area {
    pub spec: AreaSpec,
    pub observation: Option<Observation>,
    /// Why the last capture attempt failed (cleared by a good one).
    pub last_error: Option<CaptureError>,
}

#[derive(Debug, Clone)]
struct Frame {
    metres: Metres,
    stamp: Time,
    received: f64,
}

#[derive(Debug, Clone, Copy)]
struct Head {
    pan: f64,
    tilt: f64,
    lift: Option<f64>,
    received: f64,
    /// When pan or tilt last changed (node clock): a frame received before that may
    /// have been taken while the head was still turning.
    moved_at: f64,
}

/// Pan/tilt changes below this (rad) are encoder noise, not motion.
const HEAD_STILL_RAD: f64 = 1e-3;

/// Arrival times over a window, for rates.
#[derive(Debug, Default, Clone)]
struct Rate {
    times: VecDeque<f64>,
    total: u64,
}

const RATE_WINDOW_S: f64 = 5.0;
/// Ticks a rate keeps (1 kHz over the window).
const RATE_MAX_TICKS: usize = 5000;

impl Rate {
    fn tick(&mut self, now: f64) {
        self.total += 1;
        // Bounded whatever the clock does (a sim clock that stands still pops nothing
        // below): the rate saturates at RATE_MAX_TICKS / RATE_WINDOW_S.
        if self.times.len() >= RATE_MAX_TICKS {
            self.times.pop_front();
        }
        self.times.push_back(now);
        while self
            .times
            .front()
            .is_some_and(|&t| t < now - RATE_WINDOW_S || t > now)
        {
            self.times.pop_front();
        }
    }
    fn hz(&self, now: f64) -> f64 {
        let n = self
            .times
            .iter()
            .filter(|&&t| t >= now - RATE_WINDOW_S)
            .count();
        n as f64 / RATE_WINDOW_S
    }
}

#[derive(Debug, Default, Clone)]
struct Stats {
    depth: Rate,
    depth_rejected: u64,
    depth_last_error: Option<String>,
    joints: Rate,
    joints_rejected: u64,
    joints_last_error: Option<String>,
    camera_height: Rate,
    camera_height_rejected: u64,
    instructions: u64,
    instruction_errors: u64,
    instruction_last_error: Option<String>,
    /// Latencies (ms) of the last answers.
    latencies: VecDeque<f64>,
    captures: u64,
    capture_last_error: Option<String>,
    captures_rejected: u64,
    contexts_rejected: u64,
    undecodable: u64,
    /// What the node's input queues dropped by their rules (set by the node).
    input_drops: Dropped,
}

/// Counts of inputs the node's input lanes dropped by their rule (the ROS adapter's
/// inbox counts them; the diagnostics report them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Dropped {
    /// Frames replaced by a newer one before the consumer took them.
    pub frames: u64,
    /// Sensor messages dropped from a full lane.
    pub sensors: u64,
    /// Times a producer found the command lane full and had to wait (nothing lost).
    pub command_waits: u64,
}

const LATENCY_WINDOW: usize = 200;
/// How much of a refused over-long text an answer or a log line repeats, bytes.
pub const ECHO_BYTES: usize = 200;

/// `text` as a log line or an answer may carry it: whole up to `max` bytes, else its
/// first `max` bytes (at a character boundary) and its length, so a peer's 100 MB
/// string costs the node's answers and logs 200 bytes.
pub fn clip(text: &str, max: usize) -> String {
    if text.len() <= max {
        return text.to_string();
    }
    let mut end = max;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}... ({} bytes)", &text[..end], text.len())
}

/// Camera heights above this (m), measured or derived, are refused.
pub const MAX_CAMERA_HEIGHT_M: f64 = 3.0;
/// Repeated input errors are logged at most this often (s); diagnostics count all.
const LOG_THROTTLE_S: f64 = 5.0;

/// The three joints that place the head camera, as one joint-state message gives them;
/// a joint the message does not name is `None` (the last known value stands).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeadJoints {
    pub pan: Option<f64>,
    pub tilt: Option<f64>,
    pub lift: Option<f64>,
}

/// A message the transport could not decode, in its decoder's words (CDR's in replay,
/// the DDS reader's in the live node): the core counts it, logs it and, for an
/// instruction, answers with it. Text rather than the decoder's error: two
/// transports' errors meet here, the answer echoes it clipped, and the core's events
/// are plain values (`Clone`, `PartialEq`) that replay tests compare.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DecodeError(pub String);

impl From<crate::interfaces::cdr::CdrError> for DecodeError {
    fn from(e: crate::interfaces::cdr::CdrError) -> Self {
        Self(e.to_string())
    }
}

/// Joint states whose names and positions differ in count: which position is which
/// is unknown, so none is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("joint states rejected: {names} names but {positions} positions")]
pub struct JointsError {
    pub names: usize,
    pub positions: usize,
}

/// Why a depth image message is no frame for the extractor.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// Compared before any decoding: a frame of another size costs a comparison.
    #[error("frame is {width}x{height}, the extractor takes {want_width}x{want_height}")]
    Size {
        width: u32,
        height: u32,
        want_width: u32,
        want_height: u32,
    },
    #[error("{0}")]
    Depth(crate::error::DepthError),
}

pub struct Core {
    pub predictor: Predictor,
    pub areas: Vec<Area>,
    pub settings: Settings,
    pub areas_file: PathBuf,
    intrinsics: Intrinsics,
    frame: Option<Frame>,
    head: Option<Head>,
    camera_height: Option<(f64, f64)>,
    context: Option<String>,
    sequence: u64,
    stats: Stats,
    logs: Vec<(Level, String)>,
    throttle: Vec<(String, f64)>,
    /// How long ago an instant was: the answer's latency from its instruction's
    /// arrival ([`Core::with_clock`]).
    elapsed: Elapsed,
}

/// How long ago an instant was. The core reads no clock of its own but this one: the
/// monotonic clock's `Instant::elapsed` by default, a fixed one where a test or a
/// deterministic replay wants equal latencies.
pub type Elapsed = fn(Instant) -> Duration;

/// Why the core cannot start on an areas file.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(
        "areas file {}: area[{index}] ({id}): these models read the area's map entry: give size = [along, across] and reach (m), and furniture one of table, drawer, desk, shelf (got {furniture:?})",
        path.display()
    )]
    NoMapEntry {
        path: PathBuf,
        index: usize,
        id: String,
        furniture: String,
    },
    #[error("areas file {}: area[{index}] ({id}).observation.depth {}: {error}", path.display(), depth.display())]
    Observation {
        path: PathBuf,
        index: usize,
        id: String,
        depth: PathBuf,
        // Boxed: a depth error is large, and start-up fails at most once.
        error: Box<ObservationError>,
    },
    #[error("{areas} areas but {frames} observation frames")]
    Frames { areas: usize, frames: usize },
    #[error(
        "area[{index}] ({id}): a frame is given where the areas file has no observation, or none where it has one"
    )]
    FrameMismatch { index: usize, id: String },
}

/// What is wrong with an area's pre-collected observation. Each prints its source's
/// message (not also as `source()`, as `crate::error`'s do).
#[derive(Debug, thiserror::Error)]
pub enum ObservationError {
    #[error("{0}")]
    Depth(crate::error::DepthError),
    #[error("target_height \"estimate\": {0}")]
    Estimate(crate::error::PlaneError),
    #[error("{0}")]
    Model(ModelError),
}

/// An area that models reading the map cannot score: the map does not describe it.
/// Said at start-up, not at the first capture.
pub fn missing_map(
    predictor: &Predictor,
    areas_file: &std::path::Path,
    index: usize,
    spec: &AreaSpec,
) -> Option<StartError> {
    (predictor.needs_map() && spec.map().is_none()).then(|| StartError::NoMapEntry {
        path: areas_file.to_path_buf(),
        index,
        id: spec.id.clone(),
        furniture: spec.furniture.clone(),
    })
}

impl Core {
    /// Computes x_v of the pre-collected observations of the areas file (once each),
    /// from their depth images (`frames`, one per area in the file's order, None for
    /// an area captured live: `crate::config::observation_frames` reads them). An
    /// observation that cannot be used stops start-up, naming the area and the file,
    /// which `areas_file` names.
    pub fn new(
        predictor: Predictor,
        areas_file: PathBuf,
        areas: AreasFile,
        frames: Vec<Option<DepthImage>>,
        settings: Settings,
    ) -> Result<Self, StartError> {
        if frames.len() != areas.areas.len() {
            return Err(StartError::Frames {
                areas: areas.areas.len(),
                frames: frames.len(),
            });
        }
        let c = predictor.extractor_config();
        let intrinsics = Intrinsics {
            width: c.frame_width,
            height: c.frame_height,
            ..Intrinsics::XTION
        };
        let mut out = Vec::new();
        for (i, (spec, frame)) in areas.areas.into_iter().zip(frames).enumerate() {
            if let Some(e) = missing_map(&predictor, &areas_file, i, &spec) {
                return Err(e);
            }
            let observation = match (&spec.observation, frame) {
                (None, None) => None,
                (None, Some(_)) | (Some(_), None) => {
                    return Err(StartError::FrameMismatch {
                        index: i,
                        id: spec.id.clone(),
                    });
                }
                (Some(o), Some(img)) => {
                    let at = |error: ObservationError| StartError::Observation {
                        path: areas_file.clone(),
                        index: i,
                        id: spec.id.clone(),
                        depth: o.depth.clone(),
                        error: Box::new(error),
                    };
                    let metres = img.to_metres();
                    let (target, source) = match spec.target_height {
                        TargetHeight::Metres(h) => (h, Tal::SOURCE_CONFIGURED),
                        TargetHeight::Estimate => {
                            let fit = estimate_support(
                                &metres,
                                &intrinsics,
                                o.camera_height,
                                o.camera_angle,
                            )
                            .map_err(|e| at(ObservationError::Estimate(e)))?;
                            (fit.height_m, Tal::SOURCE_ESTIMATED)
                        }
                    };
                    let meta = Meta {
                        camera_height_m: o.camera_height,
                        target_height_m: target,
                        camera_angle_rad: o.camera_angle,
                    };
                    let feature = predictor
                        .area_feature(&metres, meta, spec.map().as_ref())
                        .map_err(|e| at(ObservationError::Model(e)))?;
                    Some(Observation {
                        feature,
                        meta,
                        stamp: Time::default(),
                        live: false,
                        camera_height_source: Tal::SOURCE_CONFIGURED,
                        target_height_source: source,
                        camera_angle_source: Tal::SOURCE_CONFIGURED,
                        taken_at: 0.0,
                    })
                }
            };
            out.push(Area {
                spec,
                observation,
                last_error: None,
            });
        }
        Ok(Self {
            predictor,
            areas: out,
            settings,
            areas_file,
            intrinsics,
            frame: None,
            head: None,
            camera_height: None,
            context: None,
            sequence: 0,
            stats: Stats::default(),
            logs: Vec::new(),
            throttle: Vec::new(),
            elapsed: |t| t.elapsed(),
        })
    }

    /// The core with `elapsed` as its clock for answer latencies.
    pub fn with_clock(mut self, elapsed: Elapsed) -> Self {
        self.elapsed = elapsed;
        self
    }

    /// Log lines since the last call, for the terminal and /rosout.
    pub fn drain_logs(&mut self) -> Vec<(Level, String)> {
        std::mem::take(&mut self.logs)
    }

    fn log(&mut self, level: Level, msg: String) {
        self.logs.push((level, msg));
    }

    /// Logs a repeated input error once per [`LOG_THROTTLE_S`] per kind.
    fn log_throttled(&mut self, kind: &str, now: f64, msg: String) {
        self.log_throttled_at(Level::Warn, kind, now, msg);
    }

    /// [`Self::log_throttled`] at another level.
    fn log_throttled_at(&mut self, level: Level, kind: &str, now: f64, msg: String) {
        match self.throttle.iter_mut().find(|(k, _)| k == kind) {
            Some((_, last)) if (now - *last).abs() < LOG_THROTTLE_S => return,
            Some((_, last)) => *last = now,
            None => self.throttle.push((kind.to_string(), now)),
        }
        self.log(level, msg);
    }

    /// The input queues' drop counts, for /diagnostics.
    pub fn set_input_drops(&mut self, d: Dropped) {
        self.stats.input_drops = d;
    }

    pub fn instructions_answered(&self) -> u64 {
        self.sequence
    }

    /// The frame size the extractor takes (a frame of another size is refused before
    /// it is decoded: [`super::event::depth_metres`]).
    pub fn frame_size(&self) -> (u32, u32) {
        (self.intrinsics.width, self.intrinsics.height)
    }

    /// A depth frame in metres, stamped `stamp`, or why it could not be read. Bad
    /// frames are counted, logged and kept out; the last good frame stays.
    pub fn on_depth_frame(&mut self, frame: Result<Metres, FrameError>, stamp: Time, now: f64) {
        self.stats.depth.tick(now);
        match frame {
            Ok(metres) => {
                self.frame = Some(Frame {
                    metres,
                    stamp,
                    received: now,
                });
                self.stats.depth_last_error = None;
                self.try_live_capture(now);
            }
            Err(e) => {
                self.stats.depth_rejected += 1;
                let msg = format!("depth frame rejected: {e}");
                self.log_throttled("depth", now, msg.clone());
                self.stats.depth_last_error = Some(msg);
            }
        }
    }

    /// The joints the camera pose needs, as [`super::event::head_joints`] reads them from one
    /// message (the node reads them where the message arrives, so that its queues hold
    /// three numbers whatever size of message a peer sent).
    pub fn on_head_joints(&mut self, joints: Result<HeadJoints, JointsError>, now: f64) {
        self.stats.joints.tick(now);
        let HeadJoints { pan, tilt, lift } = match joints {
            Ok(j) => j,
            Err(e) => {
                self.stats.joints_rejected += 1;
                let msg = clip(&e.to_string(), ECHO_BYTES);
                self.log_throttled("joints", now, msg.clone());
                self.stats.joints_last_error = Some(msg);
                return;
            }
        };
        if pan.is_none() && tilt.is_none() && lift.is_none() {
            return;
        }
        let bad = [
            ("head_pan_joint", pan),
            ("head_tilt_joint", tilt),
            ("arm_lift_joint", lift),
        ]
        .into_iter()
        .find(|(_, v)| v.is_some_and(|v| !v.is_finite()));
        if let Some((name, v)) = bad {
            self.stats.joints_rejected += 1;
            let msg = format!("joint states rejected: {name} is {v:?}");
            self.log_throttled("joints", now, msg.clone());
            self.stats.joints_last_error = Some(msg);
            return;
        }
        // Finite is not enough: the camera height, and the plane fit's histogram, are
        // sized from these, so a reading the robot cannot give is refused here.
        let outside = [
            ("head_pan_joint", pan, hsr::HEAD_PAN_RAD, "rad"),
            ("head_tilt_joint", tilt, hsr::HEAD_TILT_RAD, "rad"),
            ("arm_lift_joint", lift, hsr::ARM_LIFT_M, "m"),
        ]
        .into_iter()
        .find(|(_, v, r, _)| v.is_some_and(|v| !hsr::joint_reading_ok(v, *r)));
        if let Some((name, Some(v), (lo, hi), unit)) = outside {
            self.stats.joints_rejected += 1;
            let msg = format!(
                "joint states rejected: {name} is {v} {unit}, outside the HSR's range {lo}..{hi} {unit}"
            );
            self.log_throttled("joints", now, msg.clone());
            self.stats.joints_last_error = Some(msg);
            return;
        }
        let prev = self.head;
        let (Some(pan), Some(tilt)) = (pan.or(prev.map(|h| h.pan)), tilt.or(prev.map(|h| h.tilt)))
        else {
            let msg =
                "joint states lack head_pan_joint or head_tilt_joint; the head pose is unknown"
                    .to_string();
            self.log_throttled("joints", now, msg.clone());
            self.stats.joints_last_error = Some(msg);
            return;
        };
        let moved = prev.is_none_or(|h| {
            (h.pan - pan).abs() > HEAD_STILL_RAD || (h.tilt - tilt).abs() > HEAD_STILL_RAD
        });
        self.head = Some(Head {
            pan,
            tilt,
            lift: lift.or(prev.and_then(|h| h.lift)),
            received: now,
            moved_at: if moved {
                now
            } else {
                prev.map_or(now, |h| h.moved_at)
            },
        });
        self.stats.joints_last_error = None;
    }

    /// Camera height in metres from a topic (preferred over the kinematics while fresh).
    pub fn on_camera_height(&mut self, metres: f64, now: f64) {
        self.stats.camera_height.tick(now);
        if !(metres.is_finite() && (0.0..=MAX_CAMERA_HEIGHT_M).contains(&metres)) {
            self.stats.camera_height_rejected += 1;
            self.log_throttled(
                "camera_height",
                now,
                format!("camera height {metres} m rejected: outside [0, {MAX_CAMERA_HEIGHT_M}] m"),
            );
            return;
        }
        self.camera_height = Some((metres, now));
    }

    /// A message on an input topic that could not be decoded (wrong type on the topic,
    /// invalid CDR or UTF-8): counted and logged; instructions get an answer instead.
    pub fn on_undecodable(&mut self, topic: &str, error: &str, now: f64) {
        self.on_undecodable_count(topic, error, 1, now);
    }

    /// `count` undecodable messages on `topic`, `error` the last one's (the node tallies
    /// them per topic where they arrive, so that a flood of garbage takes no queue room
    /// from the joint states).
    pub fn on_undecodable_count(&mut self, topic: &str, error: &str, count: u64, now: f64) {
        self.stats.undecodable += count;
        self.log_throttled(
            topic,
            now,
            format!(
                "message on {topic} could not be decoded: {}",
                clip(error, ECHO_BYTES)
            ),
        );
    }

    /// The context sentence for the next instructions; empty resets to the default.
    pub fn on_context(&mut self, text: Result<String, DecodeError>, now: f64) {
        match text {
            Ok(t) if t.trim().is_empty() => {
                self.context = None;
                self.log(
                    Level::Info,
                    format!("context cleared; using {:?}", self.settings.default_context),
                );
            }
            Ok(t) if t.len() > MAX_SENTENCE_BYTES => {
                // Kept out, like an instruction that long: the answers say which
                // context they used.
                self.stats.contexts_rejected += 1;
                self.log_throttled(
                    "context",
                    now,
                    format!(
                        "context rejected: more than {MAX_SENTENCE_BYTES} bytes ({:?}); keeping {:?}",
                        clip(&t, ECHO_BYTES),
                        self.context
                            .as_deref()
                            .unwrap_or(&self.settings.default_context)
                    ),
                );
            }
            Ok(t) => {
                self.log_throttled_at(
                    Level::Info,
                    "context ok",
                    now,
                    format!("context: {:?}", clip(&t, ECHO_BYTES)),
                );
                self.context = Some(t);
            }
            Err(e) => {
                self.stats.undecodable += 1;
                self.log_throttled(
                    "context",
                    now,
                    format!(
                        "context message could not be decoded: {}",
                        clip(&e.0, ECHO_BYTES)
                    ),
                );
            }
        }
    }

    /// An explicit capture request naming an area: the current frame becomes its
    /// observation.
    pub fn on_capture(
        &mut self,
        text: Result<String, DecodeError>,
        now: f64,
    ) -> Result<(), CaptureError> {
        let r = match text {
            Err(e) => Err(CaptureError::Undecodable(clip(&e.0, ECHO_BYTES))),
            Ok(id) => {
                let id = id.trim();
                match self.areas.iter().position(|a| a.spec.id == id) {
                    None => Err(CaptureError::UnknownArea {
                        id: clip(id, ECHO_BYTES),
                        known: self
                            .areas
                            .iter()
                            .map(|a| a.spec.id.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                    }),
                    // Without a capture pose nothing says the head looks at the area:
                    // its pre-collected observation stays.
                    Some(i) if self.areas[i].spec.capture.is_none() => {
                        Err(CaptureError::NoCapturePose {
                            id: id.to_string(),
                            areas_file: self.areas_file.clone(),
                        })
                    }
                    Some(i) => {
                        let r = self.capture(i, now);
                        if let Err(e) = &r {
                            self.areas[i].last_error = Some(e.clone());
                        }
                        r
                    }
                }
            }
        };
        if let Err(e) = &r {
            self.stats.captures_rejected += 1;
            self.stats.capture_last_error = Some(e.to_string());
            self.log_throttled("capture request", now, e.to_string());
        }
        r
    }

    /// On each good frame: areas whose capture pose the head is on take it, if the
    /// frame arrived after the head stopped moving and settled.
    fn try_live_capture(&mut self, now: f64) {
        let Some(head) = self.head else { return };
        if self
            .frame
            .as_ref()
            .is_none_or(|f| f.received < head.moved_at + self.settings.settle_s)
        {
            return;
        }
        for i in 0..self.areas.len() {
            let a = &self.areas[i];
            let Some(c) = a.spec.capture else { continue };
            let on = (head.pan - c.head_pan).abs() <= self.settings.pan_tolerance_rad
                && (head.tilt - c.head_tilt).abs() <= self.settings.tilt_tolerance_rad;
            let due = match &a.observation {
                Some(o) if o.live => {
                    now - o.taken_at >= self.settings.recapture_period_s || now < o.taken_at
                }
                _ => true,
            };
            if on
                && due
                && let Err(e) = self.capture(i, now)
            {
                let msg = format!("live capture of {}: {e}", self.areas[i].spec.id);
                self.areas[i].last_error = Some(e.clone());
                self.stats.capture_last_error = Some(msg.clone());
                self.log_throttled(&format!("capture {i}"), now, msg);
            }
        }
    }

    /// Camera height now: the topic while fresh, else the HSR kinematics.
    fn camera_height_now(&self, head: &Head, now: f64) -> Result<(f64, u8), CaptureError> {
        if let Some((h, at)) = self.camera_height
            && now - at <= self.settings.max_camera_height_age_s
            && now >= at
        {
            return Ok((h, Tal::SOURCE_MEASURED));
        }
        match head.lift {
            Some(lift) => {
                let h = hsr::camera_height(lift, head.tilt);
                // Derived values are checked like measured ones.
                if !(h.is_finite() && (0.0..=MAX_CAMERA_HEIGHT_M).contains(&h)) {
                    return Err(CaptureError::DerivedCameraHeight {
                        height_m: h,
                        lift_m: lift,
                        tilt_rad: head.tilt,
                        max_m: MAX_CAMERA_HEIGHT_M,
                    });
                }
                Ok((h, Tal::SOURCE_DERIVED))
            }
            None => Err(CaptureError::NoCameraHeight),
        }
    }

    fn capture(&mut self, i: usize, now: f64) -> Result<(), CaptureError> {
        let frame = self.frame.as_ref().ok_or(CaptureError::NoFrame)?;
        let age = now - frame.received;
        // A negative age (the clock switched to sim time, or went back) is stale too.
        if !(0.0..=self.settings.max_frame_age_s).contains(&age) {
            return Err(CaptureError::StaleFrame {
                age_s: age,
                max_s: self.settings.max_frame_age_s,
            });
        }
        let head = self.head.ok_or(CaptureError::NoHead)?;
        let jage = now - head.received;
        if !(0.0..=self.settings.max_joint_age_s).contains(&jage) {
            return Err(CaptureError::StaleJoints {
                age_s: jage,
                max_s: self.settings.max_joint_age_s,
            });
        }
        let (camera_height, ch_source) = self.camera_height_now(&head, now)?;
        let spec = &self.areas[i].spec;
        let (target, t_source) = match spec.target_height {
            TargetHeight::Metres(h) => (h, Tal::SOURCE_CONFIGURED),
            TargetHeight::Estimate => {
                let fit =
                    estimate_support(&frame.metres, &self.intrinsics, camera_height, head.tilt)
                        .map_err(CaptureError::TargetHeight)?;
                (fit.height_m, Tal::SOURCE_ESTIMATED)
            }
        };
        let meta = Meta {
            camera_height_m: camera_height,
            target_height_m: target,
            camera_angle_rad: head.tilt,
        };
        let feature = self
            .predictor
            .area_feature(&frame.metres, meta, self.areas[i].spec.map().as_ref())
            .map_err(|e| CaptureError::Extractor(e.to_string()))?;
        let first = self.areas[i].observation.as_ref().is_none_or(|o| !o.live);
        let obs = Observation {
            feature,
            meta,
            stamp: frame.stamp.clone(),
            live: true,
            camera_height_source: ch_source,
            target_height_source: t_source,
            camera_angle_source: Tal::SOURCE_MEASURED,
            taken_at: now,
        };
        let area = &mut self.areas[i];
        area.observation = Some(obs);
        area.last_error = None;
        self.stats.captures += 1;
        if first {
            let msg = format!(
                "captured {} (camera height {camera_height:.3} m {}, target height {target:.3} m {}, tilt {:.3} rad)",
                self.areas[i].spec.id,
                source_name(ch_source),
                source_name(t_source),
                head.tilt
            );
            self.log(Level::Info, msg);
        }
        Ok(())
    }

    /// Scores every area that has an observation and returns the answer, ranked best
    /// first. Every call gives exactly one answer, with an error status when nothing
    /// can be scored.
    pub fn on_instruction(
        &mut self,
        text: Result<String, DecodeError>,
        now: f64,
        received: Instant,
    ) -> Answer {
        self.answer(text, None, now, received, None)
    }

    /// An instruction with a context of its own (a service request): `context`, when
    /// given and not blank, is used for this answer only; the node's context stays.
    pub fn on_request(
        &mut self,
        text: Result<String, DecodeError>,
        context: Option<String>,
        now: f64,
        received: Instant,
    ) -> Answer {
        let context = context.filter(|c| !c.trim().is_empty());
        self.answer(text, context, now, received, None)
    }

    /// The error answer to an instruction that is not scored (`reason` says why):
    /// counted and numbered like every other, so each still gets exactly one answer.
    pub fn refuse_instruction(
        &mut self,
        text: Result<String, DecodeError>,
        now: f64,
        received: Instant,
        reason: &str,
    ) -> Answer {
        self.answer(text, None, now, received, Some(reason))
    }

    /// [`Self::refuse_instruction`] for a request with its own context (shown in the
    /// answer; blank: the node's).
    pub fn refuse_request(
        &mut self,
        text: Result<String, DecodeError>,
        context: Option<String>,
        now: f64,
        received: Instant,
        reason: &str,
    ) -> Answer {
        let context = context.filter(|c| !c.trim().is_empty());
        self.answer(text, context, now, received, Some(reason))
    }

    fn answer(
        &mut self,
        text: Result<String, DecodeError>,
        own_context: Option<String>,
        now: f64,
        received: Instant,
        refuse: Option<&str>,
    ) -> Answer {
        self.sequence += 1;
        self.stats.instructions += 1;
        // A request's own context longer than the models take is refused like an
        // instruction that long; its echo is clipped.
        let own_too_long = own_context
            .as_ref()
            .filter(|c| c.len() > MAX_SENTENCE_BYTES)
            .map(|c| c.len());
        let (context, defaulted) = match (own_context, &self.context) {
            (Some(c), _) if own_too_long.is_some() => (clip(&c, ECHO_BYTES), false),
            (Some(c), _) => (c, false),
            (None, Some(c)) => (c.clone(), false),
            (None, None) => (self.settings.default_context.clone(), true),
        };
        let refuse = match (refuse, own_too_long) {
            (Some(r), _) => Some(r.to_string()),
            (None, Some(n)) => Some(format!(
                "context is {n} bytes, more than {MAX_SENTENCE_BYTES}"
            )),
            (None, None) => None,
        };
        let mut ans = Answer {
            header: Header {
                stamp: time_from_secs(now),
                frame_id: String::new(),
            },
            sequence: self.sequence,
            // Echoed whole only when it is within what the models take; a longer one is
            // answered with an error, and its echo is clipped.
            instruction: text.as_deref().map_or(String::new(), |t| {
                if t.len() > MAX_SENTENCE_BYTES {
                    clip(t, ECHO_BYTES)
                } else {
                    t.to_string()
                }
            }),
            context: context.clone(),
            context_defaulted: defaulted,
            ..Answer::default()
        };
        let result = text
            .map_err(|e| InstructionError::Undecodable(clip(&e.0, ECHO_BYTES)))
            .and_then(|t| match refuse {
                Some(why) => Err(InstructionError::Refused(why)),
                None => self.score(&t, &context, &mut ans),
            });
        // The one place an error becomes the answer's status and message.
        if let Err(e) = result {
            ans.status = Answer::STATUS_ERROR;
            ans.message = e.to_string();
            ans.areas.clear();
        }
        if ans.status == Answer::STATUS_ERROR {
            self.stats.instruction_errors += 1;
            self.stats.instruction_last_error = Some(ans.message.clone());
            self.log(
                Level::Warn,
                format!("instruction #{}: {}", ans.sequence, ans.message),
            );
        } else {
            let best = ans
                .areas
                .first()
                .map(|a| format!("{} (p(A1)+p(A2) {:.3})", a.area_id, a.binarised_score))
                .unwrap_or_default();
            self.log(
                Level::Info,
                format!(
                    "instruction #{} {:?}: {} area(s) ranked, best {best}; {}",
                    ans.sequence,
                    ans.instruction,
                    ans.areas.len(),
                    ans.message
                ),
            );
        }
        let ms = (self.elapsed)(received).as_secs_f64() * 1e3;
        ans.latency_ms = ms as f32;
        self.stats.latencies.push_back(ms);
        if self.stats.latencies.len() > LATENCY_WINDOW {
            self.stats.latencies.pop_front();
        }
        ans
    }

    fn score(
        &self,
        instruction: &str,
        context: &str,
        ans: &mut Answer,
    ) -> Result<(), InstructionError> {
        if self.areas.is_empty() {
            return Err(InstructionError::NoAreas {
                areas_file: self.areas_file.clone(),
            });
        }
        let scored: Vec<usize> = (0..self.areas.len())
            .filter(|&i| self.areas[i].observation.is_some())
            .collect();
        for a in &self.areas {
            if a.observation.is_none() {
                let (reason, message) = match &a.last_error {
                    Some(e) if e.is_missing_input() => {
                        (UnscoredArea::REASON_NO_OBSERVATION, e.to_string())
                    }
                    Some(e) => (UnscoredArea::REASON_BAD_OBSERVATION, e.to_string()),
                    None => (
                        UnscoredArea::REASON_NO_OBSERVATION,
                        "not captured yet: the head has not looked at it".to_string(),
                    ),
                };
                ans.unscored.push(UnscoredArea {
                    area_id: a.spec.id.clone(),
                    furniture: a.spec.furniture.clone(),
                    reason,
                    message,
                });
            }
        }
        let feats: Vec<&AreaFeature> = scored
            .iter()
            .filter_map(|&i| self.areas[i].observation.as_ref().map(|o| &o.feature))
            .collect();
        // Sentences are checked even with no area to score, so the answer says what
        // was wrong with them first.
        let s = self
            .predictor
            .score(instruction, context, &feats)
            .map_err(|e| match e {
                ModelError::BadInput(why) => InstructionError::BadSentence(why),
                other => InstructionError::Model(other.to_string()),
            })?;
        let mut unknown: Vec<String> = s.instruction.unknown.clone();
        unknown.extend(s.context.unknown.iter().cloned());
        unknown.dedup();
        ans.unknown_words = unknown;
        if scored.is_empty() {
            return Err(InstructionError::NoObservation {
                configured: self.areas.len(),
            });
        }
        for (&i, p) in scored.iter().zip(&s.probs) {
            let a = &self.areas[i];
            // `scored` holds only areas with an observation.
            let o = a.observation.as_ref().expect("filtered above");
            let class = class::most_likely(p);
            ans.areas.push(Tal {
                area_id: a.spec.id.clone(),
                furniture: a.spec.furniture.clone(),
                probabilities: *p,
                binarised_score: class::suitability(p),
                predicted_class: class as u8 + 1,
                rank: 0,
                observation_stamp: o.stamp.clone(),
                live_capture: o.live,
                camera_height: o.meta.camera_height_m,
                camera_height_source: o.camera_height_source,
                target_height: o.meta.target_height_m,
                target_height_source: o.target_height_source,
                camera_angle: o.meta.camera_angle_rad,
                camera_angle_source: o.camera_angle_source,
            });
        }
        rank(&mut ans.areas);
        let defaulted = if ans.context_defaulted {
            "context defaulted"
        } else {
            "context received"
        };
        if ans.unscored.is_empty() {
            ans.status = Answer::STATUS_OK;
            ans.message = format!("{} area(s) scored; {defaulted}", ans.areas.len());
        } else {
            ans.status = Answer::STATUS_PARTIAL;
            ans.message = format!(
                "{} area(s) scored, {} not (see unscored); {defaulted}",
                ans.areas.len(),
                ans.unscored.len()
            );
        }
        Ok(())
    }

    /// The node's health for /diagnostics.
    pub fn diagnostics(&self, node: &str, now: f64, model_line: &str) -> DiagnosticArray {
        let kv = |k: &str, v: String| KeyValue {
            key: k.into(),
            value: v,
        };
        let status =
            |level: u8, what: &str, message: String, values: Vec<KeyValue>| DiagnosticStatus {
                level,
                name: format!("{node}: {what}"),
                message,
                hardware_id: "hsr".into(),
                values,
            };
        let s = &self.stats;
        let mut out = Vec::new();
        out.push(status(
            DiagnosticStatus::OK,
            "models",
            "loaded".into(),
            vec![
                kv("directory", self.predictor.dir.display().to_string()),
                kv("summary", model_line.to_string()),
            ],
        ));
        let age = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("{:.3}", now - t));
        let frame_age = self.frame.as_ref().map(|f| now - f.received);
        let (level, msg) = match (&s.depth_last_error, frame_age) {
            (Some(e), _) => (DiagnosticStatus::ERROR, e.clone()),
            (None, None) => (DiagnosticStatus::WARN, "no depth frame received".into()),
            (None, Some(a)) if a > self.settings.max_frame_age_s => (
                DiagnosticStatus::WARN,
                format!("last depth frame {a:.2} s old"),
            ),
            (None, Some(_)) => (DiagnosticStatus::OK, "receiving".into()),
        };
        out.push(status(
            level,
            "depth",
            msg,
            vec![
                kv("rate_hz", format!("{:.1}", s.depth.hz(now))),
                kv("received", s.depth.total.to_string()),
                kv("rejected", s.depth_rejected.to_string()),
                kv("replaced_by_newer", s.input_drops.frames.to_string()),
                kv(
                    "last_frame_age_s",
                    age(self.frame.as_ref().map(|f| f.received)),
                ),
            ],
        ));
        let head_age = self.head.map(|h| now - h.received);
        let (level, msg) = match (&s.joints_last_error, head_age) {
            (Some(e), _) => (DiagnosticStatus::WARN, e.clone()),
            (None, None) => (
                DiagnosticStatus::WARN,
                "no joint states with the head joints".into(),
            ),
            (None, Some(a)) if a > self.settings.max_joint_age_s => (
                DiagnosticStatus::WARN,
                format!("last joint states {a:.2} s old"),
            ),
            (None, Some(_)) => (DiagnosticStatus::OK, "receiving".into()),
        };
        out.push(status(
            level,
            "joint states",
            msg,
            vec![
                kv("rate_hz", format!("{:.1}", s.joints.hz(now))),
                kv("rejected", s.joints_rejected.to_string()),
                kv("sensor_messages_dropped", s.input_drops.sensors.to_string()),
                kv("last_age_s", age(self.head.map(|h| h.received))),
                kv(
                    "head_pan",
                    self.head
                        .map_or("unknown".into(), |h| format!("{:.3}", h.pan)),
                ),
                kv(
                    "head_tilt",
                    self.head
                        .map_or("unknown".into(), |h| format!("{:.3}", h.tilt)),
                ),
                kv(
                    "arm_lift",
                    self.head
                        .and_then(|h| h.lift)
                        .map_or("unknown".into(), |l| format!("{l:.3}")),
                ),
            ],
        ));
        let ch = self.head.map(|h| self.camera_height_now(&h, now));
        let (level, msg) = match &ch {
            Some(Ok((h, src))) => (
                DiagnosticStatus::OK,
                format!("{h:.3} m ({})", source_name(*src)),
            ),
            Some(Err(e)) => (DiagnosticStatus::WARN, e.to_string()),
            None => (
                DiagnosticStatus::WARN,
                "unknown: no joint states yet".into(),
            ),
        };
        out.push(status(
            level,
            "camera height",
            msg,
            vec![
                kv("topic_rate_hz", format!("{:.1}", s.camera_height.hz(now))),
                kv("topic_rejected", s.camera_height_rejected.to_string()),
            ],
        ));
        let with = self
            .areas
            .iter()
            .filter(|a| a.observation.is_some())
            .count();
        let live = self
            .areas
            .iter()
            .filter(|a| a.observation.as_ref().is_some_and(|o| o.live))
            .count();
        let level = if self.areas.is_empty() || with == 0 {
            DiagnosticStatus::ERROR
        } else if with < self.areas.len() {
            DiagnosticStatus::WARN
        } else {
            DiagnosticStatus::OK
        };
        out.push(status(
            level,
            "areas",
            format!(
                "{with} of {} with an observation ({live} live)",
                self.areas.len()
            ),
            vec![
                kv("file", self.areas_file.display().to_string()),
                kv("captures", s.captures.to_string()),
                kv("capture_requests_refused", s.captures_rejected.to_string()),
                kv(
                    "last_capture_error",
                    s.capture_last_error.clone().unwrap_or_default(),
                ),
            ],
        ));
        let mut lat: Vec<f64> = s.latencies.iter().copied().collect();
        lat.sort_by(f64::total_cmp);
        let pct = |q: f64| {
            if lat.is_empty() {
                "n/a".to_string()
            } else {
                format!("{:.3}", lat[((lat.len() - 1) as f64 * q).round() as usize])
            }
        };
        out.push(status(
            if s.instruction_last_error.is_some() {
                DiagnosticStatus::WARN
            } else {
                DiagnosticStatus::OK
            },
            "instructions",
            s.instruction_last_error
                .clone()
                .map_or(format!("{} answered", s.instructions), |e| {
                    format!("last error: {e}")
                }),
            vec![
                kv("answered", s.instructions.to_string()),
                kv("errors", s.instruction_errors.to_string()),
                kv("undecodable_messages", s.undecodable.to_string()),
                kv("contexts_rejected", s.contexts_rejected.to_string()),
                kv(
                    "command_queue_full_waits",
                    s.input_drops.command_waits.to_string(),
                ),
                kv("latency_ms_p50", pct(0.5)),
                kv("latency_ms_p99", pct(0.99)),
                kv(
                    "latency_ms_last",
                    s.latencies
                        .back()
                        .map_or("n/a".into(), |l| format!("{l:.3}")),
                ),
                kv(
                    "context",
                    self.context
                        .clone()
                        .unwrap_or_else(|| format!("(default) {}", self.settings.default_context)),
                ),
            ],
        ));
        DiagnosticArray {
            header: Header {
                stamp: time_from_secs(now),
                frame_id: String::new(),
            },
            status: out,
        }
    }
}

/// Sorts best first by p(A1)+p(A2) (the paper's ranking), ties by p(A1), then by the
/// areas file's order (the sort is stable), and numbers the ranks from 1.
pub fn rank(areas: &mut [Tal]) {
    areas.sort_by(|a, b| class::best_first(&a.probabilities, &b.probabilities));
    for (i, a) in areas.iter_mut().enumerate() {
        a.rank = i as u32 + 1;
    }
}

pub fn source_name(s: u8) -> &'static str {
    match s {
        Tal::SOURCE_CONFIGURED => "configured",
        Tal::SOURCE_MEASURED => "measured",
        Tal::SOURCE_DERIVED => "derived from arm_lift_joint and head_tilt_joint",
        Tal::SOURCE_ESTIMATED => "estimated from the depth image",
        _ => "unknown",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(id: &str, p: [f32; 4]) -> Tal {
        Tal {
            area_id: id.into(),
            probabilities: p,
            binarised_score: p[0] + p[1],
            ..Tal::default()
        }
    }

    #[test]
    fn ranking_is_by_binarised_score_then_a1_then_order() {
        let mut v = vec![
            area("low", [0.1, 0.1, 0.4, 0.4]),
            area("tie-a", [0.2, 0.4, 0.2, 0.2]),
            area("best", [0.6, 0.3, 0.05, 0.05]),
            area("tie-b", [0.4, 0.2, 0.2, 0.2]),
            area("tie-a2", [0.2, 0.4, 0.2, 0.2]),
        ];
        rank(&mut v);
        let ids: Vec<&str> = v.iter().map(|a| a.area_id.as_str()).collect();
        assert_eq!(ids, ["best", "tie-b", "tie-a", "tie-a2", "low"]);
        assert_eq!(
            v.iter().map(|a| a.rank).collect::<Vec<_>>(),
            [1, 2, 3, 4, 5]
        );
    }

    #[test]
    fn rates_over_the_window() {
        let mut r = Rate::default();
        for i in 0..300 {
            r.tick(f64::from(i) / 30.0);
        }
        assert!((r.hz(10.0) - 30.0).abs() < 0.5, "{}", r.hz(10.0));
        assert_eq!(r.hz(100.0), 0.0);
        assert_eq!(r.total, 300);
    }
}
