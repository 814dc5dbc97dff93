//! PV-DM paragraph vectors (Le & Mikolov 2014, "Distributed Representations of
//! Sentences and Documents"), the distributed-memory model with negative sampling, as
//! the paper uses for x_inst and x_c.
//!
//! Each word of a sentence is predicted from the mean of the sentence's vector and the
//! vectors of the words around it; negative sampling (Mikolov et al. 2013) replaces
//! the softmax. Training learns word vectors, output weights and one vector per
//! training sentence. Inference learns only a new sentence's vector, with the word and
//! output weights frozen. Everything runs on one thread with seeded streams, and the
//! inference seed is a stable hash of the sentence's tokens (gensim seeds with
//! Python's per-process `hash`), so a sentence always gets the same vector.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::vocab::{Vocab, tokens};
use crate::error::TextError;
use crate::rng::{Rng, hash_str};

/// Hyper-parameters. Defaults follow gensim's Doc2Vec except the 200 dimensions of the
/// paper (../shared/FIELD-NOTES.md lists gensim's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PvdmConfig {
    pub dim: usize,
    /// Context words on each side (randomly shrunk per position, as in word2vec).
    pub window: usize,
    /// Negative samples per predicted word.
    pub negative: usize,
    /// Exponent of the unigram distribution negatives are drawn from.
    pub ns_exponent: f64,
    /// Down-sampling threshold of frequent words (0 = off).
    pub sample: f64,
    pub epochs: usize,
    pub alpha: f32,
    pub min_alpha: f32,
    pub min_count: u64,
    pub seed: u64,
    /// Passes over a sentence when inferring its vector.
    pub infer_epochs: usize,
    /// Longer sentences are cut to this many tokens (and the cut is reported).
    pub max_tokens: usize,
}

impl PvdmConfig {
    /// The paper's 200-d vectors with gensim's other defaults.
    pub fn paper() -> Self {
        Self {
            dim: 200,
            window: 5,
            negative: 5,
            ns_exponent: 0.75,
            sample: 1e-3,
            epochs: 10,
            alpha: 0.025,
            min_alpha: 0.0001,
            min_count: 5,
            seed: 1,
            infer_epochs: 10,
            max_tokens: 1000,
        }
    }
}

/// A trained model: vocabulary, input word vectors and output weights (both V x dim,
/// row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct Pvdm {
    pub config: PvdmConfig,
    pub vocab: Vocab,
    pub word_vectors: Vec<f32>,
    pub output_weights: Vec<f32>,
    /// What drawing negatives and down-sampling read, derived from the vocabulary.
    tables: Tables,
}

/// The cumulative unigram^ns_exponent distribution, a guide into it, and the
/// down-sampling keep probabilities: all functions of the vocabulary and config, made
/// once per model rather than once per sentence.
#[derive(Debug, Clone, PartialEq)]
struct Tables {
    cumulative: Vec<f64>,
    /// `guide[b]` is the first index whose cumulative value exceeds bucket b's start:
    /// a draw in bucket b lands in `guide[b]..=guide[b + 1]`, so the binary search runs
    /// over a few entries instead of the whole vocabulary (a tenth of an inference was
    /// that search).
    guide: Vec<u32>,
    /// (the `sample` they were made for, keep probability per word).
    keep: (f64, Vec<f64>),
}

impl Tables {
    fn new(vocab: &Vocab, config: &PvdmConfig) -> Self {
        let cumulative = cumulative(vocab, config.ns_exponent);
        let total = cumulative.last().copied().unwrap_or(1.0);
        let buckets = (4 * cumulative.len()).clamp(1, 1 << 16);
        let guide = (0..=buckets)
            .map(|b| {
                let start = total * b as f64 / buckets as f64;
                cumulative.partition_point(|c| *c <= start) as u32
            })
            .collect();
        Self {
            keep: (config.sample, keep_probabilities(vocab, config.sample)),
            cumulative,
            guide,
        }
    }

