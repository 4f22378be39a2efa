//! DC/AC's loss on a batch of sub-trajectories: the backup length of each row
//! ([`backup_lengths`]), partial trajectory resampling, the soft n-step value target, the
//! critics' and the actor's losses ([`losses`]). The module doc of [`super`] derives the
//! backup length in deer's terms.

use burn::module::Module;
use burn::prelude::*;
use deer_core::{Error, Result};
use deer_nn::autodiff::{matrix, plain_device, train_device, values};
use deer_nn::burn;

use super::networks::{Critics, DcacNets};
use super::replay::WindowBatch;

/// The sizes of an augmented input: `S` state values, `K` action slots of `A` values
/// (then the one-hot delay over `0..=K`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InputShape {
    /// `S`.
    pub state_dim: usize,
    /// `A`.
    pub action_dim: usize,
    /// `K`.
    pub slots: usize,
}

impl InputShape {
    /// `F = S + K·A + K + 1`.
    pub fn width(&self) -> usize {
        super::replay::feature_dim(self.state_dim, self.action_dim, self.slots)
    }
}

/// The loss's coefficients (the spec's fields of the same names).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossSettings {
    /// `γ`.
    pub gamma: f64,
    /// The factor of every reward.
    pub reward_scale: f64,
    /// The factor of every `−log π` term.
    pub entropy_scale: f64,
    /// The actor loss's weight; the critics' is `1 − actor_weight`.
    pub actor_weight: f64,
}

/// Each row's backup length `n`: the target sums the transitions `0..=n` and bootstraps
/// from input `n + 1`. The largest `n ≤ length − 1` such that every transition `i ≤ n`
/// has a held state older than the window (`age_i ≥ i + 1`: its reward's action was taken
/// before the window, so no resampled action changed it) and the bootstrap input's held
/// state is no newer than the window's start (`age_{n+1} ≥ n + 1`).
///
/// # Errors
/// For a row whose first input holds no delay (age 0): its first reward depends on the
/// action being resampled, which a state-value critic cannot account for.
pub fn backup_lengths(batch: &WindowBatch) -> Result<Vec<usize>> {
    let width = batch.steps + 1;
    batch
        .lengths
        .iter()
        .enumerate()
        .map(|(b, &len)| {
            let age = |i: usize| batch.ages[b * width + i] as usize;
            let clean = (0..len).take_while(|&i| age(i) > i).count();
            match clean {
                0 => Err(Error::Other(
                    "dcac: an information state of delay 0 in the replay: DC/AC needs \
                     observation delays of at least 1 step (d_I >= 1)"
                        .into(),
                )),
                m if age(m) >= m => Ok(m - 1),
                1 => Err(Error::Other(
                    "dcac: a state received undelayed right after a delayed one: no backup \
                     of even one step is unbiased (d_I >= 1 is needed)"
                        .into(),
                )),
                m => Ok(m - 2),
            }
        })
        .collect()
}

/// The losses of one update and the target they were built on.
pub struct LossTerms {
    /// The value target `y` of each row, `[B, 1]` (no gradient).
    pub target: Tensor<2>,
    /// `Σ_c mean (V_c(x_0) − y)²`.
    pub critic: Tensor<1>,
    /// `−mean [Σ_{i≤n} γ^i (−entropy_scale · log π(ã_i | x̃_i)) + γ^{n+1} (1 − done) min_c V_c(x̃_{n+1})]`,
    /// the critics' weights frozen.
    pub actor: Tensor<1>,
    /// `actor_weight · actor + (1 − actor_weight) · critic`.
    pub total: Tensor<1>,
}

/// `[B, W]` of step `i` of a `[B, L + 1, W]` row-major buffer.
fn step_rows(values: &[f32], rows: usize, steps: usize, width: usize, i: usize) -> Vec<f32> {
    (0..rows)
        .flat_map(|b| {
            let at = (b * (steps + 1) + i) * width;
            values[at..at + width].iter().copied()
        })
        .collect()
}

