//! The protocol's journal (`trials.jsonl`): a header naming the models, data, seed and
//! training loop, then one line per finished trial (and per extractor trained for a
//! splitting), appended as each finishes. An interrupted run loses only the trials in
//! flight, and a resumed one runs only what is missing; a journal written for other
//! models or on another measurement grid is refused, not guessed at.

use std::collections::HashMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::measure::{CELL_M, GRID_STRIDE_PX};
use crate::train::gan::{TrialResult, TrialSpec};

/// The journal's file name in the report directory.
pub const JOURNAL: &str = "trials.jsonl";

/// Why a journal cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Written before journals recorded the measurement grid: its trials may have
    /// been measured on 2 cm cells or every second pixel, and the extractor's digest
    /// cannot tell.
    #[error(
        "{} was written before journals recorded the measurement grid, so its trials may have been measured on another one (this build: {} cm cells at a pixel stride of {}); run without --resume or with another --out",
        path.display(), 100.0 * CELL_M, GRID_STRIDE_PX
    )]
    NoGrid { path: PathBuf },
    #[error(
        "{} was written for other models, data, seed or training loop ({recorded}, now {header}); run without --resume or with another --out",
        path.display()
    )]
    OtherHeader {
        path: PathBuf,
        recorded: serde_json::Value,
        header: serde_json::Value,
    },
    #[error("{0}: the journal's lock was poisoned by a failed trial")]
    Poisoned(PathBuf),
}

/// A journal open for appending, with what it already holds.
pub struct Journal {
    path: PathBuf,
    /// Finished trials by [`key`].
    pub done: HashMap<String, TrialResult>,
    /// The extractor record of each splitting that trained its own.
    pub extractors: HashMap<String, serde_json::Value>,
    /// Lines that were not JSON (a write cut by an interruption), by number.
    pub skipped_lines: Vec<usize>,
    /// Whether an existing journal was read back (`resume` and one was there).
    pub resumed: bool,
    file: Mutex<std::fs::File>,
}

/// A trial's identity in the journal: splitting, method, inputs, structure, seed and
/// the epochs it was trained for.
pub fn key(splitting: &str, epochs: usize, spec: &TrialSpec) -> String {
    format!(
        "{splitting}/{}/{}/{}/{}/{epochs}",
        spec.method.name(),
        spec.inputs.name(),
        spec.structure,
        spec.seed
    )
}

