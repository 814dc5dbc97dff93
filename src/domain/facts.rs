//! The facts of a sample that the language heads and the linear probes predict, each
//! with its classes: what the sentences say (the named furniture, I_Y or I_N, the
//! object, where the context puts it) and what the image shows (the furniture in view,
//! the rule's height and space bands). How a data set's record gives each fact is the
//! evaluation's (`eval::probe`).

/// A fact of a sample a probe predicts, with its classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// The furniture the instruction names, or none (5 classes).
    InstructionFurniture,
    /// I_Y or I_N.
    InstructionType,
    /// The carried object (the catalogue's 24).
    Object,
    /// holding, on a furniture, elsewhere.
    ContextType,
    /// The furniture the context names, or none (5 classes).
    ContextFurniture,
    /// The furniture kind in view (4).
    FurnitureInView,
    /// Target height band: < 0.3, 0.3-0.6, 0.6-0.8, 0.8-1.25, > 1.25 m (the rule's
    /// reach bands).
    HeightBand,
    /// Free square / space needed in the rule's bands: < 1, 1-1.25, 1.25-1.6, >= 1.6.
    /// The space needed is the object's, which the image does not show: x_v can know
    /// this only as far as the free square alone decides it.
    SpaceBand,
    /// The free square's side alone, what the image shows: < 0.15, 0.15-0.25,
    /// 0.25-0.4, >= 0.4 m (the catalogue's objects need 0.15 to 0.33 m with the
    /// rule's margins, and A1 and A2 ask 1.6 and 1.25 times that).
    FreeSquareBand,
}

impl Target {
    pub fn name(self) -> &'static str {
        match self {
            Target::InstructionFurniture => "named furniture (or none)",
            Target::InstructionType => "I_Y / I_N",
            Target::Object => "object",
            Target::ContextType => "context type",
            Target::ContextFurniture => "context furniture (or none)",
            Target::FurnitureInView => "furniture in view",
            Target::HeightBand => "target height band",
            Target::SpaceBand => "free space ratio band",
            Target::FreeSquareBand => "free square band",
        }
    }

    pub fn classes(self) -> usize {
        match self {
            Target::InstructionFurniture | Target::ContextFurniture | Target::HeightBand => 5,
            Target::InstructionType => 2,
            Target::Object => super::objects::CARRIED.len(),
            Target::ContextType => 3,
            Target::FurnitureInView | Target::SpaceBand | Target::FreeSquareBand => 4,
        }
    }

    /// Whether the input states the fact in words (the 95 % bar applies).
    pub fn stated_plainly(self) -> bool {
        !matches!(
            self,
            Target::SpaceBand | Target::HeightBand | Target::FreeSquareBand
        )
    }
}
