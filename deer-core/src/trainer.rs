//! The off-policy training loop.
//!
//! For each agent step: encode the information state; act (random samples of the action
//! space during the warm-up, then with the agent's exploration policy); step the delayed
//! env; encode the next information state; hand the transition to the agent; after the
//! warm-up, run `updates_per_step` updates. Episodes end when the underlying env ends; evaluations run
//! deterministic episodes on a separate env and report TRUE env returns. Everything random
//! is seeded from the spec's seed, so the same spec and seed give the same numbers.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::agent::{ActMode, Agent, Metrics, Transition};
use crate::delayed_env::DelayedEnv;
use crate::encoder::Encoder;
use crate::error::{Error, Result};
use crate::info_state::InfoState;
use crate::metrics::MetricsWriter;
use crate::progress::Progress;
use crate::rng::derive_seed;
use crate::run_dir::{EvalResult, RunDir, RunStatus, Summary};
use crate::run_spec::{RunComponents, RunSpec};

/// Where a run writes, whether it shows progress, and how to stop it early.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// The folder run folders are created in.
    pub runs_dir: PathBuf,
    /// Show a progress bar (or plain progress lines when not on a terminal).
    pub progress: bool,
    /// When this flag becomes true (e.g. on Ctrl-C) the run stops after the current step,
    /// saves its checkpoint and records itself as interrupted.
    pub stop: Option<Arc<AtomicBool>>,
}

/// A finished run.
#[derive(Clone, Debug)]
pub struct RunOutcome {
    /// The run's folder.
    pub run_dir: PathBuf,
    /// What `summary.json` holds.
    pub summary: Summary,
}

/// Builds the spec's components, creates the run folder and trains.
///
/// The spec is built (and so checked) before anything is written. A failure during
/// training is recorded in `summary.json` (`status = "failed"`) beside the metrics
/// written so far, then returned.
pub fn train(spec: &RunSpec, options: &TrainOptions) -> Result<RunOutcome> {
    spec.validate()?;
    let resolved = spec.to_toml()?;
    let mut components = spec.build()?;
    // The first reset runs the initial fill: a delay too long for the episodes fails here,
    // before anything is written.
    let first_info = components.env.reset(Some(derive_seed(spec.seed, "env")))?;
    if stop_requested(options.stop.as_deref()) {
        return Err(Error::Other("interrupted before the run started".into()));
    }
    let run_dir = RunDir::create(&options.runs_dir, &spec.run_name())?;
    let mut state = LoopState::new(spec, &run_dir);
    let setup = RunDir::write_atomic(&run_dir.spec_path(), resolved.as_bytes())
        .and_then(|()| MetricsWriter::create(&run_dir.metrics_path()));
    let mut metrics = match setup {
        Ok(metrics) => metrics,
        Err(e) => {
            // Best effort: the folder says why it is empty; the setup error is what matters.
            let _ = run_dir.write_summary(&state.summary(RunStatus::Failed, Some(&e)));
            return Err(e);
        }
    };
    let progress = Progress::new(spec.train.total_steps, options.progress);
    let result = run_loop(
        spec,
        components,
        first_info,
        &mut state,
        &mut metrics,
        &progress,
        options.stop.as_deref(),
    )
    .and_then(|status| metrics.flush().map(|()| status));
    progress.finish();
    let summary = match &result {
        Ok(status) => state.summary(*status, None),
        Err(e) => state.summary(RunStatus::Failed, Some(e)),
    };
    let summary_written = run_dir.write_summary(&summary);
    // The training error matters most, then the summary file.
    result?;
    summary_written?;
    Ok(RunOutcome {
        run_dir: run_dir.path().to_path_buf(),
        summary,
    })
}

/// Counters the summary is made from.
struct LoopState {
    run_dir: RunDir,
    run_name: String,
    started: Instant,
    steps: u64,
    episodes: u64,
    evals: Vec<EvalResult>,
}

impl LoopState {
    fn new(spec: &RunSpec, run_dir: &RunDir) -> Self {
        let run_name = run_dir
            .path()
            .file_name()
            .map_or_else(|| spec.run_name(), |n| n.to_string_lossy().into_owned());
        Self {
            run_dir: run_dir.clone(),
            run_name,
            started: Instant::now(),
            steps: 0,
            episodes: 0,
            evals: Vec::new(),
        }
    }

    fn sps(&self) -> f64 {
        let secs = self.started.elapsed().as_secs_f64();
        if secs > 0.0 {
            self.steps as f64 / secs
        } else {
            0.0
        }
    }

    fn summary(&self, status: RunStatus, error: Option<&Error>) -> Summary {
        Summary {
            run_name: self.run_name.clone(),
            status,
            error: error.map(ToString::to_string),
            steps: self.steps,
            episodes: self.episodes,
            final_eval_return: self.evals.last().map(|e| e.mean),
            best_eval_return: self.evals.iter().map(|e| e.mean).reduce(f64::max),
            evals: self.evals.clone(),
            wall_seconds: self.started.elapsed().as_secs_f64(),
            steps_per_second: self.sps(),
        }
    }
}

