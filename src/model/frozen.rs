//! The frozen extractor for inference: E's weights copied out of candle into plain
//! vectors, the convolutions as products on the matrix kernel of [`super::mlp`], the
//! dense layers (one row each) as loops the compiler vectorises. A live capture is
//! one frame, where candle's per-op allocations and copies cost more than the
//! arithmetic (about 6.8 M multiply-adds); training runs [`super::cnn`].
//! Same layers, same order of channels (dy, dx, c) and of flattening (h, w, c);
//! `tests` compares it with candle's forward.

use candle_core::Var;

use gemm::Parallelism;

use super::cnn::blocks;
use super::extractor::{Extractor, VisualInput};
use super::mlp::matmul;
use crate::error::ModelError;

#[derive(Debug, Clone)]
struct Dense {
    /// (inputs, outputs), row-major: W[i * outputs + o].
    w: Vec<f32>,
    b: Vec<f32>,
    inputs: usize,
    outputs: usize,
}

impl Dense {
    fn from(w: &Var, b: &Var) -> Result<Self, ModelError> {
        let (inputs, outputs) = w.as_tensor().dims2()?;
        Ok(Self {
            w: w.as_tensor().flatten_all()?.to_vec1()?,
            b: b.as_tensor().to_vec1()?,
            inputs,
            outputs,
        })
    }

    /// y = x W + b for one row x.
    fn apply(&self, x: &[f32], y: &mut [f32]) {
        y.copy_from_slice(&self.b);
        for (i, &v) in x.iter().enumerate() {
            if v == 0.0 {
                continue; // ReLU outputs are often zero
            }
            let row = &self.w[i * self.outputs..(i + 1) * self.outputs];
            for (a, &w) in y.iter_mut().zip(row) {
                *a += v * w;
            }
        }
    }
}

fn relu(v: &mut [f32]) {
    for x in v {
        *x = x.max(0.0);
    }
}

/// E in evaluation mode, for one observation at a time.
#[derive(Debug, Clone)]
pub struct FrozenExtractor {
    height: usize,
    width: usize,
    planes: usize,
    conv: Vec<Dense>,
    fc4: Dense,
    fc5: Dense,
    /// BatchNorm in evaluation mode as y = x * scale + shift.
    bn_scale: Vec<f32>,
    bn_shift: Vec<f32>,
    fc6: Dense,
    out: Dense,
}

impl FrozenExtractor {
    pub fn new(e: &Extractor) -> Result<Self, ModelError> {
        let p = e.layers();
        let (height, width) = e.config.input_size();
        let gamma: Vec<f32> = p.bn.0.as_tensor().to_vec1()?;
        let beta: Vec<f32> = p.bn.1.as_tensor().to_vec1()?;
        let mean: Vec<f32> = p.bn.2.as_tensor().to_vec1()?;
        let var: Vec<f32> = p.bn.3.as_tensor().to_vec1()?;
        let bn_scale: Vec<f32> = gamma
            .iter()
            .zip(&var)
            .map(|(g, v)| g / (v + 1e-5).sqrt())
            .collect();
        let bn_shift = beta
            .iter()
            .zip(&mean)
            .zip(&bn_scale)
            .map(|((b, m), s)| b - m * s)
            .collect();
        Ok(Self {
            height,
            width,
            planes: e.config.planes(),
            conv: p
                .conv
                .iter()
                .map(|(w, b)| Dense::from(w, b))
                .collect::<Result<_, _>>()?,
            fc4: Dense::from(p.fc4.0, p.fc4.1)?,
            fc5: Dense::from(p.fc5.0, p.fc5.1)?,
            bn_scale,
            bn_shift,
            fc6: Dense::from(p.fc6.0, p.fc6.1)?,
            out: Dense::from(p.out.0, p.out.1)?,
        })
    }

