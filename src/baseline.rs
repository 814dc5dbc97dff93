//! The geometric baseline (issue 11): what a robotics engineer would write without
//! learning. The area is measured from its depth frame ([`crate::measure`]), the named
//! object's footprint is looked up by keyword, the named furniture and the context's
//! "already on the K" are matched by keyword ([`TextReading`]), and the placement rule
//! (the function that labels the data set) gives the class from these *estimated*
//! facts.
//!
//! It uses what the robot's map knows and the learned model is not given: the area's
//! furniture kind, its size, its head room and how far back it lies. Its errors are
//! therefore those of the free-space estimate and of keyword matching. The evaluation
//! holds D against it, and D reads its verdict as one of its input blocks
//! (`model::rule_features`), which is why it lives on the inference side.

use crate::depth::Metres;
use crate::domain::class::Class;
use crate::domain::furniture::FurnitureKind;
use crate::domain::language::{ContextType, InstructionType, LanguageSpec, TextReading};
use crate::domain::objects::{CARRIED, UNKNOWN_OBJECT};
use crate::domain::rule::{Facts, rule};
use crate::geometry::Meta;
use crate::measure::{AreaMap, MeasuredArea, measure};

/// The baseline's estimate and class.
#[derive(Debug, Clone, PartialEq)]
pub struct GeometricVerdict {
    pub class: Class,
    pub free_square_m: f64,
    pub visible_fraction: f64,
    /// Index into [`CARRIED`] of the object found in the instruction, if any.
    pub object: Option<usize>,
    pub named: Option<FurnitureKind>,
    pub source: Option<FurnitureKind>,
}

/// The baseline's class of one observation for an instruction and a context.
pub fn classify(
    frame: &Metres,
    meta: Meta,
    map: &AreaMap,
    instruction: &str,
    context: &str,
) -> GeometricVerdict {
    classify_measured(&measure(frame, meta, map), instruction, context)
}

/// [`classify`] of an area already measured.
pub fn classify_measured(m: &MeasuredArea, instruction: &str, context: &str) -> GeometricVerdict {
    classify_read(m, &TextReading::of(instruction, context))
}

/// [`classify_measured`] with the sentences already read.
pub fn classify_read(m: &MeasuredArea, text: &TextReading) -> GeometricVerdict {
    let TextReading {
        object,
        named,
        source,
    } = *text;
    let size = object.map_or(UNKNOWN_OBJECT, |i| CARRIED[i].size);
    let facts = Facts {
        furniture: m.map.furniture,
        target_height_m: m.target_height_m,
        reach_depth_m: m.map.reach_depth_m,
        free_square_m: m.free_open_m,
        object_size_m: size,
        clearance_m: m.map.clearance_m,
        visible_fraction: m.visible_fraction,
        language: LanguageSpec {
            object: object.unwrap_or(0),
            instruction: if named.is_some() {
                InstructionType::Named
            } else {
                InstructionType::Unnamed
            },
            instruction_furniture: named,
            context: if source.is_some() {
                ContextType::OnFurniture
            } else {
                ContextType::Holding
            },
            context_furniture: source,
        },
    };
    GeometricVerdict {
        class: rule(&facts).class,
        free_square_m: m.free_open_m,
        visible_fraction: m.visible_fraction,
        object,
        named,
        source,
    }
}
