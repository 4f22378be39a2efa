//! `deer bench sac-update`: deer's SAC update against PyTorch's, 1 and 2 threads.

use crate::algos::sac::bench::{UpdateShapes, update_micros};
use crate::torch_reference::{median_micros, script_args, unavailable};
use crate::{Error, Result};

/// The PyTorch reference (`scripts/bench_sac_update.py`), embedded.
const TORCH_SCRIPT: &str = include_str!("../../../scripts/bench_sac_update.py");

/// PyTorch's median µs per update with `threads` threads, run by `python`.
fn torch_micros(python: &str, shapes: UpdateShapes, threads: usize, repeats: usize) -> Result<f64> {
    let args = script_args(&[
        ("threads", threads),
        ("repeats", repeats),
        ("obs", shapes.obs),
        ("act", shapes.act),
        ("hidden", shapes.hidden),
        ("batch", shapes.batch),
    ]);
    median_micros(python, TORCH_SCRIPT, &args)
}

/// Prints both engines' medians, the ratio and GFLOP/s, at 1 and 2 threads; each thread
/// count runs deer and PyTorch back to back. Without PyTorch, deer's numbers alone.
pub fn sac_update(repeats: u64, torch_python: &str) -> Result<()> {
    let repeats = usize::try_from(repeats).map_err(|e| Error::spec(e.to_string()))?;
    let shapes = UpdateShapes::default();
    let gflop = shapes.flops_per_update() / 1e9;
    deer_run::output::print_lines([
        format!(
            "SAC update, obs {} act {} hidden {}x{} batch {}: median µs per update of {repeats} \
             pairs ({gflop:.3} GFLOP of matmul per update)",
            shapes.obs, shapes.act, shapes.hidden, shapes.hidden, shapes.batch
        ),
        format!(
            "{:<8} {:>12} {:>12} {:>16} {:>12} {:>12}",
            "threads", "deer µs", "PyTorch µs", "PyTorch/deer", "deer GF/s", "torch GF/s"
        ),
    ])?;
    for threads in [1, 2] {
        let ours = update_micros(shapes, threads, repeats)?;
        let line = match torch_micros(torch_python, shapes, threads, repeats) {
            Ok(theirs) => format!(
                "{threads:<8} {ours:>12.0} {theirs:>12.0} {:>15.2}x {:>12.1} {:>12.1}",
                theirs / ours,
                gflop / (ours * 1e-6),
                gflop / (theirs * 1e-6)
            ),
            Err(e) => format!(
                "{threads:<8} {ours:>12.0} {:>12} {:>16} {:>12.1} {:>12}   {}",
                "-",
                "-",
                gflop / (ours * 1e-6),
                "-",
                unavailable(&e)
            ),
        };
        deer_run::output::print_lines([line])?;
    }
    Ok(())
}