    /// `cumulative.partition_point(|c| c <= x)`, found inside x's bucket; the answer
    /// is checked against its neighbours and, should rounding at a bucket's edge put
    /// it elsewhere, searched for over the whole table, so it is always that index.
    fn index_of(&self, x: f64) -> usize {
        let c = &self.cumulative;
        let total = c.last().copied().unwrap_or(1.0);
        let buckets = self.guide.len() - 1;
        let b = ((x / total * buckets as f64) as usize).min(buckets - 1);
        let (lo, hi) = (self.guide[b] as usize, self.guide[b + 1] as usize);
        let hi = (hi + 1).min(c.len());
        let lo = lo.min(hi);
        let i = lo + c[lo..hi].partition_point(|v| *v <= x);
        let fits = (i == 0 || c[i - 1] <= x) && (i == c.len() || c[i] > x);
        if fits {
            i
        } else {
            c.partition_point(|v| *v <= x)
        }
    }
}

/// What training did.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    pub sentences: usize,
    pub vocab_size: usize,
    /// Predicted words over all epochs (after down-sampling).
    pub predictions: u64,
    /// Vectors of the training sentences (sentences x dim), for self-retrieval checks.
    pub sentence_vectors: Vec<f32>,
}

/// A sentence's vector and what happened on the way.
#[derive(Debug, Clone, PartialEq)]
pub struct Inference {
    pub vector: Vec<f32>,
    pub known_tokens: usize,
    /// Words not in the vocabulary, in order of appearance (ignored by the model).
    pub unknown: Vec<String>,
    /// Whether the sentence was cut to `max_tokens`.
    pub truncated: bool,
}

impl Inference {
    /// No known word: the vector is all zeros, it carries no information.
    pub fn is_empty(&self) -> bool {
        self.known_tokens == 0
    }
}

/// Read-write weights while training, read-only ones while inferring.
enum Weights<'a> {
    Train {
        w_in: &'a mut [f32],
        w_out: &'a mut [f32],
    },
    Frozen {
        w_in: &'a [f32],
        w_out: &'a [f32],
        /// The dot products side by side ([`dots`]); off, one at a time as in
        /// training (the reference a test compares with).
        side_by_side: bool,
    },
}

impl Weights<'_> {
    fn w_in(&self) -> &[f32] {
        match self {
            Weights::Train { w_in, .. } => w_in,
            Weights::Frozen { w_in, .. } => w_in,
        }
    }
    fn w_out(&self) -> &[f32] {
        match self {
            Weights::Train { w_out, .. } => w_out,
            Weights::Frozen { w_out, .. } => w_out,
        }
    }
}

