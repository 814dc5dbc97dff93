//! Language heads: what the sentence vectors say, made explicit for D.
//!
//! The probes (`eval::probe`) read the named furniture, I_Y / I_N, the object, the
//! context type and the context's furniture from x_inst and x_c at 96-100 % on test,
//! yet D on the raw 200-d vectors lets the sentence change little: a gradient-boosted
//! learner on the shipped x_real is 57.5 % on validation, and 68.5 % when the same
//! facts, read by linear heads fitted on the training split, stand beside x_v
//! (`benches/reference/x_real_learners.py`). D must otherwise learn "named kind ==
//! kind in view" from a few thousand samples through two dense codes. The heads are
//! multinomial logistic regressions on the PV-DM vector (fitted on the training split
//! only, frozen with PV-DM); their class probabilities, and the object's expected size
//! under the object head, are appended to the sentence's block.

use serde::{Deserialize, Serialize};

use super::weights::{self, WeightsFile};
use crate::domain::facts::Target;
use crate::domain::objects::CARRIED;
use crate::error::ModelError;

pub const HEADS_KIND: &str = "language-heads";

/// Heads on x_inst, in the order their probabilities are appended.
pub const INSTRUCTION_TARGETS: [Target; 3] = [
    Target::InstructionFurniture,
    Target::InstructionType,
    Target::Object,
];
/// Heads on x_c.
pub const CONTEXT_TARGETS: [Target; 2] = [Target::ContextType, Target::ContextFurniture];

/// What the heads file's header records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeadsConfig {
    /// The sentence vectors' dimension.
    pub dim: usize,
    /// Classes of the object head (the catalogue's carried objects).
    pub objects: usize,
    /// Whether D's sentence blocks keep PV-DM's vector before the heads' values; when
    /// not, x_inst and x_c are the heads' values alone and a paraphrase the heads read
    /// alike gives the same answer.
    #[serde(default = "keep_vectors_default")]
    pub keep_vectors: bool,
}

fn keep_vectors_default() -> bool {
    true
}

/// One head: standardisation and a softmax layer, in f32 for inference.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Head {
    pub(crate) classes: usize,
    pub(crate) mean: Vec<f32>,
    pub(crate) scale: Vec<f32>,
    /// classes x (dim + 1), the last column the bias.
    pub(crate) weights: Vec<f32>,
}

impl Head {
    pub(crate) fn probabilities(&self, x: &[f32], out: &mut Vec<f32>) {
        let z: Vec<f32> = x
            .iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((v, m), s)| (v - m) * s)
            .collect();
        let cols = z.len() + 1;
        let logits: Vec<f32> = (0..self.classes)
            .map(|c| {
                let w = &self.weights[c * cols..(c + 1) * cols];
                w[..z.len()].iter().zip(&z).map(|(a, b)| a * b).sum::<f32>() + w[z.len()]
            })
            .collect();
        let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let exp: Vec<f32> = logits.iter().map(|l| (l - max).exp()).collect();
        let sum: f32 = exp.iter().sum();
        out.extend(exp.iter().map(|e| e / sum));
    }
}

/// One head's reading of a sentence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeadReading {
    pub head: String,
    pub value: String,
    pub probability: f32,
}

/// The fitted heads of both sentences.
#[derive(Debug, Clone, PartialEq)]
pub struct LanguageHeads {
    pub config: HeadsConfig,
    pub(crate) instruction: Vec<Head>,
    pub(crate) context: Vec<Head>,
    /// Size (m, three sides) of each object class, from the catalogue.
    pub(crate) object_sizes: Vec<[f32; 3]>,
}

impl LanguageHeads {
    fn classes(&self, t: Target) -> usize {
        if t == Target::Object {
            self.config.objects
        } else {
            t.classes()
        }
    }

    /// Size (m, three sides) of each class of the object head.
    pub fn object_sizes(&self) -> &[[f32; 3]] {
        &self.object_sizes
    }

    /// Width of D's instruction block: PV-DM's vector when kept, then the heads' values.
    pub fn instruction_width(&self) -> usize {
        self.kept() + self.instruction_len()
    }

    /// Width of D's context block.
    pub fn context_width(&self) -> usize {
        self.kept() + self.context_len()
    }

    fn kept(&self) -> usize {
        if self.config.keep_vectors {
            self.config.dim
        } else {
            0
        }
    }

    /// D's instruction block for the sentence vector `x` (and the heads' values alone).
    pub fn instruction_block(&self, x: &[f32]) -> Result<(Vec<f32>, Vec<f32>), ModelError> {
        let values = self.instruction_values(x)?;
        Ok((self.block(x, &values), values))
    }

    /// D's context block for the sentence vector `x` (and the heads' values alone).
    pub fn context_block(&self, x: &[f32]) -> Result<(Vec<f32>, Vec<f32>), ModelError> {
        let values = self.context_values(x)?;
        Ok((self.block(x, &values), values))
    }

