//! Flags that several commands take, each declared once and used with
//! `#[command(flatten)]`.

use crate::Error;
use crate::report::Normalization;

/// `--quiet`: no progress output.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct Quiet {
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

/// `--runs-dir`: where run folders are created.
#[derive(Debug, Clone, clap::Args)]
pub struct RunsDir {
    /// Folder the run folders are created in.
    #[arg(long = "runs-dir", default_value = "runs")]
    pub runs_dir: std::path::PathBuf,
}

/// `--threads`: the size of the thread pool the command runs in.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct Threads {
    /// Worker threads for the networks' arithmetic (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1024))]
    pub threads: Option<u64>,
}

impl Threads {
    /// Runs `work` on a worker of a thread pool of `--threads` threads (one per core when
    /// not given), which the networks' arithmetic then uses. The training loop itself runs
    /// on a worker, so that the pool's threads are all the threads there are (a caller
    /// outside the pool would add one more thread competing for the cores).
    pub fn in_pool<T: Send>(
        self,
        work: impl FnOnce() -> crate::Result<T> + Send,
    ) -> crate::Result<T> {
        let mut builder = rayon::ThreadPoolBuilder::new().stack_size(8 << 20);
        if let Some(n) = self.threads {
            let n = usize::try_from(n).map_err(|e| Error::spec(format!("--threads {n}: {e}")))?;
            builder = builder.num_threads(n);
        }
        let pool = builder
            .build()
            .map_err(|e| Error::Other(format!("cannot start the thread pool: {e}")))?;
        pool.install(work)
    }
}

/// `--random-return` and `--expert-return`: the reference returns of the normalized score.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct ReferenceReturns {
    /// The random policy's return, for normalized scores (with --expert-return).
    #[arg(long, allow_hyphen_values = true)]
    pub random_return: Option<f64>,
    /// The expert's return, for normalized scores (with --random-return).
    #[arg(long, allow_hyphen_values = true)]
    pub expert_return: Option<f64>,
}

impl ReferenceReturns {
    /// The normalization the two flags give: both or neither (a usage error otherwise).
    pub fn normalization(self) -> crate::Result<Option<Normalization>> {
        crate::report::normalization(self.random_return, self.expert_return)
    }
}