fn sigmoid(x: f32) -> f32 {
    // word2vec clips at |x| = 6, where the gradient is negligible.
    1.0 / (1.0 + (-x.clamp(-6.0, 6.0)).exp())
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `dot(h, row of word)` for each word into `out`, up to eight at a time: each product
/// is summed in the same order as [`dot`] sums it (so the results are bit-identical),
/// but independent chains of additions run side by side where one chain waits on each
/// addition's latency (one 200-d dot product is 200 dependent additions). A position
/// has the target and up to five negatives, so all its products share one pass.
fn dots(h: &[f32], w: &[f32], words: &[(u32, f32)], out: &mut Vec<f32>) {
    let dim = h.len();
    out.clear();
    let row = |word: u32| &w[word as usize * dim..(word as usize + 1) * dim];
    for g in words.chunks(8) {
        // A short group repeats its last row; the extra lanes' results are dropped.
        let rows = std::array::from_fn(|j| row(g[j.min(g.len() - 1)].0));
        out.extend_from_slice(&dots8(h, rows)[..g.len()]);
    }
}

/// Eight dot products of `h` with `rows`, each summed in [`dot`]'s order. On x86-64
/// the rows are read four floats at a time and transposed in registers, so that lane
/// j of one vector accumulates row j's products: the same multiplications and
/// additions, in the same order, as eight scalar chains (SSE2 is part of x86-64, so
/// nothing needs detecting).
fn dots8(h: &[f32], rows: [&[f32]; 8]) -> [f32; 8] {
    let dim = h.len();
    let rows = rows.map(|r| &r[..dim]);
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{
            _mm_add_ps, _mm_loadu_ps, _mm_movehl_ps, _mm_movelh_ps, _mm_mul_ps, _mm_set1_ps,
            _mm_storeu_ps, _mm_unpackhi_ps, _mm_unpacklo_ps,
        };
        let blocks = dim / 4;
        let mut out = [0.0f32; 8];
        // SAFETY: every row was cut to `dim` floats above and each load reads the four
        // at i..i + 4 with i + 4 <= dim; the stores write the 8 floats of `out`.
        unsafe {
            let p = rows.map(|r| r.as_ptr());
            let mut lo = _mm_set1_ps(-0.0);
            let mut hi = _mm_set1_ps(-0.0);
            let mut i = 0;
            while i + 4 <= dim {
                // Columns k of rows 0-3 (then 4-7): [r0[i+k], r1[i+k], r2[i+k], r3[i+k]].
                let t0 = _mm_unpacklo_ps(_mm_loadu_ps(p[0].add(i)), _mm_loadu_ps(p[1].add(i)));
                let t1 = _mm_unpacklo_ps(_mm_loadu_ps(p[2].add(i)), _mm_loadu_ps(p[3].add(i)));
                let t2 = _mm_unpackhi_ps(_mm_loadu_ps(p[0].add(i)), _mm_loadu_ps(p[1].add(i)));
                let t3 = _mm_unpackhi_ps(_mm_loadu_ps(p[2].add(i)), _mm_loadu_ps(p[3].add(i)));
                let u0 = _mm_unpacklo_ps(_mm_loadu_ps(p[4].add(i)), _mm_loadu_ps(p[5].add(i)));
                let u1 = _mm_unpacklo_ps(_mm_loadu_ps(p[6].add(i)), _mm_loadu_ps(p[7].add(i)));
                let u2 = _mm_unpackhi_ps(_mm_loadu_ps(p[4].add(i)), _mm_loadu_ps(p[5].add(i)));
                let u3 = _mm_unpackhi_ps(_mm_loadu_ps(p[6].add(i)), _mm_loadu_ps(p[7].add(i)));
                let x0 = _mm_set1_ps(h[i]);
                let x1 = _mm_set1_ps(h[i + 1]);
                let x2 = _mm_set1_ps(h[i + 2]);
                let x3 = _mm_set1_ps(h[i + 3]);
                lo = _mm_add_ps(lo, _mm_mul_ps(x0, _mm_movelh_ps(t0, t1)));
                hi = _mm_add_ps(hi, _mm_mul_ps(x0, _mm_movelh_ps(u0, u1)));
                lo = _mm_add_ps(lo, _mm_mul_ps(x1, _mm_movehl_ps(t1, t0)));
                hi = _mm_add_ps(hi, _mm_mul_ps(x1, _mm_movehl_ps(u1, u0)));
                lo = _mm_add_ps(lo, _mm_mul_ps(x2, _mm_movelh_ps(t2, t3)));
                hi = _mm_add_ps(hi, _mm_mul_ps(x2, _mm_movelh_ps(u2, u3)));
                lo = _mm_add_ps(lo, _mm_mul_ps(x3, _mm_movehl_ps(t3, t2)));
                hi = _mm_add_ps(hi, _mm_mul_ps(x3, _mm_movehl_ps(u3, u2)));
                i += 4;
            }
            _mm_storeu_ps(out.as_mut_ptr(), lo);
            _mm_storeu_ps(out.as_mut_ptr().add(4), hi);
        }
        for (o, r) in out.iter_mut().zip(&rows) {
            for i in 4 * blocks..dim {
                *o += h[i] * r[i];
            }
        }
        out
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        dots_of::<8>(h, rows)
    }
}

#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
fn dots_of<const N: usize>(h: &[f32], rows: [&[f32]; N]) -> [f32; N] {
    // -0.0 is where `Iterator::sum` of floats starts.
    let mut acc = [-0.0f32; N];
    let rows = rows.map(|r| &r[..h.len()]);
    for (i, &x) in h.iter().enumerate() {
        for j in 0..N {
            acc[j] += x * rows[j][i];
        }
    }
    acc
}

