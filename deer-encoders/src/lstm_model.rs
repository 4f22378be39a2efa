//! `lstm_seq2seq`: the appendix's seq2seq with LSTM cells in place of the GRUs, on
//! deer-nn's autodiff path (burn). The sizes and choices are the GRU's
//! ([`Seq2SeqConfig`]); the equations are [`deer_nn::seq2seq`]'s with an LSTM state
//! `(h, c)` where the GRU has `h`:
//!
//! ```text
//! (h_1, c_1) = LSTM_en(MLP_S1(s_t), (0, 0))
//! (h_i, c_i) = LSTM_en(MLP_A(a_{t+i-2}), (h_{i-1}, c_{i-1}))      i = 2..d+1
//! (h̄_0, c̄_0) = (h_{d+1}, c_{d+1}),   ctx_i = Attention((h_1..h_{d+1}), h̄_i)
//! (h̄_i, c̄_i) = LSTM_de(MLP_S2(x_{i-1}) ⊕ ctx_{i-1}, (h̄_{i-1}, c̄_{i-1}))   (x_0 = 0)
//! ŝ_{t+i} = MLP_S3(h̄_i ⊕ ctx_{i-1})
//! ```
//!
//! The LSTM cell is PyTorch's `nn.LSTMCell` (gates `i, f, g, o`):
//! `c' = σ(f) c + σ(i) tanh(g)`, `h' = σ(o) tanh(c')`. The representation is `h_{d+1}`
//! (`hidden` values). Online, the encoder states are the `h_i`; the model keeps the cell
//! state of the last step it ran, so [`Seq2SeqModel::push_actions`] and
//! [`Seq2SeqModel::predict_last`] continue the information state last started.
//!
//! ```toml
//! [model]
//! type = "lstm_seq2seq"
//! hidden = 256       # K1
//! embedding = 64     # K2
//! attention = "dot"  # or "scaled_dot"
//! ```

