//! E as plain buffers on the matrix kernel of [`crate::model::kernel`], for training.
//!
//! A training step of E on candle cost more than PyTorch's (ratio 1.2-1.35, issue 14):
//! its 2x2 stride-2 convolutions are products too (the blocks do not overlap, so a
//! block's four pixels side by side are a row, and the layer is rows x weights), but
//! candle builds each such row matrix, every activation and every gradient in a fresh
//! buffer, through a transposed copy. Here the rows are gathered straight from the
//! channels-last planes into buffers kept across steps, the products go to `gemm`, and
//! the gradients scatter back the same way. Same layers, same order of channels (dy,
//! dx, c) and of flattening (h, w, c) as [`super::reference::extractor::Extractor`],
//! whose candle form stays for initialisation, files and the reference the tests
//! compare against: [`FastE::from_candle`] copies weights out, [`FastE::write_to`]
//! back.

use gemm::Parallelism;

use super::reference::extractor::Extractor;
use super::reference::layers::dense;
use crate::error::ModelError;
use crate::model::extractor::{SPACE_HEAD_WEIGHT, VisualInput};
use crate::model::kernel::{Dense, Param, blocks, matmul, parallelism, relu_in_place};
use crate::rng::{Chance, Rng};
use crate::train::plain::{
    BN_EPS, batch_norm_backward, batch_norm_relu, cross_entropy_k, relu_backward,
};

/// Batch norm's running statistics move this far towards each batch's (PyTorch's 0.1).
const BN_MOMENTUM: f32 = 0.1;

/// The inverse of [`blocks`](crate::model::kernel::blocks): the gradient at the rows back to (n, h, w, c), zero at a
/// left-out last row or column.
fn unblocks(rows: &[f32], (n, h, w, c): (usize, usize, usize, usize), x: &mut Vec<f32>) {
    let (h2, w2) = (h / 2, w / 2);
    x.clear();
    x.resize(n * h * w * c, 0.0);
    let mut src = rows.chunks_exact(2 * c);
    for i in 0..n {
        let image = &mut x[i * h * w * c..(i + 1) * h * w * c];
        for y in 0..h2 {
            for xb in 0..w2 {
                for dy in 0..2 {
                    let at = ((2 * y + dy) * w + 2 * xb) * c;
                    image[at..at + 2 * c].copy_from_slice(src.next().expect("rows"));
                }
            }
        }
    }
}

/// 2x2 max pool over (n, h, w, c) into (n, h / 2, w / 2, c), with the index of each
/// maximum in `x` for the backward pass. Of equal values the first takes the gradient
/// (candle's `max` gives it to each); the pool follows a ReLU, so ties are at zero,
/// where the ReLU's backward zeroes the gradient anyway. Indices are u32: a batch's
/// conv3 output is far below 2^32 values.
fn max_pool(
    x: &[f32],
    (n, h, w, c): (usize, usize, usize, usize),
    out: &mut Vec<f32>,
    argmax: &mut Vec<u32>,
) {
    let (h2, w2) = (h / 2, w / 2);
    out.clear();
    argmax.clear();
    for i in 0..n {
        for y in 0..h2 {
            for xb in 0..w2 {
                for ch in 0..c {
                    let mut best = ((i * h + 2 * y) * w + 2 * xb) * c + ch;
                    for (dy, dx) in [(0, 1), (1, 0), (1, 1)] {
                        let at = ((i * h + 2 * y + dy) * w + 2 * xb + dx) * c + ch;
                        if x[at] > x[best] {
                            best = at;
                        }
                    }
                    out.push(x[best]);
                    argmax.push(best as u32);
                }
            }
        }
    }
}

/// One 2x2 stride-2 convolution with ReLU: its weights as a dense layer over the block
/// rows, the rows and the output of the last forward.
#[derive(Debug, Clone)]
struct Conv {
    dense: Dense,
    /// (n, h, w, c_in) of the last forward's input.
    input: (usize, usize, usize, usize),
    rows: Vec<f32>,
    /// (n, h / 2, w / 2, c_out) after ReLU (and dropout on the first layer).
    out: Vec<f32>,
}

