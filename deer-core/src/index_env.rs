//! [`IndexEnv`]: an environment whose state is its own time index.
//!
//! Its observation at time `t` is `[t]` and its reward for the step taken at `t`
//! is `t`, so anything a delay process does to states and rewards can be read
//! straight off the numbers. `deer delay-trace` and the delay tests run on it.

use serde::{Deserialize, Serialize};

use crate::env::{Env, Step};
use crate::error::Result;
use crate::space::BoxSpace;
use crate::spec::EnvSpec;
use crate::time_limit::TimeLimit;

/// The largest `action_dim` the `index` env accepts.
const MAX_ACTION_DIM: usize = 4096;

/// The `index` env: observation `[t]`, reward `t`; for seeing exactly what a delay does.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IndexEnvSpec {
    /// Elements per action (actions are ignored).
    pub action_dim: usize,
    /// Episode length (a time limit: truncation).
    pub max_episode_steps: u64,
}

impl Default for IndexEnvSpec {
    fn default() -> Self {
        Self {
            action_dim: 1,
            max_episode_steps: 100,
        }
    }
}

#[typetag::serde(name = "index")]
impl EnvSpec for IndexEnvSpec {
    fn build(&self) -> Result<Box<dyn Env>> {
        if !(1..=MAX_ACTION_DIM).contains(&self.action_dim) {
            return Err(crate::Error::spec(format!(
                "index env: action_dim = {} must be in 1..={MAX_ACTION_DIM}",
                self.action_dim
            )));
        }
        if self.max_episode_steps == 0 {
            return Err(crate::Error::spec(
                "index env: max_episode_steps must be at least 1",
            ));
        }
        Ok(Box::new(TimeLimit::new(
            IndexEnv::new(self.action_dim),
            self.max_episode_steps,
        )))
    }
}

crate::register_plugin!(
    Env,
    "index",
    "observation = the time index t, reward = t: shows exactly what a delay does"
);

/// Observation `[t]`, reward `t` for the step taken at time `t`; optionally
/// terminates when it reaches a given time.
#[derive(Clone, Debug)]
pub struct IndexEnv {
    observation_space: BoxSpace,
    action_space: BoxSpace,
    t: u64,
    terminate_at: Option<u64>,
}

impl IndexEnv {
    /// An index env with actions of `action_dim` elements in `[-1, 1]`, which never ends.
    pub fn new(action_dim: usize) -> Self {
        Self {
            observation_space: BoxSpace::uniform(0.0, f64::INFINITY, 1)
                .expect("a valid constant box"),
            action_space: BoxSpace::uniform(-1.0, 1.0, action_dim).expect("a valid constant box"),
            t: 0,
            terminate_at: None,
        }
    }

    /// The same env, terminating when its time reaches `t_end` (the step from
    /// `t_end - 1` to `t_end` reports `terminated`).
    pub fn terminating_at(mut self, t_end: u64) -> Self {
        self.terminate_at = Some(t_end);
        self
    }
}

impl Env for IndexEnv {
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, _seed: Option<u64>) -> Result<Vec<f64>> {
        self.t = 0;
        Ok(vec![0.0])
    }

    fn step(&mut self, action: &[f32]) -> Result<Step> {
        self.action_space.check_len(action, "index env action")?;
        let reward = self.t as f64;
        self.t += 1;
        Ok(Step {
            obs: vec![self.t as f64],
            reward,
            terminated: self.terminate_at == Some(self.t),
            truncated: false,
        })
    }
}
