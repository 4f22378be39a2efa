//! Agent `td3`: TD3 (Fujimoto, van Hoof and Meger, 2018, "Addressing Function
//! Approximation Error in Actor-Critic Methods"), following CleanRL's
//! `td3_continuous_action.py` line for line, written on deer-nn's autodiff path: forward
//! passes on burn, `backward()`, deer-nn's Adam. No gradient is derived by hand.
//!
//! ```toml
//! [agent]
//! type = "td3"
//! learning_starts = 1000   # every field has CleanRL's default; see Td3Spec
//! ```
//!
//! One update (CleanRL's loop body after `learning_starts`):
//!
//! ```text
//! ã  = clip(μ'(s') + clip(σ̃ ε, −c, c) · scale, low, high)      target policy smoothing
//! y  = r + γ (1 − done) min(Q'_1(s', ã), Q'_2(s', ã))
//! critic: minimise MSE(Q_1(s, a), y) + MSE(Q_2(s, a), y)      one Adam over both
//! every policy_frequency updates:
//!   actor: minimise −mean Q_1(s, μ(s));  then Polyak: θ' ← τ θ + (1 − τ) θ'
//! ```
//!
//! The checkpoint (`save`/`load`) holds the six networks, both Adams, the replay buffer,
//! the RNG and the update count, so `deer resume` continues exactly.

use std::path::Path;

use burn::module::Module;
use burn::prelude::*;
use burn::tensor::activation::tanh;
use deer::algos::action_units::ActionUnits;
use deer::algos::off_policy::OffPolicyFields;
use deer::nn::autodiff::{Adam, Mlp, TwinQ, matrix, params, plain_device, train_device, values};
use deer::nn::burn;
use deer::nn::noise::{self, SeededRng};
use deer::nn::{AdamSettings, MlpConfig};
use deer::replay::{Batch, ReplayBuffer};
use deer::{
    ActMode, Agent, AgentContext, AgentSpec, Error, InfoState, MemoryEstimate, Metrics, Result,
    Transition, bounds,
};
use serde::{Deserialize, Serialize};

/// The `[agent]` table of `td3`. Every default is CleanRL's `td3_continuous_action.py`
/// (`Args`), which are the TD3 paper's but for the 256-wide layers and the batch of 256.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Spec {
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
    /// Transitions stored before the first update (CleanRL: 25e3). The trainer's
    /// `warmup_steps` decides separately how long actions are uniform random.
    pub learning_starts: usize,
    /// Learning rate of the actor and the critics (CleanRL `learning_rate`: 3e-4).
    pub learning_rate: f64,
    /// Target policy noise σ̃, in units of the action scale (CleanRL `policy_noise`: 0.2).
    pub policy_noise: f64,
    /// The target noise's clip c (CleanRL `noise_clip`: 0.5).
    pub noise_clip: f64,
    /// Exploration noise σ, in units of the action scale (CleanRL `exploration_noise`: 0.1).
    pub exploration_noise: f64,
    /// The actor and the targets update every this many updates (CleanRL: 2).
    pub policy_frequency: usize,
    /// Adam's β₁, β₂, ε (PyTorch's defaults, as CleanRL).
    pub adam: AdamSettings,
}

impl Default for Td3Spec {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
            buffer_size: 1_000_000,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            learning_starts: 25_000,
            learning_rate: 3e-4,
            policy_noise: 0.2,
            noise_clip: 0.5,
            exploration_noise: 0.1,
            policy_frequency: 2,
            adam: AdamSettings::default(),
        }
    }
}

