//! Offline data as the delayed transitions an agent would have seen: each stored, undelayed
//! episode of a [`Trajectories`] is replayed through the delay process.
//!
//! The replay is [`DelayedEnv`] itself, over a [`RecordedEpisode`] env that returns the
//! stored observations, rewards and flags for the stored actions, so the information
//! states, delayed rewards and terminations are exactly those `DelayedEnv` defines (see its
//! module doc). The stored episode's first `z_0` actions are the initial fill; the agent's
//! transitions start at `t = z_0`. Constant delays are exact; random drops are drawn by the
//! delay model from a seed per episode (`derive_seed(seed, "episode{k}")`), so the same
//! seed gives the same transitions. An episode that ends during the fill gives none.
//!
//! A run spec's `[offline]` table ([`OfflineDataSpec`]) hands such transitions to the
//! agent before training starts (the paper's baselines "given DEER's data"):
//!
//! ```toml
//! [offline]
//! dataset = "datasets/pendulum-random.safetensors"   # or [offline.collect], a dataset spec
//! ```

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::dataset_spec::{DatasetSpec, TrajectorySource};
use deer_core::delayed_env::{DelayedEnv, DelayedStep, FillPolicy};
use deer_core::env::{Env, Step};
use deer_core::error::{Error, Result};
use deer_core::info_state::InfoState;
use deer_core::rng::derive_seed;
use deer_core::space::BoxSpace;
use deer_core::spec::DelaySpec;
use deer_core::trajectories::{Episode, Trajectories};

/// A run's `[offline]` table: undelayed episodes, from a trajectory file or a dataset spec,
/// replayed through the run's delay process ([`for_each_offline_transition`], seeded from
/// the run's seed) and encoded by the run's encoder; each transition goes to the agent's
/// [`deer_core::Agent::observe_offline`] before the first step (not on a resume: the agent's
/// checkpoint holds them). SAC's replay buffer, DC/AC's memory and DATS's model data are
/// pre-filled this way; the warm-up and the update schedule are unchanged.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OfflineDataSpec {
    /// The trajectory file (`deer collect`); relative paths are from the working folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<PathBuf>,
    /// The dataset spec to collect instead (the same artifact as a pretraining spec's
    /// `[collect]` with the same fields, so DEER's data is collected once).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collect: Option<DatasetSpec>,
}

impl OfflineDataSpec {
    /// Where the episodes come from.
    pub fn source(&self) -> TrajectorySource<'_> {
        TrajectorySource {
            dataset: self.dataset.as_deref(),
            collect: self.collect.as_ref(),
        }
    }
}

/// An [`Env`] that replays one stored episode: `reset` returns its first observation and
/// `step` the next stored step, refusing any action but the stored one (compared bit for
/// bit), so what a [`DelayedEnv`] over it emits is what it emitted when the episode was
/// recorded. A last step with neither flag set (data cut off) is reported as truncated.
#[derive(Clone, Debug)]
pub struct RecordedEpisode {
    observation_space: BoxSpace,
    action_space: BoxSpace,
    observations: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// The index of this episode in its data, for errors.
    index: usize,
    t: usize,
}

impl RecordedEpisode {
    /// Episode number `index` of some data, acting in `action_space` (its observations are
    /// unbounded).
    pub fn new(episode: Episode<'_>, index: usize, action_space: BoxSpace) -> Result<Self> {
        let steps = episode.len();
        let obs_dim = episode.observations.len() / (steps + 1);
        Ok(Self {
            observation_space: BoxSpace::uniform(f64::NEG_INFINITY, f64::INFINITY, obs_dim)?,
            action_space,
            observations: episode.observations.to_vec(),
            actions: episode.actions.to_vec(),
            rewards: episode.rewards.to_vec(),
            terminated: episode.terminated.to_vec(),
            truncated: episode.truncated.to_vec(),
            index,
            t: 0,
        })
    }

    fn observation(&self, t: usize) -> Vec<f64> {
        let d = self.observation_space.dim();
        self.observations[t * d..(t + 1) * d]
            .iter()
            .map(|&v| f64::from(v))
            .collect()
    }
}

impl Env for RecordedEpisode {
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, _seed: Option<u64>) -> Result<Vec<f64>> {
        self.t = 0;
        Ok(self.observation(0))
    }

    fn step(&mut self, action: &[f32]) -> Result<Step> {
        let t = self.t;
        let d = self.action_space.dim();
        let Some(stored) = self.actions.get(t * d..(t + 1) * d) else {
            return Err(Error::Other(format!(
                "episode {}: step {t} asked of a recorded episode of {} steps",
                self.index,
                self.rewards.len()
            )));
        };
        let same = stored.len() == action.len()
            && stored
                .iter()
                .zip(action)
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            return Err(Error::Other(format!(
                "episode {}: the action at step {t} is not the recorded one",
                self.index
            )));
        }
        self.t += 1;
        let last = self.t == self.rewards.len();
        Ok(Step {
            obs: self.observation(self.t),
            reward: f64::from(self.rewards[t]),
            terminated: self.terminated[t],
            truncated: self.truncated[t] || (last && !self.terminated[t]),
        })
    }
}

/// One delayed transition of offline data: the information state `i_t`, the stored action
/// `a_t`, and what [`DelayedEnv::step`] returned for it.
#[derive(Clone, Debug, PartialEq)]
pub struct OfflineTransition {
    /// The stored episode it comes from.
    pub episode: usize,
    /// The information state the action was taken on.
    pub info: InfoState,
    /// The stored action.
    pub action: Vec<f32>,
    /// `DelayedEnv`'s step: `i_{t+1}`, the delayed reward, the env's flags.
    pub step: DelayedStep,
}

