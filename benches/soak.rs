//! Soak (issue 12): `mmcgan node` on the default areas for a long run of 30 Hz depth
//! (5 % malformed: a wrong encoding, a lying step, cut data), 50 Hz joint states and
//! 10 Hz instructions, with the depth and joint topics falling silent for 5 s every
//! minute, inside a private network namespace this benchmark makes itself. Reports
//! the share of instructions answered exactly once, the node's resident memory at
//! the start, after the first minute and at the end, its CPU share, and the p99
//! answer latency per minute.
//!
//! `cargo build --release && cargo bench --bench soak` (600 s; `SOAK_SECONDS=N` for
//! another length). The driver is `tests/common/soak.rs`; the `dds` tests run it for 20 s
//! in `cargo test`.

use std::process::Command;

#[path = "../tests/common/soak.rs"]
mod driver;
#[path = "../tests/common/peer.rs"]
mod peer;
use driver::{print, root, soak};

const INNER: &str = "MMCGAN_SOAK_IN_NETNS";

fn main() {
    if std::env::var_os(INNER).is_some() {
        let secs = std::env::var("SOAK_SECONDS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(600.0);
        let exe = root().join("target/release/mmcgan");
        assert!(exe.is_file(), "build the node first: cargo build --release");
        let r = soak(&exe, secs, 33);
        print(&r);
        return;
    }
    let st = Command::new("timeout")
        .args([
            "1200",
            "unshare",
            "-rn",
            "sh",
            "-c",
            "ip link set lo up && exec \"$0\" \"$@\"",
        ])
        .arg(std::env::current_exe().unwrap())
        .env(INNER, "1")
        .status()
        .unwrap();
    assert!(st.success(), "the soak failed");
}
