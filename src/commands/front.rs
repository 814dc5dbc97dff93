//! What the training verbs share around the library's pipeline
//! ([`mmcgan::train::front`]): the front planned and run with its progress printed,
//! calibration into a model directory, and progress and version helpers. `train`,
//! `eval` and `calibrate` each use it; besides it, only `score` uses another verb's
//! code (`calibrate`'s features of a model directory).

use std::path::Path;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

use mmcgan::dataset::format::Dataset;
use mmcgan::eval::calibration;
use mmcgan::model::calibration::{Calibration, softmax_t};
use mmcgan::train::front::{DataIdentity, FrontEvent, FrontPlan};
pub use mmcgan::train::front::{Front, FrontRequest, Variant};
use mmcgan::train::gan::FeatureSet;
use mmcgan::train::reference::gan::Discriminator;

pub fn bar(len: u64, msg: &'static str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    b.set_style(
        ProgressStyle::with_template(
            "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    b.set_message(msg);
    b
}

/// The commit the binary runs from, when it runs inside the repository.
pub fn code_version() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let version = env!("CARGO_PKG_VERSION");
    match git(&["rev-parse", "HEAD"]) {
        Some(commit) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            format!(
                "{version} {commit}{}",
                if dirty { " (modified)" } else { "" }
            )
        }
        None => version.to_string(),
    }
}

/// Fits the temperature of `d` on the validation split, measures it on test and
/// draws the reliability diagram into `dir/png`.
pub fn calibrate_into(
    dir: &Path,
    png: &str,
    d: &Discriminator,
    f: &FeatureSet,
) -> anyhow::Result<Calibration> {
    let (vl, tl) = (f.logits(d, &f.valid)?, f.logits(d, &f.test)?);
    let (vy, ty) = (f.labels(&f.valid), f.labels(&f.test));
    let c = calibration::calibrate((&vl, &vy), (&tl, &ty));
    let before: Vec<[f32; 4]> = tl.iter().map(|l| softmax_t(l, 1.0)).collect();
    let after: Vec<[f32; 4]> = tl.iter().map(|l| c.probs(l)).collect();
    let path = dir.join(png);
    calibration::plot_reliability(
        &path,
        &format!(
            "Test ({} samples): {}, fitted on validation",
            ty.len(),
            c.describe()
        ),
        &calibration::reliability(&before, &ty),
        &calibration::reliability(&after, &ty),
        (c.test_ece_before, c.test_ece_after),
    )
    .with_context(|| format!("writing {}", path.display()))?;
    Ok(c)
}

/// What a calibration chose and measured, in one line for the log.
pub fn calibration_summary(c: &Calibration) -> String {
    let cv = c.valid_cv_nll.map_or(String::new(), |[t, b]| {
        format!(
            " (cross-validated validation NLL: temperature {t:.4}, with bias {b:.4}, difference's standard error {:.4})",
            c.valid_cv_nll_se.unwrap_or(f64::NAN)
        )
    });
    // Binarised as the paper does (by the sum) where the manifest has it, by the top
    // class's side where it is older.
    let binarised = c
        .test_binarised_sum_accuracy
        .map(|b| (b, ""))
        .or(c.test_binarised_accuracy.map(|b| (b, " by the top class")));
    let acc =
        c.test_accuracy
            .zip(binarised)
            .map_or(String::new(), |([a0, a1], ([b0, b1], how))| {
                format!(
                    ", test accuracy {:.1} -> {:.1} % (binarised{how} {:.1} -> {:.1} %)",
                    100.0 * a0,
                    100.0 * a1,
                    100.0 * b0,
                    100.0 * b1
                )
            });
    format!(
        "{}{cv}: validation NLL {:.3} -> {:.3} ({} samples), test ECE {:.3} -> {:.3} ({} samples; a calibrated predictor would show {:.3}, 95 % under {:.3}){acc}",
        c.describe(),
        c.valid_nll_before,
        c.valid_nll_after,
        c.valid_samples,
        c.test_ece_before,
        c.test_ece_after,
        c.test_samples,
        c.test_ece_floor_mean,
        c.test_ece_floor_p95,
    )
}

/// The reliability diagram beside a model's weights.
pub const RELIABILITY_PNG: &str = "reliability.png";

/// Plans the front `req` asks for on `ds` (refusing a contradiction before any work)
/// and runs it, printing its progress unless `quiet`.
pub fn front(req: FrontRequest, ds: &Dataset, quiet: bool) -> anyhow::Result<Front> {
    let plan = FrontPlan::new(req, DataIdentity::of(ds))?;
    let mut bar_of_e: Option<ProgressBar> = None;
    let mut report = |event: FrontEvent| match event {
        _ if quiet => {}
        FrontEvent::PvdmCorpus { sentences } => {
            eprintln!("PV-DM: training on {sentences} grammar sentences");
        }
        FrontEvent::RealCorpus {
            path,
            sentences,
            held_out,
        } => eprintln!(
            "PV-DM: {sentences} real sentences from {} spread through the corpus ({held_out} held out)",
            path.display()
        ),
        FrontEvent::PvdmTrained { words, seconds } => {
            eprintln!("PV-DM: {words} words, {seconds:.1} s");
        }
        FrontEvent::Preprocessed { images, seconds } => {
            eprintln!("read and preprocessed {images} depth images in {seconds:.1} s");
        }
        FrontEvent::ExtractorEpoch {
            epoch,
            epochs,
            loss,
            valid_acc,
        } => {
            let b = bar_of_e.get_or_insert_with(|| bar(epochs as u64, "extractor epochs", quiet));
            let msg = format!(
                "extractor: epoch {epoch} loss {loss:.3} valid {:.1} %",
                100.0 * valid_acc
            );
            // Without a terminal the bar is hidden: log every tenth epoch.
            if b.is_hidden() && (epoch + 1).is_multiple_of(10) {
                eprintln!("{msg}");
            }
            b.set_message(msg);
            b.inc(1);
        }
        FrontEvent::ExtractorTrained { part } => {
            if let Some(b) = bar_of_e.take() {
                b.finish_and_clear();
            }
            eprintln!(
                "extractor: best valid {:.1} % at epoch {}, test {:.1} %, {:.0} s",
                100.0 * part.valid_acc,
                part.best_epoch,
                100.0 * part.test_acc,
                part.seconds
            );
        }
        FrontEvent::HeadsAccuracy {
            accuracy,
            models_own,
        } => {
            let list: Vec<String> = accuracy
                .iter()
                .map(|(n, a)| format!("{n} {:.1} %", 100.0 * a))
                .collect();
            let whose = if models_own { ", the models' own" } else { "" };
            eprintln!("language heads (test{whose}): {}", list.join(", "));
        }
    };
    Ok(mmcgan::train::front::run(&plan, ds, &mut report)?)
}
