//! `deer bench pretrain`: a seq2seq training step, deer against PyTorch, 1 and 2 threads.

use crate::encoders::OnlinePrecision;
use crate::encoders::gru_model::bench::{PretrainShapes, encode_micros, train_step_micros};
use crate::torch_reference::{flags, median_micros};
use crate::{Error, Result};

/// The PyTorch reference (`scripts/gru_seq2seq_reference.py --bench`), embedded.
const TORCH_SCRIPT: &str = include_str!("../scripts/gru_seq2seq_reference.py");

/// Prints both engines' median ms per step, pairs/s and their ratio, at 1 and 2 threads;
/// each thread count runs deer and PyTorch back to back (without PyTorch, deer's alone).
/// Then the online encoder's per-step latency at `D = 8`.
pub fn pretrain(repeats: u64, torch_python: &str) -> Result<()> {
    let repeats = usize::try_from(repeats).map_err(|e| Error::spec(e.to_string()))?;
    let s = PretrainShapes::default();
    crate::cli::print_lines([
        format!(
            "seq2seq training step (forward, backward, Adam), state {} action {} K1 {} K2 {} \
             D {} batch {} (delays uniform in 1..D): median of {repeats} steps",
            s.state, s.action, s.hidden, s.embedding, s.max_delay, s.batch
        ),
        format!(
            "{:<8} {:>10} {:>12} {:>12} {:>14} {:>14}",
            "threads", "deer ms", "PyTorch ms", "PyTorch/deer", "deer pairs/s", "torch pairs/s"
        ),
    ])?;
    for threads in [1, 2] {
        let ours = train_step_micros(s, threads, repeats)?;
        let args: Vec<String> = std::iter::once("--bench".to_string())
            .chain(flags(&[
                ("threads", threads),
                ("repeats", repeats),
                ("state", s.state),
                ("action", s.action),
                ("hidden", s.hidden),
                ("embedding", s.embedding),
                ("max-delay", s.max_delay),
                ("batch", s.batch),
            ]))
            .collect();
        let rate = |micros: f64| s.batch as f64 / (micros * 1e-6);
        let line = match median_micros(torch_python, TORCH_SCRIPT, &args) {
            Ok(theirs) => format!(
                "{threads:<8} {:>10.1} {:>12.1} {:>11.2}x {:>14.0} {:>14.0}",
                ours / 1e3,
                theirs / 1e3,
                theirs / ours,
                rate(ours),
                rate(theirs)
            ),
            Err(e) => format!(
                "{threads:<8} {:>10.1} {:>12} {:>12} {:>14.0} {:>14}   (PyTorch unavailable: {e}; \
                 pass --torch-python with a python that has torch)",
                ours / 1e3,
                "-",
                "-",
                rate(ours),
                "-"
            ),
        };
        crate::cli::print_lines([line])?;
    }
    let precisions = [(OnlinePrecision::F32, "f32"), (OnlinePrecision::F16, "f16")];
    let medians = encode_micros(
        s,
        repeats.max(200),
        &precisions.map(|(precision, _)| precision),
    )?;
    for ((_, name), (incremental, fresh)) in precisions.iter().zip(medians) {
        crate::cli::print_lines([format!(
            "DEER's encoder, one info state at D = {}, online_weights = \"{name}\" (1 thread, \
             median): {incremental:.1} µs when it grew by one action (cached), {fresh:.1} µs \
             for a newly received state",
            s.max_delay
        )])?;
    }
    if !crate::nn::HalfMatrix::has_fast_kernel() {
        crate::cli::print_lines(
            ["(no AVX-512 here: \"f16\" runs element by element)".to_string()],
        )?;
    }
    Ok(())
}
