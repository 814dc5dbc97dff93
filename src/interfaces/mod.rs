//! The wire types, shared by the ROS 2 adapter and the bag tools: the node's messages
//! and the standard ones it reads, as serde structs in their `.msg` field order, and
//! CDR as ROS 2 stores it. Serde only: what makes them DDS messages is `ros`'s.

pub mod cdr;
pub mod msgs;
