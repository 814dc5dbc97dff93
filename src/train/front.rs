//! The front of the training pipeline: PV-DM and E, trained or taken from a model
//! directory, the language heads, and x_real of every sample. `train` and `eval`
//! share it. A request (the flags, as given: [`FrontRequest`]) becomes a
//! [`FrontPlan`] only when it holds together, so a contradiction is refused before a
//! second of training; [`run`] then does what the plan says and reports its progress
//! as [`FrontEvent`]s, which the verbs print.

use std::path::{Path, PathBuf};

use crate::dataset::format::{Dataset, Split};
use crate::domain::furniture::FurnitureKind;
use crate::error::{ModelError, TextError};
use crate::model::discriminator::{Inputs, Method};
use crate::model::extractor::{ExtractorConfig, ExtractorTarget, ExtractorTraining, VisualInput};
use crate::model::heads::{HeadsConfig, LanguageHeads};
use crate::model::predictor::{
    DatasetRef, EXTRACTOR_FILE, ExtractorPart, HEADS_FILE, HeadsPart, MeasuredOtherwise,
    ModelManifest, PVDM_FILE, PvdmPart, RealCorpusRef,
};
use crate::rng::derive_seed;
use crate::text::pvdm::{Pvdm, PvdmConfig};
use crate::train::extractor::{self as extractor_training, ExtractorHistory, train_extractor};
use crate::train::gan::FeatureSet;
use crate::train::pipeline::{self, Splitting};
use crate::train::reference::extractor::Extractor;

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
    pub real_corpus: Option<PathBuf>,
    /// E's third input plane: heights above the target surface.
    pub height_plane: bool,
    /// E's second head, naming the furniture kind.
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
    /// x_real is the paper's [x_inst, x_c, x_v]: PV-DM's vectors and E's features
    /// alone, without the reused models' heads, map features or rule factors.
    pub paper_inputs: bool,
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
            paper_inputs: false,
        }
    }

    /// Whether this variant shapes PV-DM or E otherwise than the paper (what reused
    /// models already fix).
    fn shapes_the_front(&self) -> bool {
        self.height_plane
            || self.kind_head
            || self.space_head
            || self.plane_features
            || self.real_corpus.is_some()
            || self.extractor_target != ExtractorTarget::Label
            || self.infer_epochs != PvdmConfig::paper().infer_epochs
    }
}

/// Which data set a front is planned for, as far as the plan needs to know: whether
/// reused heads have read its sentences.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DataIdentity<'a> {
    pub samples_sha256: &'a str,
    pub seed: u64,
}

impl<'a> DataIdentity<'a> {
    pub fn of(ds: &'a Dataset) -> Self {
        Self {
            samples_sha256: &ds.manifest.samples_sha256,
            seed: ds.manifest.seed,
        }
    }
}

/// Whether the heads of the models `m` may stand in for heads fitted on the data set
/// `data`: they were fitted on another data set's training split, so no sentence of
/// `data` (its test split's included) is in them. The generator draws slot i's
/// sentences from (seed, i) whatever the preset or size, so a data set of the same
/// seed shares sentences with theirs by index: there, as on the data set they were
/// fitted on, they are refitted per splitting.
pub fn models_heads_apply(m: &ModelManifest, data: DataIdentity) -> bool {
    m.language_heads.is_some()
        && m.dataset.samples_sha256 != data.samples_sha256
        && m.dataset.seed != data.seed
}

/// What a run asks of the front, as given.
#[derive(Debug, Clone)]
pub struct FrontRequest {
    pub splitting: Splitting,
    pub seed: u64,
    /// Grammar sentences of PV-DM's corpus (when PV-DM is trained).
    pub corpus_sentences: usize,
    /// E's epochs (when E is trained).
    pub extractor_epochs: usize,
    /// A model directory whose PV-DM and E (and, as asked, heads) are taken.
    pub reuse: Option<PathBuf>,
    /// With `reuse`: train E again, as the reused one learnt (its configuration,
    /// target, batch, rate and betas), keeping its PV-DM.
    pub retrain_extractor: bool,
    pub variant: Variant,
}

