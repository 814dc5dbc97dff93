//! DDS helpers shared by `mmcgan node` and `mmcgan instruct`: the context on the
//! ROS_DOMAIN_ID, the QoS profiles of the node's topics (defined with the bag tools,
//! which record them), and the standard type names.

use ros2_client::{Context, ContextOptions, MessageTypeName};

pub use crate::interfaces::DEPTH_TOPIC;

/// Why the DDS participant could not be made.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    #[error("ROS_DOMAIN_ID {0:?} is not a domain id (0 to 232)")]
    DomainId(String),
    #[error("cannot create the DDS participant on domain {domain}: {error:?}")]
    Participant {
        domain: u16,
        error: ros2_client::CreateError,
    },
}

/// The DDS domain of `ROS_DOMAIN_ID` (0 when unset), as every ROS 2 tool uses.
pub fn domain_id() -> Result<u16, DdsError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(v) if v.trim().is_empty() => Ok(0),
        Ok(v) => v
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or(DdsError::DomainId(v)),
    }
}

/// The participant on [`domain_id`]'s domain.
pub fn context() -> Result<Context, DdsError> {
    // ros2-client warns once per process when ROS_DISTRO is unset; it only names the
    // type-hash flavour, and we speak Jazzy's.
    if std::env::var_os("ROS_DISTRO").is_none() {
        // SAFETY: called before any thread of ours exists (start of the command).
        unsafe { std::env::set_var("ROS_DISTRO", "jazzy") };
    }
    let d = domain_id()?;
    Context::with_options(ContextOptions::new().domain_id(d))
        .map_err(|error| DdsError::Participant { domain: d, error })
}

// The node's QoS profiles are the bag tools' too (what a bag of its topics records as
// offered), so they live with them; the adapter uses them from here as before.
pub use crate::bag::qos::{CLOCK, COMMANDS, DIAGNOSTICS, SENSOR};

pub fn image_type() -> MessageTypeName {
    MessageTypeName::new("sensor_msgs", "Image")
}
pub fn joint_state_type() -> MessageTypeName {
    MessageTypeName::new("sensor_msgs", "JointState")
}
pub fn string_type() -> MessageTypeName {
    MessageTypeName::new("std_msgs", "String")
}
pub fn float64_type() -> MessageTypeName {
    MessageTypeName::new("std_msgs", "Float64")
}
pub fn clock_type() -> MessageTypeName {
    MessageTypeName::new("rosgraph_msgs", "Clock")
}
pub fn diagnostics_type() -> MessageTypeName {
    MessageTypeName::new("diagnostic_msgs", "DiagnosticArray")
}
pub fn markers_type() -> MessageTypeName {
    MessageTypeName::new("visualization_msgs", "MarkerArray")
}
pub fn answer_type() -> MessageTypeName {
    MessageTypeName::new(
        crate::interfaces::msgs::PACKAGE,
        "TargetAreaLikelihoodArray",
    )
}

// The node's own messages are plain serde structs in `interfaces`; ros2-client
// publishes and reads them once they say they are messages.
impl ros2_client::Message for crate::interfaces::msgs::TargetAreaLikelihoodArray {}
impl ros2_client::Message for crate::interfaces::msgs::RankAreasRequest {}
impl ros2_client::Message for crate::interfaces::msgs::RankAreasResponse {}
