//! The README and `docs/` are the front door: the commands they give must work as
//! written. Every command of a fenced `sh` block, and every inline `mmcgan ...`,
//! `cargo ...` or `python3 benches/...` span without placeholders, is run by bash in a
//! scratch copy of the repository's layout with stand-ins on PATH that check instead of
//! doing the work:
//!
//! - `mmcgan` runs the real binary with `MMCGAN_CHECK_ARGS=1`: clap parses the verb and
//!   its flags, and the ROS-facing verbs check their ROS arguments (names, remaps,
//!   parameter files and values) as start-up would, without models or sockets; then
//!   the quick verbs that need no DDS (`predict`, `bag info`, `replay`) run for real
//!   on the shipped models and must succeed;
//! - `cargo run [--release] -- ARGS` is `mmcgan ARGS`; `cargo run --example X`,
//!   `cargo bench --bench X` and `cargo test --test X` check that X exists;
//! - `python3 FILE`, `bash FILE` and `sh FILE` check that FILE exists; `unshare` runs
//!   the rest of the line (so its `sh -c` meets the stand-ins too); `ip` does nothing;
//!   everything else (`nohup`, `time`, `mkdir`, `ln`, `cd`) is the real program, inside
//!   the sandbox;
//! - `ros2`, `colcon` and `source` need a ROS install, which the test machines do not
//!   have: they are skipped and counted.
//!
//! So a renamed flag, a removed verb, a moved script, a bad parameters file or a
//! remap that names none of the node's topics fails here. Each command runs in a bash
//! of its own: `cd` and `export` do not carry from one line to the next. What the commands then compute (hours of
//! training for some) is tested elsewhere.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The documentation files: the README, the changelog, the model directory's, `docs/`
/// and its decision records.
fn doc_files() -> Vec<PathBuf> {
    let r = root();
    let mut files = vec![
        r.join("README.md"),
        r.join("CHANGELOG.md"),
        r.join("models/README.md"),
    ];
    let pages = |dir: &Path| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "md"))
            .collect();
        v.sort();
        v
    };
    let docs = pages(&r.join("docs"));
    assert!(docs.len() >= 6, "docs/ has its pages: {docs:?}");
    let decisions = pages(&r.join("docs/decisions"));
    assert!(
        decisions.len() >= 2,
        "docs/decisions/ has its records: {decisions:?}"
    );
    files.extend(docs);
    files.extend(decisions);
    files
}

struct Block {
    info: String,
    first_line: usize,
    lines: Vec<String>,
}

fn fenced_blocks(text: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut open: Option<Block> = None;
    for (i, line) in text.lines().enumerate() {
        if let Some(rest) = line.trim_start().strip_prefix("```") {
            match open.take() {
                Some(b) => out.push(b),
                None => {
                    open = Some(Block {
                        info: rest.trim().to_string(),
                        first_line: i + 2,
                        lines: Vec::new(),
                    })
                }
            }
        } else if let Some(b) = open.as_mut() {
            b.lines.push(line.to_string());
        }
    }
    assert!(open.is_none(), "an unclosed code fence");
    out
}

/// The commands of a `sh` block: continuation lines joined, comments and blanks left
/// out, each with its line number.
fn block_commands(b: &Block) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut start = 0;
    for (k, line) in b.lines.iter().enumerate() {
        let t = line.trim();
        if cur.is_empty() && (t.is_empty() || t.starts_with('#')) {
            continue;
        }
        if cur.is_empty() {
            start = b.first_line + k;
        }
        match t.strip_suffix('\\') {
            Some(head) => {
                cur.push_str(head);
                cur.push(' ');
            }
            None => {
                cur.push_str(t);
                out.push((start, std::mem::take(&mut cur)));
            }
        }
    }
    assert!(cur.is_empty(), "a block ends in a continuation: {cur}");
    out
}