impl Conv {
    fn new(dense: Dense) -> Self {
        Self {
            dense,
            input: (0, 0, 0, 0),
            rows: Vec::new(),
            out: Vec::new(),
        }
    }

    fn output_shape(&self) -> (usize, usize, usize, usize) {
        let (n, h, w, _) = self.input;
        (n, h / 2, w / 2, self.dense.outputs)
    }

    fn forward(&mut self, x: &[f32], shape: (usize, usize, usize, usize), par: Parallelism) {
        self.input = shape;
        blocks(x, shape, &mut self.rows);
        let (n, h, w, _) = shape;
        self.dense
            .forward(&self.rows, n * (h / 2) * (w / 2), &mut self.out, par);
        relu_in_place(&mut self.out);
    }

    /// From the gradient at the output (ReLU's already applied): the parameters'
    /// gradients and, when given, the gradient at the input (through `tmp`).
    fn backward(
        &mut self,
        dy: &[f32],
        dx: Option<(&mut Vec<f32>, &mut Vec<f32>)>,
        par: Parallelism,
    ) {
        let (n, h, w, _) = self.input;
        let m = n * (h / 2) * (w / 2);
        match dx {
            Some((dx, tmp)) => {
                self.dense
                    .backward(&self.rows, dy, m, Some(tmp), true, false, par);
                unblocks(tmp, self.input, dx);
            }
            None => self
                .dense
                .backward(&self.rows, dy, m, None, true, false, par),
        }
    }
}

/// What one training step of E computed: the loss and its parts, and the predicted
/// class of every row.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLoss {
    pub loss: f32,
    pub class: f32,
    pub kind: f32,
    pub space: f32,
    pub pred: Vec<u32>,
}

/// E with the buffers of one forward and backward.
#[derive(Debug, Clone)]
pub struct FastE {
    /// (h, w, planes) of an input, and the metadata's length.
    input: (usize, usize, usize),
    meta_len: usize,
    dropout: f64,
    conv: [Conv; 3],
    fc4: Dense,
    fc5: Dense,
    gamma: Param,
    beta: Param,
    pub running_mean: Vec<f32>,
    pub running_var: Vec<f32>,
    fc6: Dense,
    out: Dense,
    kind: Option<Dense>,
    space: Option<Dense>,
    planes: Vec<f32>,
    /// Scale (0 or 1 / (1 - p)) of each value of the first layer's output.
    mask: Vec<f32>,
    pool: Vec<f32>,
    argmax: Vec<u32>,
    h4: Vec<f32>,
    /// [h4, meta] per row.
    joined: Vec<f32>,
    pre5: Vec<f32>,
    xhat5: Vec<f32>,
    inv_std5: Vec<f32>,
    h5: Vec<f32>,
    feature: Vec<f32>,
    logits: Vec<f32>,
    kind_logits: Vec<f32>,
    space_out: Vec<f32>,
    grad: Vec<f32>,
    grad_tmp: Vec<f32>,
    grad_rows: Vec<f32>,
    /// Rows of the last forward when it was a training one (what `loss_backward`
    /// differentiates); None after an evaluation forward.
    trained_rows: Option<usize>,
    pub par: Parallelism,
}

