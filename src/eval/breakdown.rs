//! Where a model's accuracy comes from on a split: per deciding factor of the
//! labelling rule (the sample's recorded reasons), and on sentences that occur
//! verbatim in the training split against new ones (issue 38's ablations).

use std::collections::{BTreeMap, HashSet};

use serde::Serialize;

use crate::dataset::format::SampleRecord;

/// Right answers out of samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Tally {
    pub samples: usize,
    pub right: usize,
}

impl Tally {
    fn add(&mut self, right: bool) {
        self.samples += 1;
        self.right += usize::from(right);
    }

    pub fn accuracy(&self) -> Option<f64> {
        (self.samples > 0).then(|| self.right as f64 / self.samples as f64)
    }
}

/// Accuracy per factor that set the rule's class (noise-free), each sample counted
/// under every factor it records; `none` for samples no factor limits (A1).
/// `right[k]` says whether the answer to `idx[k]` was right.
pub fn by_reason(
    samples: &[SampleRecord],
    idx: &[usize],
    right: &[bool],
) -> BTreeMap<String, Tally> {
    let mut out: BTreeMap<String, Tally> = BTreeMap::new();
    for (&i, &ok) in idx.iter().zip(right) {
        let reasons = &samples[i].facts.reasons;
        if reasons.is_empty() {
            out.entry("none".into()).or_default().add(ok);
        }
        for r in reasons {
            let name = serde_json::to_value(r)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_else(|| format!("{r:?}"));
            out.entry(name).or_default().add(ok);
        }
    }
    out
}

/// How many of a split's sentences occur verbatim in the training split, and the
/// accuracy on those against the rest.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Verbatim {
    pub samples: usize,
    /// Instructions found word for word among the training split's instructions.
    pub instruction_seen: Tally,
    pub instruction_new: Tally,
    /// (instruction, context) pairs found together among the training split's.
    pub pair_seen: Tally,
    pub pair_new: Tally,
}

/// [`Verbatim`] of the samples `idx` against the samples `train`.
pub fn verbatim(
    samples: &[SampleRecord],
    train: &[usize],
    idx: &[usize],
    right: &[bool],
) -> Verbatim {
    let instructions: HashSet<&str> = train
        .iter()
        .map(|&i| samples[i].instruction.as_str())
        .collect();
    let pairs: HashSet<(&str, &str)> = train
        .iter()
        .map(|&i| (samples[i].instruction.as_str(), samples[i].context.as_str()))
        .collect();
    let mut v = Verbatim {
        samples: idx.len(),
        ..Verbatim::default()
    };
    for (&i, &ok) in idx.iter().zip(right) {
        let s = &samples[i];
        if instructions.contains(s.instruction.as_str()) {
            v.instruction_seen.add(ok);
        } else {
            v.instruction_new.add(ok);
        }
        if pairs.contains(&(s.instruction.as_str(), s.context.as_str())) {
            v.pair_seen.add(ok);
        } else {
            v.pair_new.add(ok);
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::rule::Reason;

    fn sample(instruction: &str, context: &str, reasons: Vec<Reason>) -> SampleRecord {
        let line = r#"{"id":"s0","split":"train","split_unseen_areas":"train","area_id":"table-1/near-left","furniture":"table","instance":"table-1","target_height_m":0.7,"camera_height_m":1.0,"camera_tilt_rad":-0.4,"instruction":"","context":"","label":"A1","label_clean":"A1","label_noise":"none","depth":"depth/s0.png","facts":{"instruction_type":"I_N","instruction_furniture":null,"context_type":"holding","context_furniture":null,"object":"cup","object_size_m":[0.08,0.08,0.1],"free_square_m":0.4,"free_square_in_view_m":[0.4,0.4],"space_needed_m":0.16,"space_ratio":2.5,"occupied_fraction":0.1,"area_visible_fraction":0.9,"clearance_m":null,"reach_depth_m":0.3,"standoff_m":0.5,"arm_lift_m":0.0,"camera_pan_rad":0.0,"layout":"clustered","obstacles_on_area":[],"obstacles_elsewhere":0,"reasons":[]}}"#;
        let mut r: SampleRecord = serde_json::from_str(line).expect("a record");
        r.instruction = instruction.into();
        r.context = context.into();
        r.facts.reasons = reasons;
        r
    }

    #[test]
    fn factors_and_verbatim_sentences_are_counted() {
        let samples = vec![
            sample("put the cup away", "the robot holds it", vec![]),
            sample(
                "put the cup away",
                "the cup is on the desk",
                vec![Reason::Space],
            ),
            sample(
                "put the cup on the shelf",
                "the robot holds it",
                vec![Reason::Space, Reason::FurnitureMismatch],
            ),
            sample(
                "put the cup away",
                "the robot holds it",
                vec![Reason::Source],
            ),
        ];
        let (train, test) = (vec![0], vec![1, 2, 3]);
        let right = [true, false, true];
        let r = by_reason(&samples, &test, &right);
        assert_eq!(
            r["space"],
            Tally {
                samples: 2,
                right: 1
            }
        );
        assert_eq!(
            r["furniture_mismatch"],
            Tally {
                samples: 1,
                right: 0
            }
        );
        assert_eq!(r["source"].accuracy(), Some(1.0));
        assert!(!r.contains_key("none"));
        let v = verbatim(&samples, &train, &test, &right);
        assert_eq!(v.samples, 3);
        assert_eq!(
            v.instruction_seen,
            Tally {
                samples: 2,
                right: 2
            }
        );
        assert_eq!(
            v.instruction_new,
            Tally {
                samples: 1,
                right: 0
            }
        );
        assert_eq!(
            v.pair_seen,
            Tally {
                samples: 1,
                right: 1
            }
        );
        assert_eq!(v.pair_new.samples, 2);
        assert_eq!(Tally::default().accuracy(), None);
    }
}
