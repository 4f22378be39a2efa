//! [`ReplayBuffer`]: a fixed-capacity ring of transitions for off-policy agents.

use std::collections::HashMap;
use std::path::Path;

use rand::Rng;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::{Error, Result};

/// The `format` metadata value of a saved buffer.
const FORMAT: &str = "deer-replay-v1";

/// A ring buffer of `(obs, action, reward, next_obs, terminated, truncated)`.
///
/// Terminations and truncations are kept apart: a learner bootstraps through a
/// truncation (the state was not terminal) but not through a termination.
#[derive(Clone, Debug)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    action_dim: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    len: usize,
    next: usize,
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
    /// An empty buffer for `capacity` transitions of the given sizes.
    pub fn new(capacity: usize, obs_dim: usize, action_dim: usize) -> Result<Self> {
        if capacity == 0 {
            return Err(Error::spec("replay buffer capacity must be at least 1"));
        }
        Ok(Self {
            capacity,
            obs_dim,
            action_dim,
            obs: vec![0.0; capacity * obs_dim],
            next_obs: vec![0.0; capacity * obs_dim],
            actions: vec![0.0; capacity * action_dim],
            rewards: vec![0.0; capacity],
            terminated: vec![false; capacity],
            truncated: vec![false; capacity],
            len: 0,
            next: 0,
        })
    }

    /// Number of stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The most transitions kept; older ones are overwritten.
    pub fn capacity(&self) -> usize {
        self.capacity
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
        let i = self.next;
        let (o, a) = (self.obs_dim, self.action_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
        self.actions[i * a..(i + 1) * a].copy_from_slice(action);
        self.rewards[i] = reward;
        self.terminated[i] = terminated;
        self.truncated[i] = truncated;
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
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
            let i = rng.random_range(0..self.len);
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
        let (n, o, a) = (self.len, self.obs_dim, self.action_dim);
        let f32_bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let bool_bytes = |v: &[bool]| v.iter().map(|&b| u8::from(b)).collect::<Vec<u8>>();
        let columns = [
            ("obs", Dtype::F32, vec![n, o], f32_bytes(&self.obs[..n * o])),
            (
                "next_obs",
                Dtype::F32,
                vec![n, o],
                f32_bytes(&self.next_obs[..n * o]),
            ),
            (
                "actions",
                Dtype::F32,
                vec![n, a],
                f32_bytes(&self.actions[..n * a]),
            ),
            (
                "rewards",
                Dtype::F32,
                vec![n],
                f32_bytes(&self.rewards[..n]),
            ),
            (
                "terminated",
                Dtype::U8,
                vec![n],
                bool_bytes(&self.terminated[..n]),
            ),
            (
                "truncated",
                Dtype::U8,
                vec![n],
                bool_bytes(&self.truncated[..n]),
            ),
        ];
        let mut views = Vec::with_capacity(columns.len());
        for (name, dtype, shape, bytes) in &columns {
            let view = TensorView::new(*dtype, shape.clone(), bytes)
                .map_err(|e| Error::Other(format!("replay buffer column `{name}`: {e}")))?;
            views.push((*name, view));
        }
        let metadata = HashMap::from([
            ("format".to_string(), FORMAT.to_string()),
            ("capacity".to_string(), self.capacity.to_string()),
            ("next".to_string(), self.next.to_string()),
            ("obs_dim".to_string(), o.to_string()),
            ("action_dim".to_string(), a.to_string()),
        ]);
        let bytes = safetensors::serialize(views, Some(metadata))
            .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
        std::fs::write(path, bytes).map_err(|e| Error::io(path, e))
    }

    /// Reads a buffer [`ReplayBuffer::save`] wrote, for an agent whose buffer has
    /// `capacity` transitions of `obs_dim`/`action_dim` elements. A file that is not one, or
    /// whose sizes disagree, is an error naming the file (checked before anything is
    /// allocated).
    pub fn load(path: &Path, capacity: usize, obs_dim: usize, action_dim: usize) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let corrupt = |what: String| {
            Error::Other(format!(
                "{}: not a replay buffer this agent can read ({what})",
                path.display()
            ))
        };
        let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| corrupt(e.to_string()))?;
        let tensors = SafeTensors::deserialize(&bytes).map_err(|e| corrupt(e.to_string()))?;
        let meta = header.metadata().clone().unwrap_or_default();
        if meta.get("format").map(String::as_str) != Some(FORMAT) {
            return Err(corrupt(format!("no `format = {FORMAT}` metadata")));
        }
        let number = |key: &str| -> Result<usize> {
            meta.get(key)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| corrupt(format!("metadata `{key}` missing or not a number")))
        };
        let sizes = (
            number("capacity")?,
            number("obs_dim")?,
            number("action_dim")?,
        );
        if sizes != (capacity, obs_dim, action_dim) {
            return Err(corrupt(format!(
                "it holds {} transitions of {}-d observations and {}-d actions, the agent \
                 {capacity} of {obs_dim} and {action_dim}",
                sizes.0, sizes.1, sizes.2
            )));
        }
        let next = number("next")?;
        let rows = tensors
            .tensor("rewards")
            .map_err(|e| corrupt(format!("column `rewards`: {e}")))?
            .shape()
            .first()
            .copied()
            .unwrap_or(0);
        let ring_ok = if rows < capacity {
            next == rows
        } else {
            rows == capacity && next < capacity
        };
        if !ring_ok {
            return Err(corrupt(format!(
                "ring position {next} with {rows} of {capacity} rows"
            )));
        }
        // `width` is `Some(w)` for `[rows, w]` columns and `None` for `[rows]` ones.
        let column = |name: &str, dtype: Dtype, width: Option<usize>| -> Result<TensorView<'_>> {
            let view = tensors
                .tensor(name)
                .map_err(|e| corrupt(format!("column `{name}`: {e}")))?;
            let expected: Vec<usize> = std::iter::once(rows).chain(width).collect();
            if view.dtype() != dtype || view.shape() != expected.as_slice() {
                return Err(corrupt(format!(
                    "column `{name}` is {:?} {:?}, expected {dtype:?} {expected:?}",
                    view.dtype(),
                    view.shape()
                )));
            }
            Ok(view)
        };
        let mut buffer = Self::new(capacity, obs_dim, action_dim)?;
        let floats = |view: TensorView<'_>, into: &mut [f32]| {
            for (dst, c) in into.iter_mut().zip(view.data().chunks_exact(4)) {
                *dst = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            }
        };
        floats(column("obs", Dtype::F32, Some(obs_dim))?, &mut buffer.obs);
        floats(
            column("next_obs", Dtype::F32, Some(obs_dim))?,
            &mut buffer.next_obs,
        );
        floats(
            column("actions", Dtype::F32, Some(action_dim))?,
            &mut buffer.actions,
        );
        floats(column("rewards", Dtype::F32, None)?, &mut buffer.rewards);
        let flags = |view: TensorView<'_>, into: &mut [bool]| {
            for (dst, &b) in into.iter_mut().zip(view.data()) {
                *dst = b != 0;
            }
        };
        flags(
            column("terminated", Dtype::U8, None)?,
            &mut buffer.terminated,
        );
        flags(column("truncated", Dtype::U8, None)?, &mut buffer.truncated);
        buffer.len = rows;
        buffer.next = next;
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
