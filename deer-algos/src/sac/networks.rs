//! SAC's networks: the tanh-squashed Gaussian actor and the twin critics (CleanRL's shapes).

use burn::prelude::*;
use deer_encoders::nn::{Mlp, MlpConfig};
use rand::Rng;

/// `log σ` is squashed into `[LOG_STD_MIN, LOG_STD_MAX]` (CleanRL: -5 and 2).
pub const LOG_STD_MIN: f32 = -5.0;
/// See [`LOG_STD_MIN`].
pub const LOG_STD_MAX: f32 = 2.0;

/// The actor: a ReLU trunk, then a mean head and a `log σ` head.
#[derive(Module, Debug)]
pub struct Actor {
    /// `obs → hidden...` with a ReLU after every layer.
    pub trunk: Mlp,
    /// `hidden → action` mean of the pre-squash Gaussian.
    pub mean: Mlp,
    /// `hidden → action` `log σ` before its tanh squash.
    pub log_std: Mlp,
}

/// A sampled action and what the losses need of it.
pub struct ActorSample {
    /// The squashed, scaled action `tanh(μ + σ ε) · scale + bias`, `[batch, action]`.
    pub action: Tensor<2>,
    /// `log π(action | obs)` with the tanh correction, `[batch, 1]`.
    pub log_prob: Tensor<2>,
    /// The deterministic action `tanh(μ) · scale + bias`, `[batch, action]`.
    pub mean_action: Tensor<2>,
}

impl Actor {
    /// An actor for `obs_dim → action_dim` with hidden widths `hidden` (at least one).
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        action_dim: usize,
        hidden: &[usize],
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let (trunk_hidden, last) = hidden.split_at(hidden.len().saturating_sub(1));
        let width = last.first().copied().unwrap_or(obs_dim);
        let trunk = MlpConfig {
            input: obs_dim,
            hidden: trunk_hidden.to_vec(),
            output: width,
        }
        .init(rng, device);
        let head = |rng: &mut R| {
            MlpConfig {
                input: width,
                hidden: vec![],
                output: action_dim,
            }
            .init(rng, device)
        };
        let mean = head(rng);
        let log_std = head(rng);
        Self {
            trunk,
            mean,
            log_std,
        }
    }

    /// Samples `tanh(μ + σ ε)` scaled to the action box, for the given standard-normal noise
    /// `eps` (`[batch, action]`); `scale` and `bias` are `[1, action]`.
    ///
    /// The log-probability follows PyTorch's `Normal.log_prob` of the pre-squash sample,
    /// `-(x-μ)²/(2σ²) - log σ - log √(2π)`, less `log(scale (1 - tanh²) + 1e-6)` (CleanRL).
    pub fn sample(
        &self,
        obs: Tensor<2>,
        eps: Tensor<2>,
        scale: &Tensor<2>,
        bias: &Tensor<2>,
    ) -> ActorSample {
        let h = self.trunk.trunk(obs);
        let mean = self.mean.forward(h.clone());
        let log_std = self.log_std.forward(h).tanh();
        let log_std = log_std
            .add_scalar(1.0)
            .mul_scalar(0.5 * (LOG_STD_MAX - LOG_STD_MIN))
            .add_scalar(LOG_STD_MIN);
        let std = log_std.exp();
        let x = mean.clone() + std.clone() * eps;
        let y = x.clone().tanh();
        let action = y.clone() * scale.clone() + bias.clone();
        let var = std.clone().square();
        let normal_log_prob = (x - mean.clone()).square().neg().div(var.mul_scalar(2.0))
            - std.log()
            - (2.0 * std::f32::consts::PI).sqrt().ln();
        let correction = (y.square().neg().add_scalar(1.0) * scale.clone())
            .add_scalar(1e-6)
            .log();
        let log_prob = (normal_log_prob - correction).sum_dim(1);
        let mean_action = mean.tanh() * scale.clone() + bias.clone();
        ActorSample {
            action,
            log_prob,
            mean_action,
        }
    }
}

/// Two critics `Q(s, a)` trained together (one optimizer, as CleanRL's `q_optimizer`).
#[derive(Module, Debug)]
pub struct TwinCritic {
    /// The first critic, `[obs, action] → hidden... → 1`.
    pub q1: Mlp,
    /// The second critic, same shape.
    pub q2: Mlp,
}

impl TwinCritic {
    /// Twin critics for `obs_dim + action_dim → hidden → 1`.
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        action_dim: usize,
        hidden: &[usize],
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let config = MlpConfig {
            input: obs_dim + action_dim,
            hidden: hidden.to_vec(),
            output: 1,
        };
        let q1 = config.init(rng, device);
        let q2 = config.init(rng, device);
        Self { q1, q2 }
    }

    /// Both critics on `(obs, action)`, `[batch, 1]` each.
    pub fn forward(&self, obs: Tensor<2>, action: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let input = Tensor::cat(vec![obs, action], 1);
        (self.q1.forward(input.clone()), self.q2.forward(input))
    }

    /// Polyak averaging towards `online`: `θ' ← τ θ + (1 - τ) θ'`.
    pub fn polyak_from(&mut self, online: &TwinCritic, tau: f32) {
        self.q1.polyak_from(&online.q1, tau);
        self.q2.polyak_from(&online.q2, tau);
    }
}
