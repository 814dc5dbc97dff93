//! The `offered_qos_profiles` of a bag's topics: written as rosbag2 version 9 does
//! (names, not numbers), on one line in YAML flow style so that the same text can
//! stand in `metadata.yaml` and in the MCAP channel (they must agree, see
//! ../shared/FIELD-NOTES.md); read in both the version 9 form and the numeric form of
//! Humble's bags. Also the QoS profiles of the node's topics, which node, bag tools
//! and generated bags share.

use ros2_client::QosProfile;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use yaml_rust2::{Yaml, YamlLoader};

// The QoS profiles of the node's topics: what its subscriptions ask and its
// publishers offer (`ros::dds` uses them), and what a bag of its topics records as
// offered.

/// Sensor data (rclcpp's `SensorDataQoS`): best effort, volatile, keep last 5. A best
/// effort reader also matches reliable writers.
pub const SENSOR: QosProfile = QosProfile {
    history: History::KeepLast { depth: 5 },
    ..QosProfile::subscription_default()
};

/// Commands and answers: reliable, volatile, keep last 100, so a burst of
/// instructions is not dropped. Reliable needs a rule for a full send window
/// (../shared/FIELD-NOTES.md).
pub const COMMANDS: QosProfile = QosProfile {
    reliability: Reliability::Reliable {
        when_full: WhenFull::Wait(std::time::Duration::from_millis(100)),
    },
    durability: Durability::Volatile,
    history: History::KeepLast { depth: 100 },
    ..QosProfile::subscription_default()
};

/// `/diagnostics` (as diagnostic_updater publishes): reliable, keep last 10.
pub const DIAGNOSTICS: QosProfile = QosProfile {
    history: History::KeepLast { depth: 10 },
    ..COMMANDS
};

/// `/clock` as `ros2 bag play --clock` publishes it: best effort, keep last 1.
pub const CLOCK: QosProfile = QosProfile::subscription_default();

/// rmw's "infinite" duration as rosbag2 writes it.
const INFINITE: &str = "{sec: 9223372036, nsec: 854775807}";

/// One profile as a one-element YAML flow list.
pub fn offered_yaml(q: &QosProfile) -> String {
    let (history, depth) = match q.history {
        History::KeepLast { depth } => ("keep_last", depth),
        History::KeepAll => ("keep_all", 0),
    };
    let reliability = match q.reliability {
        Reliability::BestEffort => "best_effort",
        Reliability::Reliable { .. } => "reliable",
    };
    let durability = match q.durability {
        Durability::Volatile => "volatile",
        Durability::TransientLocal => "transient_local",
    };
    format!(
        "[{{history: {history}, depth: {depth}, reliability: {reliability}, durability: {durability}, \
         deadline: {INFINITE}, lifespan: {INFINITE}, liveliness: automatic, \
         liveliness_lease_duration: {INFINITE}, avoid_ros_namespace_conventions: false}}]"
    )
}

/// A topic's `offered_qos_profiles` that is not YAML.
#[derive(Debug, Clone, thiserror::Error)]
#[error("offered_qos_profiles: {0}")]
pub struct QosError(yaml_rust2::ScanError);

/// The first offered profile of a topic, or None when none was recorded (as
/// `ros2 bag play`, the caller then uses its default).
pub fn parse_offered(text: &str) -> Result<Option<QosProfile>, QosError> {
    let text = text.trim();
    if text.is_empty() || text == "[]" || text == "''" || text == "\"\"" {
        return Ok(None);
    }
    let docs = YamlLoader::load_from_str(text).map_err(QosError)?;
    let Some(first) = docs
        .first()
        .and_then(|d| d.as_vec())
        .and_then(|v| v.first())
    else {
        return Ok(None);
    };
    // Names (version 9) or the rmw enum numbers (Humble and older).
    let field = |k: &str| -> Option<String> {
        match &first[k] {
            Yaml::String(s) => Some(s.to_lowercase()),
            Yaml::Integer(i) => Some(i.to_string()),
            _ => None,
        }
    };
    let depth = first["depth"].as_i64().unwrap_or(10).max(0) as usize;
    let history = match field("history").as_deref() {
        Some("keep_all" | "2") => History::KeepAll,
        // System default is keep last.
        _ => History::KeepLast {
            depth: depth.max(1),
        },
    };
    let reliability = match field("reliability").as_deref() {
        Some("best_effort" | "2") => Reliability::BestEffort,
        _ => Reliability::Reliable {
            when_full: WhenFull::Wait(std::time::Duration::from_millis(100)),
        },
    };
    let durability = match field("durability").as_deref() {
        Some("transient_local" | "1") => Durability::TransientLocal,
        _ => Durability::Volatile,
    };
    Ok(Some(QosProfile {
        reliability,
        durability,
        history,
        ..QosProfile::subscription_default()
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_humble_numbers() {
        for q in [SENSOR, COMMANDS] {
            let back = parse_offered(&offered_yaml(&q)).unwrap().unwrap();
            assert_eq!(back.history, q.history);
            assert_eq!(back.durability, q.durability);
            assert_eq!(
                matches!(back.reliability, Reliability::BestEffort),
                matches!(q.reliability, Reliability::BestEffort)
            );
        }
        // What Humble writes: a YAML string of numbers.
        let humble = "- history: 1\n  depth: 1\n  reliability: 2\n  durability: 1\n";
        let q = parse_offered(humble).unwrap().unwrap();
        assert_eq!(q.history, History::KeepLast { depth: 1 });
        assert_eq!(q.reliability, Reliability::BestEffort);
        assert_eq!(q.durability, Durability::TransientLocal);
        assert!(parse_offered("[]").unwrap().is_none());
        assert!(parse_offered("").unwrap().is_none());
        assert!(parse_offered("[{history: [").is_err());
    }
}
