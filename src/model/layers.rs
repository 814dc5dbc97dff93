//! Building blocks the networks share, written around known candle 0.11.1 problems
//! (../shared/FIELD-NOTES.md): its `max_pool2d` backward is wrong (gradients 4x too
//! small, misplaced for odd sizes), `binary_cross_entropy_with_logit` overflows near
//! logit 40, and its CPU generator cannot be seeded.

use candle_core::{DType, Device, Result, Tensor};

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
}
