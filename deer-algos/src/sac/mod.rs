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
use deer_core::{AgentSpec, Error, InfoState, Result};
use deer_nn::{AdamSettings, ScalarAdam, SliceAdam};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use networks::{Actor, TwinCritic};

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
    fn validate(&self) -> Result<()> {
        let bad = |msg: String| Err(Error::spec(format!("sac: {msg}")));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(format!(
                "hidden = {:?} needs at least one non-zero width",
                self.hidden
            ));
        }
        if self.batch_size == 0 || self.buffer_size == 0 {
            return bad("batch_size and buffer_size must be at least 1".into());
        }
        if self.policy_frequency == 0 || self.target_network_frequency == 0 {
            return bad("policy_frequency and target_network_frequency must be at least 1".into());
        }
        for (name, v, lo, hi) in [("gamma", self.gamma, 0.0, 1.0), ("tau", self.tau, 0.0, 1.0)] {
            if !(lo..=hi).contains(&v) {
                return bad(format!("{name} = {v} must be in [{lo}, {hi}]"));
            }
        }
        for (name, v) in [("policy_lr", self.policy_lr), ("q_lr", self.q_lr)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} = {v} must be finite and non-negative"));
            }
        }
        let alpha_ok = self.alpha.is_finite() && self.alpha > 0.0;
        if !self.autotune && !alpha_ok {
            return bad(format!(
                "alpha = {} must be finite and positive (the agent keeps log α; for \
                 practically no entropy bonus use a tiny value such as 1e-8)",
                self.alpha
            ));
        }
        Ok(())
    }
}

#[typetag::serde(name = "sac")]
impl AgentSpec for SacSpec {
    fn build(&self, ctx: &AgentContext) -> Result<Box<dyn deer_core::Agent>> {
        Ok(Box::new(Sac::new(self.clone(), ctx)?))
    }
}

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
        if space
            .low()
            .iter()
            .chain(space.high())
            .any(|b| !b.is_finite())
        {
            return Err(Error::spec(
                "sac: the action space must be bounded (the actor squashes into it)",
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(ctx.seed);
        let actor = Actor::new(obs_dim, action_dim, &spec.hidden, &mut rng);
        let critic = TwinCritic::new(obs_dim, action_dim, &spec.hidden, &mut rng);
        let target = critic.clone();
        let adam = |net: &deer_nn::DenseMlp| SliceAdam::new(net.params().len());
        let scale = space
            .low()
            .iter()
            .zip(space.high())
            .map(|(l, h)| ((h - l) / 2.0) as f32)
            .collect();
        let bias = space
            .low()
            .iter()
            .zip(space.high())
            .map(|(l, h)| ((h + l) / 2.0) as f32)
            .collect();
        Ok(Self {
            actor_optim: adam(&actor.net),
            critic_optims: [adam(&critic.q[0]), adam(&critic.q[1])],
            actor,
            critic,
            target,
            log_alpha: if spec.autotune { 0.0 } else { spec.alpha.ln() },
            alpha_optim: ScalarAdam::default(),
            target_entropy: -(action_dim as f64),
            scale,
            bias,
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
