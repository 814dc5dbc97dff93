//! The target-area node's logic, independent of DDS: configuration, the core that
//! turns inputs into ranked answers, and the support-plane estimate.

pub mod config;
pub mod core;
pub mod markers;
pub mod plane;