impl FastE {
    pub fn from_candle(e: &Extractor) -> Result<Self, ModelError> {
        let get = |name: &str| {
            e.params
                .get(name)
                .map(|v| v.as_tensor().clone())
                .ok_or_else(|| ModelError::BadInput(format!("E has no tensor {name}")))
        };
        let layer = |name: &str| -> Result<Dense, ModelError> {
            dense(
                &get(&format!("{name}.weight"))?,
                &get(&format!("{name}.bias"))?,
            )
        };
        let head = |on: bool, name: &str| on.then(|| layer(name)).transpose();
        let (h, w) = e.config.input_size();
        Ok(Self {
            input: (h, w, e.config.planes()),
            meta_len: e.config.meta_len(),
            dropout: e.config.dropout,
            conv: [
                Conv::new(layer("conv1")?),
                Conv::new(layer("conv2")?),
                Conv::new(layer("conv3")?),
            ],
            fc4: layer("fc4")?,
            fc5: layer("fc5")?,
            gamma: Param::new(get("bn5.weight")?.to_vec1()?),
            beta: Param::new(get("bn5.bias")?.to_vec1()?),
            running_mean: get("bn5.running_mean")?.to_vec1()?,
            running_var: get("bn5.running_var")?.to_vec1()?,
            fc6: layer("fc6")?,
            out: layer("out")?,
            kind: head(e.config.kind_head, "kind")?,
            space: head(e.config.space_head, "space")?,
            planes: Vec::new(),
            mask: Vec::new(),
            pool: Vec::new(),
            argmax: Vec::new(),
            h4: Vec::new(),
            joined: Vec::new(),
            pre5: Vec::new(),
            xhat5: Vec::new(),
            inv_std5: Vec::new(),
            h5: Vec::new(),
            feature: Vec::new(),
            logits: Vec::new(),
            kind_logits: Vec::new(),
            space_out: Vec::new(),
            grad: Vec::new(),
            grad_tmp: Vec::new(),
            grad_rows: Vec::new(),
            trained_rows: None,
            par: parallelism(),
        })
    }

    /// (name, parameter) of every trainable tensor, in a fixed order.
    fn named(&self) -> Vec<(String, &Param)> {
        let mut v = Vec::new();
        for (i, c) in self.conv.iter().enumerate() {
            v.push((format!("conv{}.weight", i + 1), &c.dense.w));
            v.push((format!("conv{}.bias", i + 1), &c.dense.b));
        }
        for (name, l) in [
            ("fc4", Some(&self.fc4)),
            ("fc5", Some(&self.fc5)),
            ("fc6", Some(&self.fc6)),
            ("out", Some(&self.out)),
            ("kind", self.kind.as_ref()),
            ("space", self.space.as_ref()),
        ] {
            if let Some(l) = l {
                v.push((format!("{name}.weight"), &l.w));
                v.push((format!("{name}.bias"), &l.b));
            }
        }
        v.push(("bn5.weight".into(), &self.gamma));
        v.push(("bn5.bias".into(), &self.beta));
        v
    }

    pub fn params_mut(&mut self) -> impl Iterator<Item = &mut Param> {
        let [c1, c2, c3] = &mut self.conv;
        [&mut c1.dense, &mut c2.dense, &mut c3.dense]
            .into_iter()
            .chain([&mut self.fc4, &mut self.fc5, &mut self.fc6, &mut self.out])
            .chain(self.kind.as_mut())
            .chain(self.space.as_mut())
            .flat_map(|l| [&mut l.w, &mut l.b])
            .chain([&mut self.gamma, &mut self.beta])
    }

    /// Every parameter's and running statistic's values, to restore later.
    pub fn snapshot(&self) -> Vec<Vec<f32>> {
        let mut s: Vec<Vec<f32>> = self.named().iter().map(|(_, p)| p.value.clone()).collect();
        s.push(self.running_mean.clone());
        s.push(self.running_var.clone());
        s
    }

    pub fn restore(&mut self, snap: &[Vec<f32>]) {
        let k = snap.len() - 2;
        for (p, s) in self.params_mut().zip(&snap[..k]) {
            p.value.copy_from_slice(s);
        }
        self.running_mean.copy_from_slice(&snap[k]);
        self.running_var.copy_from_slice(&snap[k + 1]);
    }

    /// Copies the weights and running statistics into `e` (which has the same shapes).
    pub fn write_to(&self, e: &Extractor) -> Result<(), ModelError> {
        let put = |name: &str, values: &[f32]| -> Result<(), ModelError> {
            let v = e
                .params
                .get(name)
                .ok_or_else(|| ModelError::BadInput(format!("E has no tensor {name}")))?;
            v.set(&candle_core::Tensor::from_slice(
                values,
                v.shape(),
                v.device(),
            )?)?;
            Ok(())
        };
        for (name, p) in self.named() {
            put(&name, &p.value)?;
        }
        put("bn5.running_mean", &self.running_mean)?;
        put("bn5.running_var", &self.running_var)
    }

