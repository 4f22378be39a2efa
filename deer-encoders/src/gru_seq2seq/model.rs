//! [`Seq2Seq`]: the paper's encoder-decoder (appendix, "Details of the pretrained model").
//!
//! Encoder, for an information state `(s_t, a_t, ..., a_{t+d-1})`:
//!
//! ```text
//! h_1 = GRU_en(MLP_S1(s_t), 0)
//! h_i = GRU_en(MLP_A(a_{t+i-2}), h_{i-1})          i = 2..d+1
//! ```
//!
//! `h_{d+1}` is the representation the agent acts on. Batches are padded to the longest
//! delay; a padded step leaves the hidden state as it was, so each row's final state is its
//! own `h_{d+1}`. Decoder, with attention over `(h_1, ..., h_{d+1})` (padding masked):
//!
//! ```text
//! h̄_0 = h_{d+1},   c_i = Attention((h_1..h_{d+1}), h̄_i)
//! h̄_1 = GRU_de(MLP_S2(0) ⊕ c_0, h̄_0)
//! h̄_i = GRU_de(MLP_S2(x_{i-1}) ⊕ c_{i-1}, h̄_{i-1})  i = 2..d
//! ŝ_{t+i} = MLP_S3(h̄_i ⊕ c_{i-1})                   i = 1..d
//! ```
//!
//! where `x_{i-1}` is the true `s_{t+i-1}` with the teacher-forcing probability and the
//! prediction `ŝ_{t+i-1}` otherwise (gradients flow through a fed prediction).

use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::TensorData;
use burn::tensor::activation::{relu, softmax};
use deer_core::{Error, Result};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::info_state_dataset::Seq2SeqBatch;
use crate::nn::gru::GruCell;
use crate::nn::mlp::init_linear;

/// How the decoder scores the encoder states against its hidden state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Attention {
    /// `h_j · h̄` (Luong's dot score; the paper does not name its attention).
    #[default]
    Dot,
    /// `h_j · h̄ / sqrt(K1)`.
    ScaledDot,
}

/// What follows each embedding layer (`MLP_S1`, `MLP_A`, `MLP_S2`; the paper gives each one
/// layer and no activation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EmbeddingActivation {
    /// `max(0, x)`.
    #[default]
    Relu,
    /// The layer's output as is.
    None,
}

/// The seq2seq's sizes and choices (the appendix's table "Parameters of the pretrained
/// model").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Seq2SeqConfig {
    /// `K1`, the GRUs' hidden size and so the representation's length (paper: 128, 256 or
    /// 512; 256 recommended; default 256).
    pub hidden: usize,
    /// `K2`, the embeddings' size (paper: 64; default 64).
    pub embedding: usize,
    /// The attention score (default `dot`).
    pub attention: Attention,
    /// After each embedding layer (default `relu`).
    pub embedding_activation: EmbeddingActivation,
}

impl Default for Seq2SeqConfig {
    fn default() -> Self {
        Self {
            hidden: 256,
            embedding: 64,
            attention: Attention::Dot,
            embedding_activation: EmbeddingActivation::Relu,
        }
    }
}

impl Seq2SeqConfig {
    /// Checks the sizes.
    pub fn validate(&self) -> Result<()> {
        if self.hidden == 0 || self.embedding == 0 {
            return Err(Error::spec(format!(
                "seq2seq: hidden ({}) and embedding ({}) must be at least 1",
                self.hidden, self.embedding
            )));
        }
        Ok(())
    }

    /// A network for `state_dim`-d states and `action_dim`-d actions, initialised as
    /// PyTorch's `nn.Linear` and `nn.GRU` are, drawn from `rng`.
    pub fn init<R: Rng + ?Sized>(
        &self,
        state_dim: usize,
        action_dim: usize,
        rng: &mut R,
        device: &Device,
    ) -> Seq2Seq {
        let (k1, k2) = (self.hidden, self.embedding);
        Seq2Seq {
            state_embedding: init_linear(state_dim, k2, rng, device),
            action_embedding: init_linear(action_dim, k2, rng, device),
            encoder_gru: GruCell::init(k2, k1, rng, device),
            decoder_state_embedding: init_linear(state_dim, k2, rng, device),
            decoder_gru: GruCell::init(k1 + k2, k1, rng, device),
            output: init_linear(2 * k1, state_dim, rng, device),
            attention: self.attention,
            embedding_activation: self.embedding_activation,
        }
    }
}