#[typetag::serde(name = "td3")]
impl AgentSpec for Td3Spec {
    fn validate(&self) -> Result<()> {
        let field = |name: &str| format!("td3: {name}");
        // The fields every off-policy agent has, checked as deer's own agents check them.
        OffPolicyFields {
            agent: "td3",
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
        bounds::size(
            &field("policy_frequency"),
            self.policy_frequency,
            1,
            1 << 20,
        )?;
        bounds::learning_rate(&field("learning_rate"), self.learning_rate)?;
        for (name, v) in [
            ("policy_noise", self.policy_noise),
            ("noise_clip", self.noise_clip),
            ("exploration_noise", self.exploration_noise),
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
        let (o, a) = (ctx.obs_dim, ctx.action_space.dim());
        let layers = |input, output| MlpConfig::new(input, &self.hidden, output).parameter_count();
        let params = layers(o, a) + 2 * layers(o + a, 1);
        MemoryEstimate::new()
            .bytes(
                "the replay buffer (td3: buffer_size)",
                ReplayBuffer::bytes_for(self.buffer_size, o, a),
            )
            // Online, target, gradients and Adam's two moments.
            .floats("the networks (td3: hidden)", params.saturating_mul(5))
    }

    fn build(&self, ctx: &AgentContext) -> Result<Box<dyn Agent>> {
        self.validate()?;
        Ok(Box::new(Td3::new(self.clone(), ctx)?))
    }
}

deer::register_plugin!(
    Agent,
    "td3",
    "TD3 (Fujimoto et al. 2018), CleanRL's defaults, on deer-nn's autodiff path (plugin)"
);

/// The TD3 agent.
pub struct Td3 {
    spec: Td3Spec,
    actor: Mlp,
    actor_target: Mlp,
    critic: TwinQ,
    critic_target: TwinQ,
    actor_adam: Adam,
    critic_adam: Adam,
    buffer: ReplayBuffer,
    batch: Batch,
    rng: SeededRng,
    updates: u64,
    obs_dim: usize,
    action_dim: usize,
    /// `(high − low) / 2` and `(high + low) / 2` per action dimension.
    scale: Vec<f32>,
    bias: Vec<f32>,
    low: Vec<f32>,
    high: Vec<f32>,
}

/// The per-step figures of one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Losses {
    /// `MSE(Q_1, y)`.
    pub qf1: f32,
    /// `MSE(Q_2, y)`.
    pub qf2: f32,
    /// `−mean Q_1(s, μ(s))`, on the updates that step the actor.
    pub actor: Option<f32>,
}

impl Td3 {
    /// A fresh agent for `ctx`, its networks drawn from `ctx.seed` (actor, then `Q_1`,
    /// `Q_2`; the targets start as copies, as in CleanRL).
    pub fn new(spec: Td3Spec, ctx: &AgentContext) -> Result<Self> {
        let (o, a) = (ctx.obs_dim, ctx.action_space.dim());
        if o == 0 || a == 0 {
            return Err(Error::spec(
                "td3: needs a non-empty observation and action space",
            ));
        }
        let space = &ctx.action_space;
        // A bounded box with low < high, or a clear error (the actor squashes into it).
        let units = ActionUnits::of_space("td3", space)?;
        let mut rng = noise::seeded(ctx.seed);
        let device = train_device();
        let mlp = |input, output, rng: &mut SeededRng| {
            let config = MlpConfig {
                input,
                hidden: spec.hidden.clone(),
                output,
            };
            Mlp::init(&config, rng, &device)
        };
        let actor = mlp(o, a, &mut rng);
        let critic = TwinQ {
            q1: mlp(o + a, 1, &mut rng),
            q2: mlp(o + a, 1, &mut rng),
        };

        let half = |f: fn(f64, f64) -> f64| -> Vec<f32> {
            space
                .low()
                .iter()
                .zip(space.high())
                .map(|(&l, &h)| f(l, h) as f32)
                .collect()
        };
        Ok(Self {
            actor_target: actor.clone(),
            critic_target: critic.clone(),
            actor,
            critic,
            actor_adam: Adam::new(spec.adam),
            critic_adam: Adam::new(spec.adam),
            buffer: ReplayBuffer::new(spec.buffer_size, o, a)?,
            batch: Batch::default(),
            rng,
            updates: 0,
            obs_dim: o,
            action_dim: a,
            scale: units.scale,
            bias: units.bias,
            low: half(|l, _| l),
            high: half(|_, h| h),
            spec,
        })
    }

    /// A `[rows, action_dim]` tensor repeating one value per action dimension.
    fn per_action(&self, v: &[f32], rows: usize, device: &Device) -> Tensor<2> {
        matrix(v.repeat(rows), rows, self.action_dim, device)
    }

    /// `μ(s) = tanh(actor(s)) · scale + bias`.
    fn policy(&self, actor: &Mlp, obs: Tensor<2>, device: &Device) -> Tensor<2> {
        let rows = obs.dims()[0];
        tanh(actor.forward(obs)) * self.per_action(&self.scale, rows, device)
            + self.per_action(&self.bias, rows, device)
    }

