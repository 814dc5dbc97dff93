//! The training half of the plain networks of [`crate::model::kernel`] and [`crate::model::discriminator`]: Adam, the
//! backward passes of a dense layer, of ReLU and of D, G (which only training runs),
//! batch norm as G and E train it, and the losses. Same arithmetic as candle's
//! autograd on the reference networks (`super::reference`), which the tests compare
//! against; faster because every buffer is kept across steps.

use gemm::Parallelism;

use crate::domain::class::CLASSES;
use crate::model::discriminator::FastD;
use crate::model::kernel::{Dense, Param, matmul, parallelism};
use crate::rng::Rng;

/// Adam's per-step scalars; the same arithmetic as `layers::Adam` (its fused pass),
/// so that a parameter given the same gradients takes the same values.
#[derive(Debug, Clone)]
pub struct AdamConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    t: i32,
}

impl AdamConfig {
    pub fn new(lr: f64, beta1: f64, beta2: f64) -> Self {
        Self {
            lr,
            beta1,
            beta2,
            eps: 1e-8,
            t: 0,
        }
    }

    /// One update of every parameter from its `grad`.
    pub fn step<'a>(&mut self, params: impl Iterator<Item = &'a mut Param>) {
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.t);
        let c2 = 1.0 - b2.powi(self.t);
        let (b1f, ob1) = (b1 as f32, (1.0 - b1) as f32);
        let (b2f, ob2) = (b2 as f32, (1.0 - b2) as f32);
        let eps = (self.eps * c2.sqrt()) as f32;
        let step = (self.lr * c2.sqrt() / c1) as f32;
        let k = AdamScalars {
            b1: b1f,
            ob1,
            b2: b2f,
            ob2,
            eps,
            step,
        };
        #[cfg(target_arch = "x86_64")]
        let avx = std::arch::is_x86_feature_detected!("avx");
        for p in params {
            let n = p.value.len();
            let (w, g, m, v) = (
                &mut p.value[..n],
                &p.grad[..n],
                &mut p.m[..n],
                &mut p.v[..n],
            );
            #[cfg(target_arch = "x86_64")]
            if avx {
                // SAFETY: the CPU has AVX, checked before the loop.
                unsafe { adam_update_avx(k, w, g, m, v) };
                continue;
            }
            adam_update(k, w, g, m, v);
        }
    }
}

/// RMSProp as PyTorch's `RMSprop` without momentum (Arjovsky et al.'s WGAN): the
/// squared gradients' moving average in `Param::v`.
#[derive(Debug, Clone)]
pub struct RmsPropConfig {
    pub lr: f64,
    pub alpha: f64,
    pub eps: f64,
}

impl RmsPropConfig {
    pub fn step<'a>(&mut self, params: impl Iterator<Item = &'a mut Param>) {
        let (a, oa) = (self.alpha as f32, (1.0 - self.alpha) as f32);
        let (lr, eps) = (self.lr as f32, self.eps as f32);
        for p in params {
            let n = p.value.len();
            let (w, g, v) = (&mut p.value[..n], &p.grad[..n], &mut p.v[..n]);
            for i in 0..n {
                v[i] = v[i] * a + (g[i] * g[i]) * oa;
                w[i] -= lr * g[i] / (v[i].sqrt() + eps);
            }
        }
    }
}

/// One network's optimiser with its step count.
#[derive(Debug, Clone)]
pub enum Opt {
    Adam(AdamConfig),
    RmsProp(RmsPropConfig),
}

impl Opt {
    pub fn new(o: crate::model::discriminator::Optimizer) -> Self {
        use crate::model::discriminator::Optimizer;
        match o {
            Optimizer::Adam { lr, beta1, beta2 } => Opt::Adam(AdamConfig::new(lr, beta1, beta2)),
            Optimizer::RmsProp { lr, alpha } => Opt::RmsProp(RmsPropConfig {
                lr,
                alpha,
                eps: 1e-8,
            }),
        }
    }

    pub fn step<'a>(&mut self, params: impl Iterator<Item = &'a mut Param>) {
        match self {
            Opt::Adam(a) => a.step(params),
            Opt::RmsProp(r) => r.step(params),
        }
    }
}

/// The f32 scalars of one Adam step.
#[derive(Debug, Clone, Copy)]
struct AdamScalars {
    b1: f32,
    ob1: f32,
    b2: f32,
    ob2: f32,
    eps: f32,
    step: f32,
}

/// Adam's update of one parameter slice in place. Each element takes the same IEEE
/// operations in any vector width (Rust never fuses a multiply and an add on its
/// own), so [`adam_update_avx`] gives the same bits.
#[inline(always)]
fn adam_update(k: AdamScalars, w: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
    let n = w.len();
    let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
    for i in 0..n {
        m[i] = m[i] * k.b1 + g[i] * k.ob1;
        v[i] = v[i] * k.b2 + (g[i] * g[i]) * k.ob2;
        let denom = v[i].sqrt() + k.eps;
        w[i] -= (m[i] / denom) * k.step;
    }
}

/// [`adam_update`] compiled for AVX: eight lanes of square roots and divisions per
/// instruction where x86-64's baseline has four; they were a sixth of a D (4)
/// baseline trial in `perf`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn adam_update_avx(k: AdamScalars, w: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
    adam_update(k, w, g, m, v)
}

