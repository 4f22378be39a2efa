//! Agent `iql`: IQL (Kostrikov, Nair and Levine, "Offline Reinforcement Learning with
//! Implicit Q-Learning", ICLR 2022) trained on a run's `[offline]` data first, then
//! fine-tuned online, as PEX's code runs it (Zhang, Xu and Yu, ICLR 2023, public repository
//! `Haichao-Zhang/PEX`: `pex/algorithms/iql.py`, `iql_online.py`, `main_offline.py`,
//! `main_online.py`; its "direct" offline-to-online baseline). Learnt from the papers and
//! that code; written anew on deer-nn's autodiff path.
//!
//! ```toml
//! [encoder]
//! type = "augmented"     # any encoder: IQL learns on its features (DEER's too)
//! [agent]
//! type = "iql"           # every field has PEX's default; see IqlSpec
//! offline_steps = 100000
//! [offline]
//! dataset = "datasets/half-cheetah-mixed.safetensors"
//! ```
//!
//! * **Offline** ([`Agent::learn_offline`], before the first step): the trainer replays the
//!   `[offline]` episodes through the run's delay process and encoder into the offline
//!   buffer; `offline_steps` IQL updates ([`learner`]) on batches of it follow. The result
//!   is an artifact (kind `iql`) keyed by the data and every offline setting, so runs that
//!   share them (an `iql` and a `pex` run of one seed) train it once.
//! * **Online**: fresh optimisers, a constant policy learning rate. The policy acts with a
//!   sample of its Gaussian (unclipped, as PEX: the env clips; evaluation takes the mean).
//!   Once the online buffer holds more than `learning_starts` transitions, one IQL update
//!   per step on `offline_batch_size` offline rows plus the rest online.
//!
//! Where deer differs from PEX's code:
//! * batches are drawn with replacement from both buffers (PEX draws the online half
//!   without);
//! * the policy's Gaussian lives in its `[−1, 1]` units and is scaled into the env's box
//!   (PEX's standard deviation is in env units: the same on MuJoCo's `[−1, 1]` boxes, twice
//!   as wide on Pendulum's `[−2, 2]`);
//! * truncated transitions are kept and bootstrapped from (D4RL's `qlearning_dataset`, which
//!   PEX reads, drops the timeouts);
//! * the offline stage logs the mean figures of its last 1 000 updates, without PEX's
//!   evaluations every 10 000 offline steps;
//! * an online step's update comes after the step's transition is stored (PEX updates
//!   before `env.step`), and evaluations run on an env of their own (PEX evaluates on the
//!   training env mid-episode);
//! * rewards are the env's, as PEX's for the MuJoCo locomotion tasks (IQL's paper rescales
//!   them);
//! * PEX runs no random warm-up: its specs set `[train] warmup_steps = 0`.

pub mod bench;
pub mod iql_core;
pub mod learner;
pub mod networks;

/// [`iql_core`]'s path before it was named for [`iql_core::IqlCore`] (CHANGELOG.md).
#[deprecated(since = "0.1.0", note = "renamed `iql::iql_core`")]
pub mod agent_core {
    pub use super::iql_core::*;
}

use std::path::Path;

use burn::module::Module;
use deer_core::replay::{Batch, ReplayBuffer};
use deer_core::{
    ActMode, Agent, AgentContext, AgentSpec, InfoState, MemoryEstimate, Metrics, OfflineStage,
    Result, Transition, bounds,
};
use deer_nn::autodiff::values;
use deer_nn::noise;
use deer_nn::{AdamSettings, MlpConfig, burn};
use serde::{Deserialize, Serialize};

use crate::off_policy::OffPolicyFields;
use iql_core::IqlCore;
use learner::{IqlLosses, IqlSettings};

