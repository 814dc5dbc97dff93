//! The node's logic and its bags: the core, replay over bags (and the golden bags),
//! the answer following the named furniture, the support-plane estimate, and bags
//! played into a live node over DDS (in a private network namespace).

#[path = "../common/mod.rs"]
mod common;

mod bags;
mod furniture_following;
mod node_core;
mod plane_estimate;
mod replay;