impl Dense {
    /// From `dy` (n x out) at the output of a forward over `x`: the parameters'
    /// gradients (when `params`; added to what is there when `accumulate`) and
    /// `dx = dy W^T` (when given).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn backward(
        &mut self,
        x: &[f32],
        dy: &[f32],
        n: usize,
        dx: Option<&mut Vec<f32>>,
        params: bool,
        accumulate: bool,
        par: Parallelism,
    ) {
        if params {
            matmul(
                &mut self.w.grad,
                x,
                dy,
                (self.inputs, n, self.outputs),
                true,
                false,
                accumulate,
                par,
            );
            if !accumulate {
                self.b.grad.fill(0.0);
            }
            for row in dy.chunks_exact(self.outputs).take(n) {
                for (g, d) in self.b.grad.iter_mut().zip(row) {
                    *g += d;
                }
            }
        }
        if let Some(dx) = dx {
            dx.resize(n * self.inputs, 0.0);
            matmul(
                dx,
                dy,
                &self.w.value,
                (n, self.outputs, self.inputs),
                false,
                true,
                false,
                par,
            );
        }
    }
}

/// `d *= (h > 0)`: ReLU's gradient from its output.
pub(crate) fn relu_backward(d: &mut [f32], h: &[f32]) {
    // A select rather than a conditional store: it vectorises (compare and mask);
    // the store under a branch did not, and was a fifth of E's backward pass.
    for (d, &h) in d.iter_mut().zip(h) {
        *d = if h <= 0.0 { 0.0 } else { *d };
    }
}

/// D's training: its parameters for the optimiser and snapshots, and its backward
/// pass from the buffers of the last forward.
impl FastD {
    /// Every trainable parameter, in a fixed order.
    pub fn params_mut(&mut self) -> impl Iterator<Item = &mut Param> {
        self.trunk
            .iter_mut()
            .chain(self.source.as_mut())
            .chain(std::iter::once(&mut self.class))
            .flat_map(|l| [&mut l.w, &mut l.b])
    }

    pub fn params(&self) -> impl Iterator<Item = &Param> {
        self.trunk
            .iter()
            .chain(self.source.as_ref())
            .chain(std::iter::once(&self.class))
            .flat_map(|l| [&l.w, &l.b])
    }

    /// The parameter values, to restore later with [`FastD::restore`].
    pub fn snapshot(&self) -> Vec<Vec<f32>> {
        let mut snap = Vec::new();
        self.snapshot_into(&mut snap);
        snap
    }

    /// [`FastD::snapshot`] into `snap`, reusing its buffers: a trial takes one at
    /// every new best epoch, and fresh megabytes each time cost page faults.
    pub fn snapshot_into(&self, snap: &mut Vec<Vec<f32>>) {
        snap.resize_with(self.params().count(), Vec::new);
        for (s, p) in snap.iter_mut().zip(self.params()) {
            s.clear();
            s.extend_from_slice(&p.value);
        }
    }

    pub fn restore(&mut self, snap: &[Vec<f32>]) {
        for (p, s) in self.params_mut().zip(snap) {
            p.value.copy_from_slice(s);
        }
    }

    /// Back from the last forward, given the losses' gradients at the source logits
    /// (`gs`, n; ignored without that head) and the class logits (`gc`, n x 4). With
    /// `params` the parameters' gradients are set (overwritten); with `dx` the input's
    /// gradient is written there.
    pub fn backward(
        &mut self,
        n: usize,
        gs: Option<&[f32]>,
        gc: Option<&[f32]>,
        params: bool,
        dx: Option<&mut Vec<f32>>,
    ) {
        let par = self.par;
        let last = self.trunk.len();
        let width = self.trunk[last - 1].outputs;
        self.grad_h.clear();
        self.grad_h.resize(n * width, 0.0);
        let mut first = true;
        if let (Some(l), Some(gs)) = (self.source.as_mut(), gs) {
            l.backward(&self.acts[last], gs, n, None, params, false, par);
            // dh += gs W_s^T
            matmul(
                &mut self.grad_h,
                gs,
                &l.w.value,
                (n, 1, width),
                false,
                true,
                false,
                par,
            );
            first = false;
        } else if params && let Some(l) = self.source.as_mut() {
            l.w.grad.fill(0.0);
            l.b.grad.fill(0.0);
        }
        match gc {
            Some(gc) => {
                self.class
                    .backward(&self.acts[last], gc, n, None, params, false, par);
                matmul(
                    &mut self.grad_h,
                    gc,
                    &self.class.w.value,
                    (n, CLASSES, width),
                    false,
                    true,
                    !first,
                    par,
                );
            }
            None if params => {
                self.class.w.grad.fill(0.0);
                self.class.b.grad.fill(0.0);
            }
            None => {}
        }
        self.trunk_backward(n, params, dx);
    }

    /// Back through the trunk from the gradient at its last layer's output (after
    /// ReLU), in `grad_h`: the trunk's gradients (with `params`) and the input's.
    fn trunk_backward(&mut self, n: usize, params: bool, dx: Option<&mut Vec<f32>>) {
        let par = self.par;
        let last = self.trunk.len();
        let mut dx = dx;
        for i in (0..last).rev() {
            relu_backward(&mut self.grad_h, &self.acts[i + 1]);
            let want_dx = i > 0 || dx.is_some();
            let target = if i == 0 {
                dx.as_deref_mut()
            } else {
                Some(&mut self.grad_tmp)
            };
            self.trunk[i].backward(
                &self.acts[i],
                &self.grad_h,
                n,
                if want_dx { target } else { None },
                params,
                false,
                par,
            );
            if i > 0 {
                std::mem::swap(&mut self.grad_h, &mut self.grad_tmp);
            }
        }
    }

