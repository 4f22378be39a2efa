//! Agent `dats`: DATS, delay-aware model-based RL (Chen, Xu, Wang, Zhao, Liu, Zhao,
//! "Delay-aware model-based reinforcement learning for continuous control",
//! Neurocomputing 2021), on deer-nn's fast path. Learnt from the paper and the authors'
//! code (`baimingc/dambrl`, a TensorFlow fork of PETS: `dmbrl/config/default.py`,
//! `dmbrl/config/gym_*.py`, `dmbrl/controllers/MPC.py`, `dmbrl/misc/optimizers/cem.py`,
//! `dmbrl/modeling/models/BNN.py`, `dmbrl/misc/Agent.py`); written anew.
//!
//! ```toml
//! [encoder]
//! type = "identity"      # dats reads the information state itself
//! [agent]
//! type = "dats"          # every field has DATS's default; see DatsSpec
//! [agent.planner]
//! horizon = 50           # DATS's Pendulum; 30 elsewhere
//! ```
//!
//! * **The model** ([`ensemble`]): PETS's probabilistic ensemble of 5 swish networks
//!   (4 × 200), Gaussian outputs with learnable soft bounds on the log-variance, PETS's
//!   weight decays, inputs standardised with the data's statistics, target `s' − s` (and
//!   `r` when the reward is learned). It learns the *undelayed* dynamics from the one-step
//!   transitions the delayed stream reveals ([`model_data`]: a dropped state gives none).
//!   It is retrained on all data at the end of every episode, continuing from its weights
//!   (5 epochs, batch 32, each member on its own bootstrap); until the first retraining
//!   the agent acts uniformly at random (PETS's first rollout).
//! * **The planner** ([`planner`], [`cem`]): from `i_t = (s_j, a_{t−z}, …, a_{t−1})` the
//!   ensemble carries `s_j` through the `z` pending actions to an estimate of `s_t`, then
//!   CEM (population 500, 50 elites, 5 iterations, smoothing 0.1, initial variance 0.25)
//!   plans `horizon` actions from there on the predicted rewards, replanning at every step
//!   from the previous plan shifted by one. Under random drops `z` changes from step to
//!   step and the rollout with it.
//! * **The reward** ([`RewardChoice`]): DATS, as PETS, scores states with a hand-written
//!   cost per env. deer offers the env's own function where a native env exposes one
//!   (`pendulum` and `reacher` exactly; `half_cheetah`, `swimmer`, `hopper`, `walker2d`
//!   and `ant` with the velocity at the step's end, DATS's cheetah cost; gymnasium's envs
//!   offer none) and otherwise a reward learned as one more output of
//!   the ensemble. The default, `auto`, takes the env's function where there is one, as
//!   DATS did.
//!
//! Where DATS and deer differ: DATS delays actions (the policy sees the current state,
//! its action applies `n` steps later) where deer's RDDMDP delays observations; the two
//! plan the same way (roll through the `n` committed actions, plan beyond), and here the
//! horizon counts only the free actions. DATS's PETS cost on Pendulum (`dambrl`'s
//! `gym_pendulum.py`) is not gymnasium's reward; the env's own reward is used here.
//! PETS pre-processes some observations (HalfCheetah's angle as sin/cos); deer feeds the
//! observation as it is.
//!
//! Evaluation plans with its own CEM state and its own generator, so how often a run
//! evaluates does not change its training.

pub mod bench;
pub mod cem;
mod checkpoint;
pub mod ensemble;
pub mod model_data;
pub mod planner;

use std::path::Path;

use deer_core::rng::derive_seed;
use deer_core::{
    ActMode, Agent, AgentContext, AgentSpec, Error, InfoState, MemoryEstimate, Metrics, Result,
    Transition,
};
use deer_nn::Tape;
use deer_nn::noise::{self, SeededRng};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::action_units::ActionUnits;
use cem::Cem;
use ensemble::{
    EnsembleGradients, EnsembleOptimizer, EnsembleSpec, MemberBatch, ProbabilisticEnsemble,
    bootstrap, shuffle_rows,
};
use model_data::ModelData;
use planner::{PlannerSpec, RewardSource, Rollout};

/// Where the planner's rewards come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardChoice {
    /// The env's function where it offers one, else learned (DATS used a hand-written
    /// cost for every env it ran).
    #[default]
    Auto,
    /// Learned by the ensemble, as one more output (any env, gymnasium's included).
    Learned,
    /// The env's own function; an error for an env without one.
    Env,
}

