//! Model `transformer`: a small transformer encoder over the information state's tokens,
//! a deer seq2seq model written as a third party would, on deer-nn's autodiff path (burn
//! through `deer::nn::burn`: forward passes, `backward()`, Adam; no gradient by hand).
//! `deer pretrain` trains it; the `gru_seq2seq`, `predicted_state` and `online_seq2seq`
//! encoders run it, as they do the built-in GRU.
//!
//! ```text
//! tokens  x_0 = summary + p_0                    a learned summary token
//!         x_1 = W_s s_t + b_s + p_1              the received state
//!         x_{1+i} = W_a a_{t+i-1} + b_a + p_{1+i}   each action, i = 1..z
//! layers  x = LN1(x + MHA(x)),  x = LN2(x + W_2 ReLU(W_1 x))   (post-norm, × layers)
//! r = x_0                                        the representation (`dim` values)
//! ŝ_{t+1} .. ŝ_{t+D} = W_o r + b_o               slot i predicts s_{t+i}
//! ```
//!
//! Attention is over all the real tokens (padded action tokens masked as keys); the layer
//! is PyTorch's `nn.TransformerEncoderLayer` (`batch_first`, ReLU, dropout 0), checked
//! against it in `tests/transformer_vs_pytorch.rs`. The positions are learned, one per
//! token slot up to `D` actions (the pretraining's `max_delay`). Online, each action
//! re-encodes the whole information state (at most `D + 2` tokens): the model keeps the
//! received state and the actions since of the information state last started.
//!
//! ```toml
//! [model]
//! type = "transformer"
//! dim = 128          # M: the tokens' width and the representation's length
//! heads = 4
//! layers = 2
//! feedforward = 256
//! ```

pub mod network;

use burn::module::Module;
use burn::prelude::*;
use deer::encoders::autodiff_batch::{BatchTensors, OnlineInfoState, masked_mse, predict_slot};
use deer::encoders::autodiff_model::{AutodiffModel, AutodiffSeq2Seq};
use deer::encoders::{ModelShape, Seq2SeqModel, Seq2SeqModelSpec};
use deer::nn::autodiff::{matrix, plain_device, train_device, values};
use deer::nn::burn;
use deer::nn::seq2seq::Seq2SeqBatch;
use deer::{Error, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use network::{MASKED_SCORE, NetSizes, TransformerNet};

/// The `format` tag of the model's weights file.
const WEIGHTS_FORMAT: &str = "deer-transformer-v1";

/// The `[model]` table of `transformer`. The issue that asked for it fixed 2 layers, 4
/// heads, learned positions and a summary token; the widths are ours.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransformerSpec {
    /// `M`, the tokens' width and the representation's length (default 128).
    pub dim: usize,
    /// Attention heads per layer; must divide `dim` (default 4).
    pub heads: usize,
    /// Encoder layers (default 2).
    pub layers: usize,
    /// The feed-forward block's hidden width (default 256, twice `dim`).
    pub feedforward: usize,
}

impl Default for TransformerSpec {
    fn default() -> Self {
        Self {
            dim: 128,
            heads: 4,
            layers: 2,
            feedforward: 256,
        }
    }
}

/// The largest `dim` and `feedforward` accepted.
const MAX_WIDTH: usize = 8192;

#[typetag::serde(name = "transformer")]
impl Seq2SeqModelSpec for TransformerSpec {
    fn validate(&self) -> Result<()> {
        let check = |name: &str, value: usize, max: usize| {
            if (1..=max).contains(&value) {
                Ok(())
            } else {
                Err(Error::spec(format!(
                    "transformer: {name} must be in 1..={max}, got {value}"
                )))
            }
        };
        check("dim", self.dim, MAX_WIDTH)?;
        check("feedforward", self.feedforward, MAX_WIDTH)?;
        check("layers", self.layers, 16)?;
        check("heads", self.heads, self.dim)?;
        if !self.dim.is_multiple_of(self.heads) {
            return Err(Error::spec(format!(
                "transformer: heads = {} must divide dim = {}",
                self.heads, self.dim
            )));
        }
        Ok(())
    }

