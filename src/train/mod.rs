//! Training: from a data set to x_real (the pipeline), E's training loop, and one trial
//! of G and D for each method. The networks themselves are in [`crate::model`];
//! training depends on them, never the reverse. Behind the `train` feature.

pub mod extractor;
pub mod gan;
pub mod heads;
pub mod pipeline;