/// The `[agent]` table of `dats`. Every default is DATS's (see [`EnsembleSpec`] and
/// [`PlannerSpec`] for their sources). Planning costs `iterations × horizon ×
/// population` forward passes of each member per env step (×`particles / members` under
/// `ts_inf`): `population`, `horizon` and `iterations` trade quality for speed.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatsSpec {
    /// The ensemble and its training (`[agent.model]`).
    pub model: EnsembleSpec,
    /// The planner (`[agent.planner]`).
    pub planner: PlannerSpec,
    /// Where the planner's rewards come from.
    pub reward: RewardChoice,
}

#[typetag::serde(name = "dats")]
impl AgentSpec for DatsSpec {
    fn validate(&self) -> Result<()> {
        self.model.validate()?;
        self.planner.validate(self.model.members)
    }

    fn memory(&self, ctx: &AgentContext) -> MemoryEstimate {
        let (s, a) = (ctx.obs_dim as u128, ctx.action_space.dim() as u128);
        let params = self
            .model
            .parameter_count(ctx.obs_dim + ctx.action_space.dim(), ctx.obs_dim + 1)
            as u128;
        let hidden: u128 = self.model.hidden.iter().map(|&h| h as u128).sum();
        let rows = self.planner.rows() as u128;
        let members = self.model.members as u128;
        // Expectation runs every row through every member; ts_inf a share of the rows.
        let member_rows = match self.planner.propagation {
            planner::Propagation::Expectation => rows,
            planner::Propagation::TsInf => rows / members.max(1),
        };
        MemoryEstimate::new()
            // Weights, gradients and Adam's two moments.
            .floats("the ensemble (dats: model)", params.saturating_mul(4))
            .floats(
                "the planner's rollouts (dats: planner.population, particles)",
                rows.saturating_mul(4 * (s + a) + 4).saturating_add(
                    member_rows
                        .saturating_mul(members)
                        .saturating_mul(2 * hidden + 4 * s),
                ),
            )
    }

    fn build(&self, ctx: &AgentContext) -> Result<Box<dyn Agent>> {
        self.validate()?;
        Ok(Box::new(Dats::new(self.clone(), ctx)?))
    }
}

deer_core::register_plugin!(
    Agent,
    "dats",
    "DATS (Chen et al. 2021): PETS's probabilistic ensemble and CEM, planning from the state rolled through the pending actions; DATS's defaults; over the `identity` encoder"
);

/// The planner's state for one stream of episodes (training, or evaluation).
#[derive(Clone, Debug)]
struct PlanStream {
    cem: Cem,
    /// The env time of the last information state planned for (a smaller one starts an
    /// episode).
    last_time: Option<u64>,
    /// CEM's draws.
    rng: SeededRng,
    /// The particles' noise under `ts_inf`.
    noise: SeededRng,
}

/// The DATS agent.
pub struct Dats {
    spec: DatsSpec,
    model: ProbabilisticEnsemble,
    optim: EnsembleOptimizer,
    data: ModelData,
    train_stream: PlanStream,
    eval_stream: PlanStream,
    rollout: Rollout,
    reward: RewardSource,
    units: ActionUnits,
    state_dim: usize,
    action_dim: usize,
    /// The generator of the bootstrap samples and of the random actions before the first
    /// retraining.
    rng: SeededRng,
    /// Retrainings so far.
    retrainings: u64,
    /// An episode ended since the last retraining.
    retrain_pending: bool,
    /// The last retraining's figures.
    last_figures: Option<RetrainFigures>,
    grads: EnsembleGradients,
    tapes: Vec<Tape>,
    pending: Vec<f32>,
    costs: Vec<f32>,
}

/// The figures of one retraining.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RetrainFigures {
    /// The mean loss over the last epoch's minibatches.
    pub loss: f64,
    /// Its `Σ_k mean (μ − y)² e^{−lv}` part.
    pub weighted_mse: f64,
    /// Its `Σ_k mean lv` part.
    pub logvar: f64,
    /// Transitions trained on.
    pub rows: usize,
}