/// Inline code spans that are whole commands: they start with a runnable program and
/// hold no placeholder (`DIR`, `[--flag]`, `a|b`, `...`).
fn inline_commands(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut in_fence = false;
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if in_fence {
            continue;
        }
        for (k, span) in line.split('`').enumerate() {
            if k % 2 == 0 {
                continue;
            }
            let starts = [
                "mmcgan ",
                "cargo run",
                "cargo bench",
                "cargo test",
                "python3 benches/",
            ];
            if !starts.iter().any(|s| span.starts_with(s)) {
                continue;
            }
            let placeholder = span.contains(['[', ']', '|', '<', '>'])
                || span.contains("...")
                || span.split([' ', '=', ',', '/', ':']).any(|w| {
                    w.len() >= 2
                        && w.chars().all(|c| c.is_ascii_uppercase() || c == '_')
                        && w != "I+C+V"
                });
            // `mmcgan replay` or `mmcgan bag info` in a sentence names a verb.
            let words: Vec<&str> = span.split_whitespace().collect();
            let mention = words[0] == "mmcgan"
                && words.len() <= 3
                && words[1..]
                    .iter()
                    .all(|w| w.chars().all(|c| c.is_ascii_lowercase() || c == '-'));
            if !placeholder && !mention {
                out.push((i + 1, span.to_string()));
            }
        }
    }
    out
}

const STANDINS: &[(&str, &str)] = &[
    (
        "mmcgan",
        r#"MMCGAN_CHECK_ARGS=1 "$MMCGAN_BIN" "$@" || exit
# The quick verbs that need no DDS and write only under the sandbox run for real.
case "$1 $2" in
  "predict "*|"bag info"|"replay "*)
    echo "$*" >> "$DOCS_RAN"; exec "$MMCGAN_BIN" "$@";;
esac"#,
    ),
    (
        "cargo",
        r#"sub=$1; shift
exists() { test -f "$1" || { echo "docs check: $1 does not exist" >&2; exit 1; }; }
case $sub in
  run)
    while [ $# -gt 0 ]; do case $1 in
      --release|--locked|-q) shift;;
      --example) exists "examples/$2.rs"; echo "ok: example $2"; exit 0;;
      --) shift; break;;
      *) echo "docs check: cargo run $1 not understood" >&2; exit 2;;
    esac; done
    exec mmcgan "$@";;
  bench|test)
    while [ $# -gt 0 ]; do case $1 in
      --bench) exists "benches/$2.rs"; shift 2;;
      --test) exists "tests/$2.rs"; shift 2;;
      --) break;;
      *) shift;;
    esac; done
    echo "ok: cargo $sub";;
  build|check|fmt|clippy) echo "ok: cargo $sub";;
  *) echo "docs check: cargo $sub is not known here" >&2; exit 2;;
esac"#,
    ),
    (
        "python3",
        r#"case $1 in
  -m|-c) echo "ok: python3 $1";;
  *) test -f "$1" || { echo "docs check: $1 does not exist" >&2; exit 1; }; echo "ok: $1";;
