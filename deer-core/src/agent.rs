//! The [`Agent`] trait: acts on encoded information states and learns from transitions.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::artifacts::ArtifactStore;
use crate::error::Result;
use crate::info_state::InfoState;
use crate::reward_function::RewardFunction;
use crate::space::BoxSpace;

/// Whether an action is for collecting experience or for evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActMode {
    /// Training: sample from the exploration policy.
    Explore,
    /// Evaluation: the deterministic (mean) action.
    Deterministic,
}

/// One delayed-env transition `(h, a, r, h')`, with the raw information states beside
/// the features (agents such as RLRD or DATS need the action buffer itself).
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    /// The encoded information state the action was taken on.
    pub obs: &'a [f32],
    /// The information state itself.
    pub info: &'a InfoState,
    /// The action taken.
    pub action: &'a [f32],
    /// The delayed reward.
    pub reward: f64,
    /// The encoded next information state.
    pub next_obs: &'a [f32],
    /// The next information state itself.
    pub next_info: &'a InfoState,
    /// The episode ended in a terminal state: do not bootstrap.
    pub terminated: bool,
    /// The episode was cut short: bootstrap from `next_obs`.
    pub truncated: bool,
}

/// Named scalars an update reports, e.g. `("losses/qf1", 0.3)`.
pub type Metrics = Vec<(String, f64)>;

/// A learning agent. The trainer calls [`Agent::observe`] on every transition (the
/// warm-up's random ones included) and [`Agent::update`] a set number of times per step
/// after the warm-up.
pub trait Agent: Send {
    /// Chooses an action for the encoded information state `obs`.
    fn act(&mut self, obs: &[f32], info: &InfoState, mode: ActMode) -> Result<Vec<f32>>;

    /// Records a transition (typically into a [`crate::replay::ReplayBuffer`]).
    fn observe(&mut self, transition: &Transition<'_>) -> Result<()>;

    /// Records a transition of offline data, replayed through the run's delay process
    /// before training starts (a run's `[offline]` table,
    /// `deer_run::offline_transitions::OfflineDataSpec`). The default records it as
    /// [`Agent::observe`] does; an agent that keeps offline data apart overrides it.
    fn observe_offline(&mut self, transition: &Transition<'_>) -> Result<()> {
        self.observe(transition)
    }

    /// Called once on a fresh run with an `[offline]` table, after every offline transition
    /// was observed and before the first step (never on a resume): an agent that first learns from the offline data alone (IQL's
    /// offline stage) does it here, and may cache what it learns in `stage.store` under a
    /// key that extends `stage.data_key`. Returns metrics logged at step 0. The default
    /// learns nothing.
    fn learn_offline(&mut self, stage: &OfflineStage<'_>) -> Result<Metrics> {
        let _ = stage;
        Ok(Metrics::new())
    }

    /// One learning step; returns metrics to log (empty if there is nothing to learn yet).
    fn update(&mut self) -> Result<Metrics>;

    /// Writes everything needed to resume into the folder `dir` (which exists).
    fn save(&self, dir: &Path) -> Result<()>;

    /// Restores what [`Agent::save`] wrote into `dir`.
    fn load(&mut self, dir: &Path) -> Result<()>;
}

/// What [`Agent::learn_offline`] gets: where to cache, and what identifies the data.
#[derive(Clone, Copy, Debug)]
#[non_exhaustive]
pub struct OfflineStage<'a> {
    /// The artifact store of the run.
    pub store: &'a ArtifactStore,
    /// Text that changes whenever the transitions the agent observed would (the `[offline]`
    /// source, the env, the delay, the encoder with its
    /// [`crate::Encoder::parameters_fingerprint`] and the seed, as TOML): an artifact derived
    /// from them alone is keyed by it plus the agent's own settings.
    pub data_key: &'a str,
    /// Show progress.
    pub progress: bool,
    /// Set when the run is asked to stop (Ctrl-C): a long stage polls
    /// [`OfflineStage::stop_requested`] and returns an error.
    pub stop: Option<&'a AtomicBool>,
}

impl<'a> OfflineStage<'a> {
    /// A stage caching in `store`, its data identified by `data_key`, that nothing stops.
    pub fn new(store: &'a ArtifactStore, data_key: &'a str, progress: bool) -> Self {
        Self {
            store,
            data_key,
            progress,
            stop: None,
        }
    }

    /// The same stage, stopped by `stop`.
    #[must_use]
    pub fn with_stop(mut self, stop: Option<&'a AtomicBool>) -> Self {
        self.stop = stop;
        self
    }

    /// Whether the run was asked to stop.
    pub fn stop_requested(&self) -> bool {
        self.stop.is_some_and(|s| s.load(Ordering::Relaxed))
    }
}

/// What an agent is built for.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct AgentContext {
    /// The length of the encoder's feature vectors.
    pub obs_dim: usize,
    /// The env's action space.
    pub action_space: BoxSpace,
    /// The most actions an information state can hold.
    pub max_delay: usize,
    /// The agent's own seed, from the run's seed tree.
    pub seed: u64,
    /// The env's reward as a function of observed transitions, where it offers one
    /// ([`crate::Env::reward_function`]); planners use it.
    pub reward_function: Option<Arc<dyn RewardFunction>>,
}

impl AgentContext {
    /// A context for the given feature size, action space, delay bound and seed.
    pub fn new(obs_dim: usize, action_space: BoxSpace, max_delay: usize, seed: u64) -> Self {
        Self {
            obs_dim,
            action_space,
            max_delay,
            seed,
            reward_function: None,
        }
    }

    /// The same context with the env's reward function.
    #[must_use]
    pub fn with_reward_function(mut self, reward: Option<Arc<dyn RewardFunction>>) -> Self {
        self.reward_function = reward;
        self
    }
}
