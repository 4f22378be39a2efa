//! `deer report`: the final eval returns of run folders (or those at one step), grouped over
//! seeds, as a table, and the paper's table (Markdown, CSV) and figures (PNG, SVG) written
//! to a folder.

use std::path::PathBuf;
use std::process::ExitCode;

use super::flags::ReferenceReturns;
use crate::report::{Report, ReturnAt};

/// Print the final eval returns of run folders grouped over seeds (mean ± std), with
/// the paper's normalized score (mean ± variance) given the two reference returns; write
/// `report.md`, `report.csv`, learning curves and return-vs-value plots (PNG and SVG) into
/// `--out`, by default into the folder of a sweep given alone.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Run folders, folders of run folders (e.g. `runs`), or a sweep's folder.
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    /// The folder to write the table and figures to (default: a sweep's own folder; none
    /// for other runs).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    returns: ReferenceReturns,
    /// Take each run's evaluation at this env step instead of its last one (runs of
    /// different budgets compared at one step; a run without an evaluation there is
    /// skipped, one still going is counted).
    #[arg(long, value_name = "STEP")]
    at_step: Option<u64>,
}

impl ReportArgs {
    /// Prints the report, then writes its files.
    pub fn execute(self) -> crate::Result<ExitCode> {
        let normalization = self.returns.normalization()?;
        let at = self.at_step.map_or(ReturnAt::Final, ReturnAt::Step);
        let report = Report::read(&self.paths, normalization, at)?;
        deer_run::output::print_lines(report.text_lines())?;
        let out = self.out.or_else(|| match self.paths.as_slice() {
            [one] if one.join(crate::sweep::MANIFEST).is_file() => Some(one.clone()),
            _ => None,
        });
        if let Some(out) = out {
            let written = report.write(&out)?;
            deer_run::output::print_lines(
                written.iter().map(|p| format!("wrote {}", p.display())),
            )?;
        }
        Ok(ExitCode::SUCCESS)
    }
}