impl Journal {
    /// The journal in `dir`: with `resume` and a journal there, what it holds (its
    /// header must be `header`); otherwise a new one holding `header` alone.
    pub fn open(
        dir: &Path,
        resume: bool,
        header: &serde_json::Value,
    ) -> Result<Self, JournalError> {
        let path = dir.join(JOURNAL);
        let io = |error| JournalError::Io {
            path: path.clone(),
            error,
        };
        let mut done = HashMap::new();
        let mut extractors = HashMap::new();
        let mut skipped_lines = Vec::new();
        let resumed = resume && path.exists();
        if resumed {
            let text = std::fs::read_to_string(&path).map_err(io)?;
            for (i, line) in text.lines().enumerate() {
                // A line cut by an interrupted write is the only damage expected.
                let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                    skipped_lines.push(i + 1);
                    continue;
                };
                if let Some(h) = v.get("header") {
                    if h.get("map_cell_m").is_none() {
                        return Err(JournalError::NoGrid { path });
                    }
                    if h != header {
                        return Err(JournalError::OtherHeader {
                            path,
                            recorded: h.clone(),
                            header: header.clone(),
                        });
                    }
                    continue;
                }
                let splitting = v["splitting"].as_str().unwrap_or("").to_string();
                if let Some(e) = v.get("extractor") {
                    extractors.insert(splitting, e.clone());
                    continue;
                }
                let epochs = v["epochs"].as_u64().unwrap_or(0) as usize;
                if let Ok(t) = serde_json::from_value::<TrialResult>(v["trial"].clone()) {
                    let spec = TrialSpec {
                        method: t.method,
                        inputs: t.inputs,
                        structure: t.structure,
                        seed: t.seed,
                    };
                    done.insert(key(&splitting, epochs, &spec), t);
                }
            }
        } else {
            std::fs::write(
                &path,
                format!("{}\n", serde_json::json!({ "header": header })),
            )
            .map_err(io)?;
        }
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(io)?;
        Ok(Self {
            path,
            done,
            extractors,
            skipped_lines,
            resumed,
            file: Mutex::new(file),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one line at once (trials finish on several threads).
    pub fn append(&self, value: &serde_json::Value) -> Result<(), JournalError> {
        let mut f = self
            .file
            .lock()
            .map_err(|_| JournalError::Poisoned(self.path.clone()))?;
        let io = |error| JournalError::Io {
            path: self.path.clone(),
            error,
        };
        writeln!(f, "{value}").map_err(io)?;
        f.flush().map_err(io)
    }

    /// Appends a finished trial of `splitting`, trained for `epochs`.
    pub fn append_trial(
        &self,
        splitting: &str,
        epochs: usize,
        trial: &TrialResult,
    ) -> Result<(), JournalError> {
        self.append(&serde_json::json!({
            "splitting": splitting,
            "epochs": epochs,
            "trial": trial,
        }))
    }

    /// Appends the record of the extractor `splitting` trained.
    pub fn append_extractor(
        &self,
        splitting: &str,
        part: &serde_json::Value,
    ) -> Result<(), JournalError> {
        self.append(&serde_json::json!({"splitting": splitting, "extractor": part}))
    }

    /// How many of `specs` the journal has no result for.
    pub fn missing(&self, splitting: &str, epochs: usize, specs: &[TrialSpec]) -> usize {
        specs
            .iter()
            .filter(|s| !self.done.contains_key(&key(splitting, epochs, s)))
            .count()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::discriminator::{Inputs, Method};

    pub(crate) fn trial(seed: u64) -> TrialResult {
        TrialResult {
            method: Method::Cgan,
            inputs: Inputs::ICV,
            structure: 4,
            seed,
            epochs: Vec::new(),
            best_epoch: 3,
            valid_acc: 0.75,
            test_acc: 0.7,
            confusion: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            binary: None,
            failure: None,
            seconds: 1.5,
        }
    }

    fn spec(t: &TrialResult) -> TrialSpec {
        TrialSpec {
            method: t.method,
            inputs: t.inputs,
            structure: t.structure,
            seed: t.seed,
        }
    }

    fn header() -> serde_json::Value {
        serde_json::json!({"dataset": "abc", "seed": 1, "map_cell_m": CELL_M})
    }

    #[test]
    fn a_resumed_journal_holds_what_was_appended_and_skips_a_cut_line() {
        let dir = tempfile::tempdir().unwrap();
        let j = Journal::open(dir.path(), false, &header()).unwrap();
        let (a, b) = (trial(1), trial(2));
        j.append_trial("standard", 100, &a).unwrap();
        j.append_trial("standard", 100, &b).unwrap();
        j.append_extractor("unseen-areas", &serde_json::json!({"valid_acc": 0.5}))
            .unwrap();
        drop(j);
        // An interrupted write leaves half a line.
        let path = dir.path().join(JOURNAL);
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("{\"splitting\": \"standard\", \"epo");
        std::fs::write(&path, text).unwrap();
        let j = Journal::open(dir.path(), true, &header()).unwrap();
        assert_eq!(j.done.len(), 2);
        assert_eq!(j.done[&key("standard", 100, &spec(&a))], a);
        assert_eq!(j.skipped_lines, vec![5]);
        assert!(j.resumed);
        assert_eq!(j.extractors["unseen-areas"]["valid_acc"], 0.5);
        let specs = [spec(&a), spec(&b), spec(&trial(3))];
        assert_eq!(j.missing("standard", 100, &specs), 1);
        // Another number of epochs is another trial.
        assert_eq!(j.missing("standard", 150, &specs), 3);
        // Without --resume the journal starts again from its header.
        let j = Journal::open(dir.path(), false, &header()).unwrap();
        assert!(j.done.is_empty());
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 1);
    }

    #[test]
    fn a_journal_of_other_models_or_without_the_grid_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        drop(Journal::open(dir.path(), false, &header()).unwrap());
        let other = serde_json::json!({"dataset": "xyz", "seed": 1, "map_cell_m": CELL_M});
        let e = Journal::open(dir.path(), true, &other).err().unwrap();
        assert!(matches!(e, JournalError::OtherHeader { .. }), "{e}");
        assert!(e.to_string().contains("other models, data, seed"), "{e}");
        let old = serde_json::json!({"dataset": "abc", "seed": 1});
        drop(Journal::open(dir.path(), false, &old).unwrap());
        let e = Journal::open(dir.path(), true, &old).err().unwrap();
        assert!(matches!(e, JournalError::NoGrid { .. }), "{e}");
        assert!(e.to_string().contains("measurement grid"), "{e}");
    }
}
