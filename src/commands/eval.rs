//! `mmcgan eval`: the paper's protocol (ten trials per configuration, test accuracy at
//! the best validation epoch, mean and sample sd, non-converged trials counted) and
//! its tables on our data, as Markdown, JSON and PNG.

use std::fmt::Write as _;

use anyhow::{Context, bail};

use mmcgan::dataset::format::Dataset;
use mmcgan::eval::journal::Journal;
use mmcgan::eval::plan::{EvalPlan, EvalRequest};
use mmcgan::eval::plot;
use mmcgan::eval::protocol;
use mmcgan::eval::report::{
    best_by_valid, binarised_pair, comparisons, confusion_table, group, results_table,
    structures_table, summaries, summary, unseen_table,
};
use mmcgan::eval::schedule::{self, Part, Progress, Trainer, Trials};
use mmcgan::model::discriminator::{Inputs, Method};
use mmcgan::train::gan::TrialResult;
use mmcgan::train::pipeline::Splitting;

use super::front::{FrontRequest, Variant, bar, code_version, front};
use crate::cli::EvalArgs;
use crate::cli::TrainerArg;

/// Runs `t` on `jobs` workers with a progress bar labelled `label` (its message
/// carries the time left).
fn run_trials(
    t: &Trials,
    journal: &Journal,
    jobs: usize,
    label: &'static str,
    quiet: bool,
) -> anyhow::Result<Vec<TrialResult>> {
    let todo = t.todo(journal);
    let b = bar(todo as u64, label, quiet);
    // indicatif's own `{eta}` counts trials as equal.
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{msg} [{elapsed_precise}] {wide_bar} {pos}/{len}")
    {
        b.set_style(style);
    }
    let progress = |p: Progress| {
        b.set_message(format!("{label}, about {:.1} min left", p.left_s / 60.0));
        if b.is_hidden() && !quiet && (p.done.is_multiple_of(10) || p.done == p.todo) {
            eprintln!(
                "{label}: {}/{} trials, {:.1} min so far, about {:.1} min left",
                p.done,
                p.todo,
                p.spent_s / 60.0,
                p.left_s / 60.0
            );
        }
        b.inc(1);
    };
    let results = schedule::run_trials(t, journal, jobs, &progress)?;
    b.finish_and_clear();
    Ok(results)
}

fn curves(dir: &std::path::Path, name: &str, t: &TrialResult) -> anyhow::Result<()> {
    let col = |f: &dyn Fn(&mmcgan::train::gan::EpochRecord) -> f64| -> Vec<f64> {
        t.epochs.iter().map(f).collect()
    };
    let title = format!(
        "{} {} ({}) seed {}: losses",
        t.method.title(),
        t.inputs.name(),
        t.structure,
        t.seed
    );
    let (jd, jg, jc) = (col(&|e| e.j_d), col(&|e| e.j_g), col(&|e| e.j_c));
    let mut series: Vec<(&str, &[f64])> = vec![("J_D", &jd), ("J_C", &jc)];
    if t.method.adversarial() {
        series.push(("J_G", &jg));
    }
    plot::line_chart(&dir.join(format!("{name}-losses.png")), &title, &series)?;
    let (tr, va, te) = (
        col(&|e| e.train_acc),
        col(&|e| e.valid_acc),
        col(&|e| e.test_acc),
    );
    let title = format!(
        "{} {} ({}) seed {}: accuracy",
        t.method.title(),
        t.inputs.name(),
        t.structure,
        t.seed
    );
    plot::line_chart(
        &dir.join(format!("{name}-accuracy.png")),
        &title,
        &[("train", &tr), ("valid", &va), ("test", &te)],
    )?;
    Ok(())
}

/// Runs `f` on a rayon pool of `jobs` threads. The trials run side by side on one
/// thread each (`RAYON_NUM_THREADS=1`, src/main.rs), so the global pool has one
/// thread; E's training and the features run before the trials, alone, and on that
/// pool they left every other core idle (the unseen-areas E: 149 s on one thread).
fn on_all_cores<T: Send>(jobs: usize, f: impl FnOnce() -> T + Send) -> anyhow::Result<T> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .context("starting the thread pool for E and the features")?;
    Ok(pool.install(f))
}

