//! Mutation fuzzing on stable Rust (issue 12): every decoder and input handler the
//! node and the bag tools expose to outside bytes, driven with seeded mutations of
//! real inputs (the shipped observations and config, bags written here, CDR of real
//! messages) and with generated values.
//!
//! ```sh
//! cargo run --release --example fuzz -- all --iterations 2000
//! cargo run --release --example fuzz -- mcap --iterations 100000 --seed 7
//! ```
//!
//! Per target it reports executions, panics (caught and counted, the first inputs
//! saved under `--crashes DIR`) and the process's peak resident memory; it exits
//! non-zero if any target panicked. An abort (a failed allocation) ends the process:
//! finishing at all is the "0 aborts" result.

use std::path::PathBuf;

#[path = "../tests/common/fuzz.rs"]
mod harness;
use harness::{TARGETS, all_targets, run};

struct Args {
    targets: Vec<String>,
    iterations: u64,
    seed: u64,
    crashes: Option<PathBuf>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        targets: Vec::new(),
        iterations: 1000,
        seed: 1,
        crashes: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        let mut num = |what: &str| -> Result<u64, String> {
            it.next()
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| format!("{what} needs a number"))
        };
        match x.as_str() {
            "--iterations" => a.iterations = num("--iterations")?,
            "--seed" => a.seed = num("--seed")?,
            "--crashes" => a.crashes = it.next().map(PathBuf::from),
            "all" => a.targets.extend(all_targets()),
            t if TARGETS.contains(&t) => a.targets.push(t.to_string()),
            other => {
                return Err(format!(
                    "unknown argument {other:?}; targets: all, {}",
                    TARGETS.join(", ")
                ));
            }
        }
    }
    if a.targets.is_empty() {
        return Err(format!("name a target: all, {}", TARGETS.join(", ")));
    }
    Ok(a)
}

fn main() {
    let a = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("fuzz: {e}");
            std::process::exit(2);
        }
    };
    println!("target    executions  panics  seconds  peak RSS MB");
    let reports = run(&a.targets, a.iterations, a.seed, a.crashes.as_deref());
    for r in &reports {
        println!(
            "{:<9} {:>10}  {:>6}  {:>7.1}  {:>11.0}",
            r.target, r.executions, r.panics, r.seconds, r.peak_rss_mb
        );
    }
    if reports.iter().any(|r| r.panics > 0) {
        eprintln!(
            "fuzz: panics found{}",
            a.crashes
                .as_ref()
                .map_or(String::new(), |d| format!("; inputs in {}", d.display()))
        );
        std::process::exit(1);
    }
}
