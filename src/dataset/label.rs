//! The labeler's noise: the generator labels each sample with the placement rule
//! ([`crate::domain::rule`]) and then, as the paper's single human labeler would, now
//! and then differently.
//!
//! Label noise mimics that labeler: with probability
//! [`NoiseModel::adjacent_swap`] an A1 becomes A2 or back, an A3 becomes A4 or back
//! (the confusions of `tab:conf`), and a table/desk mix-up is forgiven with
//! probability [`NoiseModel::table_desk_leniency`] ("instructions referring to tables
//! could match with images of desks"). The noise-free label is recorded beside it.

use serde::{Deserialize, Serialize};

use crate::domain::class::Class;
use crate::domain::rule::Verdict;
use crate::rng::Rng;

/// The single labeler's inconsistency, as explicit seeded noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NoiseModel {
    pub adjacent_swap: f64,
    pub table_desk_leniency: f64,
}

impl NoiseModel {
    pub const PAPER: NoiseModel = NoiseModel {
        adjacent_swap: 0.06,
        table_desk_leniency: 0.35,
    };
    pub const NONE: NoiseModel = NoiseModel {
        adjacent_swap: 0.0,
        table_desk_leniency: 0.0,
    };
}

/// Which noise, if any, changed the label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseKind {
    None,
    AdjacentSwap,
    TableDeskLeniency,
}

/// Applies the labeler noise to a verdict: (label, what changed it).
pub fn noisy_label(v: &Verdict, noise: &NoiseModel, rng: &mut Rng) -> (Class, NoiseKind) {
    // Draw both numbers always, so the stream does not depend on the verdict.
    let lenient = rng.chance(noise.table_desk_leniency);
    let swap = rng.chance(noise.adjacent_swap);
    let (mut class, mut kind) = (v.class, NoiseKind::None);
    if lenient && v.lenient_class != v.class {
        class = v.lenient_class;
        kind = NoiseKind::TableDeskLeniency;
    }
    if swap {
        class = match class {
            Class::A1 => Class::A2,
            Class::A2 => Class::A1,
            Class::A3 => Class::A4,
            Class::A4 => Class::A3,
        };
        kind = NoiseKind::AdjacentSwap;
    }
    (class, kind)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_rates_match_the_model() {
        // An A1 the rule gave with no mismatch to forgive: only the swap moves it.
        let v = Verdict {
            class: Class::A1,
            space_needed_m: 0.15,
            space_ratio: 2.0,
            reasons: Vec::new(),
            lenient_class: Class::A1,
        };
        let mut rng = Rng::new(8);
        let n = 20_000;
        let swapped = (0..n)
            .filter(|_| noisy_label(&v, &NoiseModel::PAPER, &mut rng).1 == NoiseKind::AdjacentSwap)
            .count();
        let rate = swapped as f64 / n as f64;
        assert!((rate - 0.06).abs() < 0.01, "{rate}");
        let none = noisy_label(&v, &NoiseModel::NONE, &mut rng);
        assert_eq!(none, (Class::A1, NoiseKind::None));
    }
}