fn axpy(y: &mut [f32], a: f32, x: &[f32]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// A fresh sentence vector, as gensim initialises them: uniform in +-0.5 / dim.
fn init_vector(rng: &mut Rng, dim: usize) -> Vec<f32> {
    (0..dim)
        .map(|_| ((rng.uniform() - 0.5) / dim as f64) as f32)
        .collect()
}

impl Pvdm {
    /// Trains on `sentences` (one string each).
    pub fn train(
        sentences: &[String],
        config: PvdmConfig,
    ) -> Result<(Self, TrainReport), TextError> {
        let toks: Vec<Vec<String>> = sentences
            .iter()
            .map(|s| {
                let mut t = tokens(s);
                t.truncate(config.max_tokens);
                t
            })
            .collect();
        let vocab = Vocab::build(toks.iter().map(|t| t.as_slice()), config.min_count);
        if vocab.is_empty() {
            return Err(TextError::EmptyCorpus {
                min_count: config.min_count,
            });
        }
        let ids: Vec<Vec<u32>> = toks
            .iter()
            .map(|t| t.iter().filter_map(|w| vocab.get(w)).collect())
            .collect();
        let dim = config.dim;
        let mut rng = Rng::for_stream(config.seed, &[0x9D0C]);
        let mut word_vectors: Vec<f32> = (0..vocab.len())
            .flat_map(|_| init_vector(&mut rng, dim))
            .collect();
        let mut output_weights = vec![0.0f32; vocab.len() * dim];
        let mut docs: Vec<f32> = (0..ids.len())
            .flat_map(|_| init_vector(&mut rng, dim))
            .collect();
        let mut model = Self {
            config,
            tables: Tables::new(&vocab, &config),
            vocab,
            word_vectors: Vec::new(),
            output_weights: Vec::new(),
        };
        let keep = model.keep_probabilities().into_owned();
        let mut kept = Vec::new();
        let total = (config.epochs * ids.len()).max(1) as f32;
        let mut predictions = 0u64;
        let mut scratch = Scratch::new(dim);
        for epoch in 0..config.epochs {
            for (d, sentence) in ids.iter().enumerate() {
                let progress = (epoch * ids.len() + d) as f32 / total;
                let alpha = config.alpha - (config.alpha - config.min_alpha) * progress;
                subsample(sentence, &keep, &mut rng, &mut kept);
                let mut w = Weights::Train {
                    w_in: &mut word_vectors,
                    w_out: &mut output_weights,
                };
                let doc = &mut docs[d * dim..(d + 1) * dim];
                predictions +=
                    model.sentence_pass(&mut w, doc, &kept, alpha, &mut rng, &mut scratch);
            }
        }
        model.word_vectors = word_vectors;
        model.output_weights = output_weights;
        let report = TrainReport {
            sentences: ids.len(),
            vocab_size: model.vocab.len(),
            predictions,
            sentence_vectors: docs,
        };
        Ok((model, report))
    }

    /// The vector of a new sentence, with the word and output weights frozen. The same
    /// text always gives the same vector, in any process on any machine.
    pub fn infer(&self, text: &str) -> Inference {
        self.infer_with(text, true)
    }

    fn infer_with(&self, text: &str, side_by_side: bool) -> Inference {
        let cfg = &self.config;
        let mut toks = tokens(text);
        let truncated = toks.len() > cfg.max_tokens;
        toks.truncate(cfg.max_tokens);
        let mut unknown = Vec::new();
        let mut ids = Vec::with_capacity(toks.len());
        for t in &toks {
            match self.vocab.get(t) {
                Some(i) => ids.push(i),
                None => unknown.push(t.clone()),
            }
        }
        if ids.is_empty() {
            return Inference {
                vector: vec![0.0; cfg.dim],
                known_tokens: 0,
                unknown,
                truncated,
            };
        }
        // Seeded by the tokens, not the raw text: "Put the milk away." and
        // "put the milk away" are one sentence to the model, so one vector.
        let mut rng = Rng::for_stream(cfg.seed, &[0x1AFE, hash_str(&toks.join(" "))]);
        let mut doc = init_vector(&mut rng, cfg.dim);
        let keep = self.keep_probabilities();
        let mut scratch = Scratch::new(cfg.dim);
        let mut kept = Vec::with_capacity(ids.len());
        let epochs = cfg.infer_epochs.max(1);
        for e in 0..epochs {
            let alpha = cfg.alpha - (cfg.alpha - cfg.min_alpha) * e as f32 / epochs as f32;
            subsample(&ids, &keep, &mut rng, &mut kept);
            let mut w = Weights::Frozen {
                w_in: &self.word_vectors,
                w_out: &self.output_weights,
                side_by_side,
            };
            self.sentence_pass(&mut w, &mut doc, &kept, alpha, &mut rng, &mut scratch);
        }
        Inference {
            vector: doc,
            known_tokens: ids.len(),
            unknown,
            truncated,
        }
    }

    /// Probability of keeping each word under down-sampling, from the tables unless
    /// `config.sample` was changed since they were made.
    fn keep_probabilities(&self) -> std::borrow::Cow<'_, [f64]> {
        let (sample, keep) = &self.tables.keep;
        if *sample == self.config.sample {
            std::borrow::Cow::Borrowed(keep)
        } else {
            std::borrow::Cow::Owned(keep_probabilities(&self.vocab, self.config.sample))
        }
    }

    fn negative_sample(&self, rng: &mut Rng) -> u32 {
        let c = &self.tables.cumulative;
        let x = rng.uniform() * c.last().copied().unwrap_or(1.0);
        self.tables.index_of(x).min(c.len() - 1) as u32
    }

    /// One pass of PV-DM over a sentence (word ids after down-sampling): each word is
    /// predicted from the mean of the sentence vector and its context words. Returns
    /// the number of predictions.
    fn sentence_pass(
        &self,
        w: &mut Weights<'_>,
        doc: &mut [f32],
        ids: &[u32],
        alpha: f32,
        rng: &mut Rng,
        s: &mut Scratch,
    ) -> u64 {
        let dim = self.config.dim;
        for pos in 0..ids.len() {
            let shrink = rng.below(self.config.window.max(1));
            let reach = self.config.window - shrink;
            let lo = pos.saturating_sub(reach);
            let hi = (pos + reach + 1).min(ids.len());
            s.context.clear();
            s.context
                .extend((lo..hi).filter(|&j| j != pos).map(|j| ids[j]));
            // h = mean(doc, context words)
            s.h.copy_from_slice(doc);
            for &c in &s.context {
                axpy(
                    &mut s.h,
                    1.0,
                    &w.w_in()[c as usize * dim..(c as usize + 1) * dim],
                );
            }
            let inv = 1.0 / (1 + s.context.len()) as f32;
            s.h.iter_mut().for_each(|x| *x *= inv);
            s.err.iter_mut().for_each(|x| *x = 0.0);
            let target = ids[pos];
            if let Weights::Frozen {
                w_out,
                side_by_side: true,
                ..
            } = w
            {
                // Inference: the output weights do not move within the position, so
                // the draws can come first and the dot products run side by side.
                s.words.clear();
                s.words.push((target, 1.0));
                for _ in 0..self.config.negative {
                    let n = self.negative_sample(rng);
                    if n != target {
                        s.words.push((n, 0.0));
                    }
                }
                dots(&s.h, w_out, &s.words, &mut s.dots);
                for (&(word, label), &d) in s.words.iter().zip(&s.dots) {
                    let row = word as usize * dim..(word as usize + 1) * dim;
                    let g = (label - sigmoid(d)) * alpha;
                    axpy(&mut s.err, g, &w_out[row]);
                }
                axpy(doc, 1.0, &s.err);
                continue;
            }
            for k in 0..=self.config.negative {
                let (word, label) = if k == 0 {
                    (target, 1.0)
                } else {
                    let n = self.negative_sample(rng);
                    if n == target {
                        continue;
                    }
                    (n, 0.0)
                };
                let row = word as usize * dim..(word as usize + 1) * dim;
                let g = (label - sigmoid(dot(&s.h, &w.w_out()[row.clone()]))) * alpha;
                axpy(&mut s.err, g, &w.w_out()[row.clone()]);
                if let Weights::Train { w_out, .. } = w {
                    axpy(&mut w_out[row], g, &s.h);
                }
            }
            // word2vec's CBOW-mean gives each input the whole error, not a share.
            axpy(doc, 1.0, &s.err);
            if let Weights::Train { w_in, .. } = w {
                for &c in &s.context {
                    axpy(
                        &mut w_in[c as usize * dim..(c as usize + 1) * dim],
                        1.0,
                        &s.err,
                    );
                }
            }
        }
        ids.len() as u64
    }

    /// Writes the model as safetensors: `word_vectors` and `output_weights` (F32,
    /// V x dim), with the config and vocabulary as JSON in the header metadata.
    pub fn save(&self, path: &Path) -> Result<(), TextError> {
        let bad = |message: String| TextError::BadModel {
            path: path.to_path_buf(),
            message,
        };
        let (v, d) = (self.vocab.len(), self.config.dim);
        let wv: Vec<u8> = self
            .word_vectors
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        let ow: Vec<u8> = self
            .output_weights
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        // One metadata entry: safetensors writes the map in hash order, and two
        // entries would make the same model different files.
        let mut meta = std::collections::HashMap::new();
        meta.insert(
            "pvdm".to_string(),
            serde_json::json!({ "config": self.config, "vocab": self.vocab }).to_string(),
        );
        let tensors = [
            (
                "output_weights",
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![v, d], &ow),
            ),
            (
                "word_vectors",
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![v, d], &wv),
            ),
        ];
        let mut views = Vec::new();
        for (name, t) in tensors {
            views.push((name, t.map_err(|e| bad(e.to_string()))?));
        }
        let bytes = safetensors::serialize(views, Some(meta)).map_err(|e| bad(e.to_string()))?;
        std::fs::write(path, bytes).map_err(|error| TextError::Io {
            path: path.to_path_buf(),
            error,
        })
    }

    /// Reads a model written by [`Pvdm::save`], checking names, dtypes and shapes.
    pub fn load(path: &Path) -> Result<Self, TextError> {
        let bad = |message: String| TextError::BadModel {
            path: path.to_path_buf(),
            message,
        };
        let bytes = std::fs::read(path).map_err(|error| TextError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        let (_, header) =
            safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
        let meta = header.metadata().clone().unwrap_or_default();
        let entry: serde_json::Value = serde_json::from_str(
            meta.get("pvdm")
                .ok_or_else(|| bad("no pvdm entry in the header".into()))?,
        )
        .map_err(|e| bad(format!("header: {e}")))?;
        let config: PvdmConfig = serde_json::from_value(entry["config"].clone())
            .map_err(|e| bad(format!("config: {e}")))?;
        let raw: Vocab = serde_json::from_value(entry["vocab"].clone())
            .map_err(|e| bad(format!("vocab: {e}")))?;
        if raw.words.len() != raw.counts.len() || raw.words.is_empty() {
            return Err(bad(
                "vocab: words and counts differ in length or are empty".into()
            ));
        }
        let vocab = Vocab::from_parts(raw.words, raw.counts);
        let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
        let read = |name: &str| -> Result<Vec<f32>, TextError> {
            let t = st.tensor(name).map_err(|e| bad(format!("{name}: {e}")))?;
            if t.dtype() != safetensors::Dtype::F32 {
                return Err(bad(format!("{name}: dtype {:?}, expected F32", t.dtype())));
            }
            if t.shape() != [vocab.len(), config.dim] {
                return Err(bad(format!(
                    "{name}: shape {:?}, expected [{}, {}]",
                    t.shape(),
                    vocab.len(),
                    config.dim
                )));
            }
            Ok(t.data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect())
        };
        let word_vectors = read("word_vectors")?;
        let output_weights = read("output_weights")?;
        if word_vectors
            .iter()
            .chain(&output_weights)
            .any(|x| !x.is_finite())
        {
            return Err(bad("weights hold NaN or infinity".into()));
        }
        Ok(Self {
            tables: Tables::new(&vocab, &config),
            config,
            vocab,
            word_vectors,
            output_weights,
        })
    }
}

