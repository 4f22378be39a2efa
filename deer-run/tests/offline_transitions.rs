//! Offline data replayed through the delay process equals what `DelayedEnv` emitted live:
//! episodes are played with random actions through a `DelayedEnv` whose env records the
//! undelayed trajectory, then that recording is converted and compared transition by
//! transition (information states, actions, delayed rewards, flags, received times).

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::sync::{Arc, Mutex};

use deer_core::delay::{ConstantDelaySpec, RandomDroppingSpec};
use deer_core::rng::derive_seed;
use deer_core::spec::DelaySpec;
use deer_core::trajectories::Episode;
use deer_core::{BoxSpace, DelayedEnv, Env, FillPolicy, Result, Step, TimeLimit, Trajectories};
use deer_run::offline_transitions::{OfflineTransition, for_each_offline_transition};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A point mass pushed by the action: observation `(x, v)`, reward `−x² − 0.1 a²`
/// (rounded to `f32`, as trajectory files store rewards), terminated when `|x| > 2`.
/// Actions matter, so a wrong action would show.
struct PointMass {
    observation_space: BoxSpace,
    action_space: BoxSpace,
    x: f64,
    v: f64,
}

impl Env for PointMass {
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }
    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }
    fn reset(&mut self, _seed: Option<u64>) -> Result<Vec<f64>> {
        (self.x, self.v) = (0.1, 0.0);
        Ok(vec![self.x, self.v])
    }
    fn step(&mut self, action: &[f32]) -> Result<Step> {
        let a = f64::from(action[0]);
        self.v += 0.1 * a;
        self.x += 0.1 * self.v;
        Ok(Step {
            obs: vec![self.x, self.v],
            reward: f64::from((-self.x * self.x - 0.1 * a * a) as f32),
            terminated: self.x.abs() > 2.0,
            truncated: false,
        })
    }
}

/// Records the episodes of the env it wraps, as `deer collect` stores them.
struct Recorder<E> {
    env: E,
    data: Arc<Mutex<Trajectories>>,
    current: Option<Recording>,
}

#[derive(Default)]
struct Recording {
    observations: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

impl<E: Env> Recorder<E> {
    fn flush(&mut self) {
        if let Some(r) = self.current.take().filter(|r| !r.rewards.is_empty()) {
            let episode = Episode {
                observations: &r.observations,
                actions: &r.actions,
                rewards: &r.rewards,
                terminated: &r.terminated,
                truncated: &r.truncated,
            };
            self.data.lock().unwrap().push(episode).unwrap();
        }
    }
}

impl<E: Env> Env for Recorder<E> {
    fn observation_space(&self) -> &BoxSpace {
        self.env.observation_space()
    }
    fn action_space(&self) -> &BoxSpace {
        self.env.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        self.flush();
        let obs = self.env.reset(seed)?;
        self.current = Some(Recording {
            observations: obs.iter().map(|&v| v as f32).collect(),
            ..Recording::default()
        });
        Ok(obs)
    }
    fn step(&mut self, action: &[f32]) -> Result<Step> {
        let step = self.env.step(action)?;
        let r = self.current.as_mut().unwrap();
        r.observations.extend(step.obs.iter().map(|&v| v as f32));
        r.actions.extend_from_slice(action);
        r.rewards.push(step.reward as f32);
        r.terminated.push(step.terminated);
        r.truncated.push(step.truncated);
        Ok(step)
    }
}

/// `episodes` live episodes of at most 60 steps under `delay`, each reseeded as the
/// conversion seeds episode `k`; returns the recording and every transition seen.
fn play_live(
    delay: &dyn DelaySpec,
    seed: u64,
    episodes: usize,
) -> (Trajectories, Vec<OfflineTransition>) {
    let data = Arc::new(Mutex::new(Trajectories::new(2, 1)));
    let env = PointMass {
        observation_space: BoxSpace::uniform(f64::NEG_INFINITY, f64::INFINITY, 2).unwrap(),
        action_space: BoxSpace::uniform(-1.0, 1.0, 1).unwrap(),
        x: 0.0,
        v: 0.0,
    };
    let recorder = Recorder {
        env: TimeLimit::new(env, 60),
        data: data.clone(),
        current: None,
    };
    let mut delayed = DelayedEnv::new(
        Box::new(recorder),
        delay.build().unwrap(),
        FillPolicy::Random,
        0,
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let space = BoxSpace::uniform(-1.0, 1.0, 1).unwrap();
    let mut seen = Vec::new();
    for k in 0..episodes {
        delayed.reseed(derive_seed(seed, &format!("episode{k}")));
        let mut info = delayed.reset(None).unwrap();
        loop {
            let action = space.sample_f32(&mut rng);
            let step = delayed.step(&action).unwrap();
            let done = step.done();
            let next = step.info.clone();
            seen.push(OfflineTransition {
                episode: k,
                info,
                action,
                step,
            });
            if done {
                break;
            }
            info = next;
        }
    }
    // The last episode is stored when the next reset would begin.
    let mut delayed_env = delayed;
    let _ = delayed_env.reset(None);
    let recorded = data.lock().unwrap().clone();
    (recorded, seen)
}

fn convert(data: &Trajectories, delay: &dyn DelaySpec, seed: u64) -> Vec<OfflineTransition> {
    let mut out = Vec::new();
    let space = BoxSpace::uniform(-1.0, 1.0, 1).unwrap();
    let count = for_each_offline_transition(data, 2, &space, delay, seed, &mut |t| {
        out.push(t);
        Ok(())
    })
    .unwrap();
    assert_eq!(count.transitions, out.len());
    assert_eq!(count.skipped, 0);
    out
}

/// The first transition that differs, in full, rather than two long lists.
fn assert_same(offline: &[OfflineTransition], live: &[OfflineTransition]) {
    if let Some(i) = (0..offline.len().min(live.len())).find(|&i| offline[i] != live[i]) {
        panic!(
            "transition {i} differs:\noffline {:?}\nlive    {:?}",
            offline[i], live[i]
        );
    }
    assert_eq!(offline.len(), live.len());
}

#[test]
fn constant_delay_replays_exactly_what_the_agent_saw() {
    let delay = ConstantDelaySpec { delay: 4 };
    let (data, live) = play_live(&delay, 3, 6);
    assert_eq!(data.episodes(), 6);
    let offline = convert(&data, &delay, 3);
    assert_same(&offline, &live);
    // Every information state holds the state 4 steps back and the 4 actions since.
    for t in &offline {
        assert_eq!(t.info.actions.len(), 4);
        assert_eq!(t.info.time - t.info.state_time, 4);
    }
}

#[test]
fn random_drops_replay_exactly_what_the_agent_saw_with_the_same_seed() {
    let delay = RandomDroppingSpec {
        d_i: 2,
        d_m: 4,
        mu: 0.4,
    };
    let (data, live) = play_live(&delay, 11, 8);
    let offline = convert(&data, &delay, 11);
    assert_same(&offline, &live);
    // The drops varied the delay, and another seed draws other drops.
    let delays: std::collections::BTreeSet<usize> =
        offline.iter().map(|t| t.info.actions.len()).collect();
    assert!(delays.len() > 2, "{delays:?}");
    assert_ne!(convert(&data, &delay, 12), live);
}
