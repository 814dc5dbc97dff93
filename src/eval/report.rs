//! The protocol's report: the trials grouped by configuration, the paper's tables
//! (`tab:results`, `tab:results2`, the confusion matrix) laid out on our results as
//! Markdown, and its comparisons with Welch's t.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::domain::class::{binarised, binary_accuracy};
use crate::eval::protocol::{self, CellSummary, cell, summarise, welch_t};
use crate::model::discriminator::{GanTraining, Inputs, Method, Optimizer};
use crate::train::gan::TrialResult;

/// The trials of each configuration (method, inputs, structure).
pub type Cells = BTreeMap<(Method, Inputs, usize), Vec<TrialResult>>;

/// The trials grouped by configuration.
pub fn group(results: Vec<TrialResult>) -> Cells {
    let mut cells = Cells::new();
    for r in results {
        cells
            .entry((r.method, r.inputs, r.structure))
            .or_default()
            .push(r);
    }
    cells
}

/// The protocol's summary of every configuration.
pub fn summaries(cells: &Cells, splitting: &str) -> Vec<CellSummary> {
    cells
        .values()
        .filter_map(|v| summarise(splitting, &v.iter().collect::<Vec<_>>()))
        .collect()
}

/// The protocol's summary of one configuration, if the run has it.
pub fn summary(
    cells: &Cells,
    key: (Method, Inputs, usize),
    splitting: &str,
) -> Option<CellSummary> {
    let trials: Vec<&TrialResult> = cells.get(&key)?.iter().collect();
    summarise(splitting, &trials)
}

/// The trial with the best validation accuracy of a configuration (first on ties).
pub fn best_by_valid(trials: &[TrialResult]) -> Option<&TrialResult> {
    protocol::best_by_valid(&trials.iter().collect::<Vec<_>>())
}

/// " (n=k)" when a configuration has fewer trials than asked (a partial run).
pub fn count_note(c: &CellSummary, expected: usize) -> String {
    if c.trials < expected {
        format!(" (n={})", c.trials)
    } else {
        String::new()
    }
}

/// `tab:results`: valid and test per method and inputs at structure (4), as Markdown.
pub fn results_table(cells: &Cells, splitting: &str, expected: usize) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| Method | I valid | I test | I+C valid | I+C test | V valid | V test | I+C+V valid | I+C+V test |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for m in Method::ALL {
        let _ = write!(s, "| {} |", m.title());
        for i in Inputs::ALL {
            match summary(cells, (m, i, 4), splitting) {
                Some(c) => {
                    let _ = write!(
                        s,
                        " {} | {}{} |",
                        cell(c.valid_mean, c.valid_sd, c.not_converged),
                        cell(c.test_mean, c.test_sd, c.not_converged),
                        count_note(&c, expected)
                    );
                }
                None => {
                    let _ = write!(s, " - | - |");
                }
            }
        }
        let _ = writeln!(s);
    }
    s
}

/// `tab:results2`: test per method and structure on I+C+V, the maximum over the
/// trials then the mean, as Markdown.
pub fn structures_table(cells: &Cells, splitting: &str, expected: usize) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| Method | (1) max | (2) max | (3) max | (4) max | (1) mean | (2) mean | (3) mean | (4) mean |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for m in Method::ALL {
        let _ = write!(s, "| {} |", m.title());
        let sums: Vec<Option<CellSummary>> = (1..=4)
            .map(|k| summary(cells, (m, Inputs::ICV, k), splitting))
            .collect();
        for c in &sums {
            let _ = match c {
                Some(c) => write!(s, " {:.1} |", 100.0 * c.test_max),
                None => write!(s, " - |"),
            };
        }
        for c in &sums {
            let _ = match c {
                Some(c) => write!(
                    s,
                    " {}{} |",
                    cell(c.test_mean, c.test_sd, c.not_converged),
                    count_note(c, expected)
                ),
                None => write!(s, " - |"),
            };
        }
        let _ = writeln!(s);
    }
    s
}

/// The unseen-areas table: one row per method (I+C+V, D (4)), valid and test means
/// with their not-converged notes, the test maximum and the binarised test figures.
pub fn unseen_table(sums: &[CellSummary], expected: usize) -> String {
    let mut t = String::from(
        "| Method | valid | test | test max | binarised test, by the sum (by the top class) |\n|---|---|---|---|---|\n",
    );
    for s in sums {
        let _ = writeln!(
            t,
            "| {} | {} | {}{} | {:.1} | {} |",
            s.method.title(),
            cell(s.valid_mean, s.valid_sd, s.not_converged),
            cell(s.test_mean, s.test_sd, s.not_converged),
            count_note(s, expected),
            100.0 * s.test_max,
            binarised_pair(s.test_binarised_sum_mean, s.test_binarised_mean)
        );
    }
    t
}

