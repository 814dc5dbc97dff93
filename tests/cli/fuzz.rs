//! The fuzz harness (`examples/fuzz.rs`, issue 12) in short form: every target, a
//! fixed seed, 1,500 mutated or generated inputs each; any panic fails the run (an
//! abort would end the test binary). Longer runs: `cargo run --release --example fuzz
//! -- all --iterations N --seed S --crashes DIR`.

use crate::fuzz_harness as harness;

#[test]
fn every_fuzz_target_survives_a_short_run() {
    let reports = harness::run(&harness::all_targets(), 1500, 11, None);
    for r in &reports {
        println!(
            "{}: {} executions, {} panics, {:.1} s, peak RSS {:.0} MB",
            r.target, r.executions, r.panics, r.seconds, r.peak_rss_mb
        );
    }
    assert_eq!(reports.len(), 9);
    let bad: Vec<_> = reports.iter().filter(|r| r.panics > 0).collect();
    assert!(bad.is_empty(), "panics in {bad:?}");
}