    fn build(&self, shape: &ModelShape, seed: u64) -> Result<Box<dyn Seq2SeqModel>> {
        self.validate()?;
        if shape.max_delay == 0 || shape.max_delay > deer::delay::MAX_DELAY {
            return Err(Error::spec(format!(
                "transformer: max_delay must be in 1..={}, got {}",
                deer::delay::MAX_DELAY,
                shape.max_delay
            )));
        }
        // Weights, gradients, Adam's two moments and the copies pretraining keeps, checked
        // before anything is allocated.
        let (m, f) = (self.dim as u128, self.feedforward as u128);
        let layer = 4 * m * m + 2 * m * f + 9 * m + f;
        let (s, a, d) = (
            shape.state_dim as u128,
            shape.action_dim as u128,
            shape.max_delay as u128,
        );
        let params = self.layers as u128 * layer + (s + a + d + 5) * m + d * s * (m + 1);
        deer::MemoryEstimate::new()
            .floats("the transformer's parameters", params.saturating_mul(6))
            .check_fits("the transformer model", deer::memory::available_bytes())?;
        Ok(Box::new(AutodiffModel::new(TransformerModel::new(
            self, shape, seed,
        ))))
    }

    fn label(&self) -> String {
        format!("tf{}x{}", self.dim, self.layers)
    }

    fn clone_spec(&self) -> Box<dyn Seq2SeqModelSpec> {
        Box::new(self.clone())
    }
}

deer::register_plugin!(
    Model,
    "transformer",
    "plugin: a transformer over the state and action tokens, the representation from a summary token (`dim`, `heads`, `layers`, `feedforward`)"
);

/// The key bias `[B, 1, 1, L + 2]` of a batch: the summary and state tokens are always
/// real, action token `i` where the row's delay exceeds `i`.
fn key_bias(batch: &BatchTensors) -> Tensor<4> {
    let (n, l) = (batch.rows, batch.steps);
    let mask = batch.mask.clone().reshape([n, l]);
    let ones = Tensor::ones([n, 2], &mask.device());
    Tensor::cat(vec![ones, mask], 1)
        .sub_scalar(1.0)
        .mul_scalar(-MASKED_SCORE)
        .reshape([n, 1, 1, l + 2])
}

/// The model: the network on burn's autodiff device and the online information state (a
/// `Seq2SeqModel` through `AutodiffModel`).
pub struct TransformerModel {
    net: TransformerNet,
    shape: ModelShape,
    dim: usize,
    /// The information state last started.
    info: OnlineInfoState,
}

