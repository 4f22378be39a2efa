//! The online encoder's arithmetic: one information state at a time, incrementally. The
//! caller keeps the encoder states `h_1, h_2, …` of the last information state, so one
//! more action costs one GRU step ([`Seq2Seq::push_actions`]). Each step is the training
//! pass's own ([`Seq2Seq::forward`]'s encoder steps, for one row), and the prediction is
//! its decoder.
//!
//! Opt-in, [`OnlineScratch::use_half_precision`] runs the encoder's hidden product, the
//! step's one read of a matrix beyond L1, on a half-precision copy ([`HalfMatrix`]).

use deer_core::Result;

use super::StepMajorBatch;
use super::forward::EncoderScratch;
use super::gru::{Gates, gru_forward};
use super::network::Layer;
use super::{Seq2Seq, Seq2SeqBatch, Seq2SeqTape};
use crate::HalfMatrix;

/// The buffers of the online steps, reused from one information state to the next.
#[derive(Clone, Debug, Default)]
pub struct OnlineScratch {
    e: Vec<f32>,
    gi: Vec<f32>,
    gh: Vec<f32>,
    zeros: Vec<f32>,
    gates: Gates,
    tape: Seq2SeqTape,
    /// The encoder's `W_h` in half precision, when the online steps use it.
    hidden_f16: Option<HalfMatrix>,
}

impl OnlineScratch {
    /// From now on, [`Seq2Seq::push_actions`] computes `W_h h` with a half-precision copy
    /// of `net`'s encoder `W_h`, made now (call again after the weights change): faster
    /// where [`HalfMatrix::has_fast_kernel`], each hidden product off by at most
    /// [`HalfMatrix`]'s bound (about 2⁻¹² of `Σ|h_k w_kj|`).
    ///
    /// # Errors
    /// If a weight is beyond half precision's range.
    pub fn use_half_precision(&mut self, net: &Seq2Seq) -> Result<()> {
        let span = net.span(Layer::EncoderHidden);
        self.hidden_f16 = Some(HalfMatrix::new(
            "encoder_gru.hidden weight",
            &net.params()[span.weight..span.bias],
            span.fan_in,
            span.fan_out,
        )?);
        Ok(())
    }

    /// Back to the network's own `f32` weights.
    pub fn use_full_precision(&mut self) {
        self.hidden_f16 = None;
    }

    /// Whether the online steps use a half-precision copy.
    pub fn is_half_precision(&self) -> bool {
        self.hidden_f16.is_some()
    }

    fn fit(&mut self, net: &Seq2Seq) {
        let (h, e) = (net.hidden, net.embedding);
        self.e.resize(e, 0.0);
        self.gi.resize(3 * h, 0.0);
        self.gh.resize(3 * h, 0.0);
        self.zeros.clear();
        self.zeros.resize(h, 0.0);
        self.gates.resize(h);
    }

    fn encoder(&mut self) -> EncoderScratch<'_> {
        EncoderScratch {
            e: &mut self.e,
            gi: &mut self.gi,
            gh: &mut self.gh,
            zeros: &self.zeros,
            gates: &mut self.gates,
            at: 0,
        }
    }
}

impl Seq2Seq {
    /// Starts the encoder states over from a received state: `states = [h_1]`,
    /// `h_1 = GRU_en(MLP_S1(s), 0)`.
    ///
    /// # Panics
    /// If `state` does not hold [`Seq2Seq::state_dim`] values.
    pub fn start(&self, state: &[f32], states: &mut Vec<f32>, scratch: &mut OnlineScratch) {
        assert_eq!(state.len(), self.state_dim, "Seq2Seq::start: state size");
        scratch.fit(self);
        states.clear();
        states.resize(self.hidden, 0.0);
        self.encoder_first(state, 1, states, scratch.encoder());
    }

    /// Appends `h_{i+1} = GRU_en(MLP_A(a_i), h_i)` to `states` (`h_1 .. h_i`, `[i, K1]`)
    /// for each action of `actions` (`[count, A]`), their input projections made in one
    /// product.
    ///
    /// # Panics
    /// If `states` holds no state or `actions` is not a whole number of
    /// [`Seq2Seq::action_dim`]-value actions.
    pub fn push_actions(
        &self,
        actions: &[f32],
        states: &mut Vec<f32>,
        scratch: &mut OnlineScratch,
    ) {
        let (h, e, a) = (self.hidden, self.embedding, self.action_dim);
        let n = states.len();
        assert!(n >= h, "Seq2Seq::push_actions before start");
        assert!(
            a > 0 && actions.len().is_multiple_of(a),
            "Seq2Seq::push_actions: {} values are not whole {a}-value actions",
            actions.len()
        );
        let count = actions.len() / a;
        scratch.fit(self);
        scratch.e.resize(count * e, 0.0);
        scratch.gi.resize(count * 3 * h, 0.0);
        self.project_actions(actions, count, &mut scratch.e, &mut scratch.gi);
        states.resize(n + count * h, 0.0);
        let b_hh = self.bias(Layer::EncoderHidden);
        for i in 0..count {
            let (done, rest) = states.split_at_mut(n + i * h);
            let (gi, prev) = (
                &scratch.gi[i * 3 * h..(i + 1) * 3 * h],
                &done[n + i * h - h..],
            );
            match &scratch.hidden_f16 {
                Some(w_hh) => {
                    w_hh.row_times(&mut scratch.gh, prev, b_hh);
                    gru_forward(
                        gi,
                        &scratch.gh,
                        prev,
                        &mut rest[..h],
                        &mut scratch.gates,
                        0,
                        h,
                    );
                }
                None => self.encoder_step_projected(
                    gi,
                    prev,
                    1,
                    &mut rest[..h],
                    &mut scratch.gh,
                    &mut scratch.gates,
                    0,
                ),
            }
        }
    }

    /// `ŝ_{t+z}`: the decoder's last prediction from the encoder states `h_1 .. h_{z+1}`
    /// (`[z + 1, K1]`, `z ≥ 1`), fed its own predictions, as nothing true is known online.
    ///
    /// # Panics
    /// If `states` holds fewer than two states.
    pub fn predict_last(&self, states: &[f32], scratch: &mut OnlineScratch) -> Vec<f32> {
        let z = (states.len() / self.hidden.max(1)).saturating_sub(1);
        assert!(z >= 1, "Seq2Seq::predict_last needs at least one action");
        let (s, a) = (self.state_dim, self.action_dim);
        // A one-row batch: fed nothing true, the decoder reads its delay and no target;
        // its encoder states are the ones given.
        let batch = Seq2SeqBatch {
            states: vec![0.0; s],
            actions: vec![0.0; z * a],
            targets: vec![0.0; z * s],
            delays: vec![z],
            max_delay: z,
            state_dim: s,
            action_dim: a,
        };
        let input = StepMajorBatch::new(&batch, &vec![0.0; z]);
        let tape = &mut scratch.tape;
        tape.enc_h.clear();
        tape.enc_h
            .extend_from_slice(&states[..(z + 1) * self.hidden]);
        self.decode(&input, tape);
        tape.predictions[(z - 1) * s..z * s].to_vec()
    }
}
