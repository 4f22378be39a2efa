//! [`IqlLearner`]: IQL's update (Kostrikov, Nair and Levine, "Offline Reinforcement
//! Learning with Implicit Q-Learning", ICLR 2022), in the order of the IQL and PEX code.
//!
//! On a batch `(x, a, r, x', d)` (`d`: terminated; a truncation bootstraps):
//!
//! ```text
//! q̄      = min(Q̄_1, Q̄_2)(x, a)                 (target critics; no gradient)
//! u      = q̄ − V(x)
//! L_V    = mean |τ − 1(u < 0)| u²                (expectile τ), one Adam step of V
//! y      = r + γ (1 − d) V(x')                    (V before its step; no gradient)
//! L_Q    = ½ Σ_c mean (Q_c(x, a) − y)²            one Adam step of Q_1, Q_2
//! Q̄      ← α Q + (1 − α) Q̄                        (Polyak)
//! w      = min(exp(β u), w_max)                   (u before V's step; no gradient)
//! L_π    = −mean w log π(a | x)                   one Adam step of π, its learning rate
//!                                                 on a cosine schedule
//! ```

use burn::module::Module;
use burn::prelude::*;
use deer_core::replay::Batch;
use deer_core::{Error, Result};
use deer_nn::autodiff::{Adam, matrix, params, plain_device, train_device, values};
use deer_nn::{AdamSettings, burn};
use rand::Rng;

use super::networks::{GaussianPolicy, TwinQ, ValueNet};

/// IQL's settings for one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IqlSettings {
    /// Discount γ.
    pub gamma: f64,
    /// The expectile τ of `L_V`.
    pub expectile: f64,
    /// The inverse temperature β of the advantage weights.
    pub beta: f64,
    /// The largest advantage weight.
    pub max_weight: f64,
    /// Polyak factor τ of the target critics.
    pub tau: f64,
    /// The critics' and the value's learning rate.
    pub critic_lr: f64,
    /// The policy's learning rate at the schedule's start.
    pub policy_lr: f64,
    /// Policy steps over which its learning rate falls to 0 on a cosine (PyTorch's
    /// `CosineAnnealingLR(T_max)`); `None`: constant.
    pub policy_schedule: Option<u64>,
    /// Adam's β₁, β₂, ε.
    pub adam: AdamSettings,
}

/// The figures of one update (before its steps).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IqlLosses {
    /// `L_V`.
    pub value: f32,
    /// `L_Q`.
    pub critic: f32,
    /// `L_π`.
    pub policy: f32,
    /// The mean advantage `u`.
    pub advantage: f32,
    /// The mean advantage weight `w`.
    pub weight: f32,
}

/// IQL's networks, the target critics, their three Adams and the policy's step count.
#[derive(Clone, Debug)]
pub struct IqlLearner {
    /// The policy.
    pub policy: GaussianPolicy,
    /// The critics.
    pub q: TwinQ,
    /// The target critics (no autodiff).
    pub q_target: TwinQ,
    /// The state value.
    pub v: ValueNet,
    /// The policy's Adam.
    pub policy_adam: Adam,
    /// The critics' Adam.
    pub q_adam: Adam,
    /// The value's Adam.
    pub v_adam: Adam,
    settings: IqlSettings,
    features: usize,
    actions: usize,
}

/// The learning rate of PyTorch's `CosineAnnealingLR(T_max = period, eta_min = 0)` after
/// `step` scheduler steps: `lr (1 + cos(π step / period)) / 2` (its closed form; PyTorch's
/// recursive update agrees within rounding), held at 0 once `step` passes the period.
pub fn cosine_lr(lr: f64, step: u64, period: u64) -> f64 {
    let t = step.min(period) as f64 / period.max(1) as f64;
    lr * (1.0 + (std::f64::consts::PI * t).cos()) / 2.0
}

/// `mean |τ − 1(u < 0)| u²`, the expectile loss of `u` (`[B, 1]`).
pub fn expectile_loss(u: Tensor<2>, expectile: f64) -> Tensor<1> {
    let below = u.clone().lower_elem(0.0).float();
    let weight = below.mul_scalar(-1.0).add_scalar(expectile).abs();
    (weight * u.square()).mean()
}

