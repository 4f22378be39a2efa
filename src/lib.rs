//! **deer**: reinforcement learning under observation delays.
//!
//! This crate gathers the workspace: the kernel's vocabulary at its root (from
//! `deer-core`: [`Env`], [`DelayModel`], [`DelayedEnv`], [`Encoder`], [`Agent`], ...), the
//! run machinery beside it (from `deer-run`: [`RunSpec`], [`trainer`], [`run_dir`],
//! [`SweepSpec`], ...), the built-in plugins in [`envs`], [`encoders`] and [`algos`], the
//! network toolkit in [`nn`] (burn re-exported as [`nn::burn`]: a plugin needs no burn of
//! its own), and the `deer` command line in [`cli`], which a plugin crate can reuse as its
//! own binary. A plugin reaches deer through these paths only; `CHANGELOG.md` says what
//! moved and what a plugin author edits.

pub mod cli;
mod commands;
mod env_tools;
mod logger;
mod minari_tools;
pub mod torch_reference;

pub use deer_algos as algos;
pub use deer_core::*;
pub use deer_encoders as encoders;
pub use deer_envs as envs;
pub use deer_run::*;

/// Delay traces (the kernel's [`deer_core::trace`]) and reading a delay spec file for one
/// (`deer_run`'s [`deer_run::run_spec::parse_delay_file`]): the path plugins used before
/// the two moved apart.
pub mod trace {
    pub use deer_core::trace::*;
    pub use deer_run::run_spec::parse_delay_file;
}
pub use deer_nn as nn;

/// The embedded default run spec: what `deer run` runs without an argument (DEER).
pub const DEFAULT_SPEC: &str = include_str!("../configs/default.toml");

/// The embedded baseline of the default demo: SACAS with [`DEFAULT_SPEC`]'s budget, which
/// `deer run` without an argument runs second.
pub const DEFAULT_BASELINE_SPEC: &str = include_str!("../configs/default-sacas.toml");
