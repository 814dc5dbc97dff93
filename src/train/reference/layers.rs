//! Building blocks the networks share, written around known candle 0.11.1 problems
//! (../shared/FIELD-NOTES.md): its `max_pool2d` backward is wrong (gradients 4x too
//! small, misplaced for odd sizes), `binary_cross_entropy_with_logit` overflows near
//! logit 40, and its CPU generator cannot be seeded.

use candle_core::{D, DType, Device, Result, Tensor, Var};

use super::params::ParamSet;
use crate::error::ModelError;
use crate::model::kernel::Dense;
use crate::rng::Rng;

/// 2x2 max pooling with stride 2; an odd last row or column is dropped, as a 2x2
/// convolution without padding makes them (479x639 from 480x640). Built from reshape
/// and max, whose gradients are right.
///
/// # Shapes
/// (n, c, h, w) -> (n, c, h / 2, w / 2)
pub fn max_pool2x2(x: &Tensor) -> Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    let (h2, w2) = (h / 2, w / 2);
    let x = x.narrow(2, 0, 2 * h2)?.narrow(3, 0, 2 * w2)?;
    // (n, c, h2, 2, w2, 2): the two 2-wide axes are the window.
    x.reshape((n, c, h2, 2, w2, 2))?.max(5)?.max(3)
}

/// Mean binary cross-entropy of logits against targets in [0, 1], in the stable form
/// max(x, 0) - x y + ln(1 + e^-|x|), finite for any finite logit.
///
/// # Shapes
/// any, both the same -> scalar
pub fn bce_with_logits(logits: &Tensor, targets: &Tensor) -> Result<Tensor> {
    let soft = logits.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?;
    ((logits.relu()? - (logits * targets)?)? + soft)?.mean_all()
}

/// A tensor of N(0, std^2) values from our own seeded generator.
pub fn randn(
    rng: &mut Rng,
    shape: &[usize],
    std: f64,
    dtype: DType,
    dev: &Device,
) -> Result<Tensor> {
    let n: usize = shape.iter().product();
    let v: Vec<f64> = (0..n).map(|_| std * rng.normal()).collect();
    Tensor::from_vec(v, shape, dev)?.to_dtype(dtype)
}

/// A tensor of values uniform in [-bound, bound) from our own seeded generator (the
/// Kaiming-uniform initialisation of linear and convolution layers uses it).
pub fn uniform(
    rng: &mut Rng,
    shape: &[usize],
    bound: f64,
    dtype: DType,
    dev: &Device,
) -> Result<Tensor> {
    let n: usize = shape.iter().product();
    let v: Vec<f64> = (0..n).map(|_| rng.range(-bound, bound)).collect();
    Tensor::from_vec(v, shape, dev)?.to_dtype(dtype)
}

/// 2x2 max pooling with stride 2 on channels-last tensors, as [`max_pool2x2`].
///
/// # Shapes
/// (n, h, w, c) -> (n, h / 2, w / 2, c)
pub fn max_pool2x2_nhwc(x: &Tensor) -> Result<Tensor> {
    let (n, h, w, c) = x.dims4()?;
    let (h2, w2) = (h / 2, w / 2);
    let x = x.narrow(1, 0, 2 * h2)?.narrow(2, 0, 2 * w2)?;
    x.reshape((n, h2, 2, w2, 2, c))?.max(4)?.max(2)
}

/// A layer's weights (in, out) and biases as the plain layer the fast networks use.
pub fn dense(w: &Tensor, b: &Tensor) -> std::result::Result<Dense, ModelError> {
    let (inputs, outputs) = w.dims2()?;
    Dense::new(inputs, outputs, w.flatten_all()?.to_vec1()?, b.to_vec1()?)
}

/// A fully connected layer y = x W + b, W stored (in, out).
#[derive(Debug, Clone)]
pub struct Linear {
    pub w: Var,
    pub b: Var,
}

impl Linear {
    /// PyTorch's default initialisation: W and b uniform in +-1/sqrt(in).
    pub fn new(
        params: &mut ParamSet,
        name: &str,
        inputs: usize,
        outputs: usize,
        rng: &mut Rng,
    ) -> std::result::Result<Self, ModelError> {
        let bound = 1.0 / (inputs as f64).sqrt();
        Ok(Self {
            w: params.uniform(&format!("{name}.weight"), &[inputs, outputs], bound, rng)?,
            b: params.uniform(&format!("{name}.bias"), &[outputs], bound, rng)?,
        })
    }

