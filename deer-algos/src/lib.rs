//! deer's learning agents, each an [`deer_core::AgentSpec`] plugin.
//!
//! * `sac` ([`sac`]): Soft Actor-Critic with CleanRL's defaults. SACAS is `sac` over the
//!   `augmented` encoder.

pub mod sac;

pub use sac::{Sac, SacSpec};
