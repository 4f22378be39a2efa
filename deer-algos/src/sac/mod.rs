//! `sac`: Soft Actor-Critic (Haarnoja et al. 2018) as in CleanRL's `sac_continuous_action.py`.
//!
//! Twin critics with Polyak-averaged targets, a tanh-squashed Gaussian actor with the
//! log-probability correction, automatic entropy tuning (target `-|A|`) or a fixed α, a
//! delayed policy update (`policy_frequency`, repeated to compensate, as CleanRL does) and
//! `learning_starts`. A truncated episode bootstraps from its last observation; a terminated
//! one does not. SACAS is this agent over the `augmented` encoder: just a spec.

pub mod bench;
mod checkpoint;
pub mod networks;
pub mod update;

use std::path::Path;

use deer_core::agent::{ActMode, Agent, AgentContext, Metrics, Transition};
use deer_core::replay::{Batch, ReplayBuffer};
use std::ops::Bound::{Excluded, Unbounded};

use deer_core::{AgentSpec, Error, InfoState, MemoryEstimate, Result, bounds};
use deer_nn::{AdamSettings, MlpConfig, ScalarAdam, SliceAdam};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use networks::{Actor, TwinCritic};

use crate::action_units::ActionUnits;
use crate::off_policy::OffPolicyFields;

/// SAC's hyperparameters. Defaults are CleanRL's `sac_continuous_action.py` (v1.0) unless a
/// field says otherwise.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacSpec {
    /// Hidden layer widths of the actor and of each critic (CleanRL: `[256, 256]`).
    pub hidden: Vec<usize>,
    /// Replay buffer capacity (CleanRL `buffer_size`: 1e6).
    pub buffer_size: usize,
    /// Discount γ (CleanRL: 0.99).
    pub gamma: f64,
    /// Target smoothing τ (CleanRL: 0.005).
    pub tau: f64,
    /// Minibatch size (CleanRL: 256).
    pub batch_size: usize,
    /// Transitions stored before the first update (CleanRL: 5e3). The trainer's
    /// `warmup_steps` decides separately how long actions are uniform random.
    pub learning_starts: usize,
    /// Actor learning rate (CleanRL `policy_lr`: 3e-4).
    pub policy_lr: f64,
    /// Critic learning rate, also α's (CleanRL `q_lr`: 1e-3).
    pub q_lr: f64,
    /// Actor (and α) updates every this many updates, then this many at once (CleanRL: 2).
    pub policy_frequency: usize,
    /// Target update every this many updates (CleanRL: 1).
    pub target_network_frequency: usize,
    /// The entropy coefficient α when `autotune` is off (CleanRL: 0.2). With `autotune`, α
    /// starts at 1 (`log α = 0`), as in CleanRL, and this field is unused.
    pub alpha: f64,
    /// Tune α towards the target entropy `-|A|` (CleanRL: true).
    pub autotune: bool,
    /// Adam's β₁, β₂, ε (PyTorch's defaults, as CleanRL).
    pub adam: AdamSettings,
}

impl Default for SacSpec {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
            buffer_size: 1_000_000,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            learning_starts: 5_000,
            policy_lr: 3e-4,
            q_lr: 1e-3,
            policy_frequency: 2,
            target_network_frequency: 1,
            alpha: 0.2,
            autotune: true,
            adam: AdamSettings::default(),
        }
    }
}

impl SacSpec {
    /// The parameters of the actor and of one critic for `obs_dim` inputs and
    /// `action_dim` actions (the actor has a mean and a log-std head).
    fn parameter_counts(&self, obs_dim: usize, action_dim: usize) -> (u128, u128) {
        let mlp = |inputs, outputs| MlpConfig::new(inputs, &self.hidden, outputs).parameter_count();
        (mlp(obs_dim, 2 * action_dim), mlp(obs_dim + action_dim, 1))
    }
}