    /// The last trunk layer's output of the last forward (n x its width): the
    /// features G matches under feature matching.
    pub fn features(&self) -> &[f32] {
        self.acts.last().map_or(&[], |a| a.as_slice())
    }

    /// The input's gradient from a gradient at [`FastD::features`] (n rows), into
    /// `dx`; no parameter gradient is touched.
    pub fn backward_from_features(&mut self, n: usize, grad: &[f32], dx: &mut Vec<f32>) {
        self.grad_h.clear();
        self.grad_h.extend_from_slice(grad);
        self.trunk_backward(n, false, Some(dx));
    }
}

impl FastD {
    /// WGAN-GP's penalty over the rows `x` (n of them, at D's scale): `weight` times
    /// the mean over rows of (|grad_x s(x)| - 1)^2, s the critic's output. Its
    /// gradient is *added* to the trunk's and the source head's `grad` (after the
    /// step's own [`FastD::backward`]); it returns the penalty. Overwrites the
    /// forward's buffers. Without a source head, 0 and nothing added.
    ///
    /// Why no second-order autograd is needed: with ReLU's masks fixed (they are
    /// constant almost everywhere) s is linear in x on a row's neighbourhood, so
    /// grad_x s = W_1^T M_1 ... W_L^T M_L w_s, the backward pass of a unit output
    /// (the masked deltas d_l). With u = d penalty / d grad_x s held fixed, the
    /// penalty's gradient in the weights is that of u . grad_x s, which is the output
    /// of the same network without biases, with those masks, at input u: its
    /// gradient at layer l is z_{l-1}^T d_l (z the masked forward of u) and at the
    /// source head the sum of z_L. Biases get none.
    pub fn gradient_penalty(&mut self, x: &[f32], n: usize, weight: f32) -> f32 {
        if self.source.is_none() || n == 0 {
            return 0.0;
        }
        let par = self.par;
        self.forward(x, n);
        let last = self.trunk.len();
        let width = self.trunk[last - 1].outputs;
        let ws = match &self.source {
            Some(l) => l.w.value.clone(),
            None => return 0.0,
        };
        // deltas[l]: n x (trunk l's outputs), the masked gradient of s there.
        let mut deltas: Vec<Vec<f32>> = vec![Vec::new(); last];
        let mut top = vec![0.0f32; n * width];
        for row in top.chunks_exact_mut(width) {
            row.copy_from_slice(&ws[..width]);
        }
        relu_backward(&mut top, &self.acts[last]);
        deltas[last - 1] = top;
        for l in (1..last).rev() {
            let layer = &self.trunk[l];
            let mut d = vec![0.0f32; n * layer.inputs];
            matmul(
                &mut d,
                &deltas[l],
                &layer.w.value,
                (n, layer.outputs, layer.inputs),
                false,
                true,
                false,
                par,
            );
            relu_backward(&mut d, &self.acts[l]);
            deltas[l - 1] = d;
        }
        let first = &self.trunk[0];
        let dim = first.inputs;
        let mut z = vec![0.0f32; n * dim];
        matmul(
            &mut z,
            &deltas[0],
            &first.w.value,
            (n, first.outputs, dim),
            false,
            true,
            false,
            par,
        );
        // z <- u, row by row: d/dg of weight / n (|g| - 1)^2.
        let mut penalty = 0.0f64;
        for row in z.chunks_exact_mut(dim) {
            let norm = row
                .iter()
                .map(|v| f64::from(*v).powi(2))
                .sum::<f64>()
                .sqrt();
            penalty += (norm - 1.0).powi(2);
            let k = if norm > 1e-12 {
                (2.0 * f64::from(weight) * (norm - 1.0) / (n as f64 * norm)) as f32
            } else {
                0.0
            };
            row.iter_mut().for_each(|v| *v *= k);
        }
        let mut next = Vec::new();
        for (l, delta) in deltas.iter().enumerate() {
            let layer = &mut self.trunk[l];
            matmul(
                &mut layer.w.grad,
                &z,
                delta,
                (layer.inputs, n, layer.outputs),
                true,
                false,
                true,
                par,
            );
            next.clear();
            next.resize(n * layer.outputs, 0.0);
            matmul(
                &mut next,
                &z,
                &layer.w.value,
                (n, layer.inputs, layer.outputs),
                false,
                false,
                false,
                par,
            );
            relu_backward(&mut next, &self.acts[l + 1]);
            std::mem::swap(&mut z, &mut next);
        }
        if let Some(l) = self.source.as_mut() {
            for row in z.chunks_exact(width) {
                for (g, v) in l.w.grad.iter_mut().zip(row) {
                    *g += v;
                }
            }
        }
        (f64::from(weight) * penalty / n as f64) as f32
    }
}

