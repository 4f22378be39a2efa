//! Agent `pex`: Policy Expansion (Zhang, Xu and Yu, "Policy Expansion for Bridging
//! Offline-to-Online Reinforcement Learning", ICLR 2023), as its public code runs it
//! (`Haichao-Zhang/PEX`: `pex/algorithms/pex.py`, `main_online.py`). Learnt from the paper
//! and that code; written anew on deer-nn's autodiff path.
//!
//! ```toml
//! [agent]
//! type = "pex"
//! inverse_temperature = 10.0
//! [agent.iql]            # IQL's settings (the `iql` agent's fields, PEX's defaults)
//! offline_steps = 100000
//! [offline]
//! dataset = "datasets/half-cheetah-mixed.safetensors"
//! ```
//!
//! * **Offline**: IQL's stage exactly as the `iql` agent runs it (one cached artifact for
//!   both, when their `[agent.iql]` settings and data agree). Its policy becomes the frozen
//!   offline policy `π_β`; the critics, the value and the target critics go on learning.
//! * **The policy set** `{π_β, π_θ}`: `π_θ` is a new policy of the same shape, initialised
//!   afresh. At each step `a_1` is `π_β`'s mean (always), `a_2` a sample of `π_θ`; the
//!   choice is drawn from `softmax(inverse_temperature · [Q(x, a_1), Q(x, a_2)])` with
//!   `Q = min(Q_1, Q_2)` (the online critics). Evaluation takes `π_θ`'s mean and the
//!   larger `Q` (PEX's evaluation is ε-greedy with ε = 0.1 in both; deer evaluates
//!   deterministically).
//! * **Online updates** (once the online buffer holds more than `learning_starts`): IQL's
//!   value and critic steps and Polyak averaging on a batch of `offline_batch_size` offline
//!   and the rest online rows; then `π_θ` regresses onto fresh composite actions
//!   `a ~ π(x)` of the policy set at the batch's states, weighted by
//!   `min(exp(β (Q̄(x, a) − V(x))), max_weight)` with the target critics and the value
//!   after this update's steps (PEX's `policy_update`). `π_β` never changes.
//!
//! PEX collects its first `learning_starts` transitions with the policy set itself (no
//! random warm-up): its specs set `[train] warmup_steps = 0`. The other differences from
//! PEX's code are IQL's, in [`crate::iql`]'s module doc.

use std::path::Path;

use burn::module::Module;
use burn::prelude::*;
use deer_core::replay::Batch;
use deer_core::rng::derive_seed;
use deer_core::{
    ActMode, Agent, AgentContext, AgentSpec, Error, InfoState, MemoryEstimate, Metrics,
    OfflineStage, Result, Transition, bounds,
};
use deer_nn::autodiff::{matrix, params, plain_device, train_device, values};
use deer_nn::burn;
use deer_nn::noise;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::iql::iql_core::IqlCore;
use crate::iql::learner::advantage_weight;
use crate::iql::networks::{GaussianPolicy, TwinQ, ValueNet};
use crate::iql::{IqlSpec, update_metrics};

/// The `[agent]` table of `pex`. The defaults are PEX's (`main_online.py`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PexSpec {
    /// The inverse temperature of the choice between the policies' actions (PEX
    /// `inv_temperature`: 10).
    pub inverse_temperature: f64,
    /// IQL's settings, offline and online (`[agent.iql]`).
    pub iql: IqlSpec,
}

impl Default for PexSpec {
    fn default() -> Self {
        Self {
            inverse_temperature: 10.0,
            iql: IqlSpec::default(),
        }
    }
}

#[typetag::serde(name = "pex")]
impl AgentSpec for PexSpec {
    fn validate(&self) -> Result<()> {
        bounds::real(
            "pex: inverse_temperature",
            self.inverse_temperature,
            std::ops::Bound::Included(0.0),
            std::ops::Bound::Included(1e6),
        )?;
        self.iql.validate_as("pex: iql")
    }

    fn memory(&self, ctx: &AgentContext) -> MemoryEstimate {
        self.iql.memory_as("pex: iql", ctx, 2)
    }

    fn build(&self, ctx: &AgentContext) -> Result<Box<dyn Agent>> {
        self.validate()?;
        let core = IqlCore::new(self.iql.clone(), ctx, "pex: iql")?;
        let offline_policy = core.learner.policy.valid();
        Ok(Box::new(Pex {
            core,
            offline_policy,
            spec: self.clone(),
            seed: ctx.seed,
            batch: Batch::default(),
        }))
    }

    fn requires_offline_data(&self) -> bool {
        true
    }
}

deer_core::register_plugin!(
    Agent,
    "pex",
    "PEX (Zhang et al. 2023): IQL offline, then a frozen offline policy and a new one chosen by a Q-softmax, PEX's defaults"
);

