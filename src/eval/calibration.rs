//! Fitting the calibration of D's class logits on the validation split (the record and
//! its application are [`crate::model::calibration`]): temperature scaling (Guo et al.
//! 2017), a bias per class where cross-validated NLL asks for it, the expected
//! calibration error with its sampling floor, and the reliability diagram.

use std::path::Path;

use image::{Rgb, RgbImage};
use serde::Serialize;

use crate::domain::class::{binary_accuracy, binary_confusion};
use crate::draw::draw_text;
use crate::error::ModelError;
use crate::model::calibration::{BIAS_MAX, Calibration, TEMPERATURE_RANGE, softmax_tb};

/// Bins of the expected calibration error and the reliability diagram.
pub const BINS: usize = 10;

/// Folds of the choice between temperature alone and temperature and bias.
pub const CV_FOLDS: usize = 5;

/// Validation splits smaller than this keep temperature alone: each fold must still
/// hold [`MIN_FIT_SAMPLES`].
pub const MIN_BIAS_SAMPLES: usize = CV_FOLDS * MIN_FIT_SAMPLES;

/// Label draws behind [`Calibration::test_ece_floor_mean`].
pub const FLOOR_DRAWS: usize = 2000;

/// The sampling floor of [`ece`]: labels drawn from the probabilities themselves (so
/// the predictor is calibrated by construction), the ECE of each of `draws` such
/// label sets; returns their mean and 95th percentile. Seeded, so a manifest records
/// the same figures on every run.
pub fn ece_floor(probs: &[[f32; 4]], draws: usize, seed: u64) -> (f64, f64) {
    if probs.is_empty() || draws == 0 {
        return (0.0, 0.0);
    }
    let mut rng = crate::rng::Rng::for_stream(seed, &[0xECE]);
    let weights: Vec<[f64; 4]> = probs
        .iter()
        .map(|p| p.map(|v| f64::from(v.max(0.0))))
        .collect();
    let mut labels = vec![0u32; probs.len()];
    let mut eces: Vec<f64> = (0..draws)
        .map(|_| {
            for (y, w) in labels.iter_mut().zip(&weights) {
                *y = rng.weighted(w) as u32;
            }
            ece(probs, &labels)
        })
        .collect();
    eces.sort_by(f64::total_cmp);
    let mean = eces.iter().sum::<f64>() / draws as f64;
    // Nearest rank: the ceil(0.95 n)-th smallest.
    let p95 = eces[((draws as f64 * 0.95).ceil() as usize).clamp(1, draws) - 1];
    (mean, p95)
}

/// Mean negative log-likelihood of the labels under temperature `t`.
pub fn nll(logits: &[[f32; 4]], labels: &[u32], t: f64) -> f64 {
    nll_tb(logits, labels, t, &[0.0; 4])
}

/// Mean negative log-likelihood of the labels under `logits / t + bias`.
pub fn nll_tb(logits: &[[f32; 4]], labels: &[u32], t: f64, bias: &[f64; 4]) -> f64 {
    let mut sum = 0.0;
    for (l, y) in logits.iter().zip(labels) {
        let z: [f64; 4] = std::array::from_fn(|k| f64::from(l[k]) / t + bias[k]);
        let max = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lse = max + z.iter().map(|v| (v - max).exp()).sum::<f64>().ln();
        sum += lse - z[*y as usize];
    }
    sum / labels.len().max(1) as f64
}

/// Validation splits smaller than this are not trusted to fit T (it stays 1): a
/// handful of separable samples would drive it to the search's lower bound.
pub const MIN_FIT_SAMPLES: usize = 30;

/// The temperature minimising the validation NLL: golden-section search over ln T in
/// [`TEMPERATURE_RANGE`] (the NLL is unimodal in T for fixed logits); 1 when the
/// split has fewer than [`MIN_FIT_SAMPLES`].
pub fn fit_temperature(logits: &[[f32; 4]], labels: &[u32]) -> f64 {
    if labels.len() < MIN_FIT_SAMPLES {
        return 1.0;
    }
    let f = |u: f64| nll(logits, labels, u.exp());
    let (mut a, mut b) = (TEMPERATURE_RANGE.0.ln(), TEMPERATURE_RANGE.1.ln());
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..80 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    ((a + b) / 2.0).exp()
}