/// The `[agent]` table of `iql` (and `[agent.iql]` of `pex`). The defaults are PEX's
/// (`main_offline.py`, `main_online.py` argparse defaults; `iql.py`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IqlSpec {
    /// Hidden widths of the policy, both critics and the value (PEX `hidden_dim` 256,
    /// `hidden_num` 2).
    pub hidden: Vec<usize>,
    /// Discount γ (PEX `discount`: 0.99).
    pub gamma: f64,
    /// The expectile τ of the value loss (PEX `tau`: 0.7; its README's runs, antmaze and
    /// halfcheetah-random, use 0.9).
    pub expectile: f64,
    /// The inverse temperature β of the advantage weights (PEX `beta`: 10).
    pub beta: f64,
    /// The largest advantage weight `exp(β u)` (IQL's and PEX's `EXP_ADV_MAX`: 100).
    pub max_weight: f64,
    /// Adam's learning rate of every network (PEX `learning_rate`: 3e-4).
    pub learning_rate: f64,
    /// Polyak factor of the target critics, `tau` as every agent names it (PEX
    /// `target_update_rate`: 0.005; `polyak`, its name before, is still read).
    #[serde(alias = "polyak")]
    pub tau: f64,
    /// Rows per update (PEX `batch_size`: 256).
    pub batch_size: usize,
    /// Offline updates before the first step (PEX `num_steps`: 1 000 001, also the period
    /// of the policy's cosine learning rate offline).
    pub offline_steps: u64,
    /// Rows of an online update from the offline buffer; the rest come from the online one
    /// (PEX: 128 of 256).
    pub offline_batch_size: usize,
    /// Online transitions kept (PEX `replay_size`: 1e6).
    pub buffer_size: usize,
    /// Online updates start once the online buffer holds more than this (PEX
    /// `initial_collection_steps`: 5 000).
    pub learning_starts: usize,
    /// The most offline transitions (all are kept; more is an error). PEX loads its dataset
    /// whole (D4RL's have up to 2e6); 1e6 here.
    pub offline_buffer_size: usize,
    /// Adam's β₁, β₂, ε (PyTorch's defaults, as PEX).
    pub adam: AdamSettings,
}

impl Default for IqlSpec {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
            gamma: 0.99,
            expectile: 0.7,
            beta: 10.0,
            max_weight: 100.0,
            learning_rate: 3e-4,
            tau: 0.005,
            batch_size: 256,
            offline_steps: 1_000_001,
            offline_batch_size: 128,
            buffer_size: 1_000_000,
            learning_starts: 5_000,
            offline_buffer_size: 1_000_000,
            adam: AdamSettings::default(),
        }
    }
}

impl IqlSpec {
    /// The update's settings; offline, the policy's learning rate falls over
    /// `offline_steps` on PEX's cosine.
    pub fn settings(&self) -> IqlSettings {
        IqlSettings {
            gamma: self.gamma,
            expectile: self.expectile,
            beta: self.beta,
            max_weight: self.max_weight,
            tau: self.tau,
            critic_lr: self.learning_rate,
            policy_lr: self.learning_rate,
            policy_schedule: Some(self.offline_steps),
            adam: self.adam,
        }
    }

    /// Checks the fields; `agent` names the table in errors (`iql`, `pex: iql`).
    pub fn validate_as(&self, agent: &str) -> Result<()> {
        let field = |name: &str| format!("{agent}: {name}");
        OffPolicyFields {
            agent,
            hidden: &self.hidden,
            buffer_size: self.buffer_size,
            batch_size: self.batch_size,
            learning_starts: self.learning_starts,
            starts_after_more: true,
            gamma: self.gamma,
            tau: self.tau,
            adam: self.adam,
        }
        .validate()?;
        bounds::real(
            &field("expectile"),
            self.expectile,
            std::ops::Bound::Excluded(0.0),
            std::ops::Bound::Excluded(1.0),
        )?;
        for (name, v, max) in [
            ("beta", self.beta, 1e3),
            ("max_weight", self.max_weight, 1e30),
        ] {
            bounds::real(
                &field(name),
                v,
                std::ops::Bound::Excluded(0.0),
                std::ops::Bound::Included(max),
            )?;
        }
        bounds::learning_rate(&field("learning_rate"), self.learning_rate)?;
        bounds::size(
            &field("offline_batch_size"),
            self.offline_batch_size,
            0,
            self.batch_size,
        )?;
        bounds::count(&field("offline_steps"), self.offline_steps, 1)?;
        bounds::size(
            &field("offline_buffer_size"),
            self.offline_buffer_size,
            1,
            bounds::MAX_CAPACITY,
        )
    }