impl FrontRequest {
    /// The front of a protocol run on the models in `models`: their PV-DM and E, E
    /// trained again on `splitting`'s training split for `retrain_epochs` when given
    /// (as the reused one learnt); E's loop on candle with `candle_extractor`; the
    /// models' own language heads where they apply and `models_heads` asks for them.
    /// With `paper_inputs`, x_real is the paper's (their PV-DM and E alone).
    pub fn reusing(
        models: PathBuf,
        splitting: Splitting,
        seed: u64,
        retrain_epochs: Option<usize>,
        candle_extractor: bool,
        models_heads: bool,
        paper_inputs: bool,
    ) -> Self {
        Self {
            splitting,
            seed,
            corpus_sentences: 0,
            extractor_epochs: retrain_epochs.unwrap_or(0),
            reuse: Some(models),
            retrain_extractor: retrain_epochs.is_some(),
            variant: Variant {
                candle_extractor,
                models_heads,
                paper_inputs,
                ..Variant::paper()
            },
        }
    }
}

/// How PV-DM comes to be.
#[derive(Debug, Clone)]
pub enum PvdmPlan {
    /// The reused models' file, with their record of it.
    Reuse { path: PathBuf, part: PvdmPart },
    Train {
        config: PvdmConfig,
        corpus_sentences: usize,
        corpus_seed: u64,
        real_corpus: Option<PathBuf>,
    },
}

/// How E comes to be.
#[derive(Debug, Clone)]
pub enum ExtractorPlan {
    Reuse {
        path: PathBuf,
        part: ExtractorPart,
    },
    Train {
        config: ExtractorConfig,
        training: ExtractorTraining,
        /// On candle's autograd rather than `train::cnn`.
        candle: bool,
    },
}

/// Where the language heads come from, if D reads them.
#[derive(Debug, Clone, PartialEq)]
pub enum HeadsPlan {
    None,
    /// Fitted on the splitting's own training split; `keep_vectors` false means
    /// the sentence blocks are the heads' values alone.
    Fit {
        keep_vectors: bool,
    },
    /// The reused models' heads ([`models_heads_apply`]).
    Models {
        path: PathBuf,
        keep_vectors: bool,
    },
}

/// A front that holds together, every choice resolved.
#[derive(Debug, Clone)]
pub struct FrontPlan {
    pub splitting: Splitting,
    pub pvdm: PvdmPlan,
    pub extractor: ExtractorPlan,
    pub heads: HeadsPlan,
    /// Whether x_v ends with the areas' map features.
    pub map_features: bool,
    /// Whether x_real ends with the rule features.
    pub rule_features: bool,
    /// Where a reused E learnt (the reused manifest's own front data set, else its
    /// data set); None when E is trained here.
    pub front_dataset: Option<DatasetRef>,
}

