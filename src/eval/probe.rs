//! Linear probes: how much of a fact a feature block carries, measured by the test
//! accuracy of a multinomial logistic regression trained on the training split's
//! features (issue 11: find the stage where information is lost).
//!
//! A probe under about 95 % on a fact its input states plainly (the furniture word
//! of an instruction) says that stage loses it; a probe near the majority rate says
//! the block carries nothing of it.

use serde::Serialize;

use crate::dataset::format::{Dataset, SampleRecord, Split};
use crate::domain::facts::Target;
use crate::domain::furniture::FurnitureKind;
use crate::domain::language::{ContextType, InstructionType};
use crate::text::pvdm::Pvdm;
use crate::train::linear::LinearProbe;
use crate::train::pipeline::{self, Splitting};

/// Which block of x_real a probe reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Block {
    #[serde(rename = "x_inst")]
    Instruction,
    #[serde(rename = "x_c")]
    Context,
    #[serde(rename = "x_v")]
    Visual,
}

impl Block {
    pub fn name(self) -> &'static str {
        match self {
            Block::Instruction => "x_inst",
            Block::Context => "x_c",
            Block::Visual => "x_v",
        }
    }
}

/// Every probe: the block of x_real it reads and the fact it predicts.
pub const PROBES: [(Block, Target); 9] = [
    (Block::Instruction, Target::InstructionFurniture),
    (Block::Instruction, Target::InstructionType),
    (Block::Instruction, Target::Object),
    (Block::Context, Target::ContextType),
    (Block::Context, Target::ContextFurniture),
    (Block::Visual, Target::FurnitureInView),
    (Block::Visual, Target::HeightBand),
    (Block::Visual, Target::SpaceBand),
    (Block::Visual, Target::FreeSquareBand),
];

impl Target {
    /// The class of a sample for this target.
    pub fn class_of(self, r: &SampleRecord) -> u32 {
        let kind = |k: Option<FurnitureKind>| match k {
            None => 0,
            Some(k) => 1 + FurnitureKind::ALL.iter().position(|x| *x == k).unwrap_or(0) as u32,
        };
        match self {
            Target::InstructionFurniture => kind(r.facts.instruction_furniture),
            Target::InstructionType => {
                u32::from(r.facts.instruction_type == InstructionType::Named)
            }
            Target::Object => crate::domain::objects::CARRIED
                .iter()
                .position(|o| o.key == r.facts.object)
                .unwrap_or(0) as u32,
            Target::ContextType => match r.facts.context_type {
                ContextType::Holding => 0,
                ContextType::OnFurniture => 1,
                ContextType::Elsewhere => 2,
            },
            Target::ContextFurniture => kind(r.facts.context_furniture),
            Target::FurnitureInView => kind(Some(r.furniture)) - 1,
            Target::HeightBand => {
                let h = r.target_height_m;
                [0.3, 0.6, 0.8, 1.25].iter().filter(|b| h >= **b).count() as u32
            }
            Target::SpaceBand => {
                let x = r.facts.space_ratio;
                [1.0, 1.25, 1.6].iter().filter(|b| x >= **b).count() as u32
            }
            Target::FreeSquareBand => {
                let x = r.facts.free_square_m;
                [0.15, 0.25, 0.4].iter().filter(|b| x >= **b).count() as u32
            }
        }
    }
}

/// The outcome of one probe.
#[derive(Debug, Clone, Serialize)]
pub struct ProbeResult {
    pub block: Block,
    pub target: String,
    pub classes: usize,
    pub train: usize,
    pub test: usize,
    /// Test accuracy of the probe.
    pub accuracy: f64,
    /// Test accuracy of always answering the training split's most frequent class.
    pub majority: f64,
    /// Whether the input states the fact plainly, so that under 95 % is a defect.
    pub stated_plainly: bool,
}

/// Runs one probe: `x` holds one row of `dim` per sample (record order), `train` and
/// `test` index into it.
pub fn run_probe(
    block: Block,
    target: Target,
    records: &[SampleRecord],
    x: &[f32],
    dim: usize,
    train: &[usize],
    test: &[usize],
) -> ProbeResult {
    let rows = |idx: &[usize]| -> (Vec<f32>, Vec<u32>) {
        let mut xs = Vec::with_capacity(idx.len() * dim);
        let mut ys = Vec::with_capacity(idx.len());
        for &i in idx {
            xs.extend_from_slice(&x[i * dim..(i + 1) * dim]);
            ys.push(target.class_of(&records[i]));
        }
        (xs, ys)
    };
    let (xtr, ytr) = rows(train);
    let (xte, yte) = rows(test);
    fit_and_score(
        block,
        target.name(),
        target.classes(),
        target.stated_plainly(),
        (&xtr, &ytr),
        (&xte, &yte),
        dim,
    )
}

