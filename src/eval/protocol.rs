//! The paper's evaluation protocol over trials: test accuracy at the epoch of best
//! validation accuracy, mean and sample standard deviation over the trials that
//! converged, the count of those that did not, and the tables of the paper's
//! experiments section laid out on our results.

use serde::{Deserialize, Serialize};

use crate::domain::class::Confusion;
use crate::domain::class::{CLASSES, binarised, binary_accuracy};
use crate::model::discriminator::{Inputs, Method};
use crate::train::gan::TrialResult;

/// Mean and sample standard deviation (n - 1); sd is 0 for one value.
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (m, 0.0);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt())
}

/// Percent per true class.
pub fn row_normalised(conf: &Confusion) -> [[f64; CLASSES]; CLASSES] {
    let mut out = [[0.0; CLASSES]; CLASSES];
    for (i, row) in conf.iter().enumerate() {
        let n: usize = row.iter().sum();
        for (j, &c) in row.iter().enumerate() {
            out[i][j] = 100.0 * c as f64 / n.max(1) as f64;
        }
    }
    out
}

/// Summary of the trials of one configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellSummary {
    pub method: Method,
    pub inputs: Inputs,
    pub structure: usize,
    pub splitting: String,
    pub trials: usize,
    pub not_converged: usize,
    /// Over converged trials (over all when none converged, flagged by
    /// `not_converged == trials`).
    pub valid_mean: f64,
    pub valid_sd: f64,
    pub test_mean: f64,
    pub test_sd: f64,
    pub test_max: f64,
    pub test_binarised_mean: f64,
    /// The same decided by the sum (the paper's binarization, [`suitable_by_sum`]);
    /// none when a counted trial was recorded before it was kept.
    #[serde(default)]
    pub test_binarised_sum_mean: Option<f64>,
    /// Test accuracy of the trial with the best validation accuracy.
    pub test_of_best_valid: f64,
    pub mean_best_epoch: f64,
    pub mean_seconds: f64,
}

/// The trials a configuration's statistics are taken over: those that converged, or
/// all of them when none did (the cell is then flagged by its count).
pub fn counted<'a>(trials: &[&'a TrialResult]) -> Vec<&'a TrialResult> {
    let ok: Vec<&TrialResult> = trials.iter().copied().filter(|t| t.converged()).collect();
    if ok.is_empty() { trials.to_vec() } else { ok }
}

/// The trial with the best validation accuracy (the first on ties): selection on
/// validation sees every trial, converged or not.
pub fn best_by_valid<'a>(trials: &[&'a TrialResult]) -> Option<&'a TrialResult> {
    trials.iter().copied().fold(None, |b, t| match b {
        Some(b) if b.valid_acc >= t.valid_acc => Some(b),
        _ => Some(t),
    })
}

pub fn summarise(splitting: &str, trials: &[&TrialResult]) -> Option<CellSummary> {
    let first = trials.first()?;
    let used = counted(trials);
    let pick = |f: &dyn Fn(&TrialResult) -> f64| used.iter().map(|t| f(t)).collect::<Vec<f64>>();
    let (valid_mean, valid_sd) = mean_sd(&pick(&|t| t.valid_acc));
    let (test_mean, test_sd) = mean_sd(&pick(&|t| t.test_acc));
    // `trials` has a first element (above).
    let best = best_by_valid(trials).expect("non-empty");
    Some(CellSummary {
        method: first.method,
        inputs: first.inputs,
        structure: first.structure,
        splitting: splitting.to_string(),
        trials: trials.len(),
        not_converged: trials.iter().filter(|t| !t.converged()).count(),
        valid_mean,
        valid_sd,
        test_mean,
        test_sd,
        test_max: pick(&|t| t.test_acc).into_iter().fold(f64::MIN, f64::max),
        test_binarised_mean: mean_sd(&pick(&|t| binarised(&t.confusion))).0,
        test_binarised_sum_mean: used
            .iter()
            .map(|t| t.binary.as_ref().map(binary_accuracy))
            .collect::<Option<Vec<f64>>>()
            .map(|v| mean_sd(&v).0),
        test_of_best_valid: best.test_acc,
        mean_best_epoch: mean_sd(&pick(&|t| t.best_epoch as f64)).0,
        mean_seconds: mean_sd(&pick(&|t| t.seconds)).0,
    })
}

