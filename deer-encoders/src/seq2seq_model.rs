//! The model a seq2seq encoder runs: [`Seq2SeqModel`], which `deer pretrain` and
//! online-DEER's refits train and the `pretrained_seq2seq`, `predicted_state` and
//! `online_seq2seq` encoders run; and [`Seq2SeqModelSpec`], the plugin that builds one (the
//! `[model]` table of a pretraining spec, its `type` naming the plugin).
//!
//! Built in: `gru` (DEER's GRU seq2seq, [`crate::gru_model`], on deer-nn's fast path). A
//! model of one's own is written on deer-nn's autodiff path (burn: a forward pass and
//! `backward()`, no gradient by hand) and registered with `#[typetag::serde(name = ...)]`
//! on its spec plus `deer_core::register_plugin!(Model, ...)`; the plugin example's
//! `tanh_rnn` model (`plugins/deer-plugin-example/src/tanh_rnn_model.rs`) is one.
//!
//! The contract, step by step:
//! * training: [`Seq2SeqModel::reset_optimizer`] at the start of a fit, then
//!   [`Seq2SeqModel::train_step`] per batch (one optimiser step on the masked MSE) and
//!   [`Seq2SeqModel::row_errors`] for validation (the decoder fed its own predictions);
//! * online: the encoder states of an information state `(s, a_1..a_z)` are built by
//!   [`Seq2SeqModel::start`] and [`Seq2SeqModel::push_actions`] (the actions since the
//!   last call), each action appending one state of [`Seq2SeqModel::representation_dim`]
//!   values; the representation is the last state; [`Seq2SeqModel::predict_last`] is `ŝ_{t+z}`.
//!   A model may keep what its next step needs beyond `states` (an LSTM's cell, the whole
//!   information state of a model that re-encodes it): `push_actions` and `predict_last`
//!   continue the information state last `start`ed. Each encoder owns its model;
//! * the checkpoint: [`Seq2SeqModel::save`] / [`Seq2SeqModel::load`] (weights; a fit
//!   always starts with a fresh optimiser).

use std::fmt::Debug;
use std::path::Path;

use deer_core::registry::{self, PluginKind};
use deer_core::{Error, Result};
use deer_nn::AdamSettings;
use deer_nn::seq2seq::Seq2SeqBatch;
use serde::{Deserialize, Serialize};

/// A trainable seq2seq model of information states. See the module doc for the order
/// in which its methods are called.
pub trait Seq2SeqModel: Send {
    /// Values per state.
    fn state_dim(&self) -> usize;

    /// Values per action.
    fn action_dim(&self) -> usize;

    /// The length of each encoder state, and so of the representation.
    fn representation_dim(&self) -> usize;

    /// A copy (the best epoch's weights are kept as one).
    fn clone_model(&self) -> Box<dyn Seq2SeqModel>;

    /// Forgets the optimiser's state: the next [`Seq2SeqModel::train_step`] is a fresh
    /// optimiser's first.
    fn reset_optimizer(&mut self);

    /// One optimiser step (learning rate `lr`, Adam's `adam` settings) on the mean of the
    /// squared errors of `batch`'s predicted states over each pair's real steps (its
    /// delay; padding masked); returns that loss before the step. `feed` is the teacher
    /// forcing: `[B, L]` row-major in the batch's row order (`L` the batch's longest
    /// delay), 1 where step `i > 0` of a row is fed the true previous state, 0 where it is
    /// fed the model's own prediction (column 0 unused).
    fn train_step(
        &mut self,
        batch: &Seq2SeqBatch,
        feed: &[f32],
        lr: f64,
        adam: &AdamSettings,
    ) -> Result<f64>;

    /// Each pair's mean squared error over its own real steps, the decoder fed its own
    /// predictions (0 for a pair of delay 0).
    fn row_errors(&mut self, batch: &Seq2SeqBatch) -> Result<Vec<f32>>;

    /// Clears `states` and writes the first encoder state of a received `state`.
    fn start(&mut self, state: &[f32], states: &mut Vec<f32>) -> Result<()>;

    /// Appends to `states` the encoder state after each action of `actions` (one or more
    /// actions of [`Seq2SeqModel::action_dim`] values, in order).
    fn push_actions(&mut self, actions: &[f32], states: &mut Vec<f32>) -> Result<()>;

