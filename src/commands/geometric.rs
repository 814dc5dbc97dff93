//! `mmcgan geometric`: the geometric baseline on a data set.

use anyhow::Context;
use rayon::prelude::*;

use mmcgan::baseline::classify;
use mmcgan::dataset::format::{Dataset, SampleRecord};
use mmcgan::depth::Metres;
use mmcgan::domain::furniture::FurnitureKind;
use mmcgan::eval::geometric::{Oracle, evaluate, evaluate_oracle};
use mmcgan::measure::{map_features, plane_features};
use mmcgan::train::pipeline::{self, Splitting, meta_of};

use crate::cli::GeometricArgs;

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