/// Per-call buffers, reused across positions.
struct Scratch {
    h: Vec<f32>,
    err: Vec<f32>,
    context: Vec<u32>,
    /// Inference: (word, label) of the target and the negative samples, their dots.
    words: Vec<(u32, f32)>,
    dots: Vec<f32>,
}

impl Scratch {
    fn new(dim: usize) -> Self {
        Self {
            h: vec![0.0; dim],
            err: vec![0.0; dim],
            context: Vec::new(),
            words: Vec::new(),
            dots: Vec::new(),
        }
    }
}

fn cumulative(vocab: &Vocab, exponent: f64) -> Vec<f64> {
    let mut acc = 0.0;
    vocab
        .counts
        .iter()
        .map(|&c| {
            acc += (c as f64).powf(exponent);
            acc
        })
        .collect()
}

/// Word2vec's formula for the probability of keeping each word under down-sampling.
fn keep_probabilities(vocab: &Vocab, sample: f64) -> Vec<f64> {
    let t = sample * vocab.total() as f64;
    vocab
        .counts
        .iter()
        .map(|&c| {
            if sample <= 0.0 {
                1.0
            } else {
                (((c as f64 / t).sqrt() + 1.0) * t / c as f64).min(1.0)
            }
        })
        .collect()
}

/// The words of `ids` that down-sampling keeps, into `kept`.
fn subsample(ids: &[u32], keep: &[f64], rng: &mut Rng, kept: &mut Vec<u32>) {
    // One draw per word always, so the stream does not depend on the outcomes.
    kept.clear();
    kept.extend(ids.iter().copied().filter(|&i| {
        let u = rng.uniform();
        u < keep[i as usize]
    }));
}