/// G: four dense layers with batch norm (batch statistics, as in training) and ReLU,
/// a tanh output.
#[derive(Debug, Clone)]
pub struct FastG {
    pub z_dim: usize,
    pub conditional: bool,
    hidden: Vec<(Dense, Param, Param)>,
    out: Dense,
    /// Per hidden layer: the input, the normalised pre-activation, 1 / std, the output.
    inputs: Vec<Vec<f32>>,
    xhat: Vec<Vec<f32>>,
    inv_std: Vec<Vec<f32>>,
    x: Vec<f32>,
    pre: Vec<f32>,
    grad: Vec<f32>,
    grad_tmp: Vec<f32>,
    par: Parallelism,
}

pub(crate) const BN_EPS: f32 = 1e-5;

impl FastG {
    /// G from its hidden layers (each with batch norm's scale and shift) and its
    /// output layer, with empty buffers (for training: G is never saved).
    #[cfg(feature = "train")]
    pub(crate) fn from_layers(
        z_dim: usize,
        conditional: bool,
        hidden: Vec<(Dense, Param, Param)>,
        out: Dense,
    ) -> Self {
        let k = hidden.len();
        Self {
            z_dim,
            conditional,
            hidden,
            out,
            inputs: vec![Vec::new(); k + 1],
            xhat: vec![Vec::new(); k],
            inv_std: vec![Vec::new(); k],
            x: Vec::new(),
            pre: Vec::new(),
            grad: Vec::new(),
            grad_tmp: Vec::new(),
            par: parallelism(),
        }
    }

    pub fn params_mut(&mut self) -> impl Iterator<Item = &mut Param> {
        self.hidden
            .iter_mut()
            .flat_map(|(l, g, b)| [&mut l.w, &mut l.b, g, b])
            .chain([&mut self.out.w, &mut self.out.b])
    }

    /// x_fake (n x out) from fresh noise drawn from `rng` as `Generator::sample`
    /// draws it (z row by row, then the one-hot class: the given one, or drawn).
    pub fn sample(&mut self, n: usize, classes: Option<&[u32]>, rng: &mut Rng) -> &[f32] {
        let width = self.z_dim + if self.conditional { CLASSES } else { 0 };
        let z = &mut self.inputs[0];
        z.clear();
        z.resize(n * width, 0.0);
        for i in 0..n {
            for j in 0..self.z_dim {
                z[i * width + j] = rng.normal() as f32;
            }
        }
        if self.conditional {
            for i in 0..n {
                let c = classes.map_or_else(|| rng.below(CLASSES), |c| c[i] as usize);
                z[i * width + self.z_dim + c] = 1.0;
            }
        }
        let par = self.par;
        for k in 0..self.hidden.len() {
            let (l, gamma, beta) = &self.hidden[k];
            let h = l.outputs;
            l.forward(&self.inputs[k], n, &mut self.pre, par);
            batch_norm_relu(
                &self.pre,
                h,
                (&gamma.value, &beta.value),
                &mut self.xhat[k],
                &mut self.inv_std[k],
                &mut self.inputs[k + 1],
            );
        }
        let last = self.hidden.len();
        self.out.forward(&self.inputs[last], n, &mut self.x, par);
        for v in &mut self.x {
            *v = v.tanh();
        }
        &self.x
    }

    /// Back from the last `sample`, given the gradient at x_fake (n x out): sets every
    /// parameter's gradient.
    pub fn backward(&mut self, n: usize, dx: &[f32]) {
        let par = self.par;
        self.grad.clear();
        self.grad
            .extend(dx.iter().zip(&self.x).map(|(d, y)| d * (1.0 - y * y)));
        let last = self.hidden.len();
        self.out.backward(
            &self.inputs[last],
            &self.grad,
            n,
            Some(&mut self.grad_tmp),
            true,
            false,
            par,
        );
        for k in (0..last).rev() {
            std::mem::swap(&mut self.grad, &mut self.grad_tmp);
            let (l, gamma, beta) = &mut self.hidden[k];
            let h = l.outputs;
            // Through ReLU (from its output) and the affine part of batch norm.
            let out = &self.inputs[k + 1];
            relu_backward(&mut self.grad, out);
            batch_norm_backward(
                &mut self.grad,
                h,
                &self.xhat[k],
                &self.inv_std[k],
                gamma,
                beta,
            );
            let want_dx = k > 0;
            l.backward(
                &self.inputs[k],
                &self.grad,
                n,
                if want_dx {
                    Some(&mut self.grad_tmp)
                } else {
                    None
                },
                true,
                false,
                par,
            );
        }
    }
}

/// Batch normalisation of `pre` (rows of `h`) by its batch statistics (biased
/// variance, as in training), then the affine map and ReLU: `xhat` and `inv_std` (1 /
/// std per feature) are kept for [`batch_norm_backward`], the output goes to `out`.
/// Returns the batch mean and biased variance, for running statistics.
pub(crate) fn batch_norm_relu(
    pre: &[f32],
    h: usize,
    (gamma, beta): (&[f32], &[f32]),
    xhat: &mut Vec<f32>,
    inv_std: &mut Vec<f32>,
    out: &mut Vec<f32>,
) -> (Vec<f32>, Vec<f32>) {
    let n = pre.len() / h;
    let mut mean = vec![0.0f32; h];
    for row in pre.chunks_exact(h) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v;
        }
    }
    for m in &mut mean {
        *m /= n as f32;
    }
    let mut var = vec![0.0f32; h];
    for row in pre.chunks_exact(h) {
        for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
            *s += (v - m) * (v - m);
        }
    }
    for s in &mut var {
        *s /= n as f32;
    }
    inv_std.clear();
    inv_std.extend(var.iter().map(|s| 1.0 / (s + BN_EPS).sqrt()));
    xhat.clear();
    xhat.extend(pre.chunks_exact(h).flat_map(|row| {
        row.iter()
            .zip(&mean)
            .zip(inv_std.iter())
            .map(|((v, m), i)| (v - m) * i)
    }));
    out.clear();
    out.extend(xhat.chunks_exact(h).flat_map(|row| {
        row.iter()
            .zip(gamma)
            .zip(beta)
            .map(|((x, g), b)| (x * g + b).max(0.0))
    }));
    (mean, var)
}

