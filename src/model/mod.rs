//! The networks as they answer, and the inference API: the frozen extractor E, D's
//! plain forward (and G's, which training runs), their weights files, the language
//! heads and the rule block, and the predictor with its manifest and the calibration
//! it applies. Nothing here needs candle or depends on training (`crate::train`,
//! which also holds the candle reference networks) or evaluation (`crate::eval`).

pub mod calibration;
pub mod extractor;
pub mod frozen;
pub mod gan;
pub mod heads;
pub mod mlp;
pub mod predictor;
pub mod rule_features;
pub mod weights;
