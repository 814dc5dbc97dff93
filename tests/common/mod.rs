//! Helpers shared by the integration tests: the binary, and a small data set generated
//! once per test process.

#![allow(dead_code)] // each test binary uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use mmcgan::depth::DepthImage;
use mmcgan::interfaces::msgs::Image;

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

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A 16UC1 image message of a PNG from config/observations.
pub fn depth_msg(name: &str, stamp: f64) -> Image {
    let img = DepthImage::read_png(&root().join("config/observations").join(name)).unwrap();
    Image::depth_16uc1(&img, stamp)
}

/// A folder for PYTHONPATH in which `import` works: the Python already has it, or
/// the pinned `requirement` is installed from PyPI into target/pydeps (so
/// `cargo test` needs no set-up).
pub fn python_deps(import: &str, requirement: &str) -> PathBuf {
    let dir = root().join("target/pydeps");
    let probe = || {
        Command::new("python3")
            .args(["-c", &format!("import {import}")])
            .env("PYTHONPATH", &dir)
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !probe() {
        let st = Command::new("python3")
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "--target",
            ])
            .arg(&dir)
            .arg(requirement)
            .status();
        assert!(
            st.is_ok_and(|s| s.success()) && probe(),
            "could not install {requirement} (pip install {requirement}); `cargo test -- --skip interop` leaves out the tests that need it"
        );
    }
    dir
}

/// Set in the inner run of a test that re-runs itself in a network namespace.
pub const INNER: &str = "MMCGAN_TEST_IN_NETNS";

/// Runs `test` of the current test binary again inside a new user + network
/// namespace with only `lo` up (no packet leaves it), on DDS domain `domain`, with
/// extra environment `env`; asserts that it passed.
pub fn in_netns(test: &str, domain: &str, env: &[(&str, &std::ffi::OsStr)]) {
    let exe = std::env::current_exe().unwrap();
    let test = full_test_name(&exe, test);
    let mut c = Command::new("timeout");
    c.args([
        "150",
        "unshare",
        "-rn",
        "sh",
        "-c",
        "ip link set lo up && exec \"$0\" \"$@\"",
    ])
    .arg(&exe)
    .args([
        test.as_str(),
        "--exact",
        "--nocapture",
        "--test-threads",
        "1",
    ])
    .env(INNER, "1")
    .env("ROS_DOMAIN_ID", domain);
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c
        .output()
        .expect("unshare (util-linux) and ip (iproute2) are needed");
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success() && text.contains("1 passed"), "{text}");
}

/// The libtest name of `test` in the binary `exe` (`node_dds::x` for `x`): the tests
/// are modules of a few binaries, and the inner run picks its one test by `--exact`.
fn full_test_name(exe: &Path, test: &str) -> String {
    let out = Command::new(exe)
        .arg("--list")
        .output()
        .expect("list the test binary's tests");
    let list = String::from_utf8_lossy(&out.stdout);
    let names: Vec<&str> = list
        .lines()
        .filter_map(|l| l.strip_suffix(": test"))
        .filter(|n| *n == test || n.ends_with(&format!("::{test}")))
        .collect();
    assert_eq!(
        names.len(),
        1,
        "one test named {test} in {}: {names:?}",
        exe.display()
    );
    names[0].to_string()
}

/// Bags written in tests.
pub mod bags;

/// A DDS peer of the node (publishers, the answer subscription).
pub mod peer;

/// Area fixtures for the node tests, as `[[area]]` entries of an areas file.
pub mod areas;
