//! The protocol's schedule: which trials run, in what order ([`specs`]), and running
//! them on a pool of workers against the journal ([`run_trials`]), finished trials
//! taken from it, new ones appended as they finish, with an estimate of the time left.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::journal::{Journal, JournalError, key};
use crate::error::ModelError;
use crate::model::discriminator::{GanTraining, Inputs, Layout, Method, structure_hidden};
use crate::train::front::trial_seed;
pub use crate::train::gan::Trainer;
use crate::train::gan::{FeatureSet, TrialResult, TrialSpec};

/// A part of the protocol's report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The paper's results table: every method on I, I+C, V and I+C+V, D (4).
    Results,
    /// The D structures (1)-(4) on I+C+V.
    Structures,
    /// The unseen-areas split (its own E and trials).
    Unseen,
}

impl Part {
    /// A comma-separated list of parts: results, structures, unseen.
    pub fn parse_list(s: &str) -> Result<Vec<Self>, ScheduleError> {
        s.split(',')
            .map(|p| match p.trim() {
                "results" => Ok(Self::Results),
                "structures" => Ok(Self::Structures),
                "unseen" => Ok(Self::Unseen),
                other => Err(ScheduleError::UnknownPart(other.to_string())),
            })
            .collect()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ScheduleError {
    #[error("unknown part {0:?}: results, structures or unseen")]
    UnknownPart(String),
    /// Unfinished trials, and no features to train them on (a report-only run finds
    /// the journal short).
    #[error("features are needed for unfinished trials")]
    NoFeatures,
    #[error(transparent)]
    Train(#[from] ModelError),
    #[error(transparent)]
    Journal(#[from] JournalError),
}

/// The trials to run, most important first, trial-major inside each tier (trial 0 of
/// every configuration, then trial 1, ...), so an interrupted run leaves balanced
/// partial results: I+C+V with D (4) for every method, then the other inputs, then
/// the other D structures. The unseen-areas part schedules its own.
pub fn specs(parts: &[Part], trials: usize, seed: u64) -> Vec<TrialSpec> {
    let mut tiers: Vec<Vec<(Method, Inputs, usize)>> = vec![Vec::new(), Vec::new(), Vec::new()];
    if parts.contains(&Part::Results) || parts.contains(&Part::Structures) {
        tiers[0].extend(Method::ALL.iter().map(|&m| (m, Inputs::ICV, 4)));
    }
    if parts.contains(&Part::Results) {
        for i in [Inputs::I, Inputs::IC, Inputs::V] {
            tiers[1].extend(Method::ALL.iter().map(|&m| (m, i, 4)));
        }
    }
    if parts.contains(&Part::Structures) {
        for k in 1..=3 {
            tiers[2].extend(Method::ALL.iter().map(|&m| (m, Inputs::ICV, k)));
        }
    }
    let mut out = Vec::new();
    for tier in tiers {
        for t in 0..trials {
            for &(method, inputs, structure) in &tier {
                out.push(TrialSpec {
                    method,
                    inputs,
                    structure,
                    seed: trial_seed(seed, method, inputs, structure, t),
                });
            }
        }
    }
    out
}

/// A trial's multiply-adds per training sample and epoch, up to a constant: D's
/// forward, its backward (weights and input; three passes in all) for the baseline;
/// for the GAN methods D's step on [real; fake] (six passes over n rows) and G's step
/// through D (two more, once per the paper settings' critic steps), WGAN-GP's
/// penalty four more (forward, the input gradient, the masked forward of its
/// gradient, the weights' gradients), G itself being small.
pub fn trial_cost(spec: &TrialSpec, layout: Layout) -> f64 {
    let hidden = structure_hidden(spec.structure).unwrap_or(&[]);
    let mut width = spec.inputs.dim(layout);
    let mut madds = 0usize;
    for &h in hidden {
        madds += width * h;
        width = h;
    }
    let adversarial = spec.method.adversarial();
    madds += width * (crate::domain::class::CLASSES + usize::from(adversarial));
    let training = crate::model::discriminator::GanTraining::paper();
    let passes = match training.critic(spec.method) {
        _ if !adversarial => 3.0,
        None => 8.0,
        Some(c) => {
            let penalty = if c.gp_weight > 0.0 { 4.0 } else { 0.0 };
            6.0 + penalty + 2.0 / c.critic_steps.max(1) as f64
        }
    };
    passes * madds as f64
}

/// Where a run of trials stands after a trial finishes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Trials trained in this run so far, of `todo`.
    pub done: usize,
    pub todo: usize,
    pub spent_s: f64,
    /// Estimated from each trial's arithmetic ([`trial_cost`]), not its count: the
    /// specs run heaviest first, so the mean pace of the first trials would
    /// overstate what is left several times over.
    pub left_s: f64,
}

/// One splitting's trials, as a run asks for them.
pub struct Trials<'a> {
    pub specs: &'a [TrialSpec],
    /// The journal's name for the splitting ("standard", "unseen-areas").
    pub splitting: &'a str,
    pub training: &'a GanTraining,
    /// What the trials train on; None where only journaled trials are wanted.
    pub features: Option<&'a FeatureSet>,
    pub trainer: Trainer,
    /// Take finished trials from the journal and train none.
    pub report_only: bool,
}

impl Trials<'_> {
    /// Trials this run would train: those the journal lacks (none, report-only).
    pub fn todo(&self, journal: &Journal) -> usize {
        if self.report_only {
            0
        } else {
            journal.missing(self.splitting, self.training.epochs, self.specs)
        }
    }
}

/// Runs `t` on `jobs` workers, which take the specs in order (so the most important
/// finish first): a trial the journal holds is taken from it, any other is trained
/// and appended to the journal as it finishes, and `progress` hears of it. Returns
/// the results in the specs' order (without the trials a report-only run lacks); the
/// first error stops the workers and is returned.
pub fn run_trials(
    t: &Trials,
    journal: &Journal,
    jobs: usize,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Vec<TrialResult>, ScheduleError> {
    let epochs = t.training.epochs;
    let todo = t.todo(journal);
    let started = std::time::Instant::now();
    let done = AtomicUsize::new(0);
    let cost = |spec: &TrialSpec| t.features.map_or(1.0, |f| trial_cost(spec, f.layout));
    let todo_cost: f64 = t
        .specs
        .iter()
        .filter(|s| !journal.done.contains_key(&key(t.splitting, epochs, s)))
        .map(cost)
        .sum();
    let done_cost = Mutex::new(0.0f64);
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<TrialResult>>> = t.specs.iter().map(|_| Mutex::new(None)).collect();
    let failed: Mutex<Option<ScheduleError>> = Mutex::new(None);
    let train = |spec: &TrialSpec| -> Result<TrialResult, ScheduleError> {
        let features = t.features.ok_or(ScheduleError::NoFeatures)?;
        let (r, _) = t.trainer.train(*spec, t.training, features)?;
        journal.append_trial(t.splitting, epochs, &r)?;
        Ok(r)
    };
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    // A poisoned lock means another worker panicked: stop too.
                    if i >= t.specs.len() || failed.lock().map(|f| f.is_some()).unwrap_or(true) {
                        return;
                    }
                    let spec = &t.specs[i];
                    let r = if let Some(r) = journal.done.get(&key(t.splitting, epochs, spec)) {
                        Some(r.clone())
                    } else if t.report_only {
                        None
                    } else {
                        match train(spec) {
                            Ok(r) => {
                                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                                let spent_cost = {
                                    let mut c = done_cost
                                        .lock()
                                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                                    *c += cost(spec);
                                    *c
                                };
                                let spent_s = started.elapsed().as_secs_f64();
                                progress(Progress {
                                    done: n,
                                    todo,
                                    spent_s,
                                    left_s: spent_s / spent_cost.max(f64::MIN_POSITIVE)
                                        * (todo_cost - spent_cost).max(0.0),
                                });
                                Some(r)
                            }
                            Err(e) => {
                                if let Ok(mut f) = failed.lock() {
                                    f.get_or_insert(e);
                                }
                                return;
                            }
                        }
                    };
                    if let Ok(mut slot) = slots[i].lock() {
                        *slot = r;
                    }
                }
            });
        }
    });
    if let Some(e) = failed.into_inner().ok().flatten() {
        return Err(e);
    }
    Ok(slots
        .into_iter()
        .filter_map(|m| m.into_inner().ok().flatten())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_parsed_or_refused_by_name() {
        assert_eq!(
            Part::parse_list("results, unseen").unwrap(),
            vec![Part::Results, Part::Unseen]
        );
        let e = Part::parse_list("results,tables").unwrap_err().to_string();
        assert!(e.contains("unknown part \"tables\""), "{e}");
    }

    #[test]
    fn the_schedule_runs_the_paper_s_main_cell_first_trial_by_trial() {
        let s = specs(&[Part::Results, Part::Structures], 2, 7);
        let m = Method::ALL.len();
        // Tier 0: I+C+V at (4) for every method; 1: the other inputs; 2: (1)-(3).
        assert_eq!(s.len(), 2 * (m + m * 3 + m * 3));
        let first: Vec<(Method, Inputs, usize)> = s[..2 * m]
            .iter()
            .map(|t| (t.method, t.inputs, t.structure))
            .collect();
        let tier0: Vec<(Method, Inputs, usize)> =
            Method::ALL.iter().map(|&m| (m, Inputs::ICV, 4)).collect();
        // Trial 0 of every configuration of the tier, then trial 1.
        assert_eq!(first[..m], tier0[..]);
        assert_eq!(first[m..], tier0[..]);
        assert_ne!(s[0].seed, s[m].seed);
        assert!(
            s[2 * m..8 * m]
                .iter()
                .all(|t| t.structure == 4 && t.inputs != Inputs::ICV)
        );
        assert!(s[8 * m..].iter().all(|t| t.structure < 4));
        // The unseen-areas part schedules its own trials elsewhere.
        assert!(specs(&[Part::Unseen], 2, 7).is_empty());
        // The same seed gives the same schedule.
        assert_eq!(s, specs(&[Part::Results, Part::Structures], 2, 7));
    }

    #[test]
    fn a_gan_trial_costs_more_than_the_baselines_and_wider_inputs_more() {
        let layout = Layout::equal(200);
        let spec = |method, inputs| TrialSpec {
            method,
            inputs,
            structure: 4,
            seed: 1,
        };
        let base = trial_cost(&spec(Method::Baseline, Inputs::ICV), layout);
        let cgan = trial_cost(&spec(Method::Cgan, Inputs::ICV), layout);
        assert!(cgan > 2.0 * base);
        // WGAN's G steps a fifth as often; WGAN-GP's penalty costs four passes more.
        let wgan = trial_cost(&spec(Method::Wgan, Inputs::ICV), layout);
        let gp = trial_cost(&spec(Method::WganGp, Inputs::ICV), layout);
        assert!(
            base < wgan && wgan < cgan && cgan < gp,
            "{base} {wgan} {cgan} {gp}"
        );
        assert!(trial_cost(&spec(Method::Baseline, Inputs::I), layout) < base);
    }

    /// A report-only run takes what the journal holds and trains nothing; a run that
    /// must train without features says so.
    #[test]
    fn journaled_trials_are_taken_and_missing_features_named() {
        let dir = tempfile::tempdir().unwrap();
        let header =
            serde_json::json!({"dataset": "abc", "seed": 1, "map_cell_m": crate::measure::CELL_M});
        let journal = Journal::open(dir.path(), false, &header).unwrap();
        let training = GanTraining::paper();
        let s = specs(&[Part::Results], 1, 3);
        let held = TrialResult {
            method: s[1].method,
            inputs: s[1].inputs,
            structure: s[1].structure,
            ..crate::eval::journal::tests::trial(s[1].seed)
        };
        journal
            .append_trial("standard", training.epochs, &held)
            .unwrap();
        let journal = Journal::open(dir.path(), true, &header).unwrap();
        let heard = AtomicUsize::new(0);
        let hear = |_: Progress| {
            heard.fetch_add(1, Ordering::Relaxed);
        };
        let mut t = Trials {
            specs: &s,
            splitting: "standard",
            training: &training,
            features: None,
            trainer: Trainer::Fast,
            report_only: true,
        };
        assert_eq!(t.todo(&journal), 0);
        assert_eq!(run_trials(&t, &journal, 2, &hear).unwrap(), vec![held]);
        t.report_only = false;
        assert_eq!(t.todo(&journal), s.len() - 1);
        let e = run_trials(&t, &journal, 2, &hear).unwrap_err();
        assert!(matches!(e, ScheduleError::NoFeatures), "{e}");
        assert_eq!(heard.load(Ordering::Relaxed), 0);
    }
}
