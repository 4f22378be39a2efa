//! Agent `dcac`: DC/AC, the Delay-Correcting Actor-Critic of RLRD (Bouteiller, Ramstedt,
//! Beltrame, Pal and Binas, "Reinforcement Learning with Random Delays", ICLR 2021), on
//! deer-nn's autodiff path. Learnt from the paper and the authors' code (`rmst/rlrd`:
//! `dcac.py`, `dcac_models.py`, `memory.py`, `wrappers_rd.py`); written anew.
//!
//! ```toml
//! [encoder]
//! type = "identity"      # dcac builds its input from the information state itself
//! [agent]
//! type = "dcac"          # every field has RLRD's default; see DcacSpec
//! ```
//!
//! # The delays in deer's terms
//!
//! RLRD's environments delay both observations and actions: an observation is captured
//! `α` steps before it arrives, and the action that produced it was chosen `β` steps before
//! it was captured (`β ≥ 1` always: RLRD's wrapper applies every action one step after it
//! is chosen, its "+1 constant action delay"). deer's RDDMDP (the DEER paper's §3) delays
//! observations only and applies each action at once. At env time `t` the agent holds
//! `i_t = (s_j, a_{t−z}, …, a_{t−1})`: the state of time `j = state_time`, its age
//! `g = t − j ≥ z` (equal unless drops hit the cap), and the `z` actions since. So:
//!
//! * RLRD's observation delay `α` is `g`; its action delay is 0 here, and the action that
//!   produced `s_j` is `a_{j−1}`, of age `g + 1` (RLRD's `α + β` with `β = 1`: deer's
//!   process is RLRD's with a constant, immediate action delay).
//! * RLRD's action buffer of `K` actions is the information state's actions, newest first,
//!   zero-padded to `K = d_I + d_M` (the delay model's bound, `AgentContext::max_delay`).
//!   The input is `s_j ⊕ a_{t−1} ⊕ … ⊕ a_{t−z} ⊕ 0 … ⊕ onehot(z)` over `0..=K`
//!   ([`replay::features`]). RLRD also feeds a one-hot of its action delay, constant here,
//!   so it is left out. Everything comes from [`deer_core::InfoState`] (`state`,
//!   `actions`, `time`, `state_time`); no side channel.
//! * deer's delayed reward of the step taken on `i_t` is `r_j` (the reward of `s_j`'s own
//!   step, of action `a_j`, repeated while drops keep `s_j` held). It changes with a
//!   resampled action only if `a_j` was resampled.
//!
//! # The update
//!
//! A sub-trajectory `x_0, …, x_L` (`L ≤ K` transitions of one episode; RLRD's are always
//! `K`, and so never include an episode's last `K − 1` steps; ours stop at the episode's
//! end). Partial trajectory resampling: `ã_0 ~ π(·|x_0)`; `x̃_i` is `x_i` with its newest
//! `i` actions (those taken inside the window) replaced by `ã_{i−1}, …, ã_0`, and
//! `ã_i ~ π(·|x̃_i)` (reparameterised). The backup stops before anything a resampled action
//! changed ([`loss::backup_lengths`]): with ages `g_i` of the inputs, `n` is the largest
//! `n ≤ L − 1` with `g_i ≥ i + 1` for every `i ≤ n` (the reward of step `i` is `r_{j_i}`,
//! `j_i = t_0 + i − g_i`, unchanged iff `j_i < t_0`) and `g_{n+1} ≥ n + 1` (the
//! bootstrap input's state unchanged iff `j_{n+1} ≤ t_0`). Under a constant delay `d`,
//! `n = d − 1`: `d` rewards, as RLRD's `K − 1` with its extra action step.
//!
//! ```text
//! y      = Σ_{i≤n} γ^i (reward_scale · r_i − entropy_scale · log π(ã_i|x̃_i))
//!          + γ^{n+1} (1 − done) min(V̄_1, V̄_2)(x̃_{n+1})          (no gradient)
//! critic = Σ_c mean (V_c(x_0) − y)²
//! actor  = −mean [Σ_{i≤n} γ^i (−entropy_scale · log π(ã_i|x̃_i)) + γ^{n+1} (1 − done) min(V_1, V_2)(x̃_{n+1})]
//!          (the critics' weights frozen; gradients reach the actor through every ã)
//! loss   = actor_weight · actor + (1 − actor_weight) · critic, one Adam step, then
//!          Polyak averaging of the target critics
//! ```
//!
//! `done` is a termination at the bootstrap input itself. A row's sums stop at its own
//! `n`: RLRD's loop, which runs to the batch's largest `n`, gives a row of smaller `n` the
//! terms of step `n + 1` as well (it matters only under random delays); ours does not, and
//! `loss`'s tests check a batch of mixed `n` by hand.

