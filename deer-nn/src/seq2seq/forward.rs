//! The flat seq2seq's forward pass over a [`StepMajorBatch`], recorded in a
//! [`Seq2SeqTape`], and what a pass yields: predictions, representations, row errors.
//!
//! Every step works on the rows still running there (a prefix, the rows being sorted by
//! delay), so padded steps cost nothing; the weight products of a step cover all its rows
//! at once.

use super::gru::{Gates, gru_forward};
use super::network::Layer;
use super::rows::concat_rows;
use super::{Seq2Seq, StepMajorBatch};
use crate::activation::exp;

/// The intermediates of one forward pass and the backward pass's buffers, kept between
/// steps (everything `[step, row, …]`).
#[derive(Clone, Debug, Default)]
pub struct Seq2SeqTape {
    pub(super) e_s: Vec<f32>,
    pub(super) e_a: Vec<f32>,
    pub(super) gi_s: Vec<f32>,
    pub(super) gi_a: Vec<f32>,
    /// `h_1 .. h_{L+1}`, `[L + 1, B, H]`.
    pub(super) enc_h: Vec<f32>,
    /// The encoder's gates per step, `[L + 1, B, H]` each.
    pub(super) enc_gates: Gates,
    /// `h̄_0 .. h̄_L`, `[L + 1, B, H]`.
    pub(super) dec_h: Vec<f32>,
    pub(super) dec_gates: Gates,
    /// Attention weights, `[L, B, L + 1]`.
    pub(super) weights: Vec<f32>,
    /// `c_0 .. c_{L-1}`, `[L, B, H]`.
    pub(super) context: Vec<f32>,
    /// The decoder's previous states fed, `[L, B, S]`.
    pub(super) prev: Vec<f32>,
    /// `MLP_S2` of them, `[L, B, E]`.
    pub(super) e_d: Vec<f32>,
    /// `MLP_S2(prev) ⊕ c`, `[L, B, E + H]`.
    pub(super) x_d: Vec<f32>,
    /// `h̄ ⊕ c`, `[L, B, 2H]`.
    pub(super) out_in: Vec<f32>,
    /// The predictions, `[L, B, S]`.
    pub predictions: Vec<f32>,
    pub(super) scratch_gi: Vec<f32>,
    pub(super) scratch_gh: Vec<f32>,
    // Backward buffers.
    pub(super) d_out: Vec<f32>,
    pub(super) d_gi_d: Vec<f32>,
    pub(super) d_gh_d: Vec<f32>,
    pub(super) d_e_d: Vec<f32>,
    pub(super) d_enc_h: Vec<f32>,
    pub(super) d_gi_s: Vec<f32>,
    pub(super) d_gi_a: Vec<f32>,
    pub(super) d_gh_e: Vec<f32>,
    pub(super) d_wide: Vec<f32>,
    pub(super) d_h: Vec<f32>,
    pub(super) d_h_next: Vec<f32>,
    pub(super) d_ctx: Vec<f32>,
    pub(super) d_prev_carry: Vec<f32>,
    pub(super) d_emb: Vec<f32>,
    pub(super) d_weights: Vec<f32>,
    pub(super) d_e_s: Vec<f32>,
    pub(super) d_e_a: Vec<f32>,
    /// `[B, H]` zeros: `h_0`.
    pub(super) zeros: Vec<f32>,
}

/// The buffers one encoder step writes: the embeddings `e`, the input projections `gi`,
/// the hidden projections `gh` (scratch), and the gates (at offset `at` of `gates`); and
/// `zeros` (at least the rows' `h_0`).
pub(super) struct EncoderScratch<'a> {
    pub(super) e: &'a mut [f32],
    pub(super) gi: &'a mut [f32],
    pub(super) gh: &'a mut [f32],
    pub(super) zeros: &'a [f32],
    pub(super) gates: &'a mut Gates,
    pub(super) at: usize,
}

impl Seq2Seq {
    /// The forward pass over `input`, recorded in `tape`; returns the sum of squared
    /// errors over the real steps (the loss before its division).
    pub fn forward(&self, input: &StepMajorBatch, tape: &mut Seq2SeqTape) -> f64 {
        let (n, l) = (input.rows, input.steps);
        let (a, h, e) = (self.action_dim, self.hidden, self.embedding);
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

        // Encoder: h_1 from the state, then the actions.
        self.encoder_first(
            &input.states,
            n,
            &mut t.enc_h[..n * h],
            EncoderScratch {
                e: &mut t.e_s,
                gi: &mut t.gi_s,
                gh: &mut t.scratch_gh,
                zeros: &t.zeros,
                gates: &mut t.enc_gates,
                at: 0,
            },
        );
        for i in 1..=l {
            // The rows with a delay of at least i take action i; the others keep h.
            let m = input.active[i];
            let actions = &input.actions[(i - 1) * n * a..((i - 1) * n + m) * a];
            let (done, rest) = t.enc_h.split_at_mut(i * n * h);
            let prev = &done[(i - 1) * n * h..];
            let out = &mut rest[..n * h];
            self.encoder_step(
                actions,
                &prev[..m * h],
                m,
                &mut out[..m * h],
                EncoderScratch {
                    e: &mut t.e_a[(i - 1) * n * e..((i - 1) * n + m) * e],
                    gi: &mut t.gi_a[(i - 1) * n * 3 * h..((i - 1) * n + m) * 3 * h],
                    gh: &mut t.scratch_gh,
                    zeros: &t.zeros,
                    gates: &mut t.enc_gates,
                    at: i * n * h,
                },
            );
            out[m * h..].copy_from_slice(&prev[m * h..]);
        }
        self.decode(input, t)
    }

