//! The synthetic carry-and-place multimodal data set (the paper's data set section):
//! scenes of furniture and clutter, the Xtion sensor model, the instruction grammar,
//! the labelling rule and the on-disk format.

pub mod calibration;
pub mod catalog;
pub mod format;
pub mod generate;
pub mod label;
pub mod language;
pub mod render;
pub mod scene;
pub mod sensor;
pub mod stats;