pub mod bench;
mod checkpoint;
pub mod loss;
pub mod networks;
pub mod replay;

/// [`replay`]'s path before "memory" was kept for RAM estimates (CHANGELOG.md);
/// `TrajectoryMemory` is [`replay::TrajectoryReplay`].
#[deprecated(since = "0.1.0", note = "renamed `dcac::replay`, `TrajectoryReplay`")]
pub mod memory {
    pub use super::replay::*;
    /// The replay's name before.
    pub type TrajectoryMemory = super::replay::TrajectoryReplay;
}

use std::path::Path;

use burn::module::Module;
use deer_core::{
    ActMode, Agent, AgentContext, AgentSpec, Error, InfoState, MemoryEstimate, Metrics, Result,
    Transition, bounds,
};
use deer_nn::autodiff::{Adam, matrix, params, plain_device, train_device, values};
use deer_nn::noise::{self, SeededRng};
use deer_nn::{AdamSettings, MlpConfig, burn};
use serde::{Deserialize, Serialize};

use crate::action_units::ActionUnits;
use crate::off_policy::OffPolicyFields;
use loss::{InputShape, LossSettings, backup_lengths, losses};
use networks::{Critics, DcacNets};
use replay::{TrajectoryReplay, WindowBatch, features};

/// The `[agent]` table of `dcac`. The defaults are RLRD's (`rlrd/sac.py`'s `Agent`,
/// `rlrd/dcac.py`'s `Agent`, and the DC/AC run specs of `rlrd/__init__.py` and the README).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DcacSpec {
    /// Hidden widths of the actor's trunk and of each critic (RLRD `Mlp.hidden_units`:
    /// `[256, 256]`).
    pub hidden: Vec<usize>,
    /// Replay capacity in transitions (RLRD `memory_size`: 1e6).
    pub buffer_size: usize,
    /// Discount γ (RLRD `discount`: 0.99).
    pub gamma: f64,
    /// Polyak factor of the target critics (RLRD `target_update`: 0.005).
    pub tau: f64,
    /// Sub-trajectories per update (RLRD's DC/AC runs: 128; `sac.py`'s generic default is
    /// 256).
    pub batch_size: usize,
    /// Transitions stored before the first update (RLRD `start_training`: 10 000; RLRD
    /// acts with the untrained policy until then, deer's trainer uniformly at random for
    /// its `warmup_steps`).
    pub learning_starts: usize,
    /// Adam's learning rate, one optimiser for the actor and both critics (RLRD `lr`:
    /// 3e-4).
    pub learning_rate: f64,
    /// The factor of every reward in the target (RLRD `reward_scale`: 5). Unusual for SAC
    /// (which tunes α); kept, this being the baseline as published.
    pub reward_scale: f64,
    /// The factor of every `−log π` term, a fixed temperature (RLRD `entropy_scale`: 1;
    /// no automatic tuning).
    pub entropy_scale: f64,
    /// The actor loss's weight in the one loss; the critics' is `1 − actor_weight` (RLRD
    /// `loss_alpha`: 0.2). Under Adam, which normalises per parameter, this changes little.
    pub actor_weight: f64,
    /// Adam's β₁, β₂, ε (PyTorch's defaults, as RLRD).
    pub adam: AdamSettings,
}

impl Default for DcacSpec {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
            buffer_size: 1_000_000,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 128,
            learning_starts: 10_000,
            learning_rate: 3e-4,
            reward_scale: 5.0,
            entropy_scale: 1.0,
            actor_weight: 0.2,
            adam: AdamSettings::default(),
        }
    }
}

impl DcacSpec {
    fn settings(&self) -> LossSettings {
        LossSettings {
            gamma: self.gamma,
            reward_scale: self.reward_scale,
            entropy_scale: self.entropy_scale,
            actor_weight: self.actor_weight,
        }
    }
}

#[typetag::serde(name = "dcac")]
impl AgentSpec for DcacSpec {
    fn validate(&self) -> Result<()> {
        let field = |name: &str| format!("dcac: {name}");
        OffPolicyFields {
            agent: "dcac",
            hidden: &self.hidden,
            buffer_size: self.buffer_size,
            batch_size: self.batch_size,
            learning_starts: self.learning_starts,
            starts_after_more: false,
            gamma: self.gamma,
            tau: self.tau,
            adam: self.adam,
        }
        .validate()?;
        bounds::probability(&field("actor_weight"), self.actor_weight)?;
        bounds::learning_rate(&field("learning_rate"), self.learning_rate)?;
        for (name, v) in [
            ("reward_scale", self.reward_scale),
            ("entropy_scale", self.entropy_scale),
        ] {
            bounds::real(
                &field(name),
                v,
                std::ops::Bound::Included(0.0),
                std::ops::Bound::Included(1e6),
            )?;
        }
        Ok(())
    }