/// A row-normalised confusion matrix (percent) as Markdown.
pub fn confusion_table(pct: &[[f64; 4]; 4]) -> String {
    let mut s = String::from("| true \\ predicted | A1 | A2 | A3 | A4 |\n|---|---|---|---|---|\n");
    for (i, row) in pct.iter().enumerate() {
        let _ = writeln!(
            s,
            "| A{} | {:.0} | {:.0} | {:.0} | {:.0} |",
            i + 1,
            row[0],
            row[1],
            row[2],
            row[3]
        );
    }
    s
}

/// The paper's comparisons at structure (4) with Welch's t over the converged
/// trials: each GAN variant against the baseline on I+C+V, and I+C+V against each
/// single modality.
pub fn comparisons(cells: &Cells, splitting: &str) -> String {
    let tests = |m, i| -> Option<Vec<f64>> {
        cells.get(&(m, i, 4)).map(|v| {
            // Only trials that learnt: a cell where none did has nothing to compare
            // (its table entry falls back to all trials, flagged, but a t over
            // majority-class answers would read as a finding).
            v.iter()
                .filter(|t| t.converged())
                .map(|t| t.test_acc)
                .collect()
        })
    };
    let mut s = String::new();
    let mut line = |name: String, a: Option<Vec<f64>>, b: Option<Vec<f64>>| {
        // Cells this run did not have (another --parts or --only) are not mentioned.
        let (Some(a), Some(b)) = (a, b) else {
            return;
        };
        // A t statistic needs two converged trials and a spread on both sides.
        if a.len() < 2 || b.len() < 2 {
            let _ = writeln!(
                s,
                "- {name}: not compared ({} vs {} converged trials)",
                a.len(),
                b.len()
            );
            return;
        }
        let (ma, _) = protocol::mean_sd(&a);
        let (mb, _) = protocol::mean_sd(&b);
        let t = welch_t(&a, &b);
        let t = match (t.is_finite(), protocol::welch_interval(&a, &b)) {
            (true, Some((_, lo, hi))) => format!(
                "95 % interval {:+.1} to {:+.1}, Welch t = {t:.2}",
                100.0 * lo,
                100.0 * hi
            ),
            _ => "no spread for a t".to_string(),
        };
        let _ = writeln!(
            s,
            "- {name}: {:+.1} points ({t}, {} vs {} converged trials)",
            100.0 * (ma - mb),
            a.len(),
            b.len()
        );
    };
    for m in [Method::Gan, Method::Cgan, Method::Wgan, Method::WganGp] {
        line(
            format!("{} against Baseline, I+C+V test ({splitting})", m.title()),
            tests(m, Inputs::ICV),
            tests(Method::Baseline, Inputs::ICV),
        );
    }
    for m in Method::ALL {
        for other in [Inputs::I, Inputs::IC, Inputs::V] {
            line(
                format!("{}: I+C+V against {}, test", m.title(), other.name()),
                tests(m, Inputs::ICV),
                tests(m, other),
            );
        }
    }
    s
}

/// A binarised accuracy as the paper decides it (the sum), with the top class's side in
/// brackets; records made before the sum was kept show the latter alone.
pub fn binarised_pair(sum: Option<f64>, top: f64) -> String {
    match sum {
        Some(v) => format!("{:.1} ({:.1})", 100.0 * v, 100.0 * top),
        None => format!(
            "({:.1}, by the top class; the sum was not recorded)",
            100.0 * top
        ),
    }
}

/// How the report's models read the sentences.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadsNote {
    /// The models' own language heads stand in for refitted ones.
    Models,
    /// Language heads fitted on each splitting's training split.
    Refitted,
    /// No language heads.
    None,
    /// The paper's x_real (`--paper-inputs`): the models' PV-DM and E alone.
    PaperInputs,
}

/// What the report's opening says about the run.
#[derive(Debug, Clone)]
pub struct Intro {
    pub command: String,
    pub code_version: String,
    pub preset: String,
    pub seed: u64,
    pub samples: usize,
    pub heads: HeadsNote,
    /// The model directory, as given.
    pub models: String,
    pub trials: usize,
    pub training: GanTraining,
}

