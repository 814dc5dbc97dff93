//! The training pipeline the verbs share: PV-DM and E trained (or reused) and x_real
//! of every sample ([`front`]), the paper-departing options ([`Variant`]), the seeds
//! of each part, calibration into a model directory, and progress and version
//! helpers. `train`, `eval` and `calibrate` each use it; no verb imports another.

use std::path::Path;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

use mmcgan::dataset::format::Dataset;
use mmcgan::domain::furniture::FurnitureKind;
use mmcgan::eval::calibration;
use mmcgan::model::calibration::{Calibration, softmax_t};
use mmcgan::model::extractor::{ExtractorConfig, ExtractorTarget, ExtractorTraining, VisualInput};
use mmcgan::model::gan::{Inputs, Method};
use mmcgan::model::heads::LanguageHeads;
use mmcgan::model::predictor::{
    DatasetRef, EXTRACTOR_FILE, ExtractorPart, HEADS_FILE, HeadsPart, ModelManifest, PVDM_FILE,
    PvdmPart, RealCorpusRef,
};
use mmcgan::rng::derive_seed;
use mmcgan::text::pvdm::{Pvdm, PvdmConfig};
use mmcgan::train::extractor::{self as extractor_training, train_extractor};
use mmcgan::train::gan::FeatureSet;
use mmcgan::train::pipeline::{self, Splitting};
use mmcgan::train::reference::extractor::Extractor;
use mmcgan::train::reference::gan::Discriminator;

pub fn bar(len: u64, msg: &'static str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    b.set_style(
        ProgressStyle::with_template(
            "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    b.set_message(msg);
    b
}

/// The commit the binary runs from, when it runs inside the repository.
pub fn code_version() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let version = env!("CARGO_PKG_VERSION");
    match git(&["rev-parse", "HEAD"]) {
        Some(commit) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            format!(
                "{version} {commit}{}",
                if dirty { " (modified)" } else { "" }
            )
        }
        None => version.to_string(),
    }
}

/// A seed per part of the pipeline, derived from the one the user gives.
pub mod seeds {
    pub const PVDM: u64 = 1;
    pub const CORPUS: u64 = 2;
    pub const EXTRACTOR: u64 = 3;
    pub const TRIAL: u64 = 4;
}

/// The seed of trial `t` of a configuration.
pub fn trial_seed(seed: u64, method: Method, inputs: Inputs, structure: usize, t: usize) -> u64 {
    derive_seed(
        seed,
        &[
            seeds::TRIAL,
            method as u64,
            inputs as u64,
            structure as u64,
            t as u64,
        ],
    )
}

/// Where the pipeline departs from the paper's configuration (issue 11), each chosen
/// on validation; [`Variant::paper`] is the paper-faithful one.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Real sentences (an ALFRED TSV) added to PV-DM's corpus.
    pub real_corpus: Option<std::path::PathBuf>,
    /// E's third input plane (heights above the target surface).
    pub height_plane: bool,
    /// E's second head, naming the furniture kind in view.
    pub kind_head: bool,
    /// E's third head, measuring the free space.
    pub space_head: bool,
    /// The geometric free-space measurements joined to E's metadata.
    pub plane_features: bool,
    /// What E is trained to predict.
    pub extractor_target: ExtractorTarget,
    /// PV-DM inference passes (gensim's default is 10).
    pub infer_epochs: usize,
    /// Linear heads on the sentence vectors whose probabilities join x_inst and x_c.
    pub language_heads: bool,
    /// The sentence blocks are the heads' values alone.
    pub heads_only: bool,
    /// The area's map entry and the free space inside its extent, after x_v.
    pub map_features: bool,
    /// The labelling rule's factors, after the map features.
    pub rule_features: bool,
    /// E's training loop on candle's autograd (as the shipped models' E was trained)
    /// instead of `train::cnn`.
    pub candle_extractor: bool,
    /// Use the reused models' language heads instead of fitting them here, when they
    /// were fitted on another data set ([`models_heads_apply`]).
    pub models_heads: bool,
}

