//! The online encoder's arithmetic: one information state at a time, incrementally. The
//! caller keeps the encoder states `h_1, h_2, …` of the last information state, so one
//! more action costs one GRU step ([`Seq2Seq::push_actions`]). Each step is the training
//! pass's own ([`Seq2Seq::forward`]'s encoder steps, for one row), and the prediction is
//! its decoder.
//!
//! Each action's input projection is kept for the next information states
//! (`projection_memo.rs`): in a delayed env's stream they hold the same actions, one
//! new, so a newly received state costs one projection and its GRU steps. Opt-in,
//! [`OnlineScratch::use_half_precision`] runs the encoder GRU's two products, `W_i x` and
//! `W_h h` (the step's reads of matrices beyond L1), on half-precision copies
//! ([`HalfMatrix`]): half the bytes, so both fit in L2 together.
//!
//! What the scratch keeps is tied to the weights it came from
//! ([`Seq2Seq::weights_version`]): after the weights change, the memo starts empty and
//! half-precision copies of the old weights are not used.

use deer_core::Result;

use super::StepMajorBatch;
use super::forward::EncoderScratch;
use super::gru::{Gates, gru_forward};
use super::network::Layer;
use super::projection_memo::ProjectionMemo;
use super::{Seq2Seq, Seq2SeqBatch, Seq2SeqTape};
use crate::HalfMatrix;

/// Half-precision copies of the encoder GRU's weights, and the version of the weights
/// they were made from.
#[derive(Clone, Debug)]
struct HalfCopies {
    weights_version: u64,
    /// `W_i`, `[K2, 3·K1]`.
    input: HalfMatrix,
    /// `W_h`, `[K1, 3·K1]`.
    hidden: HalfMatrix,
}

impl HalfCopies {
    /// The copies in `copies` when they were made from `net`'s current weights.
    fn of<'a>(copies: &'a Option<HalfCopies>, net: &Seq2Seq) -> Option<&'a HalfCopies> {
        copies
            .as_ref()
            .filter(|c| c.weights_version == net.weights_version())
    }
}

/// The buffers of the online steps, reused from one information state to the next.
#[derive(Clone, Debug, Default)]
pub struct OnlineScratch {
    e: Vec<f32>,
    gi: Vec<f32>,
    gh: Vec<f32>,
    zeros: Vec<f32>,
    gates: Gates,
    tape: Seq2SeqTape,
    /// Half-precision copies, used only while their weights version is the network's.
    half: Option<HalfCopies>,
    projections: ProjectionMemo,
}

impl OnlineScratch {
    /// From now on, [`Seq2Seq::start`] and [`Seq2Seq::push_actions`] compute the encoder
    /// GRU's `W_i x` and `W_h h` with half-precision copies of `net`'s weights, made now
    /// (call again after the weights change; until then the `f32` weights are used):
    /// faster where [`HalfMatrix::has_fast_kernel`], each product off by at most
    /// [`HalfMatrix`]'s bound (about 2⁻¹² of `Σ|x_k w_kj|`).
    ///
    /// # Errors
    /// If a weight is beyond half precision's range.
    pub fn use_half_precision(&mut self, net: &Seq2Seq) -> Result<()> {
        let copy = |layer: Layer, what: &str| {
            let span = net.span(layer);
            HalfMatrix::new(
                what,
                &net.params()[span.weight..span.bias],
                span.fan_in,
                span.fan_out,
            )
        };
        self.half = Some(HalfCopies {
            weights_version: net.weights_version(),
            input: copy(Layer::EncoderInput, "encoder_gru.input weight")?,
            hidden: copy(Layer::EncoderHidden, "encoder_gru.hidden weight")?,
        });
        Ok(())
    }

    /// Back to the network's own `f32` weights.
    pub fn use_full_precision(&mut self) {
        self.half = None;
    }

