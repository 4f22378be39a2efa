//! [`Seq2Seq`]: the network as one flat parameter vector (in the `[in, out]` layout, layer
//! by layer: Adam is one loop), its sizes, its initialisation and its weights files.
//!
//! The forward pass ([`super::forward`]), the backward pass through time
//! ([`super::backward`]) and the online encoder's incremental step ([`super::online`]) are
//! methods of it in files of their own.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use deer_core::Result;
use rand::Rng;

use super::{Attention, EmbeddingActivation, Seq2SeqConfig};
use crate::init::{fill_uniform, linear_bound};
use crate::matmul::{MatRef, matmul};
use crate::weights::{self, NamedTensor, ReadNamed, WeightsFile, named_linear, read_linear};

/// The `format` tag of a seq2seq's weights file.
pub const WEIGHTS_FORMAT: &str = "deer-seq2seq-weights-v1";

/// The layers, in the order of the flat parameter vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Layer {
    StateEmbedding,
    ActionEmbedding,
    EncoderInput,
    EncoderHidden,
    DecoderStateEmbedding,
    DecoderInput,
    DecoderHidden,
    Output,
}

impl Layer {
    /// The layer's name in weights files (PyTorch's `state_dict` prefix).
    fn name(self) -> &'static str {
        match self {
            Layer::StateEmbedding => "state_embedding",
            Layer::ActionEmbedding => "action_embedding",
            Layer::EncoderInput => "encoder_gru.input",
            Layer::EncoderHidden => "encoder_gru.hidden",
            Layer::DecoderStateEmbedding => "decoder_state_embedding",
            Layer::DecoderInput => "decoder_gru.input",
            Layer::DecoderHidden => "decoder_gru.hidden",
            Layer::Output => "output",
        }
    }
}

pub(super) const LAYERS: [Layer; 8] = [
    Layer::StateEmbedding,
    Layer::ActionEmbedding,
    Layer::EncoderInput,
    Layer::EncoderHidden,
    Layer::DecoderStateEmbedding,
    Layer::DecoderInput,
    Layer::DecoderHidden,
    Layer::Output,
];

/// Where a layer's weight (`[fan_in, fan_out]` row-major) and bias sit in the flat vector.
#[derive(Clone, Copy, Debug)]
pub(super) struct Span {
    pub(super) fan_in: usize,
    pub(super) fan_out: usize,
    pub(super) weight: usize,
    pub(super) bias: usize,
    pub(super) end: usize,
}

/// The network as one flat parameter vector, with its sizes.
#[derive(Clone, Debug)]
pub struct Seq2Seq {
    pub(super) state_dim: usize,
    pub(super) action_dim: usize,
    pub(super) hidden: usize,
    pub(super) embedding: usize,
    pub(super) attention: Attention,
    pub(super) activation: EmbeddingActivation,
    params: Vec<f32>,
    /// See [`Seq2Seq::weights_version`].
    weights_version: u64,
}

/// Equal sizes, choices and parameters (the weights' versions aside).
impl PartialEq for Seq2Seq {
    fn eq(&self, other: &Self) -> bool {
        (
            self.state_dim,
            self.action_dim,
            self.hidden,
            self.embedding,
            self.attention,
            self.activation,
        ) == (
            other.state_dim,
            other.action_dim,
            other.hidden,
            other.embedding,
            other.attention,
            other.activation,
        ) && self.params == other.params
    }
}

/// A weights version no network has had yet in this process.
fn new_weights_version() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

impl Layer {
    /// Whether the layer is one of a GRU's (initialised with `1/sqrt(K1)`).
    fn is_gru(self) -> bool {
        matches!(
            self,
            Layer::EncoderInput | Layer::EncoderHidden | Layer::DecoderInput | Layer::DecoderHidden
        )
    }
}

