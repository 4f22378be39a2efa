//! Helpers shared by the v5 ports: NumPy's `clip`, `linalg.norm` and the float32 control cost
//! to the bit, the model-size checks, gymnasium's reset noise laws, the `qpos[skip..]` then
//! `qvel` observation and the forward-velocity step of HalfCheetah and Swimmer.

use deer_core::{Error, Result, RewardExactness, RewardFunction, Step};
use rand_chacha::ChaCha8Rng;

use super::sim::MujocoSim;
use crate::numpy_sum::numpy_sum_of_squares;

/// `np.clip(x, lo, hi)` for float64, to the bit: a NaN in `x` or in a bound gives NaN (that
/// of `lo`, else of `hi`, else of `x`, as NumPy picks it), and a tie keeps `x` (so
/// `clip(-0.0, 0.0, 1.0)` is `-0.0`); with `lo > hi` the result is `hi`. Checked against
/// NumPy 2.4.6 on every combination of ±0, ±1, ±2, ±inf and NaN, and NaNs of both signs.
pub(crate) fn clip(x: f64, lo: f64, hi: f64) -> f64 {
    if lo.is_nan() {
        return lo;
    }
    if hi.is_nan() {
        return hi;
    }
    if x.is_nan() {
        return x;
    }
    let above = if x < lo { lo } else { x };
    if above > hi { hi } else { above }
}

/// `np.linalg.norm(x)` for a short float64 vector: `sqrt(x.dot(x))`, where the dot product is
/// OpenBLAS's `ddot`, whose scalar loop (every vector under 16 values) accumulates from 0 in
/// order: with fused multiply-adds in the kernels OpenBLAS picks on AVX-512 processors
/// (compiled for them), with a multiply then an add in the AVX2 ones. Measured against NumPy
/// 2.4.6 (scipy-openblas 0.3.31) on 3-vectors: on an Intel Xeon with AVX-512 the FMA chain
/// matched every case (a plain sum of squares about 79 % of them); on an AMD EPYC with AVX2
/// only, the plain sum matched 20 000 of 20 000. On an AMD EPYC of family 0x1a (Zen 5) with
/// AVX-512, OpenBLAS picked its Haswell kernels (`Core: Haswell`) and the plain sum matched
/// 5 000 of 5 000 (the FMA chain 4 438); forced to its SkylakeX or Cooperlake kernels there
/// (`OPENBLAS_CORETYPE`), the FMA chain matched every case, to its Zen ones the plain sum.
pub(crate) fn norm(x: &[f64]) -> f64 {
    if openblas_fuses_its_scalar_loop() {
        x.iter().fold(0.0f64, |acc, &v| v.mul_add(v, acc)).sqrt()
    } else {
        x.iter().fold(0.0f64, |acc, &v| acc + v * v).sqrt()
    }
}

/// Whether this processor gets OpenBLAS's AVX-512 kernels, whose scalar loops fuse (see
/// [`norm`]): one with AVX-512, except AMD's from family 0x1a (Zen 5) on, which OpenBLAS
/// 0.3.31 does not know and gives its Haswell kernels. Elsewhere than x86-64, as measured
/// nowhere yet, the fused form.
fn openblas_fuses_its_scalar_loop() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f") && amd_family().is_none_or(|f| f < 0x1a)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        true
    }
}

/// The processor's family (CPUID leaf 1, the extended family added to a base family of 0xf,
/// as AMD numbers them) when it is AMD's ("AuthenticAMD"), else `None`.
#[cfg(target_arch = "x86_64")]
fn amd_family() -> Option<u32> {
    use std::arch::x86_64::__cpuid;
    let vendor = __cpuid(0);
    // "Auth", "enti", "cAMD" in EBX, EDX, ECX.
    if (vendor.ebx, vendor.edx, vendor.ecx) != (0x6874_7541, 0x6974_6e65, 0x444d_4163) {
        return None;
    }
    let eax = __cpuid(1).eax;
    let base = (eax >> 8) & 0xf;
    Some(if base == 0xf {
        base + ((eax >> 20) & 0xff)
    } else {
        base
    })
}

/// `weight * np.sum(np.square(action))` for a float32 action: NumPy 2 keeps it float32 (the
/// Python float weight is cast to float32 first).
pub(crate) fn control_cost(weight: f64, action: &[f32]) -> f32 {
    weight as f32 * numpy_sum_of_squares(action)
}

/// `Ok` when the model of `env` has at least `n` generalized positions (`nq >= n`), else an
/// error naming `what` uses them (e.g. "x, z and the angle"). Every task checks this in its
/// constructor, so its indexing of `qpos` and its observation length (`nq - skip + ...`)
/// cannot go out of range.
pub(crate) fn require_positions(env: &str, sim: &MujocoSim, n: usize, what: &str) -> Result<()> {
    require(env, sim.qpos().len(), n, "positions", what)
}

/// `Ok` when the model of `env` has at least `n` generalized velocities (`nv >= n`), else an
/// error naming `what` uses them (see [`require_positions`]).
pub(crate) fn require_velocities(env: &str, sim: &MujocoSim, n: usize, what: &str) -> Result<()> {
    require(env, sim.qvel().len(), n, "velocities", what)
}

fn require(env: &str, have: usize, n: usize, kind: &str, what: &str) -> Result<()> {
    if have < n {
        return Err(Error::env(
            env,
            format!("the model has {have} generalized {kind}; it needs at least {n} ({what})"),
        ));
    }
    Ok(())
}

/// gymnasium's law for the reset noise on `qvel` (that on `qpos` is always uniform).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Noise {
    /// `U[-s, s)`: `np_random.uniform(low=-s, high=s, size=nv)`.
    Uniform,
    /// `s N(0, 1)`: `s * np_random.standard_normal(nv)`.
    Normal,
}

