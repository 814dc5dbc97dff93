//! MMC-GAN target-area likelihood for a Toyota HSR (Magassouba, Sugiura, Kawai): the
//! placement domain every part shares (`domain`), the free-space measurement of an area
//! (`measure`) and the geometric baseline on it (`baseline`), the sentence model
//! (`text`), the networks and inference (`model`), the node's logic without DDS, files
//! or clocks (`node`) and what configures it from disk (`config`), the wire types
//! (`interfaces`), the ROS 2 adapter (`ros`), and rosbag2 bags (`bag`); behind the
//! default `train` feature, the data set generator (`dataset`), training (`train`)
//! and evaluation (`eval`).

pub mod bag;
pub mod baseline;
pub mod config;
#[cfg(feature = "train")]
pub mod dataset;
pub mod depth;
pub mod digest;
pub mod domain;
#[cfg(feature = "train")]
pub mod draw;
pub mod error;
#[cfg(feature = "train")]
pub mod eval;
pub mod geometry;
pub mod interfaces;
pub mod measure;
pub mod model;
pub mod node;
pub mod rng;
pub mod ros;
pub mod text;
#[cfg(feature = "train")]
pub mod train;