    fn memory(&self, ctx: &AgentContext) -> MemoryEstimate {
        let f = replay::feature_dim(ctx.obs_dim, ctx.action_space.dim(), ctx.max_delay) as u128;
        let a = ctx.action_space.dim() as u128;
        let layers = |input: u128, output: u128| {
            let size = |n: u128| usize::try_from(n).unwrap_or(usize::MAX);
            MlpConfig::new(size(input), &self.hidden, size(output)).parameter_count()
        };
        let params = layers(f, 2 * a) + 2 * layers(f, 1);
        MemoryEstimate::new()
            .bytes(
                "the replay (dcac: buffer_size)",
                u64::try_from((self.buffer_size as u128).saturating_mul(2 * f * 4 + 4 + 16 + 2))
                    .unwrap_or(u64::MAX),
            )
            // Weights, targets, gradients and Adam's two moments.
            .floats("the networks (dcac: hidden)", params.saturating_mul(5))
            // Each update's windows, and the activations autodiff keeps for the K + 1
            // resampled steps (actor and both critics on each).
            .floats(
                "the update's windows and activations (dcac: batch_size, hidden)",
                (self.batch_size as u128)
                    .saturating_mul(ctx.max_delay as u128 + 2)
                    .saturating_mul(
                        2 * f + 4 * a + 4 * self.hidden.iter().map(|&h| h as u128).sum::<u128>(),
                    ),
            )
    }

    fn build(&self, ctx: &AgentContext) -> Result<Box<dyn Agent>> {
        self.validate()?;
        Ok(Box::new(Dcac::new(self.clone(), ctx)?))
    }
}

deer_core::register_plugin!(
    Agent,
    "dcac",
    "RLRD's DC/AC (Bouteiller et al. 2021): partial trajectory resampling, state-value critics, RLRD's defaults; over the `identity` encoder"
);

/// The DC/AC agent.
pub struct Dcac {
    spec: DcacSpec,
    nets: DcacNets,
    targets: Critics,
    adam: Adam,
    replay: TrajectoryReplay,
    batch: WindowBatch,
    rng: SeededRng,
    shape: InputShape,
    /// Env actions ↔ the policy's `[−1, 1]`.
    units: ActionUnits,
    input: Vec<f32>,
    next_input: Vec<f32>,
}

/// The figures of one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DcacLosses {
    /// The critics' loss.
    pub critic: f32,
    /// The actor's loss.
    pub actor: f32,
    /// The mean value target.
    pub target: f32,
    /// The mean backup length `n + 1` (transitions summed).
    pub backup: f32,
}

impl Dcac {
    /// A fresh agent for `ctx` (the `identity` encoder: `ctx.obs_dim` is the state's
    /// size), its networks drawn from `ctx.seed` (actor, `V_1`, `V_2`; the targets start
    /// as copies).
    pub fn new(spec: DcacSpec, ctx: &AgentContext) -> Result<Self> {
        let (s, a, k) = (ctx.obs_dim, ctx.action_space.dim(), ctx.max_delay);
        if s == 0 || a == 0 {
            return Err(Error::spec(
                "dcac: needs a non-empty state and action space",
            ));
        }
        if k == 0 {
            return Err(Error::spec(
                "dcac: the delay model never delays (max_delay 0); DC/AC corrects for delays \
                 of at least one step (use sac undelayed)",
            ));
        }
        let units = ActionUnits::of_space("dcac", &ctx.action_space)?;
        let shape = InputShape {
            state_dim: s,
            action_dim: a,
            slots: k,
        };
        let mut rng = noise::seeded(ctx.seed);
        let nets = DcacNets::init(shape.width(), a, &spec.hidden, &mut rng, &train_device());
        Ok(Self {
            targets: nets.critics.valid(),
            nets,
            adam: Adam::new(spec.adam),
            replay: TrajectoryReplay::new(spec.buffer_size, shape.width(), k)?,
            batch: WindowBatch::default(),
            rng,
            shape,
            units,
            input: Vec::new(),
            next_input: Vec::new(),
            spec,
        })
    }

    /// The networks and the target critics, for tests and tools.
    pub fn networks(&self) -> (&DcacNets, &Critics) {
        (&self.nets, &self.targets)
    }

    /// Sets the networks (the target critics become copies).
    pub fn set_networks(&mut self, nets: DcacNets) {
        self.targets = nets.critics.valid();
        self.nets = nets;
    }

    /// The input shape.
    pub fn input_shape(&self) -> InputShape {
        self.shape
    }