/// Why a front cannot be planned or run. Variants that wrap an error print it in
/// their own message, as `crate::error`'s do.
#[derive(Debug, thiserror::Error)]
pub enum FrontError {
    #[error("reading the models to reuse in {}: {error}", dir.display())]
    ReadReused {
        dir: PathBuf,
        error: Box<ModelError>,
    },
    #[error(
        "--reuse keeps the PV-DM and E (with --retrain-extractor, E's configuration and target) of the models it names; --height-plane, --kind-head, --space-head, --plane-features, --extractor-target, --real-corpus and --pvdm-infer-epochs shape those and cannot be given with it"
    )]
    ReuseShaped,
    #[error("--retrain-extractor retrains the E of --reuse's models: give --reuse")]
    RetrainWithoutReuse,
    /// The reused E reads plane features, and a manifest written here records this
    /// build's grid and constants: E would be fed free space measured otherwise than
    /// it learnt.
    #[error(
        "the E in {} reads plane features {otherwise}: train E again with this build (add --retrain-extractor, which keeps its PV-DM)",
        dir.display()
    )]
    MeasuredOtherwise {
        dir: PathBuf,
        otherwise: MeasuredOtherwise,
    },
    #[error("E is to be trained for 0 epochs: give at least 1")]
    NoExtractorEpochs,
    #[error(
        "--rule-features reads the language heads and the map features: add --heads-only (or --language-heads) and --map-features"
    )]
    RuleWithoutItsInputs,
    #[error(
        "--paper-inputs is x_real without the language heads, map features or rule factors: leave out --language-heads, --heads-only, --map-features and --rule-features"
    )]
    PaperInputsWithMore,
    #[error("reading the real corpus {}: {error}", path.display())]
    RealCorpus { path: PathBuf, error: TextError },
    #[error("training PV-DM: {0}")]
    TrainPvdm(TextError),
    #[error("preprocessing the depth images: {0}")]
    Preprocess(ModelError),
    #[error("training the extractor: {0}")]
    TrainExtractor(ModelError),
    #[error("reading the language heads {}: {error}", path.display())]
    ReadHeads {
        path: PathBuf,
        error: Box<ModelError>,
    },
    #[error(
        "{} has config {config:?}, but the sentence vectors are {dim}-d and heads-only is {heads_only}",
        path.display()
    )]
    HeadsMismatch {
        path: PathBuf,
        config: HeadsConfig,
        dim: usize,
        heads_only: bool,
    },
    #[error("fitting the language heads: {0}")]
    FitHeads(ModelError),
    #[error("measuring the areas' map features: {0}")]
    MapFeatures(ModelError),
    #[error(transparent)]
    Text(#[from] TextError),
    #[error(transparent)]
    Model(#[from] ModelError),
}

impl FrontPlan {
    /// Checks a request against itself and the models it reuses (read here) and
    /// resolves every choice for the data set `data`.
    pub fn new(req: FrontRequest, data: DataIdentity) -> Result<Self, FrontError> {
        let v = &req.variant;
        let reused = match &req.reuse {
            Some(dir) => {
                if v.shapes_the_front() {
                    return Err(FrontError::ReuseShaped);
                }
                let m = ModelManifest::read(dir).map_err(|error| FrontError::ReadReused {
                    dir: dir.clone(),
                    error: Box::new(error),
                })?;
                Some((dir.as_path(), m))
            }
            None if req.retrain_extractor => return Err(FrontError::RetrainWithoutReuse),
            None => None,
        };
        let retrain = req.retrain_extractor;
        if let Some((dir, m)) = &reused
            && !retrain
            && m.extractor.config.plane_features
            && let Err(otherwise) = m.measured_as_this_build()
        {
            return Err(FrontError::MeasuredOtherwise {
                dir: dir.to_path_buf(),
                otherwise,
            });
        }
        let pvdm = match &reused {
            Some((dir, m)) => PvdmPlan::Reuse {
                path: dir.join(PVDM_FILE),
                part: m.pvdm.clone(),
            },
            None => PvdmPlan::Train {
                config: PvdmConfig {
                    seed: derive_seed(req.seed, &[seeds::PVDM]),
                    infer_epochs: v.infer_epochs,
                    ..PvdmConfig::paper()
                },
                corpus_sentences: req.corpus_sentences,
                corpus_seed: derive_seed(req.seed, &[seeds::CORPUS]),
                real_corpus: v.real_corpus.clone(),
            },
        };
        let extractor = match &reused {
            Some((dir, m)) if !retrain => ExtractorPlan::Reuse {
                path: dir.join(EXTRACTOR_FILE),
                part: m.extractor.clone(),
            },
            _ => {
                if req.extractor_epochs == 0 {
                    return Err(FrontError::NoExtractorEpochs);
                }
                // A retrained E (--retrain-extractor, the unseen-areas part) learns as
                // the reused one did: its configuration, target, batch, rate and
                // betas, with this run's epochs and seed.
                let seed = derive_seed(req.seed, &[seeds::EXTRACTOR]);
                let (config, base) = match &reused {
                    Some((_, m)) => (m.extractor.config, m.extractor.training),
                    None => (
                        ExtractorConfig {
                            height_plane: v.height_plane,
                            kind_head: v.kind_head,
                            space_head: v.space_head,
                            plane_features: v.plane_features,
                            ..ExtractorConfig::paper()
                        },
                        ExtractorTraining {
                            target: v.extractor_target,
                            ..ExtractorTraining::paper(seed)
                        },
                    ),
                };
                ExtractorPlan::Train {
                    config,
                    training: ExtractorTraining {
                        epochs: req.extractor_epochs,
                        seed,
                        ..base
                    },
                    candle: v.candle_extractor,
                }
            }
        };
        let front_dataset = reused
            .as_ref()
            .filter(|_| !retrain)
            .map(|(_, m)| m.front_dataset.clone().unwrap_or_else(|| m.dataset.clone()));
        // Fitted on the splitting's own training split even when reusing a model that
        // has them (the unseen-areas split must not read sentences of its test areas),
        // unless the caller asks for the reused ones and they never read this data set.
        if v.paper_inputs && (v.language_heads || v.heads_only || v.map_features || v.rule_features)
        {
            return Err(FrontError::PaperInputsWithMore);
        }
        // The paper's inputs keep nothing of the reused models but PV-DM and E.
        let reused_blocks = reused.as_ref().filter(|_| !v.paper_inputs);
        let reused_heads = reused_blocks.and_then(|(_, m)| m.language_heads.as_ref());
        let heads_only = v.heads_only || reused_heads.is_some_and(|h| !h.config.keep_vectors);
        let heads = if v.language_heads || heads_only || reused_heads.is_some() {
            match &reused {
                Some((dir, m)) if v.models_heads && models_heads_apply(m, data) => {
                    HeadsPlan::Models {
                        path: dir.join(HEADS_FILE),
                        keep_vectors: !heads_only,
                    }
                }
                _ => HeadsPlan::Fit {
                    keep_vectors: !heads_only,
                },
            }
        } else {
            HeadsPlan::None
        };
        let map_features = v.map_features || reused_blocks.is_some_and(|(_, m)| m.map_features);
        let rule_features = v.rule_features || reused_blocks.is_some_and(|(_, m)| m.rule_features);
        if rule_features && (heads == HeadsPlan::None || !map_features) {
            return Err(FrontError::RuleWithoutItsInputs);
        }
        Ok(Self {
            splitting: req.splitting,
            pvdm,
            extractor,
            heads,
            map_features,
            rule_features,
            front_dataset,
        })
    }
}

/// What [`run`] reports as it goes.
#[derive(Debug)]
pub enum FrontEvent<'a> {
    /// PV-DM's training starts on this many grammar sentences.
    PvdmCorpus {
        sentences: usize,
    },
    /// Real sentences spread through PV-DM's corpus.
    RealCorpus {
        path: &'a Path,
        sentences: usize,
        held_out: usize,
    },
    PvdmTrained {
        words: usize,
        seconds: f64,
    },
    Preprocessed {
        images: usize,
        seconds: f64,
    },
    /// E's epoch `epoch` (from 0) of `epochs` is done.
    ExtractorEpoch {
        epoch: usize,
        epochs: usize,
        loss: f64,
        valid_acc: f64,
    },
    ExtractorTrained {
        part: &'a ExtractorPart,
    },
    /// The heads' test accuracy per target; `models_own` when they are the reused
    /// models'.
    HeadsAccuracy {
        accuracy: &'a [(String, f64)],
        models_own: bool,
    },
}

