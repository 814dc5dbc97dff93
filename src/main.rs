//! The `mmcgan` command line.

use std::process::ExitCode;

use clap::Parser;

/// glibc maps and unmaps every large block freed; training frees tens of MB of
/// activations per step, and perf put nearly half of an extractor step in the kernel's
/// TLB shootdowns for those unmaps. mimalloc keeps and reuses them: the step halves.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod cli;
mod commands;

fn main() -> ExitCode {
    // ROS tools pass `--ros-args ... [--]`; clap sees only the rest.
    let (own, ros_args) = mmcgan::ros::args::split(std::env::args());
    let args = cli::Cli::parse_from(own);
    // Rust starts with SIGPIPE ignored, so `mmcgan predict ... | head` panicked inside
    // println! once head had closed the pipe. A command whose output is its result
    // takes the shell's convention instead: a reader that has gone ends it quietly.
    // The node and the recorder keep SIGPIPE ignored: their output (stdout and stderr)
    // is a log, whose lines they drop once its reader has gone; a closed log pipe must
    // not stop a robot's node or leave a bag unfinished.
    if !matches!(
        &args.command,
        cli::Command::Node(_) | cli::Command::Bag(cli::BagCommand::Record(_))
    ) {
        // SAFETY: no other thread exists yet, and SIG_DFL is a valid disposition.
        unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    }
    // eval runs one trial per core; candle's matrix products would each spread over
    // every core too, and two levels of threads on two cores spent half the time in
    // the kernel. Measured on the paper preset: a baseline trial (100 epochs) took
    // 129 s with both levels of threads, 77 s on one thread beside another trial.
    // candle reads the variable once, so it is set here, before any thread exists.
    #[cfg(feature = "train")]
    if let cli::Command::Eval(a) = &args.command
        && a.jobs != Some(1)
        && std::env::var_os("RAYON_NUM_THREADS").is_none()
    {
        // SAFETY: no other thread exists yet.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    }
    if std::env::var_os("MMCGAN_CHECK_ARGS").is_some() {
        return match commands::check(&args, &ros_args) {
            Ok(what) => {
                println!("ok: {what}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e:#}");
                ExitCode::FAILURE
            }
        };
    }
    match commands::run(args, &ros_args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Written, not eprintln!ed: with SIGPIPE ignored (the node) a closed stderr
            // would turn exit 1 into a panic's 101.
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
