//! MMC-GAN target-area likelihood for a Toyota HSR (Magassouba, Sugiura, Kawai): the
//! data set generator (`dataset`), the sentence model (`text`), the networks, their
//! training and inference (`model`), the node's DDS-free logic (`node`), its ROS 2
//! adapter and messages (`ros`), and rosbag2 bags (`bag`).

pub mod bag;
pub mod dataset;
pub mod depth;
pub mod digest;
pub mod draw;
pub mod error;
pub mod geometry;
pub mod model;
pub mod node;
pub mod rng;
pub mod ros;
pub mod text;