esac"#,
    ),
    (
        "bash",
        r#"test -f "$1" || { echo "docs check: $1 does not exist" >&2; exit 1; }; echo "ok: $1""#,
    ),
    (
        "sh",
        r#"if [ "$1" = -c ]; then exec /bin/sh "$@"; fi
test -f "$1" || { echo "docs check: $1 does not exist" >&2; exit 1; }; echo "ok: $1""#,
    ),
    (
        "unshare",
        r#"while [ $# -gt 0 ]; do case $1 in -*) shift;; *) break;; esac; done; exec "$@""#,
    ),
    ("ip", "exit 0"),
    ("ros2", r#"echo "ros2 $*" >> "$DOCS_SKIPPED""#),
    ("colcon", r#"echo "colcon $*" >> "$DOCS_SKIPPED""#),
];

/// A scratch directory laid out like the repository (its top level linked), with the
/// stand-ins on PATH, `out/` and a home of its own, so commands that write files
/// write them there.
struct Sandbox {
    _dir: tempfile::TempDir,
    work: PathBuf,
    bin: PathBuf,
    home: PathBuf,
    skipped: PathBuf,
    ran: PathBuf,
}

impl Sandbox {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let work = dir.path().join("work");
        let bin = dir.path().join("bin");
        let home = dir.path().join("home");
        for d in [&work, &bin, &home] {
            fs::create_dir_all(d).unwrap();
        }
        fs::create_dir_all(work.join("out")).unwrap();
        for e in fs::read_dir(root()).unwrap() {
            let e = e.unwrap();
            let name = e.file_name();
            if name == "target" || name == "out" || name == ".git" {
                continue;
            }
            std::os::unix::fs::symlink(e.path(), work.join(&name)).unwrap();
        }
        // The docs name `../shared/` (data used by path); link it when it exists.
        let shared = root().join("../shared");
        if shared.exists() {
            std::os::unix::fs::symlink(&shared, dir.path().join("shared")).unwrap();
        }
        for (name, body) in STANDINS {
            let p = bin.join(name);
            fs::write(&p, format!("#!/bin/bash\n{body}\n")).unwrap();
            use std::os::unix::fs::PermissionsExt;
            fs::set_permissions(&p, fs::Permissions::from_mode(0o755)).unwrap();
        }
        let skipped = dir.path().join("skipped.txt");
        let ran = dir.path().join("ran.txt");
        Sandbox {
            ran,
            _dir: dir,
            work,
            bin,
            home,
            skipped,
        }
    }

    /// Runs one command line as written, but for the binary's path (any spelling of
    /// it becomes the `mmcgan` on PATH) and a trailing `&` (waited for).
    fn run(&self, cmd: &str) -> Result<String, String> {
        let mut line = cmd.replace("target/release/mmcgan", "mmcgan");
        line = line.replace("&)", ")");
        if let Some(l) = line.trim_end().strip_suffix('&')
            && !l.ends_with('&')
        {
            line = l.to_string();
        }
        let script = format!(
            "set -eo pipefail\nsource() {{ echo \"source $*\" >> \"$DOCS_SKIPPED\"; }}\n{line}\n"
        );
        let path = format!(
            "{}:{}",
            self.bin.display(),
            std::env::var("PATH").unwrap_or_default()
        );
        let out = Command::new("/bin/bash")
            .arg("-c")
            .arg(&script)
            .current_dir(&self.work)
            .env("PATH", path)
            .env("HOME", &self.home)
            .env("MMCGAN_BIN", env!("CARGO_BIN_EXE_mmcgan"))
            .env("DOCS_SKIPPED", &self.skipped)
            .env("DOCS_RAN", &self.ran)
            .output()
            .unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        if out.status.success() {
            Ok(text)
        } else {
            Err(text)
        }
    }
}

