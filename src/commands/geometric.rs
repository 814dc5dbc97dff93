//! `mmcgan geometric`: the geometric baseline on a data set.

use anyhow::Context;
use rayon::prelude::*;
use serde::Serialize;

use mmcgan::baseline::classify;
use mmcgan::dataset::format::{Dataset, SampleRecord, Split};
use mmcgan::depth::Metres;
use mmcgan::domain::furniture::FurnitureKind;
use mmcgan::measure::{map_features, measure, plane_features};
use mmcgan::train::pipeline::{self, Splitting, meta_of};

use crate::cli::GeometricArgs;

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

pub fn run(a: GeometricArgs) -> anyhow::Result<()> {
    let splitting = Splitting::parse(&a.splitting).with_context(|| {
        format!(
            "unknown --splitting '{}' (standard or unseen-areas)",
            a.splitting
        )
    })?;
    let oracle = a
        .oracle
        .as_deref()
        .map(|o| {
            Oracle::parse(o).with_context(|| {
                format!(
                    "unknown --oracle '{o}' (true-facts, in-view-free, in-view-occupied or measured-free)"
                )
            })
        })
        .transpose()?;
    let ds = Dataset::open(&a.data).with_context(|| format!("reading {}", a.data.display()))?;
    let results = match oracle {
        None => evaluate(&ds, splitting)?,
        Some(o) => evaluate_oracle(&ds, splitting, o)?,
    };
    let what = oracle.map_or("geometric baseline", Oracle::describe);
    for r in &results {
        println!(
            "{what}, {} ({} samples): 4-class {:.1} %, binarised {:.1} %, confusion {:?}",
            r.split,
            r.samples,
            100.0 * r.accuracy,
            100.0 * r.binarised,
            r.confusion
        );
        let kinds: Vec<String> = r
            .per_kind
            .iter()
            .map(|k| format!("{} {:.1} % of {}", k.kind, 100.0 * k.accuracy, k.samples))
            .collect();
        println!("  per kind in view: {}", kinds.join(", "));
    }
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&results)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &a.plane_features_out {
        write_per_sample(&ds, path, |frame, r| {
            Ok(plane_features(frame, meta_of(r)).to_vec())
        })?;
    }
    if let Some(path) = &a.map_features_out {
        write_per_sample(&ds, path, |frame, r| {
            Ok(map_features(frame, meta_of(r), &pipeline::area_map(&ds, r)?).to_vec())
        })?;
    }
    if let Some(path) = &a.verdicts_out {
        let kind = |k: Option<FurnitureKind>| {
            k.and_then(|k| FurnitureKind::ALL.iter().position(|x| *x == k))
                .map_or(-1.0, |i| i as f32)
        };
        write_per_sample(&ds, path, |frame, r| {
            let map = pipeline::area_map(&ds, r)?;
            let v = classify(frame, meta_of(r), &map, &r.instruction, &r.context);
            Ok(vec![
                v.class.index() as f32,
                v.free_square_m as f32,
                v.visible_fraction as f32,
                v.object.map_or(-1.0, |i| i as f32),
                kind(v.named),
                kind(v.source),
            ])
        })?;
    }
    Ok(())
}

/// A CSV of every sample: its id, then what `values` makes of its depth frame.
fn write_per_sample(
    ds: &Dataset,
    path: &std::path::Path,
    values: impl Fn(&Metres, &SampleRecord) -> anyhow::Result<Vec<f32>> + Sync,
) -> anyhow::Result<()> {
    let rows: Vec<anyhow::Result<String>> = ds
        .samples
        .par_iter()
        .map(|r| {
            let frame = ds
                .load_depth(r)
                .with_context(|| format!("sample {}", r.id))?
                .to_metres();
            let v: Vec<String> = values(&frame, r)?
                .iter()
                .map(|v| format!("{v:.4}"))
                .collect();
            Ok(format!("{},{}\n", r.id, v.join(",")))
        })
        .collect();
    let mut csv = String::new();
    for row in rows {
        csv.push_str(&row?);
    }
    std::fs::write(path, csv).with_context(|| format!("writing {}", path.display()))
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

    fn describe(self) -> &'static str {
        match self {
            Self::TrueFacts => "the rule on the true facts",
            Self::InViewFree => "the rule on the frame's free square (unseen free)",
            Self::InViewOccupied => "the rule on the frame's free square (unseen occupied)",
            Self::MeasuredFree => "the rule on the true facts but the measured free square",
        }
    }

    /// The rule's class of one sample with this oracle's facts.
    fn class(self, ds: &Dataset, r: &SampleRecord) -> anyhow::Result<usize> {
        let mut f = r.rule_facts();
        if self == Self::MeasuredFree {
            let frame = ds.load_depth(r)?.to_metres();
            f.free_square_m = measure(&frame, meta_of(r), &pipeline::area_map(ds, r)?).free_open_m;
        } else if self != Self::TrueFacts {
            let [occupied, free] = r.facts.free_square_in_view_m.with_context(|| {
                format!(
                    "sample {} records no free_square_in_view_m (synthesise the set again)",
                    r.id
                )
            })?;
            f.free_square_m = if self == Self::InViewFree {
                free
            } else {
                occupied
            };
        }
        Ok(mmcgan::domain::rule::rule(&f).class.index())
    }
}

/// The baseline on the validation and test splits of `ds`.
pub fn evaluate(ds: &Dataset, splitting: Splitting) -> anyhow::Result<Vec<SplitResult>> {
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
) -> anyhow::Result<Vec<SplitResult>> {
    score_splits(ds, splitting, |r| oracle.class(ds, r))
}

fn score_splits(
    ds: &Dataset,
    splitting: Splitting,
    predict: impl Fn(&SampleRecord) -> anyhow::Result<usize> + Sync,
) -> anyhow::Result<Vec<SplitResult>> {
    let mut out = Vec::new();
    for (split, name) in [(Split::Valid, "valid"), (Split::Test, "test")] {
        let idx = pipeline::indices(ds, splitting, split);
        let preds: Vec<anyhow::Result<(usize, usize)>> = idx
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