/// Temperature and bias minimising the validation NLL. The NLL of `s * logits + b`
/// is convex in (s = 1/T, b), so Newton's method from the temperature alone (b = 0),
/// with a backtracking (Armijo) line search, reaches the minimum; the last bias is
/// held at 0 during the fit (adding a constant to every class changes nothing) and
/// the bias is centred after. None where the split has fewer than
/// [`MIN_FIT_SAMPLES`] or the minimum lies outside [`TEMPERATURE_RANGE`] or
/// [`BIAS_MAX`].
pub fn fit_temperature_bias(logits: &[[f32; 4]], labels: &[u32]) -> Option<(f64, [f64; 4])> {
    use nalgebra::{Matrix4, Vector4};
    if labels.len() < MIN_FIT_SAMPLES {
        return None;
    }
    let bias = |th: &Vector4<f64>| [th[1], th[2], th[3], 0.0];
    let loss = |th: &Vector4<f64>| nll_tb(logits, labels, 1.0 / th[0], &bias(th));
    let mut th = Vector4::new(1.0 / fit_temperature(logits, labels), 0.0, 0.0, 0.0);
    let mut f = loss(&th);
    let n = labels.len() as f64;
    for _ in 0..100 {
        let (mut g, mut h) = (Vector4::zeros(), Matrix4::zeros());
        for (l, y) in logits.iter().zip(labels) {
            let z = l.map(f64::from);
            // Probabilities in f64: the gradient must be accurate well below f32's
            // 1e-7 for the stopping test to mean anything.
            let u: [f64; 4] = std::array::from_fn(|k| th[0] * z[k] + bias(&th)[k]);
            let max = u.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let e = u.map(|v| (v - max).exp());
            let sum: f64 = e.iter().sum();
            let p = e.map(|v| v / sum);
            // The logit of class k as a function of (s, b0, b1, b2).
            let jac = |k: usize| {
                Vector4::new(
                    z[k],
                    f64::from(u8::from(k == 0)),
                    f64::from(u8::from(k == 1)),
                    f64::from(u8::from(k == 2)),
                )
            };
            let mean: Vector4<f64> = (0..4).map(|k| jac(k) * p[k]).sum();
            g += mean - jac(*y as usize);
            for (k, pk) in p.iter().enumerate() {
                let d = jac(k) - mean;
                h += d * d.transpose() * *pk;
            }
        }
        let (g, h) = (g / n, h / n + Matrix4::identity() * 1e-12);
        let Some(step) = h.lu().solve(&-g) else { break };
        // The Newton decrement: half of it is the predicted fall of the loss.
        let decrement = -g.dot(&step);
        if decrement.is_nan() || decrement <= 1e-14 {
            break;
        }
        let mut a = 1.0;
        let mut moved = false;
        for _ in 0..40 {
            let next = th + step * a;
            if next[0] > 0.0 {
                let fnext = loss(&next);
                if fnext <= f - 0.25 * a * decrement {
                    (th, f, moved) = (next, fnext, true);
                    break;
                }
            }
            a *= 0.5;
        }
        if !moved {
            break;
        }
    }
    let t = 1.0 / th[0];
    let mean = (th[1] + th[2] + th[3]) / 4.0;
    let b = [th[1] - mean, th[2] - mean, th[3] - mean, -mean];
    let (lo, hi) = TEMPERATURE_RANGE;
    (t.is_finite() && (lo..=hi).contains(&t) && b.iter().all(|v| v.abs() <= BIAS_MAX))
        .then_some((t, b))
}

