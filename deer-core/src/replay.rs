//! [`ReplayBuffer`]: a fixed-capacity ring of transitions for off-policy agents.

use rand::Rng;

use crate::error::{Error, Result};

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