/// The `pex` agent.
pub struct Pex {
    core: IqlCore,
    /// `π_β`, frozen after the offline stage.
    offline_policy: GaussianPolicy,
    spec: PexSpec,
    seed: u64,
    batch: Batch,
}

/// The composite actions of the policy set at `rows` states `x` (`[rows, features]`, no
/// autodiff): `π_β`'s means `a_1`, `π_θ`'s `a_2` (its means when `noise` is `None`, else
/// `mean + σ ε`), and the choice by `softmax(κ [Q(x, a_1), Q(x, a_2)])` drawn with the
/// uniforms `choose` (`a_2` when below its probability), or the larger `Q` without them.
/// Returns the chosen actions, row-major, and how many rows chose `a_2`.
pub fn composite_actions(
    offline_policy: &GaussianPolicy,
    policy: &GaussianPolicy,
    q: &TwinQ,
    x: Tensor<2>,
    noise: Option<&[f32]>,
    choose: Option<&[f32]>,
    inverse_temperature: f64,
) -> Result<(Vec<f32>, usize)> {
    let [rows, _] = x.dims();
    let std = values(policy.std())?;
    let a = std.len();
    let sized = |v: Option<&[f32]>, n: usize| v.is_none_or(|v| v.len() == n);
    if !sized(noise, rows * a) || !sized(choose, rows) {
        return Err(Error::Other(format!(
            "pex: composite actions of {rows} rows of {a}-d actions need {} noise values and \
             {rows} uniforms, got {:?} and {:?}",
            rows * a,
            noise.map(<[f32]>::len),
            choose.map(<[f32]>::len)
        )));
    }
    let a1 = offline_policy.mean(x.clone());
    let mean = values(policy.mean(x.clone()))?;
    let a2 = match noise {
        None => mean,
        Some(eps) => mean
            .iter()
            .zip(eps)
            .enumerate()
            .map(|(i, (m, e))| m + std[i % a] * e)
            .collect(),
    };
    let device = x.device();
    let q1 = values(q.min(x.clone(), a1.clone()))?;
    let q2 = values(q.min(x, matrix(a2.clone(), rows, a, &device)))?;
    let a1 = values(a1)?;
    let mut out = Vec::with_capacity(rows * a);
    let mut second = 0;
    for i in 0..rows {
        let take_second = match choose {
            // softmax over two logits: P(a_2) = 1 / (1 + exp(κ (Q_1 − Q_2))).
            Some(u) => {
                let p = 1.0 / (1.0 + (inverse_temperature * f64::from(q1[i] - q2[i])).exp());
                f64::from(u[i]) < p
            }
            None => q2[i] > q1[i],
        };
        let from = if take_second { &a2 } else { &a1 };
        out.extend_from_slice(&from[i * a..(i + 1) * a]);
        second += usize::from(take_second);
    }
    Ok((out, second))
}

/// The advantages `Q̄(x, a) − V(x)` of the composite actions `a` (row-major) at the states
/// `x` (no autodiff), with `Q̄ = min(Q̄_1, Q̄_2)`, and the policy step's weights
/// `min(exp(β u), max_weight)`.
pub fn composite_weights(
    q_target: &TwinQ,
    v: &ValueNet,
    x: Tensor<2>,
    actions: &[f32],
    beta: f64,
    max_weight: f64,
) -> Result<(Vec<f32>, Vec<f32>)> {
    let [rows, _] = x.dims();
    if rows == 0 || !actions.len().is_multiple_of(rows) {
        return Err(Error::Other(format!(
            "pex: {} action values for {rows} states",
            actions.len()
        )));
    }
    let a = matrix(actions.to_vec(), rows, actions.len() / rows, &x.device());
    let q_bar = values(q_target.min(x.clone(), a))?;
    let advantages: Vec<f32> = q_bar
        .iter()
        .zip(values(v.forward(x))?)
        .map(|(q, v)| q - v)
        .collect();
    let weights = advantages
        .iter()
        .map(|&u| advantage_weight(u, beta, max_weight))
        .collect();
    Ok((advantages, weights))
}

/// The frozen offline policy's weights in a checkpoint.
const OFFLINE_POLICY_FILE: &str = "pex_offline_policy.safetensors";

impl Agent for Pex {
    fn act(&mut self, obs: &[f32], _info: &InfoState, mode: ActMode) -> Result<Vec<f32>> {
        let x = self.core.features_row(obs)?;
        let (_, a) = self.core.shape();
        let (noise, choose) = match mode {
            ActMode::Deterministic => (None, None),
            ActMode::Explore => (
                Some(noise::standard_normal(&mut self.core.rng, a)),
                Some(vec![self.core.rng.random::<f32>()]),
            ),
        };
        let (unit, _) = composite_actions(
            &self.offline_policy,
            &self.core.learner.policy.valid(),
            &self.core.learner.q.valid(),
            x,
            noise.as_deref(),
            choose.as_deref(),
            self.spec.inverse_temperature,
        )?;
        Ok(self.core.units.to_env(&unit))
    }

