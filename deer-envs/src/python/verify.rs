//! `deer env verify`: a native port against its gymnasium original, step by step.

use deer_core::{Env, EnvSpec, Error, Result, Step};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::gymnasium::{GymnasiumEnv, GymnasiumSpec};

/// A native env and its gymnasium original, driven in lock step from shared states.
pub struct EnvPair {
    /// The native port.
    pub native: Box<dyn Env>,
    /// The gymnasium env (`gymnasium.make` of the spec's equivalent).
    pub gymnasium: GymnasiumEnv,
    /// The gymnasium id.
    pub id: String,
}

impl EnvPair {
    /// Builds the native env of `spec` and the gymnasium env it ports (same arguments).
    pub fn new(spec: &dyn EnvSpec) -> Result<Self> {
        let eq = spec.gymnasium_equivalent()?.ok_or_else(|| {
            Error::spec(format!(
                "env `{}` is not a port of a gymnasium env: nothing to verify it against",
                spec.typetag_name()
            ))
        })?;
        let gymnasium = GymnasiumEnv::make(&GymnasiumSpec {
            id: eq.id.clone(),
            kwargs: eq.kwargs,
            module: None,
            max_episode_steps: Some(eq.max_episode_steps),
        })?;
        Ok(Self {
            native: spec.build()?,
            gymnasium,
            id: eq.id,
        })
    }

    /// Resets both (gymnasium with `seed`), copies gymnasium's initial state into the native
    /// env and returns both initial observations, gymnasium's first.
    pub fn reset(&mut self, seed: u64) -> Result<(Vec<f64>, Vec<f64>)> {
        let gym_obs = self.gymnasium.reset(Some(seed))?;
        let state = self
            .gymnasium
            .sim_state()
            .ok_or_else(|| Error::env(&self.id, "the gymnasium env exposes no state to copy"))?;
        self.native.reset(Some(seed))?;
        let native_obs = self.native.set_sim_state(&state)?;
        Ok((gym_obs, native_obs))
    }

    /// One step of both with the same action: gymnasium's step first.
    pub fn step(&mut self, action: &[f32]) -> Result<(Step, Step)> {
        Ok((self.gymnasium.step(action)?, self.native.step(action)?))
    }
}

/// The differences seen so far between gymnasium (`a`) and native (`b`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Differences {
    /// Steps compared.
    pub steps: usize,
    /// Episodes started.
    pub episodes: usize,
    /// Observations compared (resets included) that differ in any bit.
    pub obs_mismatches: usize,
    /// The largest absolute difference of an observation element.
    pub max_obs_diff: f64,
    /// Rewards that differ in any bit.
    pub reward_mismatches: usize,
    /// The largest absolute reward difference.
    pub max_reward_diff: f64,
    /// Steps whose `terminated` flags differ.
    pub terminated_mismatches: usize,
    /// Steps whose `truncated` flags differ.
    pub truncated_mismatches: usize,
    /// Steps where gymnasium terminated.
    pub terminations: usize,
    /// Steps where gymnasium truncated.
    pub truncations: usize,
}

impl Differences {
    /// Compares two observations.
    pub fn observations(&mut self, a: &[f64], b: &[f64]) {
        let same_len = a.len() == b.len();
        let mut differ = !same_len;
        for (x, y) in a.iter().zip(b) {
            if x.to_bits() != y.to_bits() {
                differ = true;
                self.max_obs_diff = self.max_obs_diff.max(abs_diff(*x, *y));
            }
        }
        if !same_len {
            self.max_obs_diff = f64::INFINITY;
        }
        self.obs_mismatches += usize::from(differ);
    }

    /// Compares two steps.
    pub fn steps(&mut self, a: &Step, b: &Step) {
        self.steps += 1;
        self.observations(&a.obs, &b.obs);
        if a.reward.to_bits() != b.reward.to_bits() {
            self.reward_mismatches += 1;
            self.max_reward_diff = self.max_reward_diff.max(abs_diff(a.reward, b.reward));
        }
        self.terminated_mismatches += usize::from(a.terminated != b.terminated);
        self.truncated_mismatches += usize::from(a.truncated != b.truncated);
        self.terminations += usize::from(a.terminated);
        self.truncations += usize::from(a.truncated);
    }

    /// Whether everything compared was bit-identical.
    pub fn identical(&self) -> bool {
        self.obs_mismatches == 0
            && self.reward_mismatches == 0
            && self.terminated_mismatches == 0
            && self.truncated_mismatches == 0
    }
}

fn abs_diff(x: f64, y: f64) -> f64 {
    if x.is_nan() && y.is_nan() {
        0.0
    } else {
        (x - y).abs()
    }
}

/// A random action, uniform over the action box widened by `margin` times its width on each
/// side (`deer env verify` uses 0.1, so that some controls fall outside the range: MuJoCo
/// clamps them, the control cost does not).
pub fn random_action(env: &dyn Env, margin: f64, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let space = env.action_space();
    space
        .low()
        .iter()
        .zip(space.high())
        .map(|(&lo, &hi)| {
            let m = margin * (hi - lo);
            rng.random_range((lo - m)..=(hi + m)) as f32
        })
        .collect()
}

/// Runs `steps` random steps of `spec`'s native env and its gymnasium original from shared
/// states (a new episode, gymnasium's reset state copied over, whenever either ends).
pub fn verify(spec: &dyn EnvSpec, steps: usize, seed: u64) -> Result<(String, Differences)> {
    let mut pair = EnvPair::new(spec)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut diff = Differences::default();
    let mut start = true;
    for _ in 0..steps {
        if start {
            let (a, b) = pair.reset(seed.wrapping_add(diff.episodes as u64))?;
            diff.episodes += 1;
            diff.observations(&a, &b);
        }
        let action = random_action(pair.native.as_ref(), 0.1, &mut rng);
        let (a, b) = pair.step(&action)?;
        diff.steps(&a, &b);
        start = a.done() || b.done();
    }
    Ok((pair.id, diff))
}
