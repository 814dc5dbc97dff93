//! The ROS 2 node on the HSR (`mmcgan node`): its whole ROS adapter. Parameters
//! (declared, checked, set at run time), logging to the terminal and /rosout, the
//! subscriptions into the bounded [`Inbox`], and the loop that hands each input to the
//! DDS-free core through [`event`], the same path `mmcgan replay` takes.
//! Subscriptions feed one thread that owns the [`Core`] (so inputs are handled in
//! arrival order and every instruction gets exactly one answer); it publishes answers,
//! diagnostics and logs. [`run`] reads as setup (`startup`, `load_core`), wiring
//! (`wire`: subscriptions, the service, publishers), the loop (`serve`) and
//! `shut_down`.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use futures::StreamExt;
use ros2_client::ros2::LogLevel;
use ros2_client::service::RmwRequestId;
use ros2_client::{
    Name, Node, NodeName, NodeOptions, ParameterValue, Publisher, RosoutRaw, ServiceMapping,
    ServiceTypeName,
};

use crate::config::LoadError;
use crate::error::ModelError;
use crate::interfaces::msgs::{
    Clock, DiagnosticArray, Float64, Image, JointState, MarkerArray, RankAreasRequest,
    RankAreasResponse, TargetAreaLikelihoodArray, secs_of, time_from_secs,
};
use crate::model::predictor::{MAX_SENTENCE_BYTES, Predictor};
use crate::node::config::ConfigError;
use crate::node::core::{Core, DecodeError, ECHO_BYTES, Level, Settings, StartError, clip};
use crate::node::event::{self, Event};
use crate::ros::args::{ParamValue, RosArgs, RosArgsError};
use crate::ros::dds::{self, DdsError};
use crate::ros::inbox::{Inbox, InboxLimits};
use crate::ros::topics::{DEFAULT_NODE_NAME, Input, Topics};

/// On Ctrl-C the queued inputs are handled for at most this long.
const SHUTDOWN_DRAIN: Duration = Duration::from_secs(3);