/// `x_i` with its newest `min(i, z_i)` action slots replaced by the resampled actions,
/// slot `s` taking `ã_{i-1-s}` (`resampled` holds `ã_0 .. ã_{i-1}`).
fn resampled_input(
    x: Tensor<2>,
    resampled: &[Tensor<2>],
    delays: &[usize],
    shape: &InputShape,
    device: &Device,
) -> Tensor<2> {
    let (s, a, k) = (shape.state_dim, shape.action_dim, shape.slots);
    let i = resampled.len();
    if i == 0 {
        return x;
    }
    let rows = delays.len();
    let mut parts = vec![x.clone().narrow(1, 0, s)];
    for slot in 0..k {
        let old = x.clone().narrow(1, s + slot * a, a);
        if slot < i {
            let held: Vec<f32> = delays
                .iter()
                .map(|&z| if slot < z { 1.0 } else { 0.0 })
                .collect();
            let held = matrix(held, rows, 1, device);
            let new = resampled[i - 1 - slot].clone();
            // `held · new + (1 − held) · old`: exactly `new` or `old` in every row.
            let kept = held.clone().neg().add_scalar(1.0);
            parts.push(new * held + old * kept);
        } else {
            parts.push(old);
        }
    }
    parts.push(x.narrow(1, s + k * a, k + 1));
    Tensor::cat(parts, 1)
}

