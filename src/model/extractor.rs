//! The extractor E: the paper's seven-layer CNN from a depth image and its metadata
//! (camera height, target-area height, camera angle) to the 200-d visual feature x_v,
//! trained alone with cross-entropy (J_v = J_C) and then frozen.
//!
//! The paper fixes seven layers, 2x2 filters for convolution and pooling, three
//! convolutions first, the metadata joined at the fifth layer, dropout on the first,
//! batch normalisation on the fifth, ReLU and x_v at the sixth. It leaves channel
//! counts and widths open; ours are chosen so that 100 epochs train in minutes on two
//! CPU cores (see [`ExtractorConfig::paper`]).

use std::path::Path;

use candle_core::{D, Device, Tensor};
use serde::{Deserialize, Serialize};

use super::layers::{BatchNorm1d, Conv2x2, Linear, dropout, max_pool2x2_nhwc};
use super::params::{ParamSet, WeightsFile};
use crate::depth::{Metres, Preprocess};
use crate::error::ModelError;
use crate::geometry::Meta;
use crate::rng::Rng;

/// Shapes and regularisation of E.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExtractorConfig {
    /// How a depth frame becomes the network's input planes (shared with the node).
    pub preprocess: Preprocess,
    /// Size of the frame the network was built for (the Xtion's 640 x 480).
    pub frame_width: u32,
    pub frame_height: u32,
    /// Channels of the three convolutions.
    pub channels: [usize; 3],
    /// Width of the fourth (fully connected) layer.
    pub fc4: usize,
    /// Width of the fifth layer, where the metadata joins.
    pub fc5: usize,
    /// Dimension of x_v (the sixth layer).
    pub feature_dim: usize,
    pub classes: usize,
    /// Dropout rate on the first layer's output.
    pub dropout: f64,
    /// A third input plane: every valid pixel back-projected with the camera pose
    /// (camera height and tilt) into its height above the target surface, averaged
    /// per block. The surface reads 0, what stands on it above 0, so free space is
    /// metric and the same from every viewpoint. Not in the paper (its E sees depth
    /// and metadata only); off in [`ExtractorConfig::paper`]. Files written before
    /// the field existed have it off.
    #[serde(default)]
    pub height_plane: bool,
    /// A second head on x_v, trained beside the class head to name the furniture kind
    /// in view (table, drawer, desk, shelf): D needs the kind from x_v to see that an
    /// instruction names another, and the class labels alone never ask E for it. Not
    /// in the paper; absent from older files. Inference does not use the head.
    #[serde(default)]
    pub kind_head: bool,
    /// A regression head on x_v for the area's free space: the side of its largest
    /// free square (m, clamped to [`SPACE_HEAD_MAX_M`](crate::measure::SPACE_HEAD_MAX_M), scaled to [0, 1]) and the
    /// share of it in view. The class labels ask E for free space only through the
    /// object's size, which E never sees; this asks for it in metres, so x_v
    /// carries it and D can weigh it against the object the instruction names. Not
    /// in the paper; absent from older files. Inference does not use the head.
    #[serde(default)]
    pub space_head: bool,
    /// The free space measured geometrically, without a map (see
    /// [`crate::measure::plane_features`]), joined to the metadata at the
    /// fifth layer: the largest free square in a few windows around the aim point and
    /// the share of each observed. A largest-square search is a global operation that
    /// three 2x2 convolutions do not learn from a few thousand images (free-space
    /// probe on x_v 46 % with the space head alone); measured, it is one more thing
    /// the camera says. Not in the paper; absent from older files.
    #[serde(default)]
    pub plane_features: bool,
}

/// Weight of the space head's squared error beside the cross-entropies (its targets
/// lie in [0, 1], so its error is an order of magnitude smaller).
pub const SPACE_HEAD_WEIGHT: f64 = 5.0;

/// Heights above the target surface are clamped to +-this and divided by it (m): a
/// plate on a table is 2 cm, a bottle 25 cm; the next shelf board or the floor are
/// all "far" alike.
pub const HEIGHT_PLANE_RANGE_M: f32 = 0.3;