/// Cosine similarity.
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    let n = (dot(a, a) * dot(b, b)).sqrt();
    if n > 0.0 { dot(a, b) / n } else { 0.0 }
}

// The tests train on the grammar corpus, which is the generator's.
#[cfg(all(test, feature = "train"))]
mod tests {
    use super::*;

    fn small_config() -> PvdmConfig {
        PvdmConfig {
            dim: 32,
            epochs: 20,
            min_count: 2,
            infer_epochs: 40,
            ..PvdmConfig::paper()
        }
    }

    fn corpus(n: usize) -> Vec<String> {
        let mut out = Vec::new();
        crate::dataset::language::write_corpus(&mut out, n, 5).expect("corpus");
        String::from_utf8(out)
            .expect("utf-8")
            .lines()
            .map(str::to_string)
            .collect()
    }

    #[test]
    fn side_by_side_dot_products_give_the_same_bits() {
        let c = corpus(400);
        let (m, _) = Pvdm::train(&c, small_config()).expect("train");
        for text in c
            .iter()
            .take(60)
            .chain([&"put the the the cup".to_string()])
        {
            let a = m.infer_with(text, true);
            let b = m.infer_with(text, false);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.vector), bits(&b.vector), "{text}");
        }
        // Groups of eight and a short last group, against `dot`; dimensions that are
        // and are not a multiple of the four floats read at once.
        for dim in [32, 7, 13, 200] {
            let h: Vec<f32> = (0..dim).map(|i| (i as f32 * 0.37).sin()).collect();
            let w: Vec<f32> = (0..11 * dim)
                .map(|i| (i as f32 * 0.11).cos() * 1e-3)
                .collect();
            for n in 0..18 {
                let words: Vec<(u32, f32)> = (0..n).map(|i| (i * 3 % 11, 0.0)).collect();
                let mut out = Vec::new();
                dots(&h, &w, &words, &mut out);
                assert_eq!(out.len(), words.len());
                for (&(word, _), d) in words.iter().zip(&out) {
                    let row = &w[word as usize * dim..(word as usize + 1) * dim];
                    assert_eq!(d.to_bits(), dot(&h, row).to_bits(), "dim {dim}, {n} words");
                }
            }
        }
    }

    #[test]
    fn the_guided_negative_draw_is_the_binary_search() {
        let c = corpus(400);
        let (m, _) = Pvdm::train(&c, small_config()).expect("train");
        let t = &m.tables;
        let total = *t.cumulative.last().expect("a vocabulary");
        let mut rng = Rng::new(5);
        // Random draws, every entry and both sides of it, and the ends.
        let mut xs: Vec<f64> = (0..20_000).map(|_| rng.uniform() * total).collect();
        for &c in &t.cumulative {
            xs.extend([c, c.next_down(), c.next_up()]);
        }
        xs.extend([0.0, total, total.next_down()]);
        for x in xs {
            assert_eq!(
                t.index_of(x),
                t.cumulative.partition_point(|v| *v <= x),
                "x = {x}"
            );
        }
    }

    #[test]
    fn training_and_inference_are_deterministic() {
        let c = corpus(400);
        let (a, ra) = Pvdm::train(&c, small_config()).expect("train");
        let (b, rb) = Pvdm::train(&c, small_config()).expect("train");
        assert_eq!(a, b);
        assert_eq!(ra, rb);
        let x = a.infer("Please put the milk on the shelf.");
        let y = b.infer("please put the milk on the shelf");
        assert_eq!(x.vector, y.vector, "same tokens, same vector");
        assert!(x.vector.iter().all(|v| v.is_finite()));
        assert!(x.vector.iter().any(|v| *v != 0.0));
    }

    #[test]
    fn unknown_empty_and_long_sentences_are_reported() {
        let (m, _) = Pvdm::train(&corpus(300), small_config()).expect("train");
        let r = m.infer("put the flibbertigibbet on the table");
        assert_eq!(r.unknown, vec!["flibbertigibbet"]);
        assert!(!r.is_empty() && !r.truncated);
        let e = m.infer("");
        assert!(e.is_empty() && e.vector.iter().all(|v| *v == 0.0));
        let e = m.infer("zzz qqq ?!");
        assert!(e.is_empty());
        assert_eq!(e.unknown, vec!["zzz", "qqq"]);
        let long = "put the milk on the table ".repeat(400);
        let l = m.infer(&long);
        assert!(l.truncated && l.known_tokens == 1000);
    }

    #[test]
    fn similar_sentences_get_similar_vectors() {
        let (m, report) = Pvdm::train(&corpus(3000), small_config()).expect("train");
        assert!(report.vocab_size > 100);
        let a = m.infer("Put the milk carton on the shelf.").vector;
        let b = m.infer("Place the milk on the bookshelf.").vector;
        let c = m.infer("The robot is holding the towel.").vector;
        assert!(
            cosine(&a, &b) > cosine(&a, &c),
            "{} vs {}",
            cosine(&a, &b),
            cosine(&a, &c)
        );
    }

    #[test]
    fn inferred_training_sentences_land_near_their_own_vectors() {
        // The usual sanity check of paragraph vectors: re-infer training sentences and
        // look for each one's trained vector among the nearest. The grammar repeats
        // itself ("The robot is holding the ..."), so near-duplicates crowd the top.
        let c = corpus(3000);
        let cfg = small_config();
        let (m, r) = Pvdm::train(&c, cfg).expect("train");
        let d = cfg.dim;
        let mut top10 = 0;
        for (i, sentence) in c.iter().enumerate().take(200) {
            let v = m.infer(sentence).vector;
            let own = cosine(&v, &r.sentence_vectors[i * d..(i + 1) * d]);
            let better = (0..c.len())
                .filter(|&j| cosine(&v, &r.sentence_vectors[j * d..(j + 1) * d]) > own)
                .count();
            if better < 10 {
                top10 += 1;
            }
        }
        // Measured 130 of 200 at this size (seed 5 corpus, 32-d).
        assert!(top10 >= 100, "only {top10} of 200 within their 10 nearest");
    }

    #[test]
    fn save_and_load_round_trip_and_reject_damage() {
        let (m, _) = Pvdm::train(&corpus(200), small_config()).expect("train");
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("pvdm.safetensors");
        m.save(&p).expect("save");
        let back = Pvdm::load(&p).expect("load");
        assert_eq!(back, m);
        assert_eq!(
            back.infer("move the cup to the desk"),
            m.infer("move the cup to the desk")
        );
        let bytes = std::fs::read(&p).expect("read");
        std::fs::write(&p, &bytes[..bytes.len() / 2]).expect("truncate");
        assert!(matches!(Pvdm::load(&p), Err(TextError::BadModel { .. })));
        std::fs::write(&p, b"garbage").expect("write");
        assert!(matches!(Pvdm::load(&p), Err(TextError::BadModel { .. })));
        assert!(matches!(
            Pvdm::load(&dir.path().join("none")),
            Err(TextError::Io { .. })
        ));
    }

    #[test]
    fn an_empty_corpus_is_an_error() {
        let r = Pvdm::train(&["".to_string(), "?".to_string()], small_config());
        assert!(matches!(r, Err(TextError::EmptyCorpus { .. })));
    }
}
