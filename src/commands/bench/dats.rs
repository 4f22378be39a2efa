//! `deer bench dats-plan`: deer's DATS plan (one env step's CEM through the ensemble)
//! against the PyTorch reference's, 1 and 2 threads.

use crate::algos::dats::bench::{DatsShapes, plan_micros};
use crate::torch_reference::{bench_mode_args, median_micros, unavailable};
use crate::{Error, Result};

/// The PyTorch reference (`scripts/dats_reference.py --bench`), embedded.
const TORCH_SCRIPT: &str = include_str!("../../../scripts/dats_reference.py");

/// Prints both engines' median ms per plan, their ratio and the env steps/s a run would
/// plan at, for 1 and 2 threads, each thread count running deer and PyTorch back to back
/// (without PyTorch, deer's alone).
pub fn dats_plan(repeats: u64, torch_python: &str) -> Result<()> {
    let repeats = usize::try_from(repeats).map_err(|e| Error::spec(e.to_string()))?;
    let s = DatsShapes::default();
    deer_run::output::print_lines([
        format!(
            "DATS plan (CEM {} x {} elites x {} iterations, horizon {}, {} pending actions, \
             ensemble {} x 4x{} swish, mean propagation), state {} action {}: {:.1} GFLOP per \
             plan, median of {repeats} plans",
            s.population,
            s.elites,
            s.iterations,
            s.horizon,
            s.delay,
            s.members,
            s.hidden,
            s.state,
            s.action,
            s.flops() / 1e9
        ),
        format!(
            "{:<8} {:>10} {:>12} {:>14} {:>12} {:>11}",
            "threads", "deer ms", "PyTorch ms", "PyTorch/deer", "deer GF/s", "deer steps/s"
        ),
    ])?;
    for threads in [1, 2] {
        let ours = plan_micros(s, threads, repeats)?;
        let args = bench_mode_args(&[
            ("threads", threads),
            ("repeats", repeats),
            ("state", s.state),
            ("action", s.action),
            ("delay", s.delay),
            ("members", s.members),
            ("hidden", s.hidden),
            ("population", s.population),
            ("elites", s.elites),
            ("iterations", s.iterations),
            ("horizon", s.horizon),
        ]);
        let (gflops, steps) = (s.flops() / ours / 1e3, 1e6 / ours);
        let line = match median_micros(torch_python, TORCH_SCRIPT, &args) {
            Ok(theirs) => format!(
                "{threads:<8} {:>10.1} {:>12.1} {:>13.2}x {gflops:>12.1} {steps:>11.2}",
                ours / 1e3,
                theirs / 1e3,
                theirs / ours
            ),
            Err(e) => format!(
                "{threads:<8} {:>10.1} {:>12} {:>14} {gflops:>12.1} {steps:>11.2}   {}",
                ours / 1e3,
                "-",
                "-",
                unavailable(&e)
            ),
        };
        deer_run::output::print_lines([line])?;
    }
    Ok(())
}
