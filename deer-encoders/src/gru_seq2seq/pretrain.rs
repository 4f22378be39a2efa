//! Pretraining the seq2seq on an info-state dataset (`deer pretrain <spec>`): Adam on the
//! MSE of the predicted states over the real steps, epochs with early stopping on the
//! validation MSE, per-epoch and per-delay errors in the folder's `metrics.csv`.
//!
//! ```toml
//! seed = 0
//! dataset = "datasets/pendulum-mimic.safetensors"   # from `deer collect`
//! max_delay = 8
//! [model]
//! hidden = 256
//! [train]
//! epochs = 20
//! ```
//!
//! The output folder holds `spec.toml` (the resolved spec), `metrics.csv`, `summary.json`,
//! and the checkpoint: `model.safetensors` (the weights of the epoch with the lowest
//! validation MSE, PyTorch's layout) with `model.toml` (the sizes to rebuild the network).
//! The checkpoint is written last, atomically: a folder without it is a pretraining that
//! did not finish.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use deer_core::metrics::MetricsWriter;
use deer_core::progress::Progress;
use deer_core::run_dir::RunDir;
use deer_core::{ArtifactStore, DatasetSpec, Error, Result, Trajectories};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::dense::{DenseInput, DenseSeq2Seq, Seq2SeqTape};
use super::model::{Seq2Seq, Seq2SeqConfig};
use crate::info_state_dataset::{InfoStateDataset, Pair, Seq2SeqBatch};
use crate::nn::store;
use crate::nn::tensor::plain_device;
use crate::nn::{AdamSettings, SliceAdam};

/// The artifact kind of a pretrained checkpoint.
pub const ARTIFACT_KIND: &str = "seq2seq";
/// The checkpoint's weights file.
pub const MODEL_FILE: &str = "model.safetensors";
/// The checkpoint's sizes file.
pub const MODEL_INFO_FILE: &str = "model.toml";

/// What `deer pretrain` does. The data is a trajectory file (`dataset`) or a dataset spec
/// (`[collect]`, collected as a cached artifact on first use).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainSpec {
    /// The root seed of the initial weights, the split, the shuffles and the teacher-forcing
    /// draws (default 0).
    #[serde(default)]
    pub seed: u64,
    /// The trajectory file (`deer collect`); relative paths are from the working folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<PathBuf>,
    /// The dataset spec to collect instead of `dataset`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collect: Option<DatasetSpec>,
    /// `D`, the longest information state to train on: pairs for every delay `1..=D`
    /// (default 8, the paper's largest constant delay).
    #[serde(default = "default_max_delay")]
    pub max_delay: usize,
    /// The fraction of episodes held out for validation (default 0.1).
    #[serde(default = "default_validation_fraction")]
    pub validation_fraction: f64,
    /// The network.
    #[serde(default)]
    pub model: Seq2SeqConfig,
    /// The optimisation.
    #[serde(default)]
    pub train: PretrainSettings,
}

fn default_max_delay() -> usize {
    8
}

fn default_validation_fraction() -> f64 {
    0.1
}

/// The optimisation settings of [`PretrainSpec`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PretrainSettings {
    /// The most epochs (default 20).
    pub epochs: usize,
    /// Stop after this many epochs without a lower validation MSE; 0 never stops early
    /// (default 3).
    pub patience: usize,
    /// Pairs per batch (default 256).
    pub batch_size: usize,
    /// Batches per epoch, each epoch drawing from a fresh shuffle; 0 is one full pass over
    /// the training pairs (default 0).
    pub batches_per_epoch: usize,
    /// Adam's learning rate (default 1e-3).
    pub lr: f64,
    /// Adam's moments and ε (PyTorch's defaults).
    pub adam: AdamSettings,
    /// The teacher-forcing probability: the chance, drawn per pair and step, that the
    /// decoder is fed the true previous state rather than its own prediction (the paper's
    /// `1 - p`; its text and its equation disagree on which one `p` is; default 0.5).
    pub true_state_probability: f64,
    /// Validation pairs evaluated per epoch, a fixed random subset; 0 uses them all
    /// (default 20 000).
    pub validation_pairs: usize,
}

impl Default for PretrainSettings {
    fn default() -> Self {
        Self {
            epochs: 20,
            patience: 3,
            batch_size: 256,
            batches_per_epoch: 0,
            lr: 1e-3,
            adam: AdamSettings::default(),
            true_state_probability: 0.5,
            validation_pairs: 20_000,
        }
    }
}

