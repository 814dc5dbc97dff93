//! ROS 2 plumbing without a ROS install: argument parsing as rclcpp does it, the
//! node's message types, and the pieces of the DDS wiring that tests can reach.

pub mod args;
pub mod dds;
pub mod msgs;
