//! The Ray executor: each cell a Ray task (`num_cpus` = its thread budget) that runs this
//! `deer` binary on the cell, through `scripts/ray_sweep.py` (embedded) and a Python with
//! `ray` (the project venv's extra: `scripts/setup-python --extras ray`).
//!
//! On a cluster, every node needs this binary at the same path, the working folder at the
//! same path (the specs a cell names are relative to it), and the sweep's folder on a file
//! system every node and the driver share; the tasks write their run folders there and the
//! driver reads them when the tasks end.

use std::io::BufRead;
use std::path::Path;
use std::process::{Command, Stdio};

use serde::{Deserialize, Serialize};

use super::CellJob;
use deer_core::{Error, Result};

/// The Ray driver, embedded so that the binary alone runs a Ray sweep.
const DRIVER: &str = include_str!("../../../scripts/ray_sweep.py");

/// The environment variable naming the Python with `ray` (default: the project venv's).
pub const PYTHON_VAR: &str = "DEER_RAY_PYTHON";

/// The file the driver reads.
#[derive(Serialize)]
struct JobFile<'a> {
    exe: String,
    cwd: String,
    num_cpus: usize,
    jobs: &'a [CellJob],
}

/// A line the driver prints for each finished cell.
#[derive(Deserialize)]
struct Finished {
    name: String,
    rc: i64,
    error: Option<String>,
}

/// The Python a Ray sweep runs: `$DEER_RAY_PYTHON`, else the project venv's (the one
/// this binary was built with; `.venv/bin/python` in a build without Python).
pub fn default_python() -> std::path::PathBuf {
    std::env::var_os(PYTHON_VAR).map_or_else(
        || std::path::PathBuf::from(option_env!("DEER_PYTHON").unwrap_or(".venv/bin/python")),
        std::path::PathBuf::from,
    )
}

/// Runs `jobs` as Ray tasks on the cluster at `address` (a new local Ray when `None`),
/// with the driver written into `folder`; each cell's name with whether it completed.
pub(super) fn run(
    jobs: &[CellJob],
    folder: &Path,
    address: Option<&str>,
    python: &Path,
) -> Result<Vec<(String, bool)>> {
    let missing = || {
        Error::spec(format!(
            "--executor ray needs a Python with ray: {} has none; install the extra with \
             scripts/setup-python --extras ray, or name another Python in {PYTHON_VAR}",
            python.display()
        ))
    };
    let probe = Command::new(python)
        .args(["-c", "import ray"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    if !probe.is_ok_and(|s| s.success()) {
        return Err(missing());
    }
    let exe = std::env::current_exe()
        .map_err(|e| Error::Other(format!("cannot find the deer binary: {e}")))?;
    let cwd =
        std::env::current_dir().map_err(|e| Error::Other(format!("no working folder: {e}")))?;
    let absolute = |p: &Path| {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            cwd.join(p)
        }
    };
    let jobs: Vec<CellJob> = jobs
        .iter()
        .map(|j| CellJob {
            log: absolute(&j.log),
            ..j.clone()
        })
        .collect();
    let file = JobFile {
        exe: super::path_arg(&exe)?,
        cwd: super::path_arg(&cwd)?,
        num_cpus: std::thread::available_parallelism().map_or(1, usize::from),
        jobs: &jobs,
    };
    let job_path = folder.join("ray-jobs.json");
    let driver_path = folder.join("ray_sweep.py");
    let json = serde_json::to_vec_pretty(&file).map_err(|e| Error::Other(e.to_string()))?;
    crate::run_dir::RunDir::write_atomic(&job_path, &json)?;
    crate::run_dir::RunDir::write_atomic(&driver_path, DRIVER.as_bytes())?;
    let mut command = Command::new(python);
    command
        .arg(&driver_path)
        .arg("--jobs")
        .arg(&job_path)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    if let Some(address) = address {
        command.args(["--address", address]);
    }
    let mut child = command
        .spawn()
        .map_err(|e| Error::Other(format!("cannot start {}: {e}", python.display())))?;
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| Error::Other("the Ray driver has no output".into()))?;
    let mut outcomes = Vec::with_capacity(jobs.len());
    for line in std::io::BufReader::new(stdout).lines() {
        let line = line.map_err(|e| Error::Other(format!("reading the Ray driver: {e}")))?;
        let Ok(done) = serde_json::from_str::<Finished>(&line) else {
            crate::output::to_stderr(&format!("ray: {line}"));
            continue;
        };
        let Some(job) = jobs.iter().find(|j| j.name == done.name) else {
            continue;
        };
        crate::output::print_lines([format!(
            "[{}/{}] {}: {}{}",
            outcomes.len() + 1,
            jobs.len(),
            done.name,
            super::cell_result(&job.run),
            match (&done.error, done.rc) {
                (Some(e), _) => format!(" (Ray: {e})"),
                (None, 0) => String::new(),
                (None, rc) => format!(" (exit {rc}; see {})", job.log.display()),
            }
        )])?;
        outcomes.push((done.name, done.rc == 0));
    }
    let status = child
        .wait()
        .map_err(|e| Error::Other(format!("waiting for the Ray driver: {e}")))?;
    if !status.success() && outcomes.len() < jobs.len() {
        return Err(Error::Other(format!(
            "the Ray driver ({}) ended with {status} after {} of {} cells",
            driver_path.display(),
            outcomes.len(),
            jobs.len()
        )));
    }
    for job in &jobs {
        if !outcomes.iter().any(|(n, _)| n == &job.name) {
            outcomes.push((job.name.clone(), false));
        }
    }
    Ok(outcomes)
}