    /// # Shapes
    /// (n, in) -> (n, out)
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        x.matmul(self.w.as_tensor())?
            .broadcast_add(self.b.as_tensor())
    }
}

/// A 2x2 convolution with stride 2 (each output pixel sees its own 2x2 block), on
/// channels-last tensors: the blocks are laid out as rows and multiplied once (W stored
/// (4 c_in, c_out)), so the gradient is that of reshape, transpose and matmul, all
/// exact in candle. An odd last row or column is dropped. Stride 2 rather than a
/// stride-1 convolution and a pool: a quarter of the outputs, and candle's CPU
/// kernels are memory-bound here (a stride-1 first layer took 0.2 s per batch of 64).
#[derive(Debug, Clone)]
pub struct Conv2x2 {
    pub w: Var,
    pub b: Var,
}

impl Conv2x2 {
    pub fn new(
        params: &mut ParamSet,
        name: &str,
        c_in: usize,
        c_out: usize,
        rng: &mut Rng,
    ) -> std::result::Result<Self, ModelError> {
        let bound = 1.0 / ((4 * c_in) as f64).sqrt();
        Ok(Self {
            w: params.uniform(&format!("{name}.weight"), &[4 * c_in, c_out], bound, rng)?,
            b: params.uniform(&format!("{name}.bias"), &[c_out], bound, rng)?,
        })
    }

    /// # Shapes
    /// (n, h, w, c_in) -> (n, h / 2, w / 2, c_out)
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (n, h, w, c) = x.dims4()?;
        let (h2, w2) = (h / 2, w / 2);
        let x = if h % 2 == 0 && w % 2 == 0 {
            x.clone()
        } else {
            x.narrow(1, 0, 2 * h2)?.narrow(2, 0, 2 * w2)?
        };
        // (n, h2, 2, w2, 2, c) -> (n, h2, w2, 2, 2, c): each block's four pixels
        // side by side, in (dy, dx, channel) order.
        let cols = x
            .reshape((n, h2, 2, w2, 2 * c))?
            .transpose(2, 3)?
            .contiguous()?
            .reshape((n * h2 * w2, 4 * c))?;
        let c_out = self.w.dim(1)?;
        cols.matmul(self.w.as_tensor())?
            .broadcast_add(self.b.as_tensor())?
            .reshape((n, h2, w2, c_out))
    }
}

/// Batch normalisation over the batch axis of (n, features) tensors, with running
/// statistics (momentum 0.1, unbiased variance, eps 1e-5, as PyTorch).
#[derive(Debug, Clone)]
pub struct BatchNorm1d {
    pub gamma: Var,
    pub beta: Var,
    pub running_mean: Var,
    pub running_var: Var,
}

impl BatchNorm1d {
    const EPS: f64 = 1e-5;
    const MOMENTUM: f64 = 0.1;

    pub fn new(
        params: &mut ParamSet,
        name: &str,
        features: usize,
    ) -> std::result::Result<Self, ModelError> {
        Ok(Self {
            gamma: params.constant(&format!("{name}.weight"), &[features], 1.0)?,
            beta: params.constant(&format!("{name}.bias"), &[features], 0.0)?,
            running_mean: params.buffer(&format!("{name}.running_mean"), &[features], 0.0)?,
            running_var: params.buffer(&format!("{name}.running_var"), &[features], 1.0)?,
        })
    }

    /// Training normalises by the batch's statistics and updates the running ones;
    /// evaluation uses the running ones.
    pub fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let (mean, var) = if train {
            let n = x.dim(0)?;
            let mean = x.mean_keepdim(0)?;
            let centred = x.broadcast_sub(&mean)?;
            let var = centred.sqr()?.mean_keepdim(0)?;
            let unbiased = (var.detach() * (n as f64 / (n.max(2) - 1) as f64))?;
            let m = Self::MOMENTUM;
            self.running_mean.set(
                &((self.running_mean.as_tensor() * (1.0 - m))? + (mean.detach().squeeze(0)? * m)?)?,
            )?;
            self.running_var.set(
                &((self.running_var.as_tensor() * (1.0 - m))? + (unbiased.squeeze(0)? * m)?)?,
            )?;
            (mean, var)
        } else {
            (
                self.running_mean.as_tensor().unsqueeze(0)?,
                self.running_var.as_tensor().unsqueeze(0)?,
            )
        };
        x.broadcast_sub(&mean)?
            .broadcast_div(&(var + Self::EPS)?.sqrt()?)?
            .broadcast_mul(self.gamma.as_tensor())?
            .broadcast_add(self.beta.as_tensor())
    }
}

