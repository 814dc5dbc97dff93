//! `mmcgan score`: a model directory's answers on the validation and test splits of
//! any data set, as the node gives them (D, then the manifest's calibration).

use anyhow::Context;

use mmcgan::dataset::format::Dataset;
use mmcgan::domain::class::CLASSES;
use mmcgan::domain::class::{binarised, binary_accuracy, binary_confusion};
use mmcgan::eval::{breakdown, calibration};
use mmcgan::model::calibration::softmax_t;
use mmcgan::model::predictor::Predictor;
use mmcgan::train::pipeline::Splitting;

use super::calibrate::{Reference, predictor_features};
use crate::cli::ScoreArgs;

/// Accuracy, binarised accuracy, ECE and confusion of one split's probabilities.
fn split_scores(probs: &[[f32; CLASSES]], labels: &[u32]) -> serde_json::Value {
    let conf = calibration::confusion(probs, labels);
    let right: usize = (0..CLASSES).map(|c| conf[c][c]).sum();
    serde_json::json!({
        "samples": labels.len(),
        "accuracy": right as f64 / labels.len().max(1) as f64,
        // As the paper binarises and the node ranks: by p(A1)+p(A2).
        "binarised_accuracy": binary_accuracy(&binary_confusion(probs, labels)),
        "binarised_accuracy_by_top_class": binarised(&conf),
        "ece": calibration::ece(probs, labels),
        "confusion": conf,
    })
}

pub fn run(a: ScoreArgs) -> anyhow::Result<()> {
    let splitting = Splitting::parse(&a.splitting).with_context(|| {
        format!(
            "unknown splitting {:?}: standard or unseen-areas",
            a.splitting
        )
    })?;
    let p =
        Predictor::load(&a.models).with_context(|| format!("loading {}", a.models.display()))?;
    let ds = Dataset::open(&a.data).with_context(|| format!("reading {}", a.data.display()))?;
    let trained_on = ds.manifest.samples_sha256 == p.manifest.dataset.samples_sha256;
    let front = p
        .manifest
        .front_dataset
        .as_ref()
        .unwrap_or(&p.manifest.dataset);
    let front_trained_on = ds.manifest.samples_sha256 == front.samples_sha256;
    // Two splittings of one data set overlap: another splitting's validation and test
    // samples were partly training samples of the one the models learnt on.
    let same_splitting = (!trained_on || p.manifest.dataset.splitting == splitting.name())
        && (!front_trained_on || front.splitting == splitting.name());
    let r = Reference::load(&p)?;
    let f = predictor_features(&p, &r.extractor, &ds, splitting)?;
    let mut out = serde_json::Map::new();
    out.insert("models".into(), a.models.display().to_string().into());
    out.insert("data".into(), a.data.display().to_string().into());
    out.insert("splitting".into(), splitting.name().into());
    // On the data set D or E was trained on, only its test split is new to the models
    // (validation chose their epochs and fitted the calibration), and only under the
    // splitting they were trained with; on any other data set, every sample is.
    out.insert("trained_on_this_data_set".into(), trained_on.into());
    out.insert(
        "front_trained_on_this_data_set".into(),
        front_trained_on.into(),
    );
    out.insert("same_splitting_as_training".into(), same_splitting.into());
    let mut csv = String::from("split,id,label,p_a1,p_a2,p_a3,p_a4\n");
    for (name, idx) in [("valid", &f.valid), ("test", &f.test)] {
        let logits = f.logits(&r.discriminator, idx)?;
        let labels = f.labels(idx);
        let own: Vec<[f32; CLASSES]> = logits.iter().map(|l| softmax_t(l, 1.0)).collect();
        let calibrated: Vec<[f32; CLASSES]> = match &p.manifest.calibration {
            Some(c) => logits.iter().map(|l| c.probs(l)).collect(),
            None => own.clone(),
        };
        for (&i, (q, &l)) in idx.iter().zip(calibrated.iter().zip(&labels)) {
            csv.push_str(&format!(
                "{name},{},A{},{:.6},{:.6},{:.6},{:.6}\n",
                ds.samples[i].id,
                l + 1,
                q[0],
                q[1],
                q[2],
                q[3]
            ));
        }
        // The node's answers (calibrated), broken down by what set the label and by
        // whether the sentences occur verbatim in the training split.
        let right: Vec<bool> = calibrated
            .iter()
            .zip(&labels)
            .map(|(q, &l)| calibration::argmax(q) == l as usize)
            .collect();
        out.insert(
            name.into(),
            serde_json::json!({
                "d": split_scores(&own, &labels),
                "calibrated": split_scores(&calibrated, &labels),
                "by_reason": breakdown::by_reason(&ds.samples, idx, &right),
                "verbatim": breakdown::verbatim(&ds.samples, &f.train, idx, &right),
            }),
        );
    }
    if let Some(path) = &a.answers_out {
        std::fs::write(path, csv).with_context(|| format!("writing {}", path.display()))?;
    }
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
