//! Model `tanh_rnn`: a seq2seq model of information states written on deer-nn's autodiff
//! path (burn, through `deer::nn::burn`): its forward passes and its online steps, as an
//! `AutodiffSeq2Seq` that `deer::encoders::autodiff_model::AutodiffModel` runs (Adam,
//! validation errors, weights files); no gradient derived by hand. `deer pretrain` trains
//! it and the `gru_seq2seq` encoder runs it, as they do the built-in GRU.
//!
//! ```text
//! h_0 = tanh(W_s s + b_s)                      the received state
//! h_i = tanh(W_h h_{i-1} + W_a a_i + b_h)       one more action
//! ŝ_{t+i} = W_o h_i + b_o                       each state decodes the one it stands for
//! ```
//!
//! The representation is `h_z`. Each state predicts its own step, so the decoder needs no
//! previous state and the teacher forcing (`feed`) does not apply.
//!
//! ```toml
//! [model]
//! type = "tanh_rnn"
//! hidden = 32
//! ```

// burn as deer re-exports it: no burn dependency of our own to pin, and `burn::` in scope
// for its derive macros (`#[derive(Module)]` expands to `burn::module::...` paths).
use burn::module::Module;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::tanh;
use deer::encoders::autodiff_batch::{BatchTensors, masked_mse};
use deer::encoders::autodiff_model::{AutodiffModel, AutodiffSeq2Seq};
use deer::encoders::{ModelShape, Seq2SeqModel, Seq2SeqModelSpec};
use deer::nn::autodiff::{linear, matrix, plain_device, train_device, values};
use deer::nn::burn;
use deer::nn::init::linear_bound;
use deer::nn::seq2seq::Seq2SeqBatch;
use deer::{Error, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The `format` tag of the model's weights file.
const WEIGHTS_FORMAT: &str = "deer-example-tanh-rnn-v1";

/// The `[model]` table of `tanh_rnn`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TanhRnnSpec {
    /// The size of each state, and so of the representation (default 32).
    #[serde(default = "default_hidden")]
    pub hidden: usize,
}

fn default_hidden() -> usize {
    32
}

#[typetag::serde(name = "tanh_rnn")]
impl Seq2SeqModelSpec for TanhRnnSpec {
    fn validate(&self) -> Result<()> {
        if (1..=4096).contains(&self.hidden) {
            Ok(())
        } else {
            Err(Error::spec(format!(
                "tanh_rnn: hidden must be in 1..=4096, got {}",
                self.hidden
            )))
        }
    }

    fn build(&self, shape: &ModelShape, seed: u64) -> Result<Box<dyn Seq2SeqModel>> {
        self.validate()?;
        let (state_dim, action_dim) = (shape.state_dim, shape.action_dim);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let device = train_device();
        let h = self.hidden;
        let mut layer =
            |fan_in, fan_out| linear(fan_in, fan_out, linear_bound(fan_in), &mut rng, &device);
        let net = TanhRnn {
            state: layer(state_dim, h),
            hidden: layer(h, h),
            action: layer(action_dim, h),
            output: layer(h, state_dim),
        };
        Ok(Box::new(AutodiffModel::new(TanhRnnModel {
            net,
            state_dim,
            action_dim,
            hidden: h,
        })))
    }

    fn label(&self) -> String {
        format!("rnn{}", self.hidden)
    }

    fn clone_spec(&self) -> Box<dyn Seq2SeqModelSpec> {
        Box::new(self.clone())
    }
}

deer::register_plugin!(
    Model,
    "tanh_rnn",
    "example: a tanh RNN on deer-nn's autodiff path whose every state decodes its own step (`hidden`)"
);

/// The network, a burn module (parameters named by field: `state.weight`, …).
#[derive(Module, Debug)]
pub struct TanhRnn {
    state: Linear,
    hidden: Linear,
    action: Linear,
    output: Linear,
}

impl TanhRnn {
    fn first(&self, states: Tensor<2>) -> Tensor<2> {
        tanh(self.state.forward(states))
    }

    fn next(&self, h: Tensor<2>, actions: Tensor<2>) -> Tensor<2> {
        tanh(self.hidden.forward(h) + self.action.forward(actions))
    }

    /// The predictions `[B, L, S]` of a batch (`L` its longest delay).
    fn predict(&self, batch: &BatchTensors) -> Tensor<3> {
        let mut h = self.first(batch.states.clone());
        let mut predictions = Vec::with_capacity(batch.steps);
        for i in 0..batch.steps {
            h = self.next(h, BatchTensors::step(&batch.actions, i));
            predictions.push(self.output.forward(h.clone()));
        }
        Tensor::stack(predictions, 1)
    }
}

/// The model: the network on burn's autodiff device and its sizes.
pub struct TanhRnnModel {
    net: TanhRnn,
    state_dim: usize,
    action_dim: usize,
    hidden: usize,
}

impl TanhRnnModel {
    fn row(values: &[f32]) -> Tensor<2> {
        matrix(values.to_vec(), 1, values.len(), &plain_device())
    }
}

impl AutodiffSeq2Seq for TanhRnnModel {
    type Net = TanhRnn;
    const WEIGHTS_FORMAT: &'static str = WEIGHTS_FORMAT;

    fn net(&self) -> &TanhRnn {
        &self.net
    }

    fn set_net(&mut self, net: TanhRnn) {
        self.net = net;
    }

    fn state_dim(&self) -> usize {
        self.state_dim
    }

    fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn representation_dim(&self) -> usize {
        self.hidden
    }

    /// Each state decodes its own step: the teacher forcing `feed` does not apply.
    fn training_loss(&self, batch: &Seq2SeqBatch, _feed: &[f32]) -> Result<Tensor<1>> {
        let batch = BatchTensors::new(batch, None, &train_device())?;
        Ok(masked_mse(self.net.predict(&batch), &batch))
    }

    fn validation_predictions(&self, batch: &Seq2SeqBatch) -> Result<Tensor<3>> {
        let batch = BatchTensors::new(batch, None, &plain_device())?;
        Ok(self.net.valid().predict(&batch))
    }

    fn fork(&self) -> Self {
        Self {
            net: self.net.clone().fork(&train_device()),
            state_dim: self.state_dim,
            action_dim: self.action_dim,
            hidden: self.hidden,
        }
    }

    /// The online steps keep nothing beside the states.
    fn clear_online(&mut self) {}

    fn start(&mut self, state: &[f32], states: &mut Vec<f32>) -> Result<()> {
        states.clear();
        states.extend(values(self.net.valid().first(Self::row(state)))?);
        Ok(())
    }

    fn push_actions(&mut self, actions: &[f32], states: &mut Vec<f32>) -> Result<()> {
        let net = self.net.valid();
        for action in actions.chunks_exact(self.action_dim.max(1)) {
            let last = Self::row(&states[states.len() - self.hidden..]);
            states.extend(values(net.next(last, Self::row(action)))?);
        }
        Ok(())
    }

    fn predict_last(&mut self, states: &[f32]) -> Result<Vec<f32>> {
        let last = Self::row(&states[states.len() - self.hidden..]);
        values(self.net.valid().output.forward(last))
    }
}
