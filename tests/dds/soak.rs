//! The soak benchmark's driver (`benches/soak.rs`, issue 12) for 20 s: 30 Hz depth
//! with 5 % malformed frames, 50 Hz joints, 10 Hz instructions, in a private network
//! namespace. Asserts what must hold whatever the machine's speed: every instruction
//! answered exactly once and a clean exit. Memory, CPU and latency are reported
//! (the 600 s run: `cargo bench --bench soak`), not asserted.

use crate::common::INNER;

use crate::soak_driver as driver;

#[test]
fn a_short_soak_answers_every_instruction_once() {
    if std::env::var_os(INNER).is_none() {
        return crate::common::in_netns("a_short_soak_answers_every_instruction_once", "35", &[]);
    }
    let r = driver::soak(std::path::Path::new(env!("CARGO_BIN_EXE_mmcgan")), 20.0, 35);
    driver::print(&r);
    assert!(r.instructions_sent >= 50, "{r:?}");
    assert_eq!(r.answered_once, r.instructions_sent, "{r:?}");
    assert_eq!(r.answered_twice_or_more, 0);
    assert!(r.node_exit_clean, "{r:?}");
}
