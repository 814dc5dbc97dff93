//! RViz markers for an answer: a flat box on each area with a configured pose,
//! green for likely (p(A1)+p(A2) near 1) through red, grey when not scored, and a
//! label with the rank and score.

use ros2_interfaces_jazzy::geometry_msgs::msg::{Point, Pose, Quaternion, Vector3};

use super::core::Area;
use crate::interfaces::msgs::{
    ColorRGBA, Header, Marker, MarkerArray, TargetAreaLikelihoodArray as Answer,
};

pub const NAMESPACE: &str = "target_areas";

/// None when no area has a pose (the node then publishes no markers).
pub fn markers(ans: &Answer, areas: &[Area]) -> Option<MarkerArray> {
    if areas.iter().all(|a| a.spec.pose.is_none()) {
        return None;
    }
    let mut out = vec![Marker {
        header: ans.header.clone(),
        ns: NAMESPACE.into(),
        action: Marker::DELETEALL,
        ..Marker::default()
    }];
    for (i, a) in areas.iter().enumerate() {
        let Some(p) = &a.spec.pose else { continue };
        let scored = ans.areas.iter().find(|t| t.area_id == a.spec.id);
        let (color, label) = match scored {
            Some(t) => {
                let s = t.binarised_score.clamp(0.0, 1.0);
                (
                    ColorRGBA {
                        r: 1.0 - s,
                        g: s,
                        b: 0.1,
                        a: 0.8,
                    },
                    format!(
                        "#{} {} A1+A2 {:.2} (A{})",
                        t.rank, a.spec.id, t.binarised_score, t.predicted_class
                    ),
                )
            }
            None => (
                ColorRGBA {
                    r: 0.5,
                    g: 0.5,
                    b: 0.5,
                    a: 0.5,
                },
                format!("{}: not scored", a.spec.id),
            ),
        };
        let header = Header {
            stamp: ans.header.stamp.clone(),
            frame_id: p.frame.clone(),
        };
        let pose = |z: f64| Pose {
            position: Point { x: p.x, y: p.y, z },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        };
        out.push(Marker {
            header: header.clone(),
            ns: NAMESPACE.into(),
            id: 2 * i as i32,
            type_: Marker::CUBE,
            action: Marker::ADD,
            pose: pose(p.z),
            scale: Vector3 {
                x: 0.4,
                y: 0.4,
                z: 0.02,
            },
            color: color.clone(),
            ..Marker::default()
        });
        out.push(Marker {
            header,
            ns: NAMESPACE.into(),
            id: 2 * i as i32 + 1,
            type_: Marker::TEXT_VIEW_FACING,
            action: Marker::ADD,
            pose: pose(p.z + 0.15),
            scale: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.06,
            },
            color: ColorRGBA {
                r: 1.0,
                g: 1.0,
                b: 1.0,
                a: 1.0,
            },
            text: label,
            ..Marker::default()
        });
    }
    Some(MarkerArray { markers: out })
}
