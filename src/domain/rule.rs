//! The placement rule: the paper's four classes (its labeling strategy subsection)
//! made explicit over facts that the inputs show. The generator labels its samples with
//! it; the node's measured facts go through it as one of D's inputs.
//!
//! Each factor gives the best class it still allows; the label is the worst of them.
//!
//! | factor | A1 | A2 | A3 | A4 |
//! |---|---|---|---|---|
//! | free space: side of the largest free square / space needed | >= 1.6 | >= 1.25 | >= 1.0 | < 1.0 |
//! | ...unless less than a quarter of the area is in view: space unknown | | | always | |
//! | head room (shelves): clearance - object height | | | | < 0.05 m |
//! | reach: target height | 0.6-0.8 m | 0.3-0.6 or 0.8-1.25 m | below 0.3 or above 1.25 m | |
//! | reach: area centre beyond the front edge | <= 0.45 m | > 0.45 m | | |
//! | instruction names another kind | | | always (a table/desk mix-up may be forgiven) | |
//! | context: the object already lies on this kind | | | | source, not target |
//!
//! The space needed is the carried object's larger footprint side plus the gripper's
//! clearance on both sides. The depth image shows the free space (where it is in
//! view: hence the visibility row), the head room and the furniture kind; the metadata
//! gives the target height; the instruction names the object (and so its size) and any
//! furniture; the context says where the object is. So a perfect model is possible up
//! to the label noise.
//!
//! Why another named kind makes the area A3 and not A4: the paper's classes grade
//! "linguistic and/or visual information", and its A3 and A4 differ by space alone
//! ("limited space ... might lead to collisions" against "not enough space ...
//! obstacles preventing the robot from placing the object"); an area the
//! instruction did not name is unlikely in linguistic terms, not physically
//! impossible, so it is A3 unless its space makes it A4 (issue 38; the rule was
//! written down before the class totals it gives were measured). The paper's
//! remark that table instructions "could match" desks "depending on the evaluation
//! of the labeler" is the leniency: a table/desk mix-up is sometimes forgiven.
//!
//! The generator adds the paper's label noise on top (`dataset::label`).

use serde::{Deserialize, Serialize};

use super::class::Class;
use super::furniture::FurnitureKind;
use super::language::{ContextType, InstructionType, LanguageSpec};

/// Gripper clearance on each side of the object, m (HSR's fingers need room).
pub const GRIPPER_CLEARANCE: f64 = 0.04;
/// Head room the hand needs above the object to release it, m.
pub const HEAD_ROOM: f64 = 0.05;
/// Below this share of the area in view, its free space is not judged (see `rule`).
pub const MIN_VISIBLE: f64 = 0.25;
/// Objects must stay this far from the border of an area (edges and walls count), m:
/// the generator keeps its clutter's free space inside it and the measurement drops
/// that border from the free space it finds.
pub const EDGE_MARGIN: f64 = 0.02;
/// The free square's side over the space needed that A1, A2 and A3 each need at least.
pub const SPACE_RATIO: [f64; 3] = [1.6, 1.25, 1.0];
/// Target heights in HSR's natural reach (A1 at best there), m.
pub const NATURAL_REACH_M: [f64; 2] = [0.6, 0.8];
/// Target heights within reach at all (A2 at best there, A3 outside), m.
pub const REACH_M: [f64; 2] = [0.3, 1.25];
/// An area centre farther than this beyond the front edge is A2 at best, m.
pub const FAR_DEPTH_M: f64 = 0.45;
/// The best class an area of another kind than the instruction names can have.
pub const NAMED_OTHER_KIND: Class = Class::A3;

/// The rule's thresholds by name, as model manifests record them: the rule's factors
/// are one of D's input blocks, so a model is refused where they have changed.
pub fn constants() -> Vec<(&'static str, serde_json::Value)> {
    use serde_json::json;
    vec![
        ("gripper_clearance_m", json!(GRIPPER_CLEARANCE)),
        ("head_room_m", json!(HEAD_ROOM)),
        ("min_visible", json!(MIN_VISIBLE)),
        ("edge_margin_m", json!(EDGE_MARGIN)),
        ("space_ratio", json!(SPACE_RATIO)),
        ("natural_reach_m", json!(NATURAL_REACH_M)),
        ("reach_m", json!(REACH_M)),
        ("far_depth_m", json!(FAR_DEPTH_M)),
        ("named_other_kind", json!(NAMED_OTHER_KIND)),
    ]
}

