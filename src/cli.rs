//! The `deer` command line: thin parsing over the libraries.
//!
//! A plugin crate gets the same CLI with its plugins registered by linking itself in:
//! `use my_plugin as _; fn main() -> std::process::ExitCode { deer::cli::main() }`
//! (see `plugins/deer-plugin-example/src/bin/deer-example.rs`).

use std::io::{ErrorKind, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::{Parser, Subcommand};

use crate::env_tools;
use crate::registry::{self, PluginKind};
use crate::run_dir::RunStatus;
use crate::spec_file::SpecKind;
use crate::trace;
use crate::trainer::{self, TrainOptions};
use crate::{Error, RunSpec};

/// Reinforcement learning under observation delays.
#[derive(Debug, Parser)]
#[command(name = "deer", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train from a run spec; without one, run the embedded default demo.
    Run {
        /// The run spec (TOML); omit it to run the default demo.
        spec: Option<PathBuf>,
        /// Folder the run folder is created in.
        #[arg(long, default_value = "runs")]
        runs_dir: PathBuf,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
        /// Stop (at the end of the episode then running, with a checkpoint to resume
        /// from) after this many steps, and exit with code 75.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        stop_after: Option<u64>,
        /// Worker threads for the networks' arithmetic (default: one per core).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1024))]
        threads: Option<u64>,
    },
    /// Train each spec with each seed, one run after another, then print the final eval
    /// returns grouped over seeds (as `deer report`).
    Sweep {
        /// The run specs (TOML).
        #[arg(required = true)]
        specs: Vec<PathBuf>,
        /// The seeds, comma-separated (each replaces the spec's `seed`).
        #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
        seeds: Vec<u64>,
        /// Folder the run folders are created in.
        #[arg(long, default_value = "runs")]
        runs_dir: PathBuf,
        /// The random policy's return, for normalized scores (with --expert-return).
        #[arg(long, allow_hyphen_values = true)]
        random_return: Option<f64>,
        /// The expert's return, for normalized scores (with --random-return).
        #[arg(long, allow_hyphen_values = true)]
        expert_return: Option<f64>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
        /// Worker threads for the networks' arithmetic (default: one per core).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1024))]
        threads: Option<u64>,
    },
    /// Print the final eval returns of run folders grouped over seeds (mean ± std), with
    /// the paper's normalized score (mean ± variance) given the two reference returns.
    Report {
        /// Run folders, or folders of run folders (e.g. `runs`).
        #[arg(required = true)]
        paths: Vec<PathBuf>,
        /// The random policy's return, for normalized scores (with --expert-return).
        #[arg(long, allow_hyphen_values = true)]
        random_return: Option<f64>,
        /// The expert's return, for normalized scores (with --random-return).
        #[arg(long, allow_hyphen_values = true)]
        expert_return: Option<f64>,
    },
    /// Continue a stopped run (Ctrl-C, --stop-after, a crash) from its checkpoint, exactly as
    /// if it had not stopped, in its own folder.
    Resume {
        /// The run's folder, e.g. `runs/pendulum__sac-augmented__const4__s1`.
        run_dir: PathBuf,
        /// Train to this many steps in all instead of the spec's `total_steps`.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        total_steps: Option<u64>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
        /// Stop again (at an episode end, exit code 75) after this many more steps.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        stop_after: Option<u64>,
        /// Worker threads for the networks' arithmetic (default: one per core).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1024))]
        threads: Option<u64>,
    },
    /// Collect an offline dataset of undelayed episodes (random actions, a trained agent)
    /// from a dataset spec, as a safetensors trajectory file.
    Collect {
        /// The dataset spec (TOML), e.g. `configs/datasets/pendulum-mimic.toml`.
        spec: PathBuf,
        /// Where to write the dataset (default `datasets/<spec name>.safetensors`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
    },
    /// Pretrain DEER's GRU seq2seq on a dataset's info states (a pretraining spec), into a
    /// fresh folder with metrics, per-delay validation errors and the checkpoint.
    Pretrain {
        /// The pretraining spec (TOML), e.g. `configs/pretrain/pendulum.toml`.
        spec: PathBuf,
        /// Folder the pretraining folder is created in.
        #[arg(long, default_value = "pretrained")]
        out_dir: PathBuf,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
        /// Worker threads for the networks' arithmetic (default: one per core).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1024))]
        threads: Option<u64>,
    },
    /// Validate a spec: a run spec (parse it and build every component, without running),
    /// a dataset spec or a pretraining spec (parse and check it).
    Check {
        /// The run spec (TOML).
        spec: PathBuf,
    },
    /// List the registered plugins by kind, with a line of doc each.
    List,
    /// Print, per step, the delay, the received state and the information state
    /// (JSON lines) of a delay spec.
    DelayTrace {
        /// A delay spec (a bare delay table) or a run spec with a [delay] table.
        spec: PathBuf,
        /// Env time steps to trace, the initial fill included (at least 1).
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
        steps: u64,
        /// Seed of the delay draws.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Environment tools: check a native port against gymnasium.
    Env {
        #[command(subcommand)]
        command: EnvCommand,
    },
    /// Minari datasets: import one as a trajectory file, export a trajectory file as one
    /// (Minari's folder: `$MINARI_DATASETS_PATH` or `~/.minari/datasets`).
    Minari {
        #[command(subcommand)]
        command: MinariCommand,
    },
    /// Benchmarks, each run side by side with its reference.
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

#[derive(Debug, Subcommand)]
enum EnvCommand {
    /// Step a native env and its gymnasium original from shared states with the same
    /// random actions, and print the largest differences (0 means bit-identical).
    Verify {
        /// The native env plugin, e.g. `half_cheetah` (default arguments).
        name: String,
        /// Steps to compare (a new episode, from gymnasium's reset state, whenever one ends).
        #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
        steps: u64,
        /// Seed of the actions and of gymnasium's resets.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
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

/// Runs the command line and returns its exit code: 0 on success, 2 for usage errors
/// (bad arguments, bad specs), 1 for failures while running.
pub fn main() -> ExitCode {
    crate::logger::init();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    match execute(cli.command) {
        Ok(code) => code,
        Err(e) => {
            to_stderr(&format!("error: {e}"));
            ExitCode::from(if e.is_usage() { 2 } else { 1 })
        }
    }
}

fn execute(command: Command) -> crate::Result<ExitCode> {
    match command {
        Command::Run {
            spec,
            runs_dir,
            quiet,
            stop_after,
            threads,
        } => in_pool(threads, || {
            run(spec.as_deref(), runs_dir, quiet, stop_after)
        }),
        Command::Resume {
            run_dir,
            total_steps,
            quiet,
            stop_after,
            threads,
        } => in_pool(threads, || resume(&run_dir, total_steps, quiet, stop_after)),
        Command::Collect { spec, out, quiet } => {
            collect(&spec, out, quiet).map(|()| ExitCode::SUCCESS)
        }
        Command::Pretrain {
            spec,
            out_dir,
            quiet,
            threads,
        } => in_pool(threads, || pretrain(&spec, &out_dir, quiet)).map(|()| ExitCode::SUCCESS),
        Command::Sweep {
            specs,
            seeds,
            runs_dir,
            random_return,
            expert_return,
            quiet,
            threads,
        } => {
            let normalization = crate::report::normalization(random_return, expert_return)?;
            let options = train_options(runs_dir, quiet, None);
            in_pool(threads, || {
                crate::report::sweep(&specs, &seeds, &options, normalization)
            })
            .map(|()| ExitCode::SUCCESS)
        }
        Command::Report {
            paths,
            random_return,
            expert_return,
        } => {
            let normalization = crate::report::normalization(random_return, expert_return)?;
            crate::report::report(&paths, normalization).map(|()| ExitCode::SUCCESS)
        }
        Command::Check { spec } => check(&spec).map(|()| ExitCode::SUCCESS),
        Command::List => list().map(|()| ExitCode::SUCCESS),
        Command::DelayTrace { spec, steps, seed } => {
            delay_trace(&spec, steps, seed).map(|()| ExitCode::SUCCESS)
        }
        Command::Env {
            command: EnvCommand::Verify { name, steps, seed },
        } => env_tools::verify(&name, steps, seed),
        Command::Minari {
            command: MinariCommand::Import { id, out },
        } => {
            let out = out.unwrap_or_else(|| {
                PathBuf::from("datasets").join(format!("{}.safetensors", id.replace('/', "-")))
            });
            crate::minari_tools::import(&id, &out).map(|()| ExitCode::SUCCESS)
        }
        Command::Minari {
            command: MinariCommand::Export { file, id },
        } => crate::minari_tools::export(&file, &id).map(|()| ExitCode::SUCCESS),
        Command::Bench {
            command:
                BenchCommand::Env {
                    steps,
                    repeats,
                    seed,
                },
        } => env_tools::bench_env(steps, repeats, seed).map(|()| ExitCode::SUCCESS),
        Command::Bench {
            command:
                BenchCommand::Pretrain {
                    repeats,
                    torch_python,
                },
        } => crate::bench_pretrain::pretrain(repeats, &torch_python).map(|()| ExitCode::SUCCESS),
        Command::Bench {
            command:
                BenchCommand::SacUpdate {
                    repeats,
                    torch_python,
                },
        } => crate::bench_sac::sac_update(repeats, &torch_python).map(|()| ExitCode::SUCCESS),
    }
}

/// Where the embedded default spec says it comes from in messages.
const DEFAULT_ORIGIN: &str = "<embedded default spec>";

fn origin(spec: Option<&Path>) -> String {
    spec.map_or_else(|| DEFAULT_ORIGIN.to_string(), |p| p.display().to_string())
}

fn load(spec: Option<&Path>) -> crate::Result<RunSpec> {
    match spec {
        Some(path) => RunSpec::from_file(path),
        None => RunSpec::from_toml_str(crate::DEFAULT_SPEC, DEFAULT_ORIGIN),
    }
}

/// Trains; exits 130 (as after SIGINT) when Ctrl-C stopped the run early, and
/// [`EXIT_STOPPED_AFTER`] when `--stop-after` did.
fn run(
    spec_path: Option<&Path>,
    runs_dir: PathBuf,
    quiet: bool,
    stop_after: Option<u64>,
) -> crate::Result<ExitCode> {
    let spec = load(spec_path)?;
    if runs_dir.exists() && !runs_dir.is_dir() {
        return Err(Error::spec(format!(
            "--runs-dir {} exists and is not a folder",
            runs_dir.display()
        )));
    }
    if spec_path.is_none() && !quiet {
        to_stderr("deer: no spec given, running the embedded default demo (configs/default.toml)");
    }
    let options = train_options(runs_dir, quiet, stop_after);
    let outcome = trainer::train(&spec, &options).map_err(|e| e.with_origin(&origin(spec_path)))?;
    let code = report(&outcome, spec.train.total_steps, &options)?;
    if spec_path.is_some() || outcome.summary.status == RunStatus::Interrupted {
        return Ok(code);
    }
    // The default demo: the same budget for the SACAS baseline, then both results.
    if !quiet {
        to_stderr("deer: now SACAS on the same task and budget (configs/default-sacas.toml)");
    }
    let baseline = RunSpec::from_toml_str(crate::DEFAULT_BASELINE_SPEC, BASELINE_ORIGIN)?;
    let other = trainer::train(&baseline, &options).map_err(|e| e.with_origin(BASELINE_ORIGIN))?;
    let code = report(&other, baseline.train.total_steps, &options)?;
    let last = |o: &trainer::RunOutcome| {
        o.summary.evals.last().map_or_else(
            || "-".to_string(),
            |e| format!("{:.1} ± {:.1}", e.mean, e.std),
        )
    };
    print_lines([format!(
        "final eval return, Pendulum with a constant delay of 4, {} steps each: DEER {}, SACAS {}",
        spec.train.total_steps,
        last(&outcome),
        last(&other)
    )])?;
    Ok(code)
}

/// Where the embedded baseline of the default demo says it comes from in messages.
const BASELINE_ORIGIN: &str = "<embedded default baseline spec>";

/// Collects the dataset `spec_path` describes and writes it to `out`.
fn collect(spec_path: &Path, out: Option<PathBuf>, quiet: bool) -> crate::Result<()> {
    let spec = crate::DatasetSpec::from_file(spec_path)?;
    let out = match out {
        Some(path) => path,
        None => {
            let stem = spec_path.file_stem().map_or_else(
                || "dataset".to_string(),
                |s| s.to_string_lossy().into_owned(),
            );
            PathBuf::from("datasets").join(format!("{stem}.safetensors"))
        }
    };
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    let data = spec
        .collect(&crate::ArtifactStore::from_env(), !quiet)
        .map_err(|e| e.with_origin(&spec_path.display().to_string()))?;
    data.save(&out)?;
    let mut lines = vec![format!(
        "{}: {} episodes, {} steps",
        out.display(),
        data.episodes(),
        data.steps()
    )];
    let mut episodes = data.iter();
    for source in &spec.sources {
        let returns: Vec<f64> = episodes
            .by_ref()
            .take(usize::try_from(source.episodes()).unwrap_or(usize::MAX))
            .map(|e| e.episode_return())
            .collect();
        if !returns.is_empty() {
            let mean = returns.iter().sum::<f64>() / returns.len() as f64;
            lines.push(format!("  {}: mean return {mean:.2}", source.describe()));
        }
    }
    print_lines(lines)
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

/// Continues a stopped run; exits as [`run`] does.
fn resume(
    run_dir: &Path,
    total_steps: Option<u64>,
    quiet: bool,
    stop_after: Option<u64>,
) -> crate::Result<ExitCode> {
    let options = train_options(PathBuf::new(), quiet, stop_after);
    let outcome = trainer::resume(run_dir, &options, total_steps)?;
    let total = RunSpec::from_file(&outcome.run_dir.join("spec.toml"))?
        .train
        .total_steps;
    report(&outcome, total, &options)
}

/// Runs `work` on a worker of a thread pool of `threads` threads (one per core when `None`),
/// which the networks' arithmetic then uses. The training loop itself runs on a worker, so
/// that the pool's threads are all the threads there are (a caller outside the pool would
/// add one more thread competing for the cores).
fn in_pool<T: Send>(
    threads: Option<u64>,
    work: impl FnOnce() -> crate::Result<T> + Send,
) -> crate::Result<T> {
    let mut builder = rayon::ThreadPoolBuilder::new().stack_size(8 << 20);
    if let Some(n) = threads {
        let n = usize::try_from(n).map_err(|e| Error::spec(format!("--threads {n}: {e}")))?;
        builder = builder.num_threads(n);
    }
    let pool = builder
        .build()
        .map_err(|e| Error::Other(format!("cannot start the thread pool: {e}")))?;
    pool.install(work)
}

fn train_options(runs_dir: PathBuf, quiet: bool, stop_after: Option<u64>) -> TrainOptions {
    let mut options = TrainOptions::new(runs_dir);
    options.progress = !quiet;
    options.stop = Some(stop_on_ctrl_c());
    options.stop_after = stop_after;
    options
}

/// The exit code of a run that `--stop-after` stopped (with a checkpoint to resume from):
/// 75, `EX_TEMPFAIL` in `sysexits.h` ("try again later").
pub const EXIT_STOPPED_AFTER: u8 = 75;

/// Prints where the run is and how it ended; 130 when Ctrl-C stopped it early,
/// [`EXIT_STOPPED_AFTER`] when `--stop-after` did.
fn report(
    outcome: &trainer::RunOutcome,
    total_steps: u64,
    options: &TrainOptions,
) -> crate::Result<ExitCode> {
    let s = &outcome.summary;
    let mut lines = vec![
        format!("run folder: {}", outcome.run_dir.display()),
        format!(
            "{} steps, {} episodes, {:.0} steps/s",
            s.steps, s.episodes, s.steps_per_second
        ),
    ];
    if let Some(last) = s.evals.last() {
        lines.push(format!(
            "final eval return (true env return, {} episodes): {:.2} ± {:.2}",
            last.returns.len(),
            last.mean,
            last.std
        ));
    }
    let interrupted = s.status == RunStatus::Interrupted;
    if interrupted {
        lines.push(format!(
            "stopped after {} of {total_steps} steps; continue with: deer resume {}",
            s.steps,
            outcome.run_dir.display()
        ));
    }
    print_lines(lines)?;
    let ctrl_c = options
        .stop
        .as_ref()
        .is_some_and(|flag| flag.load(Ordering::SeqCst));
    Ok(match (interrupted, ctrl_c) {
        (false, _) => ExitCode::SUCCESS,
        (true, true) => ExitCode::from(130),
        (true, false) => ExitCode::from(EXIT_STOPPED_AFTER),
    })
}

/// A flag that the first Ctrl-C sets (the run then stops cleanly at the end of its
/// episode, saving its checkpoint and summary); a second Ctrl-C exits at once with code 130
/// (the run can then be resumed from its previous checkpoint).
fn stop_on_ctrl_c() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let installed = ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        to_stderr(
            "\ninterrupt: finishing the current episode to save a checkpoint to resume from \
             (Ctrl-C again to quit at once, losing the steps since the last checkpoint, if any)",
        );
    });
    if let Err(e) = installed {
        to_stderr(&format!(
            "warning: cannot catch Ctrl-C ({e}); an interrupt will end the run abruptly"
        ));
    }
    stop
}

/// Writes a line to stderr; a closed stderr is ignored rather than a panic.
fn to_stderr(line: &str) {
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// Writes lines to stdout; a closed pipe (`deer list | head`) ends the output quietly.
pub(crate) fn print_lines(lines: impl IntoIterator<Item = String>) -> crate::Result<()> {
    let mut out = std::io::stdout().lock();
    for line in lines {
        if !write_line(&mut out, &line)? {
            break;
        }
    }
    Ok(())
}

/// Writes and flushes one line; `Ok(false)` when the reader has gone (a closed pipe).
fn write_line(out: &mut impl Write, line: &str) -> crate::Result<bool> {
    match writeln!(out, "{line}").and_then(|()| out.flush()) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(Error::io("<stdout>", e)),
    }
}

/// What kind of spec a file holds: the `kind = "..."` it declares; a file that declares
/// none (written before specs declared their kind) is read by its top-level keys, a dataset
/// spec having `sources`, a pretraining spec `dataset` or `collect`, a run spec neither.
fn spec_kind(path: &Path) -> crate::Result<SpecKind> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::spec(format!("cannot read the spec {origin}: {e}")))?;
    if let Some(kind) = crate::spec_file::declared_kind(&text, &origin)? {
        return Ok(kind);
    }
    let root: toml::Table = toml::from_str(&text).map_err(|e| {
        Error::spec(format!(
            "{origin}: invalid TOML: {}",
            e.to_string().trim_end()
        ))
    })?;
    Ok(if root.contains_key("sources") {
        SpecKind::Dataset
    } else if root.contains_key("dataset") || root.contains_key("collect") {
        SpecKind::Pretrain
    } else {
        SpecKind::Run
    })
}

