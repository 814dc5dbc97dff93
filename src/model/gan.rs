//! The generator G, the discriminator D with its two outputs (p(real) and the class),
//! the DNN baseline, what they read (x_real's layout, the inputs) and the training
//! hyper-parameters a model records; their training is in `crate::train::gan`.

use std::path::Path;

use candle_core::{D, DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use super::layers::{BatchNorm1d, Linear, randn};
use super::params::{ParamSet, WeightsFile};
use crate::error::ModelError;
use crate::rng::Rng;

use crate::domain::class::CLASSES;

/// Counts [true class][predicted class].
pub type Confusion = [[usize; CLASSES]; CLASSES];

/// How D is trained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// D's trunk and class head alone, cross-entropy only (the paper's DNN).
    Baseline,
    Gan,
    /// Only G is conditioned, on the classes of the real batch it is paired with.
    Cgan,
    Wgan,
}

impl Method {
    pub const ALL: [Method; 4] = [Method::Baseline, Method::Gan, Method::Cgan, Method::Wgan];

    pub fn name(self) -> &'static str {
        match self {
            Method::Baseline => "baseline",
            Method::Gan => "gan",
            Method::Cgan => "cgan",
            Method::Wgan => "wgan",
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Method::Baseline => "Baseline",
            Method::Gan => "GAN",
            Method::Cgan => "CGAN",
            Method::Wgan => "WGAN",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s.to_ascii_lowercase())
    }

    pub fn adversarial(self) -> bool {
        self != Method::Baseline
    }
}

/// Which parts of x_real = [x_inst, x_c, x_v] D sees (the columns of tab:results).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Inputs {
    #[serde(rename = "I")]
    I,
    #[serde(rename = "I+C")]
    IC,
    #[serde(rename = "V")]
    V,
    #[serde(rename = "I+C+V")]
    ICV,
}

impl Inputs {
    pub const ALL: [Inputs; 4] = [Inputs::I, Inputs::IC, Inputs::V, Inputs::ICV];

    pub fn name(self) -> &'static str {
        match self {
            Inputs::I => "I",
            Inputs::IC => "I+C",
            Inputs::V => "V",
            Inputs::ICV => "I+C+V",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|i| i.name().eq_ignore_ascii_case(s))
    }

    /// The columns of x_real, given its layout; every choice is one run.
    pub fn range(self, layout: Layout) -> std::ops::Range<usize> {
        let Layout {
            instruction: i,
            context: c,
            visual: v,
            rule: r,
        } = layout;
        match self {
            Inputs::I => 0..i,
            Inputs::IC => 0..i + c,
            Inputs::V => i + c..i + c + v,
            Inputs::ICV => 0..i + c + v + r,
        }
    }

    pub fn dim(self, layout: Layout) -> usize {
        self.range(layout).len()
    }
}

/// Hidden widths of D's structures (1) to (5) (tab:param and tab:config).
pub fn structure_hidden(structure: usize) -> Option<&'static [usize]> {
    Some(match structure {
        1 => &[100, 200],
        2 => &[100, 200, 400],
        3 => &[100, 200, 400, 1000],
        4 => &[100, 200, 400, 1000, 1000],
        5 => &[100, 200, 600, 400, 1000, 600, 1000],
        _ => return None,
    })
}

/// Shapes of D.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscriminatorConfig {
    pub inputs: Inputs,
    pub input_dim: usize,
    pub structure: usize,
    pub hidden: Vec<usize>,
    pub method: Method,
}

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

pub const DISCRIMINATOR_KIND: &str = "mmcgan-discriminator";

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
        let config: DiscriminatorConfig = file.config()?;
        if config.input_dim == 0 || config.hidden.is_empty() || config.hidden.contains(&0) {
            return Err(ModelError::BadModel {
                path: path.to_path_buf(),
                kind: DISCRIMINATOR_KIND,
                message: format!("config has empty layers: {config:?}"),
            });
        }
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

/// Hyper-parameters of G and D training (tab:param).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GanTraining {
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    /// Weight of J_C in J_D.
    pub lambda: f64,
    /// WGAN: weights of D's trunk and critic head are clipped to +-clip after each
    /// step (Arjovsky et al.; a gradient penalty needs second derivatives candle does
    /// not have).
    pub wgan_clip: f64,
    /// D judged and kept, at the end of each epoch, as the exponential moving
    /// average of its weights (an exponential form of Polyak averaging; Yazici et al.
    /// 2019 find averaging G's weights steadies GAN training) rather than as its
    /// weights then. The newest step's weight in the average is the larger of 1 /
    /// (this many epochs' steps) and a warm-up's 9 / (10 + steps so far), so the
    /// horizon holds from about 9 times this many epochs on; the epoch's training
    /// accuracy is still that of the steps' own weights. `None` is the paper's
    /// procedure. Absent from files written before it existed, and left out of files
    /// when off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ema_epochs: Option<f64>,
}

impl GanTraining {
    /// tab:param: Adam 5e-5, beta 0.5 / 0.9, lambda 0.2, batch 50. The paper gives no
    /// epoch count for G and D. On the paper preset (seed 1) a 150-epoch run of each
    /// showed the baseline's training accuracy at 100 % by epoch 10 and its validation
    /// accuracy flat from epoch 30, CGAN's training accuracy at 100 % by epoch 50 and
    /// its validation accuracy flat (within +-3 points) from epoch 60: 100 epochs
    /// cover both with room.
    pub fn paper() -> Self {
        Self {
            epochs: 100,
            batch: 50,
            lr: 5e-5,
            beta1: 0.5,
            beta2: 0.9,
            lambda: 0.2,
            wgan_clip: 0.01,
            ema_epochs: None,
        }
    }
}

/// Widths of x_real's three blocks [x_inst, x_c, x_v]: 200 each in the paper; the
/// sentence blocks grow by what the language heads add (`model::heads`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    pub instruction: usize,
    pub context: usize,
    pub visual: usize,
    /// The labelling rule's factors (`model::rule_features`), after x_v; only I+C+V
    /// reads them (they mix language and vision). 0 for the paper's x_real.
    pub rule: usize,
}

impl Layout {
    /// Three blocks of `block` each (the paper's).
    pub fn equal(block: usize) -> Self {
        Self {
            instruction: block,
            context: block,
            visual: block,
            rule: 0,
        }
    }

    /// Columns of a whole row.
    pub fn width(self) -> usize {
        self.instruction + self.context + self.visual + self.rule
    }
}
