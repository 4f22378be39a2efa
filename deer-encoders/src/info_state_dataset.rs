//! [`InfoStateDataset`]: the seq2seq's supervised pairs, made from undelayed trajectories.
//!
//! For every episode, every delay `d` in `1..=D` and every `t` with `t + d <= T`, the input
//! is the information state `(s_t, a_t, ..., a_{t+d-1})` and the label the states it leads
//! to, `(s_{t+1}, ..., s_{t+d})` (paper §4.1 and its pseudocode). No pair crosses an episode
//! end. Pairs are indices into the trajectories, padded into arrays only per batch
//! ([`InfoStateDataset::batch`]): HalfCheetah's 510 episodes at `D = 8` are four million
//! pairs, 3 GB padded.

use deer_core::{Error, Result, Trajectories};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// One pair: where its first state and action are, and its delay.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pair {
    /// The row of `s_t` in [`Trajectories::observations`].
    pub obs_row: usize,
    /// The row of `a_t` in [`Trajectories::actions`].
    pub action_row: usize,
    /// The delay `d` (actions held, states to predict).
    pub delay: usize,
}

pub use deer_nn::seq2seq::Seq2SeqBatch;

use crate::state_normalization::StateNormalization;

/// The pairs of a set of trajectories, split into training and validation by episode.
#[derive(Clone, Debug)]
pub struct InfoStateDataset {
    data: Trajectories,
    max_delay: usize,
    train: Vec<Pair>,
    validation: Vec<Pair>,
    /// Per episode, whether it is held out.
    is_validation: Vec<bool>,
    /// What batches standardise their states with, if anything.
    normalization: Option<StateNormalization>,
}

impl InfoStateDataset {
    /// Every pair of `data` for delays `1..=max_delay`; a `validation_fraction` of the
    /// episodes (at least one when there are two or more and the fraction is positive),
    /// drawn with `seed`, holds the validation pairs.
    pub fn new(
        data: Trajectories,
        max_delay: usize,
        validation_fraction: f64,
        seed: u64,
    ) -> Result<Self> {
        if max_delay == 0 {
            return Err(Error::spec(
                "the maximum delay of an info-state dataset must be at least 1",
            ));
        }
        if !(0.0..1.0).contains(&validation_fraction) {
            return Err(Error::spec(format!(
                "validation_fraction must be in [0, 1), got {validation_fraction}"
            )));
        }
        let episodes = data.episodes();
        let mut order: Vec<usize> = (0..episodes).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        let mut held_out = (validation_fraction * episodes as f64).round() as usize;
        if validation_fraction > 0.0 && episodes >= 2 {
            held_out = held_out.clamp(1, episodes - 1);
        }
        let mut is_validation = vec![false; episodes];
        for &k in &order[..held_out] {
            is_validation[k] = true;
        }
        let (mut train, mut validation) = (Vec::new(), Vec::new());
        let (mut obs_row, mut action_row) = (0, 0);
        for (k, &len) in data.episode_lengths().iter().enumerate() {
            let pairs = if is_validation[k] {
                &mut validation
            } else {
                &mut train
            };
            for delay in 1..=max_delay.min(len) {
                pairs.extend((0..=len - delay).map(|t| Pair {
                    obs_row: obs_row + t,
                    action_row: action_row + t,
                    delay,
                }));
            }
            obs_row += len + 1;
            action_row += len;
        }
        Ok(Self {
            data,
            max_delay,
            train,
            validation,
            is_validation,
            normalization: None,
        })
    }

    /// The same pairs, their batches' states (inputs and targets) standardised with the
    /// statistics of the training episodes' states (never the held-out ones).
    pub fn with_state_normalization(mut self) -> Result<Self> {
        let s = self.data.obs_dim();
        let mut rows = Vec::new();
        let mut obs_row = 0;
        for (k, &len) in self.data.episode_lengths().iter().enumerate() {
            if !self.is_validation[k] {
                rows.extend(obs_row..obs_row + len + 1);
            }
            obs_row += len + 1;
        }
        let observations = self.data.observations();
        let stats = StateNormalization::of_rows(
            rows.iter().map(|&r| &observations[r * s..(r + 1) * s]),
            s,
        )?;
        self.normalization = Some(stats);
        Ok(self)
    }

    /// The statistics batches are standardised with, if any.
    pub fn normalization(&self) -> Option<&StateNormalization> {
        self.normalization.as_ref()
    }

    /// Whether episode `k` is held out for validation.
    pub fn is_validation_episode(&self, k: usize) -> bool {
        self.is_validation.get(k).copied().unwrap_or(false)
    }

    /// The trajectories the pairs index.
    pub fn trajectories(&self) -> &Trajectories {
        &self.data
    }

    /// The padded length `D`.
    pub fn max_delay(&self) -> usize {
        self.max_delay
    }

    /// The training pairs.
    pub fn train(&self) -> &[Pair] {
        &self.train
    }

    /// The validation pairs.
    pub fn validation(&self) -> &[Pair] {
        &self.validation
    }