impl ExtractorConfig {
    /// The frame is averaged 4x4 first (640x480 -> 160x120, with a second plane of
    /// valid-pixel shares), then three 2x2 stride-2 convolutions (16, 32, 64
    /// channels: 80x60, 40x30, 20x15), a 2x2 pool and FC 256 (layer 4), the metadata
    /// joined into FC 256 + BN (layer 5), FC 200 = x_v (layer 6), FC 4 (layer 7). A
    /// full-resolution input with a large FC does not fit in memory on these machines
    /// (FIELD-NOTES); this one has 1.2 M weights and 3 M multiply-adds per image.
    pub fn paper() -> Self {
        Self {
            preprocess: Preprocess::XTION,
            frame_width: 640,
            frame_height: 480,
            channels: [16, 32, 64],
            fc4: 256,
            fc5: 256,
            feature_dim: 200,
            classes: 4,
            dropout: 0.2,
            height_plane: false,
            kind_head: false,
            space_head: false,
            plane_features: false,
        }
    }

    /// The paper's E with the height plane added (see [`ExtractorConfig::height_plane`]).
    pub fn with_height_plane() -> Self {
        Self {
            height_plane: true,
            ..Self::paper()
        }
    }

    /// Input planes: normalised depth, valid share, and the height plane if on.
    pub fn planes(&self) -> usize {
        2 + usize::from(self.height_plane)
    }

    /// Values joined at the fifth layer: the three of [`Meta`] and the plane features
    /// if on.
    pub fn meta_len(&self) -> usize {
        3 + if self.plane_features {
            crate::measure::PLANE_FEATURES
        } else {
            0
        }
    }

    /// (height, width) of the input planes.
    pub fn input_size(&self) -> (usize, usize) {
        let (w, h) = self
            .preprocess
            .output_size(self.frame_width, self.frame_height);
        (h as usize, w as usize)
    }

    /// (h, w) after the three stride-2 convolutions and the pool.
    fn trunk_size(&self) -> (usize, usize) {
        let (h, w) = self.input_size();
        (h / 16, w / 16)
    }
}

/// One observation turned into network input: channels-last planes (h, w, planes)
/// and the values joined at the fifth layer (metadata, then the plane features if on).
#[derive(Debug, Clone, PartialEq)]
pub struct VisualInput {
    pub planes: Vec<f32>,
    pub meta: Vec<f32>,
}

impl VisualInput {
    /// An input built for another extractor is named, not a panic further in.
    pub(crate) fn check_size(&self, planes: usize, meta: usize) -> Result<(), ModelError> {
        if self.planes.len() != planes || self.meta.len() != meta {
            return Err(ModelError::BadInput(format!(
                "visual input has {} plane values and {} metadata values, the extractor takes {planes} and {meta}",
                self.planes.len(),
                self.meta.len(),
            )));
        }
        Ok(())
    }

    /// Preprocesses a frame for a network built for `config`; the frame must have the
    /// size the network was built for and at least one valid pixel.
    pub fn new(config: &ExtractorConfig, frame: &Metres, meta: Meta) -> Result<Self, ModelError> {
        meta.check()?;
        if (frame.width, frame.height) != (config.frame_width, config.frame_height) {
            return Err(ModelError::BadInput(format!(
                "depth frame is {}x{}, the extractor takes {}x{}",
                frame.width, frame.height, config.frame_width, config.frame_height
            )));
        }
        if frame.data.iter().all(|z| z.is_nan()) {
            return Err(ModelError::BadInput(
                "depth frame has no valid pixel".to_string(),
            ));
        }
        let planar = config.preprocess.apply(frame);
        let (h, w) = config.input_size();
        let c = config.planes();
        let mut planes = vec![0.0f32; c * h * w];
        for i in 0..h * w {
            planes[c * i] = planar[i];
            planes[c * i + 1] = planar[h * w + i];
        }
        if config.height_plane {
            let heights = height_plane(config, frame, meta);
            for i in 0..h * w {
                planes[c * i + 2] = heights[i];
            }
        }
        let mut joined = meta.to_array().to_vec();
        if config.plane_features {
            joined.extend(crate::measure::plane_features(frame, meta));
        }
        Ok(Self {
            planes,
            meta: joined,
        })
    }
}