    fn block(&self, x: &[f32], values: &[f32]) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.kept() + values.len());
        if self.config.keep_vectors {
            out.extend_from_slice(x);
        }
        out.extend_from_slice(values);
        out
    }

    /// Values appended to x_inst: the probabilities of every head of
    /// [`INSTRUCTION_TARGETS`], then the object's expected size (3).
    pub fn instruction_len(&self) -> usize {
        INSTRUCTION_TARGETS
            .iter()
            .map(|t| self.classes(*t))
            .sum::<usize>()
            + 3
    }

    /// Values appended to x_c: the probabilities of every head of [`CONTEXT_TARGETS`].
    pub fn context_len(&self) -> usize {
        CONTEXT_TARGETS.iter().map(|t| self.classes(*t)).sum()
    }

    fn check(&self, x: &[f32]) -> Result<(), ModelError> {
        if x.len() != self.config.dim {
            return Err(ModelError::BadInput(format!(
                "language heads take {}-d sentence vectors, got {}",
                self.config.dim,
                x.len()
            )));
        }
        Ok(())
    }

    /// x_inst's appended values for the sentence vector `x`.
    pub fn instruction_values(&self, x: &[f32]) -> Result<Vec<f32>, ModelError> {
        self.check(x)?;
        let mut out = Vec::new();
        for h in &self.instruction {
            h.probabilities(x, &mut out);
        }
        // The object head is the last: its probabilities weigh the catalogue's sizes.
        let objects = &out[out.len() - self.object_sizes.len()..];
        let mut size = [0.0f32; 3];
        for (p, s) in objects.iter().zip(&self.object_sizes) {
            for k in 0..3 {
                size[k] += p * s[k];
            }
        }
        out.extend(size);
        Ok(out)
    }

    /// x_c's appended values for the sentence vector `x`.
    pub fn context_values(&self, x: &[f32]) -> Result<Vec<f32>, ModelError> {
        self.check(x)?;
        let mut out = Vec::new();
        for h in &self.context {
            h.probabilities(x, &mut out);
        }
        Ok(out)
    }

    /// What the heads read from the values they appended ([`Self::instruction_values`],
    /// [`Self::context_values`]): per head its most likely class and probability, for
    /// a user to see what the model understood.
    pub fn reading(&self, instruction: &[f32], context: &[f32]) -> Vec<HeadReading> {
        let kind = |i: usize| match i {
            0 => "none".to_string(),
            k => crate::domain::furniture::FurnitureKind::ALL
                .get(k - 1)
                .map_or("?".into(), |f| f.name().to_string()),
        };
        let name = |t: Target, i: usize| -> String {
            match t {
                Target::InstructionFurniture | Target::ContextFurniture => kind(i),
                Target::InstructionType => ["I_N", "I_Y"].get(i).unwrap_or(&"?").to_string(),
                Target::Object => CARRIED.get(i).map_or("?".into(), |o| o.key.to_string()),
                Target::ContextType => ["holding", "on_furniture", "elsewhere"]
                    .get(i)
                    .unwrap_or(&"?")
                    .to_string(),
                _ => i.to_string(),
            }
        };
        let mut out = Vec::new();
        for (targets, values) in [
            (&INSTRUCTION_TARGETS[..], instruction),
            (&CONTEXT_TARGETS[..], context),
        ] {
            let mut at = 0;
            for t in targets {
                let c = self.classes(*t);
                let Some(p) = values.get(at..at + c) else {
                    break;
                };
                let (best, prob) =
                    p.iter()
                        .enumerate()
                        .fold(
                            (0, f32::NEG_INFINITY),
                            |b, (k, v)| if *v > b.1 { (k, *v) } else { b },
                        );
                out.push(HeadReading {
                    head: t.name().to_string(),
                    value: name(*t, best),
                    probability: prob,
                });
                at += c;
            }
        }
        out
    }

    fn shapes(config: HeadsConfig) -> Vec<(String, Vec<usize>)> {
        let mut out = Vec::new();
        let cols = config.dim + 1;
        for (prefix, targets) in [
            ("instruction", &INSTRUCTION_TARGETS[..]),
            ("context", &CONTEXT_TARGETS[..]),
        ] {
            for (i, t) in targets.iter().enumerate() {
                let classes = if *t == Target::Object {
                    config.objects
                } else {
                    t.classes()
                };
                out.push((format!("{prefix}.{i}.mean"), vec![config.dim]));
                out.push((format!("{prefix}.{i}.scale"), vec![config.dim]));
                out.push((format!("{prefix}.{i}.weights"), vec![classes, cols]));
            }
        }
        out.push(("object_sizes".into(), vec![config.objects, 3]));
        out
    }

    pub fn save(&self, path: &std::path::Path) -> Result<(), ModelError> {
        let values = self
            .instruction
            .iter()
            .chain(&self.context)
            .flat_map(|h| [h.mean.clone(), h.scale.clone(), h.weights.clone()])
            .chain(std::iter::once(
                self.object_sizes.iter().flatten().copied().collect(),
            ));
        let tensors: Vec<_> = Self::shapes(self.config)
            .into_iter()
            .zip(values)
            .map(|((name, shape), v)| (name, shape, v))
            .collect();
        // A struct of integers and a bool always serialises.
        let config = serde_json::to_value(self.config).expect("config serialises");
        weights::write(path, HEADS_KIND, config, &tensors)
    }

    pub fn load(path: &std::path::Path) -> Result<Self, ModelError> {
        let file = WeightsFile::read(path, HEADS_KIND)?;
        let config: HeadsConfig = file.config()?;
        let bad = |message: String| ModelError::BadModel {
            path: path.to_path_buf(),
            kind: HEADS_KIND,
            message,
        };
        if config.dim == 0 || config.dim > 4096 {
            return Err(bad(format!("implausible config {config:?}")));
        }
        // The object head's classes are the catalogue's objects, by index: a file made
        // with another catalogue would weigh the wrong sizes and name the wrong objects.
        if config.objects != CARRIED.len() {
            return Err(bad(format!(
                "its object head has {} classes, this build's catalogue {} objects",
                config.objects,
                CARRIED.len()
            )));
        }
        let mut data = file.tensors(&Self::shapes(config))?.into_iter();
        let mut take = |targets: &[Target]| -> Vec<Head> {
            targets
                .iter()
                .map(|t| {
                    let (mean, scale, weights) = (
                        data.next().unwrap_or_default(),
                        data.next().unwrap_or_default(),
                        data.next().unwrap_or_default(),
                    );
                    Head {
                        classes: if *t == Target::Object {
                            config.objects
                        } else {
                            t.classes()
                        },
                        mean,
                        scale,
                        weights,
                    }
                })
                .collect()
        };
        let instruction = take(&INSTRUCTION_TARGETS);
        let context = take(&CONTEXT_TARGETS);
        let sizes = data.next().unwrap_or_default();
        Ok(Self {
            config,
            instruction,
            context,
            object_sizes: sizes.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn random_heads(dim: usize, seed: u64) -> LanguageHeads {
        let mut rng = Rng::new(seed);
        let mut head = |classes: usize| Head {
            classes,
            mean: (0..dim).map(|_| rng.normal() as f32).collect(),
            scale: (0..dim).map(|_| rng.range(0.5, 2.0) as f32).collect(),
            weights: (0..classes * (dim + 1))
                .map(|_| rng.normal() as f32)
                .collect(),
        };
        let objects = CARRIED.len();
        LanguageHeads {
            config: HeadsConfig {
                dim,
                objects,
                keep_vectors: true,
            },
            instruction: vec![head(5), head(2), head(objects)],
            context: vec![head(3), head(5)],
            object_sizes: CARRIED.iter().map(|o| o.size.map(|v| v as f32)).collect(),
        }
    }

    #[test]
    fn heads_survive_a_round_trip_and_give_distributions() {
        let h = random_heads(16, 3);
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("h.safetensors");
        h.save(&path).expect("save");
        let back = LanguageHeads::load(&path).expect("load");
        assert_eq!(back, h);
        let x: Vec<f32> = (0..16).map(|i| (i as f32 * 0.37).sin()).collect();
        let vi = back.instruction_values(&x).expect("values");
        assert_eq!(vi.len(), back.instruction_len());
        // Each head's probabilities sum to one; the expected size lies among the sizes.
        let mut at = 0;
        for c in [5, 2, CARRIED.len()] {
            let s: f32 = vi[at..at + c].iter().sum();
            assert!((s - 1.0).abs() < 1e-4, "{s}");
            at += c;
        }
        let largest = CARRIED.iter().map(|o| o.size[0]).fold(0.0f64, f64::max) as f32;
        assert!(vi[at] > 0.0 && vi[at] <= largest + 1e-6);
        assert_eq!(
            back.context_values(&x).expect("c").len(),
            back.context_len()
        );
        let err = back.instruction_values(&x[..15]).unwrap_err().to_string();
        assert!(err.contains("16-d"), "{err}");
    }

    #[test]
    fn a_heads_file_of_another_kind_or_shape_is_refused() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("h.safetensors");
        random_heads(16, 4).save(&path).expect("save");
        // Shrink a tensor by hand-writing a file whose config disagrees with it.
        weights::write(
            &path,
            HEADS_KIND,
            serde_json::to_value(HeadsConfig {
                dim: 16,
                objects: 24,
                keep_vectors: true,
            })
            .expect("v"),
            &[("instruction.0.mean".into(), vec![3], vec![0.0; 3])],
        )
        .expect("save");
        let err = LanguageHeads::load(&path).unwrap_err().to_string();
        assert!(err.contains("instruction.0.mean"), "{err}");
        std::fs::write(&path, b"not a safetensors file").expect("write");
        assert!(LanguageHeads::load(&path).is_err());
    }
}
