//! One module per verb; each exposes `run(args)`.

pub mod bag;
#[cfg(feature = "train")]
pub mod calibrate;
#[cfg(feature = "train")]
pub mod dataset;
#[cfg(feature = "train")]
pub mod eval;
#[cfg(feature = "train")]
pub mod front;
#[cfg(feature = "train")]
pub mod geometric;
pub mod instruct;
pub mod predict;
#[cfg(feature = "train")]
pub mod probe;
#[cfg(feature = "train")]
pub mod pvdm;
pub mod replay;
#[cfg(feature = "train")]
pub mod score;
#[cfg(feature = "train")]
pub mod train;

use crate::cli::{Cli, Command};

/// Only the ROS-facing verbs (node, instruct, replay) read `--ros-args`; elsewhere
/// they would be ignored without a word, so they are refused.
fn no_ros_args(verb: &str, ros_args: &[String]) -> anyhow::Result<()> {
    anyhow::ensure!(
        ros_args.is_empty(),
        "{verb} takes no --ros-args (only node, instruct and replay do)"
    );
    Ok(())
}

pub fn run(cli: Cli, ros_args: &[String]) -> anyhow::Result<()> {
    if !matches!(
        cli.command,
        Command::Node(_) | Command::Instruct(_) | Command::Replay(_)
    ) {
        let verb = format!("{:?}", cli.command);
        no_ros_args(verb.split(['(', ' ', '{']).next().unwrap_or(""), ros_args)?;
    }
    match cli.command {
        #[cfg(feature = "train")]
        Command::Dataset(cmd) => dataset::run(cmd),
        #[cfg(feature = "train")]
        Command::Pvdm(cmd) => pvdm::run(cmd),
        #[cfg(feature = "train")]
        Command::Train(a) => train::run(a),
        #[cfg(feature = "train")]
        Command::Eval(a) => eval::run(a),
        Command::Predict(a) => predict::run(a),
        #[cfg(feature = "train")]
        Command::Probe(a) => probe::run(a),
        #[cfg(feature = "train")]
        Command::Geometric(a) => geometric::run(a),
        #[cfg(feature = "train")]
        Command::Calibrate(a) => calibrate::run(a),
        #[cfg(feature = "train")]
        Command::Score(a) => score::run(a),
        // The node's ROS adapter is in the library (src/ros/node.rs): NodeArgs has no
        // options of its own, everything comes after --ros-args.
        Command::Node(_) => Ok(mmcgan::ros::node::run(ros_args)?),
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
    use mmcgan::ros::topics::{DEFAULT_NODE_NAME, Topics};
    match &cli.command {
        Command::Node(_) => Ok(mmcgan::ros::node::check_args(ros_args)?),
        Command::Instruct(a) => {
            let p = mmcgan::ros::client::plan(ros_args, Some(&a.node), instruct::timeout(a)?)?;
            Ok(format!("{verb}: calls {} as {}", p.service, p.caller))
        }
        Command::Replay(a) => {
            mmcgan::bag::parse_remaps(&a.remap)?;
            let ros = RosArgs::parse(ros_args)?;
            let (node, ns) = ros.node_identity(DEFAULT_NODE_NAME, "/")?;
            Topics::resolve(&ros, &node, &ns)?;
            let unmatched = Topics::unmatched_remaps(&ros, &node, &ns)?;
            anyhow::ensure!(
                unmatched.is_empty(),
                "remapping {} names none of the node's topics",
                unmatched.join(", ")
            );
            Ok(format!("{verb}: node {node} in {ns}"))
        }
        _ => {
            no_ros_args(&verb, ros_args)?;
            Ok(verb)
        }
    }
}
