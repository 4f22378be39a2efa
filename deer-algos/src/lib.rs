//! deer's learning agents, each an [`deer_core::AgentSpec`] plugin.
//!
//! * `sac` ([`sac`]): Soft Actor-Critic with CleanRL's defaults, on deer-nn's fast path.
//!   SACAS is `sac` over the `augmented` encoder.
//! * `dcac` ([`dcac`]): RLRD's Delay-Correcting Actor-Critic with RLRD's defaults, on
//!   deer-nn's autodiff path.
//! * `dats` ([`dats`]): DATS, delay-aware model-based planning (PETS's probabilistic
//!   ensemble and CEM, rolled forward through the pending actions), with DATS's defaults,
//!   on deer-nn's fast path.
//! * `iql` ([`iql`]): IQL on a run's `[offline]` data, then fine-tuned online, with PEX's
//!   defaults, on deer-nn's autodiff path.
//! * `pex` ([`pex`]): PEX, IQL's offline policy frozen beside a new one, chosen between by
//!   a softmax of their values, with PEX's defaults, on deer-nn's autodiff path.

pub mod action_units;
pub mod dats;
pub mod dcac;
pub mod iql;
pub mod off_policy;
pub mod pex;
pub mod sac;

pub use dats::{Dats, DatsSpec};
pub use dcac::{Dcac, DcacSpec};
pub use sac::{Sac, SacSpec};