/// The height plane of [`ExtractorConfig::height_plane`]: per block, the mean over its
/// valid pixels of (height above the target surface) / [`HEIGHT_PLANE_RANGE_M`],
/// clamped to [-1, 1]; 0 where no pixel is valid (the valid-share plane tells).
/// A pixel (u, v) at depth z lies at height H + z (sin t - cos t (v - cy) / fy) for a
/// camera at height H tilted by t (pan and u do not change heights).
pub fn height_plane(config: &ExtractorConfig, frame: &Metres, meta: Meta) -> Vec<f32> {
    let k = crate::geometry::Intrinsics::XTION;
    let p = config.preprocess.pool.max(1) as usize;
    let (ow, oh) = config.preprocess.output_size(frame.width, frame.height);
    let (ow, oh, fw) = (ow as usize, oh as usize, frame.width as usize);
    let (st, ct) = (meta.camera_angle_rad.sin(), meta.camera_angle_rad.cos());
    let base = (meta.camera_height_m - meta.target_height_m) as f32;
    let mut sum = vec![0.0f32; ow * oh];
    let mut cnt = vec![0u32; ow * oh];
    for y in 0..oh * p {
        let slope = (st - ct * (y as f64 - k.cy) / k.fy) as f32;
        let row = &frame.data[y * fw..y * fw + ow * p];
        let out = (y / p) * ow;
        for (x, z) in row.iter().enumerate() {
            if z.is_nan() {
                continue;
            }
            let rel = ((base + z * slope) / HEIGHT_PLANE_RANGE_M).clamp(-1.0, 1.0);
            sum[out + x / p] += rel;
            cnt[out + x / p] += 1;
        }
    }
    sum.iter()
        .zip(&cnt)
        .map(|(s, c)| if *c > 0 { s / *c as f32 } else { 0.0 })
        .collect()
}

/// E with its weights.
#[derive(Debug, Clone)]
pub struct Extractor {
    pub config: ExtractorConfig,
    pub params: ParamSet,
    conv: [Conv2x2; 3],
    fc4: Linear,
    fc5: Linear,
    bn5: BatchNorm1d,
    fc6: Linear,
    out: Linear,
    // E's auxiliary heads: loaded with the file (so every tensor in it is checked) and
    // read only by training.
    #[cfg_attr(not(feature = "train"), allow(dead_code))]
    pub(crate) kind: Option<Linear>,
    #[cfg_attr(not(feature = "train"), allow(dead_code))]
    pub(crate) space: Option<Linear>,
}

/// Furniture kinds the kind head names.
pub const KINDS: usize = crate::domain::furniture::FurnitureKind::ALL.len();

pub const EXTRACTOR_KIND: &str = "mmcgan-extractor";

type Pair<'a> = (&'a candle_core::Var, &'a candle_core::Var);

/// Borrowed weights of E, layer by layer.
pub(crate) struct Layers<'a> {
    pub conv: Vec<Pair<'a>>,
    pub fc4: Pair<'a>,
    pub fc5: Pair<'a>,
    /// gamma, beta, running mean, running variance.
    pub bn: (
        &'a candle_core::Var,
        &'a candle_core::Var,
        &'a candle_core::Var,
        &'a candle_core::Var,
    ),
    pub fc6: Pair<'a>,
    pub out: Pair<'a>,
}

