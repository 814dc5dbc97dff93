//! The networks of MMC-GAN (the paper's method sections), one per file, on candle.
//! Only the shared building blocks exist yet.

pub mod layers;
