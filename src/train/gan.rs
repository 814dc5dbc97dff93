//! Training of G and D on x_real (the paper's equations 3, 4, 5 and, for WGAN, 9): the
//! feature set, one trial of a method, its record and the evaluation; the networks
//! themselves are in [`crate::model::discriminator`] and [`crate::train::reference`].

use candle_core::{D, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::domain::class::CLASSES;
use crate::domain::class::{BinaryConfusion, binary_confusion_of_logits};
use crate::error::ModelError;
use crate::model::discriminator::*;
use crate::rng::Rng;
use crate::train::reference::gan::{Discriminator, Generator};
use crate::train::reference::layers::{Adam, bce_with_logits, cross_entropy};

/// x_real of every sample with labels and split membership.
#[derive(Debug, Clone)]
pub struct FeatureSet {
    pub layout: Layout,
    /// n x layout.width(), row-major, unscaled.
    pub x: Vec<f32>,
    pub y: Vec<u32>,
    pub train: Vec<usize>,
    pub valid: Vec<usize>,
    pub test: Vec<usize>,
}

impl FeatureSet {
    /// D's class logits for the samples `idx` (the columns of `inputs`).
    pub fn logits(
        &self,
        d: &Discriminator,
        idx: &[usize],
    ) -> Result<Vec<[f32; CLASSES]>, ModelError> {
        if idx.is_empty() {
            return Ok(Vec::new());
        }
        d.class_logits(&self.rows(idx, d.config.inputs)?)
    }

    /// The labels of the samples `idx`.
    pub fn labels(&self, idx: &[usize]) -> Vec<u32> {
        idx.iter().map(|&i| self.y[i]).collect()
    }

    /// The rows `idx` restricted to the columns of `inputs`, row-major, unscaled.
    pub fn rows_vec(&self, idx: &[usize], inputs: Inputs) -> Vec<f32> {
        let w = self.layout.width();
        let r = inputs.range(self.layout);
        let mut out = Vec::with_capacity(idx.len() * r.len());
        for &i in idx {
            out.extend_from_slice(&self.x[i * w..(i + 1) * w][r.clone()]);
        }
        out
    }

    fn rows(&self, idx: &[usize], inputs: Inputs) -> Result<Tensor, ModelError> {
        let w = self.layout.width();
        let r = inputs.range(self.layout);
        let mut out = Vec::with_capacity(idx.len() * r.len());
        for &i in idx {
            out.extend_from_slice(&self.x[i * w..(i + 1) * w][r.clone()]);
        }
        Ok(Tensor::from_vec(
            out,
            (idx.len(), inputs.dim(self.layout)),
            &Device::Cpu,
        )?)
    }

    /// Per-column 1 / max |x| over the training rows (1 for all-zero columns).
    pub fn input_scale(&self, inputs: Inputs) -> Vec<f32> {
        let w = self.layout.width();
        let mut m = vec![0.0f32; inputs.dim(self.layout)];
        for &i in &self.train {
            let row = &self.x[i * w..(i + 1) * w];
            for (k, &v) in row[inputs.range(self.layout)].iter().enumerate() {
                m[k] = m[k].max(v.abs());
            }
        }
        m.iter()
            .map(|&a| if a > 1e-12 { 1.0 / a } else { 1.0 })
            .collect()
    }
}

/// One epoch's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Means over the epoch's steps; J_S and J_G are 0 for the baseline.
    pub j_d: f64,
    pub j_s: f64,
    pub j_c: f64,
    pub j_g: f64,
    /// Mean p(real | x_fake) (GAN, CGAN) or critic value of fakes (WGAN, WGAN-GP),
    /// over the epoch's G steps.
    pub d_fake: f64,
    pub train_acc: f64,
    pub valid_acc: f64,
    pub test_acc: f64,
    /// WGAN-GP's penalty term (weighted), mean over the critic steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub j_gp: Option<f64>,
    /// Share of D's real and fake rows its source head tells apart (real and fake
    /// alike weighted), over the epoch's D steps: p(real) above one half for GAN and
    /// CGAN, a critic value on the right side of the midpoint of the two batches'
    /// means for the Wasserstein methods. None for the baseline and for records made
    /// before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source_acc: Option<f64>,
    /// G's output spread over the real rows' (each the mean over columns of the
    /// batch's standard deviation, at D's scale), over the epoch's D steps: near 0 is
    /// a collapsed G.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fake_spread: Option<f64>,
}

/// What one trial of one configuration gave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    pub method: Method,
    pub inputs: Inputs,
    pub structure: usize,
    pub seed: u64,
    pub epochs: Vec<EpochRecord>,
    /// The epoch of best validation accuracy (of those tied there, the one of lowest
    /// validation NLL), and the accuracies there.
    pub best_epoch: usize,
    pub valid_acc: f64,
    pub test_acc: f64,
    /// Test confusion counts at the best epoch, [true][predicted].
    pub confusion: Confusion,
    /// Test A1+A2 against A3+A4 at the best epoch, decided by the sum of the
    /// probabilities as the paper does; none in records made before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub binary: Option<BinaryConfusion>,
    /// Why the trial counts as not converged, if it does (see [`judge`]).
    pub failure: Option<String>,
    pub seconds: f64,
}

impl TrialResult {
    pub fn converged(&self) -> bool {
        self.failure.is_none()
    }
}

/// One configuration to train.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrialSpec {
    pub method: Method,
    pub inputs: Inputs,
    pub structure: usize,
    pub seed: u64,
}

/// A trial's D (with the input scale of the training split) and G, from its seed; and
/// that scale.
fn networks(
    spec: TrialSpec,
    data: &FeatureSet,
) -> Result<(Discriminator, Generator, Vec<f32>), ModelError> {
    let hidden = structure_hidden(spec.structure).ok_or_else(|| {
        ModelError::BadInput(format!("no D structure ({}); 1 to 5 exist", spec.structure))
    })?;
    let dim = spec.inputs.dim(data.layout);
    let d = Discriminator::new(
        DiscriminatorConfig {
            inputs: spec.inputs,
            input_dim: dim,
            structure: spec.structure,
            hidden: hidden.to_vec(),
            method: spec.method,
        },
        spec.seed,
    )?;
    let scale = data.input_scale(spec.inputs);
    d.set_input_scale(&scale)?;
    let g = Generator::new(dim, spec.method == Method::Cgan, spec.seed)?;
    Ok((d, g, scale))
}

/// Which loop trains a trial's D (and G).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trainer {
    /// The plain networks (`model::kernel`, `train::plain`).
    Fast,
    /// candle's autograd (`train_trial_candle`).
    Candle,
}

impl Trainer {
    /// One trial on this loop: its record and D at its best epoch.
    pub fn train(
        self,
        spec: TrialSpec,
        training: &GanTraining,
        data: &FeatureSet,
    ) -> Result<(TrialResult, Discriminator), ModelError> {
        match self {
            Trainer::Fast => train_trial(spec, training, data),
            Trainer::Candle => train_trial_candle(spec, training, data),
        }
    }
}

