//! What the training commands (`run`, `resume`, `sweep`) share: their [`TrainOptions`],
//! Ctrl-C handling, and the report of a finished or stopped run with its exit code.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The exit code of a run that `--stop-after` stopped (with a checkpoint to resume from):
/// 75, `EX_TEMPFAIL` in `sysexits.h` ("try again later").
pub const EXIT_STOPPED_AFTER: u8 = 75;

use crate::run_dir::RunStatus;
use crate::trainer::{RunOutcome, TrainOptions};
use deer_run::output::{print_lines, to_stderr};

/// The options of a run into `runs_dir`: progress output unless `quiet`, stopped cleanly
/// by Ctrl-C (see [`stop_on_ctrl_c`]) or after `stop_after` steps.
pub fn train_options(runs_dir: PathBuf, quiet: bool, stop_after: Option<u64>) -> TrainOptions {
    let mut options = TrainOptions::new(runs_dir);
    options.progress = !quiet;
    options.stop = Some(stop_on_ctrl_c());
    options.stop_after = stop_after;
    options
}

/// Prints where the run is and how it ended; 130 when Ctrl-C stopped it early,
/// [`EXIT_STOPPED_AFTER`] when `--stop-after` did.
pub fn report_run(
    outcome: &RunOutcome,
    total_steps: u64,
    options: &TrainOptions,
) -> crate::Result<ExitCode> {
    let s = &outcome.summary;
    let mut lines = vec![
        format!("run folder: {}", outcome.run_dir.display()),
        format!(
            "{} steps, {} episodes, {:.0} steps/s",
            s.steps, s.episodes, s.steps_per_second
        ),
    ];
    if let Some(last) = s.evals.last() {
        lines.push(format!(
            "final eval return (true env return, {} episodes): {:.2} ± {:.2}",
            last.returns.len(),
            last.mean,
            last.std
        ));
    }
    let interrupted = s.status == RunStatus::Interrupted;
    if interrupted {
        lines.push(format!(
            "stopped after {} of {total_steps} steps; continue with: deer resume {}",
            s.steps,
            outcome.run_dir.display()
        ));
    }
    print_lines(lines)?;
    let ctrl_c = options
        .stop
        .as_ref()
        .is_some_and(|flag| flag.load(Ordering::SeqCst));
    Ok(match (interrupted, ctrl_c) {
        (false, _) => ExitCode::SUCCESS,
        (true, true) => ExitCode::from(130),
        (true, false) => ExitCode::from(EXIT_STOPPED_AFTER),
    })
}

/// The environment variable with the seconds a stopping run may take to finish its
/// episode after the first Ctrl-C or SIGTERM before it exits anyway (default 120).
const GRACE_VAR: &str = "DEER_STOP_GRACE_SECONDS";

/// A flag that the first Ctrl-C (or SIGTERM, or SIGHUP) sets (the run then stops cleanly at
/// the end of its episode, saving its checkpoint and summary); a second signal, or the
/// grace period of `DEER_STOP_GRACE_SECONDS` (default 120) running out first (an episode
/// that never ends, a Python `step` that blocks), exits at once with code 130 (the run can
/// then be resumed from its previous checkpoint).
fn stop_on_ctrl_c() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let grace = std::env::var(GRACE_VAR)
        .ok()
        .and_then(|v| v.trim().parse::<u64>().ok())
        .unwrap_or(120);
    let installed = ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        to_stderr(&format!(
            "\ninterrupt: finishing the current episode to save a checkpoint to resume from \
             (a second interrupt, or {grace} s without the episode ending, quits at once, \
             losing the steps since the last checkpoint, if any)"
        ));
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_secs(grace));
            to_stderr(&format!(
                "interrupt: the episode did not end within {grace} s ({GRACE_VAR}); quitting \
                 now, the last checkpoint stays resumable"
            ));
            std::process::exit(130);
        });
    });
    if let Err(e) = installed {
        to_stderr(&format!(
            "warning: cannot catch Ctrl-C ({e}); an interrupt will end the run abruptly"
        ));
    }
    stop
}
