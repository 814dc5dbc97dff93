//! E on candle: its seeded initialisation, its forward and backward through candle's
//! autograd (the reference loop the shipped E was trained with), batched features
//! of a data set, and the oracle [`crate::model::extractor::FrozenExtractor`] and
//! [`crate::train::cnn::FastE`] are tested against. What answers on the robot is
//! the frozen extractor, which reads the same file without candle.

use std::path::Path;

use candle_core::{D, Device, Tensor};

use super::layers::{BatchNorm1d, Conv2x2, Linear, dropout, max_pool2x2_nhwc};
use super::params::ParamSet;
use crate::error::ModelError;
use crate::model::extractor::FrozenExtractor;
use crate::model::extractor::{EXTRACTOR_KIND, ExtractorConfig, KINDS, VisualInput};
use crate::model::weights::WeightsFile;
use crate::rng::Rng;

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
    /// E's auxiliary heads, trained beside the class head (inference does not read
    /// them).
    pub(crate) kind: Option<Linear>,
    pub(crate) space: Option<Linear>,
}

impl Extractor {
    pub fn new(config: ExtractorConfig, seed: u64) -> Result<Self, ModelError> {
        config.check()?;
        let mut rng = Rng::for_stream(seed, &[0xE]);
        let mut p = ParamSet::new();
        let [c1, c2, c3] = config.channels;
        let conv = [
            Conv2x2::new(&mut p, "conv1", config.planes(), c1, &mut rng)?,
            Conv2x2::new(&mut p, "conv2", c1, c2, &mut rng)?,
            Conv2x2::new(&mut p, "conv3", c2, c3, &mut rng)?,
        ];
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

    /// The same weights as the extractor that answers.
    pub fn frozen(&self) -> Result<FrozenExtractor, ModelError> {
        FrozenExtractor::from_values(self.config, self.params.values()?)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::extractor::tests::{META, frame, tiny};

    #[test]
    fn the_configs_tensor_list_is_the_networks() {
        for config in [
            tiny(),
            ExtractorConfig {
                kind_head: true,
                space_head: true,
                plane_features: true,
                ..ExtractorConfig::with_height_plane()
            },
        ] {
            let e = Extractor::new(config, 1).unwrap();
            assert_eq!(e.params.shapes(), config.tensors());
        }
    }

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
}
