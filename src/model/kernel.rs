//! The plain networks' matrix kernel: products on the `gemm` crate with transposes
//! expressed as strides, dense layers over buffers kept across calls, the block rows
//! of a 2x2 stride-2 convolution, ReLU. E's frozen forward, D's forward and, with
//! training, E's, G's and D's training passes (`train::cnn`, `train::plain`) are
//! written on it.
//!
//! candle pays an allocation (and zeroing) for every op's output and gradient and
//! reaches about half of PyTorch's rate on these products (../shared/FIELD-NOTES.md);
//! the networks are chains of such layers, so they are written out rather than run on
//! a tensor library. Their candle form (`train::reference`) is the seeded
//! initialisation every trainer starts from, the reference training loop and the
//! tests' oracle.

use gemm::{Parallelism, gemm};

use crate::error::ModelError;

/// `out (m x n) = [out +] a (m x k) . b (k x n)`, all row-major; `ta` reads `a` from a
/// k x m buffer (its transpose), `tb` reads `b` from an n x k buffer.
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    out: &mut [f32],
    a: &[f32],
    b: &[f32],
    (m, k, n): (usize, usize, usize),
    ta: bool,
    tb: bool,
    accumulate: bool,
    par: Parallelism,
) {
    assert!(out.len() >= m * n && a.len() >= m * k && b.len() >= k * n);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            out[..m * n].fill(0.0);
        }
        return;
    }
    // (column stride, row stride) of each operand as gemm takes them.
    let (a_cs, a_rs) = if ta { (m as isize, 1) } else { (1, k as isize) };
    let (b_cs, b_rs) = if tb { (k as isize, 1) } else { (1, n as isize) };
    // SAFETY: the asserts above bound every index the strides reach: a's (i, j) is
    // at i * a_rs + j * a_cs < m * k, b's at < k * n, out's at i * n + j < m * n.
    unsafe {
        gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            par,
        );
    }
}

/// A tensor of a plain network; built with `train`, also its gradient and Adam's
/// moments (`train::plain`), which a build without training neither has nor fills.
#[derive(Debug, Clone)]
pub struct Param {
    pub value: Vec<f32>,
    #[cfg(feature = "train")]
    pub grad: Vec<f32>,
    #[cfg(feature = "train")]
    pub(crate) m: Vec<f32>,
    #[cfg(feature = "train")]
    pub(crate) v: Vec<f32>,
}

impl Param {
    pub(crate) fn new(value: Vec<f32>) -> Self {
        #[cfg(feature = "train")]
        let n = value.len();
        Self {
            value,
            #[cfg(feature = "train")]
            grad: vec![0.0; n],
            #[cfg(feature = "train")]
            m: vec![0.0; n],
            #[cfg(feature = "train")]
            v: vec![0.0; n],
        }
    }
}

/// y = x W + b, W stored (in, out) row-major as `layers::Linear` does.
#[derive(Debug, Clone)]
pub struct Dense {
    pub inputs: usize,
    pub outputs: usize,
    pub w: Param,
    pub b: Param,
}

impl Dense {
    /// A layer of `inputs` x `outputs` weights (row-major, W[i * outputs + o]) and
    /// `outputs` biases.
    pub fn new(
        inputs: usize,
        outputs: usize,
        w: Vec<f32>,
        b: Vec<f32>,
    ) -> Result<Self, ModelError> {
        if w.len() != inputs * outputs || b.len() != outputs {
            return Err(ModelError::BadInput(format!(
                "a {inputs} x {outputs} layer given {} weights and {} biases",
                w.len(),
                b.len()
            )));
        }
        Ok(Self {
            inputs,
            outputs,
            w: Param::new(w),
            b: Param::new(b),
        })
    }

    /// `y (n x out) = x (n x in) W + b`.
    pub(crate) fn forward(&self, x: &[f32], n: usize, y: &mut Vec<f32>, par: Parallelism) {
        y.resize(n * self.outputs, 0.0);
        for row in y.chunks_exact_mut(self.outputs) {
            row.copy_from_slice(&self.b.value);
        }
        matmul(
            y,
            x,
            &self.w.value,
            (n, self.inputs, self.outputs),
            false,
            false,
            true,
            par,
        );
    }
}

