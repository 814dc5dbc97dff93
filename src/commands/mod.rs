//! One module per verb; each exposes `run(args)`.

pub mod bag;
pub mod calibrate;
pub mod dataset;
pub mod eval;
pub mod front;
pub mod geometric;
pub mod instruct;
pub mod predict;
pub mod probe;
pub mod pvdm;
pub mod replay;
pub mod train;

use crate::cli::{Cli, Command};

pub fn run(cli: Cli, ros_args: &[String]) -> anyhow::Result<()> {
    match cli.command {
        Command::Dataset(cmd) => dataset::run(cmd),
        Command::Pvdm(cmd) => pvdm::run(cmd),
        Command::Train(a) => train::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Predict(a) => predict::run(a),
        Command::Probe(a) => probe::run(a),
        Command::Geometric(a) => geometric::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        // The node's ROS adapter is in the library (src/ros/node.rs): NodeArgs has no
        // options of its own, everything comes after --ros-args.
        Command::Node(_) => mmcgan::ros::node::run(ros_args),
        Command::Instruct(a) => instruct::run(a, ros_args),
        Command::Bag(c) => bag::run(c),
        Command::Replay(a) => replay::run(a, ros_args),
    }
}

/// Parses a command line as `run` would and checks what can be checked without doing
/// the work: the verb and its flags (clap, before this), and for the ROS-facing verbs
/// the ROS arguments (names, remaps, parameter files and values). Used by the
/// documentation check (`tests/docs.rs`) through `MMCGAN_CHECK_ARGS=1`.
pub fn check(cli: &Cli, ros_args: &[String]) -> anyhow::Result<String> {
    use mmcgan::ros::args::RosArgs;
    let verb = format!("{:?}", cli.command);
    let verb = verb.split(['(', ' ', '{']).next().unwrap_or("").to_string();
    match &cli.command {
        Command::Node(_) => mmcgan::ros::node::check_args(ros_args),
        Command::Instruct(_) | Command::Replay(_) => {
            let ros = RosArgs::parse(ros_args)?;
            let (node, ns) = ros.node_identity(mmcgan::node::dispatch::DEFAULT_NODE_NAME, "/")?;
            Ok(format!("{verb}: node {node} in {ns}"))
        }
        _ if !ros_args.is_empty() => anyhow::bail!("{verb} takes no --ros-args"),
        _ => Ok(verb),
    }
}
