//! [`ReplayBuffer`]: a fixed-capacity ring of transitions for off-policy agents, and
//! [`Ring`], the bookkeeping of such a ring, for agents that store other columns (DC/AC's
//! sub-trajectory memory).

use std::collections::BTreeMap;
use std::path::Path;

use rand::Rng;

use crate::error::{Error, Result};
use crate::memory::zeros;
use crate::tensor_file::{self, Column, TensorFile};

/// The `format` metadata value of a saved buffer.
const FORMAT: &str = "deer-replay-v1";

/// Where the items of a fixed-capacity ring are: how many are held and which slot the next
/// one overwrites. The columns are the owner's, one row per slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ring {
    capacity: usize,
    len: usize,
    next: usize,
}

impl Ring {
    /// An empty ring of `capacity` slots (at least 1; `what` names the owner's field in the
    /// error).
    pub fn new(capacity: usize, what: &str) -> Result<Self> {
        if capacity == 0 {
            return Err(Error::spec(format!("{what} must be at least 1")));
        }
        Ok(Self {
            capacity,
            len: 0,
            next: 0,
        })
    }

    /// A ring holding `len` items with the next going to slot `next`, as a saved one was;
    /// `None` where no ring of `capacity` slots can be in that state.
    pub fn restored(capacity: usize, len: usize, next: usize) -> Option<Self> {
        let possible = if len < capacity {
            next == len
        } else {
            len == capacity && next < capacity
        };
        possible.then_some(Self {
            capacity,
            len,
            next,
        })
    }

    /// The number of slots.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Items held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The slot the next item goes to.
    pub fn next(&self) -> usize {
        self.next
    }

    /// Takes the next slot for a new item (the oldest one's, when full) and returns it.
    pub fn push(&mut self) -> usize {
        let slot = self.next;
        self.next = (slot + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        slot
    }

    /// The slot of the `k`-th oldest item held (`k < len`).
    pub fn slot(&self, k: usize) -> usize {
        (self.next + self.capacity - self.len + k) % self.capacity
    }
}

/// A ring buffer of `(obs, action, reward, next_obs, terminated, truncated)`.
///
/// Terminations and truncations are kept apart: a learner bootstraps through a
/// truncation (the state was not terminal) but not through a termination.
#[derive(Clone, Debug)]
pub struct ReplayBuffer {
    ring: Ring,
    obs_dim: usize,
    action_dim: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

/// A sampled minibatch, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// `[n, obs_dim]`.
    pub obs: Vec<f32>,
    /// `[n, action_dim]`.
    pub actions: Vec<f32>,
    /// `[n]`.
    pub rewards: Vec<f32>,
    /// `[n, obs_dim]`.
    pub next_obs: Vec<f32>,
    /// `[n]`: 1.0 where the transition terminated.
    pub terminated: Vec<f32>,
    /// `[n]`: 1.0 where the transition was truncated.
    pub truncated: Vec<f32>,
}

impl ReplayBuffer {
    /// The bytes a buffer of `capacity` transitions of these sizes holds: `obs`, `next_obs`,
    /// the action and the reward as `f32`, the two flags as bytes (saturating, for memory
    /// estimates of specs not yet checked).
    pub fn bytes_for(capacity: usize, obs_dim: usize, action_dim: usize) -> u64 {
        let row = (2 * obs_dim as u128 + action_dim as u128 + 1) * 4 + 2;
        u64::try_from((capacity as u128).saturating_mul(row)).unwrap_or(u64::MAX)
    }

    /// An empty buffer for `capacity` transitions of the given sizes.
    pub fn new(capacity: usize, obs_dim: usize, action_dim: usize) -> Result<Self> {
        let ring = Ring::new(capacity, "replay buffer capacity")?;
        Ok(Self {
            ring,
            obs_dim,
            action_dim,
            obs: zeros("a replay buffer", capacity, obs_dim, "observations")?,
            next_obs: zeros("a replay buffer", capacity, obs_dim, "next observations")?,
            actions: zeros("a replay buffer", capacity, action_dim, "actions")?,
            rewards: zeros("a replay buffer", capacity, 1, "rewards")?,
            terminated: zeros("a replay buffer", capacity, 1, "flags")?,
            truncated: zeros("a replay buffer", capacity, 1, "flags")?,
        })
    }

