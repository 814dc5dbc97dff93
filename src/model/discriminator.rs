//! The discriminator D (the paper's Sec. V-B): its two outputs (p(real) and the
//! class) and the DNN baseline, its config and tensors, what it reads (x_real's layout,
//! the inputs), the training hyper-parameters a model records, and its one forward on
//! the plain kernel ([`FastD`]: training's and the node's). G, the training and the
//! candle reference are in `crate::train`.

use std::path::Path;

use gemm::Parallelism;
use serde::{Deserialize, Serialize};

use super::kernel::{Dense, parallelism, relu_in_place};
use super::weights::{Shape, WeightsFile};
use crate::domain::class::CLASSES;
use crate::error::ModelError;

pub use crate::domain::class::Confusion;

/// How D is trained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// D's trunk and class head alone, cross-entropy only (the paper's DNN).
    Baseline,
    Gan,
    /// Only G is conditioned, on the classes of the real batch it is paired with.
    Cgan,
    /// Wasserstein GAN as Arjovsky et al. (2017) train it: a critic clipped to a box,
    /// several critic steps per G step, RMSProp ([`GanTraining::wgan`]).
    Wgan,
    /// WGAN with a gradient penalty in place of the clipping (Gulrajani et al. 2017,
    /// [`GanTraining::wgan_gp`]).
    #[serde(rename = "wgan-gp")]
    WganGp,
}

impl Method {
    pub const ALL: [Method; 5] = [
        Method::Baseline,
        Method::Gan,
        Method::Cgan,
        Method::Wgan,
        Method::WganGp,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Baseline => "baseline",
            Method::Gan => "gan",
            Method::Cgan => "cgan",
            Method::Wgan => "wgan",
            Method::WganGp => "wgan-gp",
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Method::Baseline => "Baseline",
            Method::Gan => "GAN",
            Method::Cgan => "CGAN",
            Method::Wgan => "WGAN",
            Method::WganGp => "WGAN-GP",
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

    /// Whether D's source head is a Wasserstein critic (equation 9) rather than a
    /// real/fake classifier (equation 3).
    pub fn wasserstein(self) -> bool {
        matches!(self, Method::Wgan | Method::WganGp)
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

impl DiscriminatorConfig {
    /// The config in D's file's header, refused where a layer would be empty (no
    /// inputs, no trunk, or a zero width) before anything is built from it.
    pub fn of_file(file: &WeightsFile) -> Result<Self, ModelError> {
        let config: Self = file.config()?;
        if config.input_dim == 0 || config.hidden.is_empty() || config.hidden.contains(&0) {
            return Err(ModelError::BadModel {
                path: file.path.clone(),
                kind: DISCRIMINATOR_KIND,
                message: format!("config has empty layers: {config:?}"),
            });
        }
        Ok(config)
    }

    /// Every tensor of D's file, name and shape, in the order D's parameters are
    /// created: the trunk's layers, the source head (adversarial methods), the class
    /// head, then the input scale. Weights are (in, out).
    pub fn tensors(&self) -> Vec<Shape> {
        let mut v = Vec::new();
        let mut layer = |name: String, inputs: usize, outputs: usize| {
            v.push((format!("{name}.weight"), vec![inputs, outputs]));
            v.push((format!("{name}.bias"), vec![outputs]));
        };
        let mut width = self.input_dim;
        for (i, &h) in self.hidden.iter().enumerate() {
            layer(format!("trunk{i}"), width, h);
            width = h;
        }
        if self.method.adversarial() {
            layer("source".into(), width, 1);
        }
        layer("class".into(), width, CLASSES);
        v.push(("input_scale".into(), vec![self.input_dim]));
        v
    }
}

pub const DISCRIMINATOR_KIND: &str = "mmcgan-discriminator";

/// An optimiser and its settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Optimizer {
    Adam {
        lr: f64,
        beta1: f64,
        beta2: f64,
    },
    /// RMSProp as PyTorch's `RMSprop` (no momentum, not centred): v = alpha v + (1 -
    /// alpha) g^2, w -= lr g / (sqrt(v) + 1e-8).
    RmsProp {
        lr: f64,
        alpha: f64,
    },
}

impl Optimizer {
    pub fn lr(self) -> f64 {
        match self {
            Optimizer::Adam { lr, .. } | Optimizer::RmsProp { lr, .. } => lr,
        }
    }

    fn valid(self) -> bool {
        match self {
            Optimizer::Adam { lr, beta1, beta2 } => {
                lr > 0.0
                    && lr.is_finite()
                    && (0.0..1.0).contains(&beta1)
                    && (0.0..1.0).contains(&beta2)
            }
            Optimizer::RmsProp { lr, alpha } => {
                lr > 0.0 && lr.is_finite() && (0.0..1.0).contains(&alpha)
            }
        }
    }
}

/// How a Wasserstein method trains its critic (D) and G.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CriticTraining {
    /// D (critic) steps per G step, each on its own real batch.
    pub critic_steps: usize,
    /// D's and G's optimiser (each its own state).
    pub optimizer: Optimizer,
    /// Weight of the gradient penalty, E[(|grad_x f(x_hat)| - 1)^2] on points between
    /// real and fake rows (WGAN-GP), against the whole Wasserstein estimate as
    /// Gulrajani et al. weigh it (equation 9's J_S is half of it, so half of this
    /// joins J_D); 0 for none.
    pub gp_weight: f64,
}

impl CriticTraining {
    /// Arjovsky et al.'s Algorithm 1: 5 critic steps per G step, RMSProp 5e-5 (their
    /// code's PyTorch default decay 0.99), the clipping of [`GanTraining::wgan_clip`].
    pub fn arjovsky() -> Self {
        Self {
            critic_steps: 5,
            optimizer: Optimizer::RmsProp {
                lr: 5e-5,
                alpha: 0.99,
            },
            gp_weight: 0.0,
        }
    }