    fn check_info(&self, info: &InfoState) -> Result<()> {
        if info.state.len() != self.shape.state_dim || info.action_dim != self.shape.action_dim {
            return Err(Error::Space(format!(
                "dcac: built for {}-d states and {}-d actions, got a {}-d state and {}-d \
                 actions (dcac encodes the information state itself: use [encoder] type = \
                 \"identity\")",
                self.shape.state_dim,
                self.shape.action_dim,
                info.state.len(),
                info.action_dim
            )));
        }
        Ok(())
    }

    /// One update on `batch` with the resampling noise `noise` (`[L, B, A]`): the loss,
    /// one Adam step, Polyak averaging of the target critics.
    ///
    /// # Errors
    /// If the batch holds an undelayed input, or a non-finite loss.
    pub fn update_on(&mut self, batch: &WindowBatch, noise: &[f32]) -> Result<DcacLosses> {
        let backups = backup_lengths(batch)?;
        let terms = losses(
            &self.nets,
            &self.targets,
            batch,
            &backups,
            noise,
            &self.shape,
            &self.spec.settings(),
        )?;
        let scalar = |t: burn::prelude::Tensor<1>| -> Result<f32> {
            Ok(values(t)?.first().copied().unwrap_or(f32::NAN))
        };
        let figures = DcacLosses {
            critic: scalar(terms.critic)?,
            actor: scalar(terms.actor)?,
            target: scalar(terms.target.mean())?,
            backup: backups.iter().map(|n| (n + 1) as f32).sum::<f32>() / backups.len() as f32,
        };
        if !(figures.critic.is_finite() && figures.actor.is_finite()) {
            return Err(Error::Other(format!(
                "dcac: the agent diverged (critic loss {}, actor loss {}); try a smaller \
                 learning_rate or reward_scale",
                figures.critic, figures.actor
            )));
        }
        let grads = terms.total.backward();
        self.nets = self
            .adam
            .step(self.nets.clone(), &grads, self.spec.learning_rate)?;
        self.targets = params::polyak(
            self.targets.clone(),
            &self.nets.critics.valid(),
            self.spec.tau as f32,
        )?;
        Ok(figures)
    }
}

impl Agent for Dcac {
    fn act(&mut self, _obs: &[f32], info: &InfoState, mode: ActMode) -> Result<Vec<f32>> {
        self.check_info(info)?;
        features(info, self.shape.slots, &self.units, &mut self.input);
        let device = plain_device();
        let x = matrix(self.input.clone(), 1, self.shape.width(), &device);
        let actor = self.nets.actor.valid();
        let squashed = match mode {
            // Evaluation draws no noise, so it leaves the RNG alone.
            ActMode::Deterministic => values(actor.mode(x))?,
            ActMode::Explore => {
                let eps = noise::standard_normal(&mut self.rng, self.shape.action_dim);
                let eps = matrix(eps, 1, self.shape.action_dim, &device);
                values(actor.sample(x, eps).action)?
            }
        };
        Ok(self.units.to_env(&squashed))
    }

    fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        self.check_info(t.info)?;
        self.check_info(t.next_info)?;
        let age = |i: &InfoState| i.time.saturating_sub(i.state_time);
        if age(t.info) == 0 || age(t.next_info) == 0 {
            return Err(Error::spec(
                "dcac: an undelayed information state (its state is the current one): DC/AC \
                 needs observation delays of at least one step (d_I >= 1)",
            ));
        }
        features(t.info, self.shape.slots, &self.units, &mut self.input);
        features(
            t.next_info,
            self.shape.slots,
            &self.units,
            &mut self.next_input,
        );
        self.replay.push(
            &self.input,
            age(t.info),
            t.reward as f32,
            &self.next_input,
            age(t.next_info),
            t.terminated,
            t.terminated || t.truncated,
        )
    }

    fn update(&mut self) -> Result<Metrics> {
        if self.replay.len() < self.spec.learning_starts.max(1) {
            return Ok(Metrics::new());
        }
        let mut batch = std::mem::take(&mut self.batch);
        self.replay.sample_into(
            self.spec.batch_size,
            self.shape.slots,
            &mut self.rng,
            &mut batch,
        )?;
        let noise = noise::standard_normal(
            &mut self.rng,
            batch.steps * batch.rows * self.shape.action_dim,
        );
        let figures = self.update_on(&batch, &noise);
        self.batch = batch;
        let figures = figures?;
        Ok(vec![
            ("losses/critic".to_string(), f64::from(figures.critic)),
            ("losses/actor".to_string(), f64::from(figures.actor)),
            ("losses/value_target".to_string(), f64::from(figures.target)),
            ("losses/backup_steps".to_string(), f64::from(figures.backup)),
        ])
    }

    fn save(&self, dir: &Path) -> Result<()> {
        checkpoint::save(self, dir)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        checkpoint::load(self, dir)
    }
}
