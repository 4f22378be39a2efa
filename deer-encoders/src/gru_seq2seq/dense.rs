//! [`DenseSeq2Seq`]: the [`Seq2Seq`] network's training arithmetic (forward pass, loss,
//! backward pass through time) on flat `f32` buffers, for pretraining.
//!
//! The equations are [`super::model`]'s, verified against PyTorch by the same fixtures
//! (`tests/gru_seq2seq_vs_pytorch.rs`); what differs is the execution. On burn each GRU
//! gate, mask and attention product was its own operation with a fresh buffer and a graph
//! node, and pretraining ran at 0.64x PyTorch's speed. Here all parameters are one flat
//! vector (in burn's `[in, out]` layout, layer by layer: Adam is one loop), every
//! intermediate lives in a reusable [`Seq2SeqTape`], the GRU's gates and the attention are
//! fused loops, and the weight gradients of every time step are one product over the
//! stacked steps. Batches are laid out step-major (`[step, row, …]`), so each time step's
//! rows are contiguous.
//!
//! [`DenseSeq2Seq::from_model`] and [`DenseSeq2Seq::to_model`] convert to and from the
//! burn module, which the encoders use online and which is saved.

use burn::module::Param;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::TensorData;
use deer_core::Result;

use super::model::{Attention, EmbeddingActivation, Seq2Seq};
use crate::info_state_dataset::Seq2SeqBatch;
use crate::nn::activation::{exp, sigmoid, tanh};
use crate::nn::matmul::{MatRef, matmul};
use crate::nn::tensor::{matrix, values};

/// The layers, in the order of the flat parameter vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layer {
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
    /// The field path in [`Seq2Seq`] (and so the name in its safetensors files).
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

const LAYERS: [Layer; 8] = [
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
struct Span {
    fan_in: usize,
    fan_out: usize,
    weight: usize,
    bias: usize,
    end: usize,
}

/// The network as one flat parameter vector, with its sizes.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseSeq2Seq {
    state_dim: usize,
    action_dim: usize,
    hidden: usize,
    embedding: usize,
    attention: Attention,
    activation: EmbeddingActivation,
    params: Vec<f32>,
}

/// A training batch laid out step-major, its rows sorted by delay (longest first), with
/// its teacher-forcing draws. With the rows sorted, the rows still running at step `i` are
/// a prefix, so every step works on its real rows only: padding (44% of the steps of
/// delays uniform in `1..=8`) costs nothing.
#[derive(Clone, Debug, Default)]
pub struct DenseInput {
    rows: usize,
    steps: usize,
    /// `[B, S]`.
    states: Vec<f32>,
    /// `[L, B, A]`.
    actions: Vec<f32>,
    /// `[L, B, S]`.
    targets: Vec<f32>,
    /// `[L, B]`: 1 where step `i` is fed the true previous state (step 0 unused).
    feed: Vec<f32>,
    /// Each sorted row's delay.
    sorted_delays: Vec<usize>,
    /// `active[i]`: the rows whose delay is at least `i` (`i = 0..=L`).
    active: Vec<usize>,
    /// The batch's row of each sorted row.
    order: Vec<usize>,
    /// The sorted row of each of the batch's rows.
    position: Vec<usize>,
    /// The delays in the batch's order.
    delays: Vec<usize>,
}

impl DenseInput {
    /// `batch` cut to its longest delay `L`, with `feed` its teacher-forcing draws
    /// (`[B, L]` row-major in the batch's order, 1 = feed the true previous state).
    ///
    /// # Panics
    /// If `feed` does not hold `B · L` values.
    pub fn new(batch: &Seq2SeqBatch, feed: &[f32]) -> Self {
        let (n, d) = (batch.len(), batch.max_delay);
        let (s, a) = (batch.state_dim, batch.action_dim);
        let l = batch.delays.iter().copied().max().unwrap_or(0);
        assert_eq!(feed.len(), n * l, "DenseInput: teacher-forcing draws");
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&b| std::cmp::Reverse(batch.delays[b]));
        let mut position = vec![0; n];
        for (p, &b) in order.iter().enumerate() {
            position[b] = p;
        }
        let sorted: Vec<usize> = order.iter().map(|&b| batch.delays[b]).collect();
        let mut input = Self {
            rows: n,
            steps: l,
            states: Vec::with_capacity(n * s),
            actions: Vec::with_capacity(l * n * a),
            targets: Vec::with_capacity(l * n * s),
            feed: Vec::with_capacity(l * n),
            active: (0..=l)
                .map(|i| sorted.iter().filter(|&&k| k >= i).count())
                .collect(),
            sorted_delays: sorted,
            position,
            delays: batch.delays.clone(),
            order,
        };
        for &b in &input.order {
            input
                .states
                .extend_from_slice(&batch.states[b * s..(b + 1) * s]);
        }
        for i in 0..l {
            for &b in &input.order {
                let at = b * d + i;
                input
                    .actions
                    .extend_from_slice(&batch.actions[at * a..(at + 1) * a]);
                input
                    .targets
                    .extend_from_slice(&batch.targets[at * s..(at + 1) * s]);
                input.feed.push(feed[b * l + i]);
            }
        }
        input
    }

    /// The number of pairs.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The longest delay `L`.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The teacher-forcing draw of the batch's row `b` at step `i` (1 = the true previous
    /// state fed).
    pub fn feed_at(&self, i: usize, b: usize) -> f32 {
        self.feed[i * self.rows + self.position[b]]
    }

    /// Each pair's delay, in the batch's order.
    pub fn delays(&self) -> &[usize] {
        &self.delays
    }
}

