//! ROS 2 without a ROS install: argument parsing as rclcpp does it, the node's
//! message types, the DDS wiring (QoS, types), the node's ROS adapter ([`node`]),
//! the planner's client of its service ([`client`]), and bags over DDS
//! ([`bag_dds`]). The node's logic itself is DDS-free, in [`crate::node`].

pub mod args;
pub mod bag_dds;
pub mod client;
pub mod dds;
pub mod inbox;
pub mod node;
pub mod topics;