/// PV-DM and E, trained or taken from the reused models, with x_real of every sample.
pub struct Front {
    pub pvdm: Pvdm,
    pub pvdm_part: PvdmPart,
    pub extractor: Extractor,
    pub extractor_part: ExtractorPart,
    pub extractor_history: Option<ExtractorHistory>,
    /// The language heads when used: fitted on this splitting's training split, or the
    /// reused models' ([`Variant::models_heads`]).
    pub heads: Option<(LanguageHeads, HeadsPart)>,
    /// Whether x_v ends with the areas' map features.
    pub map_features: bool,
    /// Whether x_real ends with the rule features.
    pub rule_features: bool,
    pub features: FeatureSet,
    pub front_dataset: Option<DatasetRef>,
}

fn pvdm_of(
    plan: &PvdmPlan,
    report: &mut dyn FnMut(FrontEvent),
) -> Result<(Pvdm, PvdmPart), FrontError> {
    let t0 = std::time::Instant::now();
    match plan {
        PvdmPlan::Reuse { path, part } => Ok((Pvdm::load(path)?, part.clone())),
        PvdmPlan::Train {
            config,
            corpus_sentences,
            corpus_seed,
            real_corpus,
        } => {
            report(FrontEvent::PvdmCorpus {
                sentences: *corpus_sentences,
            });
            let mut lines = pipeline::corpus(*corpus_sentences, *corpus_seed);
            let mut real = None;
            if let Some(path) = real_corpus {
                let r = crate::text::real::read_alfred(path).map_err(|error| {
                    FrontError::RealCorpus {
                        path: path.clone(),
                        error,
                    }
                })?;
                let held_out = r.held_out_goals.len() + r.held_out_steps.len();
                report(FrontEvent::RealCorpus {
                    path,
                    sentences: r.train.len(),
                    held_out,
                });
                lines = crate::text::real::interleave(lines, &r.train);
                real = Some(RealCorpusRef {
                    path: path.display().to_string(),
                    sha256: r.sha256.clone(),
                    sentences: r.train.len(),
                    held_out,
                });
            }
            let (p, trained) = Pvdm::train(&lines, *config).map_err(FrontError::TrainPvdm)?;
            let part = PvdmPart {
                config: *config,
                corpus_sentences: *corpus_sentences,
                corpus_seed: *corpus_seed,
                real_corpus: real,
                vocab_size: trained.vocab_size,
                seconds: t0.elapsed().as_secs_f64(),
            };
            report(FrontEvent::PvdmTrained {
                words: trained.vocab_size,
                seconds: part.seconds,
            });
            Ok((p, part))
        }
    }
}

