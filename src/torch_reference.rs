//! Running a PyTorch reference script of a benchmark (deer's own and plugins' benches,
//! e.g. the td3 plugin's `td3-bench`): the script is embedded in the binary
//! and run with a Python that has torch (deer's own venv has none), in a scratch folder.

use std::process::Command;

use crate::{Error, Result};

/// Runs `script` (Python source) with `python -I -c` and `args`, and returns the
/// `median_us` of the one JSON line it prints.
pub fn median_micros(python: &str, script: &str, args: &[String]) -> Result<f64> {
    let scratch = tempfile::tempdir().map_err(|e| Error::Other(e.to_string()))?;
    let output = Command::new(python)
        .current_dir(scratch.path())
        .args(["-I", "-c", script])
        .args(args)
        .output()
        .map_err(|e| Error::Other(format!("cannot run {python}: {e}")))?;
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let last = stderr.lines().last().unwrap_or("no message");
        return Err(Error::Other(format!("{python}: {last}")));
    }
    let line = String::from_utf8_lossy(&output.stdout);
    let value: serde_json::Value = serde_json::from_str(line.trim())
        .map_err(|e| Error::Other(format!("the PyTorch script printed {line:?}: {e}")))?;
    value["median_us"]
        .as_f64()
        .ok_or_else(|| Error::Other(format!("the PyTorch script printed no median: {line}")))
}

/// Arguments `--name value` for a reference script's argument parser.
pub fn script_args(pairs: &[(&str, usize)]) -> Vec<String> {
    pairs
        .iter()
        .flat_map(|(name, value)| [format!("--{name}"), value.to_string()])
        .collect()
}

/// The arguments of a reference script's benchmark mode: `--bench`, then
/// [`script_args`].
pub fn bench_mode_args(pairs: &[(&str, usize)]) -> Vec<String> {
    std::iter::once("--bench".to_string())
        .chain(script_args(pairs))
        .collect()
}

/// [`bench_mode_args`]' name before (CHANGELOG.md).
#[deprecated(since = "0.1.0", note = "renamed `bench_mode_args`")]
pub fn bench_flags(pairs: &[(&str, usize)]) -> Vec<String> {
    bench_mode_args(pairs)
}

/// [`script_args`]' name before (CHANGELOG.md).
#[deprecated(since = "0.1.0", note = "renamed `script_args`")]
pub fn flags(pairs: &[(&str, usize)]) -> Vec<String> {
    script_args(pairs)
}

/// What a benchmark's row says in place of PyTorch's figures when its script could not
/// run (`error` is why).
pub fn unavailable(error: &Error) -> String {
    format!("(PyTorch unavailable: {error}; pass --torch-python with a python that has torch)")
}

/// Prints `title`, then for 1 and 2 threads deer's median ms per operation
/// (`ours(threads)`, in µs) beside the reference's (`script` run with `--bench`,
/// `--threads`, `--repeats` and `shape`) and PyTorch's time over deer's, each thread count
/// running both back to back; without PyTorch, deer's alone with the reason.
pub fn print_side_by_side(
    title: String,
    torch_python: &str,
    script: &str,
    repeats: usize,
    shape: &[(&str, usize)],
    ours: impl Fn(usize) -> Result<f64>,
) -> Result<()> {
    deer_run::output::print_lines([
        title,
        format!(
            "{:<8} {:>12} {:>12} {:>14}",
            "threads", "deer ms", "PyTorch ms", "PyTorch/deer"
        ),
    ])?;
    for threads in [1, 2] {
        let mine = ours(threads)?;
        let mut pairs = vec![("threads", threads), ("repeats", repeats)];
        pairs.extend_from_slice(shape);
        let line = match median_micros(torch_python, script, &bench_mode_args(&pairs)) {
            Ok(theirs) => format!(
                "{threads:<8} {:>12.2} {:>12.2} {:>13.2}x",
                mine / 1e3,
                theirs / 1e3,
                theirs / mine
            ),
            Err(e) => format!(
                "{threads:<8} {:>12.2} {:>12} {:>14}   {}",
                mine / 1e3,
                "-",
                "-",
                unavailable(&e)
            ),
        };
        deer_run::output::print_lines([line])?;
    }
    Ok(())
}
