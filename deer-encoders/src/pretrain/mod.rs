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
//! validation MSE, PyTorch's layout) with `model.toml` (what rebuilds the model).
//! The checkpoint is written last, atomically: a folder without it is a pretraining that
//! did not finish.

//!
//! Any [`crate::seq2seq_model::Seq2SeqModel`] trains here; `[model] type` picks it (the
//! GRU seq2seq, `gru`, when absent).
//!
//! * [`spec`]: [`PretrainSpec`], its settings and the artifact;
//! * [`mod@fit`]: the loop (shared with online-DEER's refits);
//! * [`checkpoint`]: `model.safetensors` + `model.toml`.

pub mod checkpoint;
pub mod fit;
pub mod spec;

pub use checkpoint::{MODEL_FILE, MODEL_INFO_FILE, ModelInfo};
pub use fit::{EpochResult, PretrainSummary, fit};
pub use spec::{ARTIFACT_KIND, PretrainOutcome, PretrainSettings, PretrainSpec};
