//! `deer sweep`: every spec with every seed, then their report.

use std::path::PathBuf;
use std::process::ExitCode;

use super::flags::{Quiet, ReferenceReturns, RunsDir, Threads};
use super::training::train_options;

/// Train each spec with each seed, one run after another, then print the final eval
/// returns grouped over seeds (as `deer report`).
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// The run specs (TOML).
    #[arg(required = true)]
    specs: Vec<PathBuf>,
    /// The seeds, comma-separated (each replaces the spec's `seed`).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    seeds: Vec<u64>,
    #[command(flatten)]
    runs_dir: RunsDir,
    #[command(flatten)]
    returns: ReferenceReturns,
    #[command(flatten)]
    quiet: Quiet,
    #[command(flatten)]
    threads: Threads,
}

impl SweepArgs {
    /// Trains the runs in a pool of `--threads` threads, then reports them.
    pub fn execute(self) -> crate::Result<ExitCode> {
        let normalization = self.returns.normalization()?;
        let options = train_options(self.runs_dir.runs_dir, self.quiet.quiet, None);
        self.threads
            .in_pool(|| crate::report::sweep(&self.specs, &self.seeds, &options, normalization))
            .map(|()| ExitCode::SUCCESS)
    }
}