/// Rows of the block matrix of a 2x2 stride-2 convolution over `x` (n, h, w, c),
/// channels last: one row per output pixel (n, h / 2, w / 2), holding the block's four
/// pixels in (dy, dx, c) order. An odd last row or column is left out, as the candle
/// layer narrows it away.
pub(crate) fn blocks(x: &[f32], shape: (usize, usize, usize, usize), rows: &mut Vec<f32>) {
    // The first layer's pixels are 2 or 3 values: a copy of a length known at compile
    // time is a few moves, where a call to memcpy per pixel pair was a tenth of a step.
    match shape.3 {
        2 => blocks_of::<4>(x, shape, rows),
        3 => blocks_of::<6>(x, shape, rows),
        _ => blocks_of::<0>(x, shape, rows),
    }
}

/// [`blocks`] for pixel pairs of `PAIR` values (2c), or any length when `PAIR` is 0.
fn blocks_of<const PAIR: usize>(
    x: &[f32],
    (n, h, w, c): (usize, usize, usize, usize),
    rows: &mut Vec<f32>,
) {
    let (h2, w2) = (h / 2, w / 2);
    let pair = 2 * c;
    debug_assert!(PAIR == 0 || PAIR == pair);
    rows.clear();
    rows.resize(n * h2 * w2 * 2 * pair, 0.0);
    let mut out = rows.chunks_exact_mut(pair);
    for i in 0..n {
        let image = &x[i * h * w * c..(i + 1) * h * w * c];
        for y in 0..h2 {
            let top = &image[2 * y * w * c..(2 * y + 1) * w * c];
            let bottom = &image[(2 * y + 1) * w * c..(2 * y + 2) * w * c];
            for xb in 0..w2 {
                for line in [top, bottom] {
                    let src = &line[xb * pair..(xb + 1) * pair];
                    // `rows` was sized to one pair per (image, row, block, line) above,
                    // and a pair is `PAIR` values whenever `PAIR` is not 0.
                    let dst = out.next().expect("rows");
                    if PAIR > 0 {
                        let src: &[f32; PAIR] = src.try_into().expect("pair");
                        let dst: &mut [f32; PAIR] = dst.try_into().expect("pair");
                        *dst = *src;
                    } else {
                        dst.copy_from_slice(src);
                    }
                }
            }
        }
    }
}

pub(crate) fn relu_in_place(v: &mut [f32]) {
    for x in v {
        *x = x.max(0.0);
    }
}

/// Which matrix kernel threads to use: one per trial when the protocol runs trials
/// side by side (`RAYON_NUM_THREADS=1`), else rayon's pool.
pub fn parallelism() -> Parallelism {
    if rayon::current_num_threads() > 1 {
        Parallelism::Rayon(0)
    } else {
        Parallelism::None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn naive(
        a: &[f32],
        b: &[f32],
        (m, k, n): (usize, usize, usize),
        ta: bool,
        tb: bool,
    ) -> Vec<f32> {
        let mut out = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = 0.0f64;
                for l in 0..k {
                    let x = if ta { a[l * m + i] } else { a[i * k + l] };
                    let y = if tb { b[j * k + l] } else { b[l * n + j] };
                    s += f64::from(x) * f64::from(y);
                }
                out[i * n + j] = s as f32;
            }
        }
        out
    }

    fn random(n: usize, seed: u64) -> Vec<f32> {
        let mut r = Rng::new(seed);
        (0..n).map(|_| r.normal() as f32).collect()
    }

    #[test]
    fn matmul_equals_the_naive_product_for_every_transpose() {
        for (m, k, n) in [(1, 1, 1), (7, 5, 3), (50, 37, 100), (3, 200, 1), (64, 1, 9)] {
            for ta in [false, true] {
                for tb in [false, true] {
                    for par in [Parallelism::None, Parallelism::Rayon(2)] {
                        let a = random(m * k, 1);
                        let b = random(k * n, 2);
                        let want = naive(&a, &b, (m, k, n), ta, tb);
                        let mut out = vec![f32::NAN; m * n];
                        matmul(&mut out, &a, &b, (m, k, n), ta, tb, false, par);
                        for (x, y) in out.iter().zip(&want) {
                            assert!(
                                (x - y).abs() < 1e-4 * (1.0 + y.abs()),
                                "{m}x{k}x{n} {ta} {tb}"
                            );
                        }
                        // Accumulating adds to what is there.
                        let mut acc = vec![1.0f32; m * n];
                        matmul(&mut acc, &a, &b, (m, k, n), ta, tb, true, par);
                        for (x, y) in acc.iter().zip(&want) {
                            assert!((x - 1.0 - y).abs() < 1e-4 * (1.0 + y.abs()));
                        }
                    }
                }
            }
        }
    }
}