impl Extractor {
    pub fn new(config: ExtractorConfig, seed: u64) -> Result<Self, ModelError> {
        if !(0.0..1.0).contains(&config.dropout) {
            return Err(ModelError::BadInput(format!(
                "extractor dropout {} is not a rate in [0, 1)",
                config.dropout
            )));
        }
        let mut rng = Rng::for_stream(seed, &[0xE]);
        let mut p = ParamSet::new();
        let [c1, c2, c3] = config.channels;
        let conv = [
            Conv2x2::new(&mut p, "conv1", config.planes(), c1, &mut rng)?,
            Conv2x2::new(&mut p, "conv2", c1, c2, &mut rng)?,
            Conv2x2::new(&mut p, "conv3", c2, c3, &mut rng)?,
        ];
        let (ih, iw) = config.input_size();
        if ih < 16 || iw < 16 {
            return Err(ModelError::BadInput(format!(
                "extractor input {iw}x{ih} is too small for three stride-2 convolutions and a pool (16x16 at least)"
            )));
        }
        let (th, tw) = config.trunk_size();
        let fc4 = Linear::new(&mut p, "fc4", th * tw * c3, config.fc4, &mut rng)?;
        let fc5 = Linear::new(
            &mut p,
            "fc5",
            config.fc4 + config.meta_len(),
            config.fc5,
            &mut rng,
        )?;
        let bn5 = BatchNorm1d::new(&mut p, "bn5", config.fc5)?;
        let fc6 = Linear::new(&mut p, "fc6", config.fc5, config.feature_dim, &mut rng)?;
        let out = Linear::new(&mut p, "out", config.feature_dim, config.classes, &mut rng)?;
        let kind = if config.kind_head {
            Some(Linear::new(
                &mut p,
                "kind",
                config.feature_dim,
                KINDS,
                &mut rng,
            )?)
        } else {
            None
        };
        let space = if config.space_head {
            Some(Linear::new(
                &mut p,
                "space",
                config.feature_dim,
                2,
                &mut rng,
            )?)
        } else {
            None
        };
        Ok(Self {
            config,
            params: p,
            conv,
            fc4,
            fc5,
            bn5,
            fc6,
            out,
            kind,
            space,
        })
    }

    /// Class logits and x_v. `dropout_rng` set means training (dropout on, batch
    /// statistics in BN).
    ///
    /// # Shapes
    /// planes (n, h, w, planes), meta (n, meta_len) -> logits (n, classes), x_v (n, feature_dim)
    pub fn forward(
        &self,
        planes: &Tensor,
        meta: &Tensor,
        dropout_rng: Option<&mut Rng>,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let train = dropout_rng.is_some();
        let n = planes.dim(0)?;
        let mut x = self.conv[0].forward(planes)?.relu()?;
        if let Some(rng) = dropout_rng {
            x = dropout(&x, self.config.dropout, rng)?;
        }
        x = self.conv[1].forward(&x)?.relu()?;
        x = self.conv[2].forward(&x)?.relu()?;
        let x = max_pool2x2_nhwc(&x)?.reshape((n, ()))?;
        let x = self.fc4.forward(&x)?.relu()?;
        let x = Tensor::cat(&[&x, meta], 1)?;
        let x = self.bn5.forward(&self.fc5.forward(&x)?, train)?.relu()?;
        let feature = self.fc6.forward(&x)?.relu()?;
        let logits = self.out.forward(&feature)?;
        Ok((logits, feature))
    }

    /// x_v and class probabilities of observations, in evaluation mode, in batches.
    pub fn features(&self, inputs: &[&VisualInput]) -> Result<(Vec<f32>, Vec<f32>), ModelError> {
        let (mut feats, mut probs) = (Vec::new(), Vec::new());
        for chunk in inputs.chunks(64) {
            let (planes, meta) = self.batch(chunk)?;
            let (logits, f) = self.forward(&planes, &meta, None)?;
            feats.extend(f.flatten_all()?.to_vec1::<f32>()?);
            probs.extend(
                candle_nn::ops::softmax(&logits, D::Minus1)?
                    .flatten_all()?
                    .to_vec1::<f32>()?,
            );
        }
        Ok((feats, probs))
    }

    pub(crate) fn batch(&self, inputs: &[&VisualInput]) -> Result<(Tensor, Tensor), ModelError> {
        let (h, w) = self.config.input_size();
        let c = self.config.planes();
        let mut planes = Vec::with_capacity(inputs.len() * h * w * c);
        let m = self.config.meta_len();
        let mut meta = Vec::with_capacity(inputs.len() * m);
        for v in inputs {
            v.check_size(h * w * c, m)?;
            planes.extend_from_slice(&v.planes);
            meta.extend_from_slice(&v.meta);
        }
        let n = inputs.len();
        Ok((
            Tensor::from_vec(planes, (n, h, w, c), &Device::Cpu)?,
            Tensor::from_vec(meta, (n, m), &Device::Cpu)?,
        ))
    }

