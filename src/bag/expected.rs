//! What a scenario bag expects of the node: the rule's class of every area for every
//! instruction, carried in the bag's metadata (written by the generator's scenarios,
//! `dataset::scenario`), and how a replay's answers compare with it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::mcap_bag::BagInfo;
use crate::domain::class::Class;

/// metadata.yaml `custom_data` key of the expected classes (a JSON list of [`Expected`]).
pub const EXPECTED_KEY: &str = "mmcgan.expected";

/// The rule's class of each area for one instruction (the i-th on the instruction
/// topic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Expected {
    pub index: usize,
    pub log_time_ns: u64,
    pub instruction: String,
    pub context: String,
    /// Area id to class name (A1..A4), every area of the scenario.
    pub classes: BTreeMap<String, String>,
}

/// A bag's expected classes that cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("custom_data {EXPECTED_KEY}: {0}")]
pub struct ExpectedError(serde_json::Error);

/// Reads the expected classes a synthesised bag carries, if any.
pub fn expected_of(info: &BagInfo) -> Result<Option<Vec<Expected>>, ExpectedError> {
    match info.custom_data.get(EXPECTED_KEY) {
        None => Ok(None),
        Some(s) => serde_json::from_str(s).map(Some).map_err(ExpectedError),
    }
}

/// How the answers to a bag's instructions compare with its expected classes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Accuracy {
    /// Instructions answered that have expected classes.
    pub instructions: usize,
    /// (instruction, area) pairs scored by the node, and the pairs left unscored.
    pub scored: usize,
    pub unscored: usize,
    /// Scored pairs whose predicted class is the expected one, and those on the right
    /// side of A1+A2 against A3+A4 as the paper binarises (by the sum).
    pub correct: usize,
    pub correct_binary: usize,
    /// Row: expected A1..A4; column: predicted.
    pub confusion: [[usize; 4]; 4],
}

impl Accuracy {
    pub fn of(
        answers: &[crate::interfaces::msgs::TargetAreaLikelihoodArray],
        expected: &[Expected],
    ) -> Self {
        let mut a = Self::default();
        for (ans, exp) in answers.iter().zip(expected) {
            a.instructions += 1;
            a.unscored += ans.unscored.len();
            for s in &ans.areas {
                // An area the bag expects nothing of, or a class name that is none of
                // A1-A4, is no pair to score.
                let Some(want) = exp
                    .classes
                    .get(&s.area_id)
                    .and_then(|c| Class::from_name(c))
                    .map(Class::index)
                else {
                    continue;
                };
                let got = usize::from(s.predicted_class.clamp(1, 4)) - 1;
                a.scored += 1;
                a.confusion[want][got] += 1;
                a.correct += usize::from(want == got);
                // The side the node ranks by, p(A1)+p(A2), not the top class's.
                let suitable = crate::domain::class::suitable_by_sum(&s.probabilities);
                a.correct_binary += usize::from((want < 2) == suitable);
            }
        }
        a
    }

    pub fn line(&self) -> String {
        let pct = |n: usize| {
            if self.scored == 0 {
                0.0
            } else {
                100.0 * n as f64 / self.scored as f64
            }
        };
        format!(
            "accuracy against the expected classes: {:.1} % ({} of {} scored area(s) over {} instruction(s)), binarised {:.1} %, {} area(s) unscored",
            pct(self.correct),
            self.correct,
            self.scored,
            self.instructions,
            pct(self.correct_binary),
            self.unscored
        )
    }
}