/// The encoder-decoder. Parameter names (in safetensors files) are the field paths, e.g.
/// `encoder_gru.input.weight`.
#[derive(Module, Debug)]
pub struct Seq2Seq {
    /// `MLP_S1: S → K2`, the received state's embedding.
    pub state_embedding: Linear,
    /// `MLP_A: A → K2`, each action's embedding.
    pub action_embedding: Linear,
    /// `GRU_en: K2 → K1`.
    pub encoder_gru: GruCell,
    /// `MLP_S2: S → K2`, the decoder's embedding of the previous state.
    pub decoder_state_embedding: Linear,
    /// `GRU_de: K1 + K2 → K1`.
    pub decoder_gru: GruCell,
    /// `MLP_S3: 2 K1 → S`, a predicted state from `h̄_i ⊕ c_{i-1}`.
    pub output: Linear,
    /// The attention score.
    #[module(skip)]
    pub attention: Attention,
    /// After each embedding layer.
    #[module(skip)]
    pub embedding_activation: EmbeddingActivation,
}

/// A [`Seq2SeqBatch`] as tensors, cut to the longest delay in it (`L`).
#[derive(Clone, Debug)]
pub struct Seq2SeqInput {
    /// `[B, S]`.
    pub states: Tensor<2>,
    /// `[B, L, A]`.
    pub actions: Tensor<3>,
    /// `[B, L, S]`.
    pub targets: Tensor<3>,
    /// `[B, L]`: 1 where step `i < d`, else 0.
    pub step_mask: Tensor<2>,
    /// `[B, L + 1]`: 0 over `h_1..h_{d+1}`, a large negative number over padding.
    pub attention_bias: Tensor<2>,
}

/// Added to the attention scores of padded steps: their weight after the softmax is 0.
const MASKED_SCORE: f32 = -1e30;

impl Seq2SeqInput {
    /// The batch's arrays as tensors on `device`.
    pub fn new(batch: &Seq2SeqBatch, device: &Device) -> Self {
        let n = batch.len();
        let d = batch.max_delay;
        let (s, a) = (batch.state_dim, batch.action_dim);
        let l = batch.delays.iter().copied().max().unwrap_or(0);
        let mut actions = Vec::with_capacity(n * l * a);
        let mut targets = Vec::with_capacity(n * l * s);
        let mut step_mask = Vec::with_capacity(n * l);
        let mut attention_bias = Vec::with_capacity(n * (l + 1));
        for (b, &delay) in batch.delays.iter().enumerate() {
            actions.extend_from_slice(&batch.actions[b * d * a..(b * d + l) * a]);
            targets.extend_from_slice(&batch.targets[b * d * s..(b * d + l) * s]);
            step_mask.extend((0..l).map(|i| if i < delay { 1.0 } else { 0.0 }));
            attention_bias.extend((0..=l).map(|j| if j <= delay { 0.0 } else { MASKED_SCORE }));
        }
        let tensor3 =
            |v: Vec<f32>, w: usize| Tensor::from_data(TensorData::new(v, [n, l, w]), device);
        let tensor2 = |v: Vec<f32>, w: usize| Tensor::from_data(TensorData::new(v, [n, w]), device);
        Self {
            states: tensor2(batch.states.clone(), s),
            actions: tensor3(actions, a),
            targets: tensor3(targets, s),
            step_mask: tensor2(step_mask, l),
            attention_bias: tensor2(attention_bias, l + 1),
        }
    }

    /// The longest delay `L`.
    pub fn steps(&self) -> usize {
        self.step_mask.dims()[1]
    }
}

/// The encoder's states of a batch.
#[derive(Clone, Debug)]
pub struct Encoded {
    /// `(h_1, ..., h_{L+1})`, `[B, L + 1, K1]` (past a row's `d + 1`, copies of its last).
    pub states: Tensor<3>,
    /// Each row's representation `h_{d+1}`, `[B, K1]`.
    pub representation: Tensor<2>,
}

impl Seq2Seq {
    fn embed(&self, layer: &Linear, x: Tensor<2>) -> Tensor<2> {
        let y = layer.forward(x);
        match self.embedding_activation {
            EmbeddingActivation::Relu => relu(y),
            EmbeddingActivation::None => y,
        }
    }