    /// The weights of each layer, for [`super::frozen::FrozenExtractor`].
    pub(crate) fn layers(&self) -> Layers<'_> {
        Layers {
            conv: self.conv.iter().map(|c| (&c.w, &c.b)).collect(),
            fc4: (&self.fc4.w, &self.fc4.b),
            fc5: (&self.fc5.w, &self.fc5.b),
            bn: (
                &self.bn5.gamma,
                &self.bn5.beta,
                &self.bn5.running_mean,
                &self.bn5.running_var,
            ),
            fc6: (&self.fc6.w, &self.fc6.b),
            out: (&self.out.w, &self.out.b),
        }
    }

    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let config = serde_json::to_value(self.config).expect("config serialises");
        self.params.save(path, EXTRACTOR_KIND, config)
    }

    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let file = WeightsFile::read(path, EXTRACTOR_KIND)?;
        let config: ExtractorConfig = file.config()?;
        let e = Self::new(config, 0)?;
        e.params.load_from(&file)?;
        Ok(e)
    }
}

/// What E learns to predict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExtractorTarget {
    /// The samples' labels (the paper: "E is trained considering the labeled data").
    #[default]
    Label,
    /// The rule's class of each training sample with the sentences' furniture left
    /// out (what the image and metadata can decide; see
    /// `dataset::format::SampleRecord::vision_class`). Under independent pairing a
    /// third of the labels are set by words E never sees; fitting those teaches E
    /// noise.
    Vision,
}

impl ExtractorTarget {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "label" => Some(Self::Label),
            "vision" => Some(Self::Vision),
            _ => None,
        }
    }
}

/// Hyper-parameters of E's training.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExtractorTraining {
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub seed: u64,
    /// Files written before the field existed trained on the labels.
    #[serde(default)]
    pub target: ExtractorTarget,
}

impl ExtractorTraining {
    /// 100 epochs and batch 64 as the paper; the Adam rate of tab:param (5e-5) is the
    /// GAN's, E's is not given: 5e-4 reaches its best validation accuracy within the
    /// 100 epochs on our data (1e-3 overshoots early, 5e-5 is still rising at 100).
    pub fn paper(seed: u64) -> Self {
        Self {
            epochs: 100,
            batch: 64,
            lr: 5e-4,
            beta1: 0.9,
            beta2: 0.999,
            seed,
            target: ExtractorTarget::Label,
        }
    }
}