/// The intermediates of one forward pass and the backward pass's buffers, kept between
/// steps (everything `[step, row, …]`).
#[derive(Clone, Debug, Default)]
pub struct Seq2SeqTape {
    e_s: Vec<f32>,
    e_a: Vec<f32>,
    gi_s: Vec<f32>,
    gi_a: Vec<f32>,
    /// `h_1 .. h_{L+1}`, `[L + 1, B, H]`.
    enc_h: Vec<f32>,
    /// The encoder's gates per step, `[L + 1, B, H]` each.
    enc_gates: Gates,
    /// `h̄_0 .. h̄_L`, `[L + 1, B, H]`.
    dec_h: Vec<f32>,
    dec_gates: Gates,
    /// Attention weights, `[L, B, L + 1]`.
    weights: Vec<f32>,
    /// `c_0 .. c_{L-1}`, `[L, B, H]`.
    context: Vec<f32>,
    /// The decoder's previous states fed, `[L, B, S]`.
    prev: Vec<f32>,
    /// `MLP_S2` of them, `[L, B, E]`.
    e_d: Vec<f32>,
    /// `MLP_S2(prev) ⊕ c`, `[L, B, E + H]`.
    x_d: Vec<f32>,
    /// `h̄ ⊕ c`, `[L, B, 2H]`.
    out_in: Vec<f32>,
    /// The predictions, `[L, B, S]`.
    pub predictions: Vec<f32>,
    scratch_gi: Vec<f32>,
    scratch_gh: Vec<f32>,
    // Backward buffers.
    d_out: Vec<f32>,
    d_gi_d: Vec<f32>,
    d_gh_d: Vec<f32>,
    d_e_d: Vec<f32>,
    d_enc_h: Vec<f32>,
    d_gi_s: Vec<f32>,
    d_gi_a: Vec<f32>,
    d_gh_e: Vec<f32>,
    d_wide: Vec<f32>,
    d_h: Vec<f32>,
    d_h_next: Vec<f32>,
    d_ctx: Vec<f32>,
    d_prev_carry: Vec<f32>,
    d_emb: Vec<f32>,
    d_weights: Vec<f32>,
    d_e_s: Vec<f32>,
    d_e_a: Vec<f32>,
    /// `[B, H]` zeros: `h_0`.
    zeros: Vec<f32>,
}

/// A GRU's gate values per step, for its backward pass (`[steps, B, H]` each).
#[derive(Clone, Debug, Default)]
struct Gates {
    r: Vec<f32>,
    z: Vec<f32>,
    n: Vec<f32>,
    /// `W_hn h + b_hn`.
    ghn: Vec<f32>,
}

impl Gates {
    fn resize(&mut self, len: usize) {
        for v in [&mut self.r, &mut self.z, &mut self.n, &mut self.ghn] {
            v.resize(len, 0.0);
        }
    }
}

/// One GRU step for `rows` rows: from the projections `gi`, `gh` (`[rows, 3H]`) and the
/// previous state `h` (`[rows, H]`) into `out`, recording the gates at `at` (a step's
/// offset into `gates`).
fn gru_forward(
    gi: &[f32],
    gh: &[f32],
    h: &[f32],
    out: &mut [f32],
    gates: &mut Gates,
    at: usize,
    width: usize,
) {
    let w = width;
    for (b, (h, out)) in h.chunks_exact(w).zip(out.chunks_exact_mut(w)).enumerate() {
        let gi = &gi[b * 3 * w..(b + 1) * 3 * w];
        let gh = &gh[b * 3 * w..(b + 1) * 3 * w];
        let (gi_r, gi_z, gi_n) = (&gi[..w], &gi[w..2 * w], &gi[2 * w..]);
        let (gh_r, gh_z, gh_n) = (&gh[..w], &gh[w..2 * w], &gh[2 * w..]);
        let at = at + b * w;
        let r_out = &mut gates.r[at..at + w];
        let z_out = &mut gates.z[at..at + w];
        let n_out = &mut gates.n[at..at + w];
        let ghn_out = &mut gates.ghn[at..at + w];
        for k in 0..w {
            let r = sigmoid(gi_r[k] + gh_r[k]);
            let z = sigmoid(gi_z[k] + gh_z[k]);
            let n = tanh(gi_n[k] + r * gh_n[k]);
            out[k] = n + z * (h[k] - n);
            r_out[k] = r;
            z_out[k] = z;
            n_out[k] = n;
            ghn_out[k] = gh_n[k];
        }
    }
}

