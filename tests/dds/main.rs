//! Everything over DDS, each test inside a private network namespace it makes
//! itself (no packet leaves it): the node as a process, interop with Cyclone DDS and
//! with rosbags, and the short soak. `cargo test -- --skip interop` leaves out the tests
//! that need Python packages from PyPI (here and in the `node` binary).

#[path = "../common/mod.rs"]
mod common;
// The soak driver, shared with `benches/soak.rs`, finds the peer here.
use common::peer;
#[path = "../common/soak.rs"]
#[allow(dead_code)]
mod soak_driver;

mod bag_interop;
mod interop_cyclone;
mod node_dds;
mod soak;
