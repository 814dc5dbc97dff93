//! One module per verb; each exposes `run(args)`.

pub mod bag;
pub mod bag_dds;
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
