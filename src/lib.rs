//! MMC-GAN target-area likelihood for a Toyota HSR (Magassouba, Sugiura, Kawai): the
//! placement domain every part shares (`domain`), the free-space measurement of an area
//! (`measure`) and the geometric baseline on it (`baseline`), the data set generator
//! (`dataset`), the sentence model (`text`), the networks, their training and inference
//! (`model`), the node's DDS-free logic (`node`), its ROS 2 adapter and messages
//! (`ros`), and rosbag2 bags (`bag`).

pub mod bag;
pub mod baseline;
pub mod config;
#[cfg(feature = "train")]
pub mod dataset;
pub mod depth;
pub mod digest;
pub mod domain;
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