impl Dats {
    /// A fresh agent for `ctx` (the `identity` encoder: `ctx.obs_dim` is the state's size),
    /// its ensemble drawn from `ctx.seed`.
    ///
    /// # Errors
    /// If the spaces are empty or unbounded, or `reward = "env"` for an env without a
    /// reward function.
    pub fn new(spec: DatsSpec, ctx: &AgentContext) -> Result<Self> {
        let (s, a) = (ctx.obs_dim, ctx.action_space.dim());
        if s == 0 || a == 0 {
            return Err(Error::spec(
                "dats: needs a non-empty state and action space",
            ));
        }
        let units = ActionUnits::of_space("dats", &ctx.action_space)?;
        let reward = match (spec.reward, &ctx.reward_function) {
            (RewardChoice::Auto | RewardChoice::Env, Some(f)) => RewardSource::Env(f.clone()),
            (RewardChoice::Auto | RewardChoice::Learned, _) => RewardSource::Learned,
            (RewardChoice::Env, None) => {
                return Err(Error::spec(
                    "dats: reward = \"env\", but this env offers no reward function (native \
                     pendulum, reacher, half_cheetah, swimmer, hopper, walker2d and ant do); use \
                     reward = \"learned\" or \"auto\"",
                ));
            }
        };
        let output = s + usize::from(matches!(reward, RewardSource::Learned));
        let mut rng = noise::seeded(ctx.seed);
        let model = ProbabilisticEnsemble::init(&spec.model, s + a, output, &mut rng);
        let stream = |name: &str| PlanStream {
            cem: Cem::new(spec.planner.horizon, a),
            last_time: None,
            rng: noise::seeded(derive_seed(ctx.seed, &format!("{name}_cem"))),
            noise: noise::seeded(derive_seed(ctx.seed, &format!("{name}_particles"))),
        };
        Ok(Self {
            optim: EnsembleOptimizer::new(&model),
            model,
            data: ModelData::new(s, a),
            train_stream: stream("dats_train_planner"),
            eval_stream: stream("dats_eval_planner"),
            rollout: Rollout::default(),
            reward,
            units,
            state_dim: s,
            action_dim: a,
            rng,
            retrainings: 0,
            retrain_pending: false,
            last_figures: None,
            grads: EnsembleGradients::default(),
            tapes: Vec::new(),
            pending: Vec::new(),
            costs: Vec::new(),
            spec,
        })
    }

    /// The ensemble.
    pub fn model(&self) -> &ProbabilisticEnsemble {
        &self.model
    }

    /// The transitions learnt from.
    pub fn data(&self) -> &ModelData {
        &self.data
    }

    fn check_info(&self, info: &InfoState) -> Result<()> {
        if info.state.len() != self.state_dim || info.action_dim != self.action_dim {
            return Err(Error::Space(format!(
                "dats: built for {}-d states and {}-d actions, got a {}-d state and {}-d \
                 actions (dats reads the information state itself: use [encoder] type = \
                 \"identity\")",
                self.state_dim,
                self.action_dim,
                info.state.len(),
                info.action_dim
            )));
        }
        Ok(())
    }

    /// Plans for `info` with the stream of `mode`; returns the action in `[−1, 1]` units.
    ///
    /// # Errors
    /// If the rollout fails (shapes).
    pub fn plan(&mut self, info: &InfoState, mode: ActMode) -> Result<Vec<f32>> {
        let stream = match mode {
            ActMode::Explore => &mut self.train_stream,
            ActMode::Deterministic => &mut self.eval_stream,
        };
        if stream.last_time.is_none_or(|t| info.time <= t) {
            stream.cem.reset();
        }
        stream.last_time = Some(info.time);
        self.pending.clear();
        for action in info.actions() {
            self.units.extend_unit(action, &mut self.pending);
        }
        for u in &mut self.pending {
            *u = u.clamp(-1.0, 1.0);
        }
        self.costs.resize(self.spec.planner.cem.population, 0.0);
        let (model, reward, units, spec) = (&self.model, &self.reward, &self.units, &self.spec);
        let (rollout, pending, costs) = (&mut self.rollout, &self.pending, &mut self.costs);
        let PlanStream {
            cem, rng, noise, ..
        } = stream;
        cem.optimise(&spec.planner.cem, rng, |candidates, out| {
            rollout.costs(
                model,
                reward,
                units,
                &spec.planner,
                &info.state,
                pending,
                candidates,
                costs,
                noise,
            )?;
            out.copy_from_slice(costs);
            Ok(())
        })
    }