use burn::module::Module;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::{relu, sigmoid, softmax, tanh};
use deer_core::{Error, MemoryEstimate, Result};
use deer_nn::autodiff::{linear, matrix, plain_device, train_device, values};
use deer_nn::burn;
use deer_nn::init::linear_bound;
use deer_nn::seq2seq::{Attention, EmbeddingActivation, Seq2SeqBatch, Seq2SeqConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::autodiff_batch::{BatchTensors, masked_mse};
use crate::autodiff_model::{AutodiffModel, AutodiffSeq2Seq};
use crate::seq2seq_model::{ModelShape, Seq2SeqModel, Seq2SeqModelSpec, size_error};

/// The `format` tag of the model's weights file.
const WEIGHTS_FORMAT: &str = "deer-lstm-seq2seq-v1";

/// The score of a padded encoder state (PyTorch's reference masks with the same).
const MASKED_SCORE: f32 = -1e30;

/// The `[model]` table of `lstm_seq2seq`: the GRU seq2seq's fields and defaults.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct LstmModelSpec(pub Seq2SeqConfig);

#[typetag::serde(name = "lstm_seq2seq")]
impl Seq2SeqModelSpec for LstmModelSpec {
    fn validate(&self) -> Result<()> {
        self.0.validate()
    }

    fn build(&self, shape: &ModelShape, seed: u64) -> Result<Box<dyn Seq2SeqModel>> {
        self.0.validate()?;
        let (s, a, h, e) = (
            shape.state_dim,
            shape.action_dim,
            self.0.hidden,
            self.0.embedding,
        );
        let cells = |input: usize| 4 * h * (input + h + 2);
        let params = (s + 1) * e * 2 + (a + 1) * e + cells(e) + cells(e + h) + (2 * h + 1) * s;
        // Weights, gradients, Adam's two moments, and the copies that pretraining and the
        // online encoders keep.
        MemoryEstimate::new()
            .floats(
                "the lstm seq2seq's parameters (hidden, embedding)",
                (params as u128).saturating_mul(6),
            )
            .check_fits(
                "the lstm_seq2seq model",
                deer_core::memory::available_bytes(),
            )?;
        Ok(Box::new(AutodiffModel::new(LstmModel::new(
            &self.0, shape, seed,
        ))))
    }

    fn label(&self) -> String {
        format!("lstm{}", self.0.hidden)
    }

    fn clone_spec(&self) -> Box<dyn Seq2SeqModelSpec> {
        Box::new(self.clone())
    }
}

deer_core::register_plugin!(
    Model,
    "lstm_seq2seq",
    "the appendix's seq2seq with LSTM cells, on the autodiff path (`hidden` K1, `embedding` K2, `attention`, `embedding_activation`)"
);

/// An LSTM cell, PyTorch's `nn.LSTMCell`: `input` and `hidden` make the four gates
/// `i, f, g, o` side by side (`[4H]`).
#[derive(Module, Debug)]
pub struct LstmCell {
    input: Linear,
    hidden: Linear,
}

impl LstmCell {
    /// A cell from `input`-d inputs to `hidden` values, every weight and bias uniform in
    /// `±1/sqrt(hidden)` (PyTorch's initialisation).
    fn init(input: usize, hidden: usize, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        let bound = linear_bound(hidden);
        Self {
            input: linear(input, 4 * hidden, bound, rng, device),
            hidden: linear(hidden, 4 * hidden, bound, rng, device),
        }
    }

    /// `(h', c')` from the input `x` and the state `(h, c)`, each `[B, ·]`.
    fn forward(&self, x: Tensor<2>, h: Tensor<2>, c: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let gates = self.input.forward(x) + self.hidden.forward(h);
        let mut parts = gates.chunk(4, 1).into_iter();
        let mut next = || parts.next().unwrap_or_else(|| unreachable!("four gates"));
        let (i, f, g, o) = (next(), next(), next(), next());
        let c = sigmoid(f) * c + sigmoid(i) * tanh(g);
        (sigmoid(o) * tanh(c.clone()), c)
    }
}

/// The network, a burn module (parameters named by field, as the PyTorch reference's).
#[derive(Module, Debug)]
pub struct LstmSeq2Seq {
    state_embedding: Linear,
    action_embedding: Linear,
    encoder: LstmCell,
    decoder_state_embedding: Linear,
    decoder: LstmCell,
    output: Linear,
}

/// The encoder's pass over a batch: every `h_i` and the last `(h, c)`.
struct Encoded {
    /// `[B, L + 1, H]`.
    states: Tensor<3>,
    h: Tensor<2>,
    c: Tensor<2>,
}

impl LstmSeq2Seq {
    /// The network of `config`'s sizes, drawn from `seed` layer by layer.
    fn init(config: &Seq2SeqConfig, s: usize, a: usize, seed: u64, device: &Device) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (h, e) = (config.hidden, config.embedding);
        let layer = |fan_in, fan_out, rng: &mut ChaCha8Rng| {
            linear(fan_in, fan_out, linear_bound(fan_in), rng, device)
        };
        Self {
            state_embedding: layer(s, e, &mut rng),
            action_embedding: layer(a, e, &mut rng),
            encoder: LstmCell::init(e, h, &mut rng, device),
            decoder_state_embedding: layer(s, e, &mut rng),
            decoder: LstmCell::init(e + h, h, &mut rng, device),
            output: layer(2 * h, s, &mut rng),
        }
    }

    fn hidden(&self) -> usize {
        self.encoder.hidden.weight.dims()[0]
    }

    /// `(h_1, c_1)` of the received states `[B, S]`.
    fn first(&self, states: Tensor<2>, act: EmbeddingActivation) -> (Tensor<2>, Tensor<2>) {
        let [n, _] = states.dims();
        let zeros = Tensor::zeros([n, self.hidden()], &states.device());
        let x = embed(&self.state_embedding, states, act);
        self.encoder.forward(x, zeros.clone(), zeros)
    }

    /// One more action `[B, A]` from `(h, c)`.
    fn next(
        &self,
        actions: Tensor<2>,
        (h, c): (Tensor<2>, Tensor<2>),
        act: EmbeddingActivation,
    ) -> (Tensor<2>, Tensor<2>) {
        let x = embed(&self.action_embedding, actions, act);
        self.encoder.forward(x, h, c)
    }

    /// The encoder over a batch; a row past its delay keeps its state.
    fn encode(&self, batch: &BatchTensors, act: EmbeddingActivation) -> Encoded {
        let (mut h, mut c) = self.first(batch.states.clone(), act);
        let mut states = vec![h.clone()];
        for i in 0..batch.steps {
            let action = BatchTensors::step(&batch.actions, i);
            let (h_new, c_new) = self.next(action, (h.clone(), c.clone()), act);
            let real = BatchTensors::step(&batch.mask, i);
            h = h.clone() + real.clone() * (h_new - h);
            c = c.clone() + real * (c_new - c);
            states.push(h.clone());
        }
        Encoded {
            states: Tensor::stack(states, 1),
            h,
            c,
        }
    }

    /// The decoder's `steps` predictions `[B, steps, S]` over `encoded` (`score_bias`:
    /// [`score_bias`]'s). Step `i > 0` is fed the previous prediction, or with `targets`
    /// the true previous state where their teacher forcing says so.
    fn decode(
        &self,
        encoded: Encoded,
        score_bias: Tensor<2>,
        steps: usize,
        config: &Seq2SeqConfig,
        targets: Option<&BatchTensors>,
    ) -> Tensor<3> {
        let Encoded { states, h, c } = encoded;
        let [n, _, hidden] = states.dims();
        let scale = match config.attention {
            Attention::Dot => 1.0,
            Attention::ScaledDot => 1.0 / (hidden as f32).sqrt(),
        };
        let s = self.output.weight.dims()[1];
        let (mut h, mut c) = (h, c);
        let mut predictions: Vec<Tensor<2>> = Vec::with_capacity(steps);
        for i in 0..steps {
            let k = states.dims()[1];
            let scores = states
                .clone()
                .matmul(h.clone().unsqueeze_dim::<3>(2))
                .reshape([n, k])
                .mul_scalar(scale)
                + score_bias.clone();
            let weights = softmax(scores, 1);
            let context = weights
                .unsqueeze_dim::<3>(1)
                .matmul(states.clone())
                .reshape([n, hidden]);
            let previous = match (predictions.last(), targets) {
                (None, _) => Tensor::zeros([n, s], &h.device()),
                (Some(prediction), Some(batch)) => {
                    let truth = BatchTensors::step(&batch.targets, i - 1);
                    prediction.clone() + batch.feed_at(i) * (truth - prediction.clone())
                }
                (Some(prediction), None) => prediction.clone(),
            };
            let x = Tensor::cat(
                vec![
                    embed(
                        &self.decoder_state_embedding,
                        previous,
                        config.embedding_activation,
                    ),
                    context.clone(),
                ],
                1,
            );
            (h, c) = self.decoder.forward(x, h, c);
            predictions.push(
                self.output
                    .forward(Tensor::cat(vec![h.clone(), context], 1)),
            );
        }
        Tensor::stack(predictions, 1)
    }

    /// The predictions `[B, L, S]` of a batch, teacher-forced by its `feed`.
    fn predict(&self, batch: &BatchTensors, config: &Seq2SeqConfig) -> Tensor<3> {
        let encoded = self.encode(batch, config.embedding_activation);
        self.decode(encoded, score_bias(batch), batch.steps, config, Some(batch))
    }
}

