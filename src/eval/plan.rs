//! A protocol run as asked (the flags) checked into a plan: the parts of the report,
//! the trials of each splitting in the order they run, D's training and the loop that
//! trains it. A request that contradicts itself (a cell the parts do not hold, a
//! moving average on the candle loop) is refused here, before any work; the journal's
//! header, which names what a resumed run must match, is written from the plan.

use super::schedule::{Part, ScheduleError, Trainer, specs};
use crate::model::discriminator::{GanTraining, Improved, Inputs, Method};
use crate::model::predictor::{EXTRACTOR_FILE, HEADS_FILE, ModelManifest, PVDM_FILE};
use crate::train::front::trial_seed;
use crate::train::gan::TrialSpec;

/// A configuration of the protocol's tables: method, inputs, D structure.
pub type Cell = (Method, Inputs, usize);

/// The D structure the unseen-areas part and the paper's main table use.
const MAIN_STRUCTURE: usize = 4;

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("--ema-epochs needs the fast trainer (--trainer fast)")]
    EmaNeedsFast,
    #[error("--trials and --epochs must be at least 1")]
    NoTrials,
    #[error(
        "--only {0:?}: METHOD:INPUTS:STRUCTURE, e.g. baseline:I+C+V:1 (methods baseline, gan, cgan, wgan, wgan-gp; inputs I, I+C, V, I+C+V; structures 1-4)"
    )]
    BadCell(String),
    #[error(
        "--only {cell}: not a cell of --parts {parts} (tab:results has I, I+C, V and I+C+V at structure 4, tab:results2 I+C+V at 1-4, the unseen areas I+C+V at 4)"
    )]
    NotACell { cell: String, parts: String },
    #[error("D's training: {0}")]
    Training(String),
    #[error(
        "--trainer candle cannot train {method}: {what} is only in the fast trainer (leave out --trainer candle, or --only the cells it can train)"
    )]
    CandleCannot { method: String, what: String },
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
}

/// One `--only` cell, METHOD:INPUTS:STRUCTURE.
pub fn parse_cell(s: &str) -> Result<Cell, PlanError> {
    let bad = || PlanError::BadCell(s.to_string());
    match s.trim().split(':').collect::<Vec<_>>().as_slice() {
        [m, i, k] => Ok((
            Method::parse(m).ok_or_else(bad)?,
            Inputs::parse(i).ok_or_else(bad)?,
            k.parse::<usize>()
                .ok()
                .filter(|k| (1..=4).contains(k))
                .ok_or_else(bad)?,
        )),
        _ => Err(bad()),
    }
}

/// A protocol run as given.
#[derive(Debug, Clone)]
pub struct EvalRequest {
    /// Comma-separated parts: results, structures, unseen.
    pub parts: String,
    pub trials: usize,
    pub epochs: usize,
    /// Only these cells (METHOD:INPUTS:STRUCTURE); empty: every cell of the parts.
    pub only: Vec<String>,
    pub ema_epochs: Option<f64>,
    /// GAN's and CGAN's semi-supervised techniques; WGAN's clip.
    pub improved: Improved,
    pub wgan_clip: f64,
    pub wgan_clip_fan_in: bool,
    /// Weight of J_C in J_D.
    pub lambda: f64,
    pub trainer: Trainer,
    pub seed: u64,
}

/// A protocol run that holds together.
#[derive(Debug, Clone)]
pub struct EvalPlan {
    pub parts: Vec<Part>,
    pub trainer: Trainer,
    pub training: GanTraining,
    pub trials: usize,
    pub seed: u64,
    /// The standard split's trials, in the order they run (most important first).
    pub standard: Vec<TrialSpec>,
    /// The unseen-areas split's trials (I+C+V at D (4), every method); empty when the
    /// part is not asked for or `--only` names none of its cells, so E is not
    /// retrained for nothing.
    pub unseen: Vec<TrialSpec>,
}

