//! The networks on candle's autograd: the seeded initialisation every trainer starts
//! from, the reference training loops (`--trainer candle`, which the shipped models
//! were trained with, byte for byte), the batched features of a data set, and the
//! oracle the plain networks are tested against. Nothing that answers on the robot
//! runs them: [`crate::model`] reads the same files without candle.

pub mod extractor;
pub mod gan;
pub mod layers;
pub mod params;
