//! [`AutodiffModel`]: one adapter that turns a seq2seq network on deer-nn's autodiff path
//! (burn) into a [`Seq2SeqModel`]. A model writes what is its own, [`AutodiffSeq2Seq`]: its
//! network, its loss and its validation predictions (forward passes: burn derives the
//! gradients) and its online steps; the adapter does the rest the same way for every model
//! (the Adam step on the masked MSE, the per-row validation errors, a batch with nothing to
//! predict, cloning for a refit, the weights file, the sizes).
//!
//! The built-in `lstm_seq2seq` and `mlp_padded` and the example plugins' `tanh_rnn` and
//! `transformer` are written this way.

use std::path::Path;

use burn::module::Module;
use burn::prelude::*;
use deer_core::Result;
use deer_nn::autodiff::{Adam, params, values};
use deer_nn::burn;
use deer_nn::{AdamSettings, seq2seq::Seq2SeqBatch};

use crate::autodiff_batch::{adam_step, nothing_to_predict, row_errors};
use crate::seq2seq_model::Seq2SeqModel;

/// What a seq2seq model on the autodiff path writes for [`AutodiffModel`] to run it.
pub trait AutodiffSeq2Seq: Send + 'static {
    /// The network, a burn module on the autodiff device (its parameters are what the
    /// weights file holds, named by the module's fields).
    type Net: Module + Clone + Send + 'static;

    /// The `format` tag of the weights file (e.g. `deer-lstm-seq2seq-v1`).
    const WEIGHTS_FORMAT: &'static str;

    /// The network.
    fn net(&self) -> &Self::Net;

    /// Replaces the network (after an optimiser step, or a load).
    fn set_net(&mut self, net: Self::Net);

    /// Values per state.
    fn state_dim(&self) -> usize;

    /// Values per action.
    fn action_dim(&self) -> usize;

    /// The length of the representation (what [`Seq2SeqModel::representation_dim`] says).
    fn representation_dim(&self) -> usize;

    /// The masked MSE of `batch` on the autodiff device, the states fed to the decoder as
    /// `feed` says (teacher forcing, `[B, L]` row-major; a model that does not feed its own
    /// predictions back ignores it). Never called with a batch that has nothing to predict.
    ///
    /// # Errors
    /// If the batch does not fit the model.
    fn training_loss(&self, batch: &Seq2SeqBatch, feed: &[f32]) -> Result<Tensor<1>>;

    /// The predictions `[B, L, S]` of `batch` without autodiff and without teacher
    /// forcing, for the validation errors.
    ///
    /// # Errors
    /// If the batch does not fit the model.
    fn validation_predictions(&self, batch: &Seq2SeqBatch) -> Result<Tensor<3>>;

    /// A copy that trains apart from this one (its network forked to the autodiff device),
    /// its online state cleared.
    fn fork(&self) -> Self
    where
        Self: Sized;

    /// Forgets the online state (after the weights were loaded).
    fn clear_online(&mut self);

    /// As [`Seq2SeqModel::start`].
    ///
    /// # Errors
    /// As [`Seq2SeqModel::start`].
    fn start(&mut self, state: &[f32], states: &mut Vec<f32>) -> Result<()>;

    /// As [`Seq2SeqModel::push_actions`].
    ///
    /// # Errors
    /// As [`Seq2SeqModel::push_actions`].
    fn push_actions(&mut self, actions: &[f32], states: &mut Vec<f32>) -> Result<()>;

    /// As [`Seq2SeqModel::predict_last`].
    ///
    /// # Errors
    /// As [`Seq2SeqModel::predict_last`].
    fn predict_last(&mut self, states: &[f32]) -> Result<Vec<f32>>;
}

/// A [`Seq2SeqModel`] over an [`AutodiffSeq2Seq`]: the model and its Adam.
pub struct AutodiffModel<M: AutodiffSeq2Seq> {
    model: M,
    adam: Adam,
}

impl<M: AutodiffSeq2Seq> AutodiffModel<M> {
    /// `model` with a fresh optimiser.
    pub fn new(model: M) -> Self {
        Self {
            model,
            adam: Adam::default(),
        }
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }
}

impl<M: AutodiffSeq2Seq> Seq2SeqModel for AutodiffModel<M> {
    fn state_dim(&self) -> usize {
        self.model.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.model.action_dim()
    }

    fn representation_dim(&self) -> usize {
        self.model.representation_dim()
    }

    fn clone_model(&self) -> Box<dyn Seq2SeqModel> {
        Box::new(Self::new(self.model.fork()))
    }

    fn reset_optimizer(&mut self) {
        self.adam = Adam::default();
    }

    fn train_step(
        &mut self,
        batch: &Seq2SeqBatch,
        feed: &[f32],
        lr: f64,
        adam: &AdamSettings,
    ) -> Result<f64> {
        if nothing_to_predict(batch) {
            return Ok(0.0);
        }
        let loss = self.model.training_loss(batch, feed)?;
        let (net, value) = adam_step(self.model.net().clone(), &mut self.adam, loss, lr, adam)?;
        self.model.set_net(net);
        Ok(value)
    }

    fn row_errors(&mut self, batch: &Seq2SeqBatch) -> Result<Vec<f32>> {
        if nothing_to_predict(batch) {
            return Ok(vec![0.0; batch.len()]);
        }
        let predictions = self.model.validation_predictions(batch)?;
        Ok(row_errors(&values(predictions)?, batch))
    }

    fn start(&mut self, state: &[f32], states: &mut Vec<f32>) -> Result<()> {
        self.model.start(state, states)
    }

    fn push_actions(&mut self, actions: &[f32], states: &mut Vec<f32>) -> Result<()> {
        self.model.push_actions(actions, states)
    }

    fn predict_last(&mut self, states: &[f32]) -> Result<Vec<f32>> {
        self.model.predict_last(states)
    }

    fn save(&self, path: &Path) -> Result<()> {
        params::save(self.model.net(), path, M::WEIGHTS_FORMAT)
    }

    fn load(&mut self, path: &Path) -> Result<()> {
        let net = params::load(self.model.net().clone(), path, M::WEIGHTS_FORMAT)?;
        self.model.set_net(net);
        self.model.clear_online();
        Ok(())
    }
}
