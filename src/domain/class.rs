//! The paper's four classes, A1 (very likely) to A4 (very unlikely), and the order the
//! node ranks areas in: by p(A1)+p(A2), the paper's binarisation.

use std::cmp::Ordering;

use serde::{Deserialize, Serialize};

/// How many classes an answer has.
pub const CLASSES: usize = 4;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Class {
    A1,
    A2,
    A3,
    A4,
}

impl Class {
    pub const ALL: [Class; 4] = [Class::A1, Class::A2, Class::A3, Class::A4];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn from_index(i: usize) -> Option<Class> {
        Self::ALL.get(i).copied()
    }

    pub fn name(self) -> &'static str {
        ["A1", "A2", "A3", "A4"][self.index()]
    }

    /// The class [`Class::name`] names ("A1" to "A4").
    pub fn from_name(name: &str) -> Option<Class> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// How suitable an area is as one number: p(A1)+p(A2), the suitable side of the paper's
/// binarisation ("sum of the two best class and two worst class probabilities", its
/// task section). The node ranks by it and publishes it as `binarised_score`.
pub fn suitability(p: &[f32; CLASSES]) -> f32 {
    p[0] + p[1]
}

/// Whether an answer puts the area on the suitable side by that sum. It differs from
/// the most likely class's side when that class holds less than the other side's two
/// together, e.g. [0.30, 0.25, 0.45, 0.00]. A tie counts as suitable, as a tie of the
/// classes goes to the first; a row with a NaN counts as unsuitable.
pub fn suitable_by_sum(p: &[f32; CLASSES]) -> bool {
    p[0] + p[1] >= p[2] + p[3]
}

/// The most likely class of an answer, as an index (0 is A1); a tie goes to the
/// better class.
pub fn most_likely(p: &[f32; CLASSES]) -> usize {
    (0..CLASSES)
        .max_by(|&x, &y| p[x].total_cmp(&p[y]).then(y.cmp(&x)))
        .unwrap_or(0)
}

/// The ranking's order, best first: the higher [`suitability`], then the higher p(A1).
/// Equal answers compare equal, so a stable sort keeps the areas file's order.
pub fn best_first(a: &[f32; CLASSES], b: &[f32; CLASSES]) -> Ordering {
    suitability(b)
        .total_cmp(&suitability(a))
        .then(b[0].total_cmp(&a[0]))
}

/// Counts [true class][predicted class].
pub type Confusion = [[usize; CLASSES]; CLASSES];

/// A1+A2 against A3+A4 accuracy of a confusion matrix: the side of the most likely
/// class. The paper decides the side by the sum instead ([`binary_confusion`]); this
/// figure is kept beside it for the records made before.
pub fn binarised(conf: &Confusion) -> f64 {
    let (mut right, mut all) = (0, 0);
    for (t, row) in conf.iter().enumerate() {
        for (p, &n) in row.iter().enumerate() {
            all += n;
            if (t < 2) == (p < 2) {
                right += n;
            }
        }
    }
    right as f64 / all.max(1) as f64
}

/// Counts of [true side][decided side] of A1+A2 (0, suitable) against A3+A4 (1).
pub type BinaryConfusion = [[usize; 2]; 2];

/// [`BinaryConfusion`] of probabilities against their labels, decided by
/// [`suitable_by_sum`].
pub fn binary_confusion(probs: &[[f32; CLASSES]], y: &[u32]) -> BinaryConfusion {
    count_sides(probs.iter().map(suitable_by_sum), y)
}

/// [`binary_confusion`] of D's logits (their softmax), without building the
/// probabilities: the side whose exponentials sum higher, taken from the largest logit
/// so that nothing overflows.
pub fn binary_confusion_of_logits(logits: &[[f32; CLASSES]], y: &[u32]) -> BinaryConfusion {
    let suitable = |l: &[f32; CLASSES]| {
        let m = l.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v));
        let e: [f64; CLASSES] = std::array::from_fn(|k| f64::from(l[k] - m).exp());
        e[0] + e[1] >= e[2] + e[3]
    };
    count_sides(logits.iter().map(suitable), y)
}

/// Tallies the decided sides against the labels' sides.
fn count_sides(suitable: impl Iterator<Item = bool>, y: &[u32]) -> BinaryConfusion {
    let mut b = [[0; 2]; 2];
    for (s, &t) in suitable.zip(y) {
        b[usize::from(t >= 2)][usize::from(!s)] += 1;
    }
    b
}

/// The share of a [`BinaryConfusion`] on its diagonal.
pub fn binary_accuracy(b: &BinaryConfusion) -> f64 {
    let all: usize = b.iter().flatten().sum();
    (b[0][0] + b[1][1]) as f64 / all.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sum_decides_the_side_and_ties_are_suitable() {
        assert!(suitable_by_sum(&[0.30, 0.25, 0.45, 0.00]));
        assert!(suitable_by_sum(&[0.25, 0.25, 0.25, 0.25]));
        assert!(!suitable_by_sum(&[0.5, 0.0, 0.0, 0.5 + 1e-6]));
        assert!(!suitable_by_sum(&[f32::NAN, 0.5, 0.2, 0.3]));
    }

    #[test]
    fn best_first_orders_by_the_sum_then_a1() {
        let mut v = [
            [0.1, 0.1, 0.4, 0.4],
            [0.2, 0.6, 0.1, 0.1],
            [0.6, 0.2, 0.1, 0.1],
            [0.1, 0.1, 0.4, 0.4],
        ];
        v.sort_by(best_first);
        assert_eq!(v[0], [0.6, 0.2, 0.1, 0.1]);
        assert_eq!(v[1], [0.2, 0.6, 0.1, 0.1]);
        assert_eq!(best_first(&v[2], &v[3]), Ordering::Equal);
        assert_eq!(most_likely(&[0.1, 0.4, 0.4, 0.1]), 1);
        assert_eq!(most_likely(&[0.1, 0.2, 0.3, 0.4]), 3);
        assert_eq!(Class::from_index(3), Some(Class::A4));
        assert_eq!(Class::from_name("A2"), Some(Class::A2));
        assert_eq!(Class::from_name("A5"), None);
        assert_eq!(Class::from_index(CLASSES), None);
    }
}
