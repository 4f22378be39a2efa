//! The local executor: each cell a `deer` child process, `jobs` at a time.
//!
//! Ctrl-C reaches the children too (they are in the terminal's process group): each stops
//! at the end of its episode with a checkpoint, the driver starts nothing new, waits for
//! them, and the next `deer sweep` resumes them.

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::{CellJob, CellState};
use deer_core::{Error, Result};

/// Runs `jobs` as child processes of this binary, `parallel` at a time, in order; returns
/// each cell's name with whether it completed.
pub(super) fn run(jobs: &[CellJob], parallel: usize, quiet: bool) -> Result<Vec<(String, bool)>> {
    let exe = std::env::current_exe()
        .map_err(|e| Error::Other(format!("cannot find the deer binary to run cells: {e}")))?;
    let stop = stop_flag();
    let mut running: Vec<(usize, Child, Instant)> = Vec::new();
    let mut outcomes: Vec<Option<bool>> = vec![None; jobs.len()];
    let mut next = 0;
    loop {
        while running.len() < parallel.max(1) && next < jobs.len() && !stop.load(Ordering::SeqCst) {
            let job = &jobs[next];
            if let Some(state) = job.taken_elsewhere()? {
                crate::output::print_lines([format!(
                    "[{}/{}] {}: {state} since the sweep began, skipped",
                    next + 1,
                    jobs.len(),
                    job.name
                )])?;
                outcomes[next] = Some(state == CellState::Completed);
                next += 1;
                continue;
            }
            let log = std::fs::File::create(&job.log).map_err(|e| Error::io(&job.log, e))?;
            let err = log.try_clone().map_err(|e| Error::io(&job.log, e))?;
            let child = Command::new(&exe)
                .args(&job.args)
                .stdin(Stdio::null())
                .stdout(log)
                .stderr(err)
                .spawn()
                .map_err(|e| Error::Other(format!("cannot start {}: {e}", exe.display())))?;
            if !quiet {
                crate::output::print_lines([format!(
                    "[{}/{}] {}: started",
                    next + 1,
                    jobs.len(),
                    job.name
                )])?;
            }
            running.push((next, child, Instant::now()));
            next += 1;
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
        let mut i = 0;
        while i < running.len() {
            let (index, child, started) = &mut running[i];
            match child.try_wait() {
                Ok(Some(status)) => {
                    let job = &jobs[*index];
                    outcomes[*index] = Some(status.success());
                    crate::output::print_lines([format!(
                        "[{}/{}] {}: {} ({:.0} s{})",
                        *index + 1,
                        jobs.len(),
                        job.name,
                        super::cell_result(&job.run),
                        started.elapsed().as_secs_f64(),
                        if status.success() {
                            String::new()
                        } else {
                            format!(", exit {status}; see {}", job.log.display())
                        }
                    )])?;
                    running.swap_remove(i);
                }
                Ok(None) => i += 1,
                Err(e) => return Err(Error::Other(format!("waiting for a cell: {e}"))),
            }
        }
    }
    Ok(jobs
        .iter()
        .zip(outcomes)
        .map(|(job, done)| (job.name.clone(), done.unwrap_or(false)))
        .collect())
}

/// A flag the first Ctrl-C sets (the children get it too, and stop cleanly); a second one
/// ends the driver at once.
fn stop_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let installed = ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        crate::output::to_stderr(
            "\ninterrupt: the running cells stop at the end of their episodes with a \
             checkpoint; no new cell starts (run the sweep again to continue)",
        );
    });
    if let Err(e) = installed {
        crate::output::to_stderr(&format!("warning: cannot catch Ctrl-C ({e})"));
    }
    stop
}