/// The report's title and its two opening paragraphs: the run, and how a trial is
/// counted.
pub fn intro_md(i: &Intro) -> String {
    let mut md = String::new();
    let t = &i.training;
    let _ = writeln!(
        md,
        "# MMC-GAN evaluation report\n\nCommand: `{}`\n\nCode: {}. Data set: preset {}, seed {}, {} samples. Models (PV-DM, E{}): {}. {} trials per configuration, {} epochs of G and D, Adam lr {} (beta {} / {}), lambda {}, batch {}{}.\n",
        i.command,
        i.code_version,
        i.preset,
        i.seed,
        i.samples,
        match i.heads {
            HeadsNote::Models => ", language heads",
            HeadsNote::Refitted => "; language heads fitted on each splitting's training split",
            HeadsNote::None => "",
            HeadsNote::PaperInputs => {
                "; the paper's x_real: PV-DM's vectors and E's features, no language heads, map features or rule factors"
            }
        },
        i.models,
        i.trials,
        t.epochs,
        t.lr,
        t.beta1,
        t.beta2,
        t.lambda,
        t.batch,
        match t.ema_epochs {
            Some(h) => format!(
                "; D judged and kept as the moving average of its weights over about {h} epochs"
            ),
            None => String::new(),
        }
    );
    let _ = writeln!(md, "{}\n", critics_md(t));
    let _ = writeln!(
        md,
        "Each trial reports the test accuracy at its epoch of best validation accuracy (among epochs tied at that accuracy, the one of lowest validation NLL). Means and sample standard deviations are over the trials that converged; `*(k)` marks a configuration where k trials did not (docs/decisions/0029): a non-finite loss; a best validation accuracy less than {:.0} points above always answering the validation set's most frequent class; for the adversarial methods, G's output spread at the kept epoch under {} of the real rows'; for GAN and CGAN, D telling more than {:.0} % of real and fake rows apart at the kept epoch.\n",
        100.0 * crate::train::gan::CONVERGED_MARGIN,
        crate::train::gan::MIN_FAKE_SPREAD,
        100.0 * crate::train::gan::MAX_SOURCE_ACC,
    );
    md
}

/// How the Wasserstein methods and the semi-supervised options trained, in a
/// sentence.
fn critics_md(t: &GanTraining) -> String {
    let opt = |o: Optimizer| match o {
        Optimizer::Adam { lr, beta1, beta2 } => format!("Adam lr {lr} (beta {beta1} / {beta2})"),
        Optimizer::RmsProp { lr, alpha } => format!("RMSProp lr {lr} (decay {alpha})"),
    };
    let clip = if t.wgan_clip_fan_in {
        format!("{} / sqrt(fan-in)", t.wgan_clip)
    } else {
        format!("{}", t.wgan_clip)
    };
    let mut s = format!(
        "WGAN: {} critic steps per G step, {}, the critic clipped to +-{clip}. WGAN-GP: {} critic steps, {}, penalty weight {}.",
        t.wgan.critic_steps,
        opt(t.wgan.optimizer),
        t.wgan_gp.critic_steps,
        opt(t.wgan_gp.optimizer),
        t.wgan_gp.gp_weight
    );
    let i = t.improved;
    if !i.is_paper() {
        let mut on = Vec::new();
        if i.k_plus_one {
            on.push("fake as a fifth class".to_string());
        }
        if i.feature_matching {
            on.push("feature matching for G".to_string());
        }
        if i.real_label != 1.0 {
            on.push(format!("real rows' target {}", i.real_label));
        }
        s.push_str(&format!(" GAN and CGAN: {}.", on.join(", ")));
    }
    s
}

/// The trials the standard split's report shows in full (confusion matrix, learning
/// curves): the CGAN I+C+V (4) trial of best validation accuracy and, beside it, the
/// baseline's; none without the CGAN cell.
pub fn shown_trials(cells: &Cells) -> (Option<&TrialResult>, Option<&TrialResult>) {
    let best = |m| {
        cells
            .get(&(m, Inputs::ICV, 4))
            .and_then(|v| best_by_valid(v))
    };
    match best(Method::Cgan) {
        Some(c) => (Some(c), best(Method::Baseline)),
        None => (None, None),
    }
}

