//! Multinomial logistic regression, deterministic (zero start, a fixed number of full
//! steps): what the language heads are fitted with (`train::heads`) and what the
//! probes of `eval::probe` measure a feature block by.

/// Multinomial logistic regression on standardised features: full-batch gradient
/// descent with Adam and a small L2 penalty, deterministic (zero start, fixed steps).
#[derive(Debug, Clone)]
pub struct LinearProbe {
    pub(crate) dim: usize,
    pub(crate) classes: usize,
    pub(crate) mean: Vec<f64>,
    pub(crate) scale: Vec<f64>,
    /// classes x (dim + 1), the last column the bias.
    pub(crate) weights: Vec<f64>,
}

impl LinearProbe {
    /// Fits on `x` (rows of `dim`) and labels `y` in 0..classes.
    pub fn fit(x: &[f32], y: &[u32], dim: usize, classes: usize) -> Self {
        let n = y.len();
        let mut mean = vec![0.0; dim];
        let mut scale = vec![0.0; dim];
        for row in x.chunks_exact(dim) {
            for (m, v) in mean.iter_mut().zip(row) {
                *m += f64::from(*v) / n.max(1) as f64;
            }
        }
        for row in x.chunks_exact(dim) {
            for ((s, v), m) in scale.iter_mut().zip(row).zip(&mean) {
                *s += (f64::from(*v) - m).powi(2) / n.max(1) as f64;
            }
        }
        for s in &mut scale {
            *s = if *s > 1e-12 { 1.0 / s.sqrt() } else { 0.0 };
        }
        let cols = dim + 1;
        let z: Vec<f64> = x
            .chunks_exact(dim)
            .flat_map(|row| {
                row.iter()
                    .zip(&mean)
                    .zip(&scale)
                    .map(|((v, m), s)| (f64::from(*v) - m) * s)
                    .chain(std::iter::once(1.0))
                    .collect::<Vec<_>>()
            })
            .collect();
        let mut w = vec![0.0; classes * cols];
        let (mut m1, mut m2) = (vec![0.0; w.len()], vec![0.0; w.len()]);
        let (lr, b1, b2, l2) = (0.05, 0.9, 0.999, 1e-3);
        let mut grad = vec![0.0; w.len()];
        let mut p = vec![0.0; classes];
        for step in 1..=400 {
            grad.iter_mut().for_each(|g| *g = 0.0);
            for (row, &label) in z.chunks_exact(cols).zip(y) {
                logits(&w, row, &mut p);
                softmax(&mut p);
                p[label as usize] -= 1.0;
                for (c, pc) in p.iter().enumerate() {
                    let g = &mut grad[c * cols..(c + 1) * cols];
                    for (gi, xi) in g.iter_mut().zip(row) {
                        *gi += pc * xi / n.max(1) as f64;
                    }
                }
            }
            let t = step as f64;
            for i in 0..w.len() {
                let g = grad[i] + if i % cols == dim { 0.0 } else { l2 * w[i] };
                m1[i] = b1 * m1[i] + (1.0 - b1) * g;
                m2[i] = b2 * m2[i] + (1.0 - b2) * g * g;
                let mh = m1[i] / (1.0 - b1.powf(t));
                let vh = m2[i] / (1.0 - b2.powf(t));
                w[i] -= lr * mh / (vh.sqrt() + 1e-8);
            }
        }
        Self {
            dim,
            classes,
            mean,
            scale,
            weights: w,
        }
    }

    /// The most likely class of one feature row.
    pub fn predict(&self, row: &[f32]) -> u32 {
        let z: Vec<f64> = row
            .iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((v, m), s)| (f64::from(*v) - m) * s)
            .chain(std::iter::once(1.0))
            .collect();
        let mut p = vec![0.0; self.classes];
        logits(&self.weights, &z, &mut p);
        argmax(&p) as u32
    }

    /// Accuracy on rows `x` with labels `y`.
    pub fn accuracy(&self, x: &[f32], y: &[u32]) -> f64 {
        let right = x
            .chunks_exact(self.dim)
            .zip(y)
            .filter(|(row, label)| self.predict(row) == **label)
            .count();
        right as f64 / y.len().max(1) as f64
    }
}

fn logits(w: &[f64], row: &[f64], out: &mut [f64]) {
    let cols = row.len();
    for (c, o) in out.iter_mut().enumerate() {
        *o = w[c * cols..(c + 1) * cols]
            .iter()
            .zip(row)
            .map(|(a, b)| a * b)
            .sum();
    }
}

fn softmax(p: &mut [f64]) {
    let max = p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut sum = 0.0;
    for v in p.iter_mut() {
        *v = (*v - max).exp();
        sum += *v;
    }
    for v in p.iter_mut() {
        *v /= sum;
    }
}

fn argmax(p: &[f64]) -> usize {
    p.iter()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, v)| {
            if *v > bv { (i, *v) } else { (bi, bv) }
        })
        .0
}
