//! DC/AC's replay: transitions in the order they happened, sampled as
//! sub-trajectories of up to `K` steps that never cross an episode end
//! ([`TrajectoryReplay::sample_into`] → [`WindowBatch`]), and the augmented input
//! ([`features`]).

use std::collections::BTreeMap;
use std::path::Path;

use deer_core::memory::zeros;
use deer_core::replay::Ring;
use deer_core::tensor_file::{self, Column, TensorFile};
use deer_core::{Error, InfoState, Result};

use crate::action_units::ActionUnits;
use rand::Rng;

/// The `format` metadata value of a saved replay (its name from when this was "the memory").
const FORMAT: &str = "deer-dcac-memory-v2";

/// The augmented input of an information state `(s_j, a_{t-z}, …, a_{t-1})` for `k` action
/// slots: `s_j ⊕ a_{t-1} ⊕ … ⊕ a_{t-z} ⊕ 0 … 0 ⊕ onehot(z)`, the actions newest first
/// (slot 0 is the action just taken, as RLRD's buffer) in the policy's units
/// `(a − bias) / scale` (`[−1, 1]` for a bounded space, as the actor's `tanh` outputs that
/// the resampling writes into the slots), and the one-hot over `0..=k`.
pub fn features(info: &InfoState, k: usize, units: &ActionUnits, out: &mut Vec<f32>) {
    let a = info.action_dim;
    let z = info.delay().min(k);
    out.clear();
    out.extend_from_slice(&info.state);
    for slot in 0..k {
        if slot < z {
            units.extend_unit(info.action(info.delay() - 1 - slot), out);
        } else {
            out.extend(std::iter::repeat_n(0.0, a));
        }
    }
    out.extend((0..=k).map(|d| if d == z { 1.0 } else { 0.0 }));
}

/// The length of [`features`]' output.
pub fn feature_dim(state_dim: usize, action_dim: usize, k: usize) -> usize {
    state_dim + k * action_dim + k + 1
}

/// Sub-trajectories as the loss reads them, row-major; every row padded to `steps`
/// transitions (`steps + 1` inputs), its own length in `lengths`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WindowBatch {
    /// Rows.
    pub rows: usize,
    /// The longest window in the batch, `L`.
    pub steps: usize,
    /// The augmented inputs `x_0 .. x_L`, `[rows, L + 1, F]` (zeros past a row's end).
    pub inputs: Vec<f32>,
    /// The rewards of the transitions, `[rows, L]`.
    pub rewards: Vec<f32>,
    /// The age `t − j` of the held state of each input, `[rows, L + 1]`.
    pub ages: Vec<u64>,
    /// The delay `z` (actions held) of each input, `[rows, L + 1]`.
    pub delays: Vec<usize>,
    /// Each row's number of transitions, `1..=L`.
    pub lengths: Vec<usize>,
    /// Whether a row's last transition ended the episode in a terminal state.
    pub terminated: Vec<bool>,
}

/// The stored transitions, a ring of fixed capacity.
#[derive(Clone, Debug)]
pub struct TrajectoryReplay {
    ring: Ring,
    /// `F`, the length of an input.
    width: usize,
    /// `k`, the action slots of an input (its one-hot delay is the last `k + 1` values).
    slots: usize,
    inputs: Vec<f32>,
    next_inputs: Vec<f32>,
    rewards: Vec<f32>,
    /// `[age, next age]` per transition.
    ages: Vec<u64>,
    terminated: Vec<bool>,
    /// The episode's last transition (terminated or truncated): a window stops there.
    last: Vec<bool>,
}

impl TrajectoryReplay {
    /// An empty replay of `capacity` transitions of `width`-value inputs with `slots`
    /// action slots.
    pub fn new(capacity: usize, width: usize, slots: usize) -> Result<Self> {
        let ring = Ring::new(capacity, "dcac: buffer_size")?;
        Ok(Self {
            ring,
            width,
            slots,
            inputs: zeros("dcac: the replay", capacity, width, "inputs")?,
            next_inputs: zeros("dcac: the replay", capacity, width, "next inputs")?,
            rewards: zeros("dcac: the replay", capacity, 1, "rewards")?,
            ages: zeros("dcac: the replay", capacity, 2, "ages")?,
            terminated: zeros("dcac: the replay", capacity, 1, "flags")?,
            last: zeros("dcac: the replay", capacity, 1, "flags")?,
        })
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.ring.len()
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.ring.is_empty()
    }