/// Trains D (and G) for one trial; returns the record and D at its best epoch.
///
/// The networks run on [`crate::model::kernel`] (plain buffers on the `gemm` kernel); the
/// trial is the same as [`train_trial_candle`]'s, step for step and draw for draw
/// (a test compares their first epochs), but floats round differently, so the same
/// seed gives nearby rather than identical records.
pub fn train_trial(
    spec: TrialSpec,
    training: &GanTraining,
    data: &FeatureSet,
) -> Result<(TrialResult, Discriminator), ModelError> {
    use crate::model::discriminator::FastD;
    use crate::train::plain::{
        FastG, Opt, add_log_sum_exp_grad, bce, column_means, cross_entropy as ce, log_sum_exp_rows,
        mean, mean_sigmoid,
    };
    let start = std::time::Instant::now();
    let (d, g, scale) = networks(spec, data)?;
    let dim = scale.len();
    let mut fd = FastD::from_candle(&d)?;
    let mut fg = FastG::from_candle(&g)?;
    training
        .check()
        .map_err(|e| ModelError::BadInput(format!("D's training: {e}")))?;
    let mut opt_d = Opt::new(training.optimizer(spec.method));
    let mut opt_g = Opt::new(training.optimizer(spec.method));
    let critic = training.critic(spec.method);
    let critic_steps = critic.map_or(1, |c| c.critic_steps);
    let gp_weight = critic.map_or(0.0, |c| c.gp_weight);
    let mut rng = Rng::for_stream(spec.seed, &[0x7]);

    let mut train_x = data.rows_vec(&data.train, spec.inputs);
    for row in train_x.chunks_exact_mut(dim) {
        for (v, s) in row.iter_mut().zip(&scale) {
            *v *= s;
        }
    }
    let valid_x = data.rows_vec(&data.valid, spec.inputs);
    let test_x = data.rows_vec(&data.test, spec.inputs);
    let train_y: Vec<u32> = data.train.iter().map(|&i| data.y[i]).collect();
    let valid_y: Vec<u32> = data.valid.iter().map(|&i| data.y[i]).collect();
    let test_y: Vec<u32> = data.test.iter().map(|&i| data.y[i]).collect();
    let evaluate = |fd: &mut FastD, x: &[f32], y: &[u32]| -> Scores {
        if y.is_empty() {
            return Scores::default();
        }
        Scores::of(&fd.class_logits(x, y.len()), y)
    };

    let wasserstein = spec.method.wasserstein();
    let mut d_steps = 0usize;
    let mut order: Vec<usize> = (0..train_y.len()).collect();
    let mut epochs = Vec::new();
    type Best = (usize, f64, f64, Confusion, BinaryConfusion);
    let mut best: Option<Best> = None;
    let mut best_valid: Option<(f64, f64)> = None;
    let mut best_weights = Vec::new();
    let mut failure = None;
    // The average's decay per step, from its horizon in epochs; the warm-up (the
    // decay grows as (1 + t) / (10 + t)) keeps the first epochs from being pulled
    // towards the random initial weights.
    let steps_per_epoch = order
        .chunks(training.batch)
        .filter(|c| c.len() >= 2)
        .count();
    if let Some(h) = training.ema_epochs.filter(|h| !(h.is_finite() && *h > 0.0)) {
        return Err(ModelError::BadInput(format!(
            "the weight average's horizon must be a positive number of epochs, not {h}"
        )));
    }
    let ema_decay = training
        .ema_epochs
        .map(|h| (-1.0 / (h * steps_per_epoch.max(1) as f64)).exp());
    // Without the average there is nothing to copy (D (4) is 6 MB of weights).
    let mut ema = if ema_decay.is_some() {
        fd.snapshot()
    } else {
        Vec::new()
    };
    let mut raw = Vec::new();
    let mut ema_steps = 0u64;
    // Buffers of one step, kept across steps.
    let (mut xb, mut gs, mut gc, mut dfake) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut labels, mut pred, mut interp) = (Vec::new(), Vec::new(), Vec::new());
    let (mut sb, mut cb, mut gfeat) = (Vec::new(), Vec::new(), Vec::new());
    let (mut mean_real, mut mean_fake) = (Vec::new(), Vec::new());
    let width = fd.trunk.last().map_or(0, |l| l.outputs);
    // The semi-supervised techniques are equation 3's; the critics keep theirs.
    let improved = if wasserstein {
        Improved::PAPER
    } else {
        training.improved
    };
    'epochs: for epoch in 0..training.epochs {
        rng.shuffle(&mut order);
        let mut tally = Tally::default();
        let (mut correct, mut seen) = (0usize, 0usize);
        for chunk in order.chunks(training.batch) {
            // G's batch norm needs two samples at least.
            if chunk.len() < 2 {
                continue;
            }
            let n = chunk.len();
            xb.clear();
            labels.clear();
            for &i in chunk {
                xb.extend_from_slice(&train_x[i * dim..(i + 1) * dim]);
                labels.push(train_y[i]);
            }
            if spec.method.adversarial() {
                let cond = (spec.method == Method::Cgan).then_some(labels.as_slice());
                // D's step on [real; fake] as one batch of 2n (D has no batch norm,
                // so this is the sum of the two passes).
                xb.extend_from_slice(fg.sample(n, cond, &mut rng));
                let spread = fake_spread(&xb, n, dim);
                let (s, c) = fd.forward(&xb, 2 * n);
                // With K+1 classes the real/fake logit is the class logits'
                // log-sum-exp (the source head unused).
                cb.clear();
                cb.extend_from_slice(c);
                if improved.k_plus_one {
                    log_sum_exp_rows(c, &mut sb);
                } else {
                    sb.clear();
                    sb.extend_from_slice(s);
                }
                let (s, c) = (sb.as_slice(), cb.as_slice());
                let source = source_accuracy(s, n, wasserstein);
                gc.clear();
                gc.resize(2 * n * CLASSES, 0.0);
                gs.clear();
                gs.resize(2 * n, 0.0);
                let j_c = ce(
                    &c[..n * CLASSES],
                    &labels,
                    training.lambda as f32,
                    &mut gc,
                    &mut pred,
                );
                let j_s = if wasserstein {
                    // Equation (9).
                    let v = 0.5 * (mean(&s[n..]) - mean(&s[..n]));
                    gs[..n].fill(-0.5 / n as f32);
                    gs[n..].fill(0.5 / n as f32);
                    v
                } else {
                    // Equation (3), the real rows' target smoothed where asked.
                    let (a, b) = gs.split_at_mut(n);
                    let real = improved.real_label as f32;
                    0.5 * (bce(&s[..n], real, 0.5, a) + bce(&s[n..], 0.0, 0.5, b))
                };
                if improved.k_plus_one {
                    add_log_sum_exp_grad(c, &gs, &mut gc);
                    fd.backward(2 * n, None, Some(&gc), true, None);
                } else {
                    fd.backward(2 * n, Some(&gs), Some(&gc), true, None);
                }
                let j_gp = if gp_weight > 0.0 {
                    // Points on the lines between real and fake rows, one uniform
                    // draw per pair (Gulrajani et al.); the penalty's gradient joins
                    // the step's.
                    interp.clear();
                    for i in 0..n {
                        let e = rng.uniform() as f32;
                        let (r, f) = (
                            &xb[i * dim..(i + 1) * dim],
                            &xb[(n + i) * dim..(n + i + 1) * dim],
                        );
                        interp.extend(r.iter().zip(f).map(|(r, f)| e * r + (1.0 - e) * f));
                    }
                    // Equation 9 halves the Wasserstein estimate, so the penalty
                    // takes half its weight to keep Gulrajani et al.'s balance.
                    fd.gradient_penalty(&interp, n, 0.5 * gp_weight as f32)
                } else {
                    0.0
                };
                opt_d.step(fd.params_mut());
                if spec.method == Method::Wgan {
                    let clip = |l: &mut crate::model::kernel::Dense| {
                        let c = if training.wgan_clip_fan_in {
                            training.wgan_clip / (l.inputs as f64).sqrt()
                        } else {
                            training.wgan_clip
                        } as f32;
                        for v in l.w.value.iter_mut().chain(l.b.value.iter_mut()) {
                            *v = v.clamp(-c, c);
                        }
                    };
                    fd.trunk.iter_mut().for_each(clip);
                    fd.source.iter_mut().for_each(clip);
                }
                d_steps += 1;
                let finite = tally.add_d(
                    spec.method,
                    training.lambda,
                    [f64::from(j_s), f64::from(j_c), f64::from(j_gp)],
                    Some((source, spread)),
                );
                // G's step after every `critic_steps` D steps: J_G = -J_S, whose
                // G-dependent part is the fake term, or feature matching.
                let finite = finite
                    && (!d_steps.is_multiple_of(critic_steps) || {
                        if improved.feature_matching {
                            // The real rows' mean features, as D sees them now.
                            fd.forward(&xb[..n * dim], n);
                            column_means(fd.features(), width, &mut mean_real);
                        }
                        let fake = fg.sample(n, cond, &mut rng);
                        let (s_fake, c_fake) = fd.forward(fake, n);
                        if improved.k_plus_one {
                            cb.clear();
                            cb.extend_from_slice(c_fake);
                            log_sum_exp_rows(c_fake, &mut sb);
                        } else {
                            sb.clear();
                            sb.extend_from_slice(s_fake);
                        }
                        let s_fake = sb.as_slice();
                        gs.clear();
                        gs.resize(n, 0.0);
                        let (j_g, d_fake) = if wasserstein {
                            gs.fill(-0.5 / n as f32);
                            let (j_g, d_fake) = (-0.5 * mean(s_fake), mean(s_fake));
                            fd.backward(n, Some(&gs), None, false, Some(&mut dfake));
                            (j_g, d_fake)
                        } else if improved.feature_matching {
                            column_means(fd.features(), width, &mut mean_fake);
                            let mut j_g = 0.0f32;
                            gfeat.clear();
                            for (f, r) in mean_fake.iter_mut().zip(&mean_real) {
                                let diff = *f - r;
                                j_g += diff * diff;
                                *f = 2.0 * diff / n as f32;
                            }
                            for _ in 0..n {
                                gfeat.extend_from_slice(&mean_fake);
                            }
                            let d_fake = mean_sigmoid(s_fake);
                            fd.backward_from_features(n, &gfeat, &mut dfake);
                            (j_g, d_fake)
                        } else {
                            let d_fake = mean_sigmoid(s_fake);
                            let j_g = -0.5 * bce(s_fake, 0.0, -0.5, &mut gs);
                            if improved.k_plus_one {
                                gc.clear();
                                gc.resize(n * CLASSES, 0.0);
                                add_log_sum_exp_grad(&cb, &gs, &mut gc);
                                fd.backward(n, None, Some(&gc), false, Some(&mut dfake));
                            } else {
                                fd.backward(n, Some(&gs), None, false, Some(&mut dfake));
                            }
                            (j_g, d_fake)
                        };
                        fg.backward(n, &dfake);
                        opt_g.step(fg.params_mut());
                        tally.add_g(f64::from(j_g), f64::from(d_fake))
                    });
                if !finite {
                    failure = Some(format!("non-finite loss at epoch {epoch}"));
                    break 'epochs;
                }
            } else {
                let (_, c) = fd.forward(&xb, n);
                gc.clear();
                gc.resize(n * CLASSES, 0.0);
                let j_c = ce(c, &labels, 1.0, &mut gc, &mut pred);
                fd.backward(n, None, Some(&gc), true, None);
                opt_d.step(fd.params_mut());
                if !tally.add_d(
                    spec.method,
                    training.lambda,
                    [0.0, f64::from(j_c), 0.0],
                    None,
                ) {
                    failure = Some(format!("non-finite loss at epoch {epoch}"));
                    break 'epochs;
                }
            }
            if let Some(decay) = ema_decay {
                let t = ema_steps as f64;
                let k = decay.min((1.0 + t) / (10.0 + t)) as f32;
                for (a, p) in ema.iter_mut().zip(fd.params()) {
                    for (a, &v) in a.iter_mut().zip(&p.value) {
                        *a = k * *a + (1.0 - k) * v;
                    }
                }
                ema_steps += 1;
            }
            correct += pred.iter().zip(&labels).filter(|(a, b)| a == b).count();
            seen += n;
        }
        // With the average, the epoch is judged (and kept) by the averaged weights;
        // training goes on from the raw ones.
        if ema_decay.is_some() {
            fd.snapshot_into(&mut raw);
            fd.restore(&ema);
        }
        let valid = evaluate(&mut fd, &valid_x, &valid_y);
        let test = evaluate(&mut fd, &test_x, &test_y);
        let (valid_acc, valid_nll, test_acc) = (valid.accuracy, valid.nll, test.accuracy);
        epochs.push(tally.record(
            spec.method,
            correct as f64 / seen.max(1) as f64,
            valid_acc,
            test_acc,
        ));
        if improves(valid_acc, valid_nll, best_valid) {
            best_valid = Some((valid_acc, valid_nll));
            best = Some((epoch, valid_acc, test_acc, test.confusion, test.binary));
            fd.snapshot_into(&mut best_weights);
        }
        if ema_decay.is_some() {
            fd.restore(&raw);
        }
    }
    let best = match best {
        Some(b) => {
            fd.restore(&best_weights);
            b
        }
        None => (0, 0.0, 0.0, [[0; CLASSES]; CLASSES], [[0; 2]; 2]),
    };
    fd.write_to(&d)?;
    Ok((record(spec, epochs, best, failure, &valid_y, start), d))
}

