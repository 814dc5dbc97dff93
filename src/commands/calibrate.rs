//! `mmcgan calibrate`: calibration (temperature, class bias) of an existing model directory.

use anyhow::{Context, bail};

use mmcgan::dataset::format::Dataset;
use mmcgan::model::predictor::{EXTRACTOR_FILE, MANIFEST, MANIFEST_VERSION, Predictor};
use mmcgan::train::gan::FeatureSet;
use mmcgan::train::pipeline::{self, Splitting};
use mmcgan::train::reference::extractor::Extractor;
use mmcgan::train::reference::gan::Discriminator;

use super::front::{RELIABILITY_PNG, calibrate_into, calibration_summary};
use crate::cli::ModelCalibrateArgs;

/// A loaded model directory's E and D on candle: the training path, on which `mmcgan
/// train` made D's features and fitted the shipped calibration (the plain forwards
/// the node answers with agree with it to float rounding, not bit for bit).
pub struct Reference {
    pub extractor: Extractor,
    pub discriminator: Discriminator,
}

impl Reference {
    pub fn load(p: &Predictor) -> anyhow::Result<Self> {
        let (e, d) = (p.dir.join(EXTRACTOR_FILE), p.dir.join(&p.chosen.file));
        Ok(Self {
            extractor: Extractor::load(&e).with_context(|| format!("loading {}", e.display()))?,
            discriminator: Discriminator::load(&d)
                .with_context(|| format!("loading {}", d.display()))?,
        })
    }
}

/// x_real of every sample of `ds` as the predictor's own PV-DM, heads, map and rule
/// features and E make it (what `mmcgan train` made for its D), split by `splitting`.
pub fn predictor_features(
    p: &Predictor,
    e: &Extractor,
    ds: &Dataset,
    splitting: Splitting,
) -> anyhow::Result<FeatureSet> {
    let visual = pipeline::visual_inputs(ds, &e.config)?;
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
        e,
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
    let r = Reference::load(&p)?;
    let f = predictor_features(&p, &r.extractor, &ds, splitting)?;
    let c = calibrate_into(&a.models, RELIABILITY_PNG, &r.discriminator, &f)?;
    let mut manifest = p.manifest.clone();
    manifest.calibration = Some(c);
    // The paired comparisons were made with the default's earlier calibration (its
    // class bias can move the top class): dropped, not left to mislead.
    let stale = manifest
        .alternatives
        .iter_mut()
        .filter_map(|a| a.default_minus_this.take())
        .count();
    if stale > 0 {
        eprintln!(
            "note: {stale} paired comparison(s) with the alternative Ds were made under the old calibration and are removed from the manifest; `mmcgan train` makes them again"
        );
    }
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