/// The physical and linguistic facts a label is computed from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Facts {
    pub furniture: FurnitureKind,
    pub target_height_m: f64,
    /// Distance of the area centre beyond the furniture's front edge, m.
    pub reach_depth_m: f64,
    /// Side of the largest free square on the area, m.
    pub free_square_m: f64,
    /// Carried object's footprint (x, y) and height, m.
    pub object_size_m: [f64; 3],
    /// Free height above the surface, m (infinite when open above).
    pub clearance_m: f64,
    /// Share of the area (or of what stands on it) in the camera's view.
    pub visible_fraction: f64,
    pub language: LanguageSpec,
}

/// Why a factor limits the class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    Space,
    Unseen,
    HeadRoom,
    Height,
    Depth,
    FurnitureMismatch,
    TableDeskMismatch,
    Source,
}

/// The outcome of the rule: the class and every factor that set it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub class: Class,
    pub space_needed_m: f64,
    pub space_ratio: f64,
    pub reasons: Vec<Reason>,
    /// The class without the table/desk mismatch (what a lenient labeler gives).
    pub lenient_class: Class,
}

pub fn space_needed(object_size: [f64; 3]) -> f64 {
    object_size[0].max(object_size[1]) + 2.0 * GRIPPER_CLEARANCE
}

/// The reach factors: the best class the target height allows (HSR's natural reach
/// is 0.6-0.8 m) and the best the area's depth beyond the front edge allows.
pub fn reach_limits(target_height: f64, reach_depth: f64) -> (Class, Class) {
    let height = if (NATURAL_REACH_M[0]..=NATURAL_REACH_M[1]).contains(&target_height) {
        Class::A1
    } else if (REACH_M[0]..=REACH_M[1]).contains(&target_height) {
        Class::A2
    } else {
        Class::A3
    };
    let depth = if reach_depth > FAR_DEPTH_M {
        Class::A2
    } else {
        Class::A1
    };
    (height, depth)
}

/// The free-space factor: the class of a free square's side over the space needed.
pub fn space_class(ratio: f64) -> Class {
    if ratio >= SPACE_RATIO[0] {
        Class::A1
    } else if ratio >= SPACE_RATIO[1] {
        Class::A2
    } else if ratio >= SPACE_RATIO[2] {
        Class::A3
    } else {
        Class::A4
    }
}

