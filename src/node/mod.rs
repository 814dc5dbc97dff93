//! The target-area node's logic, independent of DDS: configuration, the core that
//! turns inputs into ranked answers, the bounded input queues, and the support-plane
//! estimate.

pub mod config;
pub mod core;
pub mod event;
pub mod inbox;
pub mod markers;
pub mod plane;