    /// Number of stored transitions.
    pub fn len(&self) -> usize {
        self.ring.len()
    }

    /// Whether nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.ring.is_empty()
    }

    /// The most transitions kept; older ones are overwritten.
    pub fn capacity(&self) -> usize {
        self.ring.capacity()
    }

    /// Stores one transition, overwriting the oldest when full.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
        truncated: bool,
    ) -> Result<()> {
        if obs.len() != self.obs_dim || next_obs.len() != self.obs_dim {
            return Err(Error::Space(format!(
                "replay buffer stores observations of {} elements, got {} and {}",
                self.obs_dim,
                obs.len(),
                next_obs.len()
            )));
        }
        if action.len() != self.action_dim {
            return Err(Error::Space(format!(
                "replay buffer stores actions of {} elements, got {}",
                self.action_dim,
                action.len()
            )));
        }
        let i = self.ring.push();
        let (o, a) = (self.obs_dim, self.action_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
        self.actions[i * a..(i + 1) * a].copy_from_slice(action);
        self.rewards[i] = reward;
        self.terminated[i] = terminated;
        self.truncated[i] = truncated;
        Ok(())
    }

    /// Samples `n` transitions uniformly with replacement into `batch` (reusing its memory).
    pub fn sample_into<R: Rng + ?Sized>(
        &self,
        n: usize,
        rng: &mut R,
        batch: &mut Batch,
    ) -> Result<()> {
        if self.is_empty() {
            return Err(Error::Other(
                "cannot sample from an empty replay buffer".into(),
            ));
        }
        let (o, a) = (self.obs_dim, self.action_dim);
        for v in [
            &mut batch.obs,
            &mut batch.actions,
            &mut batch.rewards,
            &mut batch.next_obs,
            &mut batch.terminated,
            &mut batch.truncated,
        ] {
            v.clear();
        }
        for _ in 0..n {
            let i = rng.random_range(0..self.ring.len());
            batch.obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            batch
                .next_obs
                .extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            batch
                .actions
                .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
            batch.rewards.push(self.rewards[i]);
            batch
                .terminated
                .push(f32::from(u8::from(self.terminated[i])));
            batch.truncated.push(f32::from(u8::from(self.truncated[i])));
        }
        Ok(())
    }
}

impl ReplayBuffer {
    /// Writes the stored transitions and the ring position to `path` (safetensors: `obs`,
    /// `next_obs`, `actions`, `rewards` as f32, `terminated`, `truncated` as u8, the
    /// sizes in the metadata), so that [`ReplayBuffer::load`] gives back this buffer.
    pub fn save(&self, path: &Path) -> Result<()> {
        let (n, o, a) = (self.ring.len(), self.obs_dim, self.action_dim);
        let columns = [
            Column::f32("obs", vec![n, o], &self.obs[..n * o]),
            Column::f32("next_obs", vec![n, o], &self.next_obs[..n * o]),
            Column::f32("actions", vec![n, a], &self.actions[..n * a]),
            Column::f32("rewards", vec![n], &self.rewards[..n]),
            Column::flags("terminated", vec![n], &self.terminated[..n]),
            Column::flags("truncated", vec![n], &self.truncated[..n]),
        ];
        let metadata = BTreeMap::from([
            ("format".to_string(), FORMAT.to_string()),
            ("capacity".to_string(), self.ring.capacity().to_string()),
            ("next".to_string(), self.ring.next().to_string()),
            ("obs_dim".to_string(), o.to_string()),
            ("action_dim".to_string(), a.to_string()),
        ]);
        tensor_file::write(path, &columns, &metadata)
    }

