//! D and G on candle: their seeded initialisation (every trainer starts from it), the
//! forward the reference training loop differentiates, and the oracle the plain
//! networks of [`crate::model::kernel`] are tested against. What answers on the robot is
//! [`FastD`], which reads the same file without candle.

use std::path::Path;

use candle_core::{D, DType, Device, Tensor};

use super::layers::{BatchNorm1d, Linear, dense, randn};
use super::params::ParamSet;
use crate::domain::class::CLASSES;
use crate::error::ModelError;
use crate::model::discriminator::FastD;
use crate::model::discriminator::{DISCRIMINATOR_KIND, DiscriminatorConfig};
use crate::model::kernel::Param;
use crate::model::weights::WeightsFile;
use crate::rng::Rng;
use crate::train::plain::FastG;

/// D: ReLU trunk, a source head (absent for the baseline) and a class head. Real
/// features are multiplied by `input_scale` (fitted on the training split so they
/// lie in [-1, 1] like G's tanh output) before entering.
#[derive(Debug, Clone)]
pub struct Discriminator {
    pub config: DiscriminatorConfig,
    pub params: ParamSet,
    trunk: Vec<Linear>,
    source: Option<Linear>,
    class: Linear,
    input_scale: candle_core::Var,
}

impl Discriminator {
    pub fn new(config: DiscriminatorConfig, seed: u64) -> Result<Self, ModelError> {
        let mut rng = Rng::for_stream(seed, &[0xD]);
        let mut p = ParamSet::new();
        let mut trunk = Vec::new();
        let mut width = config.input_dim;
        for (i, &h) in config.hidden.iter().enumerate() {
            trunk.push(Linear::new(
                &mut p,
                &format!("trunk{i}"),
                width,
                h,
                &mut rng,
            )?);
            width = h;
        }
        let source = if config.method.adversarial() {
            Some(Linear::new(&mut p, "source", width, 1, &mut rng)?)
        } else {
            None
        };
        let class = Linear::new(&mut p, "class", width, CLASSES, &mut rng)?;
        let input_scale = p.buffer("input_scale", &[config.input_dim], 1.0)?;
        Ok(Self {
            config,
            params: p,
            trunk,
            source,
            class,
            input_scale,
        })
    }

    /// Source logit (n, 1) where D has that head, and class logits (n, 4).
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<(Option<Tensor>, Tensor)> {
        let mut h = x.clone();
        for l in &self.trunk {
            h = l.forward(&h)?.relu()?;
        }
        let s = match &self.source {
            Some(l) => Some(l.forward(&h)?),
            None => None,
        };
        Ok((s, self.class.forward(&h)?))
    }

    /// Real features, as they come from E and PV-DM, brought to D's scale.
    pub fn scale(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        x.broadcast_mul(self.input_scale.as_tensor())
    }

    pub fn set_input_scale(&self, scale: &[f32]) -> Result<(), ModelError> {
        self.input_scale
            .set(&Tensor::new(scale, &Device::Cpu)?)
            .map_err(ModelError::from)
    }

    /// Class probabilities of unscaled real features (n, input_dim).
    pub fn probabilities(&self, x: &Tensor) -> Result<Vec<f32>, ModelError> {
        let (_, logits) = self.forward(&self.scale(x)?)?;
        Ok(candle_nn::ops::softmax(&logits, D::Minus1)?
            .flatten_all()?
            .to_vec1()?)
    }

    /// Class logits of unscaled real features (n, input_dim), one row per sample.
    pub fn class_logits(&self, x: &Tensor) -> Result<Vec<[f32; CLASSES]>, ModelError> {
        let (_, logits) = self.forward(&self.scale(x)?)?;
        let flat: Vec<f32> = logits.flatten_all()?.to_vec1()?;
        Ok(flat
            .chunks_exact(CLASSES)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect())
    }

    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let config = serde_json::to_value(&self.config).expect("config serialises");
        self.params.save(path, DISCRIMINATOR_KIND, config)
    }

    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let file = WeightsFile::read(path, DISCRIMINATOR_KIND)?;
        let config = DiscriminatorConfig::of_file(&file)?;
        let d = Self::new(config, 0)?;
        d.params.load_from(&file)?;
        Ok(d)
    }
}

/// G: four hidden layers of 100 with BN and ReLU, tanh output.
#[derive(Debug, Clone)]
pub struct Generator {
    pub z_dim: usize,
    pub conditional: bool,
    pub params: ParamSet,
    hidden: Vec<(Linear, BatchNorm1d)>,
    out: Linear,
}

impl Generator {
    pub const HIDDEN: [usize; 4] = [100, 100, 100, 100];
    pub const Z_DIM: usize = 100;

    pub fn new(out_dim: usize, conditional: bool, seed: u64) -> Result<Self, ModelError> {
        let mut rng = Rng::for_stream(seed, &[0x6]);
        let mut p = ParamSet::new();
        let mut width = Self::Z_DIM + if conditional { CLASSES } else { 0 };
        let mut hidden = Vec::new();
        for (i, &h) in Self::HIDDEN.iter().enumerate() {
            let l = Linear::new(&mut p, &format!("g{i}"), width, h, &mut rng)?;
            let bn = BatchNorm1d::new(&mut p, &format!("g{i}.bn"), h)?;
            hidden.push((l, bn));
            width = h;
        }
        let out = Linear::new(&mut p, "gout", width, out_dim, &mut rng)?;
        Ok(Self {
            z_dim: Self::Z_DIM,
            conditional,
            params: p,
            hidden,
            out,
        })
    }

