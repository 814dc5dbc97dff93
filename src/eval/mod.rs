//! Evaluation: the paper's protocol over trials (a run checked into a `plan`, its
//! trials `schedule`d on a pool of workers against the `journal`, its `report`
//! tables), fitting the calibration and measuring it (ECE, reliability), linear
//! probes of the feature blocks, the geometric baseline and the rule's oracles
//! scored on a data set (`geometric`), accuracy per deciding factor and on sentences
//! seen in training (`breakdown`), and the report's plots. Behind the `train`
//! feature: the node never links it.

pub mod breakdown;
pub mod calibration;
pub mod geometric;
pub mod journal;
pub mod plan;
pub mod plot;
pub mod probe;
pub mod protocol;
pub mod report;
pub mod schedule;