/// Does what `plan` says on `ds`.
pub fn run(
    plan: &FrontPlan,
    ds: &Dataset,
    report: &mut dyn FnMut(FrontEvent),
) -> Result<Front, FrontError> {
    let (pvdm, pvdm_part) = pvdm_of(&plan.pvdm, report)?;
    let config = match &plan.extractor {
        ExtractorPlan::Reuse { part, .. } => part.config,
        ExtractorPlan::Train { config, .. } => *config,
    };
    let t1 = std::time::Instant::now();
    let visual = pipeline::visual_inputs(ds, &config).map_err(FrontError::Preprocess)?;
    report(FrontEvent::Preprocessed {
        images: visual.len(),
        seconds: t1.elapsed().as_secs_f64(),
    });
    let split = |s| pipeline::indices(ds, plan.splitting, s);
    let (tr, va, te) = (split(Split::Train), split(Split::Valid), split(Split::Test));
    let (e, part, history) = match &plan.extractor {
        ExtractorPlan::Reuse { path, part } => (Extractor::load(path)?, part.clone(), None),
        ExtractorPlan::Train {
            config,
            training,
            candle,
        } => {
            let (e, part, h) = train_e(
                *config,
                *training,
                *candle,
                ds,
                &visual,
                [&tr, &va, &te],
                report,
            )?;
            (e, part, Some(h))
        }
    };
    let sv = pipeline::sentence_vectors(&pvdm, ds);
    let heads = match &plan.heads {
        HeadsPlan::None => None,
        HeadsPlan::Fit { keep_vectors } => Some((
            pipeline::fit_heads(&sv, ds, plan.splitting, *keep_vectors)
                .map_err(FrontError::FitHeads)?,
            false,
        )),
        HeadsPlan::Models { path, keep_vectors } => {
            let h = LanguageHeads::load(path).map_err(|error| FrontError::ReadHeads {
                path: path.clone(),
                error: Box::new(error),
            })?;
            if h.config.dim != sv.dim || h.config.keep_vectors != *keep_vectors {
                return Err(FrontError::HeadsMismatch {
                    path: path.clone(),
                    config: h.config,
                    dim: sv.dim,
                    heads_only: !keep_vectors,
                });
            }
            Some((h, true))
        }
    };
    let heads = heads.map(|(h, models_own)| {
        let test_accuracy = h.accuracy((&sv.instruction, &sv.context), &ds.samples, &te);
        report(FrontEvent::HeadsAccuracy {
            accuracy: &test_accuracy,
            models_own,
        });
        let part = HeadsPart {
            config: h.config,
            test_accuracy,
        };
        (h, part)
    });
    let maps = if plan.map_features {
        Some(pipeline::map_rows(ds).map_err(FrontError::MapFeatures)?)
    } else {
        None
    };
    let features = pipeline::features(
        &sv,
        heads.as_ref().map(|h| &h.0),
        maps.as_deref(),
        plan.rule_features,
        &e,
        ds,
        &visual,
        plan.splitting,
    )?;
    Ok(Front {
        pvdm,
        pvdm_part,
        extractor: e,
        extractor_part: part,
        extractor_history: history,
        heads,
        map_features: plan.map_features,
        rule_features: plan.rule_features,
        features,
        front_dataset: plan.front_dataset.clone(),
    })
}

