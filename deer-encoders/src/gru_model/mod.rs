//! `gru`: DEER's GRU seq2seq as a [`Seq2SeqModel`], deer-nn's flat network
//! ([`deer_nn::seq2seq::Seq2Seq`]) with its training step ([`split_batch`]: two halves as
//! parallel tasks), its validation and its incremental online step.
//!
//! ```toml
//! [model]            # `type = "gru"` is the default
//! hidden = 256       # K1
//! embedding = 64     # K2
//! attention = "dot"  # or "scaled_dot"
//! ```

pub mod bench;
pub mod split_batch;

use std::path::Path;

use deer_core::{MemoryEstimate, Result};
use deer_nn::seq2seq::{
    OnlineScratch, Seq2Seq, Seq2SeqBatch, Seq2SeqConfig, Seq2SeqTape, StepMajorBatch,
};
use deer_nn::{AdamSettings, SliceAdam};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::seq2seq_model::{
    ModelShape, OnlinePrecision, Seq2SeqModel, Seq2SeqModelSpec, size_error,
};
use split_batch::{SplitBatch, StepBuffers, train_step};

/// The `[model]` table of the GRU seq2seq: the appendix's sizes and the choices the paper
/// leaves open ([`Seq2SeqConfig`]'s fields).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct GruModelSpec(pub Seq2SeqConfig);

#[typetag::serde(name = "gru")]
impl Seq2SeqModelSpec for GruModelSpec {
    fn validate(&self) -> Result<()> {
        self.0.validate()
    }

    fn build(&self, shape: &ModelShape, seed: u64) -> Result<Box<dyn Seq2SeqModel>> {
        self.0.validate()?;
        let (state_dim, action_dim) = (shape.state_dim, shape.action_dim);
        // Weights, gradients, Adam's two moments, and the copies that pretraining (the best
        // epoch's) and the online encoders (the frozen one) keep.
        let params = Seq2Seq::parameter_count(&self.0, state_dim, action_dim);
        MemoryEstimate::new()
            .floats(
                "the seq2seq's parameters (hidden, embedding)",
                params.saturating_mul(6),
            )
            .check_fits("the gru model", deer_core::memory::available_bytes())?;
        let net = self
            .0
            .init(state_dim, action_dim, &mut ChaCha8Rng::seed_from_u64(seed));
        Ok(Box::new(GruModel::new(net)))
    }

    fn label(&self) -> String {
        format!("k{}", self.0.hidden)
    }

    fn clone_spec(&self) -> Box<dyn Seq2SeqModelSpec> {
        Box::new(self.clone())
    }
}

deer_core::register_plugin!(
    Model,
    "gru",
    "DEER's GRU seq2seq with attention (the paper's appendix; `hidden` K1, `embedding` K2, `attention`, `embedding_activation`)"
);

/// The GRU seq2seq with its optimiser and buffers.
#[derive(Clone, Debug)]
pub struct GruModel {
    net: Seq2Seq,
    optim: SliceAdam,
    buffers: StepBuffers,
    tape: Seq2SeqTape,
    scratch: OnlineScratch,
    /// The online steps' precision; with `F16`, `scratch` holds half-precision copies of
    /// the weights (not used once the weights change, remade at the next online step;
    /// dropped at once where the weights change here, to free their memory).
    precision: OnlinePrecision,
}

impl GruModel {
    /// The model over `net`, with a fresh optimiser.
    pub fn new(net: Seq2Seq) -> Self {
        Self {
            optim: SliceAdam::new(net.params().len()),
            net,
            buffers: StepBuffers::default(),
            tape: Seq2SeqTape::default(),
            scratch: OnlineScratch::default(),
            precision: OnlinePrecision::F32,
        }
    }

    /// The network.
    pub fn net(&self) -> &Seq2Seq {
        &self.net
    }

    /// Makes the half-precision copy of the weights when `precision` asks for one and it
    /// is missing (first use, or the weights changed since).
    fn refresh_online_copy(&mut self) -> Result<()> {
        if self.precision == OnlinePrecision::F16 && !self.scratch.is_half_precision(&self.net) {
            self.scratch.use_half_precision(&self.net)?;
        }
        Ok(())
    }
}

impl Seq2SeqModel for GruModel {
    fn state_dim(&self) -> usize {
        self.net.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.net.action_dim()
    }

    fn representation_dim(&self) -> usize {
        self.net.hidden_size()
    }

    /// A copy of the network with a fresh optimiser, its online steps at `f32` (callers
    /// that encode set the precision again, as `Seq2SeqEncoder::with_online_precision`).
    fn clone_model(&self) -> Box<dyn Seq2SeqModel> {
        Box::new(Self::new(self.net.clone()))
    }

    fn reset_optimizer(&mut self) {
        self.optim = SliceAdam::new(self.net.params().len());
    }

    fn train_step(
        &mut self,
        batch: &Seq2SeqBatch,
        feed: &[f32],
        lr: f64,
        adam: &AdamSettings,
    ) -> Result<f64> {
        self.scratch.use_full_precision();
        let split = SplitBatch::new(batch, feed);
        Ok(train_step(
            &mut self.net,
            &mut self.optim,
            (lr, adam),
            &split,
            &mut self.buffers,
        ))
    }

    fn row_errors(&mut self, batch: &Seq2SeqBatch) -> Result<Vec<f32>> {
        let steps = batch.delays.iter().copied().max().unwrap_or(0);
        let input = StepMajorBatch::new(batch, &vec![0.0; batch.len() * steps]);
        self.net.forward(&input, &mut self.tape);
        Ok(self.net.row_errors(&input, &self.tape))
    }

    fn start(&mut self, state: &[f32], states: &mut Vec<f32>) -> Result<()> {
        if state.len() != self.net.state_dim() {
            return Err(size_error("state", self.net.state_dim(), state.len()));
        }
        self.refresh_online_copy()?;
        self.net.start(state, states, &mut self.scratch);
        Ok(())
    }

    fn push_actions(&mut self, actions: &[f32], states: &mut Vec<f32>) -> Result<()> {
        let a = self.net.action_dim();
        if a == 0 || !actions.len().is_multiple_of(a) {
            return Err(size_error("action", a, actions.len()));
        }
        if states.len() < self.net.hidden_size() {
            return Err(deer_core::Error::Other(
                "the seq2seq model was given an action before a state".into(),
            ));
        }
        self.refresh_online_copy()?;
        self.net.push_actions(actions, states, &mut self.scratch);
        Ok(())
    }

    fn predict_last(&mut self, states: &[f32]) -> Result<Vec<f32>> {
        if states.len() < 2 * self.net.hidden_size() {
            return Err(deer_core::Error::Other(
                "the seq2seq model predicts a state only after at least one action".into(),
            ));
        }
        Ok(self.net.predict_last(states, &mut self.scratch))
    }

    fn set_online_precision(&mut self, precision: OnlinePrecision) -> Result<()> {
        self.precision = precision;
        self.scratch.use_full_precision();
        self.refresh_online_copy()
    }

    fn save(&self, path: &Path) -> Result<()> {
        self.net.save(path)
    }

    fn load(&mut self, path: &Path) -> Result<()> {
        self.scratch.use_full_precision();
        self.net.load(path)
    }
}
