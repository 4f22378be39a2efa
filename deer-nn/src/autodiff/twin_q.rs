//! [`TwinQ`]: the twin action values `Q_1(x, a)`, `Q_2(x, a)` of the off-policy agents
//! (IQL and PEX, TD3), one module so that one Adam steps both.

use burn::module::Module;
use burn::prelude::*;
use rand::Rng;

use super::Mlp;
use crate::MlpConfig;

/// Twin critics on the features and the action side by side, `[x ⊕ a] → 1` each.
#[derive(Module, Debug)]
pub struct TwinQ {
    /// `Q_1`.
    pub q1: Mlp,
    /// `Q_2`.
    pub q2: Mlp,
}

impl TwinQ {
    /// Twin critics for `input`-value features and `actions`-d actions with PyTorch's
    /// default initialisation (`Q_1`, then `Q_2` drawn from `rng`).
    pub fn init<R: Rng + ?Sized>(
        input: usize,
        hidden: &[usize],
        actions: usize,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let config = MlpConfig::new(input + actions, hidden, 1);
        Self {
            q1: Mlp::init(&config, rng, device),
            q2: Mlp::init(&config, rng, device),
        }
    }

    /// `(Q_1(x, a), Q_2(x, a))`, `[B, 1]` each.
    pub fn both(&self, x: Tensor<2>, a: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let xa = Tensor::cat(vec![x, a], 1);
        (self.q1.forward(xa.clone()), self.q2.forward(xa))
    }

    /// `min(Q_1, Q_2)(x, a)`, `[B, 1]`.
    pub fn min(&self, x: Tensor<2>, a: Tensor<2>) -> Tensor<2> {
        let (q1, q2) = self.both(x, a);
        q1.min_pair(q2)
    }
}