    /// Stores one transition (its inputs from [`features`], the held states' ages),
    /// overwriting the oldest when full.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        input: &[f32],
        age: u64,
        reward: f32,
        next_input: &[f32],
        next_age: u64,
        terminated: bool,
        last: bool,
    ) -> Result<()> {
        let w = self.width;
        if input.len() != w || next_input.len() != w {
            return Err(Error::Space(format!(
                "dcac: inputs of {w} values expected, got {} and {}",
                input.len(),
                next_input.len()
            )));
        }
        let i = self.ring.push();
        self.inputs[i * w..(i + 1) * w].copy_from_slice(input);
        self.next_inputs[i * w..(i + 1) * w].copy_from_slice(next_input);
        self.rewards[i] = reward;
        self.ages[2 * i] = age;
        self.ages[2 * i + 1] = next_age;
        self.terminated[i] = terminated;
        self.last[i] = last;
        Ok(())
    }

    /// The delay `z` of a stored input (its one-hot).
    fn delay_of(&self, input: &[f32]) -> usize {
        let onehot = &input[self.width - self.slots - 1..];
        onehot.iter().position(|&v| v > 0.5).unwrap_or(0)
    }

    /// Samples `rows` windows uniformly (their first transition uniform over the stored
    /// ones, with replacement) into `batch`: each runs on for up to `max_steps`
    /// transitions, stopping after an episode's last transition or at the newest stored.
    pub fn sample_into<R: Rng + ?Sized>(
        &self,
        rows: usize,
        max_steps: usize,
        rng: &mut R,
        batch: &mut WindowBatch,
    ) -> Result<()> {
        let held = self.ring.len();
        if held == 0 {
            return Err(Error::Other("dcac: sampling from an empty replay".into()));
        }
        let starts: Vec<usize> = (0..rows).map(|_| rng.random_range(0..held)).collect();
        let lengths: Vec<usize> = starts
            .iter()
            .map(|&offset| {
                let available = held - offset;
                let mut steps = 1;
                while steps < max_steps.min(available)
                    && !self.last[self.ring.slot(offset + steps - 1)]
                {
                    steps += 1;
                }
                steps
            })
            .collect();
        let l = lengths.iter().copied().max().unwrap_or(1);
        let w = self.width;
        batch.rows = rows;
        batch.steps = l;
        batch.inputs.clear();
        batch.inputs.resize(rows * (l + 1) * w, 0.0);
        batch.rewards.clear();
        batch.rewards.resize(rows * l, 0.0);
        batch.ages.clear();
        batch.ages.resize(rows * (l + 1), 0);
        batch.delays.clear();
        batch.delays.resize(rows * (l + 1), 0);
        batch.terminated.clear();
        for (b, (&offset, &len)) in starts.iter().zip(&lengths).enumerate() {
            for i in 0..len {
                let k = self.ring.slot(offset + i);
                let at = (b * (l + 1) + i) * w;
                let input = &self.inputs[k * w..(k + 1) * w];
                batch.inputs[at..at + w].copy_from_slice(input);
                batch.ages[b * (l + 1) + i] = self.ages[2 * k];
                batch.delays[b * (l + 1) + i] = self.delay_of(input);
                batch.rewards[b * l + i] = self.rewards[k];
                if i + 1 == len {
                    let next = &self.next_inputs[k * w..(k + 1) * w];
                    let at = at + w;
                    batch.inputs[at..at + w].copy_from_slice(next);
                    batch.ages[b * (l + 1) + i + 1] = self.ages[2 * k + 1];
                    batch.delays[b * (l + 1) + i + 1] = self.delay_of(next);
                    batch.terminated.push(self.terminated[k]);
                }
            }
        }
        batch.lengths = lengths;
        Ok(())
    }

    /// Writes the replay to `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        let n = self.ring.len();
        // Saved oldest first, so a load restores the order whatever the ring position.
        let order: Vec<usize> = (0..n).map(|i| self.ring.slot(i)).collect();
        let w = self.width;
        let gather_f32 = |v: &[f32], width: usize| -> Vec<f32> {
            order
                .iter()
                .flat_map(|&k| v[k * width..(k + 1) * width].iter().copied())
                .collect()
        };
        let gather_bool = |v: &[bool]| -> Vec<bool> { order.iter().map(|&k| v[k]).collect() };
        let ages: Vec<u64> = order
            .iter()
            .flat_map(|&k| [self.ages[2 * k], self.ages[2 * k + 1]])
            .collect();
        let columns = [
            Column::f32("inputs", vec![n, w], &gather_f32(&self.inputs, w)),
            Column::f32("next_inputs", vec![n, w], &gather_f32(&self.next_inputs, w)),
            Column::f32("rewards", vec![n], &gather_f32(&self.rewards, 1)),
            Column::u64("ages", vec![n, 2], &ages),
            Column::flags("terminated", vec![n], &gather_bool(&self.terminated)),
            Column::flags("last", vec![n], &gather_bool(&self.last)),
        ];
        let mut metadata = BTreeMap::new();
        metadata.insert("format".to_string(), FORMAT.to_string());
        metadata.insert("slots".to_string(), self.slots.to_string());
        tensor_file::write(path, &columns, &metadata)
    }

    /// Reads what [`TrajectoryReplay::save`] wrote into a replay of `capacity`
    /// transitions of `width`-value inputs with `slots` action slots.
    pub fn load(path: &Path, capacity: usize, width: usize, slots: usize) -> Result<Self> {
        let file = TensorFile::read(path, FORMAT, "dcac replay")?;
        if file.number("slots")? != slots {
            return Err(file.corrupt(&format!("not a replay of {slots} action slots")));
        }
        let n = file.shape("rewards")?.first().copied().unwrap_or(0);
        // Saved oldest first, so the ring's next slot is `n` (or 0 when full); none when
        // `n` exceeds the capacity (which the spec's bounds keep at least 1).
        let ring = (capacity > 0)
            .then(|| Ring::restored(capacity, n, n % capacity))
            .flatten()
            .ok_or_else(|| {
                file.corrupt(&format!(
                    "{n} transitions, more than the buffer_size {capacity}"
                ))
            })?;
        let mut replay = Self::new(capacity, width, slots)?;
        file.f32s_into("inputs", &[n, width], &mut replay.inputs[..n * width])?;
        file.f32s_into(
            "next_inputs",
            &[n, width],
            &mut replay.next_inputs[..n * width],
        )?;
        file.f32s_into("rewards", &[n], &mut replay.rewards[..n])?;
        let ages = file.u64s("ages", &[n, 2])?;
        replay.ages[..2 * n].copy_from_slice(&ages);
        file.flags_into("terminated", &[n], &mut replay.terminated[..n])?;
        file.flags_into("last", &[n], &mut replay.last[..n])?;
        replay.ring = ring;
        Ok(replay)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use rand::SeedableRng;

    fn info(state: f32, actions: &[f32], time: u64, state_time: u64) -> InfoState {
        InfoState {
            state: vec![state],
            actions: actions.to_vec(),
            action_dim: 1,
            time,
            state_time,
        }
    }

    #[test]
    fn features_put_the_newest_action_first_in_policy_units_and_one_hot_the_delay() {
        let mut out = Vec::new();
        // Actions in [-2, 4]: scale 3, bias 1, so 1.0 -> 0 and 2.5 -> 0.5.
        let units = ActionUnits::of_bounds(&[-2.0], &[4.0]);
        features(&info(9.0, &[1.0, 2.5], 5, 3), 3, &units, &mut out);
        assert_eq!(out, [9.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        assert_eq!(out.len(), feature_dim(1, 1, 3));
        assert_eq!(units.to_env(&[0.5]), [2.5]);
    }

    /// A replay holding two episodes: 0..3 (its last transition terminated) and 3..5.
    fn replay() -> TrajectoryReplay {
        let mut m = TrajectoryReplay::new(8, 2, 0).unwrap();
        for t in 0..5u64 {
            let x = [t as f32, 1.0];
            let next = [t as f32 + 0.5, 1.0];
            m.push(&x, t, t as f32 * 10.0, &next, t + 1, t == 2, t == 2)
                .unwrap();
        }
        m
    }

    #[test]
    fn windows_stop_at_episode_ends_and_at_the_newest_transition() {
        let m = replay();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut batch = WindowBatch::default();
        for _ in 0..50 {
            m.sample_into(1, 3, &mut rng, &mut batch).unwrap();
            let (l, start) = (batch.lengths[0], batch.inputs[0] as u64);
            let expected = match start {
                0 => 3,
                1 => 2,
                2 => 1,
                3 => 2,
                4 => 1,
                other => panic!("start {other}"),
            };
            assert_eq!(l, expected, "from {start}");
            assert_eq!(batch.terminated[0], start + l as u64 == 3);
            // Consecutive rewards, and the last input is the next input of the last step.
            for i in 0..l {
                assert_eq!(batch.rewards[i], (start + i as u64) as f32 * 10.0);
            }
            assert_eq!(batch.inputs[l * 2], (start + l as u64 - 1) as f32 + 0.5);
            assert_eq!(batch.ages[l], start + l as u64);
        }
    }

    #[test]
    fn a_saved_replay_loads_equal_and_samples_the_same() {
        let m = replay();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.safetensors");
        m.save(&path).unwrap();
        let back = TrajectoryReplay::load(&path, 8, 2, 0).unwrap();
        let (mut a, mut b) = (WindowBatch::default(), WindowBatch::default());
        let mut r1 = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut r2 = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        m.sample_into(16, 3, &mut r1, &mut a).unwrap();
        back.sample_into(16, 3, &mut r2, &mut b).unwrap();
        assert_eq!(a, b);
        assert!(TrajectoryReplay::load(&path, 4, 2, 0).is_err());
        assert!(TrajectoryReplay::load(&path, 8, 2, 1).is_err());
    }
}
