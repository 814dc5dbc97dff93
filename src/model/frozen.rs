//! The frozen extractor, E as it answers: its weights read from E's file into plain
//! vectors, the convolutions as products on the matrix kernel of [`super::mlp`], the
//! dense layers (one row each) as loops the compiler vectorises. A live capture is
//! one frame, where a tensor library's per-op allocations and copies cost more than
//! the arithmetic (about 6.8 M multiply-adds). Training runs `train::cnn::FastE`;
//! E on candle (`train::reference`) is the oracle the tests compare with: same
//! layers, same order of channels (dy, dx, c) and of flattening (h, w, c).

use std::collections::HashMap;
use std::path::Path;

use gemm::Parallelism;

use super::extractor::{EXTRACTOR_KIND, ExtractorConfig, VisualInput};
use super::mlp::{blocks, matmul};
use super::weights::WeightsFile;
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
    /// The layer `name` of a file's tensors (its shapes already checked).
    fn take(t: &mut Tensors, name: &str) -> Self {
        let (shape, w) = t.take(&format!("{name}.weight"));
        Self {
            w,
            b: t.take(&format!("{name}.bias")).1,
            inputs: shape[0],
            outputs: shape[1],
        }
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

/// E's tensors by name, as [`ExtractorConfig::tensors`] lists them.
struct Tensors(HashMap<String, (Vec<usize>, Vec<f32>)>);

impl Tensors {
    fn take(&mut self, name: &str) -> (Vec<usize>, Vec<f32>) {
        // The names come from the same config's list, so every one is there.
        self.0.remove(name).expect("a tensor of the config's list")
    }
}

/// E in evaluation mode, for one observation at a time.
#[derive(Debug, Clone)]
pub struct FrozenExtractor {
    config: ExtractorConfig,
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
    /// Reads E's file: its header's config, then every tensor that config lists,
    /// each of its shape and finite (the auxiliary heads' too, though they are not
    /// read here: a damaged file is refused whole).
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let file = WeightsFile::read(path, EXTRACTOR_KIND)?;
        let config: ExtractorConfig = file.config()?;
        config.check()?;
        Self::from_values(config, file.tensors(&config.tensors())?)
    }

    /// From the values of the tensors [`ExtractorConfig::tensors`] lists, in its order.
    pub fn from_values(config: ExtractorConfig, values: Vec<Vec<f32>>) -> Result<Self, ModelError> {
        config.check()?;
        let shapes = config.tensors();
        if values.len() != shapes.len()
            || shapes
                .iter()
                .zip(&values)
                .any(|((_, s), v)| s.iter().product::<usize>() != v.len())
        {
            return Err(ModelError::BadInput(format!(
                "{} tensors for an extractor of {} ({config:?})",
                values.len(),
                shapes.len()
            )));
        }
        let mut t = Tensors(
            shapes
                .into_iter()
                .zip(values)
                .map(|((name, shape), v)| (name, (shape, v)))
                .collect(),
        );
        let (height, width) = config.input_size();
        let gamma = t.take("bn5.weight").1;
        let beta = t.take("bn5.bias").1;
        let mean = t.take("bn5.running_mean").1;
        let var = t.take("bn5.running_var").1;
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
            config,
            height,
            width,
            planes: config.planes(),
            conv: ["conv1", "conv2", "conv3"]
                .iter()
                .map(|n| Dense::take(&mut t, n))
                .collect(),
            fc4: Dense::take(&mut t, "fc4"),
            fc5: Dense::take(&mut t, "fc5"),
            bn_scale,
            bn_shift,
            fc6: Dense::take(&mut t, "fc6"),
            out: Dense::take(&mut t, "out"),
        })
    }

    /// The config E was built with (its preprocessing, frame size and inputs).
    pub fn config(&self) -> &ExtractorConfig {
        &self.config
    }

    /// x_v and E's class probabilities of one observation: E's seven layers (the
    /// paper's "Multimodal inputs", Sec. V-A) in evaluation mode, batch norm from its
    /// running statistics.
    ///
    /// # Shapes
    /// planes (h, w, planes) channels last, meta (meta_len) -> x_v (feature_dim),
    /// p (4); each convolution halves h and w (odd last rows and columns dropped),
    /// the pool halves them once more before fc4.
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

#[cfg(all(test, feature = "train"))]
mod tests {
    use super::*;
    use crate::depth::Metres;
    use crate::geometry::Meta;
    use crate::train::reference::extractor::Extractor;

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

    /// The extractor the node loads from E's file is the one training hands over,
    /// number for number; a damaged file is refused by name.
    #[test]
    fn the_loaded_extractor_is_the_trained_one() {
        let config = ExtractorConfig {
            space_head: true,
            plane_features: true,
            ..ExtractorConfig::with_height_plane()
        };
        let e = Extractor::new(config, 7).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.safetensors");
        e.save(&path).unwrap();
        let loaded = FrozenExtractor::load(&path).unwrap();
        assert_eq!(loaded.config(), &config);
        let frame = Metres {
            width: 640,
            height: 480,
            data: (0..640 * 480)
                .map(|i| 0.8 + (i % 13) as f32 * 0.05)
                .collect(),
        };
        let meta = Meta {
            camera_height_m: 1.1,
            target_height_m: 0.7,
            camera_angle_rad: -0.6,
        };
        let input = VisualInput::new(&config, &frame, meta).unwrap();
        assert_eq!(
            loaded.features(&input).unwrap(),
            e.frozen().unwrap().features(&input).unwrap()
        );
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 8]).unwrap();
        let err = FrozenExtractor::load(&path).unwrap_err().to_string();
        assert!(err.contains("e.safetensors"), "{err}");
        let bad = ExtractorConfig {
            dropout: 1.5,
            ..config
        };
        let err = FrozenExtractor::from_values(bad, Vec::new())
            .unwrap_err()
            .to_string();
        assert!(err.contains("dropout 1.5"), "{err}");
    }

    fn matches_for(config: ExtractorConfig) {
        let e = Extractor::new(config, 3).unwrap();
        let f = e.frozen().unwrap();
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