/// Inverted dropout with a mask from our seeded generator: kept values are scaled by
/// 1 / (1 - p) so evaluation needs no change.
pub fn dropout(x: &Tensor, p: f64, rng: &mut Rng) -> Result<Tensor> {
    if p <= 0.0 {
        return Ok(x.clone());
    }
    let keep = (1.0 / (1.0 - p)) as f32;
    let mask: Vec<f32> = (0..x.elem_count())
        .map(|_| if rng.uniform() < p { 0.0 } else { keep })
        .collect();
    x * Tensor::from_vec(mask, x.dims(), x.device())?
}

/// Mean cross-entropy of class logits (n, k) against class indices.
pub fn cross_entropy(logits: &Tensor, targets: &Tensor) -> Result<Tensor> {
    let logp = candle_nn::ops::log_softmax(logits, D::Minus1)?;
    let picked = logp.gather(&targets.unsqueeze(1)?, 1)?;
    picked.neg()?.mean_all()
}

/// Adam (Kingma & Ba) with its moment estimates kept beside each parameter and the
/// parameter updated through `Var::set`: candle's AdamW holds many full-size
/// temporaries per parameter (../shared/FIELD-NOTES.md), this holds two.
///
/// The update is one fused pass over each parameter's slice; written as candle tensor
/// ops it was thirteen passes, each with a fresh buffer. The fused pass does the same
/// f32 (or f64) operations in the same order, so its results are bit-identical to the
/// tensor form (a test keeps that), and every trial and model trained before it
/// reproduces.
#[derive(Debug)]
pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    t: i32,
    state: Vec<(Var, Moments)>,
}

/// The scalars of one Adam step, as candle's `tensor * f64` and `tensor + f64` apply
/// them: an affine map `v * mul + add` with both cast to the element type.
#[derive(Debug, Clone, Copy)]
struct AdamStep {
    b1: f64,
    one_minus_b1: f64,
    b2: f64,
    one_minus_b2: f64,
    eps: f64,
    step: f64,
}

/// Adam's moment estimates of one parameter, in its element type.
#[derive(Debug)]
enum Moments {
    F32(Vec<f32>, Vec<f32>),
    F64(Vec<f64>, Vec<f64>),
}

macro_rules! fused_adam {
    ($name:ident, $t:ty) => {
        /// One fused Adam update from `g`: `m` and `v` in place, the new parameter
        /// values returned.
        fn $name(s: AdamStep, p: &[$t], m: &mut [$t], v: &mut [$t], g: &[$t]) -> Vec<$t> {
            let (b1, ob1) = (s.b1 as $t, s.one_minus_b1 as $t);
            let (b2, ob2) = (s.b2 as $t, s.one_minus_b2 as $t);
            let (eps, step) = (s.eps as $t, s.step as $t);
            let zero: $t = 0.0;
            let one: $t = 1.0;
            let n = p.len();
            let (m, v, g) = (&mut m[..n], &mut v[..n], &g[..n]);
            let mut out: Vec<$t> = vec![0.0; n];
            // Slices cut to one length, so the indexed loop has no bounds checks and
            // LLVM vectorises it (checked in perf's disassembly: packed sqrt and div).
            for i in 0..n {
                // Each line is one candle op of the tensor form, rounding where it did:
                // `x * c` is `x * c + 0`, `x + c` is `x * 1 + c`.
                m[i] = (m[i] * b1 + zero) + (g[i] * ob1 + zero);
                v[i] = (v[i] * b2 + zero) + ((g[i] * g[i]) * ob2 + zero);
                let denom = v[i].sqrt() * one + eps;
                out[i] = p[i] - ((m[i] / denom) * step + zero);
            }
            out
        }
    };
}
fused_adam!(fused_adam_f32, f32);
fused_adam!(fused_adam_f64, f64);

/// Calls `f` with a tensor's elements in order: borrowed from its storage when it is
/// a contiguous CPU tensor (gradients and parameters are), copied out otherwise.
fn with_elements<T: candle_core::WithDType, R>(t: &Tensor, f: impl FnOnce(&[T]) -> R) -> Result<R> {
    {
        let (storage, layout) = t.storage_and_layout();
        if let (candle_core::Storage::Cpu(cpu), Some((start, end))) =
            (&*storage, layout.contiguous_offsets())
        {
            return Ok(f(&cpu.as_slice::<T>()?[start..end]));
        }
    }
    let copy = t.flatten_all()?.to_vec1::<T>()?;
    Ok(f(&copy))
}