    /// `h_1 = GRU_en(MLP_S1(s), 0)` of the `rows` rows of `states` into `out`. With
    /// `h_0 = 0`, `W_h h_0 + b_h = b_h`: no hidden product.
    pub(super) fn encoder_first(
        &self,
        states: &[f32],
        rows: usize,
        out: &mut [f32],
        scratch: EncoderScratch<'_>,
    ) {
        let h = self.hidden;
        let EncoderScratch {
            e,
            gi,
            gh,
            zeros,
            gates,
            at,
        } = scratch;
        self.affine(Layer::StateEmbedding, states, rows, e, true);
        self.affine(Layer::EncoderInput, e, rows, gi, false);
        let b_hh = self.bias(Layer::EncoderHidden);
        for row in gh[..rows * 3 * h].chunks_exact_mut(3 * h) {
            row.copy_from_slice(b_hh);
        }
        gru_forward(gi, gh, &zeros[..rows * h], out, gates, at, h);
    }

    /// `h_{i+1} = GRU_en(MLP_A(a), h_i)` of `rows` rows: `actions` (`[rows, A]`) from
    /// `prev` (`[rows, K1]`) into `out`.
    pub(super) fn encoder_step(
        &self,
        actions: &[f32],
        prev: &[f32],
        rows: usize,
        out: &mut [f32],
        scratch: EncoderScratch<'_>,
    ) {
        let EncoderScratch {
            e,
            gi,
            gh,
            gates,
            at,
            ..
        } = scratch;
        self.project_actions(actions, rows, e, gi);
        self.encoder_step_projected(gi, prev, rows, out, gh, gates, at);
    }

    /// The input projections `gi = W_i MLP_A(a) + b_i` of `rows` actions (`[rows, 3H]`),
    /// their embeddings written to `e`.
    pub(super) fn project_actions(
        &self,
        actions: &[f32],
        rows: usize,
        e: &mut [f32],
        gi: &mut [f32],
    ) {
        self.affine(Layer::ActionEmbedding, actions, rows, e, true);
        self.affine(Layer::EncoderInput, e, rows, gi, false);
    }

    /// The GRU step of [`Seq2Seq::encoder_step`] from input projections already made:
    /// `out = GRU_en(gi, prev)`, the hidden projections in `gh`, the gates at `at`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn encoder_step_projected(
        &self,
        gi: &[f32],
        prev: &[f32],
        rows: usize,
        out: &mut [f32],
        gh: &mut [f32],
        gates: &mut Gates,
        at: usize,
    ) {
        self.affine(Layer::EncoderHidden, prev, rows, gh, false);
        gru_forward(gi, gh, prev, out, gates, at, self.hidden);
    }

    /// The decoder's part of [`Seq2Seq::forward`], over the encoder states in `tape`.
    pub(super) fn decode(&self, input: &StepMajorBatch, tape: &mut Seq2SeqTape) -> f64 {
        let (n, l) = (input.rows, input.steps);
        let (s, h, e) = (self.state_dim, self.hidden, self.embedding);
        let t = &mut *tape;
        // Decoder: step i runs the rows with a delay above i.
        t.scratch_gh.resize(n * 3 * h, 0.0);
        t.scratch_gi.resize(n * 3 * h, 0.0);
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

    /// The predictions of the last [`Seq2Seq::forward`] on `input` in the batch's row
    /// order (`[B, L, S]`, as PyTorch's reference gives them), zeros past each row's delay.
    pub fn predictions_by_row(&self, input: &StepMajorBatch, tape: &Seq2SeqTape) -> Vec<f32> {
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

    /// Each row's representation `h_{d+1}` after the last [`Seq2Seq::forward`] on
    /// `input`, in the batch's row order (`[B, K1]`).
    pub fn representation(&self, input: &StepMajorBatch, tape: &Seq2SeqTape) -> Vec<f32> {
        let (n, l, h) = (input.rows, input.steps, self.hidden);
        let last = &tape.enc_h[l * n * h..(l + 1) * n * h];
        let mut out = vec![0.0; n * h];
        for (p, &b) in input.order.iter().enumerate() {
            out[b * h..(b + 1) * h].copy_from_slice(&last[p * h..(p + 1) * h]);
        }
        out
    }

    /// Each row's mean squared error over its own real steps after the last
    /// [`Seq2Seq::forward`] on `input`, in the batch's row order (`0` for a row of
    /// delay 0).
    pub fn row_errors(&self, input: &StepMajorBatch, tape: &Seq2SeqTape) -> Vec<f32> {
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
}
