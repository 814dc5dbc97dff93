//! The networks of MMC-GAN (the paper's method sections) on candle: the extractor
//! CNN, the generator and the discriminators, their training and the inference API.

pub mod calibration;
pub mod cnn;
pub mod extractor;
pub mod extractor_training;
pub mod frozen;
pub mod gan;
pub mod gan_training;
pub mod heads;
pub mod layers;
pub mod mlp;
pub mod params;
pub mod pipeline;
pub mod plot;
pub mod predictor;
pub mod probe;
pub mod protocol;
pub mod rule_features;