impl Adam {
    pub fn new<'a>(
        vars: impl Iterator<Item = &'a Var>,
        lr: f64,
        beta1: f64,
        beta2: f64,
    ) -> Result<Self> {
        let mut state = Vec::new();
        for v in vars {
            let n = v.elem_count();
            let moments = match v.dtype() {
                DType::F32 => Moments::F32(vec![0.0; n], vec![0.0; n]),
                DType::F64 => Moments::F64(vec![0.0; n], vec![0.0; n]),
                other => {
                    return Err(candle_core::Error::Msg(format!(
                        "Adam supports f32 and f64 parameters, not {other:?}"
                    )));
                }
            };
            state.push((v.clone(), moments));
        }
        Ok(Self {
            lr,
            beta1,
            beta2,
            eps: 1e-8,
            t: 0,
            state,
        })
    }

    fn next_step(&mut self) -> AdamStep {
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.t);
        let c2 = 1.0 - b2.powi(self.t);
        AdamStep {
            b1,
            one_minus_b1: 1.0 - b1,
            b2,
            one_minus_b2: 1.0 - b2,
            // The eps of the bias-corrected form, moved inside the corrected scale.
            eps: self.eps * c2.sqrt(),
            step: self.lr * c2.sqrt() / c1,
        }
    }

    /// One update from the gradients of `loss`.
    pub fn backward_step(&mut self, loss: &Tensor) -> Result<()> {
        let grads = loss.backward()?;
        let s = self.next_step();
        for (var, moments) in &mut self.state {
            let Some(g) = grads.get(var) else { continue };
            let p = var.as_tensor();
            let updated = match moments {
                Moments::F32(m, v) => {
                    let next =
                        with_elements(g, |g| with_elements(p, |p| fused_adam_f32(s, p, m, v, g)))??;
                    Tensor::from_vec(next, p.shape(), p.device())?
                }
                Moments::F64(m, v) => {
                    let next =
                        with_elements(g, |g| with_elements(p, |p| fused_adam_f64(s, p, m, v, g)))??;
                    Tensor::from_vec(next, p.shape(), p.device())?
                }
            };
            var.set(&updated)?;
        }
        Ok(())
    }

    /// The same update written as candle tensor ops, as `backward_step` was before
    /// it was fused: kept as the reference the fused pass is tested against.
    #[cfg(test)]
    fn backward_step_tensor_ops(
        &mut self,
        loss: &Tensor,
        moments: &mut [(Tensor, Tensor)],
    ) -> Result<()> {
        let grads = loss.backward()?;
        let s = self.next_step();
        for ((var, _), (m, v)) in self.state.iter().zip(moments) {
            let Some(g) = grads.get(var) else { continue };
            // A leaf's gradient still carries the forward graph (candle detaches only
            // the gradients of inner nodes); kept in m and v it would chain every
            // step's graph to the next and never be freed.
            let g = g.detach();
            let g = &g;
            *m = ((&*m * s.b1)? + (g * s.one_minus_b1)?)?;
            *v = ((&*v * s.b2)? + (g.sqr()? * s.one_minus_b2)?)?;
            let denom = (v.sqrt()? + s.eps)?;
            var.set(&(var.as_tensor() - ((&*m / denom)? * s.step)?)?)?;
        }
        Ok(())
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Var;

    fn input(shape: &[usize], seed: u64) -> Tensor {
        randn(&mut Rng::new(seed), shape, 1.0, DType::F64, &Device::Cpu).expect("randn")
    }

    #[test]
    fn max_pool_forward_matches_a_naive_loop_on_odd_sizes() {
        let x = input(&[1, 2, 5, 7], 1);
        let y = max_pool2x2(&x).expect("pool");
        assert_eq!(y.dims(), &[1, 2, 2, 3]);
        let xv: Vec<f64> = x.flatten_all().expect("flat").to_vec1().expect("vec");
        let yv: Vec<f64> = y.flatten_all().expect("flat").to_vec1().expect("vec");
        for c in 0..2 {
            for i in 0..2 {
                for j in 0..3 {
                    let at = |r: usize, s: usize| xv[c * 35 + r * 7 + s];
                    let m = at(2 * i, 2 * j)
                        .max(at(2 * i + 1, 2 * j))
                        .max(at(2 * i, 2 * j + 1))
                        .max(at(2 * i + 1, 2 * j + 1));
                    assert_eq!(yv[c * 6 + i * 3 + j], m);
                }
            }
        }
    }

    /// Gradient of sum(f(x) * w) by backprop against central finite differences.
    fn check_gradient(f: impl Fn(&Tensor) -> Result<Tensor>, shape: &[usize]) {
        let x0 = input(shape, 2);
        let x = Var::from_tensor(&x0).expect("var");
        let out = f(x.as_tensor()).expect("forward");
        let w = input(out.dims(), 3);
        let loss = (out * &w).expect("mul").sum_all().expect("sum");
        let grads = loss.backward().expect("backward");
        let g: Vec<f64> = grads
            .get(&x)
            .expect("grad")
            .flatten_all()
            .expect("flat")
            .to_vec1()
            .expect("vec");
        let base: Vec<f64> = x0.flatten_all().expect("flat").to_vec1().expect("vec");
        let eps = 1e-6;
        for k in 0..base.len() {
            let eval = |d: f64| {
                let mut v = base.clone();
                v[k] += d;
                let t = Tensor::from_vec(v, shape, &Device::Cpu).expect("t");
                (f(&t).expect("f") * &w)
                    .expect("mul")
                    .sum_all()
                    .expect("sum")
                    .to_scalar::<f64>()
                    .expect("s")
            };
            let fd = (eval(eps) - eval(-eps)) / (2.0 * eps);
            assert!(
                (fd - g[k]).abs() < 1e-6,
                "element {k}: backprop {} vs finite difference {fd}",
                g[k]
            );
        }
    }

    #[test]
    fn max_pool_gradient_matches_finite_differences() {
        // Odd sizes on purpose: candle's own max_pool2d misplaces these gradients.
        check_gradient(max_pool2x2, &[2, 2, 5, 7]);
    }

    #[test]
    fn conv_matches_a_naive_loop_and_its_gradient_is_right() {
        let mut params = ParamSet::new();
        let conv = Conv2x2::new(&mut params, "c", 3, 2, &mut Rng::new(4)).expect("conv");
        let w = Tensor::from_vec(
            conv.w
                .as_tensor()
                .to_dtype(DType::F64)
                .expect("w")
                .flatten_all()
                .expect("f")
                .to_vec1::<f64>()
                .expect("v"),
            (12, 2),
            &Device::Cpu,
        )
        .expect("w64");
        let b = conv.b.as_tensor().to_dtype(DType::F64).expect("b");
        let f = |x: &Tensor| -> Result<Tensor> {
            let (n, h, wd, c) = x.dims4()?;
            let (h2, w2) = (h / 2, wd / 2);
            let x = x.narrow(1, 0, 2 * h2)?.narrow(2, 0, 2 * w2)?;
            let cols = x
                .reshape((n, h2, 2, w2, 2 * c))?
                .transpose(2, 3)?
                .contiguous()?
                .reshape((n * h2 * w2, 4 * c))?;
            cols.matmul(&w)?.broadcast_add(&b)?.reshape((n, h2, w2, 2))
        };
        // Forward against a loop over blocks, on odd sizes.
        let x = input(&[2, 5, 7, 3], 8);
        let y: Vec<f64> = f(&x)
            .expect("f")
            .flatten_all()
            .expect("f")
            .to_vec1()
            .expect("v");
        let xv: Vec<f64> = x.flatten_all().expect("f").to_vec1().expect("v");
        let wv: Vec<f64> = w.flatten_all().expect("f").to_vec1().expect("v");
        let bv: Vec<f64> = b.to_vec1().expect("v");
        for n in 0..2 {
            for i in 0..2 {
                for j in 0..3 {
                    for o in 0..2 {
                        let mut acc = bv[o];
                        for dy in 0..2 {
                            for dx in 0..2 {
                                for c in 0..3 {
                                    let xi = ((n * 5 + 2 * i + dy) * 7 + 2 * j + dx) * 3 + c;
                                    acc += xv[xi] * wv[((dy * 2 + dx) * 3 + c) * 2 + o];
                                }
                            }
                        }
                        let got = y[((n * 2 + i) * 3 + j) * 2 + o];
                        assert!((got - acc).abs() < 1e-12, "{got} vs {acc}");
                    }
                }
            }
        }
        check_gradient(f, &[2, 5, 7, 3]);
    }

    #[test]
    fn bce_is_stable_and_its_gradient_right() {
        let logits = Tensor::new(&[-100.0f64, -3.0, 0.0, 2.0, 45.0], &Device::Cpu).expect("t");
        let targets = Tensor::new(&[0.0f64, 1.0, 1.0, 0.0, 1.0], &Device::Cpu).expect("t");
        let l = bce_with_logits(&logits, &targets)
            .expect("bce")
            .to_scalar::<f64>()
            .expect("s");
        assert!(l.is_finite());
        // Naive form where it is safe: -[y ln s + (1-y) ln(1-s)].
        let naive: f64 = [(-3.0f64, 1.0f64), (0.0, 1.0), (2.0, 0.0)]
            .iter()
            .map(|&(x, y)| {
                let s = 1.0 / (1.0 + (-x).exp());
                -(y * s.ln() + (1.0 - y) * (1.0 - s).ln())
            })
            .sum::<f64>();
        // The two extreme terms are ~0 (right answers), so the mean is naive / 5.
        assert!((l - naive / 5.0).abs() < 1e-9, "{l} vs {}", naive / 5.0);
        check_gradient(
            |x| {
                bce_with_logits(
                    x,
                    &Tensor::new(&[[0.0f64, 1.0, 1.0], [1.0, 0.0, 0.0]], &Device::Cpu)?,
                )
            },
            &[2, 3],
        );
    }

    #[test]
    fn seeded_tensors_repeat() {
        let a = randn(&mut Rng::new(9), &[3, 4], 0.5, DType::F32, &Device::Cpu).expect("a");
        let b = randn(&mut Rng::new(9), &[3, 4], 0.5, DType::F32, &Device::Cpu).expect("b");
        let (a, b): (Vec<f32>, Vec<f32>) = (
            a.flatten_all().expect("f").to_vec1().expect("v"),
            b.flatten_all().expect("f").to_vec1().expect("v"),
        );
        assert_eq!(a, b);
        let u = uniform(&mut Rng::new(1), &[1000], 0.1, DType::F64, &Device::Cpu).expect("u");
        let v: Vec<f64> = u.to_vec1().expect("v");
        assert!(v.iter().all(|x| (-0.1..0.1).contains(x)));
    }

    /// The fused Adam pass is bit-identical to the tensor-op form it replaced, over
    /// many steps (where any difference in rounding would compound), in f32 and f64.
    #[test]
    fn fused_adam_equals_the_tensor_ops_bit_for_bit() {
        for dtype in [DType::F32, DType::F64] {
            let run = |fused: bool| -> Vec<Vec<f64>> {
                let w0 = randn(&mut Rng::new(4), &[7, 5], 0.5, dtype, &Device::Cpu).expect("w");
                let b0 = randn(&mut Rng::new(5), &[5], 0.5, dtype, &Device::Cpu).expect("b");
                let (w, b) = (
                    Var::from_tensor(&w0).expect("w"),
                    Var::from_tensor(&b0).expect("b"),
                );
                let mut adam = Adam::new([&w, &b].into_iter(), 5e-2, 0.5, 0.9).expect("adam");
                let mut moments: Vec<(Tensor, Tensor)> = [&w, &b]
                    .iter()
                    .map(|v| {
                        let z = v.as_tensor().zeros_like().expect("zeros");
                        (z.clone(), z)
                    })
                    .collect();
                for step in 0..40u64 {
                    let x = randn(&mut Rng::new(100 + step), &[9, 7], 1.0, dtype, &Device::Cpu)
                        .expect("x");
                    let y = x
                        .matmul(w.as_tensor())
                        .and_then(|h| h.broadcast_add(b.as_tensor()))
                        .and_then(|h| h.tanh())
                        .and_then(|h| h.sqr())
                        .and_then(|h| h.mean_all())
                        .expect("loss");
                    if fused {
                        adam.backward_step(&y).expect("step");
                    } else {
                        adam.backward_step_tensor_ops(&y, &mut moments)
                            .expect("step");
                    }
                }
                [&w, &b]
                    .iter()
                    .map(|v| {
                        v.as_tensor()
                            .to_dtype(DType::F64)
                            .and_then(|t| t.flatten_all())
                            .and_then(|t| t.to_vec1())
                            .expect("values")
                    })
                    .collect()
            };
            let (fused, reference) = (run(true), run(false));
            assert_eq!(fused, reference, "{dtype:?}");
            // And it trained: the weights moved.
            let w0: Vec<f64> = randn(&mut Rng::new(4), &[7, 5], 0.5, dtype, &Device::Cpu)
                .and_then(|t| t.to_dtype(DType::F64))
                .and_then(|t| t.flatten_all())
                .and_then(|t| t.to_vec1())
                .expect("w0");
            assert_ne!(fused[0], w0);
        }
    }
}