/// E trained on the training split of `splits` ([train, valid, test] indices),
/// selected on validation, measured on test.
fn train_e(
    config: ExtractorConfig,
    training: ExtractorTraining,
    candle: bool,
    ds: &Dataset,
    visual: &[VisualInput],
    [tr, va, te]: [&[usize]; 3],
    report: &mut dyn FnMut(FrontEvent),
) -> Result<(Extractor, ExtractorPart, ExtractorHistory), FrontError> {
    let labels: Vec<u32> = match training.target {
        ExtractorTarget::Label => pipeline::labels(ds),
        ExtractorTarget::Vision => ds
            .samples
            .iter()
            .map(|r| r.vision_class().index() as u32)
            .collect(),
    };
    let pick = |idx: &[usize]| -> (Vec<&VisualInput>, Vec<u32>) {
        (
            idx.iter().map(|&i| &visual[i]).collect(),
            idx.iter().map(|&i| labels[i]).collect(),
        )
    };
    let (train_x, train_y) = pick(tr);
    let (valid_x, valid_y) = pick(va);
    let (test_x, test_y) = pick(te);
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
                        (f.free_square_m / crate::measure::SPACE_HEAD_MAX_M).clamp(0.0, 1.0) as f32,
                        f.area_visible_fraction.clamp(0.0, 1.0) as f32,
                    ]
                })
                .collect()
        }),
    };
    let epochs = training.epochs;
    let progress = |epoch: usize, loss: f64, valid_acc: f64| {
        report(FrontEvent::ExtractorEpoch {
            epoch,
            epochs,
            loss,
            valid_acc,
        })
    };
    let train = (train_x.as_slice(), train_y.as_slice());
    let valid = (valid_x.as_slice(), valid_y.as_slice());
    let (e, h) = if candle {
        extractor_training::train_extractor_candle(config, training, train, &aux, valid, progress)
    } else {
        train_extractor(config, training, train, &aux, valid, progress)
    }
    .map_err(FrontError::TrainExtractor)?;
    let test_acc = extractor_training::accuracy(&e, &test_x, &test_y)?;
    let part = ExtractorPart {
        config,
        training,
        best_epoch: h.best_epoch,
        valid_acc: h.best_valid_acc,
        test_acc,
        seconds: h.seconds,
        parameters: e.params.count(),
        trainer: if candle { "candle" } else { "fast" }.into(),
    };
    report(FrontEvent::ExtractorTrained { part: &part });
    Ok((e, part, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models")
    }

    const OTHER: DataIdentity = DataIdentity {
        samples_sha256: "another data set",
        seed: 99,
    };

    fn request(reuse: Option<PathBuf>, retrain: bool, variant: Variant) -> FrontRequest {
        FrontRequest {
            splitting: Splitting::Standard,
            seed: 5,
            corpus_sentences: 100,
            extractor_epochs: 2,
            reuse,
            retrain_extractor: retrain,
            variant,
        }
    }

    #[test]
    fn a_fresh_front_trains_everything_as_the_variant_says() {
        let v = Variant {
            height_plane: true,
            extractor_target: ExtractorTarget::Vision,
            language_heads: true,
            ..Variant::paper()
        };
        let p = FrontPlan::new(request(None, false, v), OTHER).unwrap();
        let PvdmPlan::Train {
            corpus_sentences,
            corpus_seed,
            config,
            ..
        } = p.pvdm
        else {
            panic!("{:?}", p.pvdm)
        };
        assert_eq!(corpus_sentences, 100);
        assert_eq!(corpus_seed, derive_seed(5, &[seeds::CORPUS]));
        assert_eq!(config.seed, derive_seed(5, &[seeds::PVDM]));
        let ExtractorPlan::Train {
            config,
            training,
            candle,
        } = p.extractor
        else {
            panic!("{:?}", p.extractor)
        };
        assert!(config.height_plane && !candle);
        assert_eq!(training.epochs, 2);
        assert_eq!(training.target, ExtractorTarget::Vision);
        assert_eq!(training.seed, derive_seed(5, &[seeds::EXTRACTOR]));
        assert_eq!(p.heads, HeadsPlan::Fit { keep_vectors: true });
        assert!(!p.map_features && !p.rule_features && p.front_dataset.is_none());
    }

    #[test]
    fn reused_models_fix_pvdm_e_and_their_inputs() {
        let m = ModelManifest::read(&shipped()).unwrap();
        let p = FrontPlan::new(request(Some(shipped()), false, Variant::paper()), OTHER).unwrap();
        assert!(matches!(&p.pvdm, PvdmPlan::Reuse { path, .. } if path.ends_with(PVDM_FILE)));
        assert!(matches!(&p.extractor, ExtractorPlan::Reuse { part, .. } if *part == m.extractor));
        // The shipped models read heads-only blocks, the map and the rule block; their
        // heads are refitted here unless asked for.
        assert_eq!(
            p.heads,
            HeadsPlan::Fit {
                keep_vectors: false
            }
        );
        assert!(p.map_features && p.rule_features);
        assert_eq!(
            p.front_dataset.as_ref(),
            Some(m.front_dataset.as_ref().unwrap_or(&m.dataset))
        );
        let own = Variant {
            models_heads: true,
            ..Variant::paper()
        };
        let p = FrontPlan::new(request(Some(shipped()), false, own.clone()), OTHER).unwrap();
        assert!(matches!(
            p.heads,
            HeadsPlan::Models {
                keep_vectors: false,
                ..
            }
        ));
        // Not on the data set they were fitted on.
        let theirs = DataIdentity {
            samples_sha256: &m.dataset.samples_sha256,
            seed: m.dataset.seed,
        };
        let p = FrontPlan::new(request(Some(shipped()), false, own), theirs).unwrap();
        assert_eq!(
            p.heads,
            HeadsPlan::Fit {
                keep_vectors: false
            }
        );
        // Retrained, E keeps the reused one's configuration and way of learning.
        let p = FrontPlan::new(request(Some(shipped()), true, Variant::paper()), OTHER).unwrap();
        let ExtractorPlan::Train {
            config, training, ..
        } = p.extractor
        else {
            panic!("{:?}", p.extractor)
        };
        assert_eq!(config, m.extractor.config);
        assert_eq!(
            (training.batch, training.lr, training.target),
            (
                m.extractor.training.batch,
                m.extractor.training.lr,
                m.extractor.training.target
            )
        );
        assert_eq!(training.epochs, 2);
        assert!(p.front_dataset.is_none());
    }

    #[test]
    fn contradictions_are_refused_before_any_work() {
        let err = |req| FrontPlan::new(req, OTHER).unwrap_err();
        let shaped = Variant {
            kind_head: true,
            ..Variant::paper()
        };
        assert!(matches!(
            err(request(Some(shipped()), false, shaped)),
            FrontError::ReuseShaped
        ));
        assert!(matches!(
            err(request(None, true, Variant::paper())),
            FrontError::RetrainWithoutReuse
        ));
        let rule_alone = Variant {
            rule_features: true,
            map_features: true,
            ..Variant::paper()
        };
        assert!(matches!(
            err(request(None, false, rule_alone)),
            FrontError::RuleWithoutItsInputs
        ));
        let no_epochs = FrontRequest {
            extractor_epochs: 0,
            ..request(None, false, Variant::paper())
        };
        assert!(matches!(err(no_epochs), FrontError::NoExtractorEpochs));
        let missing = std::env::temp_dir().join("mmcgan-no-such-models");
        let e = err(request(Some(missing.clone()), false, Variant::paper()));
        assert!(
            matches!(&e, FrontError::ReadReused { dir, .. } if *dir == missing),
            "{e}"
        );
        assert!(
            e.to_string().contains("reading the models to reuse in"),
            "{e}"
        );
    }
}
