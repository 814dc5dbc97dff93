//! The extractor E: the paper's seven-layer CNN from a depth image and its metadata
//! (camera height, target-area height, camera angle) to the 200-d visual feature x_v,
//! trained alone with cross-entropy (J_v = J_C) and then frozen.
//!
//! The paper fixes seven layers, 2x2 filters for convolution and pooling, three
//! convolutions first, the metadata joined at the fifth layer, dropout on the first,
//! batch normalisation on the fifth, ReLU and x_v at the sixth. It leaves channel
//! counts and widths open; ours are chosen so that 100 epochs train in minutes on two
//! CPU cores (see [`ExtractorConfig::paper`]).

use std::collections::HashMap;
use std::path::Path;

use gemm::Parallelism;
use serde::{Deserialize, Serialize};

use super::kernel::{blocks, matmul};
use super::weights::{Shape, WeightsFile};
use crate::depth::{Metres, Preprocess};
use crate::error::ModelError;
use crate::geometry::Meta;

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
    pub(crate) fn trunk_size(&self) -> (usize, usize) {
        let (h, w) = self.input_size();
        (h / 16, w / 16)
    }

    /// A config E can be built from: a dropout rate and an input large enough for
    /// the trunk (a file's header is read into one of these before anything else).
    pub fn check(&self) -> Result<(), ModelError> {
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(ModelError::BadInput(format!(
                "extractor dropout {} is not a rate in [0, 1)",
                self.dropout
            )));
        }
        let (ih, iw) = self.input_size();
        if ih < 16 || iw < 16 {
            return Err(ModelError::BadInput(format!(
                "extractor input {iw}x{ih} is too small for three stride-2 convolutions and a pool (16x16 at least)"
            )));
        }
        Ok(())
    }

    /// Every tensor of E's file, name and shape, in the order E's parameters are
    /// created (the trainable ones, then the batch-norm running statistics); convolution
    /// weights are (4 c_in, c_out) over a block's (dy, dx, c) values, dense ones (in,
    /// out).
    pub fn tensors(&self) -> Vec<Shape> {
        let [c1, c2, c3] = self.channels;
        let (th, tw) = self.trunk_size();
        let layer = |name: &str, inputs: usize, outputs: usize| {
            [
                (format!("{name}.weight"), vec![inputs, outputs]),
                (format!("{name}.bias"), vec![outputs]),
            ]
        };
        let mut v = Vec::new();
        v.extend(layer("conv1", 4 * self.planes(), c1));
        v.extend(layer("conv2", 4 * c1, c2));
        v.extend(layer("conv3", 4 * c2, c3));
        v.extend(layer("fc4", th * tw * c3, self.fc4));
        v.extend(layer("fc5", self.fc4 + self.meta_len(), self.fc5));
        v.push(("bn5.weight".into(), vec![self.fc5]));
        v.push(("bn5.bias".into(), vec![self.fc5]));
        v.extend(layer("fc6", self.fc5, self.feature_dim));
        v.extend(layer("out", self.feature_dim, self.classes));
        if self.kind_head {
            v.extend(layer("kind", self.feature_dim, KINDS));
        }
        if self.space_head {
            v.extend(layer("space", self.feature_dim, 2));
        }
        v.push(("bn5.running_mean".into(), vec![self.fc5]));
        v.push(("bn5.running_var".into(), vec![self.fc5]));
        v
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
    pub fn check_size(&self, planes: usize, meta: usize) -> Result<(), ModelError> {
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

/// Furniture kinds the kind head names.
pub const KINDS: usize = crate::domain::furniture::FurnitureKind::ALL.len();

pub const EXTRACTOR_KIND: &str = "mmcgan-extractor";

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

/// One dense layer of the frozen E, applied to one row.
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
        // Checked before the tensors are read: a config of no sense lists no shapes.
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

#[cfg(all(test, feature = "train"))]
mod frozen_tests {
    use super::*;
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