    fn observe_offline(&mut self, t: &Transition<'_>) -> Result<()> {
        self.core.observe_offline(t)
    }

    fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        self.core.observe(t)
    }

    fn learn_offline(&mut self, stage: &OfflineStage<'_>) -> Result<Metrics> {
        let figures = self.core.learn_offline(stage)?;
        self.offline_policy = self.core.learner.policy.valid();
        let (f, a) = self.core.shape();
        let mut rng = noise::seeded(derive_seed(self.seed, "new_policy"));
        self.core.learner.policy =
            GaussianPolicy::init(f, &self.spec.iql.hidden, a, &mut rng, &train_device());
        Ok(figures)
    }

    fn update(&mut self) -> Result<Metrics> {
        if !self.core.offline_done || !self.core.mixed_batch(&mut self.batch)? {
            return Ok(Metrics::new());
        }
        let critics = self.core.learner.critic_steps(&self.batch)?;
        let rows = self.batch.rewards.len();
        let (f, a) = self.core.shape();
        let plain = plain_device();
        let x = || matrix(self.batch.obs.clone(), rows, f, &plain);
        let eps = noise::standard_normal(&mut self.core.rng, rows * a);
        let choose: Vec<f32> = (0..rows).map(|_| self.core.rng.random::<f32>()).collect();
        let learner = &self.core.learner;
        let (actions, second) = composite_actions(
            &self.offline_policy,
            &learner.policy.valid(),
            &learner.q.valid(),
            x(),
            Some(&eps),
            Some(&choose),
            self.spec.inverse_temperature,
        )?;
        // The target critics after this update's Polyak step, V after its step.
        let s = learner.settings();
        let (advantages, weights) = composite_weights(
            &learner.q_target,
            &learner.v.valid(),
            x(),
            &actions,
            s.beta,
            s.max_weight,
        )?;
        let policy = self
            .core
            .learner
            .policy_step(&self.batch.obs, &actions, &weights)?;
        // losses/advantage is the batch actions' (the value step's); the policy step's
        // weights are the composite actions'.
        let mut metrics = update_metrics(&critics.losses(policy, &weights));
        let mean = |v: &[f32]| f64::from(v.iter().sum::<f32>()) / v.len().max(1) as f64;
        metrics.push(("losses/composite_advantage".to_string(), mean(&advantages)));
        metrics.push((
            "charts/new_policy_share".to_string(),
            second as f64 / rows as f64,
        ));
        Ok(metrics)
    }

    fn save(&self, dir: &Path) -> Result<()> {
        self.core.save(dir)?;
        params::save(
            &self.offline_policy,
            &dir.join(OFFLINE_POLICY_FILE),
            "deer-pex-v1",
        )
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        let offline_policy = params::load(
            self.offline_policy.clone(),
            &dir.join(OFFLINE_POLICY_FILE),
            "deer-pex-v1",
        )?;
        self.core.load(dir)?;
        self.offline_policy = offline_policy;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_choice_follows_the_q_softmax() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let device = plain_device();
        let offline = GaussianPolicy::init(2, &[4], 1, &mut rng, &device);
        let policy = GaussianPolicy::init(2, &[4], 1, &mut rng, &device);
        let q = TwinQ::init(2, &[4], 1, &mut rng, &device);
        let rows = 4000;
        let x = matrix([0.3, -0.7].repeat(rows), rows, 2, &device);
        let a1 = values(offline.mean(x.clone())).unwrap()[0];
        let a2 = values(policy.mean(x.clone())).unwrap()[0];
        let q_of = |a: f32| {
            values(q.min(
                matrix(vec![0.3, -0.7], 1, 2, &device),
                matrix(vec![a], 1, 1, &device),
            ))
            .unwrap()[0]
        };
        let (q1, q2) = (q_of(a1), q_of(a2));
        let kappa = 1.0 / f64::from((q1 - q2).abs()).max(1e-3);
        let p2 = 1.0 / (1.0 + (kappa * f64::from(q1 - q2)).exp());
        let uniforms: Vec<f32> = (0..rows).map(|_| rng.random::<f32>()).collect();
        let (actions, second) = composite_actions(
            &offline,
            &policy,
            &q,
            x.clone(),
            None,
            Some(&uniforms),
            kappa,
        )
        .unwrap();
        // Each row is one of the two actions, a_2 as often as softmax says (4σ).
        assert!(actions.iter().all(|&a| a == a1 || a == a2));
        let share = second as f64 / rows as f64;
        let sigma = (p2 * (1.0 - p2) / rows as f64).sqrt();
        assert!((share - p2).abs() < 4.0 * sigma, "{share} vs {p2}");
        // Without draws: the larger Q.
        let (greedy, _) = composite_actions(&offline, &policy, &q, x, None, None, kappa).unwrap();
        let best = if q2 > q1 { a2 } else { a1 };
        assert!(greedy.iter().all(|&a| a == best));
    }
}