/// One epoch's step losses, summed for their means.
#[derive(Debug, Default)]
struct Tally {
    /// Over D's steps: J_D, J_S, J_C, the penalty, the source accuracy, G's spread.
    d: [f64; 6],
    d_steps: usize,
    /// D steps that measured the source accuracy and G's spread.
    d_measured: usize,
    /// Over G's steps: J_G, D(x_fake).
    g: [f64; 2],
    g_steps: usize,
}

impl Tally {
    /// Adds a D step's [J_S, J_C, penalty] and, where measured, (source accuracy, G's
    /// spread) (J_D follows from them); false, adding nothing, when one is not
    /// finite.
    fn add_d(
        &mut self,
        method: Method,
        lambda: f64,
        [j_s, j_c, gp]: [f64; 3],
        measured: Option<(f64, f64)>,
    ) -> bool {
        let (acc, spread) = measured.unwrap_or((0.0, 0.0));
        if ![j_s, j_c, gp, acc, spread].iter().all(|v| v.is_finite()) {
            return false;
        }
        let j_d = if method.adversarial() {
            j_s + lambda * j_c + gp
        } else {
            j_c
        };
        for (s, v) in self.d.iter_mut().zip([j_d, j_s, j_c, gp, acc, spread]) {
            *s += v;
        }
        self.d_steps += 1;
        self.d_measured += usize::from(measured.is_some());
        true
    }

