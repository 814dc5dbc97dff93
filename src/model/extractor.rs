//! The extractor E: the paper's seven-layer CNN from a depth image and its metadata
//! (camera height, target-area height, camera angle) to the 200-d visual feature x_v,
//! trained alone with cross-entropy (J_v = J_C) and then frozen.
//!
//! The paper fixes seven layers, 2x2 filters for convolution and pooling, three
//! convolutions first, the metadata joined at the fifth layer, dropout on the first,
//! batch normalisation on the fifth, ReLU and x_v at the sixth. It leaves channel
//! counts and widths open; ours are chosen so that 100 epochs train in minutes on two
//! CPU cores (see [`ExtractorConfig::paper`]).

use serde::{Deserialize, Serialize};

use super::weights::Shape;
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
