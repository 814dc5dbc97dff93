//! Helpers shared by the integration tests: the binary, and a small data set generated
//! once per test process.

#![allow(dead_code)] // each test binary uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

pub const SMALL: usize = 24;

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mmcgan"))
}

pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run mmcgan")
}

pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A data set of [`SMALL`] samples, seed 3, generated once.
pub fn small_dataset() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("tempdir");
        let out = tmp.path().join("ds");
        let o = run(&[
            "dataset",
            "synth",
            "--out",
            out.to_str().expect("utf-8 path"),
            "--seed",
            "3",
            "--samples",
            &SMALL.to_string(),
            "--quiet",
        ]);
        assert!(o.status.success(), "synth failed: {}", text(&o));
        (tmp, out)
    })
    .1
}

/// Copies a data set directory (flat: files and the depth folder).
pub fn copy_dataset(from: &Path, to: &Path) {
    std::fs::create_dir_all(to.join("depth")).expect("mkdir");
    for entry in walk(from) {
        let rel = entry.strip_prefix(from).expect("inside");
        std::fs::copy(&entry, to.join(rel)).expect("copy");
    }
}

/// All files under a directory, sorted.
pub fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read_dir") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}