/// The standard split's sections: `tab:results` and `tab:results2` where asked for,
/// the confusion matrix, the binarised accuracies and the learning curves of
/// [`shown_trials`] (whose figures the caller draws as `confusion.png`,
/// `cgan-*.png` and `baseline-*.png`), and the comparisons.
pub fn standard_md(cells: &Cells, results: bool, structures: bool, expected: usize) -> String {
    let mut md = String::new();
    if results {
        let _ = writeln!(
            md,
            "## tab:results: mean valid / test accuracy [%], D structure (4)\n\n{}",
            results_table(cells, "standard", expected)
        );
    }
    if structures {
        let _ = writeln!(
            md,
            "## tab:results2: test accuracy [%] per D structure, I+C+V\n\nMaximum over the trials (the paper's statistic; an optimistic one, since it picks by test), then the protocol's mean.\n\n{}",
            structures_table(cells, "standard", expected)
        );
    }
    if let (Some(best), baseline) = shown_trials(cells) {
        let pct = protocol::row_normalised(&best.confusion);
        let _ = writeln!(
            md,
            "## tab:conf: confusion matrix of the test set [%], CGAN I+C+V (4)\n\nThe trial with the best validation accuracy (selected on validation, not test): valid {:.1} %, test {:.1} %, at epoch {}.\n\n{}\n![confusion](confusion.png)\n\n## Binarised accuracy (A1+A2 against A3+A4), test\n\nDecided as the paper ranks areas, by p(A1)+p(A2) against p(A3)+p(A4); in brackets, by the side of the most likely class alone.\n\n- that model: {} %",
            100.0 * best.valid_acc,
            100.0 * best.test_acc,
            best.best_epoch,
            confusion_table(&pct),
            binarised_pair(
                best.binary.as_ref().map(binary_accuracy),
                binarised(&best.confusion)
            )
        );
        for structure in 1..=5 {
            for m in Method::ALL {
                if let Some(c) = summary(cells, (m, Inputs::ICV, structure), "standard") {
                    let _ = writeln!(
                        md,
                        "- {} I+C+V ({structure}), mean over trials: {} %",
                        m.title(),
                        binarised_pair(c.test_binarised_sum_mean, c.test_binarised_mean)
                    );
                }
            }
        }
        let _ = writeln!(
            md,
            "\n## Learning curves\n\n![cgan losses](cgan-losses.png)\n![cgan accuracy](cgan-accuracy.png)\n"
        );
        if baseline.is_some() {
            let _ = writeln!(
                md,
                "![baseline losses](baseline-losses.png)\n![baseline accuracy](baseline-accuracy.png)\n"
            );
        }
    }
    let _ = writeln!(md, "## Comparisons\n\n{}", comparisons(cells, "standard"));
    md
}

