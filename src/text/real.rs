//! Real human instructions for the sentence model (issue 11): the ALFRED annotations
//! of `../shared/data/instructions/alfred/` (people writing household pick-and-place
//! goals and the steps to reach them), read by path and never copied here.
//!
//! ALFRED's own `train` split goes into the PV-DM corpus; its `valid_*` and `tests_*`
//! splits are held out, so coverage and probes are measured on sentences the model
//! never trained on (ALFRED's unseen splits come from rooms absent from training).

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::error::TextError;

/// Real sentences, split.
#[derive(Debug, Clone, PartialEq)]
pub struct RealSentences {
    pub path: PathBuf,
    /// sha256 of the file as read (compressed bytes for `.gz`).
    pub sha256: String,
    /// Goals and steps of ALFRED's training split.
    pub train: Vec<String>,
    /// Goals of the held-out splits (one per annotation).
    pub held_out_goals: Vec<String>,
    /// Their steps.
    pub held_out_steps: Vec<String>,
    /// Goals of the training split (a subset of `train`), for probes.
    pub train_goals: Vec<String>,
}

/// Reads an ALFRED TSV (`alfred_goals.tsv`, or `alfred_goals_and_steps.tsv.gz` with
/// the `high_descs` column of " || "-separated steps).
pub fn read_alfred(path: &Path) -> Result<RealSentences, TextError> {
    let io = |e| TextError::Io {
        path: path.to_path_buf(),
        error: e,
    };
    let bad = |message: String| TextError::BadCorpus {
        path: path.to_path_buf(),
        message,
    };
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(io)?;
    let sha256: String = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    let text: Box<dyn BufRead> = if path.extension().is_some_and(|e| e == "gz") {
        Box::new(BufReader::new(flate2::read::GzDecoder::new(&bytes[..])))
    } else {
        Box::new(BufReader::new(&bytes[..]))
    };
    let mut lines = text.lines();
    let header = lines
        .next()
        .ok_or_else(|| bad("empty file".into()))?
        .map_err(io)?;
    let cols: Vec<&str> = header.split('\t').collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let (split_col, goal_col) = match (col("split"), col("task_desc")) {
        (Some(s), Some(g)) => (s, g),
        _ => {
            return Err(bad(
                "no 'split' and 'task_desc' columns in the header".into()
            ));
        }
    };
    let steps_col = col("high_descs( || separated)").or_else(|| col("high_descs"));
    let mut out = RealSentences {
        path: path.to_path_buf(),
        sha256,
        train: Vec::new(),
        held_out_goals: Vec::new(),
        held_out_steps: Vec::new(),
        train_goals: Vec::new(),
    };
    for (n, line) in lines.enumerate() {
        let line = line.map_err(io)?;
        let f: Vec<&str> = line.split('\t').collect();
        let (Some(split), Some(goal)) = (f.get(split_col), f.get(goal_col)) else {
            return Err(bad(format!("line {} has {} columns", n + 2, f.len())));
        };
        let goal = goal.trim();
        let steps: Vec<String> = steps_col
            .and_then(|c| f.get(c))
            .map(|s| {
                s.split(" || ")
                    .map(str::trim)
                    .filter(|x| !x.is_empty())
                    .map(str::to_string)
                    .collect()
            })
            .unwrap_or_default();
        if *split == "train" {
            if !goal.is_empty() {
                out.train.push(goal.to_string());
                out.train_goals.push(goal.to_string());
            }
            out.train.extend(steps);
        } else {
            if !goal.is_empty() {
                out.held_out_goals.push(goal.to_string());
            }
            out.held_out_steps.extend(steps);
        }
    }
    if out.train.is_empty() || out.held_out_goals.is_empty() {
        return Err(bad(
            "no sentences of the train split, or none held out".into()
        ));
    }
    Ok(out)
}

/// `grammar` with `real` spread evenly through it (PV-DM's learning rate decays over
/// the corpus, so appended sentences would be learnt at the end's small rate only).
pub fn interleave(grammar: Vec<String>, real: &[String]) -> Vec<String> {
    if real.is_empty() {
        return grammar;
    }
    let total = grammar.len() + real.len();
    let mut out = Vec::with_capacity(total);
    let mut g = grammar.into_iter();
    let mut r = real.iter();
    let mut taken_real = 0usize;
    for i in 0..total {
        // Real sentence k goes to position about k * total / real.len().
        if taken_real < real.len()
            && i * real.len() >= taken_real * total
            && let Some(s) = r.next()
        {
            out.push(s.clone());
            taken_real += 1;
            continue;
        }
        if let Some(s) = g.next() {
            out.push(s);
        } else if let Some(s) = r.next() {
            out.push(s.clone());
        }
    }
    out
}

/// Share of the tokens of `sentences` that `known` accepts.
pub fn token_coverage(sentences: &[String], known: impl Fn(&str) -> bool) -> (usize, usize) {
    let (mut k, mut n) = (0, 0);
    for s in sentences {
        for t in super::vocab::tokens(s) {
            n += 1;
            if known(&t) {
                k += 1;
            }
        }
    }
    (k, n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interleave_spreads_evenly_and_keeps_everything() {
        let g: Vec<String> = (0..10).map(|i| format!("g{i}")).collect();
        let r: Vec<String> = (0..3).map(|i| format!("r{i}")).collect();
        let out = interleave(g, &r);
        assert_eq!(out.len(), 13);
        let pos: Vec<usize> = out
            .iter()
            .enumerate()
            .filter(|(_, s)| s.starts_with('r'))
            .map(|(i, _)| i)
            .collect();
        assert_eq!(pos.len(), 3);
        assert!(pos[1] >= 3 && pos[2] >= 7, "{pos:?}");
    }

    #[test]
    fn reads_a_small_alfred_file_and_refuses_a_bad_one() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.tsv");
        std::fs::write(
            &p,
            "split\ttask_desc\thigh_descs\ntrain\tPut a mug on the desk.\tgo to the desk || put the mug down\nvalid_seen\tPlace the cup in the drawer.\topen the drawer\n",
        )
        .unwrap();
        let r = read_alfred(&p).unwrap();
        assert_eq!(r.train.len(), 3);
        assert_eq!(r.held_out_goals, vec!["Place the cup in the drawer."]);
        assert_eq!(r.held_out_steps, vec!["open the drawer"]);
        std::fs::write(&p, "a\tb\n1\t2\n").unwrap();
        assert!(matches!(read_alfred(&p), Err(TextError::BadCorpus { .. })));
    }
}
