//! The synthetic carry-and-place multimodal data set (the paper's data set section):
//! scenes of furniture and clutter, the Xtion sensor model, the instruction grammar,
//! the labeler's noise, the on-disk format, and scenario bags for the node.

pub mod calibration;
pub mod catalog;
pub mod format;
pub mod generate;
pub mod label;
pub mod language;
pub mod render;
pub mod scenario;
pub mod scene;
pub mod sensor;
pub mod stats;