impl IqlLearner {
    /// Networks for `features`-value inputs and `actions`-d actions with `hidden` widths,
    /// drawn from `rng` in the order policy, `Q_1`, `Q_2`, `V` (the target critics start
    /// as copies).
    pub fn new<R: Rng + ?Sized>(
        features: usize,
        actions: usize,
        hidden: &[usize],
        settings: IqlSettings,
        rng: &mut R,
    ) -> Self {
        let device = train_device();
        let policy = GaussianPolicy::init(features, hidden, actions, rng, &device);
        let q = TwinQ::init(features, hidden, actions, rng, &device);
        let v = ValueNet::init(features, hidden, rng, &device);
        Self {
            q_target: q.valid(),
            policy,
            q,
            v,
            policy_adam: Adam::new(settings.adam),
            q_adam: Adam::new(settings.adam),
            v_adam: Adam::new(settings.adam),
            settings,
            features,
            actions,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &IqlSettings {
        &self.settings
    }

    /// The policy's learning rate at its next step.
    pub fn policy_lr(&self) -> f64 {
        let s = &self.settings;
        match s.policy_schedule {
            Some(period) => cosine_lr(s.policy_lr, self.policy_adam.steps(), period),
            None => s.policy_lr,
        }
    }

    /// Ends the policy's schedule: from now on its learning rate is constant at the
    /// schedule's start value (what a fresh optimiser for online training has).
    pub fn end_policy_schedule(&mut self) {
        self.settings.policy_schedule = None;
    }

    /// One IQL update on `batch` (actions in `[−1, 1]`): the value, critic and policy
    /// steps and the Polyak averaging, in that order (see the module doc).
    ///
    /// # Errors
    /// If the batch does not fit the networks, or a loss is not finite (the network it
    /// would have stepped is left as it was).
    pub fn update(&mut self, batch: &Batch) -> Result<IqlLosses> {
        let critics = self.critic_steps(batch)?;
        let s = self.settings;
        let weights: Vec<f32> = critics
            .advantages
            .iter()
            .map(|&u| advantage_weight(u, s.beta, s.max_weight))
            .collect();
        let policy = self.policy_step(&batch.obs, &batch.actions, &weights)?;
        Ok(critics.losses(policy, &weights))
    }

    /// The value and critic steps and the Polyak averaging of one update on `batch`; the
    /// advantages `q̄ − V(x)` before the value step, for the policy step.
    ///
    /// # Errors
    /// As [`IqlLearner::update`].
    pub fn critic_steps(&mut self, batch: &Batch) -> Result<CriticSteps> {
        let rows = batch.rewards.len();
        let (f, a) = (self.features, self.actions);
        let fits = rows > 0
            && batch.obs.len() == rows * f
            && batch.next_obs.len() == rows * f
            && batch.actions.len() == rows * a
            && batch.terminated.len() == rows;
        if !fits {
            return Err(Error::Other(format!(
                "iql: a batch of {rows} rewards does not fit {f}-value inputs and {a}-d actions \
                 (obs {}, next_obs {}, actions {}, terminated {})",
                batch.obs.len(),
                batch.next_obs.len(),
                batch.actions.len(),
                batch.terminated.len()
            )));
        }
        let s = self.settings;
        let plain = plain_device();
        let x_plain = matrix(batch.obs.clone(), rows, f, &plain);
        let a_plain = matrix(batch.actions.clone(), rows, a, &plain);
        let q_bar = values(self.q_target.min(x_plain, a_plain))?;
        let next_v = values(self.v.valid().forward(matrix(
            batch.next_obs.clone(),
            rows,
            f,
            &plain,
        )))?;

        let device = train_device();
        let x = || matrix(batch.obs.clone(), rows, f, &device);
        let column = |v: Vec<f32>| matrix(v, rows, 1, &device);

        // V: the expectile of the target critics' values.
        let (value_loss, advantage) = value_loss(&self.v, x(), column(q_bar), s.expectile);
        let advantages = values(advantage)?;
        let value = finite("value", scalar(value_loss.clone())?)?;
        let grads = value_loss.backward();
        self.v = self.v_adam.step(self.v.clone(), &grads, s.critic_lr)?;

        // Q: towards r + γ (1 − d) V(x').
        let y: Vec<f32> = (0..rows)
            .map(|i| {
                let bootstrap = 1.0 - batch.terminated[i];
                batch.rewards[i] + (s.gamma as f32) * bootstrap * next_v[i]
            })
            .collect();
        let actions = matrix(batch.actions.clone(), rows, a, &device);
        let critic_loss = critic_loss(&self.q, x(), actions, column(y));
        let critic = finite("critic", scalar(critic_loss.clone())?)?;
        let grads = critic_loss.backward();
        self.q = self.q_adam.step(self.q.clone(), &grads, s.critic_lr)?;
        self.q_target = params::polyak(self.q_target.clone(), &self.q.valid(), s.tau as f32)?;
        Ok(CriticSteps {
            value,
            critic,
            advantages,
        })
    }

    /// The policy step: `−mean w log π(a | x)` on the rows `x` (features), `a` (actions in
    /// `[−1, 1]`) and weights `w`, one Adam step at the scheduled learning rate. Returns the
    /// loss.
    ///
    /// # Errors
    /// If the sizes disagree, or the loss is not finite (the policy is left as it was).
    pub fn policy_step(&mut self, x: &[f32], a: &[f32], weights: &[f32]) -> Result<f32> {
        let rows = weights.len();
        if rows == 0 || x.len() != rows * self.features || a.len() != rows * self.actions {
            return Err(Error::Other(format!(
                "iql: a policy step of {rows} weights does not fit {} inputs and {} actions",
                x.len(),
                a.len()
            )));
        }
        let device = train_device();
        let loss = policy_loss(
            &self.policy,
            matrix(x.to_vec(), rows, self.features, &device),
            matrix(a.to_vec(), rows, self.actions, &device),
            matrix(weights.to_vec(), rows, 1, &device),
        );
        let value = finite("policy", scalar(loss.clone())?)?;
        let lr = self.policy_lr();
        let grads = loss.backward();
        self.policy = self.policy_adam.step(self.policy.clone(), &grads, lr)?;
        Ok(value)
    }
}

/// `L_V = mean |τ − 1(u < 0)| u²` with `u = q̄ − V(x)` (`q̄`: `[B, 1]`, no gradient), and
/// `u` itself.
pub fn value_loss(
    v: &ValueNet,
    x: Tensor<2>,
    q_bar: Tensor<2>,
    expectile: f64,
) -> (Tensor<1>, Tensor<2>) {
    let advantage = q_bar - v.forward(x);
    (expectile_loss(advantage.clone(), expectile), advantage)
}

/// `L_Q = ½ Σ_c mean (Q_c(x, a) − y)²` (`y`: `[B, 1]`, no gradient).
pub fn critic_loss(q: &TwinQ, x: Tensor<2>, a: Tensor<2>, y: Tensor<2>) -> Tensor<1> {
    let (q1, q2) = q.both(x, a);
    ((q1 - y.clone()).square().mean() + (q2 - y).square().mean()).div_scalar(2.0)
}

/// `L_π = −mean w log π(a | x)` (`w`: `[B, 1]`, no gradient).
pub fn policy_loss(policy: &GaussianPolicy, x: Tensor<2>, a: Tensor<2>, w: Tensor<2>) -> Tensor<1> {
    (w * policy.log_prob(x, a)).mean().neg()
}

/// `min(exp(β u), w_max)`: the weight of a row of advantage `u` in the policy step (NaN for
/// a NaN advantage, so the policy loss reports it rather than weighting it most).
pub fn advantage_weight(u: f32, beta: f64, max_weight: f64) -> f32 {
    if u.is_nan() {
        return f32::NAN;
    }
    ((beta as f32) * u).exp().min(max_weight as f32)
}

/// What [`IqlLearner::critic_steps`] reports.
#[derive(Clone, Debug, PartialEq)]
pub struct CriticSteps {
    /// `L_V`.
    pub value: f32,
    /// `L_Q`.
    pub critic: f32,
    /// `q̄ − V(x)` per row, with `V` before its step.
    pub advantages: Vec<f32>,
}

impl CriticSteps {
    /// The update's figures with the policy step's loss and weights.
    pub fn losses(&self, policy: f32, weights: &[f32]) -> IqlLosses {
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
        IqlLosses {
            value: self.value,
            critic: self.critic,
            policy,
            advantage: mean(&self.advantages),
            weight: mean(weights),
        }
    }
}

/// `value`, or the error of a diverged update naming the loss.
fn finite(loss: &str, value: f32) -> Result<f32> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::Other(format!(
            "iql: the {loss} loss is {value}: the update diverged (try smaller learning rates, \
             or a smaller beta)"
        )))
    }
}

fn scalar(t: Tensor<1>) -> Result<f32> {
    Ok(values(t)?.first().copied().unwrap_or(f32::NAN))
}