impl Seq2Seq {
    /// A network of `config`'s sizes for `state_dim`-d states and `action_dim`-d actions,
    /// initialised as PyTorch's `nn.Linear` (bound `1/sqrt(fan_in)`) and `nn.GRU` (bound
    /// `1/sqrt(K1)`) are, layer by layer in the flat vector's order, each weight then its bias.
    pub fn init<R: Rng + ?Sized>(
        config: &Seq2SeqConfig,
        state_dim: usize,
        action_dim: usize,
        rng: &mut R,
    ) -> Self {
        let mut net = Self::zeros(config, state_dim, action_dim);
        for layer in LAYERS {
            let s = net.span(layer);
            let bound = if layer.is_gru() {
                linear_bound(net.hidden)
            } else {
                linear_bound(s.fan_in)
            };
            let (weight, bias) =
                net.params_mut()[s.weight..s.end].split_at_mut(s.fan_in * s.fan_out);
            fill_uniform(weight, bias, bound, rng);
        }
        net
    }

    /// The number of parameters a network of `config`'s sizes has, computed without
    /// allocating them (saturating: sizes that would overflow are huge anyway).
    pub fn parameter_count(config: &Seq2SeqConfig, state_dim: usize, action_dim: usize) -> u128 {
        let shapes = Self::without_params(config, state_dim, action_dim);
        LAYERS
            .iter()
            .map(|&l| {
                let (fan_in, fan_out) = shapes.shape(l);
                (fan_in as u128 + 1).saturating_mul(fan_out as u128)
            })
            .fold(0u128, u128::saturating_add)
    }

    /// A network of `config`'s sizes with every parameter 0.
    pub fn zeros(config: &Seq2SeqConfig, state_dim: usize, action_dim: usize) -> Self {
        let mut net = Self::without_params(config, state_dim, action_dim);
        net.params = vec![0.0; net.span(Layer::Output).end];
        net
    }

    /// The sizes of a network, with no parameters allocated yet.
    fn without_params(config: &Seq2SeqConfig, state_dim: usize, action_dim: usize) -> Self {
        Self {
            state_dim,
            action_dim,
            hidden: config.hidden,
            embedding: config.embedding,
            attention: config.attention,
            activation: config.embedding_activation,
            params: Vec::new(),
            weights_version: new_weights_version(),
        }
    }

    /// The sizes and choices this network was made with.
    pub fn config(&self) -> Seq2SeqConfig {
        Seq2SeqConfig {
            hidden: self.hidden,
            embedding: self.embedding,
            attention: self.attention,
            embedding_activation: self.activation,
        }
    }

    /// Values per state.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// Values per action.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// `K1`: the GRUs' hidden size, the representation's length.
    pub fn hidden_size(&self) -> usize {
        self.hidden
    }

    /// The parameters of `flat` (a vector in the layout of [`Seq2Seq::params`]) as
    /// PyTorch's `state_dict` would hold them (e.g. `encoder_gru.input.weight`, `[3·K1,
    /// K2]`).
    pub fn named(&self, flat: &[f32]) -> Vec<NamedTensor> {
        LAYERS
            .iter()
            .flat_map(|&layer| {
                let s = self.span(layer);
                named_linear(
                    layer.name(),
                    &flat[s.weight..s.bias],
                    &flat[s.bias..s.end],
                    s.fan_in,
                )
            })
            .collect()
    }

    /// Sets every parameter from the arrays `read` gives for the names of
    /// [`Seq2Seq::named`]; nothing changes unless all of them read.
    pub fn set_named(&mut self, read: &mut ReadNamed<'_>) -> Result<()> {
        let mut params = vec![0.0; self.params.len()];
        for layer in LAYERS {
            let s = self.span(layer);
            let (weight, bias) = params[s.weight..s.end].split_at_mut(s.fan_in * s.fan_out);
            read_linear(layer.name(), weight, bias, s.fan_in, read)?;
        }
        self.params = params;
        self.weights_version = new_weights_version();
        Ok(())
    }

    /// Writes the weights to `path` ([`crate::weights`]' format, tagged
    /// [`WEIGHTS_FORMAT`]).
    pub fn save(&self, path: &Path) -> Result<()> {
        weights::save(path, &self.named(&self.params), WEIGHTS_FORMAT)
    }