#[test]
fn every_documented_command_runs_as_written() {
    let sandbox = Sandbox::new();
    let (mut checked, mut failures) = (0, Vec::new());
    for file in doc_files() {
        let text = fs::read_to_string(&file).unwrap();
        let rel = file.strip_prefix(root()).unwrap().display().to_string();
        let mut cmds = Vec::new();
        for b in fenced_blocks(&text) {
            match b.info.as_str() {
                "sh" => cmds.extend(block_commands(&b)),
                // Untagged blocks are trees and tables, never commands.
                "" => assert!(
                    !b.lines.iter().any(|l| {
                        let t = l.trim_start();
                        ["mmcgan ", "cargo ", "python3 ", "target/"]
                            .iter()
                            .any(|p| t.starts_with(p))
                    }),
                    "{rel}:{}: a command in a block not tagged sh",
                    b.first_line
                ),
                other => panic!(
                    "{rel}:{}: code block tagged {other:?}: use sh",
                    b.first_line
                ),
            }
        }
        cmds.extend(inline_commands(&text));
        for (line, cmd) in cmds {
            checked += 1;
            if let Err(e) = sandbox.run(&cmd) {
                failures.push(format!("{rel}:{line}: {cmd}\n    {}", e.trim()));
            }
        }
    }
    let skipped = fs::read_to_string(&sandbox.skipped).unwrap_or_default();
    let ran = fs::read_to_string(&sandbox.ran).unwrap_or_default();
    eprintln!(
        "{checked} documented commands checked, {} of them run for real; skipped (need ROS 2): {}",
        ran.lines().count(),
        skipped.lines().count()
    );
    assert!(
        ran.lines().count() >= 4,
        "the README's predict, bag info and replay run for real: {ran}"
    );
    assert!(checked >= 30, "only {checked} commands found in the docs");
    assert!(
        failures.is_empty(),
        "{} documented commands fail:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn the_check_catches_a_broken_command() {
    // The stand-ins must not accept everything: a misspelt flag, a missing script, an
    // unknown parameter and a bad remap each fail.
    let sandbox = Sandbox::new();
    for bad in [
        "mmcgan predict --depht x.png",
        "cargo run --release -- nod",
        "python3 benches/reference/no_such_script.py",
        "cargo bench --bench no_such_bench",
        "mmcgan node --ros-args -p no_such_parameter:=1",
        "mmcgan node --ros-args -p max_frame_age_s:=-1",
        "mmcgan node --ros-args --params-file config/no_such_params.yaml",
        "mmcgan node --ros-args -r joint_states",
        "mmcgan node --ros-args -r joint_state:=/hsrb/joint_states",
        "mmcgan instruct hello --timeout 0",
        "mmcgan replay tests/bags/tour --remap no-separator",
        "mmcgan dataset stats out/paper --ros-args -r a:=b",
    ] {
        assert!(sandbox.run(bad).is_err(), "{bad} passed the check");
    }
    // The shipped parameters file reaches the node in any namespace.
    let given = |ros: &str| {
        let out = sandbox
            .run(&format!(
                "mmcgan node --ros-args {ros} --params-file config/params.yaml"
            ))
            .unwrap_or_else(|e| panic!("{ros}: {e}"));
        out.split("; ")
            .find_map(|p| p.strip_suffix(" parameter values given"))
            .unwrap_or_else(|| panic!("{out}"))
            .parse::<usize>()
            .unwrap()
    };
    let root_ns = given("");
    assert!(root_ns >= 11, "config/params.yaml gives {root_ns} values");
    assert_eq!(given("-r __ns:=/robot2"), root_ns);
}

#[test]
fn the_readme_is_a_front_door() {
    let readme = fs::read_to_string(root().join("README.md")).unwrap();
    assert!(
        readme.len() < 15_000,
        "README.md is {} bytes; details belong in docs/",
        readme.len()
    );
    // The order a newcomer needs: what it is, the two commands, the node, bags.
    let at = |h: &str| {
        readme
            .find(h)
            .unwrap_or_else(|| panic!("README has no {h:?}"))
    };
    assert!(at("## Two commands") < at("## The node"));
    assert!(at("## The node") < at("## Bags"));
    assert!(at("cargo run --release -- node") < at("## The node"));
}

#[test]
fn links_between_the_docs_resolve() {
    let mut broken = Vec::new();
    for file in doc_files() {
        let text = fs::read_to_string(&file).unwrap();
        let dir = file.parent().unwrap();
        for (i, line) in text.lines().enumerate() {
            let mut rest = line;
            while let Some(p) = rest.find("](") {
                let tail = &rest[p + 2..];
                let Some(end) = tail.find(')') else { break };
                let target = tail[..end].split('#').next().unwrap();
                if !target.is_empty() && !target.starts_with("http") && !dir.join(target).exists() {
                    broken.push(format!("{}:{}: {target}", file.display(), i + 1));
                }
                rest = &tail[end..];
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn the_readme_layout_matches_the_tree() {
    // "Where things are" lists each top folder; every folder of src/ must be there,
    // and everything it names must exist.
    let readme = fs::read_to_string(root().join("README.md")).unwrap();
    let start = readme
        .find("## Where things are")
        .expect("the layout section");
    let block = fenced_blocks(&readme[start..])
        .into_iter()
        .next()
        .expect("its tree");
    let mut named = BTreeSet::new();
    for line in &block.lines {
        let Some(first) = line.split_whitespace().next() else {
            continue;
        };
        if first.ends_with('/') && !line.starts_with(' ') {
            assert!(
                root().join(first).is_dir(),
                "the layout names {first}, which is not a folder"
            );
            named.insert(first.to_string());
        }
        for w in line.split([' ', ',', ';', '(', ')']) {
            if w.contains('/') && !w.starts_with("--") && w.ends_with(".rs") {
                assert!(
                    Path::new(&root()).join(w).exists() || root().join("src").join(w).exists(),
                    "the layout names {w}, which does not exist"
                );
            }
        }
    }
    for e in fs::read_dir(root().join("src")).unwrap() {
        let e = e.unwrap();
        if e.path().is_dir() {
            let name = format!("src/{}/", e.file_name().to_string_lossy());
            assert!(
                named.contains(&name),
                "the README layout does not list {name}"
            );
        }
    }
    for top in ["msg/", "models/", "config/", "tests/", "benches/", "docs/"] {
        assert!(named.contains(top), "the README layout does not list {top}");
    }
}