/// Held-out validation NLL of temperature alone and of temperature and bias, and the
/// standard error of their per-sample difference: [`CV_FOLDS`] folds of a seeded
/// shuffle, each map fitted on the other folds (a fold whose bias fit fails scores
/// temperature alone for both).
pub fn cross_validated_nll(logits: &[[f32; 4]], labels: &[u32]) -> ([f64; 2], f64) {
    let mut order: Vec<usize> = (0..labels.len()).collect();
    crate::rng::Rng::for_stream(1, &[0xCF]).shuffle(&mut order);
    let mut pairs: Vec<(f64, f64)> = Vec::with_capacity(labels.len());
    for fold in 0..CV_FOLDS {
        let (mut fit_l, mut fit_y, mut out) = (vec![], vec![], vec![]);
        for (i, &j) in order.iter().enumerate() {
            if i % CV_FOLDS == fold {
                out.push(j);
            } else {
                fit_l.push(logits[j]);
                fit_y.push(labels[j]);
            }
        }
        let t = fit_temperature(&fit_l, &fit_y);
        let (tb, b) = fit_temperature_bias(&fit_l, &fit_y).unwrap_or((t, [0.0; 4]));
        for j in out {
            let (l, y) = (&logits[j..=j], &labels[j..=j]);
            pairs.push((nll(l, y, t), nll_tb(l, y, tb, &b)));
        }
    }
    let n = pairs.len().max(1) as f64;
    let alone = pairs.iter().map(|p| p.0).sum::<f64>() / n;
    let with_bias = pairs.iter().map(|p| p.1).sum::<f64>() / n;
    let d = alone - with_bias;
    let var = pairs.iter().map(|p| (p.0 - p.1 - d).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    ([alone, with_bias], (var / n).sqrt())
}

/// One bin of a reliability diagram.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bin {
    pub lo: f64,
    pub hi: f64,
    pub count: usize,
    /// Mean top-class probability of the bin's samples.
    pub confidence: f64,
    /// Share of them whose top class is the label.
    pub accuracy: f64,
}

/// The reliability diagram's bins over the top class.
pub fn reliability(probs: &[[f32; 4]], labels: &[u32]) -> Vec<Bin> {
    let mut bins: Vec<Bin> = (0..BINS)
        .map(|i| Bin {
            lo: i as f64 / BINS as f64,
            hi: (i + 1) as f64 / BINS as f64,
            count: 0,
            confidence: 0.0,
            accuracy: 0.0,
        })
        .collect();
    for (p, y) in probs.iter().zip(labels) {
        let (top, conf) = p
            .iter()
            .enumerate()
            .fold((0, f32::NEG_INFINITY), |(bi, bv), (i, v)| {
                if *v > bv { (i, *v) } else { (bi, bv) }
            });
        let i = ((f64::from(conf) * BINS as f64) as usize).min(BINS - 1);
        bins[i].count += 1;
        bins[i].confidence += f64::from(conf);
        bins[i].accuracy += f64::from(u8::from(top == *y as usize));
    }
    for b in &mut bins {
        if b.count > 0 {
            b.confidence /= b.count as f64;
            b.accuracy /= b.count as f64;
        }
    }
    bins
}

/// The first class of the highest probability (the top class the confusion counts).
#[inline]
pub fn argmax(p: &[f32; 4]) -> usize {
    (0..4).fold(0, |b, k| if p[k] > p[b] { k } else { b })
}

/// Counts [true][top class] of probabilities against labels; ties take the first
/// maximum, as the node ranks.
pub fn confusion(probs: &[[f32; 4]], labels: &[u32]) -> [[usize; 4]; 4] {
    let mut c = [[0usize; 4]; 4];
    for (p, &y) in probs.iter().zip(labels) {
        c[y as usize][argmax(p)] += 1;
    }
    c
}

/// Expected calibration error: the count-weighted mean |accuracy - confidence|.
pub fn ece(probs: &[[f32; 4]], labels: &[u32]) -> f64 {
    let n = labels.len().max(1) as f64;
    reliability(probs, labels)
        .iter()
        .map(|b| b.count as f64 / n * (b.accuracy - b.confidence).abs())
        .sum()
}

