//! `deer minari`: Minari datasets to and from trajectory files.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;

/// Minari datasets: import one as a trajectory file, export a trajectory file as one
/// (Minari's folder: `$MINARI_DATASETS_PATH` or `~/.minari/datasets`).
#[derive(Debug, clap::Args)]
pub struct MinariArgs {
    #[command(subcommand)]
    command: MinariCommand,
}

#[derive(Debug, Subcommand)]
enum MinariCommand {
    /// A local Minari dataset (Box spaces) as a deer trajectory file.
    Import {
        /// The Minari dataset id, e.g. `deer/pendulum-random-v0`.
        id: String,
        /// Where to write it (default `datasets/<id with / as ->.safetensors`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// A deer trajectory file (`deer collect`) as a new local Minari dataset.
    Export {
        /// The trajectory file.
        file: PathBuf,
        /// The new Minari dataset id, `(namespace/)name-v(version)`.
        id: String,
    },
}

impl MinariArgs {
    /// Imports or exports the dataset.
    pub fn execute(self) -> crate::Result<ExitCode> {
        match self.command {
            MinariCommand::Import { id, out } => {
                let out = out.unwrap_or_else(|| {
                    PathBuf::from("datasets").join(format!("{}.safetensors", id.replace('/', "-")))
                });
                crate::minari_tools::import(&id, &out)
            }
            MinariCommand::Export { file, id } => crate::minari_tools::export(&file, &id),
        }
        .map(|()| ExitCode::SUCCESS)
    }
}