impl TransformerModel {
    /// A model of `spec`'s sizes for `shape`, its weights drawn from `seed`.
    pub fn new(spec: &TransformerSpec, shape: &ModelShape, seed: u64) -> Self {
        let sizes = NetSizes {
            state: shape.state_dim,
            action: shape.action_dim,
            max_delay: shape.max_delay,
            dim: spec.dim,
            heads: spec.heads,
            layers: spec.layers,
            feedforward: spec.feedforward,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Self {
            net: TransformerNet::init(&sizes, &mut rng, &train_device()),
            shape: *shape,
            dim: spec.dim,
            info: OnlineInfoState::new(*shape),
        }
    }

    /// The model with the network replaced (e.g. by one whose weights were set by name).
    pub fn with_net(mut self, net: TransformerNet) -> Self {
        self.net = net;
        self
    }

    /// The representations `[B, M]` and predictions `[B, L, S]` of `batch` by `net`.
    fn run(&self, net: &TransformerNet, batch: &BatchTensors) -> (Tensor<2>, Tensor<3>) {
        let (s, d) = (self.shape.state_dim, self.shape.max_delay);
        let r = net.represent(batch.states.clone(), batch.actions.clone(), key_bias(batch));
        let all = net.predict(r.clone()).reshape([batch.rows, d, s]);
        (r, all.narrow(1, 0, batch.steps))
    }

    fn check_delays(&self, batch: &Seq2SeqBatch) -> Result<()> {
        let longest = batch.delays.iter().copied().max().unwrap_or(0);
        if longest > self.shape.max_delay {
            return Err(Error::Other(format!(
                "transformer was built for delays up to {}; the batch holds a delay of {longest}",
                self.shape.max_delay
            )));
        }
        Ok(())
    }

    /// The loss of `batch` on the autodiff device (what an optimiser step minimises), the
    /// representations `[B, M]` and the predictions `[B, L, S]`.
    ///
    /// # Errors
    /// If the batch holds longer delays than the model was built for.
    pub fn loss(&self, batch: &Seq2SeqBatch) -> Result<(Tensor<1>, Tensor<2>, Tensor<3>)> {
        self.check_delays(batch)?;
        let tensors = BatchTensors::new(batch, None, &train_device())?;
        let (r, predictions) = self.run(&self.net, &tensors);
        Ok((masked_mse(predictions.clone(), &tensors), r, predictions))
    }

    /// The representation of the online information state.
    fn represent_online(&self) -> Result<Vec<f32>> {
        let (s, a, z) = (
            self.shape.state_dim,
            self.shape.action_dim,
            self.info.delay(),
        );
        let device = plain_device();
        let state = matrix(self.info.state().to_vec(), 1, s, &device);
        let actions = Tensor::<3>::from_data(
            burn::tensor::TensorData::new(self.info.actions().to_vec(), [1, z, a]),
            &device,
        );
        let bias = Tensor::zeros([1, 1, 1, z + 2], &device);
        values(self.net.valid().represent(state, actions, bias))
    }
}

impl AutodiffSeq2Seq for TransformerModel {
    type Net = TransformerNet;
    const WEIGHTS_FORMAT: &'static str = WEIGHTS_FORMAT;

    fn net(&self) -> &TransformerNet {
        &self.net
    }

    fn set_net(&mut self, net: TransformerNet) {
        self.net = net;
    }

    fn state_dim(&self) -> usize {
        self.shape.state_dim
    }

    fn action_dim(&self) -> usize {
        self.shape.action_dim
    }

    fn representation_dim(&self) -> usize {
        self.dim
    }

    /// The teacher forcing does not apply: every slot is predicted from the tokens alone.
    fn training_loss(&self, batch: &Seq2SeqBatch, _feed: &[f32]) -> Result<Tensor<1>> {
        self.loss(batch).map(|(loss, _, _)| loss)
    }

    fn validation_predictions(&self, batch: &Seq2SeqBatch) -> Result<Tensor<3>> {
        self.check_delays(batch)?;
        let tensors = BatchTensors::new(batch, None, &plain_device())?;
        Ok(self.run(&self.net.valid(), &tensors).1)
    }

    fn fork(&self) -> Self {
        Self {
            net: self.net.clone().fork(&train_device()),
            shape: self.shape,
            dim: self.dim,
            info: OnlineInfoState::new(self.shape),
        }
    }

    fn clear_online(&mut self) {
        self.info.clear();
    }

    fn start(&mut self, state: &[f32], states: &mut Vec<f32>) -> Result<()> {
        self.info.start(state)?;
        states.clear();
        states.extend(self.represent_online()?);
        Ok(())
    }

    fn push_actions(&mut self, actions: &[f32], states: &mut Vec<f32>) -> Result<()> {
        self.info.check_actions(actions)?;
        for action in actions.chunks_exact(self.shape.action_dim) {
            self.info.push(action)?;
            states.extend(self.represent_online()?);
        }
        Ok(())
    }

    fn predict_last(&mut self, states: &[f32]) -> Result<Vec<f32>> {
        let m = self.dim;
        predict_slot(states, m, &self.shape, |last| {
            let last = matrix(last.to_vec(), 1, m, &plain_device());
            values(self.net.valid().predict(last))
        })
    }
}
