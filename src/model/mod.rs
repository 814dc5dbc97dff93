//! The networks as they answer, and the inference API: one file per network with its
//! config and its forward (E in `extractor`, D in `discriminator`), the matrix kernel
//! they run on, their weights files, the language heads and the rule block, and the
//! predictor with its manifest and the calibration it applies. Nothing here needs
//! candle or depends on training (`crate::train`, which also holds the candle
//! reference networks) or evaluation (`crate::eval`).

pub mod calibration;
pub mod discriminator;
pub mod extractor;
pub mod heads;
pub mod kernel;
pub mod predictor;
pub mod rule_features;
pub mod weights;