    /// x_fake for noise z ~ N(0, 1) and, for CGAN, one-hot classes.
    pub fn sample(
        &self,
        n: usize,
        classes: Option<&[u32]>,
        rng: &mut Rng,
    ) -> candle_core::Result<Tensor> {
        let mut z = randn(rng, &[n, self.z_dim], 1.0, DType::F32, &Device::Cpu)?;
        if self.conditional {
            let mut onehot = vec![0.0f32; n * CLASSES];
            for i in 0..n {
                let c = classes.map_or_else(|| rng.below(CLASSES), |c| c[i] as usize);
                onehot[i * CLASSES + c] = 1.0;
            }
            z = Tensor::cat(
                &[z, Tensor::from_vec(onehot, (n, CLASSES), &Device::Cpu)?],
                1,
            )?;
        }
        let mut h = z;
        for (l, bn) in &self.hidden {
            h = bn.forward(&l.forward(&h)?, true)?.relu()?;
        }
        self.out.forward(&h)?.tanh()
    }
}

impl FastD {
    /// The plain D with `d`'s weights.
    pub fn from_candle(d: &Discriminator) -> Result<Self, ModelError> {
        FastD::from_values(&d.config, d.params.values()?)
    }

    /// Copies the weights into `d` (which has the same shapes).
    pub fn write_to(&self, d: &Discriminator) -> Result<(), ModelError> {
        let put = |name: &str, p: &Param| -> Result<(), ModelError> {
            let v = d
                .params
                .get(name)
                .ok_or_else(|| ModelError::BadInput(format!("D has no tensor {name}")))?;
            let t = Tensor::from_slice(&p.value, v.shape(), v.device())?;
            v.set(&t)?;
            Ok(())
        };
        for (i, l) in self.trunk.iter().enumerate() {
            put(&format!("trunk{i}.weight"), &l.w)?;
            put(&format!("trunk{i}.bias"), &l.b)?;
        }
        if let Some(l) = &self.source {
            put("source.weight", &l.w)?;
            put("source.bias", &l.b)?;
        }
        put("class.weight", &self.class.w)?;
        put("class.bias", &self.class.b)
    }
}

impl FastG {
    /// The plain G with `g`'s weights (G is never saved: only D answers).
    pub fn from_candle(g: &Generator) -> Result<Self, ModelError> {
        let get = |name: &str| {
            g.params
                .get(name)
                .map(|v| v.as_tensor().clone())
                .ok_or_else(|| ModelError::BadInput(format!("G has no tensor {name}")))
        };
        let mut hidden = Vec::new();
        for i in 0..Generator::HIDDEN.len() {
            let l = dense(&get(&format!("g{i}.weight"))?, &get(&format!("g{i}.bias"))?)?;
            let gamma = Param::new(get(&format!("g{i}.bn.weight"))?.to_vec1()?);
            let beta = Param::new(get(&format!("g{i}.bn.bias"))?.to_vec1()?);
            hidden.push((l, gamma, beta));
        }
        let out = dense(&get("gout.weight")?, &get("gout.bias")?)?;
        Ok(Self::from_layers(g.z_dim, g.conditional, hidden, out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::discriminator::{Inputs, Method, structure_hidden};

    fn config(method: Method, structure: usize) -> DiscriminatorConfig {
        DiscriminatorConfig {
            inputs: Inputs::ICV,
            input_dim: 12,
            structure,
            hidden: structure_hidden(structure).unwrap().to_vec(),
            method,
        }
    }

    #[test]
    fn the_configs_tensor_list_is_the_networks() {
        for method in [Method::Baseline, Method::Cgan, Method::Wgan] {
            for structure in 1..=5 {
                let c = config(method, structure);
                let d = Discriminator::new(c.clone(), 3).unwrap();
                assert_eq!(d.params.shapes(), c.tensors(), "{method:?} ({structure})");
            }
        }
    }

    /// The D the node loads from a file answers with the very numbers of the D
    /// training hands over (`from_candle`), and the candle forward agrees with both.
    #[test]
    fn the_loaded_plain_d_is_the_trained_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.safetensors");
        let c = config(Method::Cgan, 2);
        let d = Discriminator::new(c.clone(), 5).unwrap();
        let scale: Vec<f32> = (0..12).map(|i| 0.5 + 0.1 * i as f32).collect();
        d.set_input_scale(&scale).unwrap();
        d.save(&path).unwrap();
        let (read, mut loaded) = FastD::load(&path).unwrap();
        assert_eq!(read, c);
        let mut handed = FastD::from_candle(&d).unwrap();
        let mut rng = Rng::new(2);
        let x: Vec<f32> = (0..5 * 12).map(|_| rng.normal() as f32).collect();
        let a = loaded.class_logits(&x, 5);
        assert_eq!(a, handed.class_logits(&x, 5));
        let t = Tensor::from_vec(x, (5, 12), &Device::Cpu).unwrap();
        for (p, q) in a.iter().zip(d.class_logits(&t).unwrap()) {
            for (u, v) in p.iter().zip(q) {
                assert!((u - v).abs() < 1e-4, "{u} vs {v}");
            }
        }
        // A file of another kind, or with empty layers, is refused by name.
        Generator::new(4, true, 1).unwrap();
        let e = dir.path().join("e.safetensors");
        super::super::extractor::Extractor::new(crate::model::extractor::tests::tiny(), 1)
            .unwrap()
            .save(&e)
            .unwrap();
        let err = FastD::load(&e).unwrap_err().to_string();
        assert!(err.contains("mmcgan-extractor"), "{err}");
        let empty = DiscriminatorConfig {
            hidden: vec![0],
            ..c
        };
        crate::model::weights::write(
            &path,
            DISCRIMINATOR_KIND,
            serde_json::to_value(&empty).unwrap(),
            &[],
        )
        .unwrap();
        let err = FastD::load(&path).unwrap_err().to_string();
        assert!(err.contains("empty layers"), "{err}");
    }
}