    /// Gulrajani et al.'s Algorithm 1: 5 critic steps, Adam 1e-4 with beta (0, 0.9),
    /// penalty weight 10, no clipping.
    pub fn gulrajani() -> Self {
        Self {
            critic_steps: 5,
            optimizer: Optimizer::Adam {
                lr: 1e-4,
                beta1: 0.0,
                beta2: 0.9,
            },
            gp_weight: 10.0,
        }
    }

    /// What WGAN trials did before these settings existed (records without them):
    /// one critic step per G step on the paper's Adam.
    pub fn one_step_adam() -> Self {
        Self {
            critic_steps: 1,
            optimizer: Optimizer::Adam {
                lr: 5e-5,
                beta1: 0.5,
                beta2: 0.9,
            },
            gp_weight: 0.0,
        }
    }
}

/// The semi-supervised GAN techniques of Salimans et al. (2016), for GAN and CGAN
/// (equation 3's loss); all off in the paper's procedure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Improved {
    /// D's real/fake logit is the log-sum-exp of its class logits, fake being a
    /// fifth class of logit 0, so p(real | x) = Z / (Z + 1) with Z = sum exp(l_k)
    /// (their section 5): the GAN's game is played by the classifier itself. The
    /// source head is then not used.
    pub k_plus_one: bool,
    /// G minimises the squared distance between the means of D's last trunk layer
    /// on the real and on its own rows (their section 3.1) instead of -J_S.
    pub feature_matching: bool,
    /// Target of the real rows in equation 3: below 1 is one-sided label smoothing
    /// (their section 3.4).
    pub real_label: f64,
}

impl Improved {
    pub const PAPER: Improved = Improved {
        k_plus_one: false,
        feature_matching: false,
        real_label: 1.0,
    };

    pub fn is_paper(&self) -> bool {
        *self == Self::PAPER
    }
}

impl Default for Improved {
    fn default() -> Self {
        Self::PAPER
    }
}