    /// The critics' losses `(MSE(Q_1, y), MSE(Q_2, y))` on `batch`, `y` made with the
    /// target-smoothing noise `noise` (`[n, A]`, standard normal) and no autodiff.
    pub fn critic_losses(&self, batch: &Batch, noise: &[f32]) -> Result<(Tensor<1>, Tensor<1>)> {
        let (n, o, a) = (batch.rewards.len(), self.obs_dim, self.action_dim);
        let plain = plain_device();
        let next_obs = matrix(batch.next_obs.clone(), n, o, &plain);
        let (sigma, clip) = (self.spec.policy_noise as f32, self.spec.noise_clip as f32);
        let smoothing = matrix(noise.to_vec(), n, a, &plain)
            .mul_scalar(sigma)
            .clamp(-clip, clip)
            * self.per_action(&self.scale, n, &plain);
        // Clipped to each dimension's own bounds (CleanRL takes the first dimension's for
        // all, the same thing for the uniform bounds of its benchmarks).
        let next_action = (self.policy(&self.actor_target.valid(), next_obs.clone(), &plain)
            + smoothing)
            .max_pair(self.per_action(&self.low, n, &plain))
            .min_pair(self.per_action(&self.high, n, &plain));
        let (t1, t2) = self.critic_target.valid().both(next_obs, next_action);
        let not_done: Vec<f32> = batch.terminated.iter().map(|d| 1.0 - d).collect();
        let y = matrix(batch.rewards.clone(), n, 1, &plain)
            + matrix(not_done, n, 1, &plain) * t1.min_pair(t2).mul_scalar(self.spec.gamma as f32);
        let train = train_device();
        let y = matrix(values(y)?, n, 1, &train);
        let obs = matrix(batch.obs.clone(), n, o, &train);
        let (q1, q2) = self
            .critic
            .both(obs, matrix(batch.actions.clone(), n, a, &train));
        Ok(((q1 - y.clone()).square().mean(), (q2 - y).square().mean()))
    }

    /// The actor's loss `−mean Q_1(s, μ(s))` on the observations `obs` (`[n, O]`).
    pub fn actor_loss(&self, obs: &[f32]) -> Tensor<1> {
        let train = train_device();
        let obs = matrix(obs.to_vec(), obs.len() / self.obs_dim, self.obs_dim, &train);
        let action = self.policy(&self.actor, obs.clone(), &train);
        self.critic
            .q1
            .forward(Tensor::cat(vec![obs, action], 1))
            .mean()
            .neg()
    }

    /// One update on `batch` with the target-smoothing noise `noise`: the critic step,
    /// then, when `policy_step`, the actor step on the stepped `Q_1` and Polyak averaging
    /// of every target.
    pub fn update_on(&mut self, batch: &Batch, noise: &[f32], policy_step: bool) -> Result<Losses> {
        let lr = self.spec.learning_rate;
        let scalar = |t: Tensor<1>| -> Result<f32> { Ok(values(t)?[0]) };
        let (qf1, qf2) = self.critic_losses(batch, noise)?;
        let grads = (qf1.clone() + qf2.clone()).backward();
        self.critic = self.critic_adam.step(self.critic.clone(), &grads, lr)?;
        let mut losses = Losses {
            qf1: scalar(qf1)?,
            qf2: scalar(qf2)?,
            actor: None,
        };
        if policy_step {
            let loss = self.actor_loss(&batch.obs);
            let grads = loss.clone().backward();
            self.actor = self.actor_adam.step(self.actor.clone(), &grads, lr)?;
            let tau = self.spec.tau as f32;
            self.actor_target = params::polyak(self.actor_target.clone(), &self.actor, tau)?;
            self.critic_target = params::polyak(self.critic_target.clone(), &self.critic, tau)?;
            losses.actor = Some(scalar(loss)?);
        }
        Ok(losses)
    }

    /// The networks, for tests and tools: actor, critics, their targets.
    pub fn networks(&self) -> (&Mlp, &TwinQ, &Mlp, &TwinQ) {
        (
            &self.actor,
            &self.critic,
            &self.actor_target,
            &self.critic_target,
        )
    }

    /// Sets the networks (the targets become copies, as at the start of training).
    pub fn set_networks(&mut self, actor: Mlp, critic: TwinQ) {
        self.actor_target = actor.clone();
        self.critic_target = critic.clone();
        (self.actor, self.critic) = (actor, critic);
    }
}

/// What `td3_state.json` holds beside the weight files.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct State {
    rng: SeededRng,
    updates: u64,
}

/// The `format` tag of the plugin's weight files.
const WEIGHTS: &str = "deer-plugin-td3-v1";