#[typetag::serde(name = "sac")]
impl AgentSpec for SacSpec {
    fn validate(&self) -> Result<()> {
        let field = |name: &str| format!("sac: {name}");
        OffPolicyFields {
            agent: "sac",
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
        for (name, v) in [
            ("policy_frequency", self.policy_frequency),
            ("target_network_frequency", self.target_network_frequency),
        ] {
            bounds::size(&field(name), v, 1, MAX_FREQUENCY)?;
        }
        bounds::learning_rate(&field("policy_lr"), self.policy_lr)?;
        bounds::learning_rate(&field("q_lr"), self.q_lr)?;
        if !self.autotune {
            bounds::real(&field("alpha"), self.alpha, Excluded(0.0), Unbounded).map_err(|e| {
                Error::spec(format!(
                    "{e} (the agent keeps log α; for practically no entropy bonus use a \
                     tiny value such as 1e-8)"
                ))
            })?;
        }
        Ok(())
    }

    fn memory(&self, ctx: &AgentContext) -> MemoryEstimate {
        let (o, a) = (ctx.obs_dim as u128, ctx.action_space.dim() as u128);
        let (actor, critic) = self.parameter_counts(ctx.obs_dim, ctx.action_space.dim());
        let widest = self.hidden.iter().map(|&h| h as u128).sum::<u128>() + o + a;
        MemoryEstimate::new()
            .bytes(
                "the replay buffer (sac: buffer_size)",
                ReplayBuffer::bytes_for(self.buffer_size, ctx.obs_dim, ctx.action_space.dim()),
            )
            // Weights, gradients and Adam's two moments; the target critics.
            .floats(
                "the networks (sac: hidden)",
                4 * (actor + 2 * critic) + 2 * critic,
            )
            // A batch and every layer's activations and gradients in the update.
            .floats(
                "the update's batch (sac: batch_size)",
                (self.batch_size as u128).saturating_mul(8 * widest),
            )
    }

    fn build(&self, ctx: &AgentContext) -> Result<Box<dyn deer_core::Agent>> {
        Ok(Box::new(Sac::new(self.clone(), ctx)?))
    }
}

/// The most updates between policy (or target) updates.
const MAX_FREQUENCY: usize = 1 << 20;

deer_core::register_plugin!(
    Agent,
    "sac",
    "Soft Actor-Critic (CleanRL's defaults): twin critics, tanh-Gaussian actor, tuned entropy"
);

/// The SAC agent.
pub struct Sac {
    spec: SacSpec,
    obs_dim: usize,
    action_dim: usize,
    actor: Actor,
    critic: TwinCritic,
    /// The Polyak-averaged target critics.
    target: TwinCritic,
    actor_optim: SliceAdam,
    /// One Adam per critic (per-parameter states, so the same as CleanRL's one optimizer
    /// over both), so the two critic steps can run in parallel.
    critic_optims: [SliceAdam; 2],
    log_alpha: f64,
    alpha_optim: ScalarAdam,
    target_entropy: f64,
    scale: Vec<f32>,
    bias: Vec<f32>,
    buffer: ReplayBuffer,
    batch: Batch,
    /// The update's and acting's buffers.
    work: update::Workspace,
    rng: ChaCha8Rng,
    updates: u64,
    /// The last actor and α losses (logged with every update, as CleanRL logs its last).
    last_actor_losses: Option<(f32, Option<f32>)>,
}

impl std::fmt::Debug for Sac {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sac")
            .field("spec", &self.spec)
            .field("updates", &self.updates)
            .finish_non_exhaustive()
    }
}