/// "m +- sd" in percent, with the paper's asterisk and the count when some trials
/// did not converge.
pub fn cell(mean: f64, sd: f64, not_converged: usize) -> String {
    if mean.is_nan() {
        return "-".to_string();
    }
    let star = if not_converged > 0 {
        format!("*({not_converged})")
    } else {
        String::new()
    };
    format!("{:.1}{star} ± {:.1}", 100.0 * mean, 100.0 * sd)
}

/// Welch's t statistic of two samples (positive when `a` has the larger mean); NaN
/// when their standard error is below 1e-9, which for accuracies (0 to 1) is no spread.
pub fn welch_t(a: &[f64], b: &[f64]) -> f64 {
    let (ma, sa) = mean_sd(a);
    let (mb, sb) = mean_sd(b);
    let se = (sa * sa / a.len() as f64 + sb * sb / b.len() as f64).sqrt();
    // Equal values leave a rounding residue, not a spread: an accuracy's spread is
    // at least one sample in a few thousand, far above this.
    if se > 1e-9 { (ma - mb) / se } else { f64::NAN }
}

/// Student's t quantile at 0.975 for `df` degrees of freedom (the half-width of a
/// two-sided 95 % interval in standard errors), by the Cornish-Fisher expansion to
/// the fourth order in 1 / df: within 4e-3 of the exact value at 3 degrees of
/// freedom and 3e-4 from 5 on (a unit test holds it to tabled values). Below 3,
/// where the expansion falls 11 % short at 1, the tabled values at 1, 2 and 3 are
/// interpolated in 1 / df.
pub fn t975(df: f64) -> f64 {
    const TABLE: [(f64, f64); 3] = [(1.0, 12.706_205), (2.0, 4.302_653), (3.0, 3.182_446)];
    let v = df.max(1.0);
    if v < 3.0 {
        let k = if v < 2.0 { 0 } else { 1 };
        let ((a, ta), (b, tb)) = (TABLE[k], TABLE[k + 1]);
        let w = (1.0 / v - 1.0 / a) / (1.0 / b - 1.0 / a);
        return ta + w * (tb - ta);
    }
    let z: f64 = 1.959_963_984_540_054;
    let (z3, z5, z7, z9) = (z.powi(3), z.powi(5), z.powi(7), z.powi(9));
    z + (z3 + z) / (4.0 * v)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * v * v)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * v.powi(3))
        + (79.0 * z9 + 776.0 * z7 + 1482.0 * z5 - 1920.0 * z3 - 945.0 * z) / (92160.0 * v.powi(4))
}

