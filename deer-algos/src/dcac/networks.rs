//! DC/AC's networks on burn: the tanh-Gaussian actor and the two state-value critics,
//! one module ([`DcacNets`]) that one Adam steps, as RLRD's single optimiser does.

use burn::module::Module;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::{relu, tanh};
use deer_nn::MlpConfig;
use deer_nn::autodiff::{Mlp, linear};
use deer_nn::burn;
use deer_nn::init::linear_bound;
use rand::Rng;

/// RLRD's clamp of the actor's log standard deviation (`dcac_models.py`, SAC's usual).
const LOG_STD_MIN: f32 = -20.0;
const LOG_STD_MAX: f32 = 2.0;

/// The `+ 1e-6` inside `log(1 − tanh² u + 1e-6)`, RLRD's (and SAC's) guard.
const TANH_EPS: f32 = 1e-6;

/// The actor: an MLP trunk (ReLU after every layer) and linear heads for the mean and the
/// log standard deviation of a Gaussian squashed by `tanh` into `[−1, 1]`.
#[derive(Module, Debug)]
pub struct Actor {
    trunk: Mlp,
    mean: Linear,
    log_std: Linear,
}

/// A sample of the actor's policy: the squashed action in `[−1, 1]` (`[B, A]`) and its
/// log-probability (`[B, 1]`, the `tanh` correction included).
pub struct PolicySample {
    /// `tanh(μ + σ ε)`.
    pub action: Tensor<2>,
    /// `log π(action | x)`.
    pub log_prob: Tensor<2>,
}

impl Actor {
    fn init<R: Rng + ?Sized>(
        input: usize,
        hidden: &[usize],
        actions: usize,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let width = hidden.last().copied().unwrap_or(input);
        let trunk = MlpConfig::new(input, &hidden[..hidden.len().saturating_sub(1)], width);
        Self {
            trunk: Mlp::init(&trunk, rng, device),
            mean: linear(width, actions, linear_bound(width), rng, device),
            log_std: linear(width, actions, linear_bound(width), rng, device),
        }
    }

    /// The mean and the clamped log standard deviation, `[B, A]` each.
    fn gaussian(&self, x: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let h = relu(self.trunk.forward(x));
        let log_std = self
            .log_std
            .forward(h.clone())
            .clamp(LOG_STD_MIN, LOG_STD_MAX);
        (self.mean.forward(h), log_std)
    }

    /// The deterministic action `tanh(μ)`.
    pub fn mode(&self, x: Tensor<2>) -> Tensor<2> {
        tanh(self.gaussian(x).0)
    }

    /// A reparameterised sample `tanh(μ + σ ε)` for the standard-normal `noise` (`[B, A]`),
    /// differentiable in the actor's weights and in `x`.
    pub fn sample(&self, x: Tensor<2>, noise: Tensor<2>) -> PolicySample {
        let (mean, log_std) = self.gaussian(x);
        let u = mean + log_std.clone().exp() * noise.clone();
        let action = tanh(u);
        let half_log_two_pi = 0.5 * (2.0 * std::f32::consts::PI).ln();
        let normal = noise.square().mul_scalar(-0.5) - log_std - half_log_two_pi;
        let correction = (action.clone().square().neg().add_scalar(1.0 + TANH_EPS)).log();
        PolicySample {
            log_prob: (normal - correction).sum_dim(1),
            action,
        }
    }
}

/// The two critics `V_1(x)`, `V_2(x)`: MLPs of the augmented input alone (no action input).
#[derive(Module, Debug)]
pub struct Critics {
    v1: Mlp,
    v2: Mlp,
}

impl Critics {
    fn init<R: Rng + ?Sized>(input: usize, hidden: &[usize], rng: &mut R, device: &Device) -> Self {
        let config = MlpConfig::new(input, hidden, 1);
        Self {
            v1: Mlp::init(&config, rng, device),
            v2: Mlp::init(&config, rng, device),
        }
    }

    /// `(V_1(x), V_2(x))`, `[B, 1]` each.
    pub fn forward(&self, x: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        (self.v1.forward(x.clone()), self.v2.forward(x))
    }

    /// `min(V_1(x), V_2(x))`, `[B, 1]`.
    pub fn min(&self, x: Tensor<2>) -> Tensor<2> {
        let (v1, v2) = self.forward(x);
        v1.min_pair(v2)
    }
}

/// Everything one Adam steps: the actor and both critics (parameters named
/// `actor.trunk.layers.0.weight`, …, `critics.v1.layers.0.weight`, …).
#[derive(Module, Debug)]
pub struct DcacNets {
    /// The policy.
    pub actor: Actor,
    /// The state-value critics.
    pub critics: Critics,
}

impl DcacNets {
    /// Networks for `input`-value augmented inputs and `actions`-d actions with `hidden`
    /// widths, PyTorch's `nn.Linear` initialisation drawn from `rng` (actor, then `V_1`,
    /// `V_2`).
    pub fn init<R: Rng + ?Sized>(
        input: usize,
        actions: usize,
        hidden: &[usize],
        rng: &mut R,
        device: &Device,
    ) -> Self {
        Self {
            actor: Actor::init(input, hidden, actions, rng, device),
            critics: Critics::init(input, hidden, rng, device),
        }
    }
}