    /// The prediction of the current state `ŝ_{t+z}` from the encoder states of an
    /// information state with `z ≥ 1` actions.
    fn predict_last(&mut self, states: &[f32]) -> Result<Vec<f32>>;

    /// Runs [`Seq2SeqModel::start`] and [`Seq2SeqModel::push_actions`] at `precision`
    /// from now on. The default accepts only [`OnlinePrecision::F32`].
    fn set_online_precision(&mut self, precision: OnlinePrecision) -> Result<()> {
        match precision {
            OnlinePrecision::F32 => Ok(()),
            OnlinePrecision::F16 => Err(Error::spec(
                "online_weights = \"f16\": this seq2seq model has no half-precision online \
                 path (the built-in `gru` has one)",
            )),
        }
    }

    /// Writes the weights to `path` (a safetensors file).
    fn save(&self, path: &Path) -> Result<()>;

    /// Reads what [`Seq2SeqModel::save`] wrote into this model, built from the same spec
    /// and sizes.
    fn load(&mut self, path: &Path) -> Result<()>;
}

/// The precision of the weights an online encoder's steps read (`online_weights` in an
/// encoder's table). Training always runs in `f32`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnlinePrecision {
    /// The trained weights as they are.
    #[default]
    F32,
    /// The GRU's encoder `W_i` and `W_h` rounded to half precision (`deer_nn::HalfMatrix`):
    /// with AVX-512, or AVX2 with F16C, each encoder step reads half the bytes and takes
    /// about half the time (`results/2026-12-18-encode-latency-avx2/`,
    /// `results/2026-12-18-encode-latency-stream/`); the representation moves by ~1e-4
    /// (measured under 2e-3 against PyTorch's fixtures).
    F16,
}

impl OnlinePrecision {
    /// Whether this is the default, `f32` (so specs without the field keep their keys).
    pub fn is_f32(&self) -> bool {
        *self == Self::F32
    }
}

/// What a model is built for: the sizes of the env's states and actions and the longest
/// delay it will encode (the pretraining's `max_delay`; a model over a fixed-size input,
/// as `mlp_padded`, pads to it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub struct ModelShape {
    /// Values per state.
    pub state_dim: usize,
    /// Values per action.
    pub action_dim: usize,
    /// The longest delay (number of actions) of an information state it encodes.
    pub max_delay: usize,
}

impl ModelShape {
    /// The shape of `state_dim`-d states, `action_dim`-d actions and delays up to
    /// `max_delay`.
    pub fn new(state_dim: usize, action_dim: usize, max_delay: usize) -> Self {
        Self {
            state_dim,
            action_dim,
            max_delay,
        }
    }
}

/// A model's spec: its sizes and choices, from the `[model]` table (`type` names it).
#[typetag::serde(tag = "type")]
pub trait Seq2SeqModelSpec: Debug + Send + Sync {
    /// Checks the fields, naming the bad one.
    fn validate(&self) -> Result<()>;

    /// A model of `shape` (its states, actions and longest delay), initialised from `seed`.
    fn build(&self, shape: &ModelShape, seed: u64) -> Result<Box<dyn Seq2SeqModel>>;

    /// A short label for folder names, e.g. `k256` (default: the type's name).
    fn label(&self) -> String {
        self.typetag_name().to_string()
    }

    /// A copy.
    fn clone_spec(&self) -> Box<dyn Seq2SeqModelSpec>;
}

/// The `[model]` table's path before it had a file of its own (plugins use it).
pub use crate::model_spec::{DEFAULT_MODEL, ModelSpec};

/// Checks that every registered model deserializes through typetag under its name (and
/// so was linked in); returns the names that do not.
pub fn check_registry() -> std::result::Result<(), Vec<String>> {
    let missing: Vec<String> = registry::names(PluginKind::Model)
        .into_iter()
        .filter(|name| {
            let mut table = toml::Table::new();
            table.insert("type".into(), toml::Value::String((*name).into()));
            toml::Value::Table(table)
                .try_into::<Box<dyn Seq2SeqModelSpec>>()
                .is_err_and(|e| e.to_string().contains("unknown variant"))
        })
        .map(|name| format!("model `{name}`"))
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(missing)
    }
}

/// An error for a model's input of the wrong size.
pub fn size_error(what: &str, expected: usize, got: usize) -> Error {
    Error::Space(format!(
        "the seq2seq model takes {expected}-value {what}s; it got {got} values"
    ))
}