/// The sizes a checkpoint's network is rebuilt from (`model.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelInfo {
    /// Values per state.
    pub state_dim: usize,
    /// Values per action.
    pub action_dim: usize,
    /// The `D` it was trained for.
    pub max_delay: usize,
    /// The network's settings.
    pub model: Seq2SeqConfig,
}

impl ModelInfo {
    /// Loads the network of the checkpoint in `dir` (a pretraining folder) onto `device`.
    pub fn load(dir: &Path, device: &Device) -> Result<(Self, Seq2Seq)> {
        let path = dir.join(MODEL_INFO_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            Error::Other(format!(
                "{}: no pretrained seq2seq here ({e}); a pretraining that did not finish \
                 leaves none",
                dir.display()
            ))
        })?;
        let info: ModelInfo =
            toml::from_str(&text).map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
        info.model.validate()?;
        let mut model = info.model.init(
            info.state_dim,
            info.action_dim,
            &mut ChaCha8Rng::seed_from_u64(0),
            device,
        );
        store::load(&mut model, &dir.join(MODEL_FILE))?;
        Ok((info, model))
    }
}

/// One epoch's errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochResult {
    /// The epoch, from 1.
    pub epoch: usize,
    /// The mean training loss over the epoch's batches.
    pub train_mse: f64,
    /// The validation MSE over all real steps.
    pub val_mse: f64,
    /// The validation MSE of the pairs of each delay, `[d = 1, d = 2, ...]`.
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

/// Where a pretraining went and how it ended.
#[derive(Clone, Debug)]
pub struct PretrainOutcome {
    /// The folder with the checkpoint.
    pub dir: PathBuf,
    /// Its summary.
    pub summary: PretrainSummary,
}

