//! The networks of MMC-GAN (the paper's method sections): the extractor CNN, the
//! generator and the discriminators (on candle, and on the gemm kernel for speed), the
//! language heads and the rule block, and the inference API (the predictor with its
//! manifest, and the calibration it applies). Training (`crate::train`) and
//! evaluation (`crate::eval`) build on these (the heads are fitted in
//! `train::heads`); nothing here depends on them.

pub mod calibration;
pub mod cnn;
pub mod extractor;
pub mod frozen;
pub mod gan;
pub mod heads;
pub mod layers;
pub mod mlp;
pub mod params;
pub mod predictor;
pub mod rule_features;
