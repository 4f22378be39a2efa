//! `deer pretrain`: a seq2seq model pretrained from a pretraining spec.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::flags::{Quiet, Threads};
use deer_run::output::print_lines;

/// Pretrain a seq2seq model (the spec's `[model] type`; DEER's GRU seq2seq `gru` when
/// absent) on a dataset's info states (a pretraining spec), into a fresh folder with
/// metrics, per-delay validation errors and the checkpoint.
#[derive(Debug, clap::Args)]
pub struct PretrainArgs {
    /// The pretraining spec (TOML), e.g. `configs/pretrain/pendulum.toml`.
    spec: PathBuf,
    /// Folder the pretraining folder is created in.
    #[arg(long, default_value = "pretrained")]
    out_dir: PathBuf,
    #[command(flatten)]
    quiet: Quiet,
    #[command(flatten)]
    threads: Threads,
}

impl PretrainArgs {
    /// Pretrains in a pool of `--threads` threads.
    pub fn execute(self) -> crate::Result<ExitCode> {
        self.threads
            .in_pool(|| pretrain(&self.spec, &self.out_dir, self.quiet.quiet))
            .map(|()| ExitCode::SUCCESS)
    }
}

/// Pretrains the seq2seq `spec_path` describes and prints where the checkpoint is, with
/// the validation MSE by delay of the kept epoch.
fn pretrain(spec_path: &Path, out_dir: &Path, quiet: bool) -> crate::Result<()> {
    let spec = crate::encoders::pretrain::PretrainSpec::from_file(spec_path)?;
    let outcome = spec
        .run(out_dir, &crate::ArtifactStore::from_env(), !quiet)
        .map_err(|e| e.with_origin(&spec_path.display().to_string()))?;
    let s = &outcome.summary;
    let mut lines = vec![
        format!("pretrained seq2seq: {}", outcome.dir.display()),
        format!(
            "{} training pairs, {} epochs, {:.0} pairs/s",
            s.train_pairs,
            s.epochs.len(),
            s.pairs_per_second
        ),
    ];
    if let Some(best) = s.epochs.iter().find(|e| e.epoch == s.best_epoch) {
        lines.push(format!(
            "best epoch {}: validation MSE {:.5}",
            best.epoch, best.val_mse
        ));
        let by_delay: Vec<String> = best
            .val_mse_by_delay
            .iter()
            .enumerate()
            .map(|(k, mse)| format!("d={} {mse:.5}", k + 1))
            .collect();
        lines.push(format!("validation MSE by delay: {}", by_delay.join(", ")));
    }
    print_lines(lines)
}