/// The unseen-areas section: its table, E's own accuracies on that split (valid,
/// test) and the comparisons against the baseline.
pub fn unseen_md(
    cells: &Cells,
    sums: &[CellSummary],
    expected: usize,
    (e_valid, e_test): (f64, f64),
) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## Unseen areas: I+C+V, D structure (4)\n\nValidation and test areas never occur in training; E retrained on this split's training set (valid {:.1} %, test {:.1} %).\n\n{}\n{}",
        100.0 * e_valid,
        100.0 * e_test,
        unseen_table(sums, expected),
        comparisons(cells, "unseen-areas")
            .lines()
            .filter(|l| l.contains("against Baseline"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(
        method: Method,
        inputs: Inputs,
        structure: usize,
        seed: u64,
        test: f64,
    ) -> TrialResult {
        TrialResult {
            method,
            inputs,
            structure,
            seed,
            epochs: Vec::new(),
            best_epoch: 1,
            valid_acc: test + 0.01,
            test_acc: test,
            confusion: [[5, 0, 0, 0], [0, 5, 0, 0], [0, 0, 5, 0], [0, 0, 0, 5]],
            binary: None,
            failure: None,
            seconds: 1.0,
        }
    }

    fn cells() -> Cells {
        let mut v = Vec::new();
        for (seed, (b, c)) in [(0.80, 0.70), (0.82, 0.72), (0.78, 0.74)]
            .into_iter()
            .enumerate()
        {
            v.push(trial(Method::Baseline, Inputs::ICV, 4, seed as u64, b));
            v.push(trial(Method::Cgan, Inputs::ICV, 4, seed as u64, c));
        }
        // One trial only: a partial cell.
        v.push(trial(Method::Baseline, Inputs::I, 4, 0, 0.5));
        group(v)
    }

    #[test]
    fn the_results_table_has_a_row_per_method_and_marks_partial_cells() {
        let t = results_table(&cells(), "standard", 3);
        let rows: Vec<&str> = t.lines().collect();
        assert_eq!(rows.len(), 2 + Method::ALL.len(), "{t}");
        let baseline = rows.iter().find(|r| r.starts_with("| Baseline")).unwrap();
        // I: one trial of three asked, so flagged; I+C and V: not run.
        assert!(baseline.contains("50.0 ± 0.0 (n=1)"), "{baseline}");
        assert!(baseline.contains("| - | - |"), "{baseline}");
        // I+C+V: the mean of 80, 82 and 78 with its sample sd.
        assert!(baseline.contains("80.0 ± 2.0 |"), "{baseline}");
        let wgan = rows.iter().find(|r| r.starts_with("| WGAN")).unwrap();
        assert_eq!(wgan.matches(" - |").count(), 8, "{wgan}");
    }

    #[test]
    fn comparisons_give_the_difference_and_welch_t_of_converged_trials() {
        let c = comparisons(&cells(), "standard");
        let line = c
            .lines()
            .find(|l| l.starts_with("- CGAN against Baseline"))
            .unwrap_or_else(|| panic!("{c}"));
        assert!(line.contains("-8.0 points"), "{line}");
        assert!(line.contains("Welch t = -4.90"), "{line}");
        // Baseline I+C+V against I: a single I trial has no spread to compare.
        assert!(
            c.contains("- Baseline: I+C+V against I, test: not compared (3 vs 1 converged trials)"),
            "{c}"
        );
        // Configurations the run did not have are not mentioned.
        assert!(!c.contains("WGAN against"), "{c}");
    }

    #[test]
    fn the_structures_table_takes_the_max_and_the_mean() {
        let t = structures_table(&cells(), "standard", 3);
        let cgan = t.lines().find(|r| r.starts_with("| CGAN")).unwrap();
        // (1)-(3) not run; (4): max 74.0, mean 72.0 ± 2.0.
        assert!(cgan.contains("| - | - | - | 74.0 |"), "{cgan}");
        assert!(cgan.ends_with("72.0 ± 2.0 |"), "{cgan}");
        assert_eq!(binarised_pair(Some(0.91), 0.902), "91.0 (90.2)");
    }

    #[test]
    fn the_report_sections_show_the_chosen_trials_and_the_asked_tables() {
        let c = cells();
        let (cgan, base) = shown_trials(&c);
        // The CGAN and baseline trials of best validation accuracy (seeds 2 and 1).
        assert_eq!((cgan.unwrap().seed, base.unwrap().seed), (2, 1));
        let md = standard_md(&c, true, false, 3);
        assert!(md.contains("## tab:results:"), "{md}");
        assert!(!md.contains("## tab:results2"), "{md}");
        assert!(md.contains("![confusion](confusion.png)"), "{md}");
        assert!(
            md.contains("![baseline losses](baseline-losses.png)"),
            "{md}"
        );
        assert!(md.contains("## Comparisons"), "{md}");
        // Without the CGAN cell there is no confusion matrix nor figures to show.
        let mut no_cgan = c.clone();
        no_cgan.remove(&(Method::Cgan, Inputs::ICV, 4));
        assert_eq!(shown_trials(&no_cgan), (None, None));
        assert!(!standard_md(&no_cgan, true, true, 3).contains("confusion.png"));
        let sums = summaries(&c, "standard");
        let u = unseen_md(&c, &sums, 3, (0.5, 0.25));
        assert!(u.contains("(valid 50.0 %, test 25.0 %)"), "{u}");
        assert!(u.contains("| CGAN |"), "{u}");
        let i = intro_md(&Intro {
            command: "mmcgan eval".into(),
            code_version: "0.1.0".into(),
            preset: "paper".into(),
            seed: 3,
            samples: 100,
            heads: HeadsNote::Models,
            models: "models".into(),
            trials: 10,
            training: GanTraining::paper(),
        });
        assert!(i.starts_with("# MMC-GAN evaluation report"), "{i}");
        assert!(
            i.contains("Models (PV-DM, E, language heads): models. 10 trials"),
            "{i}"
        );
        assert!(!i.contains("moving average"), "{i}");
    }
}
