//! Helpers shared by the integration tests that run the `deer` binary.

#![allow(dead_code, clippy::unwrap_used)] // each test file uses some of them

use std::path::Path;
use std::process::{Command, Output};

/// Runs `deer args...` in `cwd` and waits for it.
pub fn deer(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_deer"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

/// The run's stdout, as text.
pub fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The run's stderr, as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A run folder's `metrics.csv` rows less the wall-clock ones (`time/...`), which differ
/// between any two runs; everything else must not.
pub fn metrics_without_timings(run_dir: &Path) -> Vec<String> {
    std::fs::read_to_string(run_dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.contains(",time/"))
        .map(str::to_string)
        .collect()
}
