//! `deer probe`: R² of a ridge regression from each representation to the true current
//! state, per delay, on held-out information states ([`crate::probe`]).

use std::path::PathBuf;
use std::process::ExitCode;

use super::flags::Threads;
use deer_encoders::probe::Probe;
use deer_run::output::print_lines;

/// Fit a ridge regression from each representation (DEER's encoder, DOLPS's prediction,
/// the augmented state, the received state; or a run spec's own encoder) to the true
/// current state on held-out information states, and print R² per delay.
#[derive(Debug, clap::Args)]
pub struct ProbeArgs {
    /// A pretraining folder (`deer pretrain`, or a `seq2seq-*` artifact), or a run spec (its
    /// encoder; a `pretrained_seq2seq` (`gru_seq2seq`) or `predicted_state` one probes its
    /// pretraining).
    source: PathBuf,
    /// A trajectory file (`deer collect`) whose every episode is held out, instead of the
    /// pretraining's held-out episodes (needed for an encoder without a pretraining).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Information states per delay, evenly spaced over the held-out episodes (half fit,
    /// half scored).
    #[arg(long, default_value_t = 10_000)]
    states: usize,
    /// The ridge penalty, relative to the number of rows (features are standardised).
    #[arg(long, default_value_t = 1e-3)]
    ridge: f64,
    /// Also print R² per state dimension.
    #[arg(long)]
    dims: bool,
    /// Also write the scores (per delay and dimension) as CSV to this file.
    #[arg(long)]
    csv: Option<PathBuf>,
    #[command(flatten)]
    threads: Threads,
}

impl ProbeArgs {
    /// Probes, prints the table and writes the CSV if asked.
    pub fn execute(self) -> crate::Result<ExitCode> {
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(crate::Error::spec(format!(
                "--ridge {}: the penalty must be a finite number >= 0",
                self.ridge
            )));
        }
        if self.states < 4 {
            return Err(crate::Error::spec(format!(
                "--states {}: at least 4 (half are fitted, half scored)",
                self.states
            )));
        }
        let (source, dataset) = (self.source.clone(), self.dataset.clone());
        let (states, ridge) = (self.states, self.ridge);
        let (scores, from) = self.threads.in_pool(move || {
            let mut probe = Probe::from_source(&source, dataset.as_deref())?;
            let scores = probe.run(states, ridge)?;
            Ok((scores, probe.source))
        })?;
        let mut lines = vec![
            format!(
                "R² of a ridge regression (penalty {ridge}) from each representation to the \
                 current state, mean over the state's dimensions"
            ),
            format!(
                "{} information states per delay fitted, {} scored, from {from}",
                scores.fitted, scores.scored
            ),
        ];
        lines.extend(scores.render(self.dims));
        if let Some(path) = &self.csv {
            std::fs::write(path, scores.csv()).map_err(|e| crate::Error::io(path, e))?;
            lines.push(format!("wrote {}", path.display()));
        }
        print_lines(lines)?;
        Ok(ExitCode::SUCCESS)
    }
}