impl EvalPlan {
    pub fn new(req: &EvalRequest) -> Result<Self, PlanError> {
        if req.ema_epochs.is_some() && req.trainer == Trainer::Candle {
            return Err(PlanError::EmaNeedsFast);
        }
        let parts = Part::parse_list(&req.parts)?;
        if req.trials == 0 || req.epochs == 0 {
            return Err(PlanError::NoTrials);
        }
        let only = req
            .only
            .iter()
            .map(|c| parse_cell(c))
            .collect::<Result<Vec<_>, _>>()?;
        // A cell the chosen parts do not hold would run nothing, silently.
        let unseen_cell = |(_, i, k): Cell| i == Inputs::ICV && k == MAIN_STRUCTURE;
        let standard_cells: Vec<Cell> = specs(&parts, 1, req.seed)
            .iter()
            .map(|s| (s.method, s.inputs, s.structure))
            .collect();
        for &c in &only {
            let held =
                standard_cells.contains(&c) || (parts.contains(&Part::Unseen) && unseen_cell(c));
            if !held {
                let (m, i, k) = c;
                return Err(PlanError::NotACell {
                    cell: format!("{}:{}:{k}", m.name(), i.name()),
                    parts: req.parts.clone(),
                });
            }
        }
        let wanted =
            |s: &TrialSpec| only.is_empty() || only.contains(&(s.method, s.inputs, s.structure));
        let standard: Vec<TrialSpec> = specs(&parts, req.trials, req.seed)
            .into_iter()
            .filter(wanted)
            .collect();
        let unseen: Vec<TrialSpec> = if parts.contains(&Part::Unseen) {
            unseen_specs(req.trials, req.seed)
                .into_iter()
                .filter(wanted)
                .collect()
        } else {
            Vec::new()
        };
        let training = GanTraining {
            epochs: req.epochs,
            ema_epochs: req.ema_epochs,
            improved: req.improved,
            wgan_clip: req.wgan_clip,
            wgan_clip_fan_in: req.wgan_clip_fan_in,
            lambda: req.lambda,
            ..GanTraining::paper()
        };
        training.check().map_err(PlanError::Training)?;
        if req.trainer == Trainer::Candle {
            let all: Vec<&TrialSpec> = standard.iter().chain(&unseen).collect();
            for s in all {
                if let Some(what) = training.candle_refuses(s.method) {
                    return Err(PlanError::CandleCannot {
                        method: s.method.title().into(),
                        what,
                    });
                }
            }
        }
        Ok(Self {
            parts,
            trainer: req.trainer,
            training,
            trials: req.trials,
            seed: req.seed,
            standard,
            unseen,
        })
    }

    /// The journal's header: what a resumed run must match (the models' PV-DM and E,
    /// the data set, the seed, the loop, the measurement grid E's digest does not
    /// cover, the critics' settings and the convergence criterion), and, only where they apply, the models' heads standing in for refitted
    /// ones and the moving average (a header without them names heads fitted per
    /// splitting and the paper's procedure, as every journal before them did).
    pub fn journal_header(
        &self,
        models: &ModelManifest,
        samples_sha256: &str,
        models_heads: bool,
    ) -> serde_json::Value {
        let sha = |f: &str| models.files.get(f).map(|f| f.sha256.clone());
        let mut header = serde_json::json!({
            "pvdm": sha(PVDM_FILE),
            "extractor": sha(EXTRACTOR_FILE),
            "dataset": samples_sha256,
            "seed": self.seed,
            "trainer": match self.trainer {
                Trainer::Fast => "fast",
                Trainer::Candle => "candle",
            },
            "map_cell_m": crate::measure::CELL_M,
            "map_stride_px": crate::measure::GRID_STRIDE_PX,
        });
        if models_heads {
            header["heads"] = serde_json::json!(sha(HEADS_FILE));
        }
        if let Some(h) = self.training.ema_epochs {
            header["ema_epochs"] = serde_json::json!(h);
        }
        // Journals before these were written trained WGAN on one critic step and
        // Adam and judged convergence by the majority class alone: they do not resume.
        header["critic"] = serde_json::json!({
            "wgan": self.training.wgan,
            "wgan_gp": self.training.wgan_gp,
            "clip": self.training.wgan_clip,
            "clip_fan_in": self.training.wgan_clip_fan_in,
        });
        header["convergence"] = serde_json::json!("0029");
        // The paper's weight is what every journal before the flag used.
        if self.training.lambda != GanTraining::paper().lambda {
            header["lambda"] = serde_json::json!(self.training.lambda);
        }
        if !self.training.improved.is_paper() {
            header["improved"] = serde_json::json!(self.training.improved);
        }
        header
    }
}

