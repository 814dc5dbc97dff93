//! ROS 2 without a ROS install: argument parsing as rclcpp does it, the DDS wiring
//! (QoS, the message types' names, the participant), the node's topics by role and
//! their decoding ([`topics`]), its bounded input queues ([`inbox`]), the node's ROS
//! adapter ([`node`]), the planner's client of its service ([`client`]), and bags
//! over DDS ([`bag_dds`]). The messages themselves are in [`crate::interfaces`]; the
//! node's logic is DDS-free, in [`crate::node`].

pub mod args;
pub mod bag_dds;
pub mod client;
pub mod dds;
pub mod inbox;
pub mod node;
pub mod topics;
