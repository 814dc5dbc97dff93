//! The wire types, shared by the ROS 2 adapter and the bag tools: the node's messages
//! and the standard ones it reads, as serde structs in their `.msg` field order, and
//! CDR as ROS 2 stores it. Serde only: what makes them DDS messages is `ros`'s.

pub mod cdr;
pub mod msgs;

/// The HSR's Xtion depth topic: the node's default depth input, and the topic replayed
/// and generated bags carry the depth frames on.
pub const DEPTH_TOPIC: &str = "/head_rgbd_sensor/depth_registered/image_rect_raw";