    /// Reads a buffer [`ReplayBuffer::save`] wrote, for an agent whose buffer has
    /// `capacity` transitions of `obs_dim`/`action_dim` elements. A file that is not one, or
    /// whose sizes disagree, is an error naming the file (checked before anything is
    /// allocated).
    pub fn load(path: &Path, capacity: usize, obs_dim: usize, action_dim: usize) -> Result<Self> {
        let file = TensorFile::read(path, FORMAT, "a replay buffer")?;
        let sizes = (
            file.number("capacity")?,
            file.number("obs_dim")?,
            file.number("action_dim")?,
        );
        if sizes != (capacity, obs_dim, action_dim) {
            return Err(file.corrupt(&format!(
                "it holds {} transitions of {}-d observations and {}-d actions, the agent \
                 {capacity} of {obs_dim} and {action_dim}",
                sizes.0, sizes.1, sizes.2
            )));
        }
        let next = file.number("next")?;
        let rows = file.shape("rewards")?.first().copied().unwrap_or(0);
        let ring = Ring::restored(capacity, rows, next).ok_or_else(|| {
            file.corrupt(&format!(
                "ring position {next} with {rows} of {capacity} rows"
            ))
        })?;
        let mut buffer = Self::new(capacity, obs_dim, action_dim)?;
        file.f32s_into("obs", &[rows, obs_dim], &mut buffer.obs)?;
        file.f32s_into("next_obs", &[rows, obs_dim], &mut buffer.next_obs)?;
        file.f32s_into("actions", &[rows, action_dim], &mut buffer.actions)?;
        file.f32s_into("rewards", &[rows], &mut buffer.rewards)?;
        file.flags_into("terminated", &[rows], &mut buffer.terminated)?;
        file.flags_into("truncated", &[rows], &mut buffer.truncated)?;
        buffer.ring = ring;
        Ok(buffer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn keeps_terminated_and_truncated_apart_and_wraps_around() {
        let mut buf = ReplayBuffer::new(3, 1, 1).unwrap();
        for k in 0..5u8 {
            let v = f32::from(k);
            buf.push(&[v], &[v], v, &[v + 1.0], k == 3, k == 4).unwrap();
        }
        assert_eq!(buf.len(), 3);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::default();
        buf.sample_into(200, &mut rng, &mut batch).unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for i in 0..200 {
            let k = batch.obs[i];
            seen.insert(k as u8);
            assert_eq!(batch.next_obs[i], k + 1.0);
            assert_eq!(batch.actions[i], k);
            assert_eq!(batch.rewards[i], k);
            assert_eq!(batch.terminated[i], if k == 3.0 { 1.0 } else { 0.0 });
            assert_eq!(batch.truncated[i], if k == 4.0 { 1.0 } else { 0.0 });
        }
        assert_eq!(
            seen.into_iter().collect::<Vec<_>>(),
            vec![2, 3, 4],
            "oldest overwritten"
        );
    }

    #[test]
    fn a_saved_buffer_loads_back_equal_before_and_after_wrapping() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("replay.safetensors");
        let mut buf = ReplayBuffer::new(4, 2, 1).unwrap();
        for k in 0..6u8 {
            let v = f32::from(k);
            buf.push(
                &[v, -v],
                &[v / 2.0],
                v * 3.0,
                &[v + 1.0, 0.5],
                k == 2,
                k == 5,
            )
            .unwrap();
            buf.save(&path).unwrap();
            let back = ReplayBuffer::load(&path, 4, 2, 1).unwrap();
            assert_eq!(
                format!("{back:?}"),
                format!("{buf:?}"),
                "after {} pushes",
                k + 1
            );
        }
        let err = ReplayBuffer::load(&path, 4, 3, 1).unwrap_err().to_string();
        assert!(err.contains("the agent 4 of 3 and 1"), "{err}");
        assert!(ReplayBuffer::load(&path, usize::MAX, 2, 1).is_err());
        std::fs::write(&path, b"not safetensors").unwrap();
        let err = ReplayBuffer::load(&path, 4, 2, 1).unwrap_err().to_string();
        assert!(err.contains("not a replay buffer"), "{err}");
    }

    #[test]
    fn wrong_sizes_and_empty_sampling_are_errors() {
        let mut buf = ReplayBuffer::new(2, 2, 1).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        assert!(buf.sample_into(1, &mut rng, &mut Batch::default()).is_err());
        assert!(
            buf.push(&[0.0], &[0.0], 0.0, &[0.0, 0.0], false, false)
                .is_err()
        );
        assert!(
            buf.push(&[0.0; 2], &[0.0; 2], 0.0, &[0.0; 2], false, false)
                .is_err()
        );
        assert!(ReplayBuffer::new(0, 1, 1).is_err());
    }
}
