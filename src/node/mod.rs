//! The target-area node's logic, independent of DDS, files, clocks and threads: the
//! areas file's checks, the core that turns inputs into ranked answers, its input
//! events, the markers, and the support-plane estimate. The ROS adapter (`crate::ros`)
//! and replay feed it; `crate::config` reads what it is configured with.

pub mod config;
pub mod core;
pub mod event;
pub mod markers;
pub mod plane;