    /// Whether the online steps on `net` use half-precision copies (made from `net`'s
    /// current weights).
    pub fn is_half_precision(&self, net: &Seq2Seq) -> bool {
        HalfCopies::of(&self.half, net).is_some()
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
        match HalfCopies::of(&scratch.half, self) {
            Some(half) => {
                // encoder_first's arithmetic, with W_i's copy.
                self.affine(Layer::StateEmbedding, state, 1, &mut scratch.e, true);
                let b_ih = self.bias(Layer::EncoderInput);
                half.input.row_times(&mut scratch.gi, &scratch.e, b_ih);
                scratch.gh.copy_from_slice(self.bias(Layer::EncoderHidden));
                let h = self.hidden;
                gru_forward(
                    &scratch.gi,
                    &scratch.gh,
                    &scratch.zeros,
                    states,
                    &mut scratch.gates,
                    0,
                    h,
                );
            }
            None => self.encoder_first(state, 1, states, scratch.encoder()),
        }
    }

    /// Appends `h_{i+1} = GRU_en(MLP_A(a_i), h_i)` to `states` (`h_1 .. h_i`, `[i, K1]`)
    /// for each action of `actions` (`[count, A]`). Each action's input projection is the
    /// one kept when the same action (bit for bit) was pushed recently with the same
    /// weights and precision, else made now, one action at a time: either way the same
    /// values, so an encoding never depends on what was pushed before.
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
        let half = HalfCopies::of(&scratch.half, self);
        scratch
            .projections
            .prepare(self.weights_version(), half.is_some(), a, 3 * h, count);
        states.resize(n + count * h, 0.0);
        let b_hh = self.bias(Layer::EncoderHidden);
        for (i, action) in actions.chunks_exact(a).enumerate() {
            let slot = match scratch.projections.find(action) {
                Some(slot) => slot,
                None => {
                    match half {
                        Some(half) => {
                            let e = &mut scratch.e[..e];
                            self.affine(Layer::ActionEmbedding, action, 1, e, true);
                            let b_ih = self.bias(Layer::EncoderInput);
                            half.input.row_times(&mut scratch.gi, e, b_ih);
                        }
                        None => {
                            self.project_actions(action, 1, &mut scratch.e[..e], &mut scratch.gi);
                        }
                    }
                    scratch.projections.insert(action, &scratch.gi)
                }
            };
            let gi = scratch.projections.row(slot);
            let (done, rest) = states.split_at_mut(n + i * h);
            let prev = &done[n + i * h - h..];
            match half {
                Some(half) => {
                    half.hidden.row_times(&mut scratch.gh, prev, b_hh);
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use rand::SeedableRng;

    use super::*;
    use crate::seq2seq::Seq2SeqConfig;

    fn encode(net: &Seq2Seq, actions: &[f32], scratch: &mut OnlineScratch) -> Vec<f32> {
        let mut states = Vec::new();
        net.start(&[0.5, -1.0, 2.0], &mut states, scratch);
        net.push_actions(actions, &mut states, scratch);
        states
    }

    #[test]
    fn kept_projections_and_copies_follow_the_weights() {
        let config = Seq2SeqConfig {
            hidden: 6,
            embedding: 4,
            ..Seq2SeqConfig::default()
        };
        let mut net = config.init(3, 2, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
        let actions = [0.1, -0.2, 0.3, 0.4, -0.5, 0.6];
        for half in [false, true] {
            let mut scratch = OnlineScratch::default();
            if half {
                scratch.use_half_precision(&net).unwrap();
            }
            let first = encode(&net, &actions, &mut scratch);
            // The same actions again, their projections kept: the same states.
            assert_eq!(encode(&net, &actions, &mut scratch), first);
            // Other weights: neither the kept projections nor the old copies are used.
            for w in net.params_mut() {
                *w *= 0.5;
            }
            assert!(!scratch.is_half_precision(&net));
            let changed = encode(&net, &actions, &mut scratch);
            assert_eq!(
                changed,
                encode(&net, &actions, &mut OnlineScratch::default())
            );
            assert_ne!(changed, first);
            if half {
                scratch.use_half_precision(&net).unwrap();
                let mut fresh = OnlineScratch::default();
                fresh.use_half_precision(&net).unwrap();
                assert_eq!(
                    encode(&net, &actions, &mut scratch),
                    encode(&net, &actions, &mut fresh)
                );
            }
        }
    }
}