/// Fits a probe on `train` rows and scores it and the training split's most
/// frequent class (ties to the lower class) on `test`.
pub fn fit_and_score(
    block: Block,
    target: &str,
    classes: usize,
    stated_plainly: bool,
    (xtr, ytr): (&[f32], &[u32]),
    (xte, yte): (&[f32], &[u32]),
    dim: usize,
) -> ProbeResult {
    let probe = LinearProbe::fit(xtr, ytr, dim, classes);
    let mut counts = vec![0usize; classes];
    for y in ytr {
        counts[*y as usize] += 1;
    }
    let major = counts
        .iter()
        .enumerate()
        .max_by_key(|(i, c)| (**c, std::cmp::Reverse(*i)))
        .map(|(i, _)| i as u32)
        .unwrap_or(0);
    let majority = yte.iter().filter(|y| **y == major).count() as f64 / yte.len().max(1) as f64;
    ProbeResult {
        block,
        target: target.to_string(),
        classes,
        train: ytr.len(),
        test: yte.len(),
        accuracy: probe.accuracy(xte, yte),
        majority,
        stated_plainly,
    }
}

/// The probe table as Markdown.
pub fn table(results: &[ProbeResult]) -> String {
    let mut s = String::from(
        "| feature | fact | classes | test accuracy % | majority % | verdict |\n|---|---|---|---|---|---|\n",
    );
    for r in results {
        let verdict = if r.stated_plainly && r.accuracy < 0.95 {
            "under 95 %: this stage loses it"
        } else if r.stated_plainly {
            "kept"
        } else {
            "(derived fact)"
        };
        s.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {} |\n",
            r.block.name(),
            r.target,
            r.classes,
            100.0 * r.accuracy,
            100.0 * r.majority,
            verdict
        ));
    }
    s
}

/// What the sentence model does with real held-out instructions.
pub struct RealProbe {
    /// (known, all) tokens of the held-out goals and steps.
    pub goal_coverage: (usize, usize),
    pub step_coverage: (usize, usize),
    /// x_inst -> the furniture kind the goal names (or none, by its words), fitted
    /// on the training split's goals and scored on the held-out goals.
    pub furniture: ProbeResult,
}

pub fn real_probe(pvdm: &Pvdm, real: &crate::text::real::RealSentences) -> RealProbe {
    use crate::domain::furniture::FurnitureKind;
    use crate::domain::furniture::find_furniture;
    use rayon::prelude::*;
    let known = |t: &str| pvdm.vocab.get(t).is_some();
    let goal_coverage = crate::text::real::token_coverage(&real.held_out_goals, known);
    let step_coverage = crate::text::real::token_coverage(&real.held_out_steps, known);
    let encode = |v: &[String]| -> (Vec<f32>, Vec<u32>) {
        let rows: Vec<(Vec<f32>, u32)> = v
            .par_iter()
            .map(|s| {
                let y = match find_furniture(s) {
                    None => 0,
                    Some(k) => {
                        1 + FurnitureKind::ALL.iter().position(|x| *x == k).unwrap_or(0) as u32
                    }
                };
                (pvdm.infer(s).vector, y)
            })
            .collect();
        (
            rows.iter().flat_map(|r| r.0.iter().copied()).collect(),
            rows.iter().map(|r| r.1).collect(),
        )
    };
    let (xtr, ytr) = encode(&real.train_goals);
    let (xte, yte) = encode(&real.held_out_goals);
    RealProbe {
        goal_coverage,
        step_coverage,
        furniture: fit_and_score(
            Block::Instruction,
            "named furniture (or none), real held-out goals",
            5,
            true,
            (&xtr, &ytr),
            (&xte, &yte),
            pvdm.config.dim,
        ),
    }
}

/// Every probe of [`PROBES`] over x_real rows `[x_inst, x_c, x_v]` laid out as
/// `layout`, each probe on the first `block` values of its block (the raw PV-DM or E
/// vector, not what the language heads add).
pub fn probe_features(
    ds: &Dataset,
    x: &[f32],
    layout: crate::model::discriminator::Layout,
    block: usize,
    splitting: Splitting,
) -> Vec<ProbeResult> {
    let train = pipeline::indices(ds, splitting, Split::Train);
    let test = pipeline::indices(ds, splitting, Split::Test);
    PROBES
        .iter()
        .map(|&(b, t)| {
            let offset = match b {
                Block::Instruction => 0,
                Block::Context => layout.instruction,
                Block::Visual => layout.instruction + layout.context,
            };
            let part: Vec<f32> = x
                .chunks_exact(layout.width())
                .flat_map(|row| row[offset..offset + block].iter().copied())
                .collect();
            run_probe(b, t, &ds.samples, &part, block, &train, &test)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn probe_separates_linear_classes_and_not_noise() {
        // Three classes along two directions of a 20-d space: a linear probe must
        // find them; with labels independent of x it must stay near chance.
        let mut rng = Rng::for_stream(7, &[1]);
        let (n, dim) = (600, 20);
        let mut x = Vec::new();
        let mut y = Vec::new();
        let mut noise_y = Vec::new();
        for i in 0..n {
            let c = (i % 3) as u32;
            for d in 0..dim {
                let centre = match (c, d) {
                    (1, 0) => 2.0,
                    (2, 1) => 2.0,
                    _ => 0.0,
                };
                x.push((centre + rng.normal() * 0.3) as f32);
            }
            y.push(c);
            noise_y.push(rng.below(3) as u32);
        }
        let half = n / 2 * dim;
        let p = LinearProbe::fit(&x[..half], &y[..n / 2], dim, 3);
        assert!(p.accuracy(&x[half..], &y[n / 2..]) > 0.95);
        let q = LinearProbe::fit(&x[..half], &noise_y[..n / 2], dim, 3);
        assert!(q.accuracy(&x[half..], &noise_y[n / 2..]) < 0.45);
    }
}
