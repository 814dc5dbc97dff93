//! The command line end to end: `train`, `predict`, `eval`, `dataset`, `pvdm`, the
//! sensor model against real frames, the grammar against real commands, and the fuzz
//! harness in short form. One binary, so the small data set is made once.

#[path = "../common/mod.rs"]
mod common;
// The fuzz harness, shared with `examples/fuzz.rs` (its command line).
#[path = "../common/fuzz.rs"]
#[allow(dead_code)]
mod fuzz_harness;

mod dataset;
mod fuzz;
mod language;
mod model;
mod pvdm;
mod sensor;
