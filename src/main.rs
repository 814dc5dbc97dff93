//! The `mmcgan` command line.

use std::process::ExitCode;

use clap::Parser;

/// glibc maps and unmaps every large block freed; training frees tens of MB of
/// activations per step, and perf put over half of an extractor step in the kernel's
/// TLB shootdowns for those unmaps. mimalloc keeps and reuses them: the step halves.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod cli;
mod commands;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match commands::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