/// One GRU step's backward pass for the rows of `h`: from the gradient `dh_out` in its
/// output, the gradients in the projections (`d_gi`, `d_gh`, `[rows, 3H]`) and the direct
/// part of the gradient in the previous state `h` (`z ⊙ dh_out`, written to `dh_prev`; the
/// part through `W_h` is the caller's product).
#[allow(clippy::too_many_arguments)]
fn gru_backward(
    dh_out: &[f32],
    h: &[f32],
    gates: &Gates,
    at: usize,
    width: usize,
    d_gi: &mut [f32],
    d_gh: &mut [f32],
    dh_prev: &mut [f32],
) {
    let w = width;
    for (b, h) in h.chunks_exact(w).enumerate() {
        let (d_gi_r, rest) = d_gi[b * 3 * w..(b + 1) * 3 * w].split_at_mut(w);
        let (d_gi_z, d_gi_n) = rest.split_at_mut(w);
        let (d_gh_r, rest) = d_gh[b * 3 * w..(b + 1) * 3 * w].split_at_mut(w);
        let (d_gh_z, d_gh_n) = rest.split_at_mut(w);
        let at = at + b * w;
        let (r, z) = (&gates.r[at..at + w], &gates.z[at..at + w]);
        let (n, ghn) = (&gates.n[at..at + w], &gates.ghn[at..at + w]);
        let dh_out = &dh_out[b * w..(b + 1) * w];
        let dh_prev = &mut dh_prev[b * w..(b + 1) * w];
        for k in 0..w {
            let dh = dh_out[k];
            let dn = dh * (1.0 - z[k]);
            let dz = dh * (h[k] - n[k]);
            dh_prev[k] = dh * z[k];
            let dan = dn * (1.0 - n[k] * n[k]);
            let daz = dz * z[k] * (1.0 - z[k]);
            let dar = dan * ghn[k] * r[k] * (1.0 - r[k]);
            d_gi_r[k] = dar;
            d_gh_r[k] = dar;
            d_gi_z[k] = daz;
            d_gh_z[k] = daz;
            d_gi_n[k] = dan;
            d_gh_n[k] = dan * r[k];
        }
    }
}

