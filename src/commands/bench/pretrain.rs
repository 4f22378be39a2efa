//! `deer bench pretrain`: a seq2seq training step, deer against PyTorch, 1 and 2 threads.

use crate::encoders::gru_model::bench::{
    PretrainShapes, encode_micros, gru_encoders, train_step_micros,
};
use crate::encoders::model_spec::DEFAULT_MODEL;
use crate::encoders::seq2seq_encoder::Output;
use crate::encoders::{ModelShape, ModelSpec, OnlinePrecision, Seq2SeqEncoder, Seq2SeqModel};
use crate::registry::{self, PluginKind};
use crate::torch_reference::{bench_mode_args, median_micros, unavailable};
use crate::{Error, Result};

/// The PyTorch reference (`scripts/gru_seq2seq_reference.py --bench`), embedded.
const TORCH_SCRIPT: &str = include_str!("../../../scripts/gru_seq2seq_reference.py");

/// Prints both engines' median ms per step, pairs/s and their ratio, at 1 and 2 threads;
/// each thread count runs deer and PyTorch back to back (without PyTorch, deer's alone).
/// Then the online encoder's per-step latency at `D = 8`, over the GRU at both precisions
/// and over every other registered model with its defaults.
pub fn pretrain(repeats: u64, torch_python: &str) -> Result<()> {
    let repeats = usize::try_from(repeats).map_err(|e| Error::spec(e.to_string()))?;
    let s = PretrainShapes::default();
    deer_run::output::print_lines([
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
        let args = bench_mode_args(&[
            ("threads", threads),
            ("repeats", repeats),
            ("state", s.state),
            ("action", s.action),
            ("hidden", s.hidden),
            ("embedding", s.embedding),
            ("max-delay", s.max_delay),
            ("batch", s.batch),
        ]);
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
                "{threads:<8} {:>10.1} {:>12} {:>12} {:>14.0} {:>14}   {}",
                ours / 1e3,
                "-",
                "-",
                rate(ours),
                "-",
                unavailable(&e)
            ),
        };
        deer_run::output::print_lines([line])?;
    }
    let (mut labels, mut encoders) = (Vec::new(), Vec::new());
    for (precision, name) in [(OnlinePrecision::F32, "f32"), (OnlinePrecision::F16, "f16")] {
        labels.push(format!("`gru`, online_weights = \"{name}\""));
        encoders.extend(gru_encoders(s, &[precision])?);
    }
    for name in registry::names(PluginKind::Model) {
        if name == DEFAULT_MODEL {
            continue;
        }
        match default_model(name, s) {
            Ok(model) => {
                labels.push(format!("`{name}` (its defaults)"));
                encoders.push(Seq2SeqEncoder::new(model, Output::Representation));
            }
            Err(e) => deer_run::output::print_lines([format!("`{name}`: not timed ({e})")])?,
        }
    }
    let medians = encode_micros(s, repeats.max(200), &mut encoders)?;
    for (label, m) in labels.iter().zip(medians) {
        deer_run::output::print_lines([format!(
            "DEER's encoder over {label}, one info state at D = {} (1 thread, median): \
             {:.1} µs when it grew by one action (cached), {:.1} µs for a newly received \
             state (the next step of a stream: one new action), {:.1} µs when all D actions \
             are new",
            s.max_delay, m.one_more_action, m.newly_received_state, m.all_actions_new
        )])?;
    }
    if !crate::nn::HalfMatrix::has_fast_kernel() {
        deer_run::output::print_lines([
            "(neither AVX-512 nor AVX2 with F16C here: \"f16\" runs element by element)"
                .to_string(),
        ])?;
    }
    Ok(())
}

/// The registered model `name` with its spec's defaults, built for the benchmark's shapes.
fn default_model(name: &str, s: PretrainShapes) -> Result<Box<dyn Seq2SeqModel>> {
    let mut table = toml::Table::new();
    table.insert("type".into(), toml::Value::String(name.into()));
    let spec = ModelSpec::from_value(toml::Value::Table(table)).map_err(Error::spec)?;
    spec.0
        .build(&ModelShape::new(s.state, s.action, s.max_delay), 0)
}
