//! [`TimeLimit`]: truncates episodes after a fixed number of steps.

use crate::env::{Env, Step};
use crate::error::Result;
use crate::space::BoxSpace;

/// Ends every episode after `max_steps` steps by setting `truncated`, as gymnasium's
/// `TimeLimit`. It never sets `terminated`: a time limit is not a terminal state.
#[derive(Debug)]
pub struct TimeLimit<E> {
    inner: E,
    max_steps: u64,
    elapsed: u64,
}

impl<E: Env> TimeLimit<E> {
    /// Wraps `inner` with a limit of `max_steps` steps per episode.
    pub fn new(inner: E, max_steps: u64) -> Self {
        Self {
            inner,
            max_steps,
            elapsed: 0,
        }
    }

    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn observation_space(&self) -> &BoxSpace {
        self.inner.observation_space()
    }

    fn action_space(&self) -> &BoxSpace {
        self.inner.action_space()
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        self.elapsed = 0;
        self.inner.reset(seed)
    }

    fn step(&mut self, action: &[f32]) -> Result<Step> {
        let mut step = self.inner.step(action)?;
        self.elapsed += 1;
        if self.elapsed >= self.max_steps {
            step.truncated = true;
        }
        Ok(step)
    }

    fn sim_state(&self) -> Option<Vec<f64>> {
        self.inner.sim_state()
    }

    fn reward_function(&self) -> Option<std::sync::Arc<dyn crate::RewardFunction>> {
        self.inner.reward_function()
    }

    /// Sets the inner state; the step count is kept (only a reset restarts it).
    fn set_sim_state(&mut self, state: &[f64]) -> Result<Vec<f64>> {
        self.inner.set_sim_state(state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::index_env::IndexEnv;

    #[test]
    fn truncates_at_the_limit_and_never_terminates() {
        let mut env = TimeLimit::new(IndexEnv::new(1), 3);
        for _episode in 0..2 {
            env.reset(None).unwrap();
            let flags: Vec<(bool, bool)> = (0..3)
                .map(|_| {
                    let s = env.step(&[0.0]).unwrap();
                    (s.terminated, s.truncated)
                })
                .collect();
            assert_eq!(flags, vec![(false, false), (false, false), (false, true)]);
        }
    }
}