    /// Gathers inputs into the planes and metadata buffers.
    fn load(&mut self, inputs: &[&VisualInput]) -> Result<(), ModelError> {
        let (h, w, c) = self.input;
        let m = self.meta_len;
        self.planes.clear();
        for v in inputs {
            v.check_size(h * w * c, m)?;
            self.planes.extend_from_slice(&v.planes);
        }
        Ok(())
    }

    /// The forward pass over the inputs: class logits (n x classes) and x_v (n x
    /// feature_dim). `dropout_rng` set means training: dropout on (its mask drawn
    /// value by value as `layers::dropout` draws it), batch statistics in BN and the
    /// running ones updated; otherwise the running statistics are used.
    pub fn forward(
        &mut self,
        inputs: &[&VisualInput],
        dropout_rng: Option<&mut Rng>,
    ) -> Result<(&[f32], &[f32]), ModelError> {
        self.load(inputs)?;
        let n = inputs.len();
        let train = dropout_rng.is_some();
        self.trained_rows = train.then_some(n);
        let par = self.par;
        let (h, w, c) = self.input;
        self.conv[0].forward(&self.planes, (n, h, w, c), par);
        if let Some(rng) = dropout_rng
            && self.dropout > 0.0
        {
            let p = self.dropout;
            let keep = (1.0 / (1.0 - p)) as f32;
            let drop = Chance::new(p);
            // The draws first (a serial chain through the generator), then the
            // product, which vectorises.
            self.mask.clear();
            self.mask.resize(self.conv[0].out.len(), 0.0);
            for s in &mut self.mask {
                *s = if rng.chance_of(drop) { 0.0 } else { keep };
            }
            for (v, s) in self.conv[0].out.iter_mut().zip(&self.mask) {
                *v *= s;
            }
        } else {
            self.mask.clear();
        }
        for k in 1..3 {
            let (done, rest) = self.conv.split_at_mut(k);
            let prev = &done[k - 1];
            rest[0].forward(&prev.out, prev.output_shape(), par);
        }
        let shape3 = self.conv[2].output_shape();
        max_pool(&self.conv[2].out, shape3, &mut self.pool, &mut self.argmax);
        self.fc4.forward(&self.pool, n, &mut self.h4, par);
        relu_in_place(&mut self.h4);
        let width = self.fc4.outputs;
        let m = self.meta_len;
        self.joined.clear();
        for (row, v) in self.h4.chunks_exact(width).zip(inputs) {
            self.joined.extend_from_slice(row);
            self.joined.extend_from_slice(&v.meta);
        }
        debug_assert_eq!(self.joined.len(), n * (width + m));
        self.fc5.forward(&self.joined, n, &mut self.pre5, par);
        let f5 = self.fc5.outputs;
        if train {
            let (mean, var) = batch_norm_relu(
                &self.pre5,
                f5,
                (&self.gamma.value, &self.beta.value),
                &mut self.xhat5,
                &mut self.inv_std5,
                &mut self.h5,
            );
            // Running statistics with the unbiased variance, as PyTorch keeps them
            // (`n.max(2)` only guards a batch of one, which training skips).
            let unbias = n as f32 / (n.max(2) - 1) as f32;
            for j in 0..f5 {
                self.running_mean[j] =
                    self.running_mean[j] * (1.0 - BN_MOMENTUM) + mean[j] * BN_MOMENTUM;
                self.running_var[j] =
                    self.running_var[j] * (1.0 - BN_MOMENTUM) + var[j] * unbias * BN_MOMENTUM;
            }
        } else {
            self.h5.clear();
            let stats = self.running_mean.iter().zip(&self.running_var);
            let affine = self.gamma.value.iter().zip(&self.beta.value);
            let per_feature: Vec<_> = stats.zip(affine).collect();
            for row in self.pre5.chunks_exact(f5) {
                for (v, ((m, var), (g, b))) in row.iter().zip(&per_feature) {
                    let x = (v - *m) / (*var + BN_EPS).sqrt();
                    self.h5.push((x * *g + *b).max(0.0));
                }
            }
        }
        self.fc6.forward(&self.h5, n, &mut self.feature, par);
        relu_in_place(&mut self.feature);
        self.out.forward(&self.feature, n, &mut self.logits, par);
        Ok((&self.logits, &self.feature))
    }