pub fn run(a: EvalArgs) -> anyhow::Result<()> {
    let plan = EvalPlan::new(&EvalRequest {
        parts: a.parts.clone(),
        trials: a.trials,
        epochs: a.epochs,
        only: a.only.clone(),
        ema_epochs: a.ema_epochs,
        trainer: match a.trainer {
            TrainerArg::Fast => Trainer::Fast,
            TrainerArg::Candle => Trainer::Candle,
        },
        seed: a.seed,
    })?;
    let (parts, trainer, training) = (&plan.parts, plan.trainer, &plan.training);
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let ds = Dataset::open(&a.data)
        .with_context(|| format!("reading the data set {}", a.data.display()))?;
    ds.check_images()?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let start = std::time::Instant::now();
    let mut md = String::new();
    let mut json = serde_json::Map::new();
    let models = mmcgan::model::predictor::ModelManifest::read(&a.models)
        .with_context(|| format!("reading the models in {}", a.models.display()))?;
    // Every trial measures the map features and trains D afresh with this build, but
    // E is frozen: an E that learnt from plane features measured on another grid
    // would be fed inputs it never saw.
    if models.extractor.config.plane_features
        && let Err(otherwise) = models.measured_as_this_build()
    {
        bail!(
            "the extractor in {} was trained on plane features {otherwise}; train it again with this build before evaluating (mmcgan train --reuse {} --retrain-extractor keeps its PV-DM)",
            a.models.display(),
            a.models.display()
        );
    }
    // Only when the models' heads stand in for refitted ones (see the header).
    let models_heads = !a.refit_heads
        && mmcgan::train::front::models_heads_apply(
            &models,
            mmcgan::train::front::DataIdentity::of(&ds),
        );
    let header = plan.journal_header(&models, &ds.manifest.samples_sha256, models_heads);
    for key in ["heads", "ema_epochs"] {
        if let Some(v) = header.get(key) {
            json.insert(key.into(), v.clone());
        }
    }
    let journal = Journal::open(&a.out, a.resume, &header)?;
    for line in &journal.skipped_lines {
        eprintln!(
            "{}: line {line} is not JSON, ignored",
            journal.path().display()
        );
    }
    if journal.resumed {
        eprintln!(
            "resuming: {} finished trials in {}",
            journal.done.len(),
            journal.path().display()
        );
    }
    let _ = writeln!(
        md,
        "# MMC-GAN evaluation report\n\nCommand: `{}`\n\nCode: {}. Data set: preset {}, seed {}, {} samples. Models (PV-DM, E{}): {}. {} trials per configuration, {} epochs of G and D, Adam lr {} (beta {} / {}), lambda {}, batch {}{}.\n",
        std::env::args().collect::<Vec<_>>().join(" "),
        code_version(),
        ds.manifest.preset,
        ds.manifest.seed,
        ds.manifest.samples,
        match (models_heads, models.language_heads.is_some()) {
            (true, _) => ", language heads",
            (false, true) => "; language heads fitted on each splitting's training split",
            (false, false) => "",
        },
        a.models.display(),
        a.trials,
        a.epochs,
        training.lr,
        training.beta1,
        training.beta2,
        training.lambda,
        training.batch,
        match training.ema_epochs {
            Some(h) => format!(
                "; D judged and kept as the moving average of its weights over about {h} epochs"
            ),
            None => String::new(),
        }
    );
    let _ = writeln!(
        md,
        "Each trial reports the test accuracy at its epoch of best validation accuracy (among epochs tied at that accuracy, the one of lowest validation NLL). Means and sample standard deviations are over the trials that converged; `*(k)` marks a configuration where k trials did not: a non-finite loss, or a best validation accuracy no better than always answering the validation set's most frequent class.\n"
    );

    if !plan.standard.is_empty() {
        let f = on_all_cores(jobs, || {
            front(
                FrontRequest {
                    splitting: Splitting::Standard,
                    seed: a.seed,
                    corpus_sentences: 0,
                    extractor_epochs: 0,
                    reuse: Some(a.models.clone()),
                    retrain_extractor: false,
                    variant: Variant {
                        candle_extractor: a.trainer == TrainerArg::Candle,
                        models_heads: !a.refit_heads,
                        ..Variant::paper()
                    },
                },
                &ds,
                a.quiet,
            )
        })??;
        let _ = writeln!(
            md,
            "Extractor alone (standard split): valid {:.1} %, test {:.1} % (epoch {}).\n",
            100.0 * f.extractor_part.valid_acc,
            100.0 * f.extractor_part.test_acc,
            f.extractor_part.best_epoch
        );
        let trials = Trials {
            specs: &plan.standard,
            splitting: "standard",
            training,
            features: Some(&f.features),
            trainer,
            report_only: a.report_only,
        };
        let results = run_trials(&trials, &journal, jobs, "standard split", a.quiet)?;
        let cells = group(results);
        let sums = summaries(&cells, "standard");
        json.insert("standard".into(), serde_json::to_value(&sums)?);
        if parts.contains(&Part::Results) {
            let _ = writeln!(
                md,
                "## tab:results: mean valid / test accuracy [%], D structure (4)\n\n{}",
                results_table(&cells, "standard", a.trials)
            );
        }
        if parts.contains(&Part::Structures) {
            let _ = writeln!(
                md,
                "## tab:results2: test accuracy [%] per D structure, I+C+V\n\nMaximum over the trials (the paper's statistic; an optimistic one, since it picks by test), then the protocol's mean.\n\n{}",
                structures_table(&cells, "standard", a.trials)
            );
        }
        if let Some(best) = cells
            .get(&(Method::Cgan, Inputs::ICV, 4))
            .and_then(|v| best_by_valid(v))
        {
            let pct = protocol::row_normalised(&best.confusion);
            plot::confusion(
                &a.out.join("confusion.png"),
                &format!("CGAN I+C+V (4), test, seed {}", best.seed),
                &pct,
            )?;
            curves(&a.out, "cgan", best)?;
            let _ = writeln!(
                md,
                "## tab:conf: confusion matrix of the test set [%], CGAN I+C+V (4)\n\nThe trial with the best validation accuracy (selected on validation, not test): valid {:.1} %, test {:.1} %, at epoch {}.\n\n{}\n![confusion](confusion.png)\n\n## Binarised accuracy (A1+A2 against A3+A4), test\n\nDecided as the paper ranks areas, by p(A1)+p(A2) against p(A3)+p(A4); in brackets, by the side of the most likely class alone.\n\n- that model: {} %",
                100.0 * best.valid_acc,
                100.0 * best.test_acc,
                best.best_epoch,
                confusion_table(&pct),
                binarised_pair(
                    best.binary
                        .as_ref()
                        .map(mmcgan::domain::class::binary_accuracy),
                    mmcgan::domain::class::binarised(&best.confusion)
                )
            );
            for structure in 1..=5 {
                for m in Method::ALL {
                    if let Some(c) = summary(&cells, (m, Inputs::ICV, structure), "standard") {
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
            if let Some(base) = cells
                .get(&(Method::Baseline, Inputs::ICV, 4))
                .and_then(|v| best_by_valid(v))
            {
                curves(&a.out, "baseline", base)?;
                let _ = writeln!(
                    md,
                    "![baseline losses](baseline-losses.png)\n![baseline accuracy](baseline-accuracy.png)\n"
                );
            }
        }
        let _ = writeln!(md, "## Comparisons\n\n{}", comparisons(&cells, "standard"));
    }

    let unseen_started = journal.extractors.contains_key("unseen-areas");
    let run_unseen = !plan.unseen.is_empty();
    if run_unseen && a.report_only && !unseen_started {
        let _ = writeln!(md, "## Unseen areas\n\nNot run yet.\n");
    } else if run_unseen {
        // E is trained again on the unseen-areas training split: the shipped E saw
        // every area in training, so its x_v would leak the held-out areas.
        let specs = &plan.unseen;
        let known = journal.extractors.get("unseen-areas").cloned();
        let (features, e_part) = match known {
            Some(part)
                if a.report_only
                    || journal.missing("unseen-areas", training.epochs, specs) == 0 =>
            {
                (None, part)
            }
            None if a.report_only => {
                let _ = writeln!(
                    md,
                    "## Unseen areas

Not run yet.
"
                );
                (None, serde_json::Value::Null)
            }
            _ => {
                let f = on_all_cores(jobs, || {
                    front(
                        FrontRequest {
                            splitting: Splitting::UnseenAreas,
                            seed: a.seed,
                            corpus_sentences: 0,
                            extractor_epochs: a.extractor_epochs,
                            reuse: Some(a.models.clone()),
                            retrain_extractor: true,
                            variant: Variant {
                                candle_extractor: a.trainer == TrainerArg::Candle,
                                models_heads: !a.refit_heads,
                                ..Variant::paper()
                            },
                        },
                        &ds,
                        a.quiet,
                    )
                })??;
                let part = serde_json::to_value(&f.extractor_part)?;
                journal.append_extractor("unseen-areas", &part)?;
                (Some(f.features), part)
            }
        };
        let trials = Trials {
            specs,
            splitting: "unseen-areas",
            training,
            features: features.as_ref(),
            trainer,
            report_only: a.report_only,
        };
        let results = run_trials(&trials, &journal, jobs, "unseen areas", a.quiet)?;
        let cells = group(results);
        let sums = summaries(&cells, "unseen-areas");
        json.insert("unseen-areas".into(), serde_json::to_value(&sums)?);
        let t = unseen_table(&sums, a.trials);
        let _ = writeln!(
            md,
            "## Unseen areas: I+C+V, D structure (4)\n\nValidation and test areas never occur in training; E retrained on this split's training set (valid {:.1} %, test {:.1} %).\n\n{t}\n{}",
            100.0 * e_part["valid_acc"].as_f64().unwrap_or(f64::NAN),
            100.0 * e_part["test_acc"].as_f64().unwrap_or(f64::NAN),
            comparisons(&cells, "unseen-areas")
                .lines()
                .filter(|l| l.contains("against Baseline"))
                .collect::<Vec<_>>()
                .join("\n")
        );
    }
    let _ = writeln!(md, "\nWall time: {:.0} s.", start.elapsed().as_secs_f64());
    std::fs::write(a.out.join("report.md"), &md)?;
    std::fs::write(
        a.out.join("report.json"),
        serde_json::to_string_pretty(&serde_json::Value::Object(json))? + "\n",
    )?;
    println!("{md}");
    eprintln!("wrote {}", a.out.join("report.md").display());
    Ok(())
}
