//! `deer report`: the final eval returns of run folders, grouped over seeds.

use std::path::PathBuf;
use std::process::ExitCode;

use super::flags::ReferenceReturns;

/// Print the final eval returns of run folders grouped over seeds (mean ± std), with
/// the paper's normalized score (mean ± variance) given the two reference returns.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Run folders, or folders of run folders (e.g. `runs`).
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    #[command(flatten)]
    returns: ReferenceReturns,
}

impl ReportArgs {
    /// Prints the report (see [`crate::report::report`]).
    pub fn execute(self) -> crate::Result<ExitCode> {
        let normalization = self.returns.normalization()?;
        crate::report::report(&self.paths, normalization).map(|()| ExitCode::SUCCESS)
    }
}
