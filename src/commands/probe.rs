//! `mmcgan probe`: linear probes of the feature blocks on a data set.

use anyhow::Context;

use mmcgan::dataset::format::Dataset;
use mmcgan::eval::probe::{self, probe_features, real_probe};
use mmcgan::model::predictor::{EXTRACTOR_FILE, PVDM_FILE};
use mmcgan::text::pvdm::Pvdm;
use mmcgan::train::pipeline::{self, Splitting};
use mmcgan::train::reference::extractor::Extractor;

use crate::cli::ProbeArgs;

pub fn run(a: ProbeArgs) -> anyhow::Result<()> {
    let splitting = Splitting::parse(&a.splitting).with_context(|| {
        format!(
            "unknown --splitting '{}' (standard or unseen-areas)",
            a.splitting
        )
    })?;
    let ds = Dataset::open(&a.data).with_context(|| format!("reading {}", a.data.display()))?;
    let pvdm_path = a.models.join(PVDM_FILE);
    let mut pvdm =
        Pvdm::load(&pvdm_path).with_context(|| format!("loading {}", pvdm_path.display()))?;
    if let Some(n) = a.infer_epochs {
        pvdm.config.infer_epochs = n;
    }
    let e_path = a.models.join(EXTRACTOR_FILE);
    let e = Extractor::load(&e_path).with_context(|| format!("loading {}", e_path.display()))?;
    let visual =
        pipeline::visual_inputs(&ds, &e.config).context("preprocessing the depth images")?;
    let sv = pipeline::sentence_vectors(&pvdm, &ds);
    // The raw blocks [PV-DM(instruction), PV-DM(context), E's x_v], whatever these
    // models' D takes (language heads, map features): the probes measure PV-DM and E,
    // and x_real_learners.py fits the heads itself and reads the map features from
    // `mmcgan geometric --map-features-out`.
    let f = pipeline::features(&sv, None, None, false, &e, &ds, &visual, splitting)?;
    if let Some(path) = &a.features_out {
        write_features(path, &ds, &f, sv.dim)?;
    }
    let mut results = probe_features(&ds, &f.x, f.layout, sv.dim, splitting);
    print!("{}", probe::table(&results));
    if let Some(path) = &a.real {
        let real = mmcgan::text::real::read_alfred(path)
            .with_context(|| format!("reading {}", path.display()))?;
        let r = real_probe(&pvdm, &real);
        println!(
            "real held-out sentences ({}): {} goals and {} steps; tokens known {:.1} % of goals' {}, {:.1} % of steps' {}",
            path.display(),
            real.held_out_goals.len(),
            real.held_out_steps.len(),
            100.0 * r.goal_coverage.0 as f64 / r.goal_coverage.1.max(1) as f64,
            r.goal_coverage.1,
            100.0 * r.step_coverage.0 as f64 / r.step_coverage.1.max(1) as f64,
            r.step_coverage.1
        );
        print!("{}", probe::table(std::slice::from_ref(&r.furniture)));
        results.push(r.furniture);
    }
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&results)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// x_real rows and what belongs to them, for learners outside the product.
fn write_features(
    path: &std::path::Path,
    ds: &Dataset,
    f: &mmcgan::train::gan::FeatureSet,
    sv_dim: usize,
) -> anyhow::Result<()> {
    let with = |ext: &str| {
        let mut p = path.as_os_str().to_owned();
        p.push(ext);
        std::path::PathBuf::from(p)
    };
    let bytes: Vec<u8> = f.x.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(with(".f32"), bytes)
        .with_context(|| format!("writing {}", with(".f32").display()))?;
    let meta = serde_json::json!({
        "rows": ds.samples.len(),
        "columns": f.layout.width(),
        "layout": [f.layout.instruction, f.layout.context, f.layout.visual],
        "block": sv_dim,
        "labels": f.y,
        "ids": ds.samples.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(),
        "train": f.train,
        "valid": f.valid,
        "test": f.test,
    });
    std::fs::write(with(".json"), serde_json::to_string(&meta)?)
        .with_context(|| format!("writing {}", with(".json").display()))?;
    Ok(())
}
