//! The node's logic without DDS: the core, replay over bags (and the golden bags),
//! the answer following the named furniture, and the support-plane estimate; the live
//! bag play into the node runs in a private network namespace.

#[path = "../common/mod.rs"]
mod common;

mod bags;
mod furniture_following;
mod node_core;
mod plane_estimate;
mod replay;