impl Sac {
    /// A fresh agent for `ctx`, initialised from its seed.
    pub fn new(spec: SacSpec, ctx: &AgentContext) -> Result<Self> {
        spec.validate()?;
        let obs_dim = ctx.obs_dim;
        let space = &ctx.action_space;
        let action_dim = space.dim();
        if obs_dim == 0 || action_dim == 0 {
            return Err(Error::spec(format!(
                "sac: needs at least one input and one action value, but the encoder gives \
                 {obs_dim} values and the action space has {action_dim} (an env with an empty \
                 observation or action space?)"
            )));
        }
        let units = ActionUnits::of_space("sac", space)?;
        let mut rng = ChaCha8Rng::seed_from_u64(ctx.seed);
        let actor = Actor::new(obs_dim, action_dim, &spec.hidden, &mut rng);
        let critic = TwinCritic::new(obs_dim, action_dim, &spec.hidden, &mut rng);
        let target = critic.clone();
        let adam = |net: &deer_nn::DenseMlp| SliceAdam::new(net.params().len());
        Ok(Self {
            actor_optim: adam(&actor.net),
            critic_optims: [adam(&critic.q[0]), adam(&critic.q[1])],
            actor,
            critic,
            target,
            log_alpha: if spec.autotune { 0.0 } else { spec.alpha.ln() },
            alpha_optim: ScalarAdam::default(),
            target_entropy: -(action_dim as f64),
            scale: units.scale,
            bias: units.bias,
            buffer: ReplayBuffer::new(spec.buffer_size, obs_dim, action_dim)?,
            batch: Batch::default(),
            work: update::Workspace::default(),
            rng,
            updates: 0,
            last_actor_losses: None,
            obs_dim,
            action_dim,
            spec,
        })
    }

    /// The actor.
    pub fn actor(&self) -> &Actor {
        &self.actor
    }

    /// The actor, mutably (e.g. to set its weights).
    pub fn actor_mut(&mut self) -> &mut Actor {
        &mut self.actor
    }

    /// The critics.
    pub fn critic(&self) -> &TwinCritic {
        &self.critic
    }

    /// The critics, mutably.
    pub fn critic_mut(&mut self) -> &mut TwinCritic {
        &mut self.critic
    }

    /// The target critics.
    pub fn target(&self) -> &TwinCritic {
        &self.target
    }

    /// Makes the targets equal to the critics (after the critics' weights were set from
    /// outside, e.g. loaded).
    pub fn sync_copies(&mut self) {
        self.target = self.critic.clone();
    }

    /// The current entropy coefficient α.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.exp()
    }

    /// `[rows, action_dim]` standard-normal noise from the agent's RNG.
    pub(crate) fn noise(&mut self, rows: usize) -> Vec<f32> {
        (0..rows * self.action_dim)
            .map(|_| StandardNormal.sample(&mut self.rng))
            .collect()
    }
}

impl Agent for Sac {
    fn act(&mut self, obs: &[f32], _info: &InfoState, mode: ActMode) -> Result<Vec<f32>> {
        if obs.len() != self.obs_dim {
            return Err(Error::Space(format!(
                "sac: an observation of {} features, built for {}",
                obs.len(),
                self.obs_dim
            )));
        }
        // The deterministic action draws no noise, so evaluations leave the RNG alone.
        let eps = match mode {
            ActMode::Explore => self.noise(1),
            ActMode::Deterministic => vec![0.0; self.action_dim],
        };
        let pass = &mut self.work.act_pass;
        self.actor
            .sample(obs, 1, &eps, &self.scale, &self.bias, pass);
        Ok(match mode {
            ActMode::Explore => pass.action.clone(),
            ActMode::Deterministic => pass.mean_action.clone(),
        })
    }

    fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        self.buffer.push(
            t.obs,
            t.action,
            t.reward as f32,
            t.next_obs,
            t.terminated,
            t.truncated,
        )
    }

    fn update(&mut self) -> Result<Metrics> {
        if self.buffer.len() < self.spec.learning_starts.max(1) {
            return Ok(Metrics::new());
        }
        update::update(self)
    }

    fn save(&self, dir: &Path) -> Result<()> {
        checkpoint::save(self, dir)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        checkpoint::load(self, dir)
    }
}
