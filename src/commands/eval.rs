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
    HeadsNote, Intro, group, intro_md, shown_trials, standard_md, summaries, unseen_md,
};
use mmcgan::eval::schedule::{self, Part, Progress, Trainer, Trials};
use mmcgan::train::gan::TrialResult;
use mmcgan::train::pipeline::Splitting;

use super::front::{FrontRequest, bar, code_version, front};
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
        improved: a.gan.improved(),
        wgan_clip: a.gan.wgan_clip,
        lambda: a.gan.lambda,
        wgan_clip_fan_in: a.gan.wgan_clip_fan_in,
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
        && !a.paper_inputs
        && mmcgan::train::front::models_heads_apply(
            &models,
            mmcgan::train::front::DataIdentity::of(&ds),
        );
    let mut header = plan.journal_header(&models, &ds.manifest.samples_sha256, models_heads);
    if a.paper_inputs {
        header["paper_inputs"] = serde_json::json!(true);
    }
    for key in ["heads", "ema_epochs", "paper_inputs"] {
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
    md.push_str(&intro_md(&Intro {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        code_version: code_version(),
        preset: ds.manifest.preset.clone(),
        seed: ds.manifest.seed,
        samples: ds.manifest.samples,
        heads: match (models_heads, models.language_heads.is_some()) {
            _ if a.paper_inputs => HeadsNote::PaperInputs,
            (true, _) => HeadsNote::Models,
            (false, true) => HeadsNote::Refitted,
            (false, false) => HeadsNote::None,
        },
        models: a.models.display().to_string(),
        trials: a.trials,
        training: *training,
    }));

    if !plan.standard.is_empty() {
        let f = on_all_cores(jobs, || {
            front(
                FrontRequest::reusing(
                    a.models.clone(),
                    Splitting::Standard,
                    a.seed,
                    None,
                    a.trainer == TrainerArg::Candle,
                    !a.refit_heads,
                    a.paper_inputs,
                ),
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
        // The figures of the trials the report shows in full, then the report.
        let (cgan, baseline) = shown_trials(&cells);
        if let Some(best) = cgan {
            plot::confusion(
                &a.out.join("confusion.png"),
                &format!("CGAN I+C+V (4), test, seed {}", best.seed),
                &protocol::row_normalised(&best.confusion),
            )?;
            curves(&a.out, "cgan", best)?;
            if let Some(base) = baseline {
                curves(&a.out, "baseline", base)?;
            }
        }
        md.push_str(&standard_md(
            &cells,
            parts.contains(&Part::Results),
            parts.contains(&Part::Structures),
            a.trials,
        ));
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
                        FrontRequest::reusing(
                            a.models.clone(),
                            Splitting::UnseenAreas,
                            a.seed,
                            Some(a.extractor_epochs),
                            a.trainer == TrainerArg::Candle,
                            !a.refit_heads,
                            a.paper_inputs,
                        ),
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
        md.push_str(&unseen_md(
            &cells,
            &sums,
            a.trials,
            (
                e_part["valid_acc"].as_f64().unwrap_or(f64::NAN),
                e_part["test_acc"].as_f64().unwrap_or(f64::NAN),
            ),
        ));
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