    /// Reads the weights in `path` (written by [`Seq2Seq::save`], by an older deer through
    /// burn's store, or a PyTorch `state_dict` of the same names) into this network, whose
    /// sizes they must have.
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let file = WeightsFile::read_foreign_too(path, WEIGHTS_FORMAT, "seq2seq weights")?;
        self.set_named(&mut |name, shape| file.get(name, shape))
    }

    pub(super) fn shape(&self, layer: Layer) -> (usize, usize) {
        let (s, a, h, e) = (self.state_dim, self.action_dim, self.hidden, self.embedding);
        match layer {
            Layer::StateEmbedding | Layer::DecoderStateEmbedding => (s, e),
            Layer::ActionEmbedding => (a, e),
            Layer::EncoderInput => (e, 3 * h),
            Layer::EncoderHidden | Layer::DecoderHidden => (h, 3 * h),
            Layer::DecoderInput => (e + h, 3 * h),
            Layer::Output => (2 * h, s),
        }
    }

    pub(super) fn span(&self, layer: Layer) -> Span {
        let mut start = 0;
        for l in LAYERS {
            let (fan_in, fan_out) = self.shape(l);
            if l == layer {
                let bias = start + fan_in * fan_out;
                return Span {
                    fan_in,
                    fan_out,
                    weight: start,
                    bias,
                    end: bias + fan_out,
                };
            }
            start += (fan_in + 1) * fan_out;
        }
        unreachable!("every layer is in LAYERS")
    }

    pub(super) fn weight(&self, layer: Layer) -> MatRef<'_> {
        let s = self.span(layer);
        MatRef::new(&self.params[s.weight..s.bias], s.fan_in, s.fan_out)
    }

    pub(super) fn bias(&self, layer: Layer) -> &[f32] {
        let s = self.span(layer);
        &self.params[s.bias..s.end]
    }

    /// The weight (`[in, out]` row-major) and bias of the layer named `name` (e.g.
    /// `encoder_gru.input`) in `flat`, a vector in the layout of [`Seq2Seq::params`]
    /// (the parameters, their gradients, Adam's moments).
    pub fn layer_of<'a>(&self, flat: &'a [f32], name: &str) -> Option<(&'a [f32], &'a [f32])> {
        let layer = LAYERS.into_iter().find(|l| l.name() == name)?;
        let s = self.span(layer);
        Some((flat.get(s.weight..s.bias)?, flat.get(s.bias..s.end)?))
    }

    /// All parameters, flat.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, flat, mutably (the weights take a new
    /// [`Seq2Seq::weights_version`]).
    pub fn params_mut(&mut self) -> &mut [f32] {
        self.weights_version = new_weights_version();
        &mut self.params
    }

    /// An id of the current weights, for what is derived from them and kept (the online
    /// step's half-precision copy and its projections of recent actions): equal versions
    /// mean equal weights. A clone keeps its original's version; every change of the
    /// weights ([`Seq2Seq::params_mut`], [`Seq2Seq::set_named`], [`Seq2Seq::load`]) takes
    /// one no network of this process has had.
    pub fn weights_version(&self) -> u64 {
        self.weights_version
    }

    /// `out = x W + b` (then the embedding activation when `embed`), for `rows` rows.
    pub(super) fn affine(
        &self,
        layer: Layer,
        x: &[f32],
        rows: usize,
        out: &mut [f32],
        embed: bool,
    ) {
        let s = self.span(layer);
        matmul(
            out,
            MatRef::new(x, rows, s.fan_in),
            self.weight(layer),
            false,
        );
        let bias = self.bias(layer);
        let relu = embed && self.activation == EmbeddingActivation::Relu;
        for row in out[..rows * s.fan_out].chunks_exact_mut(s.fan_out) {
            for (y, b) in row.iter_mut().zip(bias) {
                let v = *y + b;
                *y = if relu { v.max(0.0) } else { v };
            }
        }
    }

    /// `1` or `1/sqrt(K1)`: the attention score's factor.
    pub(super) fn score_scale(&self) -> f32 {
        match self.attention {
            Attention::Dot => 1.0,
            Attention::ScaledDot => 1.0 / (self.hidden as f32).sqrt(),
        }
    }
}