    /// One training step's loss from the last forward (which must have been a training
    /// one over these `labels`) and its backward pass: every parameter's gradient set.
    /// The heads' targets (`kinds`, `spaces`) are given when E has those heads.
    pub fn loss_backward(
        &mut self,
        labels: &[u32],
        kinds: Option<&[u32]>,
        spaces: Option<&[[f32; 2]]>,
    ) -> StepLoss {
        let n = labels.len();
        // Batch norm's saved statistics and every buffer are the last forward's.
        assert_eq!(
            self.trained_rows,
            Some(n),
            "loss_backward follows a training forward over the same rows"
        );
        let par = self.par;
        let classes = self.out.outputs;
        let dim = self.fc6.outputs;
        let mut pred = Vec::new();
        let mut g_logits = vec![0.0f32; n * classes];
        let class = cross_entropy_k(&self.logits, classes, labels, 1.0, &mut g_logits, &mut pred);
        let mut loss = class;
        // d feature = g_logits W_out^T (+ the heads' parts).
        self.out.backward(
            &self.feature,
            &g_logits,
            n,
            Some(&mut self.grad),
            true,
            false,
            par,
        );
        // A head without targets this step takes no step from old gradients.
        for (head, given) in [
            (self.kind.as_mut(), kinds.is_some()),
            (self.space.as_mut(), spaces.is_some()),
        ] {
            if let Some(h) = head.filter(|_| !given) {
                h.w.grad.fill(0.0);
                h.b.grad.fill(0.0);
            }
        }
        let mut kind_loss = 0.0;
        if let (Some(head), Some(kinds)) = (self.kind.as_mut(), kinds) {
            head.forward(&self.feature, n, &mut self.kind_logits, par);
            let k = head.outputs;
            let mut g = vec![0.0f32; n * k];
            let mut p = Vec::new();
            kind_loss = cross_entropy_k(&self.kind_logits, k, kinds, 1.0, &mut g, &mut p);
            loss += kind_loss;
            head.backward(&self.feature, &g, n, None, true, false, par);
            matmul(
                &mut self.grad,
                &g,
                &head.w.value,
                (n, k, dim),
                false,
                true,
                true,
                par,
            );
        }
        let mut space_loss = 0.0;
        if let (Some(head), Some(spaces)) = (self.space.as_mut(), spaces) {
            head.forward(&self.feature, n, &mut self.space_out, par);
            // SPACE_HEAD_WEIGHT * mean of squared errors over the n x 2 values.
            let count = (2 * n) as f32;
            let weight = SPACE_HEAD_WEIGHT as f32;
            let mut g = vec![0.0f32; 2 * n];
            let mut sum = 0.0f64;
            for (i, t) in spaces.iter().take(n).enumerate() {
                for j in 0..2 {
                    let e = self.space_out[2 * i + j] - t[j];
                    sum += f64::from(e * e);
                    g[2 * i + j] = weight * 2.0 * e / count;
                }
            }
            space_loss = (sum / f64::from(count)) as f32;
            loss += weight * space_loss;
            head.backward(&self.feature, &g, n, None, true, false, par);
            matmul(
                &mut self.grad,
                &g,
                &head.w.value,
                (n, 2, dim),
                false,
                true,
                true,
                par,
            );
        }
        relu_backward(&mut self.grad, &self.feature);
        self.fc6.backward(
            &self.h5,
            &self.grad,
            n,
            Some(&mut self.grad_tmp),
            true,
            false,
            par,
        );
        std::mem::swap(&mut self.grad, &mut self.grad_tmp);
        relu_backward(&mut self.grad, &self.h5);
        let f5 = self.fc5.outputs;
        batch_norm_backward(
            &mut self.grad,
            f5,
            &self.xhat5,
            &self.inv_std5,
            &mut self.gamma,
            &mut self.beta,
        );
        self.fc5.backward(
            &self.joined,
            &self.grad,
            n,
            Some(&mut self.grad_tmp),
            true,
            false,
            par,
        );
        // The part of [h4, meta] that came from h4.
        let width = self.fc4.outputs;
        let joined = self.fc5.inputs;
        self.grad.clear();
        for row in self.grad_tmp.chunks_exact(joined) {
            self.grad.extend_from_slice(&row[..width]);
        }
        relu_backward(&mut self.grad, &self.h4);
        self.fc4.backward(
            &self.pool,
            &self.grad,
            n,
            Some(&mut self.grad_tmp),
            true,
            false,
            par,
        );
        // Through the pool: each gradient to its maximum.
        self.grad.clear();
        self.grad.resize(self.conv[2].out.len(), 0.0);
        for (&at, &g) in self.argmax.iter().zip(&self.grad_tmp) {
            self.grad[at as usize] += g;
        }
        for k in (0..3).rev() {
            relu_backward(&mut self.grad, &self.conv[k].out);
            if k == 0 {
                if !self.mask.is_empty() {
                    for (g, s) in self.grad.iter_mut().zip(&self.mask) {
                        *g *= s;
                    }
                }
                let grad = std::mem::take(&mut self.grad);
                self.conv[0].backward(&grad, None, par);
                self.grad = grad;
            } else {
                let grad = std::mem::take(&mut self.grad);
                self.conv[k].backward(&grad, Some((&mut self.grad_tmp, &mut self.grad_rows)), par);
                self.grad = grad;
                std::mem::swap(&mut self.grad, &mut self.grad_tmp);
            }
        }
        StepLoss {
            loss,
            class,
            kind: kind_loss,
            space: space_loss,
            pred,
        }
    }

