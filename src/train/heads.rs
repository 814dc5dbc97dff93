//! Fitting the language heads ([`LanguageHeads`]) on a data set's training split: one
//! linear probe per target on the sentence vectors, kept in f32 for inference; and
//! their accuracy on a split. The heads themselves, and reading with them, are
//! `model::heads`.

use rayon::prelude::*;

use crate::dataset::format::SampleRecord;
use crate::domain::facts::Target;
use crate::domain::objects::CARRIED;
use crate::error::ModelError;
use crate::model::heads::{CONTEXT_TARGETS, Head, HeadsConfig, INSTRUCTION_TARGETS, LanguageHeads};
use crate::train::linear::LinearProbe;

impl Head {
    fn from_probe(p: &LinearProbe) -> Self {
        let f = |v: &[f64]| v.iter().map(|x| *x as f32).collect();
        Self {
            classes: p.classes,
            mean: f(&p.mean),
            scale: f(&p.scale),
            weights: f(&p.weights),
        }
    }
}

impl LanguageHeads {
    /// Fits every head on the rows `train` of `xi` and `xc` (one `dim` row per record
    /// of `records`), labelled by the records' facts.
    pub fn fit(
        xi: &[f32],
        xc: &[f32],
        dim: usize,
        records: &[SampleRecord],
        train: &[usize],
        keep_vectors: bool,
    ) -> Result<Self, ModelError> {
        if xi.len() != records.len() * dim || xc.len() != records.len() * dim {
            return Err(ModelError::BadInput(format!(
                "language heads: {} records, {} and {} sentence values of {dim}",
                records.len(),
                xi.len(),
                xc.len()
            )));
        }
        if train.is_empty() {
            return Err(ModelError::BadInput(
                "language heads: the training split is empty".into(),
            ));
        }
        let rows = |x: &[f32]| -> Vec<f32> {
            train
                .iter()
                .flat_map(|&i| x[i * dim..(i + 1) * dim].iter().copied())
                .collect()
        };
        let (ti, tc) = (rows(xi), rows(xc));
        let jobs: Vec<(bool, Target)> = INSTRUCTION_TARGETS
            .iter()
            .map(|t| (true, *t))
            .chain(CONTEXT_TARGETS.iter().map(|t| (false, *t)))
            .collect();
        let heads: Vec<(bool, Head)> = jobs
            .par_iter()
            .map(|&(on_instruction, t)| {
                let y: Vec<u32> = train.iter().map(|&i| t.class_of(&records[i])).collect();
                let x = if on_instruction { &ti } else { &tc };
                (
                    on_instruction,
                    Head::from_probe(&LinearProbe::fit(x, &y, dim, t.classes())),
                )
            })
            .collect();
        let (instruction, context): (Vec<_>, Vec<_>) = heads.into_iter().partition(|h| h.0);
        Ok(Self {
            config: HeadsConfig {
                dim,
                objects: CARRIED.len(),
                keep_vectors,
            },
            instruction: instruction.into_iter().map(|h| h.1).collect(),
            context: context.into_iter().map(|h| h.1).collect(),
            object_sizes: CARRIED.iter().map(|o| o.size.map(|v| v as f32)).collect(),
        })
    }

    /// Accuracy of every head (named by its target) on the rows `idx`.
    pub fn accuracy(
        &self,
        sv: (&[f32], &[f32]),
        records: &[SampleRecord],
        idx: &[usize],
    ) -> Vec<(String, f64)> {
        let dim = self.config.dim;
        let on = INSTRUCTION_TARGETS
            .iter()
            .zip(&self.instruction)
            .map(|(t, h)| (*t, h, sv.0))
            .chain(
                CONTEXT_TARGETS
                    .iter()
                    .zip(&self.context)
                    .map(|(t, h)| (*t, h, sv.1)),
            );
        on.map(|(t, h, x)| {
            let right = idx
                .iter()
                .filter(|&&i| {
                    let mut p = Vec::new();
                    h.probabilities(&x[i * dim..(i + 1) * dim], &mut p);
                    let best = p
                        .iter()
                        .enumerate()
                        .fold(
                            (0, f32::NEG_INFINITY),
                            |b, (k, v)| if *v > b.1 { (k, *v) } else { b },
                        )
                        .0;
                    best as u32 == t.class_of(&records[i])
                })
                .count();
            (t.name().to_string(), right as f64 / idx.len().max(1) as f64)
        })
        .collect()
    }
}
