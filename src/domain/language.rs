//! What an instruction and its context mean for the placement: whether the instruction
//! names a target furniture (the paper's I_Y and I_N), where the context says the
//! object is, and the keyword reading of both sentences.

use serde::{Deserialize, Serialize};

use super::furniture::{FurnitureKind, find_furniture};
use super::objects::find_object;

/// What the instruction says about the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum InstructionType {
    /// Names a target piece of furniture.
    #[serde(rename = "I_Y")]
    Named,
    /// Names none ("Put away the milk").
    #[serde(rename = "I_N")]
    Unnamed,
}

/// What the context sentence says about the carried object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContextType {
    /// The robot holds the object ("The robot is holding the towel").
    Holding,
    /// The object sits on a piece of furniture ("The milk is already on the shelf").
    OnFurniture,
    /// The object is somewhere that is no candidate (a room, the floor, a person).
    Elsewhere,
}

/// The meaning of an instruction/context pair, from which the text is produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LanguageSpec {
    /// Index into [`CARRIED`](super::objects::CARRIED).
    pub object: usize,
    pub instruction: InstructionType,
    pub instruction_furniture: Option<FurnitureKind>,
    pub context: ContextType,
    pub context_furniture: Option<FurnitureKind>,
}

/// What the keyword matcher reads from the two sentences: the object, the furniture
/// the instruction names, and the one the context names (the object's source). It
/// depends on the texts only, so one reading serves every area of an answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextReading {
    pub object: Option<usize>,
    pub named: Option<FurnitureKind>,
    pub source: Option<FurnitureKind>,
}

impl TextReading {
    pub fn of(instruction: &str, context: &str) -> Self {
        Self {
            object: find_object(instruction).or_else(|| find_object(context)),
            named: find_furniture(instruction),
            // A context that names a furniture says where the object is (its source):
            // the grammar's holding and elsewhere forms name none.
            source: find_furniture(context),
        }
    }
}