fn check(path: &Path) -> crate::Result<()> {
    let origin = path.display().to_string();
    match spec_kind(path)? {
        SpecKind::Dataset => {
            let spec = crate::DatasetSpec::from_file(path)?;
            let sources: Vec<String> = spec.sources.iter().map(|s| s.describe()).collect();
            return print_lines([
                format!("ok: {origin}"),
                format!(
                    "  dataset spec: env {}, {}",
                    spec.env.label(),
                    sources.join(", ")
                ),
            ]);
        }
        SpecKind::Pretrain => {
            let spec = crate::encoders::pretrain::PretrainSpec::from_file(path)?;
            return print_lines([
                format!("ok: {origin}"),
                format!(
                    "  pretraining spec: model `{}` ({}), delays 1..{}, output folder name {}",
                    spec.model.0.typetag_name(),
                    spec.model.0.label(),
                    spec.max_delay,
                    spec.name()
                ),
                format!("resolved spec:\n{}", spec.to_toml()?),
            ]);
        }
        SpecKind::Run => {}
    }
    let spec = RunSpec::from_file(path)?;
    let missing = spec
        .encoder
        .missing_artifacts(&crate::ArtifactStore::from_env())
        .map_err(|e| e.with_origin(&origin))?;
    if !missing.is_empty() {
        // Building the encoder needs stages a run builds first (minutes); say so instead.
        return print_lines([
            format!("ok: {origin}"),
            format!("  run name: {}", spec.run_name()),
            format!(
                "  encoder: {} (not built yet; `deer run` first builds: {})",
                spec.encoder.label(),
                missing.join(", ")
            ),
            format!("resolved spec:\n{}", spec.to_toml()?),
        ]);
    }
    let mut parts = spec.build().map_err(|e| e.with_origin(&origin))?;
    // One reset runs the initial fill, as a run would.
    parts
        .env
        .reset(Some(0))
        .map_err(|e| e.with_origin(&origin))?;
    print_lines([
        format!("ok: {origin}"),
        format!("  run name: {}", spec.run_name()),
        format!(
            "  env: {} (observation {}, action {})",
            spec.env.label(),
            parts.env.observation_space().dim(),
            parts.env.action_space().dim()
        ),
        format!(
            "  delay: {} (max delay {}, fill {})",
            spec.delay.model.label(),
            parts.env.max_delay(),
            format!("{:?}", spec.delay.fill).to_lowercase()
        ),
        format!(
            "  encoder: {} (dim {})",
            spec.encoder.label(),
            parts.encoder.dim()
        ),
        format!("  agent: {}", spec.agent.label()),
        format!("resolved spec:\n{}", spec.to_toml()?),
    ])
}

fn list() -> crate::Result<()> {
    let mut lines = Vec::new();
    for kind in PluginKind::ALL {
        lines.push(format!("{kind}:"));
        for plugin in registry::plugins().into_iter().filter(|p| p.kind == kind) {
            lines.push(format!("  {:<18} {}", plugin.name, plugin.doc));
        }
    }
    print_lines(lines)
}

fn delay_trace(path: &Path, steps: u64, seed: u64) -> crate::Result<()> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::spec(format!("cannot read {origin}: {e}")))?;
    let (spec, fill) = trace::parse_delay_file(&text, &origin)?;
    let model = spec.build().map_err(|e| e.with_origin(&origin))?;
    let mut out = std::io::stdout().lock();
    for row in trace::delay_trace(model, fill, steps, seed)? {
        let line = serde_json::to_string(&row?).map_err(|e| Error::Other(e.to_string()))?;
        if !write_line(&mut out, &line)? {
            break;
        }
    }
    Ok(())
}