    /// `pairs` padded into one batch.
    pub fn batch(&self, pairs: &[Pair]) -> Seq2SeqBatch {
        let (s, a, d) = (self.data.obs_dim(), self.data.action_dim(), self.max_delay);
        let (observations, actions) = (self.data.observations(), self.data.actions());
        let n = pairs.len();
        let mut batch = Seq2SeqBatch {
            states: Vec::with_capacity(n * s),
            actions: vec![0.0; n * d * a],
            targets: vec![0.0; n * d * s],
            delays: Vec::with_capacity(n),
            max_delay: d,
            state_dim: s,
            action_dim: a,
        };
        for (b, pair) in pairs.iter().enumerate() {
            let k = pair.delay;
            batch
                .states
                .extend_from_slice(&observations[pair.obs_row * s..(pair.obs_row + 1) * s]);
            batch.actions[b * d * a..(b * d + k) * a]
                .copy_from_slice(&actions[pair.action_row * a..(pair.action_row + k) * a]);
            batch.targets[b * d * s..(b * d + k) * s]
                .copy_from_slice(&observations[(pair.obs_row + 1) * s..(pair.obs_row + 1 + k) * s]);
            batch.delays.push(k);
            if let Some(stats) = &self.normalization {
                stats.normalize(&mut batch.states[b * s..(b + 1) * s]);
                stats.normalize(&mut batch.targets[b * d * s..(b * d + k) * s]);
            }
        }
        batch
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use deer_core::trajectories::Episode;

    /// Episodes whose observation `t` of episode `e` is `[10e + t]` and action `t` is
    /// `[-(10e + t)]`.
    fn episodes(lengths: &[usize]) -> Trajectories {
        let mut data = Trajectories::new(1, 1);
        for (e, &len) in lengths.iter().enumerate() {
            let obs: Vec<f32> = (0..=len).map(|t| (10 * e + t) as f32).collect();
            let actions: Vec<f32> = (0..len).map(|t| -((10 * e + t) as f32)).collect();
            let flags = vec![false; len];
            data.push(Episode {
                observations: &obs,
                actions: &actions,
                rewards: &vec![0.0; len],
                terminated: &flags,
                truncated: &flags,
            })
            .unwrap();
        }
        data
    }

    #[test]
    fn every_delay_and_start_within_an_episode_and_none_across() {
        let set = InfoStateDataset::new(episodes(&[3, 2]), 2, 0.0, 0).unwrap();
        // Episode 0 (T = 3): d = 1 at t = 0, 1, 2; d = 2 at t = 0, 1. Episode 1 (T = 2):
        // d = 1 at t = 0, 1; d = 2 at t = 0.
        assert_eq!(set.train().len(), 3 + 2 + 2 + 1);
        assert!(set.validation().is_empty());
        let batch = set.batch(set.train());
        assert_eq!(batch.max_delay, 2);
        // The last pair of episode 0 at d = 2 is (s_1, a_1, a_2) -> (s_2, s_3).
        let i = 4;
        assert_eq!(batch.delays[i], 2);
        assert_eq!(batch.states[i], 1.0);
        assert_eq!(&batch.actions[2 * i..2 * i + 2], &[-1.0, -2.0]);
        assert_eq!(&batch.targets[2 * i..2 * i + 2], &[2.0, 3.0]);
        // Episode 1's d = 1 at t = 1: (s_1 = 11, a_1 = -11) -> s_2 = 12, then padding.
        let i = 6;
        assert_eq!((batch.delays[i], batch.states[i]), (1, 11.0));
        assert_eq!(&batch.actions[2 * i..2 * i + 2], &[-11.0, 0.0]);
        assert_eq!(&batch.targets[2 * i..2 * i + 2], &[12.0, 0.0]);
        // No pair reaches past its episode's last state.
        for p in set.train() {
            let b = set.batch(&[*p]);
            let last = b.targets[b.delays[0] - 1];
            assert!(last - b.states[0] == b.delays[0] as f32, "{p:?}");
        }
    }

    #[test]
    fn the_split_is_by_episode_and_seeded() {
        let data = episodes(&[4, 4, 4, 4, 4, 4, 4, 4, 4, 4]);
        let set = InfoStateDataset::new(data.clone(), 3, 0.2, 7).unwrap();
        let episode_of = |p: &Pair| p.obs_row / 5;
        let val: std::collections::BTreeSet<usize> =
            set.validation().iter().map(episode_of).collect();
        assert_eq!(val.len(), 2);
        assert!(set.train().iter().all(|p| !val.contains(&episode_of(p))));
        let again = InfoStateDataset::new(data.clone(), 3, 0.2, 7).unwrap();
        assert_eq!(again.validation(), set.validation());
        assert!(InfoStateDataset::new(data.clone(), 0, 0.2, 7).is_err());
        assert!(InfoStateDataset::new(data, 3, 1.0, 7).is_err());
    }

    #[test]
    fn normalised_batches_use_the_training_episodes_statistics() {
        // Episode 0 holds states 0..=3, episode 1 states 10..=12; hold out one of the two.
        let set = InfoStateDataset::new(episodes(&[3, 2]), 2, 0.5, 1).unwrap();
        let held_out = usize::from(set.is_validation_episode(1));
        let set = set.with_state_normalization().unwrap();
        let stats = set.normalization().unwrap();
        let (mean, std) = if held_out == 1 {
            (1.5f32, 1.25f32.sqrt())
        } else {
            (11.0, (2.0f32 / 3.0).sqrt())
        };
        assert!((stats.mean[0] - mean).abs() < 1e-6 && (stats.std[0] - std).abs() < 1e-6);
        let batch = set.batch(&set.train()[..1]);
        let raw = set.trajectories().observations()[set.train()[0].obs_row];
        assert!((batch.states[0] - (raw - mean) / std).abs() < 1e-6);
        assert!((batch.targets[0] - (raw + 1.0 - mean) / std).abs() < 1e-6);
        // Padding stays zero.
        assert_eq!(batch.targets[1], 0.0);
    }
}
