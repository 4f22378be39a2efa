//! `deer bench`: benchmarks, each run side by side with its reference.

mod dats;
mod dcac;
mod iql;
mod pretrain;
mod sac;

use std::process::ExitCode;

use clap::Subcommand;

use crate::env_tools;

/// Benchmarks, each run side by side with its reference.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// One seq2seq pretraining step (HalfCheetah shapes, K1 256, D 8, batch 256), deer vs
    /// PyTorch (scripts/gru_seq2seq_reference.py --bench), with 1 and 2 threads.
    Pretrain {
        /// Timed steps per engine and thread count (the median is reported).
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        repeats: u64,
        /// A Python with `torch` installed, for the reference (deer's venv has none).
        #[arg(long, env = "DEER_TORCH_PYTHON", default_value = "python3")]
        torch_python: String,
    },
    /// One DC/AC update (HalfCheetah shapes at constant delay 4, hidden 256x256, batch 128),
    /// deer vs PyTorch (scripts/dcac_reference.py --bench), with 1 and 2 threads.
    DcacUpdate {
        /// Timed updates per engine and thread count (the median is reported).
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        repeats: u64,
        /// A Python with `torch` installed, for the reference (deer's venv has none).
        #[arg(long, env = "DEER_TORCH_PYTHON", default_value = "python3")]
        torch_python: String,
    },
    /// One IQL update, what `iql` and `pex` run offline and online (HalfCheetah's augmented
    /// state at constant delay 4, hidden 256x256, batch 256), deer vs PyTorch
    /// (scripts/iql_reference.py --bench), with 1 and 2 threads.
    IqlUpdate {
        /// Timed updates per engine and thread count (the median is reported).
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        repeats: u64,
        /// A Python with `torch` installed, for the reference (deer's venv has none).
        #[arg(long, env = "DEER_TORCH_PYTHON", default_value = "python3")]
        torch_python: String,
    },
    /// One DATS plan, an env step's CEM (HalfCheetah shapes, DATS's defaults: population
    /// 500, 5 iterations, horizon 30, 5 x 4x200 ensemble), deer vs PyTorch
    /// (scripts/dats_reference.py --bench), with 1 and 2 threads.
    DatsPlan {
        /// Timed plans per engine and thread count (the median is reported).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        repeats: u64,
        /// A Python with `torch` installed, for the reference (deer's venv has none).
        #[arg(long, env = "DEER_TORCH_PYTHON", default_value = "python3")]
        torch_python: String,
    },
    /// Env steps/s on HalfCheetah and Hopper: native, gymnasium through pyo3, and gymnasium
    /// in a plain Python loop (scripts/bench_env.py), medians of `--repeats` runs.
    Env {
        /// Steps per measurement.
        #[arg(long, default_value_t = 20_000, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
        steps: u64,
        /// Measurements per engine (the median is reported).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=1000))]
        repeats: u64,
        /// Seed of the actions.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// One SAC update (batch 256, hidden 256x256, HalfCheetah shapes), deer vs PyTorch
    /// (scripts/bench_sac_update.py), with 1 and 2 threads.
    SacUpdate {
        /// Timed pairs of updates per engine and thread count (the median is reported).
        #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        repeats: u64,
        /// A Python with `torch` installed, for the reference (deer's venv has none).
        #[arg(long, env = "DEER_TORCH_PYTHON", default_value = "python3")]
        torch_python: String,
    },
}

impl BenchArgs {
    /// Runs the benchmark and prints its table.
    pub fn execute(self) -> crate::Result<ExitCode> {
        match self.command {
            BenchCommand::Env {
                steps,
                repeats,
                seed,
            } => env_tools::bench_env(steps, repeats, seed),
            BenchCommand::Pretrain {
                repeats,
                torch_python,
            } => pretrain::pretrain(repeats, &torch_python),
            BenchCommand::DcacUpdate {
                repeats,
                torch_python,
            } => dcac::dcac_update(repeats, &torch_python),
            BenchCommand::IqlUpdate {
                repeats,
                torch_python,
            } => iql::iql_update(repeats, &torch_python),
            BenchCommand::DatsPlan {
                repeats,
                torch_python,
            } => dats::dats_plan(repeats, &torch_python),
            BenchCommand::SacUpdate {
                repeats,
                torch_python,
            } => sac::sac_update(repeats, &torch_python),
        }
        .map(|()| ExitCode::SUCCESS)
    }
}
