//! The `random` agent: random actions, nothing learned.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::{ActMode, Agent, AgentContext, Metrics, Transition};
use crate::error::Result;
use crate::info_state::InfoState;
use crate::space::BoxSpace;
use crate::spec::AgentSpec;

/// File the random agent's checkpoint is written to.
const CHECKPOINT_FILE: &str = "random_agent.json";

/// Random actions in both modes ([`BoxSpace::sample`]: uniform within finite bounds);
/// learns nothing. The baseline floor of every
/// normalized score, and a way to run the whole loop before any learner exists.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomAgentSpec {}

#[typetag::serde(name = "random")]
impl AgentSpec for RandomAgentSpec {
    fn build(&self, ctx: &AgentContext) -> Result<Box<dyn Agent>> {
        Ok(Box::new(RandomAgent {
            action_space: ctx.action_space.clone(),
            rng: ChaCha8Rng::seed_from_u64(ctx.seed),
        }))
    }
}

crate::register_plugin!(
    Agent,
    "random",
    "random actions (uniform in the bounds), learns nothing (the floor of normalized scores)"
);

/// The agent built by [`RandomAgentSpec`].
#[derive(Clone, Debug)]
pub struct RandomAgent {
    action_space: BoxSpace,
    rng: ChaCha8Rng,
}

impl Agent for RandomAgent {
    fn act(&mut self, _obs: &[f32], _info: &InfoState, _mode: ActMode) -> Result<Vec<f32>> {
        Ok(self.action_space.sample_f32(&mut self.rng))
    }

    fn observe(&mut self, _transition: &Transition<'_>) -> Result<()> {
        Ok(())
    }

    fn update(&mut self) -> Result<Metrics> {
        Ok(Metrics::new())
    }

    fn save(&self, dir: &Path) -> Result<()> {
        crate::state_file::write(&dir.join(CHECKPOINT_FILE), &self.rng)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        self.rng = crate::state_file::read(&dir.join(CHECKPOINT_FILE))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info() -> InfoState {
        InfoState {
            state: vec![0.0],
            actions: vec![],
            action_dim: 2,
            time: 0,
            state_time: 0,
        }
    }

    #[test]
    fn checkpoint_resumes_the_same_action_stream() {
        let space = BoxSpace::uniform(-1.0, 1.0, 2).unwrap();
        let ctx = AgentContext::new(1, space.clone(), 0, 5);
        let mut a = RandomAgentSpec {}.build(&ctx).unwrap();
        a.act(&[0.0], &info(), ActMode::Explore).unwrap();
        let dir = tempfile::tempdir().unwrap();
        a.save(dir.path()).unwrap();
        let expected = a.act(&[0.0], &info(), ActMode::Explore).unwrap();
        let mut b = RandomAgentSpec {}
            .build(&AgentContext::new(1, space.clone(), 0, 99))
            .unwrap();
        b.load(dir.path()).unwrap();
        let got = b.act(&[0.0], &info(), ActMode::Explore).unwrap();
        assert_eq!(got, expected);
        assert!(space.contains(&got.iter().map(|&v| f64::from(v)).collect::<Vec<_>>()));
        std::fs::write(dir.path().join(CHECKPOINT_FILE), "{nope").unwrap();
        let err = b.load(dir.path()).unwrap_err();
        assert!(err.to_string().contains("corrupt checkpoint"), "{err}");
    }
}