    /// x_v and E's class probabilities of one observation.
    pub fn features(&self, input: &VisualInput) -> Result<(Vec<f32>, [f32; 4]), ModelError> {
        let (mut h, mut w, mut c) = (self.height, self.width, self.planes);
        if input.planes.len() != h * w * c {
            return Err(ModelError::BadInput(format!(
                "visual input has {} values, the extractor takes {}",
                input.planes.len(),
                h * w * c
            )));
        }
        if self.fc4.outputs + input.meta.len() != self.fc5.inputs {
            return Err(ModelError::BadInput(format!(
                "{} metadata values, the extractor takes {}",
                input.meta.len(),
                self.fc5.inputs.saturating_sub(self.fc4.outputs)
            )));
        }
        let mut x = input.planes.clone();
        let mut rows = Vec::new();
        for d in &self.conv {
            // 2x2 stride-2 convolution, channels last; odd last rows/columns dropped.
            // The blocks do not overlap, so the layer is one product of the block
            // rows with the weights.
            let (h2, w2, co) = (h / 2, w / 2, d.outputs);
            blocks(&x, (1, h, w, c), &mut rows);
            let mut y: Vec<f32> = Vec::with_capacity(h2 * w2 * co);
            for _ in 0..h2 * w2 {
                y.extend_from_slice(&d.b);
            }
            matmul(
                &mut y,
                &rows,
                &d.w,
                (h2 * w2, 4 * c, co),
                false,
                false,
                true,
                Parallelism::None,
            );
            relu(&mut y);
            (x, h, w, c) = (y, h2, w2, co);
        }
        // 2x2 max pool, channels last.
        let (h2, w2) = (h / 2, w / 2);
        let mut pooled = vec![f32::NEG_INFINITY; h2 * w2 * c];
        for py in 0..h2 {
            for px in 0..w2 {
                let o = &mut pooled[(py * w2 + px) * c..(py * w2 + px + 1) * c];
                for dy in 0..2 {
                    for dx in 0..2 {
                        let s = ((2 * py + dy) * w + 2 * px + dx) * c;
                        for (a, &v) in o.iter_mut().zip(&x[s..s + c]) {
                            *a = a.max(v);
                        }
                    }
                }
            }
        }
        if pooled.len() != self.fc4.inputs {
            return Err(ModelError::BadInput(format!(
                "pooled features are {}, fc4 takes {}",
                pooled.len(),
                self.fc4.inputs
            )));
        }
        let mut f4 = vec![0.0f32; self.fc4.outputs];
        self.fc4.apply(&pooled, &mut f4);
        relu(&mut f4);
        f4.extend_from_slice(&input.meta);
        let mut f5 = vec![0.0f32; self.fc5.outputs];
        self.fc5.apply(&f4, &mut f5);
        for ((v, s), t) in f5.iter_mut().zip(&self.bn_scale).zip(&self.bn_shift) {
            *v = (*v * s + t).max(0.0);
        }
        let mut xv = vec![0.0f32; self.fc6.outputs];
        self.fc6.apply(&f5, &mut xv);
        relu(&mut xv);
        let mut logits = vec![0.0f32; self.out.outputs];
        self.out.apply(&xv, &mut logits);
        let m = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let e: Vec<f32> = logits.iter().map(|l| (l - m).exp()).collect();
        let s: f32 = e.iter().sum();
        if e.len() != 4 {
            return Err(ModelError::BadInput(format!(
                "E has {} classes, not 4",
                e.len()
            )));
        }
        Ok((xv, [e[0] / s, e[1] / s, e[2] / s, e[3] / s]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth::Metres;
    use crate::geometry::Meta;
    use crate::model::extractor::ExtractorConfig;

    #[test]
    fn matches_candles_forward() {
        for config in [
            ExtractorConfig::paper(),
            ExtractorConfig {
                kind_head: true,
                space_head: true,
                plane_features: true,
                ..ExtractorConfig::with_height_plane()
            },
        ] {
            matches_for(config);
        }
    }

    fn matches_for(config: ExtractorConfig) {
        let e = Extractor::new(config, 3).unwrap();
        let f = FrozenExtractor::new(&e).unwrap();
        let mut rng = crate::rng::Rng::new(11);
        for k in 0..3 {
            let data = (0..config.frame_width * config.frame_height)
                .map(|_| {
                    if rng.uniform() < 0.1 {
                        f32::NAN
                    } else {
                        (0.5 + 3.0 * rng.uniform()) as f32
                    }
                })
                .collect();
            let frame = Metres {
                width: config.frame_width,
                height: config.frame_height,
                data,
            };
            let meta = Meta {
                camera_height_m: 1.0 + 0.1 * f64::from(k),
                target_height_m: 0.7,
                camera_angle_rad: -0.5,
            };
            let input = VisualInput::new(&config, &frame, meta).unwrap();
            assert_eq!(input.meta.len(), config.meta_len());
            let (xv, p) = e.features(&[&input]).unwrap();
            let (xv2, p2) = f.features(&input).unwrap();
            let scale = xv.iter().fold(1e-3f32, |a, v| a.max(v.abs()));
            for (a, b) in xv.iter().zip(&xv2) {
                assert!((a - b).abs() <= 1e-4 * scale, "{a} vs {b}");
            }
            for (a, b) in p.iter().zip(&p2) {
                assert!((a - b).abs() <= 1e-5, "{a} vs {b}");
            }
        }
    }
}