/// Fits the calibration on validation logits and measures NLL and ECE before and
/// after. Temperature and bias replace temperature alone only where their
/// cross-validated validation NLL is lower ([`cross_validated_nll`]); the test split
/// is only measured.
pub fn calibrate(valid: (&[[f32; 4]], &[u32]), test: (&[[f32; 4]], &[u32])) -> Calibration {
    let cv = (valid.1.len() >= MIN_BIAS_SAMPLES).then(|| cross_validated_nll(valid.0, valid.1));
    // Three more parameters must earn their place: a held-out gain of more than one
    // standard error, not any gain.
    let biased = match cv {
        Some(([alone, with_bias], se)) if alone - with_bias > se => {
            fit_temperature_bias(valid.0, valid.1)
        }
        _ => None,
    };
    let (temperature, bias) =
        biased.unwrap_or_else(|| (fit_temperature(valid.0, valid.1), [0.0; 4]));
    let probs = |logits: &[[f32; 4]], t: f64, b: &[f64; 4]| -> Vec<[f32; 4]> {
        logits.iter().map(|l| softmax_tb(l, t, b)).collect()
    };
    let (before, after) = (
        probs(test.0, 1.0, &[0.0; 4]),
        probs(test.0, temperature, &bias),
    );
    let (floor_mean, floor_p95) = ece_floor(&after, FLOOR_DRAWS, 1);
    let confusion = |p: &[[f32; 4]]| confusion(p, test.1);
    let accuracy = |c: &[[usize; 4]; 4]| {
        (0..4).map(|k| c[k][k]).sum::<usize>() as f64 / test.1.len().max(1) as f64
    };
    let (cb, ca) = (confusion(&before), confusion(&after));
    Calibration {
        temperature,
        valid_nll_before: nll(valid.0, valid.1, 1.0),
        valid_nll_after: nll_tb(valid.0, valid.1, temperature, &bias),
        test_ece_before: ece(&before, test.1),
        test_ece_after: ece(&after, test.1),
        valid_samples: valid.1.len(),
        test_samples: test.1.len(),
        test_ece_floor_mean: floor_mean,
        test_ece_floor_p95: floor_p95,
        bias,
        valid_cv_nll: cv.map(|c| c.0),
        valid_cv_nll_se: cv.map(|c| c.1),
        test_accuracy: Some([accuracy(&cb), accuracy(&ca)]),
        test_binarised_accuracy: Some([
            crate::domain::class::binarised(&cb),
            crate::domain::class::binarised(&ca),
        ]),
        test_binarised_sum_accuracy: Some([
            binary_accuracy(&binary_confusion(&before, test.1)),
            binary_accuracy(&binary_confusion(&after, test.1)),
        ]),
        test_confusion_after: Some(ca),
    }
}

