//! Calibrated likelihoods: temperature scaling of D's class logits (Guo et al. 2017,
//! "On Calibration of Modern Neural Networks"), fitted on the validation split, with
//! the expected calibration error and a reliability diagram to show what it did.
//!
//! One scalar T divides every logit, so the ranking of classes (and the accuracy) is
//! unchanged; only how sure the probabilities are moves. The node and `predict`
//! apply the T recorded in the model directory's manifest.

use std::path::Path;

use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};

use crate::draw::draw_text;
use crate::error::ModelError;

/// Bins of the expected calibration error and the reliability diagram.
pub const BINS: usize = 10;

/// What calibration fitted and measured, recorded in the model manifest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Class logits are divided by this before the softmax.
    pub temperature: f64,
    /// Mean negative log-likelihood on validation, before (T = 1) and after.
    pub valid_nll_before: f64,
    pub valid_nll_after: f64,
    /// Expected calibration error (top class, [`BINS`] equal-width bins) on test.
    pub test_ece_before: f64,
    pub test_ece_after: f64,
    pub valid_samples: usize,
    pub test_samples: usize,
    /// The ECE a perfectly calibrated predictor with the calibrated test
    /// probabilities would show on this many samples ([`ece_floor`]): the mean and
    /// 95th percentile over [`FLOOR_DRAWS`] draws. A 10-bin ECE on a few hundred
    /// samples is never 0; this says how much of `test_ece_after` is sampling. Absent
    /// (0) in manifests written before it.
    #[serde(default)]
    pub test_ece_floor_mean: f64,
    #[serde(default)]
    pub test_ece_floor_p95: f64,
}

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

/// Softmax of `logits / t`.
pub fn softmax_t(logits: &[f32; 4], t: f64) -> [f32; 4] {
    let z: Vec<f64> = logits.iter().map(|l| f64::from(*l) / t).collect();
    let max = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = z.iter().map(|v| (v - max).exp()).collect();
    let sum: f64 = e.iter().sum();
    [
        (e[0] / sum) as f32,
        (e[1] / sum) as f32,
        (e[2] / sum) as f32,
        (e[3] / sum) as f32,
    ]
}

/// Mean negative log-likelihood of the labels under temperature `t`.
pub fn nll(logits: &[[f32; 4]], labels: &[u32], t: f64) -> f64 {
    let mut sum = 0.0;
    for (l, y) in logits.iter().zip(labels) {
        let z: Vec<f64> = l.iter().map(|v| f64::from(*v) / t).collect();
        let max = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lse = max + z.iter().map(|v| (v - max).exp()).sum::<f64>().ln();
        sum += lse - z[*y as usize];
    }
    sum / labels.len().max(1) as f64
}

/// Validation splits smaller than this are not trusted to fit T (it stays 1): a
/// handful of separable samples would drive it to the search's lower bound.
pub const MIN_FIT_SAMPLES: usize = 30;
/// The range T is searched in and accepted from a manifest.
pub const TEMPERATURE_RANGE: (f64, f64) = (0.05, 100.0);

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

/// Expected calibration error: the count-weighted mean |accuracy - confidence|.
pub fn ece(probs: &[[f32; 4]], labels: &[u32]) -> f64 {
    let n = labels.len().max(1) as f64;
    reliability(probs, labels)
        .iter()
        .map(|b| b.count as f64 / n * (b.accuracy - b.confidence).abs())
        .sum()
}

/// Fits T on validation logits and measures NLL and ECE before and after.
pub fn calibrate(valid: (&[[f32; 4]], &[u32]), test: (&[[f32; 4]], &[u32])) -> Calibration {
    let t = fit_temperature(valid.0, valid.1);
    let probs = |logits: &[[f32; 4]], t: f64| -> Vec<[f32; 4]> {
        logits.iter().map(|l| softmax_t(l, t)).collect()
    };
    let (floor_mean, floor_p95) = ece_floor(&probs(test.0, t), FLOOR_DRAWS, 1);
    Calibration {
        temperature: t,
        valid_nll_before: nll(valid.0, valid.1, 1.0),
        valid_nll_after: nll(valid.0, valid.1, t),
        test_ece_before: ece(&probs(test.0, 1.0), test.1),
        test_ece_after: ece(&probs(test.0, t), test.1),
        valid_samples: valid.1.len(),
        test_samples: test.1.len(),
        test_ece_floor_mean: floor_mean,
        test_ece_floor_p95: floor_p95,
    }
}

/// A reliability diagram (PNG): per bin, the accuracy against the mean confidence,
/// before (left) and after (right) temperature scaling; the diagonal is perfect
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
            "confidence 0..1 (bars: accuracy, red: mean conf.)",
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
