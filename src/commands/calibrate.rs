//! `mmcgan calibrate`: calibration (temperature, class bias) of an existing model directory.

use anyhow::{Context, bail};

use super::front::{RELIABILITY_PNG, calibrate_into, calibration_summary};
use crate::cli::ModelCalibrateArgs;
use mmcgan::dataset::format::Dataset;
use mmcgan::model::predictor::{MANIFEST, MANIFEST_VERSION, Predictor};
use mmcgan::train::gan::FeatureSet;
use mmcgan::train::pipeline::{self, Splitting};

/// x_real of every sample of `ds` as the predictor's own PV-DM, heads, map and rule
/// features and E make it (what `mmcgan train` made for its D), split by `splitting`.
pub fn predictor_features(
    p: &Predictor,
    ds: &Dataset,
    splitting: Splitting,
) -> anyhow::Result<FeatureSet> {
    let visual = pipeline::visual_inputs(ds, &p.extractor.config)?;
    let sv = pipeline::sentence_vectors(&p.pvdm, ds);
    let maps = if p.needs_map() {
        Some(pipeline::map_rows(ds)?)
    } else {
        None
    };
    Ok(pipeline::features(
        &sv,
        p.heads.as_ref(),
        maps.as_deref(),
        p.manifest.rule_features,
        &p.extractor,
        ds,
        &visual,
        splitting,
    )?)
}

pub fn run(a: ModelCalibrateArgs) -> anyhow::Result<()> {
    let p =
        Predictor::load(&a.models).with_context(|| format!("loading {}", a.models.display()))?;
    let ds = Dataset::open(&a.data).with_context(|| format!("reading {}", a.data.display()))?;
    let want = &p.manifest.dataset;
    if ds.manifest.samples_sha256 != want.samples_sha256 {
        bail!(
            "{} is not the data set the models were trained on (its samples.jsonl sha256 {} differs from the manifest's {})",
            a.data.display(),
            ds.manifest.samples_sha256,
            want.samples_sha256
        );
    }
    let splitting = Splitting::parse(&want.splitting)
        .with_context(|| format!("the manifest's splitting {:?} is unknown", want.splitting))?;
    let f = predictor_features(&p, &ds, splitting)?;
    let c = calibrate_into(&a.models, &p.discriminator, &f)?;
    let mut manifest = p.manifest.clone();
    manifest.calibration = Some(c);
    // The bias is a version 2 field: a reader of version 1 must refuse it, not drop it.
    manifest.format_version = MANIFEST_VERSION;
    // Written beside and renamed over, so an interrupted run leaves the old manifest.
    let path = a.models.join(MANIFEST);
    let tmp = a
        .models
        .join(format!(".{MANIFEST}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, serde_json::to_string_pretty(&manifest)? + "\n")
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("replacing {}", path.display()))?;
    println!(
        "{}; wrote {} and {}",
        calibration_summary(&c),
        path.display(),
        a.models.join(RELIABILITY_PNG).display()
    );
    Ok(())
}
