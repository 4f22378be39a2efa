//! IQL's networks on burn (as in the IQL and PEX code): the Gaussian policy with a
//! `tanh`-squashed mean and a state-independent log standard deviation, the twin action
//! values `Q_1`, `Q_2` and the state value `V`; ReLU MLPs. The critics and the value
//! have PyTorch's default initialisation, the policy Xavier-uniform weights and zero
//! biases (PEX's `policy.py`).

use burn::module::{Module, Param};
use burn::prelude::*;
use burn::tensor::activation::tanh;
use deer_nn::MlpConfig;
use deer_nn::autodiff::Mlp;
pub use deer_nn::autodiff::TwinQ;
use deer_nn::burn;
use rand::Rng;

/// The clamp of the policy's log standard deviation (IQL's and PEX's `LOG_STD_MIN`,
/// `LOG_STD_MAX`).
pub const LOG_STD_RANGE: (f32, f32) = (-5.0, 2.0);

/// `½ log 2π`, of the Gaussian's log-density.
const HALF_LOG_TWO_PI: f32 = 0.918_938_5;

/// The policy `N(tanh(f(x)), diag(σ²))` with `σ = exp(clamp(log_std))`, a parameter of its
/// own (starting at 0), the same for every input.
#[derive(Module, Debug)]
pub struct GaussianPolicy {
    /// The mean's network (its output squashed by `tanh`).
    pub net: Mlp,
    /// `log σ` per action dimension, before the clamp.
    pub log_std: Param<Tensor<1>>,
}

impl GaussianPolicy {
    /// A policy for `input`-value features and `actions`-d actions, `hidden` widths,
    /// Xavier-uniform weights drawn from `rng` and zero biases, on `device`.
    pub fn init<R: Rng + ?Sized>(
        input: usize,
        hidden: &[usize],
        actions: usize,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let config = MlpConfig::new(input, hidden, actions);
        Self {
            net: Mlp::init_xavier(&config, rng, device),
            log_std: Param::from_tensor(Tensor::zeros([actions], device)),
        }
    }

    /// The mean `tanh(f(x))`, `[B, A]`: the deterministic action.
    pub fn mean(&self, x: Tensor<2>) -> Tensor<2> {
        tanh(self.net.forward(x))
    }

    /// `σ`, `[A]`.
    pub fn std(&self) -> Tensor<1> {
        let (lo, hi) = LOG_STD_RANGE;
        self.log_std.val().clamp(lo, hi).exp()
    }

    /// `log π(a | x)` of the actions `a` (`[B, A]`, in `[−1, 1]`): the diagonal Gaussian's
    /// log-density (no squashing correction: the samples are not squashed), `[B, 1]`.
    pub fn log_prob(&self, x: Tensor<2>, a: Tensor<2>) -> Tensor<2> {
        let (lo, hi) = LOG_STD_RANGE;
        let log_std = self.log_std.val().clamp(lo, hi).unsqueeze_dim::<2>(0);
        let z = (a - self.mean(x)) / log_std.clone().exp();
        (z.square().mul_scalar(-0.5) - log_std - HALF_LOG_TWO_PI).sum_dim(1)
    }
}

/// The state value `V(x)`.
#[derive(Module, Debug)]
pub struct ValueNet {
    /// The network.
    pub net: Mlp,
}

impl ValueNet {
    /// A value network for `input`-value features, drawn from `rng`.
    pub fn init<R: Rng + ?Sized>(
        input: usize,
        hidden: &[usize],
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let config = MlpConfig::new(input, hidden, 1);
        Self {
            net: Mlp::init(&config, rng, device),
        }
    }

    /// `V(x)`, `[B, 1]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.net.forward(x)
    }
}
