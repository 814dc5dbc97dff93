//! Training of the extractor E on the depth images and their metadata (the paper's
//! "extractor" section): the loop that keeps the best validation epoch, its record,
//! the targets of E's optional heads, and accuracy; the network is in
//! [`crate::model::extractor`].

use serde::{Deserialize, Serialize};

use candle_core::{D, Device, Tensor};

use crate::error::ModelError;
use crate::model::extractor::*;
use crate::rng::Rng;
use crate::train::cnn::FastE;
use crate::train::plain::AdamConfig;
use crate::train::reference::extractor::Extractor;
use crate::train::reference::layers::cross_entropy;

/// Accuracies and loss per epoch, and where the best validation accuracy was.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtractorHistory {
    pub train_loss: Vec<f64>,
    pub train_acc: Vec<f64>,
    pub valid_acc: Vec<f64>,
    pub best_epoch: usize,
    pub best_valid_acc: f64,
    pub seconds: f64,
}

/// Targets of E's optional heads, one per training input.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AuxTargets {
    /// Furniture kind in view (0..[`KINDS`]).
    pub kinds: Option<Vec<u32>>,
    /// Free square / [`SPACE_HEAD_MAX_M`](crate::measure::SPACE_HEAD_MAX_M) clamped to 1, and the share in view.
    pub spaces: Option<Vec<[f32; 2]>>,
}

/// Trains E on `train` with cross-entropy, keeping the weights of the epoch with the
/// best accuracy on `valid` (the first such epoch). `progress` is called after each
/// epoch with (epoch, train loss, valid accuracy). The heads beside the class head
/// learn from `aux` (one entry per training input). The steps run on
/// [`crate::train::cnn::FastE`]; [`train_extractor_candle`] is the same loop on candle's
/// autograd (the same draws and steps, other rounding).
pub fn train_extractor(
    config: ExtractorConfig,
    training: ExtractorTraining,
    train: (&[&VisualInput], &[u32]),
    aux: &AuxTargets,
    valid: (&[&VisualInput], &[u32]),
    progress: impl FnMut(usize, f64, f64),
) -> Result<(Extractor, ExtractorHistory), ModelError> {
    check_aux(&config, train.0.len(), aux)?;
    let start = std::time::Instant::now();
    let e = Extractor::new(config, training.seed)?;
    let mut l = FastLoop {
        fast: FastE::from_candle(&e)?,
        adam: AdamConfig::new(training.lr, training.beta1, training.beta2),
        config,
        aux,
    };
    let (mut history, best) = epochs(&mut l, training, train, valid, progress)?;
    l.fast.restore(&best);
    l.fast.write_to(&e)?;
    history.seconds = start.elapsed().as_secs_f64();
    Ok((e, history))
}

/// [`train_extractor`] on candle's autograd, as the shipped models' E was trained.
pub fn train_extractor_candle(
    config: ExtractorConfig,
    training: ExtractorTraining,
    train: (&[&VisualInput], &[u32]),
    aux: &AuxTargets,
    valid: (&[&VisualInput], &[u32]),
    progress: impl FnMut(usize, f64, f64),
) -> Result<(Extractor, ExtractorHistory), ModelError> {
    check_aux(&config, train.0.len(), aux)?;
    let start = std::time::Instant::now();
    let e = Extractor::new(config, training.seed)?;
    let adam = crate::train::reference::layers::Adam::new(
        e.params.trainable(),
        training.lr,
        training.beta1,
        training.beta2,
    )?;
    let mut l = CandleLoop { e: &e, adam, aux };
    let (mut history, best) = epochs(&mut l, training, train, valid, progress)?;
    e.params.restore(&best)?;
    history.seconds = start.elapsed().as_secs_f64();
    Ok((e, history))
}

