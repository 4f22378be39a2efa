//! The flat seq2seq's backward pass through time, by hand: the gradient of the last
//! [`Seq2Seq::forward`]'s squared error in every parameter.
//!
//! The decoder runs last step first (through the output layer, the decoder GRU, its
//! input embedding, the fed predictions and the attention), then the encoder, last
//! action first. A row stops taking gradient past its own delay.

use super::gru::gru_backward;
use super::network::Layer;
use super::rows::{add_column_sums, split_rows};
use super::{EmbeddingActivation, Seq2Seq, Seq2SeqTape, StepMajorBatch};
use crate::matmul::{MatRef, matmul};

impl Seq2Seq {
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

    /// The backward pass of the last [`Seq2Seq::forward`] on `input`, for the loss
    /// `squared error · loss_scale`; writes every parameter's gradient into `grads` (the
    /// layout of [`Seq2Seq::params`]).
    pub fn backward(
        &self,
        input: &StepMajorBatch,
        tape: &mut Seq2SeqTape,
        loss_scale: f32,
        grads: &mut [f32],
    ) {
        assert_eq!(
            grads.len(),
            self.params().len(),
            "Seq2Seq: gradient buffer size"
        );
        grads.fill(0.0);
        self.backward_decoder(input, tape, loss_scale, grads);
        self.backward_encoder(input, tape, grads);
    }

    /// Zeroes `d` where the embedding `y` it flows back through was cut by the ReLU (a
    /// no-op without the ReLU).
    fn relu_mask(&self, d: &mut [f32], y: &[f32]) {
        if self.activation == EmbeddingActivation::Relu {
            for (d, y) in d.iter_mut().zip(y) {
                *d = if *y > 0.0 { *d } else { 0.0 };
            }
        }
    }

    /// The decoder's part of [`Seq2Seq::backward`]: every decoder layer's gradient, and
    /// the gradient in the encoder states (`tape.d_enc_h`, through the attention and
    /// `h̄_0 = h_{L+1}`).
    fn backward_decoder(
        &self,
        input: &StepMajorBatch,
        t: &mut Seq2SeqTape,
        loss_scale: f32,
        grads: &mut [f32],
    ) {
        let (n, l) = (input.rows, input.steps);
        let (s, h, e) = (self.state_dim, self.hidden, self.embedding);
        let scale = self.score_scale();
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
            self.relu_mask(d_e, &t.e_d[i * n * e..(i * n + m) * e]);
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
    }

    /// The encoder's part of [`Seq2Seq::backward`], from the gradient in its states that
    /// [`Seq2Seq::backward_decoder`] left.
    fn backward_encoder(&self, input: &StepMajorBatch, t: &mut Seq2SeqTape, grads: &mut [f32]) {
        let (n, l) = (input.rows, input.steps);
        let (a, h, e) = (self.action_dim, self.hidden, self.embedding);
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
            self.relu_mask(d_e_a, e_a);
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
        self.relu_mask(d_e_s, &t.e_s);
        self.weight_grad(grads, Layer::StateEmbedding, &input.states, d_e_s, n);
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::seq2seq::input::tests::mixed_batch;
    use crate::seq2seq::{Attention, Seq2SeqConfig};

    /// Every parameter's gradient against central differences of the loss, for both
    /// attention scores (no ReLU, whose kinks central differences straddle).
    #[test]
    fn gradients_match_central_differences() {
        for attention in [Attention::Dot, Attention::ScaledDot] {
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let config = Seq2SeqConfig {
                hidden: 3,
                embedding: 2,
                attention,
                embedding_activation: EmbeddingActivation::None,
            };
            let mut net = config.init(2, 1, &mut rng);
            let (batch, feed) = mixed_batch(&mut rng);
            let input = StepMajorBatch::new(&batch, &feed);
            let mut tape = Seq2SeqTape::default();
            net.forward(&input, &mut tape);
            let mut grads = vec![0.0; net.params().len()];
            net.backward(&input, &mut tape, 1.0, &mut grads);
            let eps = 1e-2f32;
            for (k, &analytic) in grads.iter().enumerate() {
                let theta = net.params()[k];
                net.params_mut()[k] = theta + eps;
                let up = net.forward(&input, &mut tape);
                net.params_mut()[k] = theta - eps;
                let down = net.forward(&input, &mut tape);
                net.params_mut()[k] = theta;
                let numeric = ((up - down) / (2.0 * f64::from(eps))) as f32;
                assert!(
                    (numeric - analytic).abs() <= 2e-3 + 2e-2 * analytic.abs(),
                    "{attention:?}, parameter {k}: numeric {numeric} vs analytic {analytic}"
                );
            }
            assert!(grads.iter().filter(|g| g.abs() > 1e-6).count() > grads.len() / 2);
        }
    }
}