/// `out[i] += Σ_rows m[row, i]` (a bias gradient).
fn add_column_sums(out: &mut [f32], m: &[f32]) {
    let width = out.len();
    for row in m.chunks_exact(width) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// Writes the rows `[left_i, right_i]` into `dst`.
fn concat_rows(dst: &mut [f32], left: &[f32], left_cols: usize, right: &[f32], right_cols: usize) {
    let width = left_cols + right_cols;
    for (row, (l, r)) in dst.chunks_exact_mut(width).zip(
        left.chunks_exact(left_cols)
            .zip(right.chunks_exact(right_cols)),
    ) {
        row[..left_cols].copy_from_slice(l);
        row[left_cols..].copy_from_slice(r);
    }
}

/// Splits the rows of `src` (`[rows, left + right]`): the left part is written into
/// `left`, the right part added into `right`.
fn split_rows(
    src: &[f32],
    left: &mut [f32],
    left_cols: usize,
    right: &mut [f32],
    right_cols: usize,
) {
    let width = left_cols + right_cols;
    for (row, (l, r)) in src.chunks_exact(width).zip(
        left.chunks_exact_mut(left_cols)
            .zip(right.chunks_exact_mut(right_cols)),
    ) {
        l.copy_from_slice(&row[..left_cols]);
        for (x, y) in r.iter_mut().zip(&row[left_cols..]) {
            *x += y;
        }
    }
}

impl DenseSeq2Seq {
    fn shape(&self, layer: Layer) -> (usize, usize) {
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

    fn span(&self, layer: Layer) -> Span {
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

    fn weight(&self, layer: Layer) -> MatRef<'_> {
        let s = self.span(layer);
        MatRef::new(&self.params[s.weight..s.bias], s.fan_in, s.fan_out)
    }

    fn bias(&self, layer: Layer) -> &[f32] {
        let s = self.span(layer);
        &self.params[s.bias..s.end]
    }

    /// The burn module's layers by field path.
    fn linears(model: &Seq2Seq) -> [(Layer, &Linear); 8] {
        [
            (Layer::StateEmbedding, &model.state_embedding),
            (Layer::ActionEmbedding, &model.action_embedding),
            (Layer::EncoderInput, &model.encoder_gru.input),
            (Layer::EncoderHidden, &model.encoder_gru.hidden),
            (Layer::DecoderStateEmbedding, &model.decoder_state_embedding),
            (Layer::DecoderInput, &model.decoder_gru.input),
            (Layer::DecoderHidden, &model.decoder_gru.hidden),
            (Layer::Output, &model.output),
        ]
    }

    /// The flat copy of `model`'s parameters.
    pub fn from_model(model: &Seq2Seq) -> Result<Self> {
        let [_, state_dim] = model.output.weight.val().dims();
        let [action_dim, _] = model.action_embedding.weight.val().dims();
        let [_, embedding] = model.state_embedding.weight.val().dims();
        let mut dense = Self {
            state_dim,
            action_dim,
            hidden: model.hidden_size(),
            embedding,
            attention: model.attention,
            activation: model.embedding_activation,
            params: Vec::new(),
        };
        let total = dense.span(Layer::Output).end;
        dense.params = vec![0.0; total];
        for (layer, linear) in Self::linears(model) {
            let span = dense.span(layer);
            let w = values(linear.weight.val())?;
            let b = match &linear.bias {
                Some(b) => values(b.val())?,
                None => vec![0.0; span.fan_out],
            };
            dense.params[span.weight..span.bias].copy_from_slice(&w);
            dense.params[span.bias..span.end].copy_from_slice(&b);
        }
        Ok(dense)
    }

    /// The burn module with these parameters, on `device`.
    pub fn to_model(&self, device: &Device) -> Seq2Seq {
        let linear = |layer: Layer| {
            let s = self.span(layer);
            let weight = matrix(
                self.params[s.weight..s.bias].to_vec(),
                s.fan_in,
                s.fan_out,
                device,
            );
            let bias = Tensor::from_data(
                TensorData::new(self.params[s.bias..s.end].to_vec(), [s.fan_out]),
                device,
            );
            Linear {
                weight: Param::from_tensor(weight),
                bias: Some(Param::from_tensor(bias)),
            }
        };
        Seq2Seq {
            state_embedding: linear(Layer::StateEmbedding),
            action_embedding: linear(Layer::ActionEmbedding),
            encoder_gru: crate::nn::gru::GruCell {
                input: linear(Layer::EncoderInput),
                hidden: linear(Layer::EncoderHidden),
            },
            decoder_state_embedding: linear(Layer::DecoderStateEmbedding),
            decoder_gru: crate::nn::gru::GruCell {
                input: linear(Layer::DecoderInput),
                hidden: linear(Layer::DecoderHidden),
            },
            output: linear(Layer::Output),
            attention: self.attention,
            embedding_activation: self.activation,
        }
    }

    /// The weight (`[in, out]` row-major) and bias of the layer at field path `name`
    /// (e.g. `encoder_gru.input`) in `flat`, a vector in the layout of
    /// [`DenseSeq2Seq::params`] (the parameters, their gradients, Adam's moments).
    pub fn layer_of<'a>(&self, flat: &'a [f32], name: &str) -> Option<(&'a [f32], &'a [f32])> {
        let layer = LAYERS.into_iter().find(|l| l.name() == name)?;
        let s = self.span(layer);
        Some((flat.get(s.weight..s.bias)?, flat.get(s.bias..s.end)?))
    }

    /// All parameters, flat.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, flat, mutably.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// `out = x W + b` (then the embedding activation when `embed`), for `rows` rows.
    fn affine(&self, layer: Layer, x: &[f32], rows: usize, out: &mut [f32], embed: bool) {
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

    fn score_scale(&self) -> f32 {
        match self.attention {
            Attention::Dot => 1.0,
            Attention::ScaledDot => 1.0 / (self.hidden as f32).sqrt(),
        }
    }

    /// The forward pass over `input`, recorded in `tape`; returns the sum of squared
    /// errors over the real steps (the loss before its division).
    pub fn forward(&self, input: &DenseInput, tape: &mut Seq2SeqTape) -> f64 {
        let (n, l) = (input.rows, input.steps);
        let (s, a, h, e) = (self.state_dim, self.action_dim, self.hidden, self.embedding);
        let t = &mut *tape;
        t.zeros.clear();
        t.zeros.resize(n * h, 0.0);
        t.e_s.resize(n * e, 0.0);
        t.gi_s.resize(n * 3 * h, 0.0);
        t.e_a.resize(l * n * e, 0.0);
        t.gi_a.resize(l * n * 3 * h, 0.0);
        t.enc_h.resize((l + 1) * n * h, 0.0);
        t.enc_gates.resize((l + 1) * n * h);
        t.scratch_gh.resize(n * 3 * h, 0.0);
        t.scratch_gi.resize(n * 3 * h, 0.0);

        // Encoder: h_1 from the state (h_0 = 0, so W_h h_0 + b_h = b_h), then the actions.
        self.affine(Layer::StateEmbedding, &input.states, n, &mut t.e_s, true);
        self.affine(Layer::EncoderInput, &t.e_s, n, &mut t.gi_s, false);
        let b_hh = self.bias(Layer::EncoderHidden);
        for row in t.scratch_gh.chunks_exact_mut(3 * h) {
            row.copy_from_slice(b_hh);
        }
        let first = &mut t.enc_h[..n * h];
        gru_forward(
            &t.gi_s,
            &t.scratch_gh,
            &t.zeros,
            first,
            &mut t.enc_gates,
            0,
            h,
        );
        for i in 1..=l {
            // The rows with a delay of at least i take action i; the others keep h.
            let m = input.active[i];
            let actions = &input.actions[(i - 1) * n * a..((i - 1) * n + m) * a];
            let e_a = &mut t.e_a[(i - 1) * n * e..((i - 1) * n + m) * e];
            self.affine(Layer::ActionEmbedding, actions, m, e_a, true);
            let gi = &mut t.gi_a[(i - 1) * n * 3 * h..((i - 1) * n + m) * 3 * h];
            self.affine(Layer::EncoderInput, e_a, m, gi, false);
            let (done, rest) = t.enc_h.split_at_mut(i * n * h);
            let prev = &done[(i - 1) * n * h..];
            let out = &mut rest[..n * h];
            self.affine(
                Layer::EncoderHidden,
                &prev[..m * h],
                m,
                &mut t.scratch_gh,
                false,
            );
            let gates_at = i * n * h;
            gru_forward(
                gi,
                &t.scratch_gh,
                &prev[..m * h],
                &mut out[..m * h],
                &mut t.enc_gates,
                gates_at,
                h,
            );
            out[m * h..].copy_from_slice(&prev[m * h..]);
        }

        // Decoder: step i runs the rows with a delay above i.
        t.dec_h.resize((l + 1) * n * h, 0.0);
        t.dec_gates.resize(l * n * h);
        t.weights.resize(l * n * (l + 1), 0.0);
        t.context.resize(l * n * h, 0.0);
        t.prev.resize(l * n * s, 0.0);
        t.e_d.resize(l * n * e, 0.0);
        t.x_d.resize(l * n * (e + h), 0.0);
        t.out_in.resize(l * n * 2 * h, 0.0);
        t.predictions.resize(l * n * s, 0.0);
        t.dec_h[..n * h].copy_from_slice(&t.enc_h[l * n * h..(l + 1) * n * h]);
        let scale = self.score_scale();
        let mut sum = 0.0f64;
        for i in 0..l {
            let m = input.active[i + 1];
            let q = &t.dec_h[i * n * h..(i * n + m) * h];
            // Attention over h_1 .. h_{d+1} of each row.
            for (b, qb) in q.chunks_exact(h).enumerate() {
                let d = input.sorted_delays[b];
                let w = &mut t.weights[(i * n + b) * (l + 1)..(i * n + b) * (l + 1) + d + 1];
                let mut max = f32::NEG_INFINITY;
                for (j, wj) in w.iter_mut().enumerate() {
                    let hj = &t.enc_h[(j * n + b) * h..(j * n + b + 1) * h];
                    *wj = hj.iter().zip(qb).map(|(x, y)| x * y).sum::<f32>() * scale;
                    max = max.max(*wj);
                }
                let mut total = 0.0;
                for wj in w.iter_mut() {
                    *wj = exp(*wj - max);
                    total += *wj;
                }
                let c = &mut t.context[(i * n + b) * h..(i * n + b + 1) * h];
                c.fill(0.0);
                for (j, wj) in w.iter_mut().enumerate() {
                    *wj /= total;
                    let hj = &t.enc_h[(j * n + b) * h..(j * n + b + 1) * h];
                    for (ck, hk) in c.iter_mut().zip(hj) {
                        *ck += *wj * hk;
                    }
                }
            }
            // The previous state fed: none at step 1, then the truth or the prediction.
            let prev = &mut t.prev[i * n * s..(i * n + m) * s];
            if i > 0 {
                let pred = &t.predictions[(i - 1) * n * s..((i - 1) * n + m) * s];
                let truth = &input.targets[(i - 1) * n * s..((i - 1) * n + m) * s];
                for (b, ((p, y), x)) in pred
                    .chunks_exact(s)
                    .zip(truth.chunks_exact(s))
                    .zip(prev.chunks_exact_mut(s))
                    .enumerate()
                {
                    let f = input.feed[i * n + b];
                    for k in 0..s {
                        x[k] = p[k] + f * (y[k] - p[k]);
                    }
                }
            } else {
                prev.fill(0.0);
            }
            let e_d = &mut t.e_d[i * n * e..(i * n + m) * e];
            self.affine(Layer::DecoderStateEmbedding, prev, m, e_d, true);
            let context = &t.context[i * n * h..(i * n + m) * h];
            let x_d = &mut t.x_d[i * n * (e + h)..(i * n + m) * (e + h)];
            concat_rows(x_d, e_d, e, context, h);
            self.affine(Layer::DecoderInput, x_d, m, &mut t.scratch_gi, false);
            let (done, rest) = t.dec_h.split_at_mut((i + 1) * n * h);
            let hbar = &done[i * n * h..(i * n + m) * h];
            self.affine(Layer::DecoderHidden, hbar, m, &mut t.scratch_gh, false);
            let next = &mut rest[..m * h];
            gru_forward(
                &t.scratch_gi,
                &t.scratch_gh,
                hbar,
                next,
                &mut t.dec_gates,
                i * n * h,
                h,
            );
            let out_in = &mut t.out_in[i * n * 2 * h..(i * n + m) * 2 * h];
            concat_rows(out_in, next, h, context, h);
            let pred = &mut t.predictions[i * n * s..(i * n + m) * s];
            self.affine(Layer::Output, out_in, m, pred, false);
            let truth = &input.targets[i * n * s..(i * n + m) * s];
            for (p, y) in pred.iter().zip(truth) {
                let d = p - y;
                sum += f64::from(d * d);
            }
        }
        sum
    }

    /// The predictions of the last [`DenseSeq2Seq::forward`] on `input` in the batch's row
    /// order (`[B, L, S]`, as [`Seq2Seq::decode`] gives them), zeros past each row's delay.
    pub fn predictions_by_row(&self, input: &DenseInput, tape: &Seq2SeqTape) -> Vec<f32> {
        let (n, l, s) = (input.rows, input.steps, self.state_dim);
        let mut out = vec![0.0; n * l * s];
        for (p, &b) in input.order.iter().enumerate() {
            for i in 0..input.sorted_delays[p] {
                out[(b * l + i) * s..(b * l + i + 1) * s]
                    .copy_from_slice(&tape.predictions[(i * n + p) * s..(i * n + p + 1) * s]);
            }
        }
        out
    }

    /// Each row's representation `h_{d+1}` after the last [`DenseSeq2Seq::forward`] on
    /// `input`, in the batch's row order (`[B, K1]`).
    pub fn representation(&self, input: &DenseInput, tape: &Seq2SeqTape) -> Vec<f32> {
        let (n, l, h) = (input.rows, input.steps, self.hidden);
        let last = &tape.enc_h[l * n * h..(l + 1) * n * h];
        let mut out = vec![0.0; n * h];
        for (p, &b) in input.order.iter().enumerate() {
            out[b * h..(b + 1) * h].copy_from_slice(&last[p * h..(p + 1) * h]);
        }
        out
    }

    /// Each row's mean squared error over its own real steps after the last
    /// [`DenseSeq2Seq::forward`] on `input`, in the batch's row order (`0` for a row of
    /// delay 0).
    pub fn row_errors(&self, input: &DenseInput, tape: &Seq2SeqTape) -> Vec<f32> {
        let (n, s) = (input.rows, self.state_dim);
        let mut errors = vec![0.0f32; n];
        for (p, &b) in input.order.iter().enumerate() {
            let d = input.sorted_delays[p];
            let mut sum = 0.0;
            for i in 0..d {
                let at = (i * n + p) * s;
                for k in at..at + s {
                    let diff = tape.predictions[k] - input.targets[k];
                    sum += diff * diff;
                }
            }
            errors[b] = if d == 0 { 0.0 } else { sum / (d * s) as f32 };
        }
        errors
    }

    /// `grads[layer] (+)= xᵀ d` and the bias gradient `+= Σ_rows d`, for `rows` rows.
    fn weight_grad(&self, grads: &mut [f32], layer: Layer, x: &[f32], d: &[f32], rows: usize) {
        let span = self.span(layer);
        matmul(
            &mut grads[span.weight..span.bias],
            MatRef::new(x, rows, span.fan_in).t(),
            MatRef::new(d, rows, span.fan_out),
            true,
        );
        add_column_sums(&mut grads[span.bias..span.end], &d[..rows * span.fan_out]);
    }

    /// The backward pass of the last [`DenseSeq2Seq::forward`] on `input`, for the loss
    /// `squared error · loss_scale`; writes every parameter's gradient into `grads` (the
    /// layout of [`DenseSeq2Seq::params`]).
    pub fn backward(
        &self,
        input: &DenseInput,
        tape: &mut Seq2SeqTape,
        loss_scale: f32,
        grads: &mut [f32],
    ) {
        let (n, l) = (input.rows, input.steps);
        let (s, a, h, e) = (self.state_dim, self.action_dim, self.hidden, self.embedding);
        assert_eq!(
            grads.len(),
            self.params.len(),
            "DenseSeq2Seq: gradient buffer size"
        );
        grads.fill(0.0);
        let t = &mut *tape;
        let relu = self.activation == EmbeddingActivation::Relu;
        let scale = self.score_scale();
        let relu_mask = |d: &mut [f32], y: &[f32]| {
            if relu {
                for (d, y) in d.iter_mut().zip(y) {
                    *d = if *y > 0.0 { *d } else { 0.0 };
                }
            }
        };

        t.d_out.resize(n * s, 0.0);
        t.d_gi_d.resize(n * 3 * h, 0.0);
        t.d_gh_d.resize(n * 3 * h, 0.0);
        t.d_e_d.resize(n * e, 0.0);
        t.d_enc_h.clear();
        t.d_enc_h.resize((l + 1) * n * h, 0.0);
        t.d_wide.resize(n * (e + h).max(2 * h), 0.0);
        t.d_h.clear();
        t.d_h.resize(n * h, 0.0);
        t.d_h_next.resize(n * h, 0.0);
        t.d_ctx.resize(n * h, 0.0);
        t.d_prev_carry.clear();
        t.d_prev_carry.resize(n * s, 0.0);
        t.d_emb.resize(n * s, 0.0);
        t.d_weights.resize(l + 1, 0.0);

        // Decoder, last step first. `d_h` carries the gradient in h̄_{i+1} down, and
        // `d_prev_carry` the gradient in the prediction fed to step i + 1 (zero past the
        // rows running there).
        for i in (0..l).rev() {
            let m = input.active[i + 1];
            // The loss's gradient in the predictions, and the fed predictions'.
            let d_pred = &mut t.d_out[..m * s];
            let pred = &t.predictions[i * n * s..(i * n + m) * s];
            let truth = &input.targets[i * n * s..(i * n + m) * s];
            for (((d, p), y), c) in d_pred.iter_mut().zip(pred).zip(truth).zip(&t.d_prev_carry) {
                *d = 2.0 * (p - y) * loss_scale + c;
            }
            // Through MLP_S3: into h̄_{i+1} and c_i.
            let d_out_in = &mut t.d_wide[..m * 2 * h];
            matmul(
                d_out_in,
                MatRef::new(d_pred, m, s),
                self.weight(Layer::Output).t(),
                false,
            );
            self.weight_grad(grads, Layer::Output, &t.out_in[i * n * 2 * h..], d_pred, m);
            let d_ctx = &mut t.d_ctx[..m * h];
            d_ctx.fill(0.0);
            let d_h_next = &mut t.d_h_next[..m * h];
            split_rows(d_out_in, d_h_next, h, d_ctx, h);
            for (x, y) in d_h_next.iter_mut().zip(&t.d_h) {
                *x += y;
            }
            // Through GRU_de.
            let hbar = &t.dec_h[i * n * h..(i * n + m) * h];
            let d_gi = &mut t.d_gi_d[..m * 3 * h];
            let d_gh = &mut t.d_gh_d[..m * 3 * h];
            let d_h = &mut t.d_h[..m * h];
            gru_backward(d_h_next, hbar, &t.dec_gates, i * n * h, h, d_gi, d_gh, d_h);
            let decoder_hidden = self.weight(Layer::DecoderHidden).t();
            matmul(d_h, MatRef::new(d_gh, m, 3 * h), decoder_hidden, true);
            self.weight_grad(grads, Layer::DecoderHidden, hbar, d_gh, m);
            let d_x = &mut t.d_wide[..m * (e + h)];
            matmul(
                d_x,
                MatRef::new(d_gi, m, 3 * h),
                self.weight(Layer::DecoderInput).t(),
                false,
            );
            self.weight_grad(
                grads,
                Layer::DecoderInput,
                &t.x_d[i * n * (e + h)..],
                d_gi,
                m,
            );
            let d_e = &mut t.d_e_d[..m * e];
            split_rows(d_x, d_e, e, d_ctx, h);
            // Through MLP_S2 into the fed prediction (the truth takes no gradient).
            relu_mask(d_e, &t.e_d[i * n * e..(i * n + m) * e]);
            self.weight_grad(
                grads,
                Layer::DecoderStateEmbedding,
                &t.prev[i * n * s..],
                d_e,
                m,
            );
            t.d_prev_carry.fill(0.0);
            if i > 0 {
                let d_emb = &mut t.d_emb[..m * s];
                let embedding = self.weight(Layer::DecoderStateEmbedding).t();
                matmul(d_emb, MatRef::new(d_e, m, e), embedding, false);
                for (b, (c, g)) in t
                    .d_prev_carry
                    .chunks_exact_mut(s)
                    .zip(d_emb.chunks_exact(s))
                    .enumerate()
                {
                    let keep = 1.0 - input.feed[i * n + b];
                    for (c, g) in c.iter_mut().zip(g) {
                        *c = keep * g;
                    }
                }
            }
            // Through the attention: into the query h̄_i and the encoder states.
            let q = &t.dec_h[i * n * h..(i * n + m) * h];
            for (b, qb) in q.chunks_exact(h).enumerate() {
                let d = input.sorted_delays[b];
                let w = &t.weights[(i * n + b) * (l + 1)..(i * n + b) * (l + 1) + d + 1];
                let dc = &d_ctx[b * h..(b + 1) * h];
                let dw = &mut t.d_weights[..=d];
                let mut weighted = 0.0;
                for j in 0..=d {
                    let hj = &t.enc_h[(j * n + b) * h..(j * n + b + 1) * h];
                    dw[j] = dc.iter().zip(hj).map(|(x, y)| x * y).sum();
                    weighted += w[j] * dw[j];
                }
                let dq = &mut d_h[b * h..(b + 1) * h];
                for j in 0..=d {
                    let ds = w[j] * (dw[j] - weighted) * scale;
                    let at = (j * n + b) * h;
                    let hj = &t.enc_h[at..at + h];
                    for (x, y) in dq.iter_mut().zip(hj) {
                        *x += ds * y;
                    }
                    let dh = &mut t.d_enc_h[at..at + h];
                    for ((x, c), y) in dh.iter_mut().zip(dc).zip(qb) {
                        *x += w[j] * c + ds * y;
                    }
                }
            }
            // h̄_i of the rows that stop at step i took no part in step i.
            t.d_h[m * h..].fill(0.0);
        }
        // h̄_0 = h_{L+1}.
        for (x, y) in t.d_enc_h[l * n * h..].iter_mut().zip(&t.d_h) {
            *x += y;
        }

        // Encoder, last step first; `d_h` carries the gradient in h_i down. A row whose
        // delay is below i kept its state at step i: its gradient passes straight through.
        t.d_gi_a.resize(n * 3 * h, 0.0);
        t.d_gh_e.resize(n * 3 * h, 0.0);
        t.d_e_a.resize(n * e, 0.0);
        t.d_h
            .copy_from_slice(&t.d_enc_h[l * n * h..(l + 1) * n * h]);
        for i in (1..=l).rev() {
            let m = input.active[i];
            let d_h_out = &mut t.d_h_next[..m * h];
            d_h_out.copy_from_slice(&t.d_h[..m * h]);
            let prev = &t.enc_h[(i - 1) * n * h..((i - 1) * n + m) * h];
            let d_gi = &mut t.d_gi_a[..m * 3 * h];
            let d_gh = &mut t.d_gh_e[..m * 3 * h];
            let d_h = &mut t.d_h[..m * h];
            gru_backward(d_h_out, prev, &t.enc_gates, i * n * h, h, d_gi, d_gh, d_h);
            matmul(
                d_h,
                MatRef::new(d_gh, m, 3 * h),
                self.weight(Layer::EncoderHidden).t(),
                true,
            );
            self.weight_grad(grads, Layer::EncoderHidden, prev, d_gh, m);
            let e_a = &t.e_a[(i - 1) * n * e..((i - 1) * n + m) * e];
            self.weight_grad(grads, Layer::EncoderInput, e_a, d_gi, m);
            let d_e_a = &mut t.d_e_a[..m * e];
            matmul(
                d_e_a,
                MatRef::new(d_gi, m, 3 * h),
                self.weight(Layer::EncoderInput).t(),
                false,
            );
            relu_mask(d_e_a, e_a);
            let actions = &input.actions[(i - 1) * n * a..];
            self.weight_grad(grads, Layer::ActionEmbedding, actions, d_e_a, m);
            let attention = &t.d_enc_h[(i - 1) * n * h..i * n * h];
            for (x, y) in t.d_h.iter_mut().zip(attention) {
                *x += y;
            }
        }
        // h_1 = GRU(gi_s, 0): W_h h_0 = 0, so only b_h takes the hidden projection's gradient.
        t.d_gi_s.resize(n * 3 * h, 0.0);
        let (d_gi, d_gh) = (&mut t.d_gi_s, &mut t.d_gh_e[..n * 3 * h]);
        gru_backward(
            &t.d_h,
            &t.zeros,
            &t.enc_gates,
            0,
            h,
            d_gi,
            d_gh,
            &mut t.d_h_next,
        );
        let span = self.span(Layer::EncoderHidden);
        add_column_sums(&mut grads[span.bias..span.end], d_gh);
        self.weight_grad(grads, Layer::EncoderInput, &t.e_s, d_gi, n);
        t.d_e_s.resize(n * e, 0.0);
        let d_e_s = &mut t.d_e_s;
        matmul(
            d_e_s,
            MatRef::new(d_gi, n, 3 * h),
            self.weight(Layer::EncoderInput).t(),
            false,
        );
        relu_mask(d_e_s, &t.e_s);
        self.weight_grad(grads, Layer::StateEmbedding, &input.states, d_e_s, n);
    }
}