impl PretrainSpec {
    /// Parses a pretraining spec; `origin` names the file in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self> {
        let spec: PretrainSpec =
            deer_core::spec_file::parse(text, origin, &["model", "train"], &[])?;
        spec.validate()
            .map_err(|e| Error::spec(format!("{origin}: {e}")))?;
        Ok(spec)
    }

    /// Reads and parses a pretraining spec file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::spec(format!("cannot read the spec {}: {e}", path.display())))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        if self.dataset.is_some() == self.collect.is_some() {
            return Err(Error::spec(
                "give the pretraining data as either `dataset` (a trajectory file) or \
                 `[collect]` (a dataset spec), not both or neither",
            ));
        }
        self.model.validate()?;
        let t = &self.train;
        if self.max_delay == 0 || t.epochs == 0 || t.batch_size == 0 {
            return Err(Error::spec(
                "max_delay, [train] epochs and [train] batch_size must be at least 1",
            ));
        }
        if !(0.0..=1.0).contains(&t.true_state_probability) {
            return Err(Error::spec(format!(
                "[train] true_state_probability must be in [0, 1], got {}",
                t.true_state_probability
            )));
        }
        if !(t.lr.is_finite() && t.lr > 0.0) {
            return Err(Error::spec(format!(
                "[train] lr must be positive, got {}",
                t.lr
            )));
        }
        Ok(())
    }

    /// The output folder's name, e.g. `pendulum-mimic__k256__d8__s0` (`collected__...` for
    /// a `[collect]` dataset).
    pub fn name(&self) -> String {
        let stem = self
            .dataset
            .as_ref()
            .and_then(|d| d.file_stem())
            .map_or_else(|| "collected".into(), |s| s.to_string_lossy().into_owned());
        format!(
            "{stem}__k{}__d{}__s{}",
            self.model.hidden, self.max_delay, self.seed
        )
    }

    /// The spec as TOML, which keys its artifact.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self)
            .map_err(|e| Error::Other(format!("cannot write the pretraining spec as TOML: {e}")))
    }

    /// The trajectory file: `dataset`, or the `[collect]` dataset's artifact (collected if
    /// missing).
    fn dataset_path(&self, store: &ArtifactStore, progress: bool) -> Result<PathBuf> {
        match (&self.dataset, &self.collect) {
            (Some(path), _) => Ok(path.clone()),
            (None, Some(collect)) => collect.build_artifact(store, progress),
            (None, None) => Err(Error::spec(
                "a pretraining spec needs `dataset` or `[collect]`",
            )),
        }
    }

    /// Pretrains into a fresh folder under `out_dir` (a `[collect]` dataset comes from, or
    /// goes into, `store`).
    pub fn run(
        &self,
        out_dir: &Path,
        store: &ArtifactStore,
        progress: bool,
    ) -> Result<PretrainOutcome> {
        let dataset = self.dataset_path(store, progress)?;
        let data = Trajectories::load(&dataset)?;
        let dir = RunDir::create(out_dir, &self.name())?;
        let summary = self.train_into(dir.path(), data, &dataset, progress)?;
        Ok(PretrainOutcome {
            dir: dir.path().to_path_buf(),
            summary,
        })
    }

    /// The pretrained checkpoint as a cached artifact of `store` (pretrained, and its data
    /// collected, if missing): its folder.
    pub fn build_artifact(&self, store: &ArtifactStore, progress: bool) -> Result<PathBuf> {
        let spec = self.to_toml()?;
        let bar = Progress::new(1, progress);
        store.get_or_build(ARTIFACT_KIND, &spec, "pretrained seq2seq", &bar, |dir| {
            let dataset = self.dataset_path(store, progress)?;
            let data = Trajectories::load(&dataset)?;
            self.train_into(dir, data, &dataset, progress).map(|_| ())
        })
    }

    /// The artifact folder of this pretraining, if it was built.
    pub fn built_artifact(&self, store: &ArtifactStore) -> Result<Option<PathBuf>> {
        Ok(store.built(ARTIFACT_KIND, &self.to_toml()?))
    }

    /// Pretrains on `data` (read from `dataset`) and writes everything into `dir`, which
    /// exists; the checkpoint last.
    fn train_into(
        &self,
        dir: &Path,
        data: Trajectories,
        dataset: &Path,
        progress: bool,
    ) -> Result<PretrainSummary> {
        let dataset_pairs = InfoStateDataset::new(
            data,
            self.max_delay,
            self.validation_fraction,
            deer_core::rng::derive_seed(self.seed, "split"),
        )?;
        if dataset_pairs.train().is_empty() {
            return Err(Error::spec(format!(
                "{} has no training pair (episodes too short, or all held out)",
                dataset.display()
            )));
        }
        let dataset = dataset_pairs;
        RunDir::write_atomic(&dir.join("spec.toml"), self.to_toml()?.as_bytes())?;
        let mut metrics = MetricsWriter::create(&dir.join("metrics.csv"))?;
        let mut trainer = Trainer::new(self, &dataset)?;
        let summary = trainer.run(Some(&mut metrics), progress)?;
        metrics.flush()?;
        let json = serde_json::to_vec_pretty(&summary).map_err(|e| Error::Other(e.to_string()))?;
        RunDir::write_atomic(&dir.join("summary.json"), &json)?;
        let info = ModelInfo {
            state_dim: dataset.trajectories().obs_dim(),
            action_dim: dataset.trajectories().action_dim(),
            max_delay: self.max_delay,
            model: self.model.clone(),
        };
        let info_toml = toml::to_string(&info)
            .map_err(|e| Error::Other(format!("cannot write the model sizes: {e}")))?;
        let weights = dir.join(MODEL_FILE);
        let tmp = weights.with_extension("partial");
        store::save(&trainer.best.to_model(&plain_device()), &tmp)?;
        RunDir::write_atomic(&dir.join(MODEL_INFO_FILE), info_toml.as_bytes())?;
        std::fs::rename(&tmp, &weights).map_err(|e| Error::io(&weights, e))?;
        Ok(summary)
    }
}

/// The training loop's state.
struct Trainer<'a> {
    settings: &'a PretrainSettings,
    dataset: &'a InfoStateDataset,
    model: DenseSeq2Seq,
    best: DenseSeq2Seq,
    rng: ChaCha8Rng,
    validation: Vec<Pair>,
}

impl<'a> Trainer<'a> {
    /// A trainer of a fresh network initialised from `spec.seed`.
    fn new(spec: &'a PretrainSpec, dataset: &'a InfoStateDataset) -> Result<Self> {
        let data = dataset.trajectories();
        let model = spec.model.init(
            data.obs_dim(),
            data.action_dim(),
            &mut ChaCha8Rng::seed_from_u64(deer_core::rng::derive_seed(spec.seed, "init")),
            &plain_device(),
        );
        Ok(Self::from_model(
            &spec.train,
            dataset,
            DenseSeq2Seq::from_model(&model)?,
            spec.seed,
        ))
    }