/// The attention's score bias `[B, L + 1]`: `0` on each row's real encoder states
/// (`h_1 .. h_{d+1}`), [`MASKED_SCORE`] on padding.
fn score_bias(batch: &BatchTensors) -> Tensor<2> {
    let mask = batch.mask.clone().reshape([batch.rows, batch.steps]);
    let ones = Tensor::ones([batch.rows, 1], &mask.device());
    Tensor::cat(vec![ones, mask], 1)
        .sub_scalar(1.0)
        .mul_scalar(-MASKED_SCORE)
}

/// An embedding layer and its activation.
fn embed(layer: &Linear, x: Tensor<2>, act: EmbeddingActivation) -> Tensor<2> {
    let y = layer.forward(x);
    match act {
        EmbeddingActivation::Relu => relu(y),
        EmbeddingActivation::None => y,
    }
}

/// The LSTM seq2seq and its online cell state (a [`Seq2SeqModel`] through
/// [`AutodiffModel`]).
pub struct LstmModel {
    net: LstmSeq2Seq,
    config: Seq2SeqConfig,
    state_dim: usize,
    action_dim: usize,
    /// `c` after the last online step.
    cell: Vec<f32>,
}

impl LstmModel {
    /// A model of `config`'s sizes for `shape`, its weights drawn from `seed`.
    pub fn new(config: &Seq2SeqConfig, shape: &ModelShape, seed: u64) -> Self {
        let (s, a) = (shape.state_dim, shape.action_dim);
        let net = LstmSeq2Seq::init(config, s, a, seed, &train_device());
        Self::over(net, config, s, a)
    }

    fn over(net: LstmSeq2Seq, config: &Seq2SeqConfig, s: usize, a: usize) -> Self {
        Self {
            net,
            config: config.clone(),
            state_dim: s,
            action_dim: a,
            cell: Vec::new(),
        }
    }

    /// The network (its parameters named as the PyTorch reference's modules).
    pub fn net(&self) -> &LstmSeq2Seq {
        &self.net
    }

