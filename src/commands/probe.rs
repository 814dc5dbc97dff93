//! `mmcgan probe`: linear probes of the feature blocks on a data set.

use anyhow::Context;

use crate::cli::ProbeArgs;
use mmcgan::dataset::format::{Dataset, Split};
use mmcgan::model::extractor::Extractor;
use mmcgan::model::pipeline::{self, Splitting};
use mmcgan::model::predictor::{EXTRACTOR_FILE, PVDM_FILE};
use mmcgan::model::probe::{self, Block, Target};
use mmcgan::text::pvdm::Pvdm;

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
    let f = pipeline::features(&pvdm, &e, &ds, &visual, splitting)?;
    let results = probe_features(&ds, &f.x, f.block, splitting);
    print!("{}", probe::table(&results));
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&results)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Every probe of [`Target::ALL`] over x_real rows `[x_inst, x_c, x_v]` of `block`
/// dimensions each.
pub fn probe_features(
    ds: &Dataset,
    x: &[f32],
    block: usize,
    splitting: Splitting,
) -> Vec<probe::ProbeResult> {
    let train = pipeline::indices(ds, splitting, Split::Train);
    let test = pipeline::indices(ds, splitting, Split::Test);
    Target::ALL
        .iter()
        .map(|&(b, t)| {
            let offset = match b {
                Block::Instruction => 0,
                Block::Context => block,
                Block::Visual => 2 * block,
            };
            let part: Vec<f32> = x
                .chunks_exact(3 * block)
                .flat_map(|row| row[offset..offset + block].iter().copied())
                .collect();
            probe::run_probe(b, t, &ds.samples, &part, block, &train, &test)
        })
        .collect()
}