    /// `K1`.
    pub fn hidden_size(&self) -> usize {
        self.encoder_gru.hidden_size()
    }

    /// `h_1 = GRU_en(MLP_S1(s), 0)` of each row of `states` (`[B, S]` → `[B, K1]`).
    pub fn first_state(&self, states: Tensor<2>) -> Tensor<2> {
        let [n, _] = states.dims();
        let device = states.device();
        let zeros = Tensor::zeros([n, self.hidden_size()], &device);
        self.encoder_gru
            .step(self.embed(&self.state_embedding, states), zeros)
    }

    /// `h_{i+1} = GRU_en(MLP_A(a), h_i)` (`[B, A]`, `[B, K1]` → `[B, K1]`): the encoder's
    /// state after one more action.
    pub fn next_state(&self, hidden: Tensor<2>, actions: Tensor<2>) -> Tensor<2> {
        self.encoder_gru
            .step(self.embed(&self.action_embedding, actions), hidden)
    }

    /// Runs the encoder over the batch.
    pub fn encode(&self, input: &Seq2SeqInput) -> Encoded {
        let [n, l, a] = input.actions.dims();
        let k1 = self.hidden_size();
        let mut h = self.first_state(input.states.clone());
        let mut states = vec![h.clone()];
        if l > 0 {
            // Every action's input projection in one product.
            let embedded = self.embed(
                &self.action_embedding,
                input.actions.clone().reshape([n * l, a]),
            );
            let projected = self.encoder_gru.project(embedded).reshape([n, l, 3 * k1]);
            for i in 0..l {
                let gi = projected.clone().narrow(1, i, 1).reshape([n, 3 * k1]);
                let next = self.encoder_gru.step_projected(gi, h.clone());
                let keep = input.step_mask.clone().narrow(1, i, 1);
                h = h.clone() + keep * (next - h);
                states.push(h.clone());
            }
        }
        Encoded {
            states: Tensor::stack(states, 1),
            representation: h,
        }
    }

    /// The attention context of `query` (`[B, K1]`) over the encoder states.
    fn attend(&self, encoded: &Encoded, bias: &Tensor<2>, query: Tensor<2>) -> Tensor<2> {
        let [n, t, k1] = encoded.states.dims();
        let mut scores = encoded
            .states
            .clone()
            .matmul(query.reshape([n, k1, 1]))
            .reshape([n, t]);
        if self.attention == Attention::ScaledDot {
            scores = scores.div_scalar((k1 as f32).sqrt());
        }
        let weights = softmax(scores + bias.clone(), 1).reshape([n, 1, t]);
        weights.matmul(encoded.states.clone()).reshape([n, k1])
    }

    /// The decoder's predictions `ŝ_{t+1..t+L}` (`[B, L, S]`). Step `i > 1` is fed the true
    /// previous state where `true_state` (`[B, L]`, column `i - 1`; 1 or 0) is 1, and the
    /// previous prediction where it is 0. Column 0 is unused (step 1 is fed `MLP_S2(0)`).
    pub fn decode(
        &self,
        encoded: &Encoded,
        input: &Seq2SeqInput,
        true_state: &Tensor<2>,
    ) -> Tensor<3> {
        let [n, l, s] = input.targets.dims();
        let device = input.states.device();
        let mut hidden = encoded.representation.clone();
        let mut predictions: Vec<Tensor<2>> = Vec::with_capacity(l);
        for i in 0..l {
            let context = self.attend(encoded, &input.attention_bias, hidden.clone());
            let previous = match predictions.last() {
                None => Tensor::zeros([n, s], &device),
                Some(predicted) => {
                    let truth = input.targets.clone().narrow(1, i - 1, 1).reshape([n, s]);
                    let feed = true_state.clone().narrow(1, i, 1);
                    predicted.clone() + feed * (truth - predicted.clone())
                }
            };
            let embedded = self.embed(&self.decoder_state_embedding, previous);
            hidden = self
                .decoder_gru
                .step(Tensor::cat(vec![embedded, context.clone()], 1), hidden);
            predictions.push(
                self.output
                    .forward(Tensor::cat(vec![hidden.clone(), context], 1)),
            );
        }
        Tensor::stack(predictions, 1)
    }
}