fn run_loop(
    spec: &RunSpec,
    components: RunComponents,
    first_info: InfoState,
    state: &mut LoopState,
    metrics: &mut MetricsWriter,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<RunStatus> {
    let RunComponents {
        mut env,
        mut eval_env,
        mut encoder,
        mut agent,
    } = components;
    let settings = &spec.train;
    let mut warmup_rng = ChaCha8Rng::seed_from_u64(derive_seed(spec.seed, "warmup"));
    let mut info = first_info;
    let mut obs = encode(encoder.as_mut(), &info)?;
    let mut delayed_return = 0.0;
    let mut last_update = Metrics::new();
    for step in 1..=settings.total_steps {
        let warming_up = step <= settings.warmup_steps;
        let action = if warming_up {
            env.action_space().sample_f32(&mut warmup_rng)
        } else {
            agent.act(&obs, &info, ActMode::Explore)?
        };
        let out = env.step(&action)?;
        let next_obs = encode(encoder.as_mut(), &out.info)?;
        agent.observe(&Transition {
            obs: &obs,
            info: &info,
            action: &action,
            reward: out.reward,
            next_obs: &next_obs,
            next_info: &out.info,
            terminated: out.terminated,
            truncated: out.truncated,
        })?;
        delayed_return += out.reward;
        if !warming_up {
            for _ in 0..settings.updates_per_step {
                last_update = agent.update()?;
            }
        }
        state.steps = step;
        if out.done() {
            state.episodes += 1;
            metrics.log(step, "charts/episodic_return", env.episode_return())?;
            metrics.log(
                step,
                "charts/episodic_length",
                env.episode_env_steps() as f64,
            )?;
            metrics.log(step, "charts/delayed_return", delayed_return)?;
            delayed_return = 0.0;
            metrics.flush()?;
            info = env.reset(None)?;
            obs = encode(encoder.as_mut(), &info)?;
        } else {
            info = out.info;
            obs = next_obs;
        }
        if step % settings.log_every == 0 {
            for (key, value) in &last_update {
                metrics.log(step, key, *value)?;
            }
            metrics.log(step, "time/sps", state.sps())?;
        }
        let eval_due = spec.eval.every > 0 && step % spec.eval.every == 0;
        if eval_due || step == settings.total_steps {
            let evaluated = evaluate(
                spec,
                &mut eval_env,
                encoder.as_mut(),
                agent.as_mut(),
                step,
                stop,
            )?;
            let Some(result) = evaluated else {
                return interrupt(agent.as_ref(), state, progress);
            };
            metrics.log(step, "eval/return_mean", result.mean)?;
            metrics.log(step, "eval/return_std", result.std)?;
            metrics.flush()?;
            progress.println(&format!(
                "step {step}: eval return {:.1} ± {:.1} over {} episodes",
                result.mean,
                result.std,
                result.returns.len()
            ));
            state.evals.push(result);
        }
        let checkpoint_due = settings.checkpoint_every > 0 && step % settings.checkpoint_every == 0;
        if checkpoint_due || step == settings.total_steps {
            save_checkpoint(agent.as_ref(), &state.run_dir)?;
        }
        progress.update(step, state.sps(), state.evals.last().map(|e| e.mean));
        if stop_requested(stop) && step < settings.total_steps {
            return interrupt(agent.as_ref(), state, progress);
        }
    }
    Ok(RunStatus::Completed)
}

/// Ends an interrupted run: the checkpoint holds the agent after `state.steps` steps.
fn interrupt(agent: &dyn Agent, state: &LoopState, progress: &Progress) -> Result<RunStatus> {
    progress.println(&format!(
        "interrupted at step {}: saving the checkpoint",
        state.steps
    ));
    save_checkpoint(agent, &state.run_dir)?;
    Ok(RunStatus::Interrupted)
}

/// Encodes `info`, checking that the encoder keeps its promised length.
fn encode(encoder: &mut dyn Encoder, info: &InfoState) -> Result<Vec<f32>> {
    let h = encoder.encode(info)?;
    if h.len() != encoder.dim() {
        return Err(Error::Other(format!(
            "the encoder returned {} values but its dim() is {}",
            h.len(),
            encoder.dim()
        )));
    }
    Ok(h)
}

/// Runs the spec's deterministic evaluation episodes; the same seeds every time, so
/// evaluations along a run are comparable.
/// `None` when a stop request cut the evaluation short.
fn evaluate(
    spec: &RunSpec,
    env: &mut DelayedEnv,
    encoder: &mut dyn Encoder,
    agent: &mut dyn Agent,
    step: u64,
    stop: Option<&AtomicBool>,
) -> Result<Option<EvalResult>> {
    let eval_seed = derive_seed(spec.seed, "eval");
    env.reseed(derive_seed(eval_seed, "delay"));
    let mut returns = Vec::new();
    for episode in 0..spec.eval.episodes {
        let mut info = env.reset(Some(derive_seed(eval_seed, &format!("episode{episode}"))))?;
        loop {
            if stop_requested(stop) {
                return Ok(None);
            }
            let obs = encode(encoder, &info)?;
            let action = agent.act(&obs, &info, ActMode::Deterministic)?;
            let out = env.step(&action)?;
            if out.done() {
                break;
            }
            info = out.info;
        }
        returns.push(env.episode_return());
    }
    Ok(Some(EvalResult::new(step, returns)))
}

/// Whether the run was asked to stop.
fn stop_requested(stop: Option<&AtomicBool>) -> bool {
    stop.is_some_and(|s| s.load(Ordering::Relaxed))
}

/// Writes the agent's checkpoint into `checkpoint.tmp`, then swaps it in; a crash while
/// saving leaves the previous checkpoint as `checkpoint` (or, mid-swap, `checkpoint.old`).
fn save_checkpoint(agent: &dyn Agent, run_dir: &RunDir) -> Result<()> {
    let final_dir = run_dir.checkpoint_path();
    let tmp = final_dir.with_extension("tmp");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    agent.save(&tmp)?;
    let old = final_dir.with_extension("old");
    if final_dir.exists() {
        std::fs::rename(&final_dir, &old).map_err(|e| Error::io(&final_dir, e))?;
    }
    std::fs::rename(&tmp, &final_dir).map_err(|e| Error::io(&final_dir, e))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
    }
    Ok(())
}