/// Why the node did not start, or stopped without being asked to. Input never stops
/// it (every message gets a status or an answer); these are its set-up's failures.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Args(#[from] RosArgsError),
    #[error("--log-level {0:?}: use debug, info, warn, error or fatal")]
    LogLevel(String),
    #[error("parameter {name}: {why}")]
    Parameter { name: String, why: String },
    #[error("remapping {0} names none of the node's topics or services")]
    UnmatchedRemaps(String),
    #[error("parameter models_dir: loading the models in {}: {error}", dir.display())]
    Models {
        dir: PathBuf,
        error: Box<ModelError>,
    },
    #[error("parameter areas_file: {0}")]
    Areas(ConfigError),
    #[error(transparent)]
    Start(#[from] StartError),
    /// ros2-client or RustDDS refused `what`; their errors print as Debug (not all of
    /// them implement Display), so the text is theirs as they give it.
    #[error("{what}: {detail}")]
    Dds { what: String, detail: String },
    #[error(transparent)]
    Context(#[from] DdsError),
    #[error("the node's runtime: {0}")]
    Runtime(std::io::Error),
}

impl NodeError {
    fn dds(what: impl Into<String>, detail: impl std::fmt::Debug) -> Self {
        Self::Dds {
            what: what.into(),
            detail: format!("{detail:?}"),
        }
    }
}

/// The node's parameters: name, default, and what it is for (the README's table).
pub fn declared() -> Vec<(&'static str, ParamValue, &'static str)> {
    let s = Settings::default();
    vec![
        (
            "models_dir",
            ParamValue::String("models".into()),
            "model directory (manifest.json and three safetensors)",
        ),
        (
            "areas_file",
            ParamValue::String("config/areas.toml".into()),
            "candidate areas (TOML)",
        ),
        (
            "max_frame_age_s",
            ParamValue::Double(s.max_frame_age_s),
            "a depth frame older than this is not captured",
        ),
        (
            "max_joint_age_s",
            ParamValue::Double(s.max_joint_age_s),
            "joint states older than this are not used for capture",
        ),
        (
            "max_camera_height_age_s",
            ParamValue::Double(s.max_camera_height_age_s),
            "after this the camera height comes from the kinematics",
        ),
        (
            "capture.pan_tolerance_rad",
            ParamValue::Double(s.pan_tolerance_rad),
            "head pan within this of an area's pose captures it",
        ),
        (
            "capture.tilt_tolerance_rad",
            ParamValue::Double(s.tilt_tolerance_rad),
            "head tilt within this of an area's pose captures it",
        ),
        (
            "capture.recapture_period_s",
            ParamValue::Double(s.recapture_period_s),
            "while the head stays, the observation is renewed this often",
        ),
        (
            "capture.settle_s",
            ParamValue::Double(s.settle_s),
            "a frame is captured only this long after the head last moved",
        ),
        (
            "default_context",
            ParamValue::String(s.default_context.clone()),
            "context sentence used until one is received",
        ),
        (
            "diagnostics_period_s",
            ParamValue::Double(1.0),
            "period of /diagnostics",
        ),
    ]
}

fn to_ros(v: &ParamValue) -> ParameterValue {
    match v {
        ParamValue::Bool(b) => ParameterValue::Boolean(*b),
        ParamValue::Int(i) => ParameterValue::Integer(*i),
        ParamValue::Double(d) => ParameterValue::Double(*d),
        ParamValue::String(s) => ParameterValue::String(s.clone()),
        ParamValue::BoolArray(v) => ParameterValue::BooleanArray(v.clone()),
        ParamValue::IntArray(v) => ParameterValue::IntegerArray(v.clone()),
        ParamValue::DoubleArray(v) => ParameterValue::DoubleArray(v.clone()),
        ParamValue::StringArray(v) => ParameterValue::StringArray(v.clone()),
    }
}

/// Checks a value against the declared type (an integer is taken for a double, as
/// YAML writes `1` for `1.0`) and range.
fn check_param(name: &str, v: &ParameterValue) -> Result<ParameterValue, String> {
    let Some((_, default, _)) = declared().into_iter().find(|(n, _, _)| *n == name) else {
        if name == "use_sim_time" {
            return match v {
                ParameterValue::Boolean(_) => Ok(v.clone()),
                _ => Err("use_sim_time must be a bool".into()),
            };
        }
        return Err(format!("no parameter {name:?} (declared: {})", names()));
    };
    // Every double is a time or a tolerance; the bounds keep Duration and Instant
    // arithmetic from overflowing, and the diagnostics loop from spinning.
    let (lo, hi) = if name == "diagnostics_period_s" {
        (0.01, MAX_PARAM)
    } else {
        (0.0, MAX_PARAM)
    };
    let number = |d: f64| {
        if d.is_finite() && d > lo && d <= hi {
            Ok(ParameterValue::Double(d))
        } else {
            Err(format!(
                "{name} must be a positive number{}, at most {hi}",
                if lo > 0.0 {
                    format!(" over {lo}")
                } else {
                    String::new()
                }
            ))
        }
    };
    match (default, v) {
        (ParamValue::String(_), ParameterValue::String(s)) if s.len() > MAX_SENTENCE_BYTES => {
            Err(format!(
                "{name} is {} bytes, more than {MAX_SENTENCE_BYTES}",
                s.len()
            ))
        }
        (ParamValue::String(_), ParameterValue::String(s)) if !s.trim().is_empty() => Ok(v.clone()),
        (ParamValue::String(_), ParameterValue::String(_)) => {
            Err(format!("{name} must not be empty"))
        }
        (ParamValue::Double(_), ParameterValue::Double(d)) => number(*d),
        (ParamValue::Double(_), ParameterValue::Integer(i)) => number(*i as f64),
        (d, _) => Err(format!("{name} must be a {}, got {v:?}", d.type_name())),
    }
}

/// The largest value of a double parameter (s or rad): a day.
const MAX_PARAM: f64 = 86_400.0;

fn names() -> String {
    declared()
        .iter()
        .map(|(n, _, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

fn apply_setting(s: &mut Settings, name: &str, v: &ParameterValue) {
    let d = match v {
        ParameterValue::Double(d) => *d,
        _ => f64::NAN,
    };
    match name {
        "max_frame_age_s" => s.max_frame_age_s = d,
        "max_joint_age_s" => s.max_joint_age_s = d,
        "max_camera_height_age_s" => s.max_camera_height_age_s = d,
        "capture.pan_tolerance_rad" => s.pan_tolerance_rad = d,
        "capture.tilt_tolerance_rad" => s.tilt_tolerance_rad = d,
        "capture.recapture_period_s" => s.recapture_period_s = d,
        "capture.settle_s" => s.settle_s = d,
        "default_context" => {
            if let ParameterValue::String(t) = v {
                s.default_context = t.clone();
            }
        }
        _ => {}
    }
}

/// Command-lane entries: the core's commands (never dropped, in order) and the
/// parameter sets, which the node itself handles.
enum Command {
    Core(Event),
    /// A `rank_areas` request: its answer goes back to the caller too.
    Rank(RmwRequestId, Event),
    Param(String, ParameterValue),
}

/// Frames in the slot, joint states and camera heights in the sensor lane.
type NodeInbox = Inbox<Box<Image>, Event, Command>;

/// Queues a command, waiting while the lane is full: backpressure on the reliable
/// DDS reader, never a drop. Once the node has closed the lane (past its shutdown
/// drain) nothing more is taken: the command comes back.
async fn push_command(inbox: &NodeInbox, mut c: Command) -> Result<(), Command> {
    let mut waited = false;
    loop {
        match inbox.try_push_command(c) {
            Ok(()) => return Ok(()),
            Err(back) if inbox.commands_closed() => return Err(back),
            Err(back) => {
                if !waited {
                    inbox.note_command_wait();
                    waited = true;
                }
                c = back;
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
        }
    }
}

/// Terminal and /rosout, in rclcpp's terminal format.
struct Logger {
    handle: ros2_client::NodeLoggingHandle,
    name: String,
    min: Level,
    stdout: bool,
    rosout: bool,
}

impl Logger {
    fn log(&self, level: Level, stamp: f64, msg: &str) {
        if level < self.min {
            return;
        }
        let (tag, ros) = match level {
            Level::Debug => ("DEBUG", LogLevel::Debug),
            Level::Info => ("INFO", LogLevel::Info),
            Level::Warn => ("WARN", LogLevel::Warn),
            Level::Error => ("ERROR", LogLevel::Error),
        };
        if self.stdout {
            // Not eprintln!: it panics when stderr is a pipe whose reader has gone, and
            // a launcher's log reader that dies must not take the node with it. The
            // line still reaches /rosout below.
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "[{tag}] [{stamp:.9}] [{}]: {msg}",
                self.name
            );
        }
        if self.rosout {
            let t = time_from_secs(stamp);
            let t = ros2_client::builtin_interfaces::Time::new(t.sec, t.nanosec);
            self.handle
                .rosout_raw(t, ros, &self.name, msg, file!(), "mmcgan node", line!());
        }
    }
}

fn wall_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn parse_level(s: &str) -> Result<Level, NodeError> {
    Ok(match s {
        "debug" => Level::Debug,
        "info" => Level::Info,
        "warn" | "warning" => Level::Warn,
        "error" | "fatal" => Level::Error,
        other => return Err(NodeError::LogLevel(other.to_string())),
    })
}

/// What the ROS arguments and parameter files make of the node before any model is
/// loaded or socket opened: checked names, parameters and topics.
struct Startup {
    ros: RosArgs,
    node_name: String,
    namespace: String,
    /// Every declared parameter's value after files and `-p`.
    current: std::collections::HashMap<String, ParameterValue>,
    min_level: Level,
    use_sim_time: bool,
    topics: Topics,
    /// How many values the parameter files and `-p` gave this node.
    given: usize,
}

fn startup(ros_args: &[String]) -> Result<Startup, NodeError> {
    let ros = RosArgs::parse(ros_args)?;
    let (node_name, namespace) = ros.node_identity(DEFAULT_NODE_NAME, "/")?;
    // Parameters: declared defaults, then files and -p in order; each checked.
    let mut values: Vec<(String, ParameterValue)> = Vec::new();
    for (name, v) in ros.parameters(&node_name, &namespace)? {
        let v = check_param(&name, &to_ros(&v)).map_err(|why| NodeError::Parameter {
            name: name.clone(),
            why,
        })?;
        values.push((name, v));
    }
    // Every declared parameter's value now: its default, overridden in order.
    let mut current: std::collections::HashMap<String, ParameterValue> = declared()
        .into_iter()
        .map(|(n, d, _)| (n.to_string(), to_ros(&d)))
        .collect();
    for (n, v) in &values {
        if let Some(slot) = current.get_mut(n) {
            *slot = v.clone();
        }
    }
    let min_level = parse_level(ros.log_level.as_deref().unwrap_or("info"))?;
    let use_sim_time = values
        .iter()
        .rev()
        .find(|(n, _)| n == "use_sim_time")
        .is_some_and(|(_, v)| *v == ParameterValue::Boolean(true));

    let topics = Topics::resolve(&ros, &node_name, &namespace)?;
    let given = values.len();
    Ok(Startup {
        given,
        ros,
        node_name,
        namespace,
        current,
        min_level,
        use_sim_time,
        topics,
    })
}

/// Checks the node's ROS arguments as start-up would (names, remaps, parameter files
/// and values) without loading models or opening DDS; returns the resolved names.
/// The documentation check runs every `mmcgan node` command line through this.
pub fn check_args(ros_args: &[String]) -> Result<String, NodeError> {
    let s = startup(ros_args)?;
    let unmatched = Topics::unmatched_remaps(&s.ros, &s.node_name, &s.namespace)?;
    if !unmatched.is_empty() {
        return Err(NodeError::UnmatchedRemaps(unmatched.join(", ")));
    }
    let text = |name: &str| match s.current.get(name) {
        Some(ParameterValue::String(v)) => v.clone(),
        _ => String::new(),
    };
    Ok(format!(
        "node {} in {}; {} parameter values given; instruction {}, answer {}; models_dir {}, areas_file {}",
        s.node_name,
        s.namespace,
        s.given,
        s.topics.name(Input::Instruction),
        s.topics.answer,
        text("models_dir"),
        text("areas_file"),
    ))
}

/// Runs the node with the ROS arguments that followed `--ros-args`, until Ctrl-C or
/// SIGTERM.
pub fn run(ros_args: &[String]) -> Result<(), NodeError> {
    let s = startup(ros_args)?;
    let (core, models_dir, areas_path) = load_core(&s.current)?;
    // The loop takes the start-up's parameters by value; the names go their own way.
    let names = s.topics.clone();
    let inbox: Arc<NodeInbox> = Arc::new(Inbox::new(InboxLimits::default()));
    let sim_clock = Arc::new(AtomicU64::new(0f64.to_bits()));
    let node = make_node(&s, &inbox)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(NodeError::Runtime)?;
    let _guard = rt.enter();
    let wired = wire(node, &names, &core, &rt, &inbox, &sim_clock)?;
    let logger = Logger {
        handle: wired.node.logging_handle(),
        name: if s.namespace == "/" {
            s.node_name.clone()
        } else {
            format!(
                "{}.{}",
                s.namespace.trim_start_matches('/').replace('/', "."),
                s.node_name
            )
        },
        min: s.min_level,
        stdout: !s.ros.disable_stdout,
        rosout: !s.ros.disable_rosout,
    };
    let model_line = model_line(&core);
    announce(
        &logger,
        &s,
        &names,
        &core,
        &wired,
        &models_dir,
        &areas_path,
        &model_line,
    )?;
    stop_on_signals(&rt, &inbox);
    serve(
        core,
        s,
        &names,
        &wired,
        &inbox,
        &sim_clock,
        &logger,
        &model_line,
    );
    shut_down(wired, rt);
    Ok(())
}

/// The models and the core on the areas file, as the parameters name them.
fn load_core(
    current: &std::collections::HashMap<String, ParameterValue>,
) -> Result<(Core, PathBuf, PathBuf), NodeError> {
    let text = |name: &str| match current.get(name) {
        Some(ParameterValue::String(s)) => s.clone(),
        _ => unreachable!("{name} is a declared string"),
    };
    let models_dir = PathBuf::from(text("models_dir"));
    let areas_path = PathBuf::from(text("areas_file"));
    let predictor = Predictor::load(&models_dir).map_err(|error| NodeError::Models {
        dir: models_dir.clone(),
        error: Box::new(error),
    })?;
    let mut settings = Settings::default();
    for (n, v) in current {
        apply_setting(&mut settings, n, v);
    }
    let core =
        crate::config::core_from_files(predictor, &areas_path, settings).map_err(|e| match e {
            LoadError::Areas(e) => NodeError::Areas(e),
            LoadError::Start(e) => e.into(),
        })?;
    Ok((core, models_dir, areas_path))
}

/// Where the loop sends the answer to a `rank_areas` request.
type Replies = tokio::sync::mpsc::UnboundedSender<(RmwRequestId, RankAreasResponse)>;

/// The node on DDS: its subscriptions and service running on the runtime, and what
/// the loop publishes on.
struct Wired {
    node: Node,
    answers: Publisher<TargetAreaLikelihoodArray>,
    markers: Option<Publisher<MarkerArray>>,
    diagnostics: Publisher<DiagnosticArray>,
    /// The loop's answers to service requests, to the task that owns the server.
    replies: Replies,
    rank_task: tokio::task::JoinHandle<()>,
}

/// The DDS participant and the node with its declared parameters, their checks and
/// their set action (into `inbox`'s command lane).
fn make_node(s: &Startup, inbox: &Arc<NodeInbox>) -> Result<Node, NodeError> {
    let ctx = dds::context()?;
    let mut options = NodeOptions::new()
        .enable_rosout(!s.ros.disable_rosout)
        .start_parameter_services(true);
    for (name, _, _) in declared() {
        options = options.declare_parameter(name, s.current[name].clone());
    }
    options = options.parameter_validator(Box::new(|name, v| check_param(name, v).map(|_| ())));
    let pin = inbox.clone();
    options = options.parameter_set_action(Box::new(move |name, v| {
        // Called from a service handler, not async: a full lane refuses the set (the
        // caller sees why) rather than block the executor.
        pin.try_push_command(Command::Param(name.to_string(), v.clone()))
            .map_err(|_| "the node's command queue is full; try again".to_string())
    }));
    let node = ctx
        .new_node(
            NodeName::new(&s.namespace, &s.node_name)
                .map_err(|e| NodeError::dds("node name", e))?,
            options,
        )
        .map_err(|e| NodeError::dds("cannot create the node", e))?;
    if s.use_sim_time {
        node.set_parameter("use_sim_time", ParameterValue::Boolean(true))
            .map_err(|why| NodeError::Parameter {
                name: "use_sim_time".into(),
                why: why.to_string(),
            })?;
    }
    Ok(node)
}

/// Subscribes every input of `node` to its lane of `inbox` (the clock to `sim_clock`),
/// serves `rank_areas`, creates the publishers and starts the spinner, all on `rt`
/// (entered by the caller).
fn wire(
    mut node: Node,
    names: &Topics,
    core: &Core,
    rt: &tokio::runtime::Runtime,
    inbox: &Arc<NodeInbox>,
    sim_clock: &Arc<AtomicU64>,
) -> Result<Wired, NodeError> {
    subscribe_inputs(&mut node, names, rt, inbox, sim_clock)?;
    let (replies, rank_task) = serve_rank_areas(&mut node, &names.rank_areas, rt, inbox)?;
    let (t_answer, t_diag, t_markers) = (&names.answer, &names.diagnostics, &names.markers);
    let answer_topic = topic(&mut node, t_answer, dds::answer_type(), &dds::COMMANDS)?;
    let answers: Publisher<TargetAreaLikelihoodArray> = node
        .create_publisher(&answer_topic, None)
        .map_err(|e| NodeError::dds(format!("publishing {t_answer}"), e))?;
    let markers: Option<Publisher<MarkerArray>> =
        if core.areas.iter().any(|a| a.spec.pose.is_some()) {
            let t = topic(&mut node, t_markers, dds::markers_type(), &dds::DIAGNOSTICS)?;
            Some(
                node.create_publisher(&t, None)
                    .map_err(|e| NodeError::dds(format!("publishing {t_markers}"), e))?,
            )
        } else {
            None
        };
    let diag_topic = topic(
        &mut node,
        t_diag,
        dds::diagnostics_type(),
        &dds::DIAGNOSTICS,
    )?;
    let diagnostics: Publisher<DiagnosticArray> = node
        .create_publisher(&diag_topic, None)
        .map_err(|e| NodeError::dds(format!("publishing {t_diag}"), e))?;
    rt.spawn(
        node.spinner()
            .map_err(|e| NodeError::dds("spinner", e))?
            .spin(),
    );
    Ok(Wired {
        node,
        answers,
        markers,
        diagnostics,
        replies,
        rank_task,
    })
}

/// A topic of the node by its resolved name.
fn topic(
    node: &mut Node,
    name: &str,
    ty: ros2_client::MessageTypeName,
    qos: &ros2_client::QosProfile,
) -> Result<rustdds::Topic, NodeError> {
    let n = Name::parse(name).map_err(|e| NodeError::dds(format!("topic {name}"), e))?;
    node.create_topic(&n, ty, qos)
        .map_err(|e| NodeError::dds(format!("topic {name}"), e))
}

/// Subscribes every input topic to its lane of `inbox` (the clock to `sim_clock`),
/// each on a task of `rt`.
fn subscribe_inputs(
    node: &mut Node,
    names: &Topics,
    rt: &tokio::runtime::Runtime,
    inbox: &Arc<NodeInbox>,
    sim_clock: &Arc<AtomicU64>,
) -> Result<(), NodeError> {
    let [
        t_depth,
        t_joints,
        t_height,
        t_instruction,
        t_context,
        t_capture,
    ] = names.input_names();
    let t_clock = &names.clock;
    // Each subscription feeds its lane of the inbox: `$push` is an async block over
    // the inbox `$q` and the decoded sample or error `$r`.
    macro_rules! subscribe {
        ($ty:ty, $name:expr, $mt:expr, $qos:expr, |$q:ident, $r:ident| $push:expr) => {{
            let t = topic(node, $name, $mt, &$qos)?;
            let sub = node
                .create_subscription::<$ty>(&t, Some($qos))
                .map_err(|e| NodeError::dds(format!("subscribing to {}", $name), e))?;
            let $q = inbox.clone();
            rt.spawn(async move {
                let mut s = std::pin::pin!(sub.async_stream());
                while let Some(r) = s.next().await {
                    let $r = r.map(|(m, _)| m);
                    $push;
                }
            });
        }};
    }
    let undecodable = |q: &NodeInbox, topic: &str, e: &dyn std::fmt::Debug| {
        q.note_undecodable(topic, clip(&format!("{e:?}"), ECHO_BYTES))
    };
    let sensor = move |q: &NodeInbox, topic: &str, r: Result<Event, String>| match r {
        Ok(s) => q.push_sensor(s),
        Err(e) => undecodable(q, topic, &e),
    };
    let text =
        |r: Result<String, ros2_client::ReadError>| r.map_err(|e| DecodeError(format!("{e:?}")));
    {
        let n = t_depth.to_string();
        subscribe!(
            Image,
            t_depth,
            dds::image_type(),
            dds::SENSOR,
            |q, r| match r {
                Ok(m) => q.push_frame(Box::new(m)),
                Err(e) => undecodable(&q, &n, &e),
            }
        );
        let n = t_joints.to_string();
        subscribe!(
            JointState,
            t_joints,
            dds::joint_state_type(),
            dds::SENSOR,
            |q, r| sensor(
                &q,
                &n,
                r.map(|m| Event::joints(&m)).map_err(|e| format!("{e:?}"))
            )
        );
        let n = t_height.to_string();
        subscribe!(
            Float64,
            t_height,
            dds::float64_type(),
            dds::SENSOR,
            |q, r| sensor(
                &q,
                &n,
                r.map(|m| Event::CameraHeight(m.data))
                    .map_err(|e| format!("{e:?}"))
            )
        );
        subscribe!(
            String,
            t_context,
            dds::string_type(),
            dds::COMMANDS,
            |q, r| {
                let _ = push_command(&q, Command::Core(Event::context(text(r)))).await;
            }
        );
        subscribe!(
            String,
            t_capture,
            dds::string_type(),
            dds::COMMANDS,
            |q, r| {
                let _ = push_command(&q, Command::Core(Event::capture(text(r)))).await;
            }
        );
        subscribe!(
            String,
            t_instruction,
            dds::string_type(),
            dds::COMMANDS,
            |q, r| {
                let c = Event::instruction(text(r), Instant::now());
                // Refused only once the node is stopping: a topic has no way to
                // answer after that (the answer publisher goes with the node).
                let _ = push_command(&q, Command::Core(c)).await;
            }
        );
        // Always: use_sim_time may be set at run time (ros2-client keeps it; the
        // loop reads it), and then the time must already be known. Only the newest
        // time matters, so it is a slot, not a queue entry.
        let n = t_clock.clone();
        let clock = sim_clock.clone();
        subscribe!(
            Clock,
            t_clock,
            dds::clock_type(),
            dds::CLOCK,
            |q, r| match r {
                Ok(m) => clock.store(secs_of(&m.clock).to_bits(), Ordering::Relaxed),
                Err(e) => undecodable(&q, &n, &e),
            }
        );
    }
    Ok(())
}

/// The planner's `rank_areas` service on a task of `rt`: requests go into `inbox`'s
/// command lane; the loop sends each answer back through the returned channel.
fn serve_rank_areas(
    node: &mut Node,
    t_rank: &str,
    rt: &tokio::runtime::Runtime,
    inbox: &Arc<NodeInbox>,
) -> Result<(Replies, tokio::task::JoinHandle<()>), NodeError> {
    // The planner's service: requests go through the command lane like instructions
    // (in order, never dropped); the loop hands each answer back through `replies`
    // to this task, which owns the server.
    let (replies, mut reply_rx) =
        tokio::sync::mpsc::unbounded_channel::<(RmwRequestId, RankAreasResponse)>();
    let t_rank = t_rank.to_string();
    let rank_task = {
        let name =
            Name::parse(&t_rank).map_err(|e| NodeError::dds(format!("service {t_rank}"), e))?;
        let server = node
            .create_server::<RankAreasRequest, RankAreasResponse>(
                ServiceMapping::Enhanced,
                &name,
                &ServiceTypeName::new("mmcgan_msgs", "RankAreas"),
                dds::COMMANDS,
                dds::COMMANDS,
            )
            .map_err(|e| NodeError::dds(format!("serving {t_rank}"), e))?;
        let q = inbox.clone();
        let n = t_rank.clone();
        // One task owns the server. A request that finds the command lane full is
        // held and retried on a timer, so replies keep going out meanwhile; one that
        // finds it closed (the node is stopping) is answered here, unscored.
        rt.spawn(async move {
            let mut pending: Option<(RmwRequestId, Event)> = None;
            let mut waited = false;
            loop {
                tokio::select! {
                    r = server.async_receive_request(), if pending.is_none() => match r {
                        Ok((id, req)) => {
                            let e = Event::request(req.instruction, req.context, Instant::now());
                            pending = Some((id, e));
                        }
                        // No request id, so no reply is possible: counted.
                        Err(e) => q.note_undecodable(&n, clip(&format!("{e:?}"), ECHO_BYTES)),
                    },
                    _ = tokio::time::sleep(Duration::from_millis(1)), if pending.is_some() => {}
                    reply = reply_rx.recv() => match reply {
                        // A client that has gone is not an error of the node's.
                        Some((id, resp)) => {
                            let _ = server.send_response(id, resp);
                        }
                        None => break,
                    },
                }
                if let Some((id, e)) = pending.take() {
                    match q.try_push_command(Command::Rank(id, e)) {
                        Ok(()) => waited = false,
                        Err(Command::Rank(id, e)) if q.commands_closed() => {
                            let answer = event::answer_after_stop(e, wall_now());
                            let _ = server.send_response(id, RankAreasResponse { answer });
                        }
                        Err(Command::Rank(id, e)) => {
                            if !waited {
                                q.note_command_wait();
                                waited = true;
                            }
                            pending = Some((id, e));
                        }
                        Err(_) => unreachable!("the lane hands back what it was given"),
                    }
                }
            }
        })
    };
    Ok((replies, rank_task))
}

/// What the models are, in one line (the start-up log and the diagnostics).
fn model_line(core: &Core) -> String {
    let m = &core.predictor.manifest;
    let game = match m.discriminator.adversarial {
        Some(a) => match a.source_acc {
            Some(acc) => format!(
                " (trained against G: J_S weight {}, lambda {}, {:.0} % fake rows, {:.1} % of real and fake told apart)",
                a.source_weight,
                a.lambda,
                100.0 * a.fake_share,
                100.0 * acc
            ),
            None => format!(" (trained against G: lambda {})", a.lambda),
        },
        None => String::new(),
    };
    format!(
        "PV-DM {} words, extractor, discriminator {}{game} {} structure ({}); data set seed {}; calibration {}",
        core.predictor.pvdm.vocab.len(),
        m.discriminator.method.title(),
        m.discriminator.inputs.name(),
        m.discriminator.structure,
        m.dataset.seed,
        m.calibration.map_or_else(
            || "none (D's softmax as trained)".to_string(),
            |c| c.describe()
        )
    )
}

/// The start-up lines: who the node is, what it loaded, what it listens to and
/// publishes, and the remaps that name none of its topics.
#[allow(clippy::too_many_arguments)]
fn announce(
    logger: &Logger,
    s: &Startup,
    names: &Topics,
    core: &Core,
    wired: &Wired,
    models_dir: &std::path::Path,
    areas_path: &std::path::Path,
    model_line: &str,
) -> Result<(), NodeError> {
    let [
        t_depth,
        t_joints,
        t_height,
        t_instruction,
        t_context,
        t_capture,
    ] = names.input_names();
    let (t_answer, t_diag, t_markers, t_rank) = (
        &names.answer,
        &names.diagnostics,
        &names.markers,
        &names.rank_areas,
    );
    let start = if s.use_sim_time { 0.0 } else { wall_now() };
    let live = core
        .areas
        .iter()
        .filter(|a| a.spec.capture.is_some())
        .count();
    let pre = core
        .areas
        .iter()
        .filter(|a| a.observation.is_some())
        .count();
    for line in [
        format!(
            "node {} on DDS domain {}{}",
            crate::ros::args::fully_qualified(&s.node_name, &s.namespace),
            dds::domain_id().unwrap_or(0),
            if s.use_sim_time {
                ", use_sim_time: following /clock"
            } else {
                ""
            }
        ),
        format!("models from {}: {model_line}", models_dir.display()),
        format!(
            "{} candidate area(s) from {}: {pre} with a pre-collected observation, {live} with live capture",
            core.areas.len(),
            areas_path.display()
        ),
        format!(
            "listening: depth {t_depth} (16UC1 mm or 32FC1 m), joints {t_joints}, camera height {t_height} (std_msgs/Float64, m)"
        ),
        format!(
            "listening: instructions {t_instruction}, context {t_context} (default {:?} until one arrives), capture requests {t_capture}",
            core.settings.default_context
        ),
        format!(
            "publishing: {t_answer} (mmcgan_msgs/TargetAreaLikelihoodArray), {t_diag}{}",
            if wired.markers.is_some() {
                format!(", {t_markers} (visualization_msgs/MarkerArray)")
            } else {
                String::new()
            }
        ),
        format!(
            "serving: {t_rank} (mmcgan_msgs/srv/RankAreas: instruction and optional context in, the answer out)"
        ),
    ] {
        logger.log(Level::Info, start, &line);
    }
    for r in Topics::unmatched_remaps(&s.ros, &s.node_name, &s.namespace)? {
        logger.log(
            Level::Warn,
            start,
            &format!("remapping {r} names none of this node's topics or services; ignored"),
        );
    }
    Ok(())
}

/// Ctrl-C and SIGTERM end the loop after the inputs already queued are answered.
fn stop_on_signals(rt: &tokio::runtime::Runtime, inbox: &Arc<NodeInbox>) {
    let sin = inbox.clone();
    rt.spawn(async move {
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = async { match term.as_mut() { Some(t) => { t.recv().await; } None => std::future::pending::<()>().await } } => {}
        }
        sin.shut_down();
    });
}

/// The loop that owns the core: each batch from the inbox handed over in order
/// (undecodable counts, sensors, the newest frame, then commands), answers published,
/// logs and diagnostics out, until a shutdown has drained the commands.
#[allow(clippy::too_many_arguments)]
fn serve(
    mut core: Core,
    s: Startup,
    names: &Topics,
    wired: &Wired,
    inbox: &NodeInbox,
    sim_clock: &AtomicU64,
    logger: &Logger,
    model_line: &str,
) {
    let Startup {
        mut current,
        mut use_sim_time,
        ..
    } = s;
    let Wired {
        node,
        answers,
        markers,
        diagnostics,
        replies,
        ..
    } = wired;
    let (t_answer, t_diag, t_markers) = (&names.answer, &names.diagnostics, &names.markers);
    let diag_period = match current.get("diagnostics_period_s") {
        Some(ParameterValue::Double(d)) => *d,
        _ => unreachable!("diagnostics_period_s is a declared double"),
    };
    let now = |sim: bool, sim_now: f64| if sim { sim_now } else { wall_now() };
    let mut period = Duration::from_secs_f64(diag_period);
    let mut next_diag = Instant::now() + period;
    let mut drain_deadline: Option<Instant> = None;
    let mut left = 0usize;
    loop {
        let batch = inbox.take(next_diag.saturating_duration_since(Instant::now()));
        let sim_now = f64::from_bits(sim_clock.load(Ordering::Relaxed));
        // ros2-client answers `ros2 param set use_sim_time` itself (no set action
        // reaches us): read it here so that a set applies at once.
        let sim = matches!(
            node.get_parameter("use_sim_time"),
            Some(ParameterValue::Boolean(true))
        );
        if sim != use_sim_time {
            use_sim_time = sim;
            logger.log(
                Level::Info,
                now(sim, sim_now),
                &format!(
                    "parameter use_sim_time = {sim}: the node's clock is now {}",
                    if sim { "/clock" } else { "the system clock" }
                ),
            );
        }
        // On shutdown, what is queued is still handled, in order, for at most
        // SHUTDOWN_DRAIN (peers may keep publishing); then the command lane is closed
        // and what it still holds (at most its capacity) is answered unscored, so each
        // instruction received still gets its one answer. Sensors and frames do not
        // hold the stop back.
        let stopping = batch.shutdown;
        if stopping && drain_deadline.is_none() {
            drain_deadline = Some(Instant::now() + SHUTDOWN_DRAIN);
        }
        let late = drain_deadline.is_some_and(|d| Instant::now() >= d);
        if late {
            inbox.close_commands();
        }
        let no_commands = batch.commands.is_empty();
        for u in batch.undecodable {
            let t = now(use_sim_time, sim_now);
            let e = Event::Undecodable {
                topic: u.topic,
                count: u.count,
                error: u.last_error,
            };
            event::apply(&mut core, e, t, late);
        }
        for s in batch.sensors {
            event::apply(&mut core, s, now(use_sim_time, sim_now), late);
        }
        if let Some(img) = batch.frame {
            event::apply(
                &mut core,
                Event::Frame(img),
                now(use_sim_time, sim_now),
                late,
            );
        }
        for c in batch.commands {
            let t = now(use_sim_time, sim_now);
            if late {
                left += 1;
            }
            let ans = match c {
                Command::Core(e) => event::apply(&mut core, e, t, late),
                Command::Rank(id, e) => {
                    let ans = event::apply(&mut core, e, t, late);
                    if let Some(a) = &ans {
                        let _ = replies.send((id, RankAreasResponse { answer: a.clone() }));
                    }
                    ans
                }
                // ros2-client calls the set action for the declared values too; only
                // changes are news.
                Command::Param(name, v)
                    if check_param(&name, &v).ok().as_ref() == current.get(&name) =>
                {
                    None
                }
                Command::Param(name, v) => {
                    // As the validator saw it (an integer for a double becomes one).
                    let v = check_param(&name, &v).unwrap_or(v);
                    current.insert(name.clone(), v.clone());
                    if name == "models_dir" || name == "areas_file" {
                        logger.log(
                            Level::Warn,
                            t,
                            &format!("{name} changed; it takes effect when the node restarts"),
                        );
                    } else if name == "diagnostics_period_s" {
                        if let ParameterValue::Double(d) = v {
                            period = Duration::from_secs_f64(d);
                            next_diag = Instant::now() + period;
                        }
                        logger.log(Level::Info, t, &format!("parameter {name} = {v:?}"));
                    } else {
                        apply_setting(&mut core.settings, &name, &v);
                        let shown = clip(&format!("{v:?}"), ECHO_BYTES);
                        logger.log(Level::Info, t, &format!("parameter {name} = {shown}"));
                    }
                    None
                }
            };
            if let Some(ans) = ans {
                if let (Some(p), Some(m)) =
                    (markers, crate::node::markers::markers(&ans, &core.areas))
                    && let Err(e) = p.publish(m)
                {
                    logger.log(
                        Level::Warn,
                        t,
                        &format!("publishing {t_markers} failed: {e:?}"),
                    );
                }
                if let Err(e) = answers.publish(ans) {
                    logger.log(
                        Level::Error,
                        t,
                        &format!("publishing the answer on {t_answer} failed: {e:?}"),
                    );
                }
            }
        }
        let t = now(use_sim_time, sim_now);
        for (level, msg) in core.drain_logs() {
            logger.log(level, t, &msg);
        }
        if Instant::now() >= next_diag {
            core.set_input_drops(inbox.dropped());
            let d = core.diagnostics(&logger.name, t, model_line);
            if let Err(e) = diagnostics.publish(d) {
                logger.log(
                    Level::Warn,
                    t,
                    &format!("publishing {t_diag} failed: {e:?}"),
                );
            }
            next_diag = Instant::now() + period;
        }
        // Stop once the command lane is empty (closed after the deadline, so this
        // comes).
        if stopping && no_commands {
            if left > 0 {
                logger.log(
                    Level::Warn,
                    t,
                    &format!(
                        "shutdown: {left} instruction(s) and other commands arrived after {} s of draining; the instructions were answered unscored",
                        SHUTDOWN_DRAIN.as_secs_f64()
                    ),
                );
            }
            logger.log(
                Level::Info,
                t,
                &format!(
                    "shutting down after {} instruction(s)",
                    core.instructions_answered()
                ),
            );
            break;
        }
    }
}

/// Lets the service task send the replies still queued, stops the spinner, and gives
/// the last answers time to leave before the participant goes.
fn shut_down(wired: Wired, rt: tokio::runtime::Runtime) {
    let Wired {
        node,
        answers,
        diagnostics,
        replies,
        rank_task,
        ..
    } = wired;
    drop(replies);
    let _ = rt.block_on(async { tokio::time::timeout(Duration::from_secs(2), rank_task).await });
    node.stop_spinner();
    std::thread::sleep(Duration::from_millis(200));
    drop(answers);
    drop(diagnostics);
    drop(node);
    rt.shutdown_timeout(Duration::from_millis(500));
}