    /// Retrains the ensemble on all transitions (PETS's `BNN.train`): refits the input
    /// statistics, draws one bootstrap per member and runs the epochs.
    ///
    /// # Errors
    /// If the loss is not finite (the model diverged).
    pub fn retrain(&mut self) -> Result<RetrainFigures> {
        let n = self.data.len();
        let learned = matches!(self.reward, RewardSource::Learned);
        let (mut inputs, mut targets) = (Vec::new(), Vec::new());
        for i in 0..n {
            self.data.extend_row(i, learned, &mut inputs, &mut targets);
        }
        self.model.fit_inputs(&inputs, n);
        self.model.standardise(&mut inputs);
        let (din, dout) = (self.model.input_size(), self.model.output_size());
        let members = self.spec.model.members;
        let batch = self.spec.model.batch_size;
        let mut idx = bootstrap(members, n, &mut self.rng);
        self.tapes.resize_with(members, Tape::default);
        let mut xs: Vec<Vec<f32>> = vec![Vec::new(); members];
        let mut ys: Vec<Vec<f32>> = vec![Vec::new(); members];
        let mut figures = RetrainFigures {
            rows: n,
            ..RetrainFigures::default()
        };
        for epoch in 0..self.spec.model.epochs {
            let (mut total, mut mse, mut logvar, mut batches) = (0.0, 0.0, 0.0, 0usize);
            for start in (0..n).step_by(batch) {
                let end = (start + batch).min(n);
                for k in 0..members {
                    xs[k].clear();
                    ys[k].clear();
                    for &i in &idx[k][start..end] {
                        xs[k].extend_from_slice(&inputs[i * din..(i + 1) * din]);
                        ys[k].extend_from_slice(&targets[i * dout..(i + 1) * dout]);
                    }
                }
                let member_batches: Vec<MemberBatch<'_>> = (0..members)
                    .map(|k| MemberBatch {
                        inputs: &xs[k],
                        targets: &ys[k],
                        rows: end - start,
                    })
                    .collect();
                let loss = self.model.loss_and_gradients(
                    &self.spec.model,
                    &member_batches,
                    &mut self.tapes,
                    &mut self.grads,
                )?;
                if !loss.total.is_finite() {
                    return Err(Error::Other(format!(
                        "dats: the model diverged (loss {} at epoch {epoch}); try a smaller \
                         model.learning_rate",
                        loss.total
                    )));
                }
                self.model
                    .apply(&self.grads, &mut self.optim, &self.spec.model);
                total += loss.total;
                mse += loss.weighted_mse;
                logvar += loss.logvar;
                batches += 1;
            }
            let b = batches.max(1) as f64;
            figures.loss = total / b;
            figures.weighted_mse = mse / b;
            figures.logvar = logvar / b;
            shuffle_rows(&mut idx, &mut self.rng);
        }
        self.retrainings += 1;
        Ok(figures)
    }
}

impl Agent for Dats {
    fn act(&mut self, _obs: &[f32], info: &InfoState, mode: ActMode) -> Result<Vec<f32>> {
        self.check_info(info)?;
        if self.retrainings == 0 {
            // PETS: until the model is first trained, actions are uniform in the bounds.
            let u: Vec<f32> = (0..self.action_dim)
                .map(|_| self.rng.random_range(-1.0..=1.0))
                .collect();
            return Ok(self.units.to_env(&u));
        }
        let u = self.plan(info, mode)?;
        Ok(self.units.to_env(&u))
    }

    fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        self.check_info(t.info)?;
        self.check_info(t.next_info)?;
        self.data.observe(t, &self.units);
        if t.terminated || t.truncated {
            self.retrain_pending = true;
        }
        Ok(())
    }

    /// Retrains when an episode has ended since the last retraining. Between retrainings
    /// it reports the last one's figures (the trainer logs the latest update's metrics
    /// every `log_every` steps).
    fn update(&mut self) -> Result<Metrics> {
        if self.retrain_pending && !self.data.is_empty() {
            self.retrain_pending = false;
            self.last_figures = Some(self.retrain()?);
        }
        let Some(f) = self.last_figures else {
            return Ok(Metrics::new());
        };
        Ok(vec![
            ("losses/model_loss".to_string(), f.loss),
            ("losses/model_weighted_mse".to_string(), f.weighted_mse),
            ("losses/model_logvar".to_string(), f.logvar),
            ("charts/model_transitions".to_string(), f.rows as f64),
        ])
    }

    fn save(&self, dir: &Path) -> Result<()> {
        checkpoint::save(self, dir)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        checkpoint::load(self, dir)
    }
}