    /// A trainer continuing `model`, its draws seeded by `seed`.
    fn from_model(
        settings: &'a PretrainSettings,
        dataset: &'a InfoStateDataset,
        model: DenseSeq2Seq,
        seed: u64,
    ) -> Self {
        let seed = |name| deer_core::rng::derive_seed(seed, name);
        let mut validation = dataset.validation().to_vec();
        let cap = settings.validation_pairs;
        if cap > 0 && validation.len() > cap {
            validation.shuffle(&mut ChaCha8Rng::seed_from_u64(seed("validation")));
            validation.truncate(cap);
        }
        Self {
            settings,
            dataset,
            best: model.clone(),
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
        let mut optim = SliceAdam::new(self.model.params().len());
        let mut buffers = StepBuffers::default();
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
                let batch = SplitBatch::new(
                    &self.dataset.batch(&pairs),
                    t.true_state_probability,
                    &mut self.rng,
                );
                let value = train_step(
                    &mut self.model,
                    &mut optim,
                    (t.lr, &t.adam),
                    &batch,
                    &mut buffers,
                );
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
                self.best = self.model.clone();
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
    fn validate(&self) -> Result<(f64, Vec<f64>)> {
        let pairs = if self.validation.is_empty() {
            self.dataset.train()
        } else {
            &self.validation
        };
        let d = self.dataset.max_delay();
        let (mut sum, mut count) = (vec![0.0f64; d], vec![0usize; d]);
        let mut tape = Seq2SeqTape::default();
        for chunk in pairs.chunks(self.settings.batch_size.max(1)) {
            let batch = self.dataset.batch(chunk);
            let steps = batch.delays.iter().copied().max().unwrap_or(0);
            let input = DenseInput::new(&batch, &vec![0.0; chunk.len() * steps]);
            self.model.forward(&input, &mut tape);
            for (e, &delay) in self
                .model
                .row_errors(&input, &tape)
                .iter()
                .zip(input.delays())
            {
                sum[delay - 1] += f64::from(*e) * delay as f64;
                count[delay - 1] += delay;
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

/// Trains `model` further on `dataset` with `settings`, draws seeded by `seed`, without
/// output; returns the epoch with the lowest validation MSE's network (on `model`'s
/// device) and the summary.
pub fn fit(
    model: &Seq2Seq,
    dataset: &InfoStateDataset,
    settings: &PretrainSettings,
    seed: u64,
) -> Result<(Seq2Seq, PretrainSummary)> {
    let device = model.state_embedding.weight.val().device();
    let mut trainer =
        Trainer::from_model(settings, dataset, DenseSeq2Seq::from_model(model)?, seed);
    let summary = trainer.run(None, false)?;
    Ok((trainer.best.to_model(&device), summary))
}

/// A training batch as two halves (the second empty for a single pair), each with its
/// teacher-forcing draws: [`train_step`] runs the halves' forward and backward passes as
/// parallel tasks. The split does not depend on the thread count, so neither do the
/// numbers.
pub struct SplitBatch {
    halves: Vec<DenseInput>,
    /// `Σ d · S` over the whole batch: the loss's denominator.
    values: usize,
}

impl SplitBatch {
    /// `batch` with its teacher-forcing draws (1 = feed the true previous state, with
    /// probability `true_state_probability`) drawn from `rng`, first half first, each
    /// half's `[rows, its longest delay]` row-major.
    pub fn new<R: Rng + ?Sized>(
        batch: &Seq2SeqBatch,
        true_state_probability: f64,
        rng: &mut R,
    ) -> Self {
        let n = batch.len();
        let cut = n.div_ceil(2);
        let halves = [0..cut, cut..n]
            .into_iter()
            .filter(|rows| !rows.is_empty())
            .map(|rows| {
                let half = batch.rows(rows);
                let steps = half.delays.iter().copied().max().unwrap_or(0);
                let draws: Vec<f32> = (0..half.len() * steps)
                    .map(|_| f32::from(u8::from(rng.random_bool(true_state_probability))))
                    .collect();
                DenseInput::new(&half, &draws)
            })
            .collect();
        Self {
            halves,
            values: batch.delays.iter().sum::<usize>() * batch.state_dim,
        }
    }
}

/// The buffers of [`train_step`], one tape and gradient vector per half, kept between steps.
#[derive(Clone, Debug, Default)]
pub struct StepBuffers {
    tapes: [Seq2SeqTape; 2],
    grads: [Vec<f32>; 2],
}

impl StepBuffers {
    /// The gradients of the last [`gradients`] call (the layout of
    /// [`DenseSeq2Seq::params`]).
    pub fn gradients(&self) -> &[f32] {
        &self.grads[0]
    }
}

/// The loss on `batch` and its gradients (the halves' as parallel tasks, then summed, into
/// `buffers`), without stepping.
pub fn gradients(model: &DenseSeq2Seq, batch: &SplitBatch, buffers: &mut StepBuffers) -> f64 {
    let scale = 1.0 / batch.values.max(1) as f64;
    let [t0, t1] = &mut buffers.tapes;
    let [g0, g1] = &mut buffers.grads;
    let half = |k: usize, tape: &mut Seq2SeqTape, grads: &mut Vec<f32>| -> Option<f64> {
        let input = batch.halves.get(k)?;
        grads.resize(model.params().len(), 0.0);
        let squared = model.forward(input, tape);
        model.backward(input, tape, scale as f32, grads);
        Some(squared * scale)
    };
    let (first, second) = rayon::join(|| half(0, t0, g0), || half(1, t1, g1));
    if first.is_none() {
        g0.clear();
        g0.resize(model.params().len(), 0.0);
    }
    if second.is_some() {
        for (a, b) in g0.iter_mut().zip(g1.iter()) {
            *a += b;
        }
    }
    first.unwrap_or(0.0) + second.unwrap_or(0.0)
}

/// One Adam step (learning rate and settings `adam`) of `model` on `batch`; returns the
/// loss before the step.
pub fn train_step(
    model: &mut DenseSeq2Seq,
    optim: &mut SliceAdam,
    adam: (f64, &AdamSettings),
    batch: &SplitBatch,
    buffers: &mut StepBuffers,
) -> f64 {
    let value = gradients(model, batch, buffers);
    optim.step(model.params_mut(), buffers.gradients(), adam.0, adam.1);
    value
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn the_gradients_of_a_split_batch_equal_those_of_the_whole_batch() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let config = Seq2SeqConfig {
            hidden: 6,
            embedding: 4,
            ..Seq2SeqConfig::default()
        };
        let model =
            DenseSeq2Seq::from_model(&config.init(2, 1, &mut rng, &plain_device())).unwrap();
        let shapes = crate::gru_seq2seq::bench::PretrainShapes {
            state: 2,
            action: 1,
            hidden: 6,
            embedding: 4,
            max_delay: 3,
            batch: 5,
        };
        let batch = crate::gru_seq2seq::bench::random_batch(shapes, &mut rng);
        let split = SplitBatch::new(&batch, 0.5, &mut ChaCha8Rng::seed_from_u64(9));
        // The same draws for the whole batch: each half's rows, zero-padded to the longest.
        let steps = batch.delays.iter().copied().max().unwrap();
        let mut feed = vec![0.0; batch.len() * steps];
        let mut row = 0;
        for half in &split.halves {
            for b in 0..half.rows() {
                for i in 0..half.steps() {
                    feed[(row + b) * steps + i] = half.feed_at(i, b);
                }
            }
            row += half.rows();
        }
        let whole = DenseInput::new(&batch, &feed);
        let mut tape = Seq2SeqTape::default();
        let values = (batch.delays.iter().sum::<usize>() * 2) as f64;
        let whole_value = model.forward(&whole, &mut tape) / values;
        let mut whole_grads = vec![0.0; model.params().len()];
        model.backward(&whole, &mut tape, (1.0 / values) as f32, &mut whole_grads);

        let mut buffers = StepBuffers::default();
        let split_value = gradients(&model, &split, &mut buffers);
        assert!(
            (whole_value - split_value).abs() < 1e-6,
            "{whole_value} vs {split_value}"
        );
        assert!(whole_grads.iter().any(|g| *g != 0.0));
        for (x, y) in whole_grads.iter().zip(buffers.gradients()) {
            assert!((x - y).abs() < 1e-6, "{x} vs {y}");
        }
        // A step moves the weights.
        let mut stepped = model.clone();
        let adam = AdamSettings::default();
        let mut optim = SliceAdam::new(model.params().len());
        train_step(
            &mut stepped,
            &mut optim,
            (1e-3, &adam),
            &split,
            &mut buffers,
        );
        assert_ne!(stepped, model);
    }
}