    /// Adds a G step's J_G and D(x_fake); false, adding nothing, when one is not
    /// finite.
    fn add_g(&mut self, j_g: f64, d_fake: f64) -> bool {
        if !(j_g.is_finite() && d_fake.is_finite()) {
            return false;
        }
        self.g[0] += j_g;
        self.g[1] += d_fake;
        self.g_steps += 1;
        true
    }

    fn record(&self, method: Method, train_acc: f64, valid_acc: f64, test_acc: f64) -> EpochRecord {
        let k = self.d_steps.max(1) as f64;
        let kg = self.g_steps.max(1) as f64;
        let km = self.d_measured as f64;
        let measured = |v: f64| (self.d_measured > 0).then_some(v / km);
        EpochRecord {
            j_d: self.d[0] / k,
            j_s: self.d[1] / k,
            j_c: self.d[2] / k,
            j_g: self.g[0] / kg,
            d_fake: self.g[1] / kg,
            train_acc,
            valid_acc,
            test_acc,
            j_gp: (method == Method::WganGp).then_some(self.d[3] / k),
            source_acc: measured(self.d[4]),
            fake_spread: measured(self.d[5]),
        }
    }
}

/// Share of a [real; fake] batch of 2n source logits that D tells apart (see
/// [`EpochRecord::source_acc`]).
fn source_accuracy(s: &[f32], n: usize, wasserstein: bool) -> f64 {
    let (real, fake) = s[..2 * n].split_at(n);
    let t = if wasserstein {
        0.5 * (real.iter().sum::<f32>() + fake.iter().sum::<f32>()) / n as f32
    } else {
        0.0
    };
    let right = real.iter().filter(|&&v| v > t).count() + fake.iter().filter(|&&v| v < t).count();
    right as f64 / (2 * n) as f64
}

/// G's spread over the real rows' in a [real; fake] batch of 2n rows of `dim` (see
/// [`EpochRecord::fake_spread`]); 1 where the real rows do not vary.
fn fake_spread(x: &[f32], n: usize, dim: usize) -> f64 {
    let spread = |rows: &[f32]| -> f64 {
        let mut total = 0.0;
        for j in 0..dim {
            let col = rows.chunks_exact(dim).map(|r| f64::from(r[j]));
            let (s, s2) = col.fold((0.0, 0.0), |(a, b), v| (a + v, b + v * v));
            let m = s / n as f64;
            total += (s2 / n as f64 - m * m).max(0.0).sqrt();
        }
        total / dim.max(1) as f64
    };
    let real = spread(&x[..n * dim]);
    if real <= 1e-12 {
        return 1.0;
    }
    spread(&x[n * dim..2 * n * dim]) / real
}

/// A trial's record from its epochs and its best one (epoch, validation and test
/// accuracy, test confusions), judged for convergence.
fn record(
    spec: TrialSpec,
    epochs: Vec<EpochRecord>,
    (best_epoch, valid_acc, test_acc, confusion, binary): (
        usize,
        f64,
        f64,
        Confusion,
        BinaryConfusion,
    ),
    failure: Option<String>,
    valid_y: &[u32],
    start: std::time::Instant,
) -> TrialResult {
    let failure = failure.or_else(|| {
        judge(
            spec.method,
            valid_acc,
            majority_share(valid_y),
            epochs.get(best_epoch),
        )
    });
    TrialResult {
        method: spec.method,
        inputs: spec.inputs,
        structure: spec.structure,
        seed: spec.seed,
        epochs,
        best_epoch,
        valid_acc,
        test_acc,
        confusion,
        binary: Some(binary),
        failure,
        seconds: start.elapsed().as_secs_f64(),
    }
}

/// The first index of the largest value.
fn argmax(row: &[f32; CLASSES]) -> usize {
    let mut best = 0;
    for c in 1..CLASSES {
        if row[c] > row[best] {
            best = c;
        }
    }
    best
}