impl Variant {
    pub fn paper() -> Self {
        Self {
            real_corpus: None,
            height_plane: false,
            kind_head: false,
            space_head: false,
            plane_features: false,
            extractor_target: ExtractorTarget::Label,
            infer_epochs: PvdmConfig::paper().infer_epochs,
            language_heads: false,
            heads_only: false,
            map_features: false,
            rule_features: false,
            candle_extractor: false,
            models_heads: false,
        }
    }
}

/// Whether the heads of the models `m` may stand in for heads fitted on `ds`: they
/// were fitted on another data set's training split, so no sentence of `ds` (its
/// test split's included) is in them. The generator draws slot i's sentences from
/// (seed, i) whatever the preset or size, so a data set of the same seed shares
/// sentences with theirs by index: there, as on the data set they were fitted on,
/// they are refitted per splitting.
pub fn models_heads_apply(m: &ModelManifest, ds: &Dataset) -> bool {
    m.language_heads.is_some()
        && m.dataset.samples_sha256 != ds.manifest.samples_sha256
        && m.dataset.seed != ds.manifest.seed
}

/// Fits the temperature of `d` on the validation split, measures it on test and
/// draws the reliability diagram into `dir/reliability.png`.
pub fn calibrate_into(
    dir: &Path,
    d: &Discriminator,
    f: &FeatureSet,
) -> anyhow::Result<Calibration> {
    let (vl, tl) = (f.logits(d, &f.valid)?, f.logits(d, &f.test)?);
    let (vy, ty) = (f.labels(&f.valid), f.labels(&f.test));
    let c = calibration::calibrate((&vl, &vy), (&tl, &ty));
    let before: Vec<[f32; 4]> = tl.iter().map(|l| softmax_t(l, 1.0)).collect();
    let after: Vec<[f32; 4]> = tl.iter().map(|l| c.probs(l)).collect();
    let path = dir.join(RELIABILITY_PNG);
    calibration::plot_reliability(
        &path,
        &format!(
            "Test ({} samples): {}, fitted on validation",
            ty.len(),
            c.describe()
        ),
        &calibration::reliability(&before, &ty),
        &calibration::reliability(&after, &ty),
        (c.test_ece_before, c.test_ece_after),
    )
    .with_context(|| format!("writing {}", path.display()))?;
    Ok(c)
}

/// What a calibration chose and measured, in one line for the log.
pub fn calibration_summary(c: &Calibration) -> String {
    let cv = c.valid_cv_nll.map_or(String::new(), |[t, b]| {
        format!(
            " (cross-validated validation NLL: temperature {t:.4}, with bias {b:.4}, difference's standard error {:.4})",
            c.valid_cv_nll_se.unwrap_or(f64::NAN)
        )
    });
    // Binarised as the paper does (by the sum) where the manifest has it, by the top
    // class's side where it is older.
    let binarised = c
        .test_binarised_sum_accuracy
        .map(|b| (b, ""))
        .or(c.test_binarised_accuracy.map(|b| (b, " by the top class")));
    let acc =
        c.test_accuracy
            .zip(binarised)
            .map_or(String::new(), |([a0, a1], ([b0, b1], how))| {
                format!(
                    ", test accuracy {:.1} -> {:.1} % (binarised{how} {:.1} -> {:.1} %)",
                    100.0 * a0,
                    100.0 * a1,
                    100.0 * b0,
                    100.0 * b1
                )
            });
    format!(
        "{}{cv}: validation NLL {:.3} -> {:.3} ({} samples), test ECE {:.3} -> {:.3} ({} samples; a calibrated predictor would show {:.3}, 95 % under {:.3}){acc}",
        c.describe(),
        c.valid_nll_before,
        c.valid_nll_after,
        c.valid_samples,
        c.test_ece_before,
        c.test_ece_after,
        c.test_samples,
        c.test_ece_floor_mean,
        c.test_ece_floor_p95,
    )
}

/// The reliability diagram beside a model's weights.
pub const RELIABILITY_PNG: &str = "reliability.png";