/// What differs between the two training loops: one step, the validation accuracy
/// and a copy of the weights.
trait StepLoop {
    type Snapshot;
    /// One step on a batch (rows `chunk` of the training split): its mean loss and
    /// the predicted class of each row.
    fn step(
        &mut self,
        chunk: &[usize],
        inputs: &[&VisualInput],
        labels: &[u32],
        rng: &mut Rng,
    ) -> Result<(f64, Vec<u32>), ModelError>;
    fn accuracy(&mut self, valid: (&[&VisualInput], &[u32])) -> Result<f64, ModelError>;
    fn snapshot(&self) -> Result<Self::Snapshot, ModelError>;
}

/// The epochs both loops share: the shuffle and batches (same draws, same order), the
/// finiteness check, the history and the best validation epoch's snapshot.
fn epochs<L: StepLoop>(
    l: &mut L,
    training: ExtractorTraining,
    (xs, ys): (&[&VisualInput], &[u32]),
    valid: (&[&VisualInput], &[u32]),
    mut progress: impl FnMut(usize, f64, f64),
) -> Result<(ExtractorHistory, L::Snapshot), ModelError> {
    let mut rng = Rng::for_stream(training.seed, &[0xE, 1]);
    let mut order: Vec<usize> = (0..xs.len()).collect();
    let mut history = ExtractorHistory::new();
    let mut best = l.snapshot()?;
    for epoch in 0..training.epochs {
        rng.shuffle(&mut order);
        let (mut loss_sum, mut correct, mut seen) = (0.0, 0usize, 0usize);
        for chunk in order.chunks(training.batch) {
            // A batch of one has no batch statistics for BN.
            if chunk.len() < 2 {
                continue;
            }
            let inputs: Vec<&VisualInput> = chunk.iter().map(|&i| xs[i]).collect();
            let labels: Vec<u32> = chunk.iter().map(|&i| ys[i]).collect();
            let (loss, pred) = l.step(chunk, &inputs, &labels, &mut rng)?;
            if !loss.is_finite() {
                return Err(ModelError::BadInput(format!(
                    "extractor training diverged at epoch {epoch} (loss {loss})"
                )));
            }
            loss_sum += loss * chunk.len() as f64;
            correct += pred.iter().zip(&labels).filter(|(a, b)| a == b).count();
            seen += chunk.len();
        }
        let acc = l.accuracy(valid)?;
        if history.record(epoch, loss_sum, correct, seen, acc) {
            best = l.snapshot()?;
        }
        progress(epoch, history.train_loss[epoch], acc);
    }
    Ok((history, best))
}

struct FastLoop<'a> {
    fast: FastE,
    adam: AdamConfig,
    config: ExtractorConfig,
    aux: &'a AuxTargets,
}

impl StepLoop for FastLoop<'_> {
    type Snapshot = Vec<Vec<f32>>;

    fn step(
        &mut self,
        chunk: &[usize],
        inputs: &[&VisualInput],
        labels: &[u32],
        rng: &mut Rng,
    ) -> Result<(f64, Vec<u32>), ModelError> {
        let kinds: Option<Vec<u32>> = (self.aux.kinds.as_ref())
            .filter(|_| self.config.kind_head)
            .map(|k| chunk.iter().map(|&i| k[i]).collect());
        let spaces: Option<Vec<[f32; 2]>> = (self.aux.spaces.as_ref())
            .filter(|_| self.config.space_head)
            .map(|s| chunk.iter().map(|&i| s[i]).collect());
        self.fast.forward(inputs, Some(rng))?;
        let step = self
            .fast
            .loss_backward(labels, kinds.as_deref(), spaces.as_deref());
        // A non-finite loss stops training before the step would spread it.
        if step.loss.is_finite() {
            self.adam.step(self.fast.params_mut());
        }
        Ok((f64::from(step.loss), step.pred))
    }

    fn accuracy(&mut self, (xs, ys): (&[&VisualInput], &[u32])) -> Result<f64, ModelError> {
        let (_, probs) = self.fast.features(xs)?;
        Ok(share_correct(&probs, self.config.classes, ys))
    }

    fn snapshot(&self) -> Result<Self::Snapshot, ModelError> {
        Ok(self.fast.snapshot())
    }
}