impl Agent for Td3 {
    fn act(&mut self, obs: &[f32], _info: &InfoState, mode: ActMode) -> Result<Vec<f32>> {
        if obs.len() != self.obs_dim {
            return Err(Error::Space(format!(
                "td3: an observation of {} features, built for {}",
                obs.len(),
                self.obs_dim
            )));
        }
        let device = plain_device();
        let mean = values(self.policy(
            &self.actor.valid(),
            matrix(obs.to_vec(), 1, obs.len(), &device),
            &device,
        ))?;
        Ok(match mode {
            // Evaluation draws no noise, so it leaves the RNG alone.
            ActMode::Deterministic => mean,
            ActMode::Explore => {
                let std: Vec<f32> = self
                    .scale
                    .iter()
                    .map(|s| s * self.spec.exploration_noise as f32)
                    .collect();
                let noisy = noise::gaussian(&mut self.rng, &mean, &std);
                noisy
                    .iter()
                    .enumerate()
                    .map(|(i, x)| x.clamp(self.low[i], self.high[i]))
                    .collect()
            }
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
        let mut batch = std::mem::take(&mut self.batch);
        self.buffer
            .sample_into(self.spec.batch_size, &mut self.rng, &mut batch)?;
        let noise = noise::standard_normal(&mut self.rng, self.spec.batch_size * self.action_dim);
        self.updates += 1;
        let policy_step = self
            .updates
            .is_multiple_of(self.spec.policy_frequency as u64);
        let losses = self.update_on(&batch, &noise, policy_step);
        self.batch = batch;
        let losses = losses?;
        if !(losses.qf1.is_finite() && losses.qf2.is_finite())
            || losses.actor.is_some_and(|a| !a.is_finite())
        {
            return Err(Error::Other(format!(
                "td3: the agent diverged (losses qf1 {}, qf2 {}, actor {:?}); try smaller \
                 learning rates",
                losses.qf1, losses.qf2, losses.actor
            )));
        }
        let mut metrics = vec![
            ("losses/qf1".to_string(), f64::from(losses.qf1)),
            ("losses/qf2".to_string(), f64::from(losses.qf2)),
        ];
        if let Some(actor) = losses.actor {
            metrics.push(("losses/actor".to_string(), f64::from(actor)));
        }
        Ok(metrics)
    }

    fn save(&self, dir: &Path) -> Result<()> {
        params::save(&self.actor, &dir.join("actor.safetensors"), WEIGHTS)?;
        params::save(
            &self.actor_target,
            &dir.join("actor_target.safetensors"),
            WEIGHTS,
        )?;
        params::save(&self.critic, &dir.join("critic.safetensors"), WEIGHTS)?;
        params::save(
            &self.critic_target,
            &dir.join("critic_target.safetensors"),
            WEIGHTS,
        )?;
        self.actor_adam.save(&dir.join("actor_adam.safetensors"))?;
        self.critic_adam
            .save(&dir.join("critic_adam.safetensors"))?;
        self.buffer.save(&dir.join("replay.safetensors"))?;
        let state = State {
            rng: self.rng.clone(),
            updates: self.updates,
        };
        deer::state_file::write(&dir.join("td3_state.json"), &state)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        // Everything is read before anything is replaced.
        let state: State = deer::state_file::read(&dir.join("td3_state.json"))?;
        let actor = params::load(self.actor.clone(), &dir.join("actor.safetensors"), WEIGHTS)?;
        let actor_target = params::load(
            self.actor.clone(),
            &dir.join("actor_target.safetensors"),
            WEIGHTS,
        )?;
        let critic = params::load(
            self.critic.clone(),
            &dir.join("critic.safetensors"),
            WEIGHTS,
        )?;
        let critic_target = params::load(
            self.critic.clone(),
            &dir.join("critic_target.safetensors"),
            WEIGHTS,
        )?;
        let (mut actor_adam, mut critic_adam) =
            (Adam::new(self.spec.adam), Adam::new(self.spec.adam));
        actor_adam.load(&dir.join("actor_adam.safetensors"))?;
        critic_adam.load(&dir.join("critic_adam.safetensors"))?;
        let buffer = ReplayBuffer::load(
            &dir.join("replay.safetensors"),
            self.spec.buffer_size,
            self.obs_dim,
            self.action_dim,
        )?;
        (
            self.actor,
            self.actor_target,
            self.critic,
            self.critic_target,
        ) = (actor, actor_target, critic, critic_target);
        (self.actor_adam, self.critic_adam, self.buffer) = (actor_adam, critic_adam, buffer);
        (self.rng, self.updates) = (state.rng, state.updates);
        Ok(())
    }
}