/// PV-DM and E, trained or taken from `reuse`, with x_real of every sample.
pub struct Front {
    pub pvdm: Pvdm,
    pub pvdm_part: PvdmPart,
    pub extractor: Extractor,
    pub extractor_part: ExtractorPart,
    pub extractor_history: Option<extractor_training::ExtractorHistory>,
    /// The language heads when used: fitted on this splitting's training split, or the
    /// reused models' ([`Variant::models_heads`]).
    pub heads: Option<(LanguageHeads, HeadsPart)>,
    /// Whether x_v ends with the areas' map features.
    pub map_features: bool,
    /// Whether x_real ends with the rule features.
    pub rule_features: bool,
    pub features: FeatureSet,
    /// Where a reused E learnt (the reused manifest's own front data set, else its
    /// data set); None when E is trained here.
    pub front_dataset: Option<DatasetRef>,
}

#[allow(clippy::too_many_arguments)]
pub fn front(
    ds: &Dataset,
    splitting: Splitting,
    seed: u64,
    corpus_sentences: usize,
    extractor_epochs: usize,
    reuse: Option<&Path>,
    retrain_extractor: bool,
    variant: Variant,
    quiet: bool,
) -> anyhow::Result<Front> {
    let reused = match reuse {
        Some(dir) => Some((
            dir,
            ModelManifest::read(dir)
                .with_context(|| format!("reading the models to reuse in {}", dir.display()))?,
        )),
        None => None,
    };
    if let Some((dir, m)) = &reused
        && !retrain_extractor
        && m.extractor.config.plane_features
        && let Err(otherwise) = m.measured_as_this_build()
    {
        // The reused E reads plane features, and a manifest written here records this
        // build's grid and constants: E would be fed free space measured otherwise
        // than it learnt.
        anyhow::bail!(
            "the E in {} reads plane features {otherwise}: train E again with this \
             build (add --retrain-extractor, which keeps its PV-DM)",
            dir.display()
        );
    }
    let front_dataset = reused
        .as_ref()
        .filter(|_| !retrain_extractor)
        .map(|(_, m)| m.front_dataset.clone().unwrap_or_else(|| m.dataset.clone()));
    let t0 = std::time::Instant::now();
    let (pvdm, pvdm_part) = match &reused {
        Some((dir, m)) => {
            let p = Pvdm::load(&dir.join(PVDM_FILE))?;
            (p, m.pvdm.clone())
        }
        _ => {
            let corpus_seed = derive_seed(seed, &[seeds::CORPUS]);
            if !quiet {
                eprintln!("PV-DM: training on {corpus_sentences} grammar sentences");
            }
            let mut lines = pipeline::corpus(corpus_sentences, corpus_seed);
            let mut real_corpus = None;
            if let Some(path) = &variant.real_corpus {
                let real = mmcgan::text::real::read_alfred(path)
                    .with_context(|| format!("reading the real corpus {}", path.display()))?;
                if !quiet {
                    eprintln!(
                        "PV-DM: {} real sentences from {} spread through the corpus ({} held out)",
                        real.train.len(),
                        path.display(),
                        real.held_out_goals.len() + real.held_out_steps.len()
                    );
                }
                lines = mmcgan::text::real::interleave(lines, &real.train);
                real_corpus = Some(RealCorpusRef {
                    path: path.display().to_string(),
                    sha256: real.sha256.clone(),
                    sentences: real.train.len(),
                    held_out: real.held_out_goals.len() + real.held_out_steps.len(),
                });
            }
            let config = PvdmConfig {
                seed: derive_seed(seed, &[seeds::PVDM]),
                infer_epochs: variant.infer_epochs,
                ..PvdmConfig::paper()
            };
            let (p, report) = Pvdm::train(&lines, config).context("training PV-DM")?;
            let part = PvdmPart {
                config,
                corpus_sentences,
                corpus_seed,
                real_corpus,
                vocab_size: report.vocab_size,
                seconds: t0.elapsed().as_secs_f64(),
            };
            if !quiet {
                eprintln!("PV-DM: {} words, {:.1} s", report.vocab_size, part.seconds);
            }
            (p, part)
        }
    };
    let config = match &reused {
        Some((_, m)) => m.extractor.config,
        None => ExtractorConfig {
            height_plane: variant.height_plane,
            kind_head: variant.kind_head,
            space_head: variant.space_head,
            plane_features: variant.plane_features,
            ..ExtractorConfig::paper()
        },
    };
    // A retrained E (the unseen-areas part) learns what the reused one learnt.
    let target = match &reused {
        Some((_, m)) => m.extractor.training.target,
        None => variant.extractor_target,
    };
    let t1 = std::time::Instant::now();
    let visual = pipeline::visual_inputs(ds, &config).context("preprocessing the depth images")?;
    if !quiet {
        eprintln!(
            "read and preprocessed {} depth images in {:.1} s",
            visual.len(),
            t1.elapsed().as_secs_f64()
        );
    }
    let labels: Vec<u32> = match target {
        ExtractorTarget::Label => pipeline::labels(ds),
        ExtractorTarget::Vision => ds
            .samples
            .iter()
            .map(|r| r.vision_class().index() as u32)
            .collect(),
    };
    let split = |s| pipeline::indices(ds, splitting, s);
    use mmcgan::dataset::format::Split;
    let (tr, va, te) = (split(Split::Train), split(Split::Valid), split(Split::Test));
    let pick = |idx: &[usize]| -> (Vec<&VisualInput>, Vec<u32>) {
        (
            idx.iter().map(|&i| &visual[i]).collect(),
            idx.iter().map(|&i| labels[i]).collect(),
        )
    };
    let (train_x, train_y) = pick(&tr);
    let (valid_x, valid_y) = pick(&va);
    let (test_x, test_y) = pick(&te);
    let (e, part, history) = match &reused {
        Some((dir, m)) if !retrain_extractor => {
            let e = Extractor::load(&dir.join(EXTRACTOR_FILE))?;
            (e, m.extractor.clone(), None)
        }
        _ => {
            // A retrained E (--retrain-extractor, the unseen-areas part) learns as the
            // reused one did: its batch, rate and betas, with this run's epochs and seed.
            let seed = derive_seed(seed, &[seeds::EXTRACTOR]);
            let training = ExtractorTraining {
                epochs: extractor_epochs,
                target,
                seed,
                ..reused.as_ref().map_or_else(
                    || ExtractorTraining::paper(seed),
                    |(_, m)| m.extractor.training,
                )
            };
            let b = bar(extractor_epochs as u64, "extractor epochs", quiet);
            // The heads' targets come from the training samples' own records.
            let aux = extractor_training::AuxTargets {
                kinds: config.kind_head.then(|| {
                    tr.iter()
                        .map(|&i| {
                            let k = ds.samples[i].furniture;
                            FurnitureKind::ALL.iter().position(|x| *x == k).unwrap_or(0) as u32
                        })
                        .collect()
                }),
                spaces: config.space_head.then(|| {
                    tr.iter()
                        .map(|&i| {
                            let f = &ds.samples[i].facts;
                            [
                                (f.free_square_m / mmcgan::measure::SPACE_HEAD_MAX_M)
                                    .clamp(0.0, 1.0) as f32,
                                f.area_visible_fraction.clamp(0.0, 1.0) as f32,
                            ]
                        })
                        .collect()
                }),
            };
            let progress = |epoch: usize, loss: f64, acc: f64| {
                let msg = format!(
                    "extractor: epoch {epoch} loss {loss:.3} valid {:.1} %",
                    100.0 * acc
                );
                // Without a terminal the bar is hidden: log every tenth epoch.
                if b.is_hidden() && !quiet && (epoch + 1).is_multiple_of(10) {
                    eprintln!("{msg}");
                }
                b.set_message(msg);
                b.inc(1);
            };
            let train = (train_x.as_slice(), train_y.as_slice());
            let valid = (valid_x.as_slice(), valid_y.as_slice());
            let (e, h) = if variant.candle_extractor {
                extractor_training::train_extractor_candle(
                    config, training, train, &aux, valid, progress,
                )
            } else {
                train_extractor(config, training, train, &aux, valid, progress)
            }
            .context("training the extractor")?;
            b.finish_and_clear();
            let test_acc = extractor_training::accuracy(&e, &test_x, &test_y)?;
            let part = ExtractorPart {
                config,
                training,
                best_epoch: h.best_epoch,
                valid_acc: h.best_valid_acc,
                test_acc,
                seconds: h.seconds,
                parameters: e.params.count(),
                trainer: if variant.candle_extractor {
                    "candle"
                } else {
                    "fast"
                }
                .into(),
            };
            if !quiet {
                eprintln!(
                    "extractor: best valid {:.1} % at epoch {}, test {:.1} %, {:.0} s",
                    100.0 * part.valid_acc,
                    part.best_epoch,
                    100.0 * test_acc,
                    part.seconds
                );
            }
            (e, part, Some(h))
        }
    };
    let sv = pipeline::sentence_vectors(&pvdm, ds);
    // Fitted on the splitting's own training split even when reusing a model that has
    // them (the unseen-areas split must not read sentences of its test areas), unless
    // the caller asks for the reused ones and they never read this data set.
    let reused_heads = reused.as_ref().and_then(|(_, m)| m.language_heads.as_ref());
    let heads_only = variant.heads_only || reused_heads.is_some_and(|h| !h.config.keep_vectors);
    let models_heads = reused
        .as_ref()
        .filter(|(_, m)| variant.models_heads && models_heads_apply(m, ds))
        .map(|(dir, _)| dir.join(HEADS_FILE));
    let heads = if variant.language_heads || heads_only || reused_heads.is_some() {
        let h = match &models_heads {
            Some(path) => {
                let h = LanguageHeads::load(path)
                    .with_context(|| format!("reading the language heads {}", path.display()))?;
                if h.config.dim != sv.dim || h.config.keep_vectors == heads_only {
                    anyhow::bail!(
                        "{} has config {:?}, but the sentence vectors are {}-d and heads-only is {heads_only}",
                        path.display(),
                        h.config,
                        sv.dim
                    );
                }
                h
            }
            None => pipeline::fit_heads(&sv, ds, splitting, !heads_only)
                .context("fitting the language heads")?,
        };
        let test_accuracy = h.accuracy((&sv.instruction, &sv.context), &ds.samples, &te);
        if !quiet {
            let list: Vec<String> = test_accuracy
                .iter()
                .map(|(n, a)| format!("{n} {:.1} %", 100.0 * a))
                .collect();
            let whose = if models_heads.is_some() {
                ", the models' own"
            } else {
                ""
            };
            eprintln!("language heads (test{whose}): {}", list.join(", "));
        }
        let part = HeadsPart {
            config: h.config,
            test_accuracy,
        };
        Some((h, part))
    } else {
        None
    };
    let map_features = variant.map_features || reused.as_ref().is_some_and(|(_, m)| m.map_features);
    let maps = if map_features {
        Some(pipeline::map_rows(ds).context("measuring the areas' map features")?)
    } else {
        None
    };
    let rule_features =
        variant.rule_features || reused.as_ref().is_some_and(|(_, m)| m.rule_features);
    if rule_features && (heads.is_none() || !map_features) {
        anyhow::bail!(
            "--rule-features reads the language heads and the map features: add --heads-only (or --language-heads) and --map-features"
        );
    }
    let features = pipeline::features(
        &sv,
        heads.as_ref().map(|h| &h.0),
        maps.as_deref(),
        rule_features,
        &e,
        ds,
        &visual,
        splitting,
    )?;
    Ok(Front {
        pvdm,
        pvdm_part,
        extractor: e,
        extractor_part: part,
        extractor_history: history,
        heads,
        map_features,
        rule_features,
        features,
        front_dataset,
    })
}