struct CandleLoop<'a> {
    e: &'a Extractor,
    adam: crate::train::reference::layers::Adam,
    aux: &'a AuxTargets,
}

impl StepLoop for CandleLoop<'_> {
    type Snapshot = Vec<Tensor>;

    fn step(
        &mut self,
        chunk: &[usize],
        inputs: &[&VisualInput],
        labels: &[u32],
        rng: &mut Rng,
    ) -> Result<(f64, Vec<u32>), ModelError> {
        let e = self.e;
        let (planes, meta) = e.batch(inputs)?;
        let (logits, feature) = e.forward(&planes, &meta, Some(rng))?;
        let target = Tensor::new(labels, &Device::Cpu)?;
        let mut loss = cross_entropy(&logits, &target)?;
        if let (Some(head), Some(kinds)) = (&e.kind, &self.aux.kinds) {
            let k: Vec<u32> = chunk.iter().map(|&i| kinds[i]).collect();
            let kt = Tensor::new(k.as_slice(), &Device::Cpu)?;
            loss = (loss + cross_entropy(&head.forward(&feature)?, &kt)?)?;
        }
        if let (Some(head), Some(spaces)) = (&e.space, &self.aux.spaces) {
            let t: Vec<f32> = chunk.iter().flat_map(|&i| spaces[i]).collect();
            let tt = Tensor::from_vec(t, (chunk.len(), 2), &Device::Cpu)?;
            let err = (head.forward(&feature)? - tt)?.sqr()?.mean_all()?;
            loss = (loss + (err * SPACE_HEAD_WEIGHT)?)?;
        }
        self.adam.backward_step(&loss)?;
        let pred: Vec<u32> = logits.argmax(D::Minus1)?.to_vec1()?;
        Ok((f64::from(loss.to_scalar::<f32>()?), pred))
    }

    fn accuracy(&mut self, (xs, ys): (&[&VisualInput], &[u32])) -> Result<f64, ModelError> {
        accuracy(self.e, xs, ys)
    }

    fn snapshot(&self) -> Result<Self::Snapshot, ModelError> {
        self.e.params.snapshot()
    }
}

fn check_aux(config: &ExtractorConfig, n: usize, aux: &AuxTargets) -> Result<(), ModelError> {
    if config.kind_head && aux.kinds.as_ref().is_none_or(|k| k.len() != n) {
        return Err(ModelError::BadInput(
            "an extractor with a kind head needs the kind of every training input".into(),
        ));
    }
    if config.space_head && aux.spaces.as_ref().is_none_or(|k| k.len() != n) {
        return Err(ModelError::BadInput(
            "an extractor with a space head needs the free space of every training input".into(),
        ));
    }
    Ok(())
}

impl ExtractorHistory {
    fn new() -> Self {
        Self {
            train_loss: Vec::new(),
            train_acc: Vec::new(),
            valid_acc: Vec::new(),
            best_epoch: 0,
            best_valid_acc: -1.0,
            seconds: 0.0,
        }
    }

    /// Records an epoch's sums; true when its validation accuracy is the best so far.
    fn record(
        &mut self,
        epoch: usize,
        loss_sum: f64,
        correct: usize,
        seen: usize,
        acc: f64,
    ) -> bool {
        self.train_loss.push(loss_sum / seen.max(1) as f64);
        self.train_acc.push(correct as f64 / seen.max(1) as f64);
        self.valid_acc.push(acc);
        let best = acc > self.best_valid_acc;
        if best {
            self.best_valid_acc = acc;
            self.best_epoch = epoch;
        }
        best
    }
}

/// Share of rows of `probs` (k per row) whose most likely class is the label.
fn share_correct(probs: &[f32], k: usize, labels: &[u32]) -> f64 {
    let correct = probs
        .chunks(k)
        .zip(labels)
        .filter(|(p, y)| argmax(p) == **y as usize)
        .count();
    correct as f64 / labels.len().max(1) as f64
}

