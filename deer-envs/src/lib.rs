//! deer's environments, each an [`deer_core::EnvSpec`] plugin.
//!
//! * `pendulum`: gymnasium's Pendulum-v1, natively.

pub mod pendulum;

pub use pendulum::{Pendulum, PendulumSpec};