/// Welch's 95 % interval of mean(a) - mean(b): (difference, low, high), with the
/// Welch-Satterthwaite degrees of freedom; None under two values a side or without
/// spread.
pub fn welch_interval(a: &[f64], b: &[f64]) -> Option<(f64, f64, f64)> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (ma, sa) = mean_sd(a);
    let (mb, sb) = mean_sd(b);
    let (va, vb) = (sa * sa / a.len() as f64, sb * sb / b.len() as f64);
    let se = (va + vb).sqrt();
    if se <= 1e-9 {
        return None;
    }
    let df = (va + vb).powi(2) / (va * va / (a.len() - 1) as f64 + vb * vb / (b.len() - 1) as f64);
    let h = t975(df) * se;
    let d = ma - mb;
    Some((d, d - h, d + h))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::class::{binary_confusion, binary_confusion_of_logits, suitable_by_sum};

    #[test]
    fn the_t_quantile_and_welch_s_interval() {
        // Tabled 0.975 quantiles.
        for (df, want, tol) in [
            (1.0, 12.706205, 1e-6),
            (2.0, 4.302653, 1e-6),
            (3.0, 3.182446, 4e-3),
            (5.0, 2.570582, 3e-4),
            (9.0, 2.262157, 1e-4),
            (18.0, 2.100922, 1e-4),
            (1e6, 1.959964, 1e-5),
        ] {
            assert!((t975(df) - want).abs() < tol, "{df}: {}", t975(df));
        }
        // Equal variances and sizes: df = 2 (n - 1), half-width t * sqrt(2 s^2 / n).
        let a = [0.80, 0.82, 0.84, 0.86];
        let b = [0.78, 0.80, 0.82, 0.84];
        let (d, lo, hi) = welch_interval(&a, &b).unwrap();
        let s = mean_sd(&a).1;
        let h = t975(6.0) * (2.0 * s * s / 4.0).sqrt();
        assert!(
            (d - 0.02).abs() < 1e-12
                && (lo - (0.02 - h)).abs() < 1e-12
                && (hi - (0.02 + h)).abs() < 1e-12
        );
        assert!(welch_interval(&a[..1], &b).is_none());
        assert!(welch_interval(&[0.5, 0.5], &[0.5, 0.5]).is_none());
    }

    fn trial(valid: f64, test: f64, failed: bool) -> TrialResult {
        TrialResult {
            method: Method::Cgan,
            inputs: Inputs::ICV,
            structure: 4,
            seed: 1,
            epochs: Vec::new(),
            best_epoch: 3,
            valid_acc: valid,
            test_acc: test,
            confusion: [[5, 1, 0, 0], [1, 5, 0, 0], [0, 0, 4, 2], [0, 1, 2, 3]],
            binary: None,
            failure: failed.then(|| "x".to_string()),
            seconds: 1.0,
        }
    }

    #[test]
    fn statistics_follow_the_protocol() {
        let (m, sd) = mean_sd(&[0.8, 0.9, 1.0]);
        assert!((m - 0.9).abs() < 1e-12 && (sd - 0.1).abs() < 1e-12);
        let ts = [
            trial(0.7, 0.6, false),
            trial(0.9, 0.8, false),
            trial(0.95, 0.3, true),
        ];
        let refs: Vec<&TrialResult> = ts.iter().collect();
        let s = summarise("standard", &refs).expect("summary");
        assert_eq!((s.trials, s.not_converged), (3, 1));
        // The non-converged trial is left out of the mean ...
        assert!((s.test_mean - 0.7).abs() < 1e-12);
        // ... but selection by validation sees every trial.
        assert!((s.test_of_best_valid - 0.3).abs() < 1e-12);
        assert_eq!(cell(s.test_mean, s.test_sd, 1), "70.0*(1) ± 14.1");
        // Of 24 samples only the A4 predicted as A2 lands on the wrong side.
        assert!((binarised(&ts[0].confusion) - 23.0 / 24.0).abs() < 1e-12);
        let r = row_normalised(&ts[0].confusion);
        assert!((r[2][3] - 100.0 / 3.0).abs() < 1e-9);
        assert!(welch_t(&[0.9, 0.91, 0.92], &[0.8, 0.81, 0.79]) > 10.0);
        // Repeated equal accuracies (a cell stuck at the majority class) have no
        // spread, whatever their rounding leaves.
        let stuck = [0.509_433_962_264_150_9; 10];
        assert!(welch_t(&stuck, &[0.509_433_962_264_151, 0.509_433_962_264_150_8]).is_nan());
    }

    #[test]
    fn the_sum_decides_the_side_not_the_top_class() {
        // A3 is the most likely class, yet A1 and A2 together outweigh A3 and A4; and
        // the other way round.
        let p = [[0.30, 0.25, 0.45, 0.00], [0.05, 0.40, 0.35, 0.20]];
        assert!(suitable_by_sum(&p[0]) && !suitable_by_sum(&p[1]));
        let b = binary_confusion(&p, &[0, 0]);
        assert_eq!(b, [[1, 1], [0, 0]]);
        assert!((binary_accuracy(&b) - 0.5).abs() < 1e-12);
        // From logits, the same sides as from their softmax, large logits included.
        let mut rng = crate::rng::Rng::new(7);
        let logits: Vec<[f32; CLASSES]> = (0..500)
            .map(|i| {
                let k = if i % 50 == 0 { 200.0 } else { 4.0 };
                std::array::from_fn(|_| k * (rng.uniform() as f32 - 0.5))
            })
            .collect();
        let y: Vec<u32> = (0..500).map(|i| (i % 4) as u32).collect();
        let probs: Vec<[f32; CLASSES]> = logits
            .iter()
            .map(|l| crate::model::calibration::softmax_t(l, 1.0))
            .collect();
        assert_eq!(
            binary_confusion_of_logits(&logits, &y),
            binary_confusion(&probs, &y)
        );
        // A cell's mean is taken only when every counted trial has the figure.
        let mut ts = [trial(0.7, 0.6, false), trial(0.9, 0.8, false)];
        let refs: Vec<&TrialResult> = ts.iter().collect();
        assert_eq!(
            summarise("standard", &refs)
                .unwrap()
                .test_binarised_sum_mean,
            None
        );
        ts[0].binary = Some([[3, 1], [0, 4]]);
        ts[1].binary = Some([[4, 0], [0, 4]]);
        let refs: Vec<&TrialResult> = ts.iter().collect();
        let m = summarise("standard", &refs)
            .unwrap()
            .test_binarised_sum_mean;
        assert!((m.unwrap() - 0.9375).abs() < 1e-12);
    }
}