/// The losses of `batch` with backup lengths `backups` ([`backup_lengths`]), for the
/// networks `nets` (on [`train_device`]) and the target critics `targets`, the
/// resampling drawing `noise` (standard normal, `[L, B, A]`, step-major).
///
/// # Errors
/// If `noise` or `backups` do not fit the batch, or a tensor cannot be read.
pub fn losses(
    nets: &DcacNets,
    targets: &Critics,
    batch: &WindowBatch,
    backups: &[usize],
    noise: &[f32],
    shape: &InputShape,
    settings: &LossSettings,
) -> Result<LossTerms> {
    let (rows, l, f, a) = (batch.rows, batch.steps, shape.width(), shape.action_dim);
    if rows == 0 {
        return Err(Error::Other("dcac: a batch of no rows".into()));
    }
    if noise.len() != l * rows * a || backups.len() != rows {
        return Err(Error::Other(format!(
            "dcac: {} noise values and {} backup lengths for {rows} rows of {l} steps",
            noise.len(),
            backups.len()
        )));
    }
    let train = train_device();
    let plain = plain_device();
    // Steps 0..=last: samples at 0..last, bootstrap inputs up to last.
    let last = backups.iter().map(|n| n + 1).max().unwrap_or(1);
    let gamma = settings.gamma as f32;
    let done: Vec<bool> = (0..rows)
        .map(|b| batch.terminated[b] && backups[b] + 1 == batch.lengths[b])
        .collect();
    // W[b, i] = γ^i for i ≤ n_b (rewards, entropy); U[b, i] = γ^i (1 − done_b) at n_b + 1.
    let coefficient = |i: usize, sum: bool| -> Vec<f32> {
        (0..rows)
            .map(|b| {
                let n = backups[b];
                let on = if sum { i <= n } else { i == n + 1 && !done[b] };
                if on { gamma.powi(i as i32) } else { 0.0 }
            })
            .collect()
    };

    let mut resampled: Vec<Tensor<2>> = Vec::with_capacity(last);
    let mut actor_sum = Tensor::<2>::zeros([rows, 1], &train);
    let mut target_sum = Tensor::<2>::zeros([rows, 1], &plain);
    let frozen = nets.critics.clone().no_grad();
    for i in 0..=last {
        let delays: Vec<usize> = (0..rows).map(|b| batch.delays[b * (l + 1) + i]).collect();
        let x = matrix(step_rows(&batch.inputs, rows, l, f, i), rows, f, &train);
        let x = resampled_input(x, &resampled, &delays, shape, &train);
        if i >= 1 {
            let u = coefficient(i, false);
            if u.iter().any(|&c| c != 0.0) {
                let u_train = matrix(u.clone(), rows, 1, &train);
                actor_sum = actor_sum + frozen.min(x.clone()) * u_train;
                let x_plain = matrix(values(x.clone())?, rows, f, &plain);
                target_sum = target_sum + targets.min(x_plain) * matrix(u, rows, 1, &plain);
            }
        }
        if i < last {
            let eps = matrix(
                noise[i * rows * a..(i + 1) * rows * a].to_vec(),
                rows,
                a,
                &train,
            );
            let sample = nets.actor.sample(x, eps);
            let w = coefficient(i, true);
            let entropy = sample
                .log_prob
                .clone()
                .mul_scalar(-(settings.entropy_scale as f32));
            actor_sum = actor_sum + entropy.clone() * matrix(w.clone(), rows, 1, &train);
            let rewards: Vec<f32> = (0..rows)
                .map(|b| batch.rewards[b * l + i] * settings.reward_scale as f32)
                .collect();
            let entropy = matrix(values(entropy)?, rows, 1, &plain);
            target_sum = target_sum
                + (matrix(rewards, rows, 1, &plain) + entropy) * matrix(w, rows, 1, &plain);
            resampled.push(sample.action);
        }
    }
    let target = matrix(values(target_sum.clone())?, rows, 1, &train);
    let x0 = matrix(step_rows(&batch.inputs, rows, l, f, 0), rows, f, &train);
    let (v1, v2) = nets.critics.forward(x0);
    let critic = (v1 - target.clone()).square().mean() + (v2 - target).square().mean();
    let actor = actor_sum.mean().neg();
    let w = settings.actor_weight as f32;
    let total = actor.clone().mul_scalar(w) + critic.clone().mul_scalar(1.0 - w);
    Ok(LossTerms {
        target: target_sum,
        critic,
        actor,
        total,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::dcac::networks::DcacNets;
    use deer_nn::autodiff::params;
    use rand::SeedableRng;

    /// One state value, one action value, K = 3: F = 1 + 3 + 4 = 8.
    const SHAPE: InputShape = InputShape {
        state_dim: 1,
        action_dim: 1,
        slots: 3,
    };

    /// A batch of rows of the given ages (inputs 0..=len), rewards 1, 2, 3, … per row.
    fn batch(rows: &[(&[u64], bool)]) -> WindowBatch {
        let l = rows.iter().map(|(ages, _)| ages.len() - 1).max().unwrap();
        let f = SHAPE.width();
        let mut b = WindowBatch {
            rows: rows.len(),
            steps: l,
            inputs: vec![0.0; rows.len() * (l + 1) * f],
            rewards: vec![0.0; rows.len() * l],
            ages: vec![0; rows.len() * (l + 1)],
            delays: vec![0; rows.len() * (l + 1)],
            lengths: Vec::new(),
            terminated: Vec::new(),
        };
        for (r, (ages, terminated)) in rows.iter().enumerate() {
            for (i, &age) in ages.iter().enumerate() {
                b.ages[r * (l + 1) + i] = age;
                let z = (age as usize).min(SHAPE.slots);
                b.delays[r * (l + 1) + i] = z;
                let at = (r * (l + 1) + i) * f;
                b.inputs[at] = 0.1 * i as f32;
                b.inputs[at + 1 + SHAPE.slots + z] = 1.0;
                if i + 1 < ages.len() {
                    b.rewards[r * l + i] = (i + 1) as f32;
                }
            }
            b.lengths.push(ages.len() - 1);
            b.terminated.push(*terminated);
        }
        b
    }

    #[test]
    fn backup_lengths_follow_the_ages() {
        // Constant delay 3 over 3 steps: every transition clean, bootstrap at x_3 (n = 2).
        // Delay 1: n = 0. A drop then a fresh state: ages 2, 3, 1: transitions 0, 1 clean
        // (ages > i), x_2 newer than the window start (age 1 < 2) → n = 0.
        let b = batch(&[
            (&[3, 3, 3, 3], false),
            (&[1, 1, 1, 1], false),
            (&[2, 3, 1, 1], false),
            (&[2, 2], true),
        ]);
        assert_eq!(backup_lengths(&b).unwrap(), [2, 0, 0, 0]);
        let err = backup_lengths(&batch(&[(&[0, 0], false)])).unwrap_err();
        assert!(err.to_string().contains("d_I >= 1"), "{err}");
    }

    #[test]
    fn rows_of_mixed_n_get_no_terms_past_their_own_n() {
        // Target critics that output constants (V̄_1 = 7, V̄_2 = 5: min 5), no entropy,
        // reward scale 1: y = Σ_{i≤n} γ^i r_{i} + γ^{n+1} (1 − done) 5, by hand.
        let device = train_device();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let nets = DcacNets::init(SHAPE.width(), 1, &[4], &mut rng, &device);
        let constant = |name: &str, shape: &[usize]| -> Result<Vec<f32>> {
            let n: usize = shape.iter().product();
            Ok(match name {
                "v1.layers.1.bias" => vec![7.0],
                "v2.layers.1.bias" => vec![5.0],
                _ => vec![0.0; n],
            })
        };
        let targets = params::set_named(nets.critics.valid(), &mut |n, s| constant(n, s)).unwrap();
        let b = batch(&[
            (&[3, 3, 3, 3], false), // n = 2
            (&[1, 1, 1, 1], false), // n = 0
            (&[2, 2, 2, 2], false), // n = 1
            (&[3, 3, 3], true),     // n = 1, terminal at the bootstrap
        ]);
        let backups = backup_lengths(&b).unwrap();
        assert_eq!(backups, [2, 0, 1, 1]);
        let settings = LossSettings {
            gamma: 0.5,
            reward_scale: 1.0,
            entropy_scale: 0.0,
            actor_weight: 0.2,
        };
        let noise = vec![0.0; b.steps * b.rows];
        let terms = losses(&nets, &targets, &b, &backups, &noise, &SHAPE, &settings).unwrap();
        let y = values(terms.target).unwrap();
        let expected = [
            1.0 + 0.5 * 2.0 + 0.25 * 3.0 + 0.125 * 5.0,
            1.0 + 0.5 * 5.0,
            1.0 + 0.5 * 2.0 + 0.25 * 5.0,
            1.0 + 0.5 * 2.0,
        ];
        for (got, want) in y.iter().zip(expected) {
            assert!((got - want).abs() < 1e-5, "{y:?} vs {expected:?}");
        }
    }

    #[test]
    fn the_actor_loss_reaches_the_actor_only_and_the_critic_loss_the_critics_only() {
        let device = train_device();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let nets = DcacNets::init(SHAPE.width(), 1, &[4], &mut rng, &device);
        let targets = nets.critics.valid();
        let b = batch(&[(&[3, 3, 3, 3], false), (&[2, 2, 2, 2], false)]);
        let backups = backup_lengths(&b).unwrap();
        let settings = LossSettings {
            gamma: 0.9,
            reward_scale: 5.0,
            entropy_scale: 1.0,
            actor_weight: 0.2,
        };
        let noise: Vec<f32> = (0..b.steps * b.rows)
            .map(|i| 0.3 * i as f32 - 0.5)
            .collect();
        let terms = losses(&nets, &targets, &b, &backups, &noise, &SHAPE, &settings).unwrap();
        let norm = |m: &DcacNets, grads: &burn::tensor::Gradients, actor: bool| -> f32 {
            let g = if actor {
                params::flat_gradients(&m.actor, grads).unwrap()
            } else {
                params::flat_gradients(&m.critics, grads).unwrap()
            };
            g.iter().map(|v| v.abs()).sum()
        };
        let grads = terms.actor.backward();
        assert!(norm(&nets, &grads, true) > 0.0);
        assert_eq!(norm(&nets, &grads, false), 0.0);
        let terms = losses(&nets, &targets, &b, &backups, &noise, &SHAPE, &settings).unwrap();
        let grads = terms.critic.backward();
        assert_eq!(norm(&nets, &grads, true), 0.0);
        assert!(norm(&nets, &grads, false) > 0.0);
    }
}