/// How many transitions a conversion gave.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OfflineCount {
    /// The stored episodes read.
    pub episodes: usize,
    /// The episodes that ended during the initial fill (no transition).
    pub skipped: usize,
    /// The transitions given.
    pub transitions: usize,
}

/// Replays every episode of `data` through a delay model built from `delay` (a fresh one
/// per episode) in `action_space`, and hands each delayed transition to `visit`, in order.
/// `seed` seeds the delay draws (see the module doc). Observations or actions of another
/// size than `observation_dim` / `action_space`'s are an error (a [`Trajectories`] holds
/// finite values only: it refuses others when built or loaded).
pub fn for_each_offline_transition(
    data: &Trajectories,
    observation_dim: usize,
    action_space: &BoxSpace,
    delay: &dyn DelaySpec,
    seed: u64,
    visit: &mut dyn FnMut(OfflineTransition) -> Result<()>,
) -> Result<OfflineCount> {
    if data.obs_dim() != observation_dim || data.action_dim() != action_space.dim() {
        return Err(Error::spec(format!(
            "the offline data has observations of {} and actions of {} values, but the env \
             has {observation_dim} and {}",
            data.obs_dim(),
            data.action_dim(),
            action_space.dim()
        )));
    }
    let mut count = OfflineCount::default();
    for (k, episode) in data.iter().enumerate() {
        count.episodes += 1;
        if episode.is_empty() {
            count.skipped += 1;
            continue;
        }
        let env = RecordedEpisode::new(episode, k, action_space.clone())?;
        let episode_seed = derive_seed(seed, &format!("episode{k}"));
        let mut delayed = DelayedEnv::new(
            Box::new(env),
            delay.build()?,
            FillPolicy::Random,
            episode_seed,
        )?;
        let Some(mut info) = delayed.reset_with_fill_actions(None, episode.actions)? else {
            count.skipped += 1;
            continue;
        };
        let d = data.action_dim();
        let fill = delayed.fill_steps();
        for t in fill..episode.len() {
            let action = episode.actions[t * d..(t + 1) * d].to_vec();
            let step = delayed.step(&action)?;
            let done = step.done();
            let next = step.info.clone();
            visit(OfflineTransition {
                episode: k,
                info,
                action,
                step,
            })?;
            count.transitions += 1;
            if done {
                break;
            }
            info = next;
        }
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::*;
    use deer_core::delay::ConstantDelaySpec;

    /// Two index-like episodes of 1-d states and actions: lengths `lengths`, state `t`,
    /// action `t / 10`, reward `t`.
    fn data(lengths: &[usize]) -> Trajectories {
        let mut data = Trajectories::new(1, 1);
        for &n in lengths {
            let observations: Vec<f32> = (0..=n).map(|t| t as f32).collect();
            let actions: Vec<f32> = (0..n).map(|t| t as f32 / 10.0).collect();
            let rewards: Vec<f32> = (0..n).map(|t| t as f32).collect();
            let terminated = vec![false; n];
            let mut truncated = vec![false; n];
            truncated[n - 1] = true;
            data.push(Episode {
                observations: &observations,
                actions: &actions,
                rewards: &rewards,
                terminated: &terminated,
                truncated: &truncated,
            })
            .unwrap();
        }
        data
    }

    fn convert(
        data: &Trajectories,
        delay: usize,
    ) -> Result<(OfflineCount, Vec<OfflineTransition>)> {
        let space = BoxSpace::uniform(-1.0, 1.0, 1)?;
        let mut out = Vec::new();
        let count = for_each_offline_transition(
            data,
            1,
            &space,
            &ConstantDelaySpec { delay },
            0,
            &mut |t| {
                out.push(t);
                Ok(())
            },
        )?;
        Ok((count, out))
    }

    #[test]
    fn constant_delay_holds_the_state_d_back_and_the_actions_since() {
        let (count, out) = convert(&data(&[10, 2]), 3).unwrap();
        // The 2-step episode ends during the fill of 3: no transition.
        assert_eq!(
            (count.episodes, count.skipped, count.transitions),
            (2, 1, 7)
        );
        let first = &out[0];
        assert_eq!((first.info.time, first.info.state_time), (3, 0));
        assert_eq!(first.info.state, vec![0.0]);
        assert_eq!(first.info.actions, vec![0.0, 0.1, 0.2]);
        assert_eq!(first.action, vec![0.3]);
        // i_3 brought s_0, so the delayed reward is r_0; the env paid r_3.
        assert_eq!((first.step.reward, first.step.env_reward), (0.0, 3.0));
        let last = out.last().unwrap();
        assert!(last.step.truncated && !last.step.terminated);
        assert_eq!(last.step.info.state, vec![7.0]);
    }

    #[test]
    fn a_recorded_episode_refuses_any_action_but_its_own() {
        let data = data(&[3]);
        let space = BoxSpace::uniform(-1.0, 1.0, 1).unwrap();
        let mut env = RecordedEpisode::new(data.episode(0).unwrap(), 5, space).unwrap();
        env.reset(None).unwrap();
        assert_eq!(env.step(&[0.0]).unwrap().obs, vec![1.0]);
        let err = env.step(&[0.5]).unwrap_err().to_string();
        assert!(err.contains("episode 5") && err.contains("step 1"), "{err}");
    }

    #[test]
    fn data_of_another_size_is_refused() {
        let err = convert(&Trajectories::new(2, 1), 0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("observations of 2"), "{err}");
    }
}
