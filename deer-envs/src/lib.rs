//! deer's environments, each an [`deer_core::EnvSpec`] plugin.
//!
//! * `pendulum`: gymnasium's Pendulum-v1, natively.
//! * feature `mujoco` (default): [`mujoco`], gymnasium's v5 MuJoCo envs natively.
//! * feature `python` (default): [`python`], any gymnasium env through embedded Python.

#[cfg(feature = "mujoco")]
pub mod mujoco;
pub mod numpy_sum;
pub mod pendulum;
#[cfg(feature = "python")]
pub mod python;

mod spec_fields;

pub use pendulum::{Pendulum, PendulumSpec};
