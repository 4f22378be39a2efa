//! The fit loop: Adam on the masked MSE, epochs with early stopping on the validation
//! MSE, for any [`Seq2SeqModel`].

use deer_core::progress::Progress;
use deer_core::{Error, Result};
use deer_run::metrics::MetricsWriter;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::PretrainSettings;
use crate::info_state_dataset::{InfoStateDataset, Pair};
use crate::seq2seq_model::Seq2SeqModel;

/// One epoch's errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochResult {
    /// The epoch, from 1.
    pub epoch: usize,
    /// The mean training loss over the epoch's batches.
    #[serde(with = "deer_run::json_float")]
    pub train_mse: f64,
    /// The validation MSE over all real steps.
    #[serde(with = "deer_run::json_float")]
    pub val_mse: f64,
    /// The validation MSE of the pairs of each delay, `[d = 1, d = 2, ...]` (NaN, written
    /// `"NaN"`, for a delay without validation pairs).
    #[serde(with = "deer_run::json_float::vec")]
    pub val_mse_by_delay: Vec<f64>,
}

/// `summary.json` of a pretraining folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PretrainSummary {
    /// Training pairs.
    pub train_pairs: usize,
    /// Validation pairs evaluated per epoch.
    pub validation_pairs: usize,
    /// Every epoch's errors.
    pub epochs: Vec<EpochResult>,
    /// The epoch whose weights were kept.
    pub best_epoch: usize,
    /// Training pairs per second over the whole run.
    pub pairs_per_second: f64,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
}

/// The training loop's state.
struct FitLoop<'a> {
    settings: &'a PretrainSettings,
    dataset: &'a InfoStateDataset,
    model: Box<dyn Seq2SeqModel>,
    best: Box<dyn Seq2SeqModel>,
    rng: ChaCha8Rng,
    validation: Vec<Pair>,
}

impl<'a> FitLoop<'a> {
    /// The loop continuing `model` (with a fresh optimiser), its draws seeded by `seed`.
    fn new(
        settings: &'a PretrainSettings,
        dataset: &'a InfoStateDataset,
        mut model: Box<dyn Seq2SeqModel>,
        seed: u64,
    ) -> Self {
        let seed = |name| deer_core::rng::derive_seed(seed, name);
        let mut validation = dataset.validation().to_vec();
        let cap = settings.validation_pairs;
        if cap > 0 && validation.len() > cap {
            validation.shuffle(&mut ChaCha8Rng::seed_from_u64(seed("validation")));
            validation.truncate(cap);
        }
        model.reset_optimizer();
        Self {
            settings,
            dataset,
            best: model.clone_model(),
            model,
            rng: ChaCha8Rng::seed_from_u64(seed("batches")),
            validation,
        }
    }

