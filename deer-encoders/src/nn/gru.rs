//! [`GruCell`]: one step of a gated recurrent unit, PyTorch's `nn.GRU` arithmetic.

use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::{sigmoid, tanh};
use rand::Rng;

use super::mlp::init_linear_with_bound;

/// One GRU layer's weights, stepped by [`GruCell::step`]:
///
/// ```text
/// r  = σ(W_ir x + b_ir + W_hr h + b_hr)
/// z  = σ(W_iz x + b_iz + W_hz h + b_hz)
/// n  = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))
/// h' = (1 − z) ⊙ n + z ⊙ h
/// ```
///
/// `input` holds `W_i{r,z,n}` side by side (`[in, 3H]`, PyTorch's `weight_ih_l0` transposed)
/// and `hidden` holds `W_h{r,z,n}` (`[H, 3H]`, `weight_hh_l0` transposed), gates in
/// PyTorch's order, so weights move between the two by renaming alone.
#[derive(Module, Debug)]
pub struct GruCell {
    /// `x ↦ W_i x + b_i`, the three gates' input projections.
    pub input: Linear,
    /// `h ↦ W_h h + b_h`, the three gates' hidden projections.
    pub hidden: Linear,
}

impl GruCell {
    /// A cell of `input` features and `hidden` units, initialised as PyTorch's `nn.GRU`
    /// (every weight and bias uniform in `±1/sqrt(hidden)`), drawn from `rng`.
    pub fn init<R: Rng + ?Sized>(
        input: usize,
        hidden: usize,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let bound = 1.0 / (hidden as f32).sqrt();
        Self {
            input: init_linear_with_bound(input, 3 * hidden, bound, rng, device),
            hidden: init_linear_with_bound(hidden, 3 * hidden, bound, rng, device),
        }
    }

    /// The number of hidden units.
    pub fn hidden_size(&self) -> usize {
        self.hidden.weight.val().dims()[0]
    }

    /// The input projection `W_i x + b_i` of `x` (`[batch, in]` → `[batch, 3H]`). Computing
    /// it for every step of a sequence at once, then [`GruCell::step_projected`], is the
    /// same as [`GruCell::step`] step by step.
    pub fn project(&self, x: Tensor<2>) -> Tensor<2> {
        self.input.forward(x)
    }

    /// One step from the hidden state `h` (`[batch, H]`) on input `x` (`[batch, in]`).
    pub fn step(&self, x: Tensor<2>, h: Tensor<2>) -> Tensor<2> {
        self.step_projected(self.project(x), h)
    }

    /// One step from `h` on an input already projected by [`GruCell::project`].
    pub fn step_projected(&self, gi: Tensor<2>, h: Tensor<2>) -> Tensor<2> {
        let size = self.hidden_size();
        let gh = self.hidden.forward(h.clone());
        let gate = |g: &Tensor<2>, k: usize| g.clone().narrow(1, k * size, size);
        let r = sigmoid(gate(&gi, 0) + gate(&gh, 0));
        let z = sigmoid(gate(&gi, 1) + gate(&gh, 1));
        let n = tanh(gate(&gi, 2) + r * gate(&gh, 2));
        // (1 − z) ⊙ n + z ⊙ h = n + z ⊙ (h − n)
        n.clone() + z * (h - n)
    }
}