/// A reliability diagram (PNG): per bin, the accuracy against the mean confidence,
/// before (left) and after (right) calibration; the diagonal is perfect
/// calibration and the grey number in a bar is its sample count.
pub fn plot_reliability(
    path: &Path,
    title: &str,
    before: &[Bin],
    after: &[Bin],
    ece: (f64, f64),
) -> Result<(), ModelError> {
    let (pw, ph, m) = (300u32, 300u32, 40u32);
    let mut img = RgbImage::from_pixel(2 * pw + 3 * m, ph + 3 * m, Rgb([255, 255, 255]));
    draw_text(&mut img, m, 8, title, Rgb([0, 0, 0]));
    for (k, (bins, name, e)) in [(before, "before", ece.0), (after, "after", ece.1)]
        .into_iter()
        .enumerate()
    {
        let x0 = m + k as u32 * (pw + m);
        let y0 = 2 * m;
        draw_text(
            &mut img,
            x0,
            y0 - 14,
            &format!("{name}: ECE {:.3}", e),
            Rgb([0, 0, 0]),
        );
        // Frame and diagonal.
        for i in 0..=pw {
            for (x, y) in [
                (x0 + i, y0),
                (x0 + i, y0 + ph),
                (x0, y0 + i),
                (x0 + pw, y0 + i),
            ] {
                img.put_pixel(
                    x.min(img.width() - 1),
                    y.min(img.height() - 1),
                    Rgb([0, 0, 0]),
                );
            }
            let y = y0 + ph - i;
            img.put_pixel(x0 + i, y, Rgb([160, 160, 160]));
        }
        let bw = pw / BINS as u32;
        for (i, b) in bins.iter().enumerate() {
            if b.count == 0 {
                continue;
            }
            let bh = (b.accuracy * f64::from(ph)).round() as u32;
            let ch = (b.confidence * f64::from(ph)).round() as u32;
            let bx = x0 + i as u32 * bw;
            for x in bx + 2..bx + bw - 2 {
                for y in y0 + ph - bh..y0 + ph {
                    img.put_pixel(x, y, Rgb([31, 119, 180]));
                }
                // The bin's mean confidence as a red tick.
                let yc = (y0 + ph - ch).min(y0 + ph - 1);
                img.put_pixel(x, yc, Rgb([214, 39, 40]));
                img.put_pixel(x, (yc + 1).min(y0 + ph - 1), Rgb([214, 39, 40]));
            }
            draw_text(
                &mut img,
                bx + 2,
                y0 + ph + 4 + (i as u32 % 2) * 10,
                &b.count.to_string(),
                Rgb([120, 120, 120]),
            );
        }
        draw_text(
            &mut img,
            x0,
            y0 + ph + 26,
            "confidence (bar: accuracy, red: mean)",
            Rgb([0, 0, 0]),
        );
    }
    img.save(path).map_err(|e| ModelError::Io {
        path: path.to_path_buf(),
        error: std::io::Error::other(e.to_string()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::calibration::softmax_t;
    use crate::rng::Rng;

    /// Logits of a model that knows the class 70 % of the time but is 20x too sure:
    /// T comes out near the factor, and ECE drops.
    #[test]
    fn temperature_undoes_overconfidence() {
        let mut rng = Rng::for_stream(3, &[2]);
        let mut logits = Vec::new();
        let mut labels = Vec::new();
        for _ in 0..4000 {
            let y = rng.below(4);
            let said = if rng.chance(0.7) { y } else { rng.below(4) };
            let mut l = [0.0f32; 4];
            // Calibrated logits put ln(p / q) between the said class and the others.
            l[said] = 2.0;
            for v in &mut l {
                *v *= 20.0;
            }
            logits.push(l);
            labels.push(y as u32);
        }
        let (v, t) = logits.split_at(2000);
        let (vy, ty) = labels.split_at(2000);
        let c = calibrate((v, vy), (t, ty));
        assert!(c.temperature > 12.0 && c.temperature < 30.0, "{c:?}");
        assert!(c.test_ece_before > 0.15, "{c:?}");
        assert!(c.test_ece_after < 0.05, "{c:?}");
        assert!(c.valid_nll_after < c.valid_nll_before);
    }

    /// Labels drawn from softmax(z / 2 + b): the fit finds T = 2 and the bias, the
    /// cross-validation prefers it to temperature alone, and the top class follows.
    #[test]
    fn temperature_and_bias_recover_shifted_class_priors() {
        let mut rng = Rng::for_stream(5, &[3]);
        let b0 = [1.0, 0.5, -0.5, -1.0];
        let (mut logits, mut labels) = (Vec::new(), Vec::new());
        for _ in 0..6000 {
            let z: [f32; 4] = std::array::from_fn(|_| (3.0 * rng.normal()) as f32);
            let p = softmax_tb(&z, 2.0, &b0).map(f64::from);
            logits.push(z);
            labels.push(rng.weighted(&p) as u32);
        }
        let (v, t) = logits.split_at(3000);
        let (vy, ty) = labels.split_at(3000);
        let (temp, bias) = fit_temperature_bias(v, vy).expect("in bounds");
        assert!((temp - 2.0).abs() < 0.15, "{temp}");
        for (b, want) in bias.iter().zip(b0) {
            assert!((b - want).abs() < 0.15, "{bias:?}");
        }
        assert!(bias.iter().sum::<f64>().abs() < 1e-9, "{bias:?}");
        let c = calibrate((v, vy), (t, ty));
        let [alone, with_bias] = c.valid_cv_nll.expect("folded");
        assert!(alone - with_bias > c.valid_cv_nll_se.expect("se"), "{c:?}");
        assert_eq!(c.bias, bias);
        assert!(c.valid_nll_after < nll(v, vy, temp));
        let [a0, a1] = c.test_accuracy.expect("accuracy");
        assert!(a1 > a0, "{a0} {a1}");
        assert_eq!(
            c.test_confusion_after
                .expect("confusion")
                .iter()
                .flatten()
                .sum::<usize>(),
            3000
        );
        let p = c.probs(&[0.0; 4]);
        assert!(p[0] > p[1] && p[1] > p[2] && p[2] > p[3], "{p:?}");
    }

    /// Calibrated logits: no bias is worth its parameters, and a split too small to
    /// fold keeps temperature alone without trying.
    #[test]
    fn the_bias_is_used_only_where_validation_asks_for_it() {
        let mut rng = Rng::for_stream(6, &[1]);
        let (mut logits, mut labels) = (Vec::new(), Vec::new());
        for _ in 0..4000 {
            let z: [f32; 4] = std::array::from_fn(|_| (2.0 * rng.normal()) as f32);
            let p = softmax_t(&z, 1.0).map(f64::from);
            logits.push(z);
            labels.push(rng.weighted(&p) as u32);
        }
        let (_, bias) = fit_temperature_bias(&logits, &labels).expect("in bounds");
        assert!(bias.iter().all(|b| b.abs() < 0.1), "{bias:?}");
        // Folded, the bias does not earn its three parameters on calibrated logits.
        let (v, t) = logits.split_at(2000);
        let (vy, ty) = labels.split_at(2000);
        let c = calibrate((v, vy), (t, ty));
        assert!(
            c.valid_cv_nll.is_some() && c.valid_cv_nll_se.is_some(),
            "{c:?}"
        );
        assert_eq!(c.bias, [0.0; 4], "{c:?}");
        assert_eq!(c.test_accuracy.map(|a| a[0]), c.test_accuracy.map(|a| a[1]));
        // Far-off logits put the minimum out of bounds: no bias, not a wild one.
        assert_eq!(fit_temperature_bias(&[[0.0; 4]; 40], &[0; 40]), None);
        assert_eq!(fit_temperature_bias(&logits[..10], &labels[..10]), None);
        let small = calibrate(
            (&logits[..100], &labels[..100]),
            (&logits[100..200], &labels[100..200]),
        );
        assert_eq!(small.bias, [0.0; 4]);
        assert_eq!(small.valid_cv_nll, None);
        // A manifest written before the bias existed reads as temperature alone.
        let old = r#"{"temperature": 1.5, "valid_nll_before": 1.0, "valid_nll_after": 0.9,
            "test_ece_before": 0.1, "test_ece_after": 0.05, "valid_samples": 10, "test_samples": 10}"#;
        let c: Calibration = serde_json::from_str(old).expect("old manifest");
        assert_eq!(c.bias, [0.0; 4]);
        assert_eq!(
            c.probs(&[1.5, 0.0, 0.0, 0.0]),
            softmax_t(&[1.5, 0.0, 0.0, 0.0], 1.5)
        );
    }

    #[test]
    fn too_few_samples_keep_the_temperature_at_one() {
        let logits = vec![[5.0f32, 0.0, 0.0, 0.0]; 10];
        let labels = vec![0u32; 10];
        assert_eq!(fit_temperature(&logits, &labels), 1.0);
        assert_eq!(fit_temperature(&[], &[]), 1.0);
    }

    #[test]
    fn ece_of_a_calibrated_predictor_is_small() {
        let probs = vec![[0.5f32, 0.5, 0.0, 0.0]; 1000];
        let labels: Vec<u32> = (0..1000).map(|i| (i % 2) as u32).collect();
        assert!(ece(&probs, &labels) < 1e-6);
    }

    #[test]
    fn the_ece_floor_is_what_a_calibrated_predictor_shows() {
        // Labels drawn from the probabilities: their ECE lands inside the floor's
        // range, which shrinks with more samples and is not zero.
        let mut rng = Rng::for_stream(9, &[1]);
        let probs: Vec<[f32; 4]> = (0..500)
            .map(|_| {
                let a = rng.uniform() as f32;
                let b = (1.0 - a) * rng.uniform() as f32;
                [a, b, (1.0 - a - b) * 0.5, (1.0 - a - b) * 0.5]
            })
            .collect();
        let (mean, p95) = ece_floor(&probs, 400, 2);
        assert!(mean > 0.01 && mean < 0.1, "{mean}");
        assert!(p95 > mean, "{p95} {mean}");
        let labels: Vec<u32> = probs
            .iter()
            .map(|p| rng.weighted(&p.map(f64::from)) as u32)
            .collect();
        assert!(ece(&probs, &labels) < p95 * 1.5, "{}", ece(&probs, &labels));
        let many: Vec<[f32; 4]> = probs.iter().cycle().take(8000).copied().collect();
        let (mean_many, _) = ece_floor(&many, 100, 2);
        assert!(mean_many < mean / 2.0, "{mean_many} {mean}");
        // A sharpened predictor (T = 0.6 on calibrated logits) is well above its floor.
        let sure: Vec<[f32; 4]> = many
            .iter()
            .map(|p| softmax_t(&p.map(f32::ln), 0.6))
            .collect();
        let drawn: Vec<u32> = many
            .iter()
            .map(|p| rng.weighted(&p.map(f64::from)) as u32)
            .collect();
        assert!(ece(&sure, &drawn) > 3.0 * ece_floor(&sure, 100, 2).1);
        assert_eq!(ece_floor(&[], 10, 1), (0.0, 0.0));
    }
}
