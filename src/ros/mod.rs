//! ROS 2 without a ROS install: argument parsing as rclcpp does it, the node's
//! message types, the DDS wiring (QoS, types), and the node's ROS adapter
//! ([`node`]); the node's logic itself is DDS-free, in [`crate::node`].

pub mod args;
pub mod dds;
pub mod msgs;
pub mod node;
