//! Calibrated likelihoods: temperature scaling of D's class logits (Guo et al. 2017,
//! "On Calibration of Modern Neural Networks"), fitted on the validation split (by
//! `eval::calibration`, which also measures the expected calibration error and draws
//! the reliability diagram).
//!
//! One scalar T divides every logit, which moves how sure the probabilities are but
//! not the ranking of classes. Where validation says D's class priors are off too, a
//! bias per class is added after the division (three more free parameters, as adding
//! a constant to every class changes nothing; Guo et al.'s vector scaling without its
//! per-class slopes); it can move the top class. Which of the two is used is decided
//! on validation alone, by cross-validated NLL (`eval::calibration::calibrate`, which
//! fits it). The node and `predict` apply what the model directory's manifest records:
//! this module is that record and its application.

use serde::{Deserialize, Serialize};

/// What calibration fitted and measured, recorded in the model manifest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Class logits are divided by this before the softmax.
    pub temperature: f64,
    /// Mean negative log-likelihood on validation, before (T = 1) and after.
    pub valid_nll_before: f64,
    pub valid_nll_after: f64,
    /// Expected calibration error (top class, `eval::calibration::BINS` equal-width bins) on test.
    pub test_ece_before: f64,
    pub test_ece_after: f64,
    pub valid_samples: usize,
    pub test_samples: usize,
    /// The ECE a perfectly calibrated predictor with the calibrated test
    /// probabilities would show on this many samples (`eval::calibration::ece_floor`): the mean and
    /// 95th percentile over `FLOOR_DRAWS` draws. A 10-bin ECE on a few hundred
    /// samples is never 0; this says how much of `test_ece_after` is sampling. Absent
    /// (0) in manifests written before it.
    #[serde(default)]
    pub test_ece_floor_mean: f64,
    #[serde(default)]
    pub test_ece_floor_p95: f64,
    /// Added to the class logits after the division by T (they sum to 0): the class
    /// priors validation corrects. Zero where temperature alone was chosen, and in
    /// manifests written before it.
    #[serde(default)]
    pub bias: [f64; 4],
    /// Validation NLL of temperature alone and of temperature and bias, each fitted
    /// on four fifths of the split and scored on the fifth left out (`CV_FOLDS`
    /// folds). The bias is used where it is lower by more than a standard error of
    /// the per-sample difference and its fit on the whole split stays in bounds
    /// (`fit_temperature_bias`). None where the split is too small to fold
    /// (`MIN_BIAS_SAMPLES`) and in manifests written before it.
    #[serde(default)]
    pub valid_cv_nll: Option<[f64; 2]>,
    /// Standard error of the per-sample difference behind `valid_cv_nll`.
    #[serde(default)]
    pub valid_cv_nll_se: Option<f64>,
    /// Test accuracy (4-class, then A1+A2 against A3+A4) of the top class before and
    /// after: the bias can move it. None in manifests written before it.
    #[serde(default)]
    pub test_accuracy: Option<[f64; 2]>,
    #[serde(default)]
    pub test_binarised_accuracy: Option<[f64; 2]>,
    /// Test A1+A2 against A3+A4 before and after, decided by the sum of the
    /// probabilities (as the paper binarises and the node ranks). None in manifests
    /// written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test_binarised_sum_accuracy: Option<[f64; 2]>,
    /// Test confusion (rows true A1..A4, columns the calibrated top class): what the
    /// node's answers give on test. None in manifests written before it.
    #[serde(default)]
    pub test_confusion_after: Option<[[usize; 4]; 4]>,
}

impl Calibration {
    /// "T = 1.19" or "T = 1.14, bias [+0.70 ...]": what the calibration applies.
    pub fn describe(&self) -> String {
        if self.bias == [0.0; 4] {
            format!("T = {:.2}", self.temperature)
        } else {
            let b = self.bias;
            format!(
                "T = {:.2}, bias [{:+.2} {:+.2} {:+.2} {:+.2}]",
                self.temperature, b[0], b[1], b[2], b[3]
            )
        }
    }

    /// The calibrated class probabilities of D's logits.
    pub fn probs(&self, logits: &[f32; 4]) -> [f32; 4] {
        softmax_tb(logits, self.temperature, &self.bias)
    }
}

/// The largest bias accepted from a fit or a manifest (a logit shift of e^10 in odds
/// is no calibration of a model selected on the same split).
pub const BIAS_MAX: f64 = 10.0;

/// Softmax of `logits / t`.
pub fn softmax_t(logits: &[f32; 4], t: f64) -> [f32; 4] {
    softmax_tb(logits, t, &[0.0; 4])
}

/// Softmax of `logits / t + bias`.
pub fn softmax_tb(logits: &[f32; 4], t: f64, bias: &[f64; 4]) -> [f32; 4] {
    let z: [f64; 4] = std::array::from_fn(|k| f64::from(logits[k]) / t + bias[k]);
    let max = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e = z.map(|v| (v - max).exp());
    let sum: f64 = e.iter().sum();
    e.map(|v| (v / sum) as f32)
}

/// The range T is searched in and accepted from a manifest.
pub const TEMPERATURE_RANGE: (f64, f64) = (0.05, 100.0);