/// The noise-free rule.
pub fn rule(f: &Facts) -> Verdict {
    let need = space_needed(f.object_size_m);
    let ratio = f.free_square_m / need;
    let mut limits: Vec<(Class, Reason)> = Vec::new();
    let space = space_class(ratio);
    // Free space the camera cannot see cannot be judged from the inputs: a surface
    // out of view is at best unlikely, whatever lies on it.
    if f.visible_fraction < MIN_VISIBLE {
        limits.push((Class::A3, Reason::Unseen));
    } else {
        limits.push((space, Reason::Space));
    }
    if f.clearance_m - f.object_size_m[2] < HEAD_ROOM {
        limits.push((Class::A4, Reason::HeadRoom));
    }
    let (height, depth) = reach_limits(f.target_height_m, f.reach_depth_m);
    limits.push((height, Reason::Height));
    if depth > Class::A1 {
        limits.push((depth, Reason::Depth));
    }
    let lang = &f.language;
    let mut mismatch_soft = false;
    if lang.instruction == InstructionType::Named
        && let Some(named) = lang.instruction_furniture
        && named != f.furniture
    {
        if named.is_table_like() && f.furniture.is_table_like() {
            limits.push((NAMED_OTHER_KIND, Reason::TableDeskMismatch));
            mismatch_soft = true;
        } else {
            limits.push((NAMED_OTHER_KIND, Reason::FurnitureMismatch));
        }
    }
    if lang.context == ContextType::OnFurniture && lang.context_furniture == Some(f.furniture) {
        limits.push((Class::A4, Reason::Source));
    }
    let class = limits.iter().map(|l| l.0).max().unwrap_or(Class::A1);
    let lenient_class = if mismatch_soft {
        limits
            .iter()
            .filter(|l| l.1 != Reason::TableDeskMismatch)
            .map(|l| l.0)
            .max()
            .unwrap_or(Class::A1)
    } else {
        class
    };
    let reasons = limits
        .iter()
        .filter(|l| l.0 == class && l.0 != Class::A1)
        .map(|l| l.1)
        .collect();
    Verdict {
        class,
        space_needed_m: need,
        space_ratio: ratio,
        reasons,
        lenient_class,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn facts() -> Facts {
        Facts {
            furniture: FurnitureKind::Table,
            target_height_m: 0.72,
            reach_depth_m: 0.3,
            free_square_m: 0.5,
            object_size_m: [0.07, 0.07, 0.2],
            clearance_m: f64::INFINITY,
            visible_fraction: 0.9,
            language: LanguageSpec {
                object: 0,
                instruction: InstructionType::Unnamed,
                instruction_furniture: None,
                context: ContextType::Holding,
                context_furniture: None,
            },
        }
    }

    #[test]
    fn ample_space_at_natural_reach_is_a1() {
        let v = rule(&facts());
        assert_eq!(v.class, Class::A1);
        assert!(v.reasons.is_empty());
        assert!((v.space_needed_m - 0.15).abs() < 1e-12);
    }

    #[test]
    fn space_thresholds() {
        let need = 0.15;
        for (free, class) in [
            (1.601 * need, Class::A1),
            (1.59 * need, Class::A2),
            (1.251 * need, Class::A2),
            (1.2 * need, Class::A3),
            (1.001 * need, Class::A3),
            (0.99 * need, Class::A4),
        ] {
            let f = Facts {
                free_square_m: free,
                ..facts()
            };
            assert_eq!(rule(&f).class, class, "free {free}");
        }
    }

    #[test]
    fn reach_penalises_high_low_and_far_areas() {
        for (h, class) in [
            (0.59, Class::A2),
            (0.81, Class::A2),
            (0.25, Class::A3),
            (1.3, Class::A3),
            (0.7, Class::A1),
        ] {
            let f = Facts {
                target_height_m: h,
                ..facts()
            };
            assert_eq!(rule(&f).class, class, "height {h}");
        }
        let f = Facts {
            reach_depth_m: 0.6,
            ..facts()
        };
        assert_eq!(rule(&f).class, Class::A2);
        assert_eq!(rule(&f).reasons, vec![Reason::Depth]);
    }

    #[test]
    fn unseen_space_is_not_judged() {
        let f = Facts {
            visible_fraction: 0.1,
            ..facts()
        };
        let v = rule(&f);
        assert_eq!(
            (v.class, v.reasons.clone()),
            (Class::A3, vec![Reason::Unseen])
        );
        let crowded = Facts {
            free_square_m: 0.05,
            visible_fraction: 0.1,
            ..facts()
        };
        assert_eq!(
            rule(&crowded).class,
            Class::A3,
            "hidden clutter does not count"
        );
        let seen = Facts {
            free_square_m: 0.05,
            ..facts()
        };
        assert_eq!(rule(&seen).class, Class::A4);
    }

    #[test]
    fn head_room_on_shelves() {
        let f = Facts {
            clearance_m: 0.22,
            ..facts()
        };
        assert_eq!(rule(&f).class, Class::A4);
        let f = Facts {
            clearance_m: 0.3,
            ..facts()
        };
        assert_eq!(rule(&f).class, Class::A1);
    }

    #[test]
    fn language_lowers_the_class() {
        let mut f = facts();
        f.language.instruction = InstructionType::Named;
        f.language.instruction_furniture = Some(FurnitureKind::Table);
        assert_eq!(rule(&f).class, Class::A1, "matching furniture");
        f.language.instruction_furniture = Some(FurnitureKind::Shelf);
        assert_eq!(rule(&f).class, Class::A3, "unlikely by the language alone");
        assert_eq!(rule(&f).reasons, vec![Reason::FurnitureMismatch]);
        assert_eq!(
            rule(&f).lenient_class,
            Class::A3,
            "only tables and desks are forgiven"
        );
        let full = Facts {
            free_square_m: 0.05,
            ..f
        };
        assert_eq!(
            rule(&full).class,
            Class::A4,
            "no room is A4 whatever is named"
        );
        assert_eq!(rule(&full).reasons, vec![Reason::Space]);
        f.language.instruction_furniture = Some(FurnitureKind::Desk);
        let v = rule(&f);
        assert_eq!((v.class, v.lenient_class), (Class::A3, Class::A1));
        let mut g = facts();
        g.language.context = ContextType::OnFurniture;
        g.language.context_furniture = Some(FurnitureKind::Table);
        assert_eq!(
            rule(&g).class,
            Class::A4,
            "the object's source is no target"
        );
        g.language.context_furniture = Some(FurnitureKind::Shelf);
        assert_eq!(rule(&g).class, Class::A1, "lying elsewhere does not matter");
    }
}
