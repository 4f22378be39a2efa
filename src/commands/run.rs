//! `deer run`: train from a run spec, or run the embedded default demo.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::flags::{Quiet, RunsDir, Threads};
use super::training::{report_run, train_options};
use crate::run_dir::RunStatus;
use crate::trainer::{self, RunOutcome, TrainOptions};
use crate::{Error, RunSpec};
use deer_run::output::{print_lines, to_stderr};

/// Train from a run spec; without one, run the embedded default demo.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The run spec (TOML); omit it to run the default demo.
    spec: Option<PathBuf>,
    #[command(flatten)]
    runs_dir: RunsDir,
    #[command(flatten)]
    quiet: Quiet,
    /// Stop (at the end of the episode then running, with a checkpoint to resume
    /// from) after this many steps, and exit with code 75.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    stop_after: Option<u64>,
    #[command(flatten)]
    threads: Threads,
    /// Train into exactly this folder (new, or empty) instead of a new one named after
    /// the run under --runs-dir: how a sweep runs its cells.
    #[arg(long, requires = "spec")]
    run_folder: Option<PathBuf>,
}

impl RunArgs {
    /// Trains in a pool of `--threads` threads; exits 130 (as after SIGINT) when Ctrl-C
    /// stopped the run early, and [`EXIT_STOPPED_AFTER`](super::training::EXIT_STOPPED_AFTER)
    /// when `--stop-after` did.
    pub fn execute(self) -> crate::Result<ExitCode> {
        let Self {
            spec,
            runs_dir,
            quiet,
            stop_after,
            threads,
            run_folder,
        } = self;
        let mut options = train_options(runs_dir.runs_dir, quiet.quiet, stop_after);
        options.run_folder = run_folder;
        threads.in_pool(|| run(spec.as_deref(), options))
    }
}

/// Where the embedded default spec says it comes from in messages.
const DEFAULT_ORIGIN: &str = "<embedded default spec>";

/// Where the embedded baseline of the default demo says it comes from in messages.
const BASELINE_ORIGIN: &str = "<embedded default baseline spec>";

fn origin(spec: Option<&Path>) -> String {
    spec.map_or_else(|| DEFAULT_ORIGIN.to_string(), |p| p.display().to_string())
}

fn load(spec: Option<&Path>) -> crate::Result<RunSpec> {
    match spec {
        Some(path) => RunSpec::from_file(path),
        None => RunSpec::from_toml_str(crate::DEFAULT_SPEC, DEFAULT_ORIGIN),
    }
}

/// Trains; exits as [`RunArgs::execute`] says.
fn run(spec_path: Option<&Path>, options: TrainOptions) -> crate::Result<ExitCode> {
    let spec = load(spec_path)?;
    let runs_dir = &options.runs_dir;
    if runs_dir.exists() && !runs_dir.is_dir() {
        return Err(Error::spec(format!(
            "--runs-dir {} exists and is not a folder",
            runs_dir.display()
        )));
    }
    let quiet = !options.progress;
    if spec_path.is_none() && !quiet {
        to_stderr("deer: no spec given, running the embedded default demo (configs/default.toml)");
    }
    let outcome = trainer::train(&spec, &options).map_err(|e| e.with_origin(&origin(spec_path)))?;
    let code = report_run(&outcome, spec.train.total_steps, &options)?;
    if spec_path.is_some() || outcome.summary.status == RunStatus::Interrupted {
        return Ok(code);
    }
    // The default demo: the same budget for the SACAS baseline, then both results.
    if !quiet {
        to_stderr("deer: now SACAS on the same task and budget (configs/default-sacas.toml)");
    }
    let baseline = RunSpec::from_toml_str(crate::DEFAULT_BASELINE_SPEC, BASELINE_ORIGIN)?;
    let other = trainer::train(&baseline, &options).map_err(|e| e.with_origin(BASELINE_ORIGIN))?;
    let code = report_run(&other, baseline.train.total_steps, &options)?;
    let last = |o: &RunOutcome| {
        o.summary.evals.last().map_or_else(
            || "-".to_string(),
            |e| format!("{:.1} ± {:.1}", e.mean, e.std),
        )
    };
    print_lines([format!(
        "final eval return, Pendulum with a constant delay of 4, {} steps each: DEER {}, SACAS {}",
        spec.train.total_steps,
        last(&outcome),
        last(&other)
    )])?;
    Ok(code)
}
