//! `deer env`: environment tools.

use std::process::ExitCode;

use clap::Subcommand;

use crate::env_tools;

/// Environment tools: check a native port against gymnasium.
#[derive(Debug, clap::Args)]
pub struct EnvArgs {
    #[command(subcommand)]
    command: EnvCommand,
}

#[derive(Debug, Subcommand)]
enum EnvCommand {
    /// Step a native env and its gymnasium original from shared states with the same
    /// random actions, and print the largest differences (0 means bit-identical).
    Verify {
        /// The native env plugin, e.g. `half_cheetah` (default arguments).
        name: String,
        /// Steps to compare (a new episode, from gymnasium's reset state, whenever one ends).
        #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
        steps: u64,
        /// Seed of the actions and of gymnasium's resets.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

impl EnvArgs {
    /// Runs the env tool; its exit code is the tool's (see [`env_tools::verify`]).
    pub fn execute(self) -> crate::Result<ExitCode> {
        match self.command {
            EnvCommand::Verify { name, steps, seed } => env_tools::verify(&name, steps, seed),
        }
    }
}