/// Back through [`batch_norm_relu`]'s normalisation and affine map: `grad` holds the
/// gradient at the affine output (ReLU's already applied) and becomes the gradient at
/// the pre-activation; gamma's and beta's gradients are set.
pub(crate) fn batch_norm_backward(
    grad: &mut [f32],
    h: usize,
    xhat: &[f32],
    inv: &[f32],
    gamma: &mut Param,
    beta: &mut Param,
) {
    let n = xhat.len() / h;
    gamma.grad.fill(0.0);
    beta.grad.fill(0.0);
    for (grow, xrow) in grad.chunks_exact(h).zip(xhat.chunks_exact(h)) {
        for j in 0..h {
            gamma.grad[j] += grow[j] * xrow[j];
            beta.grad[j] += grow[j];
        }
    }
    // dxhat = dy gamma; d pre = inv / n (n dxhat - sum dxhat - xhat sum(dxhat xhat)).
    let mut sum_d = vec![0.0f32; h];
    let mut sum_dx = vec![0.0f32; h];
    for (grow, xrow) in grad.chunks_exact_mut(h).zip(xhat.chunks_exact(h)) {
        for j in 0..h {
            grow[j] *= gamma.value[j];
            sum_d[j] += grow[j];
            sum_dx[j] += grow[j] * xrow[j];
        }
    }
    let nf = n as f32;
    for (grow, xrow) in grad.chunks_exact_mut(h).zip(xhat.chunks_exact(h)) {
        for j in 0..h {
            grow[j] = inv[j] / nf * (nf * grow[j] - sum_d[j] - xrow[j] * sum_dx[j]);
        }
    }
}

/// softplus(x) = ln(1 + e^x), stable.
fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Mean cross-entropy of class logits (n x 4) against `y`, its gradient (scaled by
/// `weight`) written into `grad`, and the argmax of each row.
pub fn cross_entropy(
    logits: &[f32],
    y: &[u32],
    weight: f32,
    grad: &mut [f32],
    pred: &mut Vec<u32>,
) -> f32 {
    cross_entropy_k(logits, CLASSES, y, weight, grad, pred)
}

/// [`cross_entropy`] over `k` classes.
pub fn cross_entropy_k(
    logits: &[f32],
    k: usize,
    y: &[u32],
    weight: f32,
    grad: &mut [f32],
    pred: &mut Vec<u32>,
) -> f32 {
    let n = y.len();
    let mut loss = 0.0f64;
    pred.clear();
    for (i, row) in logits.chunks_exact(k).take(n).enumerate() {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let sum: f32 = row.iter().map(|v| (v - max).exp()).sum();
        let lse = max + sum.ln();
        loss += f64::from(lse - row[y[i] as usize]);
        let mut best = 0;
        for c in 0..k {
            let p = (row[c] - lse).exp();
            let t = if c == y[i] as usize { 1.0 } else { 0.0 };
            grad[i * k + c] = weight * (p - t) / n as f32;
            if row[c] > row[best] {
                best = c;
            }
        }
        pred.push(best as u32);
    }
    (loss / n as f64) as f32
}

/// BCE with logits against a constant target (0, 1 or a smoothed label between),
/// mean over `s`; its gradient (scaled by `weight`) into `grad`.
pub fn bce(s: &[f32], target: f32, weight: f32, grad: &mut [f32]) -> f32 {
    let n = s.len() as f32;
    let mut loss = 0.0f64;
    for (g, &x) in grad.iter_mut().zip(s) {
        loss += f64::from(if target == 1.0 {
            softplus(-x)
        } else if target == 0.0 {
            softplus(x)
        } else {
            target * softplus(-x) + (1.0 - target) * softplus(x)
        });
        *g = weight * (sigmoid(x) - target) / n;
    }
    (loss / f64::from(n)) as f32
}

/// Per row of 4 class logits, log(sum exp): D's real/fake logit when fake is a fifth
/// class of logit 0 (p(real) = Z / (Z + 1) = sigmoid(log Z)).
pub fn log_sum_exp_rows(c: &[f32], out: &mut Vec<f32>) {
    out.clear();
    for row in c.chunks_exact(CLASSES) {
        let m = row.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v));
        let z: f32 = row.iter().map(|&v| (v - m).exp()).sum();
        out.push(m + z.ln());
    }
}

/// Adds to `gc` (rows of 4) the class logits' share of a gradient `gs` at their
/// log-sum-exp: d log Z / d l_k = softmax(l)_k.
pub fn add_log_sum_exp_grad(c: &[f32], gs: &[f32], gc: &mut [f32]) {
    for ((row, g), out) in c
        .chunks_exact(CLASSES)
        .zip(gs)
        .zip(gc.chunks_exact_mut(CLASSES))
    {
        let m = row.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v));
        let e: [f32; CLASSES] = std::array::from_fn(|k| (row[k] - m).exp());
        let z: f32 = e.iter().sum();
        for k in 0..CLASSES {
            out[k] += g * e[k] / z;
        }
    }
}