/// The unseen-areas part's trials: I+C+V at D (4) for every method, method-major.
pub fn unseen_specs(trials: usize, seed: u64) -> Vec<TrialSpec> {
    Method::ALL
        .iter()
        .flat_map(|&m| {
            (0..trials).map(move |t| TrialSpec {
                method: m,
                inputs: Inputs::ICV,
                structure: MAIN_STRUCTURE,
                seed: trial_seed(seed, m, Inputs::ICV, MAIN_STRUCTURE, t),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(parts: &str, only: &[&str]) -> EvalRequest {
        EvalRequest {
            parts: parts.into(),
            trials: 2,
            epochs: 3,
            only: only.iter().map(|s| s.to_string()).collect(),
            ema_epochs: None,
            improved: Improved::PAPER,
            wgan_clip: 0.01,
            wgan_clip_fan_in: false,
            lambda: 0.2,
            trainer: Trainer::Fast,
            seed: 7,
        }
    }

    #[test]
    fn cells_are_parsed_or_refused_by_name() {
        assert_eq!(
            parse_cell("baseline:I+C+V:1").unwrap(),
            (Method::Baseline, Inputs::ICV, 1)
        );
        assert_eq!(
            parse_cell(" cgan:V:4").unwrap(),
            (Method::Cgan, Inputs::V, 4)
        );
        for bad in ["baseline:I+C+V:5", "dnn:I:1", "baseline:I", "cgan:X:2"] {
            let e = parse_cell(bad).unwrap_err().to_string();
            assert!(e.contains(&format!("--only {bad:?}")), "{e}");
        }
    }

    #[test]
    fn the_plan_holds_the_parts_trials_and_only_the_cells_asked_for() {
        let p = EvalPlan::new(&request("results,unseen", &[])).unwrap();
        assert_eq!(p.standard, specs(&[Part::Results], 2, 7));
        assert_eq!(p.unseen, unseen_specs(2, 7));
        assert_eq!(p.unseen.len(), 2 * Method::ALL.len());
        assert_eq!(p.training.epochs, 3);
        let p = EvalPlan::new(&request("results,unseen", &["cgan:I+C+V:4"])).unwrap();
        assert!(
            p.standard
                .iter()
                .chain(&p.unseen)
                .all(|s| s.method == Method::Cgan)
        );
        assert_eq!((p.standard.len(), p.unseen.len()), (2, 2));
        // A standard-only cell leaves the unseen areas (and E's retraining) out.
        let p = EvalPlan::new(&request("results,unseen", &["baseline:V:4"])).unwrap();
        assert!(p.unseen.is_empty());
        assert!(
            EvalPlan::new(&request("results", &[]))
                .unwrap()
                .unseen
                .is_empty()
        );
    }

    #[test]
    fn contradictions_are_refused_before_any_work() {
        let e = EvalPlan::new(&request("results", &["cgan:I+C+V:2"])).unwrap_err();
        assert!(matches!(e, PlanError::NotACell { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("--only cgan:I+C+V:2: not a cell of --parts results"),
            "{e}"
        );
        let e = EvalPlan::new(&request("results,tables", &[])).unwrap_err();
        assert!(e.to_string().contains("unknown part \"tables\""), "{e}");
        let ema = EvalRequest {
            ema_epochs: Some(5.0),
            trainer: Trainer::Candle,
            ..request("results", &[])
        };
        assert!(matches!(EvalPlan::new(&ema), Err(PlanError::EmaNeedsFast)));
        let none = EvalRequest {
            trials: 0,
            ..request("results", &[])
        };
        assert!(matches!(EvalPlan::new(&none), Err(PlanError::NoTrials)));
    }

    #[test]
    fn the_header_names_heads_and_the_average_only_where_they_apply() {
        let models =
            ModelManifest::read(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models"))
                .unwrap();
        let p = EvalPlan::new(&request("results", &[])).unwrap();
        let h = p.journal_header(&models, "abc", false);
        assert_eq!(h["dataset"], "abc");
        assert_eq!(h["trainer"], "fast");
        assert_eq!(h["extractor"], models.files[EXTRACTOR_FILE].sha256);
        assert!(h.get("heads").is_none() && h.get("ema_epochs").is_none());
        let ema = EvalPlan::new(&EvalRequest {
            ema_epochs: Some(5.0),
            ..request("results", &[])
        })
        .unwrap();
        let h = ema.journal_header(&models, "abc", true);
        assert_eq!(h["heads"], models.files[HEADS_FILE].sha256);
        assert_eq!(h["ema_epochs"], 5.0);
    }
}