/// Share of `inputs` whose most likely class is the label.
pub fn accuracy(e: &Extractor, inputs: &[&VisualInput], labels: &[u32]) -> Result<f64, ModelError> {
    let (_, probs) = e.features(inputs)?;
    Ok(share_correct(&probs, e.config.classes, labels))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::extractor::tests::{META, frame, tiny};

    #[test]
    fn learns_a_separable_toy_problem() {
        // Depth near or far decides the class: a few epochs must get it right.
        let c = tiny();
        let inputs: Vec<VisualInput> = (0..48)
            .map(|i| {
                let z = if i % 2 == 0 { 0.8 } else { 3.0 };
                VisualInput::new(&c, &frame(192, 128, z), META).expect("input")
            })
            .collect();
        let labels: Vec<u32> = (0..48).map(|i| (i % 2) as u32).collect();
        let refs: Vec<&VisualInput> = inputs.iter().collect();
        let training = ExtractorTraining {
            epochs: 30,
            batch: 16,
            lr: 3e-3,
            beta1: 0.9,
            beta2: 0.999,
            seed: 5,
            target: ExtractorTarget::Label,
        };
        let (e, h) = train_extractor(
            c,
            training,
            (&refs, &labels),
            &AuxTargets::default(),
            (&refs, &labels),
            |_, _, _| {},
        )
        .expect("train");
        assert_eq!(h.valid_acc.len(), 30);
        assert!(h.best_valid_acc > 0.95, "{h:?}");
        assert!(accuracy(&e, &refs, &labels).expect("acc") > 0.95);
        let first = h.train_loss[0];
        assert!(*h.train_loss.last().expect("loss") < first);
    }

    #[test]
    fn the_fast_loop_follows_the_candle_loop() {
        // Same initial weights, batches and dropout masks: the first epoch's loss
        // agrees to rounding; later ones drift apart as rounding compounds.
        let c = ExtractorConfig {
            kind_head: true,
            space_head: true,
            ..tiny()
        };
        let inputs: Vec<VisualInput> = (0..40)
            .map(|i| {
                let z = 0.7 + 0.06 * i as f32;
                VisualInput::new(&c, &frame(192, 128, z), META).expect("input")
            })
            .collect();
        let labels: Vec<u32> = (0..40).map(|i| (i % 4) as u32).collect();
        let aux = AuxTargets {
            kinds: Some((0..40).map(|i| (i / 10) as u32).collect()),
            spaces: Some((0..40).map(|i| [i as f32 / 40.0, 0.5]).collect()),
        };
        let refs: Vec<&VisualInput> = inputs.iter().collect();
        let training = ExtractorTraining {
            epochs: 4,
            batch: 16,
            lr: 3e-3,
            beta1: 0.9,
            beta2: 0.999,
            seed: 8,
            target: ExtractorTarget::Label,
        };
        let run = |fast: bool| {
            let f = if fast {
                train_extractor
            } else {
                train_extractor_candle
            };
            f(
                c,
                training,
                (&refs, &labels),
                &aux,
                (&refs, &labels),
                |_, _, _| {},
            )
            .expect("train")
        };
        let ((_, a), (_, b)) = (run(true), run(false));
        assert!(
            (a.train_loss[0] - b.train_loss[0]).abs() < 1e-4 * (1.0 + b.train_loss[0]),
            "{a:?} {b:?}"
        );
        assert!(
            (a.train_acc[0] - b.train_acc[0]).abs() * 40.0 <= 1.0 + 1e-9,
            "{a:?} {b:?}"
        );
        assert!(
            (a.valid_acc[0] - b.valid_acc[0]).abs() * 40.0 <= 1.0 + 1e-9,
            "{a:?} {b:?}"
        );
        for h in [&a, &b] {
            assert!(h.train_loss[3] < h.train_loss[0], "{h:?}");
        }
    }
}
