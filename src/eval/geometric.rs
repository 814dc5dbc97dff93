//! The geometric baseline scored on a data set's validation and test splits, and the
//! labelling rule on recorded facts (the `--oracle`s, which bound what a measurement
//! could reach), against the same (noisy) labels.

use rayon::prelude::*;
use serde::Serialize;

use crate::baseline::classify;
use crate::dataset::format::{Dataset, SampleRecord, Split};
use crate::domain::furniture::FurnitureKind;
use crate::error::{DatasetError, ModelError};
use crate::measure::measure;
use crate::train::pipeline::{self, Splitting, meta_of};

/// Why a sample could not be scored.
#[derive(Debug, thiserror::Error)]
pub enum ScoreError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("sample {0} records no free_square_in_view_m (synthesise the set again)")]
    NoFreeSquareInView(String),
}

/// Accuracy of the baseline on one split.
#[derive(Debug, Clone, Serialize)]
pub struct SplitResult {
    pub split: String,
    pub samples: usize,
    pub accuracy: f64,
    pub binarised: f64,
    /// Rows true A1..A4, columns predicted.
    pub confusion: [[usize; 4]; 4],
    /// Per furniture kind in view.
    pub per_kind: Vec<KindResult>,
}

/// Accuracy on the samples of one furniture kind in view.
#[derive(Debug, Clone, Serialize)]
pub struct KindResult {
    pub kind: String,
    pub samples: usize,
    pub accuracy: f64,
}

/// Which recorded facts `--oracle` hands the rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Oracle {
    TrueFacts,
    InViewFree,
    InViewOccupied,
    MeasuredFree,
}

impl Oracle {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "true-facts" => Some(Self::TrueFacts),
            "in-view-free" => Some(Self::InViewFree),
            "in-view-occupied" => Some(Self::InViewOccupied),
            "measured-free" => Some(Self::MeasuredFree),
            _ => None,
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Self::TrueFacts => "the rule on the true facts",
            Self::InViewFree => "the rule on the frame's free square (unseen free)",
            Self::InViewOccupied => "the rule on the frame's free square (unseen occupied)",
            Self::MeasuredFree => "the rule on the true facts but the measured free square",
        }
    }

    /// The rule's class of one sample with this oracle's facts.
    fn class(self, ds: &Dataset, r: &SampleRecord) -> Result<usize, ScoreError> {
        let mut f = r.rule_facts();
        if self == Self::MeasuredFree {
            let frame = ds.load_depth(r)?.to_metres();
            f.free_square_m = measure(&frame, meta_of(r), &pipeline::area_map(ds, r)?).free_open_m;
        } else if self != Self::TrueFacts {
            let [occupied, free] = r
                .facts
                .free_square_in_view_m
                .ok_or_else(|| ScoreError::NoFreeSquareInView(r.id.clone()))?;
            f.free_square_m = if self == Self::InViewFree {
                free
            } else {
                occupied
            };
        }
        Ok(crate::domain::rule::rule(&f).class.index())
    }
}

/// The baseline on the validation and test splits of `ds`.
pub fn evaluate(ds: &Dataset, splitting: Splitting) -> Result<Vec<SplitResult>, ScoreError> {
    score_splits(ds, splitting, |r| {
        let map = pipeline::area_map(ds, r)?;
        let frame = ds.load_depth(r)?.to_metres();
        let v = classify(&frame, meta_of(r), &map, &r.instruction, &r.context);
        Ok(v.class.index())
    })
}

/// The labeling rule on recorded facts, on the same splits and against the same
/// (noisy) labels as [`evaluate`].
pub fn evaluate_oracle(
    ds: &Dataset,
    splitting: Splitting,
    oracle: Oracle,
) -> Result<Vec<SplitResult>, ScoreError> {
    score_splits(ds, splitting, |r| oracle.class(ds, r))
}

fn score_splits(
    ds: &Dataset,
    splitting: Splitting,
    predict: impl Fn(&SampleRecord) -> Result<usize, ScoreError> + Sync,
) -> Result<Vec<SplitResult>, ScoreError> {
    let mut out = Vec::new();
    for (split, name) in [(Split::Valid, "valid"), (Split::Test, "test")] {
        let idx = pipeline::indices(ds, splitting, split);
        let preds: Vec<Result<(usize, usize), ScoreError>> = idx
            .par_iter()
            .map(|&i| {
                let r = &ds.samples[i];
                Ok((r.label.index(), predict(r)?))
            })
            .collect();
        let mut confusion = [[0usize; 4]; 4];
        let mut kinds = [(0usize, 0usize); FurnitureKind::ALL.len()];
        for (p, &i) in preds.into_iter().zip(&idx) {
            let (t, q) = p?;
            confusion[t][q] += 1;
            let k = FurnitureKind::ALL
                .iter()
                .position(|k| *k == ds.samples[i].furniture)
                .unwrap_or(0);
            kinds[k].0 += 1;
            kinds[k].1 += usize::from(t == q);
        }
        let per_kind = FurnitureKind::ALL
            .iter()
            .zip(kinds)
            .filter(|(_, (n, _))| *n > 0)
            .map(|(k, (n, right))| KindResult {
                kind: k.name().to_string(),
                samples: n,
                accuracy: right as f64 / n as f64,
            })
            .collect();
        let n: usize = confusion.iter().flatten().sum();
        let right: usize = (0..4).map(|i| confusion[i][i]).sum();
        let bin: usize = (0..4)
            .flat_map(|t| (0..4).map(move |q| (t, q)))
            .filter(|(t, q)| (*t < 2) == (*q < 2))
            .map(|(t, q)| confusion[t][q])
            .sum();
        out.push(SplitResult {
            split: name.to_string(),
            samples: n,
            accuracy: right as f64 / n.max(1) as f64,
            binarised: bin as f64 / n.max(1) as f64,
            confusion,
            per_kind,
        });
    }
    Ok(out)
}