/// [`train_trial`] written in candle tensor ops, as it was before [`crate::model::kernel`]: the
/// reference the fast trial is compared against in the tests.
pub fn train_trial_candle(
    spec: TrialSpec,
    training: &GanTraining,
    data: &FeatureSet,
) -> Result<(TrialResult, Discriminator), ModelError> {
    training
        .check()
        .map_err(|e| ModelError::BadInput(format!("D's training: {e}")))?;
    if training.ema_epochs.is_some() {
        return Err(ModelError::BadInput(
            "the weight average (--ema-epochs) is only in the fast trainer (--trainer fast)".into(),
        ));
    }
    // The reference loop is the paper's procedure: one D step per G step on Adam.
    // WGAN-GP's penalty needs the input gradient's own gradient, which candle's
    // autograd does not give.
    if let Some(what) = training.candle_refuses(spec.method) {
        return Err(ModelError::BadInput(format!(
            "{what} is only in the fast trainer (--trainer fast); the candle loop trains one critic step per G step on Adam"
        )));
    }
    let Optimizer::Adam { lr, beta1, beta2 } = training.optimizer(spec.method) else {
        return Err(ModelError::BadInput(
            "the candle loop trains on Adam only (--trainer fast)".into(),
        ));
    };
    let start = std::time::Instant::now();
    let (d, g, _) = networks(spec, data)?;
    let mut adam_d = Adam::new(d.params.trainable(), lr, beta1, beta2)?;
    let mut adam_g = Adam::new(g.params.trainable(), lr, beta1, beta2)?;
    let mut rng = Rng::for_stream(spec.seed, &[0x7]);

    let train_x = d.scale(&data.rows(&data.train, spec.inputs)?)?;
    let valid_x = data.rows(&data.valid, spec.inputs)?;
    let test_x = data.rows(&data.test, spec.inputs)?;
    let train_y: Vec<u32> = data.train.iter().map(|&i| data.y[i]).collect();
    let valid_y: Vec<u32> = data.valid.iter().map(|&i| data.y[i]).collect();
    let test_y: Vec<u32> = data.test.iter().map(|&i| data.y[i]).collect();

    let mut order: Vec<usize> = (0..train_y.len()).collect();
    let mut epochs = Vec::new();
    // ((epoch, valid accuracy, test accuracy, test confusions), weights)
    type Best = ((usize, f64, f64, Confusion, BinaryConfusion), Vec<Tensor>);
    let mut best: Option<Best> = None;
    let mut best_valid: Option<(f64, f64)> = None;
    let mut failure = None;
    'epochs: for epoch in 0..training.epochs {
        rng.shuffle(&mut order);
        let mut tally = Tally::default();
        let (mut correct, mut seen) = (0usize, 0usize);
        for chunk in order.chunks(training.batch) {
            // G's batch norm needs two samples at least.
            if chunk.len() < 2 {
                continue;
            }
            let idx = Tensor::new(
                chunk
                    .iter()
                    .map(|&i| i as u32)
                    .collect::<Vec<_>>()
                    .as_slice(),
                &Device::Cpu,
            )?;
            let x = train_x.index_select(&idx, 0)?;
            let labels: Vec<u32> = chunk.iter().map(|&i| train_y[i]).collect();
            let y = Tensor::new(labels.as_slice(), &Device::Cpu)?;
            let n = chunk.len();
            let (s_real, c_real) = d.forward(&x)?;
            let j_c = cross_entropy(&c_real, &y)?;
            let pred: Vec<u32> = c_real.argmax(D::Minus1)?.to_vec1()?;
            correct += pred.iter().zip(&labels).filter(|(a, b)| a == b).count();
            seen += n;
            let (j_s_v, j_g_v, d_fake_v);
            if let Some(s_real) = s_real {
                let cond = (spec.method == Method::Cgan).then_some(labels.as_slice());
                let fake = g.sample(n, cond, &mut rng)?.detach();
                let (s_fake, _) = d.forward(&fake)?;
                let s_fake = s_fake.expect("adversarial D has a source head");
                let j_s = if spec.method.wasserstein() {
                    // Equation (9).
                    ((s_fake.mean_all()? - s_real.mean_all()?)? * 0.5)?
                } else {
                    // Equation (3).
                    ((bce_with_logits(&s_real, &s_real.ones_like()?)?
                        + bce_with_logits(&s_fake, &s_fake.zeros_like()?)?)?
                        * 0.5)?
                };
                let j_d = (&j_s + (&j_c * training.lambda)?)?;
                adam_d.backward_step(&j_d)?;
                if spec.method == Method::Wgan {
                    let c = training.wgan_clip;
                    for v in d
                        .params
                        .trainable_with_prefix("trunk")
                        .chain(d.params.trainable_with_prefix("source"))
                    {
                        v.set(&v.as_tensor().clamp(-c, c)?)?;
                    }
                }
                // G's step: J_G = -J_S, whose G-dependent part is the fake term.
                let cond = (spec.method == Method::Cgan).then_some(labels.as_slice());
                let fake = g.sample(n, cond, &mut rng)?;
                let (s_fake, _) = d.forward(&fake)?;
                let s_fake = s_fake.expect("adversarial D has a source head");
                let j_g = if spec.method.wasserstein() {
                    (s_fake.mean_all()? * -0.5)?
                } else {
                    (bce_with_logits(&s_fake, &s_fake.zeros_like()?)? * -0.5)?
                };
                adam_g.backward_step(&j_g)?;
                j_s_v = f64::from(j_s.to_scalar::<f32>()?);
                j_g_v = f64::from(j_g.to_scalar::<f32>()?);
                d_fake_v = if spec.method.wasserstein() {
                    f64::from(s_fake.mean_all()?.to_scalar::<f32>()?)
                } else {
                    f64::from(
                        candle_nn::ops::sigmoid(&s_fake)?
                            .mean_all()?
                            .to_scalar::<f32>()?,
                    )
                };
            } else {
                adam_d.backward_step(&j_c)?;
                j_s_v = 0.0;
                j_g_v = 0.0;
                d_fake_v = 0.0;
            }
            let j_c_v = f64::from(j_c.to_scalar::<f32>()?);
            let finite = tally.add_d(spec.method, training.lambda, [j_s_v, j_c_v, 0.0], None)
                && (!spec.method.adversarial() || tally.add_g(j_g_v, d_fake_v));
            if !finite {
                failure = Some(format!("non-finite loss at epoch {epoch}"));
                break 'epochs;
            }
        }
        let valid = scores(&d, &valid_x, &valid_y)?;
        let test = scores(&d, &test_x, &test_y)?;
        let (valid_acc, valid_nll, test_acc) = (valid.accuracy, valid.nll, test.accuracy);
        epochs.push(tally.record(
            spec.method,
            correct as f64 / seen.max(1) as f64,
            valid_acc,
            test_acc,
        ));
        if improves(valid_acc, valid_nll, best_valid) {
            best_valid = Some((valid_acc, valid_nll));
            let b = (epoch, valid_acc, test_acc, test.confusion, test.binary);
            best = Some((b, d.params.snapshot()?));
        }
    }
    let (best, weights) = match best {
        Some(b) => b,
        None => (
            (0, 0.0, 0.0, [[0; CLASSES]; CLASSES], [[0; 2]; 2]),
            d.params.snapshot()?,
        ),
    };
    d.params.restore(&weights)?;
    Ok((record(spec, epochs, best, failure, &valid_y, start), d))
}

/// How far above the validation set's majority class a converged trial's best
/// validation accuracy must be (docs/decisions/0029).
pub const CONVERGED_MARGIN: f64 = 0.10;
/// The least G's output spread over the real rows' at the kept epoch: below it G has
/// collapsed onto a few points.
pub const MIN_FAKE_SPREAD: f64 = 0.10;
/// GAN and CGAN: the most of D's real and fake rows its source head may tell apart
/// at the kept epoch. Above it D rejects nearly every fake, and G's term, whose
/// gradient is p(real | x_fake) times D's (equation 3's), has gone quiet: the trial
/// is the DNN under another name. A Wasserstein critic's gradient does not vanish
/// when it separates (WGAN-GP holds it near 1), so the bound is not theirs. No lower
/// bound: a D at chance is the game's equilibrium, and a dead trunk shows in the
/// validation accuracy.
pub const MAX_SOURCE_ACC: f64 = 0.99;

/// Non-convergence, beyond a non-finite loss, judged alike for every method
/// (docs/decisions/0029): the best validation accuracy is less than
/// [`CONVERGED_MARGIN`] above always answering the validation set's most frequent
/// class; and, for the adversarial methods, at the kept epoch G has collapsed (its
/// spread under [`MIN_FAKE_SPREAD`] of the real rows') or, for GAN and CGAN, D's
/// real/fake accuracy is above [`MAX_SOURCE_ACC`]. Records without the last two measured (the candle
/// loop's) are judged on the first alone.
pub fn judge(
    method: Method,
    best_valid_acc: f64,
    majority_share: f64,
    kept: Option<&EpochRecord>,
) -> Option<String> {
    if best_valid_acc < majority_share + CONVERGED_MARGIN - 1e-9 {
        return Some(format!(
            "best validation accuracy {:.1} % is less than {:.0} points above the majority class ({:.1} %)",
            100.0 * best_valid_acc,
            100.0 * CONVERGED_MARGIN,
            100.0 * majority_share
        ));
    }
    let kept = kept?;
    if let Some(spread) = kept.fake_spread
        && spread < MIN_FAKE_SPREAD
    {
        return Some(format!(
            "G collapsed: its output spread is {:.3} of the real rows' at the kept epoch (under {MIN_FAKE_SPREAD})",
            spread
        ));
    }
    if let Some(acc) = kept.source_acc
        && !method.wasserstein()
        && (acc.is_nan() || acc > MAX_SOURCE_ACC)
    {
        return Some(format!(
            "D tells {:.1} % of real and fake rows apart at the kept epoch (over {:.0} %): G's term is quiet",
            100.0 * acc,
            100.0 * MAX_SOURCE_ACC
        ));
    }
    None
}