/// Column means of `rows` (n rows of `width`).
pub fn column_means(rows: &[f32], width: usize, out: &mut Vec<f32>) {
    out.clear();
    out.resize(width, 0.0);
    let n = rows.len() / width.max(1);
    for row in rows.chunks_exact(width) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
    out.iter_mut().for_each(|o| *o /= n.max(1) as f32);
}

pub fn mean(v: &[f32]) -> f32 {
    (v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len().max(1) as f64) as f32
}

pub fn mean_sigmoid(v: &[f32]) -> f32 {
    (v.iter().map(|&x| f64::from(sigmoid(x))).sum::<f64>() / v.len().max(1) as f64) as f32
}

// The candle networks are the oracle.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::discriminator::{DiscriminatorConfig, Inputs, Method, structure_hidden};
    use crate::train::reference::gan::{Discriminator, Generator};
    use crate::train::reference::layers::{bce_with_logits, cross_entropy as candle_ce};
    use candle_core::{Device, Tensor};

    fn random(n: usize, seed: u64) -> Vec<f32> {
        let mut r = Rng::new(seed);
        (0..n).map(|_| r.normal() as f32).collect()
    }

    fn candle_d(method: Method, structure: usize, dim: usize) -> Discriminator {
        let d = Discriminator::new(
            DiscriminatorConfig {
                inputs: Inputs::ICV,
                input_dim: dim,
                structure,
                hidden: structure_hidden(structure).unwrap().to_vec(),
                method,
            },
            5,
        )
        .unwrap();
        let scale: Vec<f32> = (0..dim).map(|i| 0.5 + (i % 3) as f32 * 0.25).collect();
        d.set_input_scale(&scale).unwrap();
        d
    }

    fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= tol * scale,
                "{what}[{i}]: {x} against {y} (scale {scale})"
            );
        }
    }

    fn grad_of(grads: &candle_core::backprop::GradStore, v: &candle_core::Var) -> Vec<f32> {
        grads
            .get(v)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap()
    }

    #[test]
    fn the_gradient_penalty_follows_finite_differences() {
        // The penalty's weight gradients against central differences of the penalty
        // itself, for the trunk's first and last layers, the source head and a bias
        // (which must get none). A coordinate whose step flips a ReLU somewhere
        // jumps, so two of the twenty may miss.
        let (dim, n, weight) = (6, 3, 10.0f32);
        let d = candle_d(Method::WganGp, 1, dim);
        let mut fd = FastD::from_candle(&d).unwrap();
        // Larger weights than the initialisation's, so that |grad| - 1 is not tiny.
        for v in fd.params_mut().flat_map(|p| p.value.iter_mut()) {
            *v *= 3.0;
        }
        let x = random(n * dim, 3);
        // A sentinel in the biases' gradients: the penalty adds to gradients and
        // must leave the biases' as they are.
        const SENTINEL: f32 = 0.5;
        for l in fd
            .trunk
            .iter_mut()
            .chain(fd.source.as_mut())
            .chain(std::iter::once(&mut fd.class))
        {
            l.w.grad.fill(0.0);
            l.b.grad.fill(SENTINEL);
        }
        let p0 = fd.gradient_penalty(&x, n, weight);
        assert!(p0 > 0.0);
        let grads: Vec<Vec<f32>> = fd.params().map(|p| p.grad.clone()).collect();
        // (parameter index in params() order, element)
        let last_w = 2 * (fd.trunk.len() - 1);
        let source_w = 2 * fd.trunk.len();
        let mut picks = Vec::new();
        let mut r = Rng::new(9);
        for &k in &[0usize, last_w, source_w] {
            let len = grads[k].len();
            for _ in 0..6 {
                picks.push((k, r.below(len)));
            }
        }
        picks.push((1, 0));
        picks.push((source_w + 1, 0));
        let h = 2e-3f32;
        let mut missed = Vec::new();
        for &(k, i) in &picks {
            let at = |delta: f32, fd: &mut FastD| {
                let p = fd.params_mut().nth(k).unwrap();
                p.value[i] += delta;
            };
            at(h, &mut fd);
            let up = fd.gradient_penalty(&x, n, weight);
            at(-2.0 * h, &mut fd);
            let down = fd.gradient_penalty(&x, n, weight);
            at(h, &mut fd);
            let numeric = (up - down) / (2.0 * h);
            // Odd indices are biases, whose gradient holds the sentinel.
            let analytic = grads[k][i] - if k % 2 == 1 { SENTINEL } else { 0.0 };
            if (numeric - analytic).abs() > 2e-2 * (numeric.abs() + analytic.abs()) + 2e-2 {
                missed.push((k, i, analytic, numeric));
            }
        }
        assert!(missed.len() <= 2, "{missed:?}");
        assert!(
            grads[1]
                .iter()
                .chain(&grads[source_w + 1])
                .all(|&g| g == SENTINEL),
            "a bias got a penalty gradient"
        );
        let moved = grads[0].iter().filter(|g| g.abs() > 1e-6).count();
        assert!(
            moved > grads[0].len() / 4,
            "the first layer's gradient is mostly 0"
        );
    }

    #[test]
    fn the_log_sum_exp_logit_and_its_gradient() {
        let c = [0.0f32, 0.0, 0.0, 0.0, 1000.0, 0.0, -5.0, 2.0];
        let mut s = Vec::new();
        log_sum_exp_rows(&c, &mut s);
        assert!((s[0] - 4f32.ln()).abs() < 1e-6, "{s:?}");
        assert!((s[1] - 1000.0).abs() < 1e-3, "no overflow: {s:?}");
        let mut gc = vec![1.0f32; 8];
        add_log_sum_exp_grad(&c, &[2.0, 1.0], &mut gc);
        // softmax shares of the gradient, added to what was there.
        assert!(gc[..4].iter().all(|g| (g - 1.5).abs() < 1e-6), "{gc:?}");
        assert!((gc[4] - 2.0).abs() < 1e-6 && gc[5..].iter().all(|g| (g - 1.0).abs() < 1e-6));
        // A soft target's loss is the cross-entropy against it.
        let mut g = [0.0f32];
        let l = bce(&[0.0], 0.9, 1.0, &mut g);
        assert!((l - 2f32.ln()).abs() < 1e-6 && (g[0] - (0.5 - 0.9)).abs() < 1e-6);
    }

    #[test]
    fn rmsprop_follows_its_formula() {
        let mut p = Param::new(vec![1.0, -2.0]);
        p.grad = vec![0.5, -1.0];
        let mut o = RmsPropConfig {
            lr: 0.1,
            alpha: 0.9,
            eps: 1e-8,
        };
        o.step(std::iter::once(&mut p));
        // v = 0.1 g^2, so the step is lr g / (sqrt(0.1) |g|) = lr / sqrt(0.1).
        let s = 0.1 / 0.1f32.sqrt();
        assert!((p.value[0] - (1.0 - s)).abs() < 1e-5 && (p.value[1] - (-2.0 + s)).abs() < 1e-5);
        o.step(std::iter::once(&mut p));
        let v = 0.9 * 0.1 * 0.25 + 0.1 * 0.25;
        assert!((p.value[0] - (1.0 - s - 0.1 * 0.5 / (v as f32).sqrt())).abs() < 1e-5);
    }

    #[test]
    fn d_forward_and_gradients_equal_candle() {
        let (n, dim) = (13, 30);
        for method in [Method::Baseline, Method::Cgan, Method::Wgan] {
            let d = candle_d(method, 3, dim);
            let mut fast = FastD::from_candle(&d).unwrap();
            let x = random(n * dim, 9);
            let y: Vec<u32> = (0..n).map(|i| (i % 4) as u32).collect();
            let xt = Tensor::from_slice(&x, (n, dim), &Device::Cpu).unwrap();
            let yt = Tensor::new(y.as_slice(), &Device::Cpu).unwrap();
            let (s, c) = d.forward(&xt).unwrap();
            let j_c = candle_ce(&c, &yt).unwrap();
            let loss = match &s {
                Some(s) => (bce_with_logits(s, &s.ones_like().unwrap()).unwrap()
                    + (&j_c * 0.2).unwrap())
                .unwrap(),
                None => j_c.clone(),
            };
            let grads = loss.backward().unwrap();

            let (fs, fc) = fast.forward(&x, n);
            let (fs, fc) = (fs.to_vec(), fc.to_vec());
            close(
                &fc,
                &c.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                1e-5,
                "class logits",
            );
            let mut gc = vec![0.0; n * CLASSES];
            let mut pred = Vec::new();
            let fj = cross_entropy(&fc, &y, 0.2, &mut gc, &mut pred);
            let mut gs = vec![0.0; n];
            if let Some(s) = &s {
                close(
                    &fs,
                    &s.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                    1e-5,
                    "source logits",
                );
                bce(&fs, 1.0, 1.0, &mut gs);
            } else {
                gc.iter_mut().for_each(|g| *g /= 0.2);
            }
            assert!((fj - j_c.to_scalar::<f32>().unwrap()).abs() < 1e-5);
            let mut dx = Vec::new();
            fast.backward(
                n,
                s.as_ref().map(|_| gs.as_slice()),
                Some(&gc),
                true,
                Some(&mut dx),
            );
            for (i, l) in fast.trunk.iter().enumerate() {
                let w = d.params.get(&format!("trunk{i}.weight")).unwrap();
                let b = d.params.get(&format!("trunk{i}.bias")).unwrap();
                close(
                    &l.w.grad,
                    &grad_of(&grads, w),
                    1e-4,
                    &format!("{method:?} trunk{i}.weight"),
                );
                close(
                    &l.b.grad,
                    &grad_of(&grads, b),
                    1e-4,
                    &format!("{method:?} trunk{i}.bias"),
                );
            }
            let cw = d.params.get("class.weight").unwrap();
            close(
                &fast.class.w.grad,
                &grad_of(&grads, cw),
                1e-4,
                "class.weight",
            );
            if let Some(l) = &fast.source {
                let sw = d.params.get("source.weight").unwrap();
                close(&l.w.grad, &grad_of(&grads, sw), 1e-4, "source.weight");
            }
            // The input's gradient against candle's (x as a variable).
            let xv = candle_core::Var::from_tensor(&xt).unwrap();
            let (s2, c2) = d.forward(xv.as_tensor()).unwrap();
            let j2 = candle_ce(&c2, &yt).unwrap();
            let l2 = match &s2 {
                Some(s) => (bce_with_logits(s, &s.ones_like().unwrap()).unwrap()
                    + (&j2 * 0.2).unwrap())
                .unwrap(),
                None => j2,
            };
            let g2 = l2.backward().unwrap();
            close(&dx, &grad_of(&g2, &xv), 1e-4, "input gradient");
        }
    }

    #[test]
    fn g_sample_and_gradients_equal_candle() {
        let (n, out) = (11, 24);
        for conditional in [false, true] {
            let g = Generator::new(out, conditional, 4).unwrap();
            let mut fast = FastG::from_candle(&g).unwrap();
            let classes: Vec<u32> = (0..n).map(|i| (i % 4) as u32).collect();
            let cond = conditional.then_some(classes.as_slice());
            let x = g.sample(n, cond, &mut Rng::new(8)).unwrap();
            let fx = fast.sample(n, cond, &mut Rng::new(8)).to_vec();
            close(
                &fx,
                &x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                1e-5,
                "x_fake",
            );
            // A loss of x_fake: sum of x * w for fixed weights w.
            let w = random(n * out, 3);
            let wt = Tensor::from_slice(&w, (n, out), &Device::Cpu).unwrap();
            let loss = (&x * &wt).unwrap().sum_all().unwrap();
            let grads = loss.backward().unwrap();
            fast.backward(n, &w);
            let names: Vec<String> = (0..4)
                .flat_map(|i| {
                    [
                        format!("g{i}.weight"),
                        format!("g{i}.bias"),
                        format!("g{i}.bn.weight"),
                        format!("g{i}.bn.bias"),
                    ]
                })
                .chain(["gout.weight".to_string(), "gout.bias".to_string()])
                .collect();
            for (name, p) in names.iter().zip(fast.params_mut()) {
                let v = g.params.get(name).unwrap();
                let want = grad_of(&grads, v);
                if name.ends_with(".bias") && !name.contains("bn") && name != "gout.bias" {
                    // Batch norm removes a bias before it: its true gradient is 0 and
                    // both sides hold rounding noise.
                    assert!(p.grad.iter().chain(&want).all(|v| v.abs() < 1e-4), "{name}");
                    continue;
                }
                close(
                    &p.grad,
                    &want,
                    2e-4,
                    &format!("G {name} (conditional {conditional})"),
                );
            }
        }
    }

    #[test]
    fn adam_equals_the_candle_optimiser() {
        // The same gradients through layers::Adam and AdamConfig give the same values.
        let d = candle_d(Method::Baseline, 1, 6);
        let mut fast = FastD::from_candle(&d).unwrap();
        let mut adam =
            crate::train::reference::layers::Adam::new(d.params.trainable(), 1e-3, 0.5, 0.9)
                .unwrap();
        let mut fadam = AdamConfig::new(1e-3, 0.5, 0.9);
        let (n, dim) = (8, 6);
        for step in 0..5 {
            let x = random(n * dim, 20 + step);
            let y: Vec<u32> = (0..n).map(|i| ((i + step as usize) % 4) as u32).collect();
            let xt = Tensor::from_slice(&x, (n, dim), &Device::Cpu).unwrap();
            let (_, c) = d.forward(&xt).unwrap();
            adam.backward_step(
                &candle_ce(&c, &Tensor::new(y.as_slice(), &Device::Cpu).unwrap()).unwrap(),
            )
            .unwrap();
            let (_, fc) = fast.forward(&x, n);
            let fc = fc.to_vec();
            let mut gc = vec![0.0; n * CLASSES];
            cross_entropy(&fc, &y, 1.0, &mut gc, &mut Vec::new());
            fast.backward(n, None, Some(&gc), true, None);
            fadam.step(fast.params_mut());
        }
        let w = d.params.get("trunk0.weight").unwrap();
        close(
            &fast.trunk[0].w.value,
            &w.as_tensor()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap(),
            1e-4,
            "trunk0.weight after 5 steps",
        );
    }

    #[test]
    fn the_avx_adam_update_gives_the_scalar_bits() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            let k = AdamScalars {
                b1: 0.5,
                ob1: 0.5,
                b2: 0.9,
                ob2: 0.1,
                eps: 1e-8,
                step: 5e-5,
            };
            // 1,003 values: eight-lane blocks and a remainder; tiny and zero
            // gradients as well as ordinary ones.
            let n = 1003;
            let g: Vec<f32> = (0..n)
                .map(|i| match i % 7 {
                    0 => 0.0,
                    1 => 1e-30,
                    _ => ((i as f32) * 0.37).sin(),
                })
                .collect();
            let start = random(n, 3);
            let (mut w1, mut m1, mut v1) = (start.clone(), vec![0.0; n], vec![0.0; n]);
            let (mut w2, mut m2, mut v2) = (start, vec![0.0; n], vec![0.0; n]);
            for _ in 0..5 {
                adam_update(k, &mut w1, &g, &mut m1, &mut v1);
                // SAFETY: AVX was detected above.
                unsafe { adam_update_avx(k, &mut w2, &g, &mut m2, &mut v2) };
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&w1), bits(&w2));
            assert_eq!(bits(&m1), bits(&m2));
            assert_eq!(bits(&v1), bits(&v2));
        }
    }
}