    /// The memory of the networks, both buffers and a batch.
    pub fn memory_as(&self, agent: &str, ctx: &AgentContext, policies: u128) -> MemoryEstimate {
        let (f, a) = (ctx.obs_dim as u128, ctx.action_space.dim() as u128);
        let layers = |input: u128, output: u128| {
            let size = |n: u128| usize::try_from(n).unwrap_or(usize::MAX);
            MlpConfig::new(size(input), &self.hidden, size(output)).parameter_count()
        };
        let row = 2 * f + a + 3;
        let bytes = |n: usize| ReplayBuffer::bytes_for(n, ctx.obs_dim, ctx.action_space.dim());
        MemoryEstimate::new()
            .bytes(
                format!("the online buffer ({agent}: buffer_size)"),
                bytes(self.buffer_size),
            )
            .bytes(
                format!("the offline buffer ({agent}: offline_buffer_size)"),
                bytes(self.offline_buffer_size),
            )
            // Weights, gradients and Adam's moments; the target critics.
            .floats(
                format!("the networks ({agent}: hidden)"),
                (policies * layers(f, a) + 3 * layers(f + a, 1) + layers(f, 1)).saturating_mul(4),
            )
            .floats(
                format!("an update's batch and activations ({agent}: batch_size, hidden)"),
                (self.batch_size as u128)
                    .saturating_mul(row + 8 * self.hidden.iter().map(|&h| h as u128).sum::<u128>()),
            )
    }
}

#[typetag::serde(name = "iql")]
impl AgentSpec for IqlSpec {
    fn validate(&self) -> Result<()> {
        self.validate_as("iql")
    }

    fn memory(&self, ctx: &AgentContext) -> MemoryEstimate {
        self.memory_as("iql", ctx, 1)
    }

    fn build(&self, ctx: &AgentContext) -> Result<Box<dyn Agent>> {
        self.validate()?;
        Ok(Box::new(Iql {
            core: IqlCore::new(self.clone(), ctx, "iql")?,
            batch: Batch::default(),
        }))
    }

    fn requires_offline_data(&self) -> bool {
        true
    }
}

deer_core::register_plugin!(
    Agent,
    "iql",
    "IQL (Kostrikov et al. 2022) on the run's [offline] data, then fine-tuned online (PEX's offline-to-online baseline, its defaults)"
);

/// The `iql` agent.
pub struct Iql {
    core: IqlCore,
    batch: Batch,
}

/// The metrics of an online update.
pub fn update_metrics(l: &IqlLosses) -> Metrics {
    vec![
        ("losses/value".to_string(), f64::from(l.value)),
        ("losses/critic".to_string(), f64::from(l.critic)),
        ("losses/policy".to_string(), f64::from(l.policy)),
        ("losses/advantage".to_string(), f64::from(l.advantage)),
        ("losses/advantage_weight".to_string(), f64::from(l.weight)),
    ]
}

impl Agent for Iql {
    fn act(&mut self, obs: &[f32], _info: &InfoState, mode: ActMode) -> Result<Vec<f32>> {
        let core = &mut self.core;
        let policy = core.learner.policy.valid();
        let mean = values(policy.mean(core.features_row(obs)?))?;
        let unit = match mode {
            ActMode::Deterministic => mean,
            ActMode::Explore => noise::gaussian(&mut core.rng, &mean, &values(policy.std())?),
        };
        Ok(core.units.to_env(&unit))
    }

    fn observe_offline(&mut self, t: &Transition<'_>) -> Result<()> {
        self.core.observe_offline(t)
    }

    fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        self.core.observe(t)
    }

    /// The offline stage; online the target critics start as a copy of the critics (PEX's
    /// "direct" baseline loads the critic into both, `copy_to_target`).
    fn learn_offline(&mut self, stage: &OfflineStage<'_>) -> Result<Metrics> {
        let figures = self.core.learn_offline(stage)?;
        self.core.learner.q_target = self.core.learner.q.valid();
        Ok(figures)
    }

    fn update(&mut self) -> Result<Metrics> {
        if !self.core.offline_done || !self.core.mixed_batch(&mut self.batch)? {
            return Ok(Metrics::new());
        }
        Ok(update_metrics(&self.core.learner.update(&self.batch)?))
    }

    fn save(&self, dir: &Path) -> Result<()> {
        self.core.save(dir)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        self.core.load(dir)
    }
}