    fn run(
        &mut self,
        mut metrics: Option<&mut MetricsWriter>,
        progress: bool,
    ) -> Result<PretrainSummary> {
        let t = self.settings;
        let train_pairs = self.dataset.train().len();
        let full_pass = train_pairs.div_ceil(t.batch_size);
        let batches = if t.batches_per_epoch == 0 {
            full_pass
        } else {
            t.batches_per_epoch
        };
        let bar = Progress::counting((batches * t.epochs) as u64, progress, "batches");
        let start = std::time::Instant::now();
        let (mut epochs, mut best_epoch, mut best_mse) = (Vec::new(), 0, f64::INFINITY);
        let mut trained = 0usize;
        let mut order: Vec<Pair> = Vec::new();
        for epoch in 1..=t.epochs {
            let mut loss_sum = 0.0;
            for b in 0..batches {
                if order.len() < t.batch_size.min(train_pairs) {
                    order = self.dataset.train().to_vec();
                    order.shuffle(&mut self.rng);
                }
                let take = order.len().min(t.batch_size);
                let pairs: Vec<Pair> = order.drain(order.len() - take..).collect();
                let batch = self.dataset.batch(&pairs);
                let steps = batch.delays.iter().copied().max().unwrap_or(0);
                let feed: Vec<f32> = (0..batch.len() * steps)
                    .map(|_| f32::from(u8::from(self.rng.random_bool(t.true_state_probability))))
                    .collect();
                let value = self.model.train_step(&batch, &feed, t.lr, &t.adam)?;
                if !value.is_finite() {
                    return Err(Error::Other(format!(
                        "the pretraining loss became {value} at epoch {epoch}, batch {}; \
                         lower [train] lr",
                        b + 1
                    )));
                }
                loss_sum += value;
                trained += pairs.len();
                let done = ((epoch - 1) * batches + b + 1) as u64;
                bar.update(
                    done,
                    done as f64 / start.elapsed().as_secs_f64().max(1e-9),
                    None,
                );
            }
            let (val_mse, by_delay) = self.validate()?;
            let result = EpochResult {
                epoch,
                train_mse: loss_sum / batches as f64,
                val_mse,
                val_mse_by_delay: by_delay,
            };
            if let Some(metrics) = metrics.as_deref_mut() {
                log_epoch(metrics, &result)?;
            }
            let improved = val_mse < best_mse;
            bar.println(&format!(
                "epoch {epoch}/{}: train MSE {:.5}, validation MSE {val_mse:.5}{}",
                t.epochs,
                result.train_mse,
                if improved { " (best)" } else { "" }
            ));
            epochs.push(result);
            if improved {
                best_mse = val_mse;
                best_epoch = epoch;
                self.best = self.model.clone_model();
            } else if t.patience > 0 && epoch - best_epoch >= t.patience {
                bar.println(&format!(
                    "stopping early: no better validation MSE in {} epochs",
                    t.patience
                ));
                break;
            }
        }
        bar.finish();
        let wall = start.elapsed().as_secs_f64();
        Ok(PretrainSummary {
            train_pairs,
            validation_pairs: self.validation.len(),
            epochs,
            best_epoch,
            pairs_per_second: trained as f64 / wall.max(1e-9),
            wall_seconds: wall,
        })
    }

    /// The validation MSE (the training pairs' when none are held out), overall and by
    /// delay, with the decoder fed its own predictions (as nothing true is known online).
    fn validate(&mut self) -> Result<(f64, Vec<f64>)> {
        let pairs = if self.validation.is_empty() {
            self.dataset.train()
        } else {
            &self.validation
        };
        let d = self.dataset.max_delay();
        let (mut sum, mut count) = (vec![0.0f64; d], vec![0usize; d]);
        for chunk in pairs.chunks(self.settings.batch_size.max(1)) {
            let batch = self.dataset.batch(chunk);
            for (e, &delay) in self.model.row_errors(&batch)?.iter().zip(&batch.delays) {
                if delay > 0 {
                    sum[delay - 1] += f64::from(*e) * delay as f64;
                    count[delay - 1] += delay;
                }
            }
        }
        let overall = sum.iter().sum::<f64>() / count.iter().sum::<usize>().max(1) as f64;
        let by_delay = sum
            .iter()
            .zip(&count)
            .map(|(s, &c)| if c == 0 { f64::NAN } else { s / c as f64 })
            .collect();
        Ok((overall, by_delay))
    }
}

/// Trains `model` further on `dataset` with `settings` (a fresh optimiser; draws seeded by
/// `seed`), logging each epoch to `metrics` when given; returns the network of the epoch
/// with the lowest validation MSE and the summary.
pub fn fit(
    model: Box<dyn Seq2SeqModel>,
    dataset: &InfoStateDataset,
    settings: &PretrainSettings,
    seed: u64,
    metrics: Option<&mut MetricsWriter>,
    progress: bool,
) -> Result<(Box<dyn Seq2SeqModel>, PretrainSummary)> {
    let mut fit = FitLoop::new(settings, dataset, model, seed);
    let summary = fit.run(metrics, progress)?;
    Ok((fit.best, summary))
}

fn log_epoch(metrics: &mut MetricsWriter, result: &EpochResult) -> Result<()> {
    let step = result.epoch as u64;
    metrics.log(step, "pretrain/train_mse", result.train_mse)?;
    metrics.log(step, "pretrain/val_mse", result.val_mse)?;
    for (k, mse) in result.val_mse_by_delay.iter().enumerate() {
        metrics.log(step, &format!("pretrain/val_mse_d{}", k + 1), *mse)?;
    }
    metrics.flush()
}