/// Hyper-parameters of G and D training (tab:param).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GanTraining {
    pub epochs: usize,
    pub batch: usize,
    /// Adam's, for the baseline, GAN and CGAN (D and G).
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    /// Weight of J_C in J_D.
    pub lambda: f64,
    /// WGAN: weights of D's trunk and critic head are clipped to +-clip after each
    /// critic step (Arjovsky et al.). The class head is not part of the critic.
    pub wgan_clip: f64,
    /// WGAN: each layer's box is `wgan_clip / sqrt(its inputs)` rather than
    /// `wgan_clip`. Why: the critic of Arjovsky et al. has batch norm, which undoes
    /// what the box does to each layer's scale; D has none, and a box of 0.01 shrinks
    /// every layer's output several times over (at D (4) the class head, which shares
    /// the trunk, reads features 10^4-10^5 times smaller than at the start). A box
    /// proportional to 1 / sqrt(fan-in) keeps the scale (about sqrt(2) keeps ReLU's
    /// gain at 1, as He's initialisation does). Off in their procedure; absent from
    /// files when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub wgan_clip_fan_in: bool,
    /// WGAN's critic steps and optimiser; records made before it existed trained one
    /// critic step per G step on Adam.
    #[serde(default = "CriticTraining::one_step_adam")]
    pub wgan: CriticTraining,
    /// WGAN-GP's.
    #[serde(default = "CriticTraining::gulrajani")]
    pub wgan_gp: CriticTraining,
    /// GAN's and CGAN's semi-supervised techniques; absent from files when off.
    #[serde(default, skip_serializing_if = "Improved::is_paper")]
    pub improved: Improved,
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
    /// cover both with room. The paper gives no WGAN settings: its reference's.
    pub fn paper() -> Self {
        Self {
            epochs: 100,
            batch: 50,
            lr: 5e-5,
            beta1: 0.5,
            beta2: 0.9,
            lambda: 0.2,
            wgan_clip: 0.01,
            wgan_clip_fan_in: false,
            wgan: CriticTraining::arjovsky(),
            wgan_gp: CriticTraining::gulrajani(),
            improved: Improved::PAPER,
            ema_epochs: None,
        }
    }

    /// Why the candle loop (the paper's procedure: one D step per G step on Adam)
    /// cannot train `method` under these settings, if it cannot.
    pub fn candle_refuses(&self, method: Method) -> Option<String> {
        let critic = self.critic(method);
        if method == Method::WganGp {
            return Some("WGAN-GP's gradient penalty".into());
        }
        if critic.is_some_and(|c| c.critic_steps != 1 || c.gp_weight > 0.0)
            || !matches!(self.optimizer(method), Optimizer::Adam { .. })
        {
            return Some(format!("{}'s critic steps and RMSProp", method.title()));
        }
        if method == Method::Wgan && self.wgan_clip_fan_in {
            return Some("the clip per fan-in (--wgan-clip-fan-in)".into());
        }
        if method.adversarial() && !method.wasserstein() && !self.improved.is_paper() {
            return Some(
                "the semi-supervised techniques (--k-plus-one, --feature-matching, --real-label)"
                    .into(),
            );
        }
        None
    }

    /// The critic's settings of a Wasserstein method (none for the others).
    pub fn critic(&self, method: Method) -> Option<CriticTraining> {
        match method {
            Method::Wgan => Some(self.wgan),
            Method::WganGp => Some(self.wgan_gp),
            _ => None,
        }
    }

    /// D's and G's optimiser for `method`.
    pub fn optimizer(&self, method: Method) -> Optimizer {
        match self.critic(method) {
            Some(c) => c.optimizer,
            None => Optimizer::Adam {
                lr: self.lr,
                beta1: self.beta1,
                beta2: self.beta2,
            },
        }
    }

    /// Refuses settings no trial can run: no epochs or batch, a bad rate, no critic
    /// step, a negative or non-finite penalty or clip.
    pub fn check(&self) -> Result<(), String> {
        if self.epochs == 0 || self.batch < 2 {
            return Err(format!(
                "{} epochs of batch {}: at least one epoch of batches of 2",
                self.epochs, self.batch
            ));
        }
        for m in Method::ALL {
            if !self.optimizer(m).valid() {
                return Err(format!(
                    "{}'s optimiser {:?} is not usable",
                    m.name(),
                    self.optimizer(m)
                ));
            }
        }
        for (name, c) in [("WGAN", self.wgan), ("WGAN-GP", self.wgan_gp)] {
            if c.critic_steps == 0 || !(c.gp_weight >= 0.0 && c.gp_weight.is_finite()) {
                return Err(format!(
                    "{name}: {} critic steps, penalty weight {}: at least one step and a finite weight >= 0",
                    c.critic_steps, c.gp_weight
                ));
            }
        }
        if !(self.lambda > 0.0 && self.lambda.is_finite()) {
            return Err(format!(
                "lambda (J_C's weight) must be a positive number, not {}",
                self.lambda
            ));
        }
        let r = self.improved.real_label;
        if !(r > 0.5 && r <= 1.0) {
            return Err(format!(
                "the real rows' target must be in (0.5, 1], not {r}"
            ));
        }
        if !(self.wgan_clip > 0.0 && self.wgan_clip.is_finite()) {
            return Err(format!(
                "WGAN's clip must be a positive number, not {}",
                self.wgan_clip
            ));
        }
        Ok(())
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

/// D: the ReLU trunk, the source head (absent for the baseline) and the class head,
/// with the buffers of one forward and backward.
#[derive(Debug, Clone)]
pub struct FastD {
    pub trunk: Vec<Dense>,
    pub source: Option<Dense>,
    pub class: Dense,
    pub input_scale: Vec<f32>,
    /// acts[0] is the input, acts[i + 1] the output of trunk layer i after ReLU
    /// (what training's backward pass reads).
    pub(crate) acts: Vec<Vec<f32>>,
    s: Vec<f32>,
    c: Vec<f32>,
    /// The backward pass's buffers (`train::plain`).
    #[cfg(feature = "train")]
    pub(crate) grad_h: Vec<f32>,
    #[cfg(feature = "train")]
    pub(crate) grad_tmp: Vec<f32>,
    pub par: Parallelism,
}

impl FastD {
    /// D from its layers, with empty buffers.
    pub(crate) fn from_layers(
        trunk: Vec<Dense>,
        source: Option<Dense>,
        class: Dense,
        input_scale: Vec<f32>,
    ) -> Self {
        Self {
            acts: vec![Vec::new(); trunk.len() + 1],
            trunk,
            source,
            class,
            input_scale,
            s: Vec::new(),
            c: Vec::new(),
            #[cfg(feature = "train")]
            grad_h: Vec::new(),
            #[cfg(feature = "train")]
            grad_tmp: Vec::new(),
            par: parallelism(),
        }
    }

    /// Reads D's file: its header's config (checked), then every tensor that config
    /// lists, each of its shape and finite.
    pub fn load(path: &Path) -> Result<(DiscriminatorConfig, Self), ModelError> {
        let file = WeightsFile::read(path, DISCRIMINATOR_KIND)?;
        let config = DiscriminatorConfig::of_file(&file)?;
        let d = Self::from_values(&config, file.tensors(&config.tensors())?)?;
        Ok((config, d))
    }

    /// From the values of the tensors [`DiscriminatorConfig::tensors`] lists, in its
    /// order.
    pub fn from_values(
        config: &DiscriminatorConfig,
        values: Vec<Vec<f32>>,
    ) -> Result<Self, ModelError> {
        let shapes = config.tensors();
        if values.len() != shapes.len() {
            return Err(ModelError::BadInput(format!(
                "{} tensors for a D of {}",
                values.len(),
                shapes.len()
            )));
        }
        // `values` has one entry per tensor of `shapes` (checked above), which lists a
        // weight and a bias per layer, then the input scale: every `next` below has one.
        let mut it = shapes.into_iter().zip(values);
        let mut layer = || -> Result<Dense, ModelError> {
            let ((_, shape), w) = it.next().expect("a weight per layer");
            let (_, b) = it.next().expect("a bias per layer");
            Dense::new(shape[0], shape[1], w, b)
        };
        let trunk = (0..config.hidden.len())
            .map(|_| layer())
            .collect::<Result<Vec<_>, _>>()?;
        let source = config.method.adversarial().then(&mut layer).transpose()?;
        let class = layer()?;
        let (_, input_scale) = it.next().expect("the input scale");
        if input_scale.len() != config.input_dim {
            return Err(ModelError::BadInput(format!(
                "an input scale of {} for {} inputs",
                input_scale.len(),
                config.input_dim
            )));
        }
        Ok(Self::from_layers(trunk, source, class, input_scale))
    }

    pub fn input_dim(&self) -> usize {
        self.trunk[0].inputs
    }

    /// Forward over `x` (already at D's scale): the source logits (empty without that
    /// head) and the class logits, kept for `backward`.
    ///
    /// # Shapes
    /// x (n, input_dim) -> source (n) or (0), class (n, 4); every trunk layer's
    /// output (n, its width) is kept in `acts`.
    pub fn forward(&mut self, x: &[f32], n: usize) -> (&[f32], &[f32]) {
        let par = self.par;
        let dim = self.input_dim();
        self.acts[0].clear();
        self.acts[0].extend_from_slice(&x[..n * dim]);
        for i in 0..self.trunk.len() {
            let (head, tail) = self.acts.split_at_mut(i + 1);
            self.trunk[i].forward(&head[i], n, &mut tail[0], par);
            relu_in_place(&mut tail[0]);
        }
        // `acts` holds the input and one buffer per trunk layer.
        let h = self.acts.last().expect("a trunk");
        match &self.source {
            Some(l) => l.forward(h, n, &mut self.s, par),
            None => self.s.clear(),
        }
        self.class.forward(h, n, &mut self.c, par);
        (&self.s, &self.c)
    }

    /// Class logits of unscaled rows, scaled here and passed in batches of 256: what
    /// answers an instruction.
    ///
    /// # Shapes
    /// x (m, input_dim) -> m rows of 4 logits.
    pub fn class_logits(&mut self, x: &[f32], m: usize) -> Vec<[f32; CLASSES]> {
        let dim = self.input_dim();
        let mut out = Vec::with_capacity(m);
        let mut scaled = Vec::new();
        for start in (0..m).step_by(256) {
            let n = (m - start).min(256);
            scaled.clear();
            for row in x[start * dim..(start + n) * dim].chunks_exact(dim) {
                scaled.extend(row.iter().zip(&self.input_scale).map(|(a, s)| a * s));
            }
            let (_, c) = self.forward(&scaled, n);
            out.extend(c.chunks_exact(CLASSES).map(|r| [r[0], r[1], r[2], r[3]]));
        }
        out
    }
}