pub fn majority_share(labels: &[u32]) -> f64 {
    let mut c = [0usize; CLASSES];
    for &y in labels {
        c[y as usize] += 1;
    }
    *c.iter().max().unwrap_or(&0) as f64 / labels.len().max(1) as f64
}

/// What one split's answers score against its labels.
#[derive(Debug, Clone, Copy, Default)]
struct Scores {
    accuracy: f64,
    confusion: Confusion,
    /// Decided by the sum, as the paper binarises.
    binary: BinaryConfusion,
    /// Mean negative log-likelihood of the true classes.
    nll: f64,
}

impl Scores {
    fn of(logits: &[[f32; CLASSES]], y: &[u32]) -> Self {
        let mut confusion = [[0usize; CLASSES]; CLASSES];
        for (row, &t) in logits.iter().zip(y) {
            confusion[t as usize][argmax(row)] += 1;
        }
        let correct: usize = (0..CLASSES).map(|i| confusion[i][i]).sum();
        Self {
            accuracy: correct as f64 / y.len().max(1) as f64,
            confusion,
            binary: binary_confusion_of_logits(logits, y),
            nll: mean_nll(logits, y),
        }
    }
}

/// Accuracy and confusion counts of D on unscaled features.
pub fn evaluate(d: &Discriminator, x: &Tensor, y: &[u32]) -> Result<(f64, Confusion), ModelError> {
    scores(d, x, y).map(|s| (s.accuracy, s.confusion))
}

/// [`Scores`] of D on unscaled features.
fn scores(d: &Discriminator, x: &Tensor, y: &[u32]) -> Result<Scores, ModelError> {
    if y.is_empty() {
        return Ok(Scores::default());
    }
    let (_, logits) = d.forward(&d.scale(x)?)?;
    let rows: Vec<Vec<f32>> = logits.to_vec2()?;
    let rows: Vec<[f32; CLASSES]> = rows.iter().map(|r| std::array::from_fn(|k| r[k])).collect();
    Ok(Scores::of(&rows, y))
}

/// Mean negative log-likelihood of the classes `y` under the softmax of `logits`.
fn mean_nll(logits: &[[f32; CLASSES]], y: &[u32]) -> f64 {
    let total: f64 = logits
        .iter()
        .zip(y)
        .map(|(row, &t)| {
            let m = row
                .iter()
                .fold(f64::NEG_INFINITY, |a, &v| a.max(f64::from(v)));
            let z: f64 = row.iter().map(|&v| (f64::from(v) - m).exp()).sum();
            m + z.ln() - f64::from(row[t as usize])
        })
        .sum();
    total / y.len().max(1) as f64
}

/// Whether an epoch's validation accuracy and NLL beat the best so far: a higher
/// accuracy, or the same accuracy with a lower NLL. Why the tie-break: on the paper
/// preset's 106 validation samples one sample is 0.94 points, so the accuracy
/// plateaus and several epochs tie at its maximum (all ten trials of the shipped
/// configuration did); the first of them, which the accuracy alone keeps, is the
/// least trained. The NLL still tells the tied epochs apart, and it is the
/// validation criterion the calibration fits too.
fn improves(acc: f64, nll: f64, best: Option<(f64, f64)>) -> bool {
    best.is_none_or(|(a, n)| acc > a || (acc == a && nll < n))
}

