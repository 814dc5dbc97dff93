//! MMC-GAN target-area likelihood for a Toyota HSR (Magassouba, Sugiura, Kawai): the
//! data set generator, and in time the models, the training and the ROS 2 node.

pub mod bag;
pub mod dataset;
pub mod depth;
pub mod error;
pub mod geometry;
pub mod model;
pub mod node;
pub mod rng;
pub mod ros;
pub mod text;