    /// x_v and class probabilities in evaluation mode, in batches of 64 (as
    /// [`Extractor::features`]).
    pub fn features(
        &mut self,
        inputs: &[&VisualInput],
    ) -> Result<(Vec<f32>, Vec<f32>), ModelError> {
        let (mut feats, mut probs) = (Vec::new(), Vec::new());
        for chunk in inputs.chunks(64) {
            let (logits, f) = self.forward(chunk, None)?;
            feats.extend_from_slice(f);
            let k = logits.len() / chunk.len();
            for row in logits.chunks_exact(k) {
                let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let e: Vec<f32> = row.iter().map(|v| (v - max).exp()).collect();
                let s: f32 = e.iter().sum();
                probs.extend(e.iter().map(|v| v / s));
            }
        }
        Ok((feats, probs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::extractor::ExtractorConfig;
    use crate::model::extractor::tests::{META, tiny};
    use crate::train::reference::layers::cross_entropy as candle_ce;
    use candle_core::{D, Device, Tensor};

    fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        // A floor of 1e-3: a few gradients are zero in exact arithmetic (fc5's bias
        // feeds batch norm, whose input gradient sums to zero over the batch) and
        // both sides hold rounding noise there.
        let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-3);
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= tol * scale,
                "{what}[{i}]: {x} against {y} (scale {scale})"
            );
        }
    }

    fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1().unwrap()
    }

    fn same_gradients(fast: &FastE, e: &Extractor, grads: &candle_core::backprop::GradStore) {
        for (name, p) in fast.named() {
            let v = e.params.get(&name).unwrap();
            let g = values(
                grads
                    .get(v)
                    .unwrap_or_else(|| panic!("no gradient of {name}")),
            );
            if name == "fc5.bias" {
                // Batch norm follows: the exact gradient is zero, both hold noise.
                assert!(p.grad.iter().chain(&g).all(|v| v.abs() < 1e-5), "{name}");
            } else {
                close(&p.grad, &g, 1e-4, &name);
            }
        }
    }

    #[test]
    fn blocks_and_unblocks_are_inverse_on_odd_sizes() {
        let shape = (2, 5, 7, 3);
        let x: Vec<f32> = (0..2 * 5 * 7 * 3).map(|i| i as f32).collect();
        let mut rows = Vec::new();
        blocks(&x, shape, &mut rows);
        assert_eq!(rows.len(), 2 * 2 * 3 * 12);
        // Row (image 1, y 1, x 2): pixels (2..4, 4..6) in (dy, dx, c) order.
        let row = &rows[(6 + 3 + 2) * 12..(6 + 3 + 2 + 1) * 12];
        let at = |y: usize, xx: usize, c: usize| x[((5 + y) * 7 + xx) * 3 + c];
        let want: Vec<f32> = [(2, 4), (2, 5), (3, 4), (3, 5)]
            .iter()
            .flat_map(|&(y, xx)| (0..3).map(move |c| at(y, xx, c)))
            .collect();
        assert_eq!(row, want.as_slice());
        let mut back = Vec::new();
        unblocks(&rows, shape, &mut back);
        for i in 0..2 {
            for y in 0..5 {
                for xx in 0..7 {
                    for c in 0..3 {
                        let k = ((i * 5 + y) * 7 + xx) * 3 + c;
                        let want = if y < 4 && xx < 6 { x[k] } else { 0.0 };
                        assert_eq!(back[k], want, "{i} {y} {xx} {c}");
                    }
                }
            }
        }
    }

    /// Random planes and metadata: the ReLUs' patterns differ from row to row, so no
    /// gradient is a sum that cancels to rounding noise (a bias behind batch norm
    /// with every unit active gets exactly zero in theory).
    fn inputs(c: &ExtractorConfig, n: usize) -> Vec<VisualInput> {
        let (h, w) = c.input_size();
        let mut r = Rng::new(11);
        (0..n)
            .map(|_| VisualInput {
                planes: (0..h * w * c.planes()).map(|_| r.normal() as f32).collect(),
                meta: (0..c.meta_len()).map(|_| r.normal() as f32).collect(),
            })
            .collect()
    }

    fn heads_config() -> ExtractorConfig {
        // 200 x 136 pools to 50 x 34: the second convolution's input is 25 x 17, odd
        // both ways, so the left-out row and column are exercised.
        ExtractorConfig {
            frame_width: 200,
            frame_height: 136,
            kind_head: true,
            space_head: true,
            dropout: 0.0,
            ..tiny()
        }
    }

    #[test]
    fn forward_and_gradients_equal_candle() {
        let c = heads_config();
        let e = Extractor::new(c, 3).expect("E");
        let xs = inputs(&c, 6);
        let refs: Vec<&VisualInput> = xs.iter().collect();
        let labels = [0u32, 1, 2, 3, 1, 2];
        let kinds = [3u32, 2, 1, 0, 0, 1];
        let spaces = [
            [0.1f32, 0.9],
            [0.5, 0.2],
            [0.0, 1.0],
            [0.3, 0.3],
            [1.0, 0.5],
            [0.7, 0.1],
        ];
        // candle: forward in training mode, the same loss, autograd.
        let (planes, meta) = e.batch(&refs).unwrap();
        let mut drng = Rng::new(1);
        let (logits, feature) = e.forward(&planes, &meta, Some(&mut drng)).unwrap();
        let dev = Device::Cpu;
        let class = candle_ce(&logits, &Tensor::new(&labels, &dev).unwrap()).unwrap();
        let kind = candle_ce(
            &e.kind.as_ref().unwrap().forward(&feature).unwrap(),
            &Tensor::new(&kinds, &dev).unwrap(),
        )
        .unwrap();
        let t = Tensor::from_vec(spaces.iter().flatten().copied().collect(), (6, 2), &dev).unwrap();
        let space = (e.space.as_ref().unwrap().forward(&feature).unwrap() - t)
            .unwrap()
            .sqr()
            .unwrap()
            .mean_all()
            .unwrap();
        let loss = ((&class + &kind).unwrap() + (&space * SPACE_HEAD_WEIGHT).unwrap()).unwrap();
        let grads = loss.backward().unwrap();
        // The fast E from the same initial weights (the running statistics were moved
        // by candle's forward: take them from before it).
        let e0 = Extractor::new(c, 3).expect("E");
        let mut fast = FastE::from_candle(&e0).expect("fast E");
        let (fl, ff) = fast.forward(&refs, Some(&mut Rng::new(1))).unwrap();
        close(fl, &values(&logits), 1e-5, "logits");
        close(ff, &values(&feature), 1e-5, "x_v");
        let step = fast.loss_backward(&labels, Some(&kinds), Some(&spaces));
        let want = loss.to_scalar::<f32>().unwrap();
        assert!(
            (step.loss - want).abs() < 1e-5 * (1.0 + want.abs()),
            "{step:?} {want}"
        );
        assert!((step.kind - kind.to_scalar::<f32>().unwrap()).abs() < 1e-5);
        let pred: Vec<u32> = logits.argmax(D::Minus1).unwrap().to_vec1().unwrap();
        assert_eq!(step.pred, pred);
        same_gradients(&fast, &e, &grads);
        // The running statistics moved as candle's did.
        let rm = e.params.get("bn5.running_mean").unwrap();
        let rv = e.params.get("bn5.running_var").unwrap();
        close(
            &fast.running_mean,
            &values(rm.as_tensor()),
            1e-5,
            "running mean",
        );
        close(
            &fast.running_var,
            &values(rv.as_tensor()),
            1e-5,
            "running var",
        );
        // Evaluation mode (running statistics) against candle's features.
        let (f_fast, p_fast) = fast.features(&refs).unwrap();
        let (f_c, p_c) = e.features(&refs).unwrap();
        close(&f_fast, &f_c, 1e-5, "eval x_v");
        close(&p_fast, &p_c, 1e-5, "eval probabilities");
    }

    #[test]
    fn dropout_draws_the_candle_mask() {
        // With dropout on, the same generator state gives the same mask, so the same
        // forward and the same gradients.
        let c = tiny();
        assert!(c.dropout > 0.0);
        let e = Extractor::new(c, 4).expect("E");
        let xs = inputs(&c, 4);
        let refs: Vec<&VisualInput> = xs.iter().collect();
        let labels = [0u32, 1, 0, 1];
        let (planes, meta) = e.batch(&refs).unwrap();
        let (logits, _) = e.forward(&planes, &meta, Some(&mut Rng::new(9))).unwrap();
        let loss = candle_ce(&logits, &Tensor::new(&labels, &Device::Cpu).unwrap()).unwrap();
        let grads = loss.backward().unwrap();
        let mut fast = FastE::from_candle(&Extractor::new(c, 4).expect("E")).expect("fast");
        let (fl, _) = fast.forward(&refs, Some(&mut Rng::new(9))).unwrap();
        close(fl, &values(&logits), 1e-5, "logits with dropout");
        fast.loss_backward(&labels, None, None);
        same_gradients(&fast, &e, &grads);
    }

    #[test]
    fn write_to_and_snapshots_round_trip() {
        let c = heads_config();
        let e = Extractor::new(c, 5).expect("E");
        let mut fast = FastE::from_candle(&e).expect("fast");
        let snap = fast.snapshot();
        for p in fast.params_mut() {
            p.value.iter_mut().for_each(|v| *v += 1.0);
        }
        fast.running_var.iter_mut().for_each(|v| *v = 2.0);
        let other = Extractor::new(c, 6).expect("E");
        fast.write_to(&other).expect("write");
        let back = FastE::from_candle(&other).expect("fast");
        assert_eq!(back.snapshot(), fast.snapshot());
        fast.restore(&snap);
        assert_eq!(fast.snapshot(), snap);
        // A bad input is named, not a panic.
        let bad = VisualInput {
            planes: vec![0.0; 3],
            meta: META.to_array().to_vec(),
        };
        assert!(matches!(
            fast.forward(&[&bad], None),
            Err(ModelError::BadInput(_))
        ));
    }
}