/// Everything `mmcgan train` records besides the weights (learning curves).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainingRecord {
    pub extractor: Option<crate::train::extractor::ExtractorHistory>,
    pub trials: Vec<TrialResult>,
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn a_tie_at_the_best_accuracy_goes_to_the_lower_nll() {
        assert!(improves(0.5, 1.0, None));
        assert!(
            improves(0.6, 2.0, Some((0.5, 1.0))),
            "a higher accuracy wins"
        );
        assert!(!improves(0.4, 0.1, Some((0.5, 1.0))), "a lower one loses");
        assert!(
            improves(0.5, 0.9, Some((0.5, 1.0))),
            "a tie with a lower NLL wins"
        );
        assert!(
            !improves(0.5, 1.0, Some((0.5, 1.0))),
            "an exact tie keeps the first"
        );
        assert!(!improves(0.5, 1.1, Some((0.5, 1.0))));
    }

    #[test]
    fn mean_nll_is_the_cross_entropy_of_the_softmax() {
        // Equal logits: ln 4 whatever the class; one certain logit: about 0.
        let flat = [[0.0f32; CLASSES]];
        assert!((mean_nll(&flat, &[2]) - 4f64.ln()).abs() < 1e-12);
        let sure = [[0.0, 0.0, 40.0, 0.0]];
        assert!(mean_nll(&sure, &[2]) < 1e-12);
        assert!((mean_nll(&sure, &[0]) - 40.0).abs() < 1e-9);
        // Large logits do not overflow.
        let big = [[1000.0, 999.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]];
        let want = ((1.0 + (-1.0f64).exp()).ln() + 4f64.ln()) / 2.0;
        assert!((mean_nll(&big, &[0, 3]) - want).abs() < 1e-9);
    }

    /// Four Gaussian clusters in a 3 x 8 feature space, the class in every block.
    pub(crate) fn toy(n: usize, seed: u64) -> FeatureSet {
        let mut rng = Rng::new(seed);
        let block = 8;
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..n {
            let c = (i % CLASSES) as u32;
            for j in 0..3 * block {
                let centre = if j % CLASSES == c as usize { 2.0 } else { 0.0 };
                x.push((centre + 0.5 * rng.normal()) as f32);
            }
            y.push(c);
        }
        let idx: Vec<usize> = (0..n).collect();
        FeatureSet {
            layout: Layout::equal(block),
            x,
            y,
            train: idx[..n * 6 / 10].to_vec(),
            valid: idx[n * 6 / 10..n * 8 / 10].to_vec(),
            test: idx[n * 8 / 10..].to_vec(),
        }
    }

    /// Fast settings for the toy: the paper's rate is for a thousand samples and a
    /// hundred epochs.
    pub(crate) fn quick() -> GanTraining {
        GanTraining {
            epochs: 25,
            lr: 1e-3,
            wgan: CriticTraining {
                optimizer: Optimizer::RmsProp {
                    lr: 1e-3,
                    alpha: 0.99,
                },
                ..CriticTraining::arjovsky()
            },
            wgan_gp: CriticTraining {
                optimizer: Optimizer::Adam {
                    lr: 1e-3,
                    beta1: 0.0,
                    beta2: 0.9,
                },
                ..CriticTraining::gulrajani()
            },
            ..GanTraining::paper()
        }
    }

    #[test]
    fn the_fast_trial_follows_the_candle_trial() {
        // Same initial weights, batches and draws: the first epoch's means agree to
        // rounding; later epochs drift apart as rounding compounds, so only the
        // outcome is compared there.
        let data = toy(240, 2);
        // The candle loop is the paper's procedure: WGAN on one critic step and Adam.
        let training = GanTraining {
            epochs: 12,
            lr: 1e-3,
            wgan: CriticTraining {
                critic_steps: 1,
                optimizer: Optimizer::Adam {
                    lr: 1e-3,
                    beta1: 0.5,
                    beta2: 0.9,
                },
                gp_weight: 0.0,
            },
            ..GanTraining::paper()
        };
        for method in Method::ALL {
            let spec = TrialSpec {
                method,
                inputs: Inputs::ICV,
                structure: 2,
                seed: 7,
            };
            if method == Method::WganGp {
                let err = train_trial_candle(spec, &training, &data).unwrap_err();
                assert!(err.to_string().contains("fast trainer"), "{err}");
                continue;
            }
            let (fast, _) = train_trial(spec, &training, &data).expect("fast");
            let (slow, _) = train_trial_candle(spec, &training, &data).expect("candle");
            let (a, b) = (&fast.epochs[0], &slow.epochs[0]);
            for (name, x, y) in [
                ("j_d", a.j_d, b.j_d),
                ("j_s", a.j_s, b.j_s),
                ("j_c", a.j_c, b.j_c),
                ("j_g", a.j_g, b.j_g),
                ("d_fake", a.d_fake, b.d_fake),
            ] {
                assert!(
                    (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                    "{method:?} epoch 0 {name}: fast {x}, candle {y}"
                );
            }
            // One sample of slack: a tie between two classes may round either way.
            assert!(
                (a.train_acc - b.train_acc).abs() * data.train.len() as f64 <= 1.0 + 1e-9,
                "{method:?} epoch 0 training accuracy: {} against {}",
                a.train_acc,
                b.train_acc
            );
            assert!(
                (fast.test_acc - slow.test_acc).abs() <= 0.1,
                "{method:?}: test {} against {}",
                fast.test_acc,
                slow.test_acc
            );
        }
    }

    #[test]
    fn every_method_learns_separable_clusters() {
        let data = toy(400, 1);
        for method in Method::ALL {
            let spec = TrialSpec {
                method,
                inputs: Inputs::ICV,
                structure: 1,
                seed: 3,
            };
            let (r, d) = train_trial(spec, &quick(), &data).expect("train");
            assert_eq!(r.epochs.len(), 25);
            assert!(r.converged(), "{method:?}: {:?}", r.failure);
            assert!(r.test_acc > 0.9, "{method:?}: test {}", r.test_acc);
            let x = data.rows(&data.test, Inputs::ICV).expect("rows");
            let (acc, conf) = evaluate(
                &d,
                &x,
                &data.test.iter().map(|&i| data.y[i]).collect::<Vec<_>>(),
            )
            .expect("eval");
            assert_eq!(acc, r.test_acc, "D is restored to its best epoch");
            assert_eq!(conf.iter().flatten().sum::<usize>(), data.test.len());
            if method.adversarial() {
                assert!(r.epochs.iter().all(|e| e.j_s > 0.0 || method.wasserstein()));
                let e = &r.epochs[r.best_epoch];
                assert!(e.source_acc.is_some() && e.fake_spread.is_some(), "{e:?}");
            } else {
                assert!(r.epochs.iter().all(|e| e.source_acc.is_none()));
            }
            assert_eq!(
                r.epochs.iter().all(|e| e.j_gp.is_some_and(|p| p >= 0.0)),
                method == Method::WganGp,
                "{method:?}: only WGAN-GP has a penalty"
            );
            if method == Method::Wgan {
                // The critic (trunk and source head) stays in the box; the class
                // head is not part of it.
                let fd = crate::model::discriminator::FastD::from_candle(&d).expect("plain D");
                let c = quick().wgan_clip as f32;
                let inside = |l: &crate::model::kernel::Dense| {
                    l.w.value.iter().chain(&l.b.value).all(|v| v.abs() <= c)
                };
                assert!(fd.trunk.iter().all(inside) && fd.source.iter().all(inside));
                assert!(!inside(&fd.class), "the class head was clipped too");
            }
        }
    }

    #[test]
    fn the_semi_supervised_variants_learn_and_change_the_game() {
        let data = toy(400, 1);
        let spec = TrialSpec {
            method: Method::Cgan,
            inputs: Inputs::ICV,
            structure: 1,
            seed: 3,
        };
        let (paper, _) = train_trial(spec, &quick(), &data).expect("paper");
        for improved in [
            Improved {
                k_plus_one: true,
                ..Improved::PAPER
            },
            Improved {
                feature_matching: true,
                ..Improved::PAPER
            },
            Improved {
                real_label: 0.9,
                ..Improved::PAPER
            },
            Improved {
                k_plus_one: true,
                feature_matching: true,
                real_label: 0.9,
            },
        ] {
            let t = GanTraining {
                improved,
                ..quick()
            };
            let (r, _) = train_trial(spec, &t, &data).expect("train");
            assert!(r.test_acc > 0.9, "{improved:?}: test {}", r.test_acc);
            assert_ne!(
                r.epochs[0].j_s, paper.epochs[0].j_s,
                "{improved:?} changed nothing"
            );
            assert!(
                r.epochs
                    .iter()
                    .all(|e| e.j_g.is_finite() && e.source_acc.is_some())
            );
            if improved.feature_matching {
                // G's loss is a squared distance.
                assert!(r.epochs.iter().all(|e| e.j_g >= 0.0), "{improved:?}");
            }
            let err = train_trial_candle(spec, &t, &data).unwrap_err();
            assert!(err.to_string().contains("fast trainer"), "{err}");
            // The baseline has no game: its trial ignores them.
            let base = TrialSpec {
                method: Method::Baseline,
                ..spec
            };
            assert_eq!(
                train_trial(base, &t, &data).expect("b").0.epochs,
                train_trial(base, &quick(), &data).expect("b").0.epochs
            );
        }
        let bad = GanTraining {
            improved: Improved {
                real_label: 0.3,
                ..Improved::PAPER
            },
            ..quick()
        };
        assert!(matches!(
            train_trial(spec, &bad, &data),
            Err(ModelError::BadInput(_))
        ));
    }

    #[test]
    fn wgan_takes_critic_steps_per_g_step() {
        // The same trial with one critic step and with five: G trains at other times,
        // so the records differ; the candle loop refuses five.
        let data = toy(240, 4);
        let spec = TrialSpec {
            method: Method::Wgan,
            inputs: Inputs::ICV,
            structure: 1,
            seed: 5,
        };
        let five = GanTraining {
            epochs: 2,
            ..quick()
        };
        let one = GanTraining {
            wgan: CriticTraining {
                critic_steps: 1,
                ..five.wgan
            },
            ..five
        };
        let (a, _) = train_trial(spec, &five, &data).expect("five");
        let (b, _) = train_trial(spec, &one, &data).expect("one");
        assert_ne!(a.epochs[0].j_g, b.epochs[0].j_g);
        let err = train_trial_candle(spec, &five, &data).unwrap_err();
        assert!(err.to_string().contains("fast trainer"), "{err}");
        let bad = GanTraining {
            wgan: CriticTraining {
                critic_steps: 0,
                ..five.wgan
            },
            ..five
        };
        assert!(matches!(
            train_trial(spec, &bad, &data),
            Err(ModelError::BadInput(_))
        ));
    }

    #[test]
    fn convergence_needs_a_margin_a_spread_and_a_live_critic() {
        let epoch = |acc: Option<f64>, spread: Option<f64>| EpochRecord {
            j_d: 0.0,
            j_s: 0.0,
            j_c: 0.0,
            j_g: 0.0,
            d_fake: 0.0,
            train_acc: 0.0,
            valid_acc: 0.0,
            test_acc: 0.0,
            j_gp: None,
            source_acc: acc,
            fake_spread: spread,
        };
        let ok = epoch(Some(0.8), Some(0.7));
        assert_eq!(judge(Method::Gan, 0.50, 0.40, Some(&ok)), None);
        assert!(judge(Method::Gan, 0.49, 0.40, Some(&ok)).is_some_and(|f| f.contains("majority")));
        assert!(
            judge(Method::Gan, 0.50, 0.40, None).is_none(),
            "the margin alone where nothing else was measured"
        );
        let collapsed = epoch(Some(0.8), Some(0.05));
        assert!(
            judge(Method::Gan, 0.9, 0.4, Some(&collapsed)).is_some_and(|f| f.contains("collapsed"))
        );
        for acc in [0.995, 1.0, f64::NAN] {
            let e = epoch(Some(acc), Some(0.7));
            assert!(
                judge(Method::Gan, 0.9, 0.4, Some(&e)).is_some_and(|f| f.contains("apart")),
                "{acc}"
            );
        }
        assert_eq!(
            judge(Method::Gan, 0.9, 0.4, Some(&epoch(Some(0.45), Some(0.7)))),
            None,
            "a D at chance"
        );
        assert_eq!(
            judge(Method::Gan, 0.9, 0.4, Some(&epoch(None, None))),
            None,
            "the baseline's epochs"
        );
        // A critic that separates still teaches G; a collapsed G fails every method.
        let apart = epoch(Some(1.0), Some(0.7));
        assert_eq!(judge(Method::WganGp, 0.9, 0.4, Some(&apart)), None);
        assert!(judge(Method::Wgan, 0.9, 0.4, Some(&collapsed)).is_some());
    }

    #[test]
    fn the_weight_average_is_what_is_judged_and_kept() {
        let data = toy(400, 1);
        let spec = TrialSpec {
            method: Method::Baseline,
            inputs: Inputs::ICV,
            structure: 1,
            seed: 3,
        };
        let plain = quick();
        let averaged = GanTraining {
            ema_epochs: Some(3.0),
            ..plain
        };
        let (r0, _) = train_trial(spec, &plain, &data).expect("plain");
        let (r, d) = train_trial(spec, &averaged, &data).expect("averaged");
        assert!(r.converged() && r.test_acc > 0.9, "test {}", r.test_acc);
        // What the trial reports is what the returned D does: the average it kept.
        let x = data.rows(&data.test, Inputs::ICV).expect("rows");
        let y: Vec<u32> = data.test.iter().map(|&i| data.y[i]).collect();
        assert_eq!(evaluate(&d, &x, &y).expect("eval").0, r.test_acc);
        // The same steps, judged by another set of weights.
        let differs = r
            .epochs
            .iter()
            .zip(&r0.epochs)
            .any(|(a, b)| a.valid_acc != b.valid_acc || a.test_acc != b.test_acc);
        assert!(differs, "the average judged exactly as the last step");
        for (a, b) in r.epochs.iter().zip(&r0.epochs) {
            assert_eq!(a.j_c, b.j_c, "averaging must not change the training steps");
        }
        // The horizon itself counts: a short one leaves the warm-up early (5 steps
        // an epoch here), and judges other weights than a long one.
        let short = GanTraining {
            ema_epochs: Some(0.5),
            ..plain
        };
        let (_, ds) = train_trial(spec, &short, &data).expect("short");
        assert_ne!(
            data.logits(&ds, &data.test).expect("logits"),
            data.logits(&d, &data.test).expect("logits"),
            "horizons of 0.5 and 3 epochs kept the same weights"
        );
        for h in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let bad = GanTraining {
                ema_epochs: Some(h),
                ..plain
            };
            assert!(matches!(
                train_trial(spec, &bad, &data),
                Err(ModelError::BadInput(_))
            ));
        }
        // The reference trainer has no average and says so rather than ignore it.
        assert!(matches!(
            train_trial_candle(spec, &averaged, &data),
            Err(ModelError::BadInput(_))
        ));
    }

    #[test]
    fn trials_repeat_exactly_and_seeds_differ() {
        let data = toy(120, 2);
        let spec = TrialSpec {
            method: Method::Cgan,
            inputs: Inputs::IC,
            structure: 2,
            seed: 11,
        };
        let t = GanTraining {
            epochs: 3,
            ..quick()
        };
        let (a, _) = train_trial(spec, &t, &data).expect("a");
        let (b, _) = train_trial(spec, &t, &data).expect("b");
        assert_eq!(a.epochs, b.epochs);
        let (c, _) = train_trial(TrialSpec { seed: 12, ..spec }, &t, &data).expect("c");
        assert_ne!(a.epochs, c.epochs);
    }

    #[test]
    fn uninformative_inputs_count_as_not_converged() {
        // Labels independent of the features: nothing beats the majority class.
        let mut data = toy(200, 3);
        let mut rng = Rng::new(4);
        for v in &mut data.x {
            *v = rng.normal() as f32;
        }
        for y in &mut data.y {
            *y = 0;
        }
        data.y[data.valid[0]] = 1;
        let spec = TrialSpec {
            method: Method::Baseline,
            inputs: Inputs::V,
            structure: 1,
            seed: 1,
        };
        let (r, _) = train_trial(
            spec,
            &GanTraining {
                epochs: 3,
                ..quick()
            },
            &data,
        )
        .expect("t");
        assert!(
            r.failure.as_deref().is_some_and(|f| f.contains("majority")),
            "{r:?}"
        );
    }

    #[test]
    fn discriminator_files_round_trip_and_mismatches_are_named() {
        let data = toy(80, 5);
        let spec = TrialSpec {
            method: Method::Cgan,
            inputs: Inputs::ICV,
            structure: 4,
            seed: 2,
        };
        let (_, d) = train_trial(
            spec,
            &GanTraining {
                epochs: 1,
                ..quick()
            },
            &data,
        )
        .expect("t");
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("d.safetensors");
        d.save(&path).expect("save");
        let back = Discriminator::load(&path).expect("load");
        let x = data.rows(&data.test, Inputs::ICV).expect("rows");
        assert_eq!(
            back.probabilities(&x).expect("p"),
            d.probabilities(&x).expect("p")
        );
        let err = crate::train::reference::extractor::Extractor::load(&path)
            .unwrap_err()
            .to_string();
        assert!(err.contains("mmcgan-discriminator"), "{err}");
    }
}