pub fn argmax(p: &[f32]) -> usize {
    let mut best = 0;
    for (i, v) in p.iter().enumerate() {
        if *v > p[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn tiny() -> ExtractorConfig {
        ExtractorConfig {
            preprocess: Preprocess {
                pool: 4,
                z_near: 0.45,
                z_far: 4.0,
            },
            frame_width: 192,
            frame_height: 128,
            channels: [4, 4, 4],
            fc4: 8,
            fc5: 8,
            feature_dim: 6,
            classes: 4,
            dropout: 0.2,
            height_plane: false,
            kind_head: false,
            space_head: false,
            plane_features: false,
        }
    }

    pub(crate) fn frame(w: u32, h: u32, z: f32) -> Metres {
        Metres {
            width: w,
            height: h,
            data: (0..w * h).map(|i| z + (i % 7) as f32 * 0.01).collect(),
        }
    }

    pub(crate) const META: Meta = Meta {
        camera_height_m: 1.0,
        target_height_m: 0.7,
        camera_angle_rad: -0.5,
    };

    #[test]
    fn shapes_and_save_load_round_trip() {
        let e = Extractor::new(tiny(), 3).expect("new");
        let v = VisualInput::new(&e.config, &frame(192, 128, 1.2), META).expect("input");
        let (f, p) = e.features(&[&v, &v]).expect("features");
        assert_eq!(f.len(), 12);
        assert_eq!(p.len(), 8);
        assert!((p[..4].iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("e.safetensors");
        e.save(&path).expect("save");
        let back = Extractor::load(&path).expect("load");
        assert_eq!(back.features(&[&v]).expect("f").0, f[..6].to_vec());
    }

    #[test]
    fn bad_inputs_are_named() {
        let c = tiny();
        let err = VisualInput::new(&c, &frame(640, 480, 1.0), META).unwrap_err();
        assert!(err.to_string().contains("640x480"), "{err}");
        let nan = Metres {
            width: 192,
            height: 128,
            data: vec![f32::NAN; 192 * 128],
        };
        let err = VisualInput::new(&c, &nan, META).unwrap_err();
        assert!(err.to_string().contains("no valid pixel"), "{err}");
        let bad = Meta {
            camera_height_m: f64::NAN,
            ..META
        };
        let err = VisualInput::new(&c, &frame(192, 128, 1.0), bad).unwrap_err();
        assert!(err.to_string().contains("camera height"), "{err}");
    }

    #[test]
    fn plane_features_join_the_metadata_and_a_mismatch_is_named() {
        let with = ExtractorConfig {
            plane_features: true,
            ..tiny()
        };
        let e = Extractor::new(with, 3).expect("new");
        let v = VisualInput::new(&with, &frame(192, 128, 1.2), META).expect("input");
        assert_eq!(v.meta.len(), 3 + crate::measure::PLANE_FEATURES);
        assert_eq!(v.meta[..3], META.to_array());
        e.features(&[&v]).expect("features");
        // An input made for the paper's E lacks the plane features.
        let old = VisualInput::new(&tiny(), &frame(192, 128, 1.2), META).expect("input");
        let err = e.features(&[&old]).unwrap_err();
        assert!(err.to_string().contains("metadata values"), "{err}");
    }

    #[test]
    fn corrupt_files_are_reported() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("e.safetensors");
        Extractor::new(tiny(), 1)
            .expect("new")
            .save(&path)
            .expect("save");
        let bytes = std::fs::read(&path).expect("read");
        std::fs::write(&path, &bytes[..bytes.len() / 2]).expect("write");
        let err = Extractor::load(&path).unwrap_err().to_string();
        assert!(err.contains("e.safetensors"), "{err}");
        let err = Extractor::load(&dir.path().join("missing")).unwrap_err();
        assert!(matches!(err, ModelError::Io { .. }));
    }

    #[test]
    fn height_plane_reads_the_target_surface_as_zero() {
        // A camera 1.1 m up, tilted 0.6 rad down, over an endless plane at 0.72 m:
        // every block reads 0; the same plane 10 cm higher reads 0.1 / 0.3.
        let k = crate::geometry::Intrinsics::XTION;
        let (h, tilt) = (1.1f64, -0.6f64);
        // The frame is rendered through the camera model the rest of the project
        // uses (CameraPose::pixel_ray), not through the formula under test.
        let pose = crate::geometry::CameraPose::from_pan_tilt(
            crate::geometry::Vec3::new(0.0, 0.0, h),
            0.0,
            tilt,
        );
        let plane = |height: f64| {
            let mut data = vec![f32::NAN; (k.width * k.height) as usize];
            for v in 0..k.height {
                for u in 0..k.width {
                    let d = pose.pixel_ray(&k, f64::from(u), f64::from(v));
                    if d.z < -1e-3 {
                        data[(v * k.width + u) as usize] = ((height - h) / d.z) as f32;
                    }
                }
            }
            Metres {
                width: k.width,
                height: k.height,
                data,
            }
        };
        let config = ExtractorConfig::with_height_plane();
        let meta = Meta {
            camera_height_m: h,
            target_height_m: 0.72,
            camera_angle_rad: tilt,
        };
        let on = height_plane(&config, &plane(0.72), meta);
        assert!(on.iter().all(|x| x.abs() < 1e-3), "{:?}", &on[..4]);
        let above = height_plane(&config, &plane(0.82), meta);
        let lit: Vec<f32> = above.into_iter().filter(|x| *x != 0.0).collect();
        assert!(!lit.is_empty());
        assert!(lit.iter().all(|x| (x - 0.1 / 0.3).abs() < 1e-3));
        let input = VisualInput::new(&config, &plane(0.72), meta).unwrap();
        let (ih, iw) = config.input_size();
        assert_eq!(input.planes.len(), 3 * ih * iw);
    }
}
