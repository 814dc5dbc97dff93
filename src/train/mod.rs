//! Training: the `front` (PV-DM and E trained or reused, checked into a plan first),
//! from a data set to x_real (the `pipeline`), E's training loop (`extractor`) on
//! its plain form (`cnn`), G and the training passes of the plain networks
//! (`plain`), one trial of G and D for each method (`gan`), the language heads'
//! fitting (`heads`, on the logistic fit of `linear`), the model directory `train`
//! writes (`models`), and the candle reference networks (`reference`) every trainer
//! starts from. The networks that answer are in [`crate::model`]; training depends
//! on them, never the reverse. Behind the `train` feature.

pub mod cnn;
pub mod extractor;
pub mod front;
pub mod gan;
pub mod heads;
pub mod linear;
pub mod models;
pub mod pipeline;
pub mod plain;
pub mod reference;
