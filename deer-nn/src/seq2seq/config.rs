//! [`Seq2SeqConfig`]: the seq2seq's sizes and the choices the paper leaves open.

use deer_core::Result;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::Seq2Seq;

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
    /// Checks the sizes: `hidden` and `embedding` in `1..=`[`deer_core::bounds::MAX_WIDTH`].
    pub fn validate(&self) -> Result<()> {
        use deer_core::bounds::{MAX_WIDTH, size};
        size("hidden", self.hidden, 1, MAX_WIDTH)?;
        size("embedding", self.embedding, 1, MAX_WIDTH)
    }

    /// A network for `state_dim`-d states and `action_dim`-d actions, initialised as
    /// PyTorch's `nn.Linear` and `nn.GRU` are, drawn from `rng` layer by layer.
    pub fn init<R: Rng + ?Sized>(
        &self,
        state_dim: usize,
        action_dim: usize,
        rng: &mut R,
    ) -> Seq2Seq {
        Seq2Seq::init(self, state_dim, action_dim, rng)
    }
}