    /// The model with the network replaced (e.g. by one whose weights were set by name).
    pub fn with_net(mut self, net: LstmSeq2Seq) -> Self {
        self.net = net;
        self
    }

    /// The loss of `batch` with the teacher forcing `feed`, on the autodiff device (the
    /// loss an optimiser step minimises), and its predictions `[B, L, S]`.
    ///
    /// # Errors
    /// If `feed` does not fit the batch.
    pub fn loss(&self, batch: &Seq2SeqBatch, feed: &[f32]) -> Result<(Tensor<1>, Tensor<3>)> {
        let tensors = BatchTensors::new(batch, Some(feed), &train_device())?;
        let predictions = self.net.predict(&tensors, &self.config);
        Ok((masked_mse(predictions.clone(), &tensors), predictions))
    }

    fn row(values: &[f32]) -> Tensor<2> {
        matrix(values.to_vec(), 1, values.len(), &plain_device())
    }
}

impl AutodiffSeq2Seq for LstmModel {
    type Net = LstmSeq2Seq;
    const WEIGHTS_FORMAT: &'static str = WEIGHTS_FORMAT;

    fn net(&self) -> &LstmSeq2Seq {
        &self.net
    }

    fn set_net(&mut self, net: LstmSeq2Seq) {
        self.net = net;
    }

    fn state_dim(&self) -> usize {
        self.state_dim
    }

    fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn representation_dim(&self) -> usize {
        self.config.hidden
    }

    fn training_loss(&self, batch: &Seq2SeqBatch, feed: &[f32]) -> Result<Tensor<1>> {
        self.loss(batch, feed).map(|(loss, _)| loss)
    }

    fn validation_predictions(&self, batch: &Seq2SeqBatch) -> Result<Tensor<3>> {
        let tensors = BatchTensors::new(batch, None, &plain_device())?;
        let net = self.net.valid();
        let encoded = net.encode(&tensors, self.config.embedding_activation);
        let bias = score_bias(&tensors);
        Ok(net.decode(encoded, bias, tensors.steps, &self.config, None))
    }

    fn fork(&self) -> Self {
        let net = self.net.clone().fork(&train_device());
        Self::over(net, &self.config, self.state_dim, self.action_dim)
    }

    fn clear_online(&mut self) {
        self.cell.clear();
    }

    fn start(&mut self, state: &[f32], states: &mut Vec<f32>) -> Result<()> {
        if state.len() != self.state_dim {
            return Err(size_error("state", self.state_dim, state.len()));
        }
        let (h, c) = self
            .net
            .valid()
            .first(Self::row(state), self.config.embedding_activation);
        states.clear();
        states.extend(values(h)?);
        self.cell = values(c)?;
        Ok(())
    }

    fn push_actions(&mut self, actions: &[f32], states: &mut Vec<f32>) -> Result<()> {
        let (a, hidden) = (self.action_dim, self.config.hidden);
        if a == 0 || !actions.len().is_multiple_of(a) {
            return Err(size_error("action", a, actions.len()));
        }
        if states.len() < hidden || self.cell.len() != hidden {
            return Err(Error::Other(
                "the seq2seq model was given an action before a state".into(),
            ));
        }
        let net = self.net.valid();
        let mut h = Self::row(&states[states.len() - hidden..]);
        let mut c = Self::row(&self.cell);
        for action in actions.chunks_exact(a) {
            (h, c) = net.next(Self::row(action), (h, c), self.config.embedding_activation);
            states.extend(values(h.clone())?);
        }
        self.cell = values(c)?;
        Ok(())
    }

    fn predict_last(&mut self, states: &[f32]) -> Result<Vec<f32>> {
        let hidden = self.config.hidden;
        let k = states.len() / hidden;
        if k < 2 || self.cell.len() != hidden {
            return Err(Error::Other(
                "the seq2seq model predicts a state only after at least one action".into(),
            ));
        }
        let device = plain_device();
        let all = Tensor::<3>::from_data(
            burn::tensor::TensorData::new(states[..k * hidden].to_vec(), [1, k, hidden]),
            &device,
        );
        let encoded = Encoded {
            states: all,
            h: Self::row(&states[(k - 1) * hidden..k * hidden]),
            c: Self::row(&self.cell),
        };
        let bias = Tensor::zeros([1, k], &device);
        let net = self.net.valid();
        let predictions = values(net.decode(encoded, bias, k - 1, &self.config, None))?;
        Ok(predictions[(k - 2) * self.state_dim..].to_vec())
    }
}