/// gymnasium's common `reset_model`: `init_qpos + U[-s, s)`, then `init_qvel` plus noise of
/// `qvel_law` (drawn after `qpos`, as gymnasium draws them), then `set_state`.
pub(crate) fn reset_with_noise(
    sim: &mut MujocoSim,
    rng: &mut ChaCha8Rng,
    s: f64,
    qvel_law: Noise,
) -> Result<()> {
    let qpos = MujocoSim::uniform_noise(rng, sim.init_qpos(), s);
    let qvel = match qvel_law {
        Noise::Uniform => MujocoSim::uniform_noise(rng, sim.init_qvel(), s),
        Noise::Normal => MujocoSim::normal_noise(rng, sim.init_qvel(), s),
    };
    sim.set_state(&qpos, &qvel)
}

/// The length of `qpos[skip..]` then `qvel`: `nq - skip + nv` (`skip <= nq` is checked by
/// [`require_positions`] in the task's constructor).
pub(crate) fn positions_velocities_dim(sim: &MujocoSim, skip: usize) -> usize {
    sim.qpos().len() - skip + sim.qvel().len()
}

/// `np.concatenate([qpos[skip:], qvel])`.
pub(crate) fn positions_velocities(sim: &MujocoSim, skip: usize) -> Vec<f64> {
    let mut obs = Vec::with_capacity(positions_velocities_dim(sim, skip));
    obs.extend_from_slice(&sim.qpos()[skip..]);
    obs.extend_from_slice(sim.qvel());
    obs
}

/// gymnasium's `do_simulation` framed by the x position `qpos[0]`: simulates `action` and
/// returns `(x_after - x_before) / dt` (needs `nq >= 1`, see [`require_positions`]).
pub(crate) fn simulate_x_velocity(sim: &mut MujocoSim, action: &[f32]) -> Result<f64> {
    let x_before = sim.qpos()[0];
    sim.do_simulation(action)?;
    Ok((sim.qpos()[0] - x_before) / sim.dt())
}

/// The `step` of HalfCheetah and Swimmer: reward `forward_reward_weight * ẋ` (float64) less
/// the float32 control cost (widened), never terminated; observation `qpos[skip..]` then
/// `qvel`.
pub(crate) fn forward_step(
    sim: &mut MujocoSim,
    skip: usize,
    forward_reward_weight: f64,
    ctrl_cost_weight: f64,
    action: &[f32],
) -> Result<Step> {
    let x_velocity = simulate_x_velocity(sim, action)?;
    let forward_reward = forward_reward_weight * x_velocity;
    let ctrl_cost = control_cost(ctrl_cost_weight, action);
    Ok(Step {
        obs: positions_velocities(sim, skip),
        reward: forward_reward - f64::from(ctrl_cost),
        terminated: false,
        truncated: false,
    })
}

/// The reward of [`forward_step`] from observations, for planners: `forward_reward_weight ·
/// ẋ − ctrl_cost_weight · Σ a²` with `ẋ` read from the next observation's `qvel[0]`.
///
/// Approximate: the env pays the step's mean velocity `(x_after − x_before) / dt` over its
/// frame skip, and the observation holds no x position to take that difference from, so the
/// velocity at the step's end stands in for it (as in DATS's and MBBL's cheetah cost,
/// `−obs[:, 8]`). The control cost is the env's, to the bit.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ForwardReward {
    /// Where `qvel[0]` sits in the observation (`nq − skip`).
    pub(crate) velocity_index: usize,
    /// The env's `forward_reward_weight`.
    pub(crate) forward_reward_weight: f64,
    /// The env's `ctrl_cost_weight`.
    pub(crate) ctrl_cost_weight: f64,
}

impl ForwardReward {
    /// The reward of the task whose observation is [`positions_velocities`] of `sim` with
    /// `skip` positions left out.
    pub(crate) fn of(sim: &MujocoSim, skip: usize, forward: f64, ctrl: f64) -> Self {
        Self {
            velocity_index: sim.qpos().len() - skip,
            forward_reward_weight: forward,
            ctrl_cost_weight: ctrl,
        }
    }
}

impl RewardFunction for ForwardReward {
    fn reward(&self, _state: &[f32], action: &[f32], next_state: &[f32]) -> f64 {
        let velocity = next_state
            .get(self.velocity_index)
            .map_or(f64::NAN, |&v| f64::from(v));
        self.forward_reward_weight * velocity
            - f64::from(control_cost(self.ctrl_cost_weight, action))
    }

    fn exactness(&self) -> RewardExactness {
        RewardExactness::Approximate(
            "the x velocity at the step's end (qvel[0] of the next observation) stands in for              the step's mean velocity, (x_after - x_before) / dt: the observation has no x              position",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_propagates_nan_and_keeps_ties() {
        assert!(clip(f64::NAN, -1.0, 1.0).is_nan());
        assert!(clip(0.5, f64::NAN, 1.0).is_nan());
        assert!(clip(-0.0, 0.0, 1.0).is_sign_negative());
        assert!(clip(0.0, -1.0, -0.0).is_sign_positive());
        assert_eq!(clip(-20.0, -10.0, 10.0), -10.0);
        assert_eq!(clip(20.0, -10.0, 10.0), 10.0);
        assert_eq!(clip(0.0, 1.0, -1.0), -1.0);
    }

    #[test]
    fn norm_of_a_3_4_5_triangle() {
        assert_eq!(norm(&[3.0, 4.0, 0.0]), 5.0);
        assert_eq!(norm(&[]), 0.0);
    }
}
