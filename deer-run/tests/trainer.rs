//! The training loop end to end on the core's own plugins: run folder contents,
//! failures recorded without losing what was written, no run overwritten.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use deer_core::{BoxSpace, Env, EnvSpec, Error, Result, Step};
use deer_run::RunSpec;
use deer_run::run_dir::{RunStatus, Summary};
use deer_run::trainer::{TrainOptions, train};
use serde::{Deserialize, Serialize};

/// An env that fails at a given step, like a crashing simulator: with an error, a NaN
/// observation and reward (from then on), or a panic.
#[derive(Debug, Serialize, Deserialize)]
struct FailingEnvSpec {
    fail_at: u64,
    #[serde(default)]
    how: FailureMode,
}

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum FailureMode {
    #[default]
    Error,
    Nan,
    Panic,
}

#[typetag::serde(name = "test_failing")]
impl EnvSpec for FailingEnvSpec {
    fn build(&self) -> Result<Box<dyn Env>> {
        Ok(Box::new(FailingEnv {
            space: BoxSpace::uniform(-1.0, 1.0, 1)?,
            fail_at: self.fail_at,
            how: self.how,
            t: 0,
        }))
    }
}

deer_core::register_plugin!(
    Env,
    "test_failing",
    "test env that errors at step `fail_at`"
);

struct FailingEnv {
    space: BoxSpace,
    fail_at: u64,
    how: FailureMode,
    t: u64,
}

impl Env for FailingEnv {
    fn observation_space(&self) -> &BoxSpace {
        &self.space
    }
    fn action_space(&self) -> &BoxSpace {
        &self.space
    }
    fn reset(&mut self, _seed: Option<u64>) -> Result<Vec<f64>> {
        Ok(vec![0.0])
    }
    fn step(&mut self, _action: &[f32]) -> Result<Step> {
        self.t += 1;
        let failed = self.t >= self.fail_at;
        match self.how {
            FailureMode::Error if self.t == self.fail_at => {
                return Err(Error::Env {
                    env: "test_failing".into(),
                    message: "simulator exploded".into(),
                });
            }
            FailureMode::Panic if failed => panic!("deliberate panic at step {}", self.t),
            _ => {}
        }
        let nan = failed && matches!(self.how, FailureMode::Nan);
        Ok(Step {
            obs: vec![if nan { f64::NAN } else { 0.0 }],
            reward: if nan { f64::NAN } else { 1.0 },
            terminated: false,
            truncated: self.t.is_multiple_of(10),
        })
    }
}

fn options(dir: &std::path::Path) -> TrainOptions {
    TrainOptions::new(dir)
}

const INDEX_SPEC: &str = r#"
seed = 3
[env]
type = "index"
max_episode_steps = 20
[delay]
type = "random_dropping"
d_i = 1
d_m = 2
mu = 0.3
[train]
total_steps = 100
warmup_steps = 10
log_every = 50
[eval]
every = 50
episodes = 2
"#;

#[test]
fn a_run_writes_spec_metrics_summary_and_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let spec = RunSpec::from_toml_str(INDEX_SPEC, "index.toml").unwrap();
    let outcome = train(&spec, &options(dir.path())).unwrap();
    assert_eq!(
        outcome.run_dir,
        dir.path().join("index__random__rd1-2-0.3__s3")
    );
    let summary: Summary = serde_json::from_str(
        &std::fs::read_to_string(outcome.run_dir.join("summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary, outcome.summary);
    assert_eq!((summary.status, summary.steps), (RunStatus::Completed, 100));
    assert_eq!(summary.evals.len(), 2);
    // index env: the true return of a 20-step episode is 0 + 1 + ... + 19.
    assert!(
        summary
            .evals
            .iter()
            .all(|e| e.returns == vec![190.0, 190.0])
    );
    let metrics = std::fs::read_to_string(outcome.run_dir.join("metrics.csv")).unwrap();
    assert!(metrics.starts_with("step,metric,value\n"));
    assert!(
        metrics.contains(",charts/episodic_return,190\n"),
        "{metrics}"
    );
    assert!(metrics.contains("50,eval/return_mean,190\n"), "{metrics}");
    assert!(
        outcome
            .run_dir
            .join("checkpoint/random_agent.json")
            .is_file()
    );
    assert!(
        outcome
            .run_dir
            .join("checkpoint/trainer_state.json")
            .is_file()
    );
    // The stored spec is the resolved one and parses back to itself.
    let stored = std::fs::read_to_string(outcome.run_dir.join("spec.toml")).unwrap();
    assert!(stored.contains("fill = \"random\"") && stored.contains("updates_per_step = 1"));
    let again = RunSpec::from_toml_str(&stored, "spec.toml").unwrap();
    assert_eq!(again.to_toml().unwrap(), stored);
}

#[test]
fn a_second_run_with_the_same_name_gets_its_own_folder() {
    let dir = tempfile::tempdir().unwrap();
    let spec = RunSpec::from_toml_str(INDEX_SPEC, "index.toml").unwrap();
    let first = train(&spec, &options(dir.path())).unwrap();
    let before = std::fs::read(first.run_dir.join("metrics.csv")).unwrap();
    let second = train(&spec, &options(dir.path())).unwrap();
    assert_eq!(
        second.run_dir,
        dir.path().join("index__random__rd1-2-0.3__s3-1")
    );
    assert_eq!(
        std::fs::read(first.run_dir.join("metrics.csv")).unwrap(),
        before
    );
}

#[test]
fn a_failure_mid_run_is_recorded_and_keeps_what_was_written() {
    let dir = tempfile::tempdir().unwrap();
    let text = "[env]\ntype = \"test_failing\"\nfail_at = 75\n[train]\ntotal_steps = 100\n\
                warmup_steps = 0\n[eval]\nevery = 0\n";
    let spec = RunSpec::from_toml_str(text, "failing.toml").unwrap();
    let err = train(&spec, &options(dir.path())).unwrap_err();
    assert!(err.to_string().contains("simulator exploded"), "{err}");
    assert!(!err.is_usage());
    let run_dir = dir.path().join("test_failing__random__const0__s0");
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary.status, RunStatus::Failed);
    assert_eq!(summary.steps, 74);
    assert!(summary.error.unwrap().contains("simulator exploded"));
    let metrics = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    assert_eq!(
        metrics.matches("charts/episodic_return").count(),
        7,
        "{metrics}"
    );
    assert!(run_dir.join("spec.toml").is_file());
}

fn summary_of(run_dir: &std::path::Path) -> Summary {
    serde_json::from_str(&std::fs::read_to_string(run_dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_panic_mid_run_fails_the_run_with_its_message_in_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let text = "[env]\ntype = \"test_failing\"\nfail_at = 75\nhow = \"panic\"\n\
                [train]\ntotal_steps = 100\nwarmup_steps = 0\n[eval]\nevery = 0\n";
    let spec = RunSpec::from_toml_str(text, "panicking.toml").unwrap();
    let err = train(&spec, &options(dir.path())).unwrap_err().to_string();
    assert!(err.starts_with("the training loop panicked at "), "{err}");
    assert!(err.contains("deliberate panic at step 75"), "{err}");
    let summary = summary_of(&dir.path().join("test_failing__random__const0__s0"));
    assert_eq!((summary.status, summary.steps), (RunStatus::Failed, 74));
    assert!(
        summary
            .error
            .unwrap()
            .contains("deliberate panic at step 75")
    );
}

#[test]
fn non_finite_env_output_fails_the_run_naming_the_env_and_step_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let text = "[env]\ntype = \"test_failing\"\nfail_at = 75\nhow = \"nan\"\n\
                [train]\ntotal_steps = 100\nwarmup_steps = 0\n[eval]\nevery = 0\n";
    let spec = RunSpec::from_toml_str(text, "nan.toml").unwrap();
    let err = train(&spec, &options(dir.path())).unwrap_err().to_string();
    assert!(
        err.starts_with("environment `test_failing`: the observation after the step has NaN"),
        "{err}"
    );
    assert!(err.contains("(env step 5 of episode 8)"), "{err}");
    let summary = summary_of(&dir.path().join("test_failing__random__const0__s0"));
    assert_eq!((summary.status, summary.steps), (RunStatus::Failed, 74));
    // Let through, NaN reaches the returns, and the summary still reads back.
    let allowed = text
        .replace("fail_at = 75", "fail_at = 5")
        .replace("[train]\n", "[train]\nallow_non_finite = true\n");
    let mut spec = RunSpec::from_toml_str(&allowed, "nan.toml").unwrap();
    spec.seed = 1;
    let outcome = train(&spec, &options(dir.path())).unwrap();
    assert_eq!(outcome.summary.status, RunStatus::Completed);
    let back = summary_of(&outcome.run_dir);
    assert!(back.final_eval_return.is_some_and(f64::is_nan), "{back:?}");
    let json = std::fs::read_to_string(outcome.run_dir.join("summary.json")).unwrap();
    assert!(json.contains("\"final_eval_return\": \"NaN\""), "{json}");
}

#[test]
fn a_bad_spec_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let text = "[env]\ntype = \"index\"\naction_dim = 0\n";
    let spec = RunSpec::from_toml_str(text, "bad.toml").unwrap();
    let err = train(&spec, &options(dir.path())).unwrap_err();
    assert!(err.is_usage(), "{err}");
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
}

/// The stop flag of the test below, raised by the `test_stopper` env at step 30, as a
/// Ctrl-C handler would from another thread.
static STOP: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();

#[derive(Debug, Serialize, Deserialize)]
struct StopperEnvSpec {}

#[typetag::serde(name = "test_stopper")]
impl EnvSpec for StopperEnvSpec {
    fn build(&self) -> Result<Box<dyn Env>> {
        Ok(Box::new(deer_core::time_limit::TimeLimit::new(
            StopperEnv {
                inner: deer_core::index_env::IndexEnv::new(1),
                t: 0,
            },
            100,
        )))
    }
}

deer_core::register_plugin!(Env, "test_stopper", "test env that raises STOP at step 30");

struct StopperEnv {
    inner: deer_core::index_env::IndexEnv,
    t: u64,
}

impl Env for StopperEnv {
    fn observation_space(&self) -> &BoxSpace {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &BoxSpace {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        self.inner.reset(seed)
    }
    fn step(&mut self, action: &[f32]) -> Result<Step> {
        self.t += 1;
        if self.t == 30 {
            STOP.get().unwrap().store(true, Ordering::SeqCst);
        }
        self.inner.step(action)
    }
}

#[test]
fn a_stop_request_ends_the_run_cleanly_with_its_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let text = "[env]\ntype = \"test_stopper\"\n[train]\ntotal_steps = 300\n[eval]\nevery = 0\n";
    let spec = RunSpec::from_toml_str(text, "stop.toml").unwrap();
    let stop = STOP
        .get_or_init(|| Arc::new(AtomicBool::new(false)))
        .clone();
    let mut stopping = options(dir.path());
    stopping.stop = Some(stop);
    let outcome = train(&spec, &stopping).unwrap();
    assert_eq!(outcome.summary.status, RunStatus::Interrupted);
    // The stop came at step 30; the run finished its 100-step episode first.
    assert_eq!(outcome.summary.steps, 100);
    assert!(outcome.summary.evals.is_empty());
    assert!(
        outcome
            .run_dir
            .join("checkpoint/random_agent.json")
            .is_file()
    );
    assert!(
        outcome
            .run_dir
            .join("checkpoint/trainer_state.json")
            .is_file()
    );
    let summary = std::fs::read_to_string(outcome.run_dir.join("summary.json")).unwrap();
    assert!(summary.contains("\"status\": \"interrupted\""), "{summary}");
}

#[test]
fn a_stop_request_before_the_start_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let spec = RunSpec::from_toml_str(INDEX_SPEC, "index.toml").unwrap();
    let mut options = options(dir.path());
    options.stop = Some(Arc::new(AtomicBool::new(true)));
    let err = train(&spec, &options).unwrap_err();
    assert!(
        err.to_string()
            .contains("interrupted before the run started"),
        "{err}"
    );
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
}

/// `metrics.csv` without the timing rows, which differ between any two runs.
fn metrics_without_timings(run_dir: &std::path::Path) -> String {
    std::fs::read_to_string(run_dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.contains("time/sps"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn a_stopped_run_resumed_equals_the_run_never_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let spec = RunSpec::from_toml_str(INDEX_SPEC, "index.toml").unwrap();
    let whole = train(&spec, &options(&dir.path().join("whole"))).unwrap();
    let mut chunked = options(&dir.path().join("chunked"));
    chunked.stop_after = Some(30);
    let first = train(&spec, &chunked).unwrap();
    // Episodes are 20 env steps (fill steps included): the stop after 30 agent steps waits
    // for the end of the second episode.
    assert_eq!(first.summary.status, RunStatus::Interrupted);
    assert_eq!(first.summary.episodes, 2);
    assert!(
        (30..40).contains(&first.summary.steps),
        "{}",
        first.summary.steps
    );
    // A crash after the checkpoint leaves rows the resumed run must not repeat.
    let metrics_path = first.run_dir.join("metrics.csv");
    let mut text = std::fs::read_to_string(&metrics_path).unwrap();
    text.push_str(&format!(
        "{},charts/episodic_return,123\n",
        first.summary.steps + 1
    ));
    std::fs::write(&metrics_path, text).unwrap();
    let plain = options(dir.path());
    let second = deer_run::trainer::resume(&first.run_dir, &plain, None).unwrap();
    assert_eq!(
        (second.summary.status, second.summary.steps),
        (RunStatus::Completed, 100)
    );
    assert_eq!(second.summary.evals, whole.summary.evals);
    assert_eq!(second.summary.episodes, whole.summary.episodes);
    assert_eq!(
        metrics_without_timings(&second.run_dir),
        metrics_without_timings(&whole.run_dir)
    );
    // Done: resuming again is refused unless the budget grows.
    let err = deer_run::trainer::resume(&second.run_dir, &plain, None).unwrap_err();
    assert!(
        err.to_string().contains("has done all its 100 steps"),
        "{err}"
    );
    // Training longer restarts from the last episode end before step 100 and equals a run
    // planned for 120 steps from the start.
    let longer = deer_run::trainer::resume(&second.run_dir, &plain, Some(120)).unwrap();
    assert_eq!(longer.summary.steps, 120);
    let resolved = std::fs::read_to_string(longer.run_dir.join("spec.toml")).unwrap();
    assert!(resolved.contains("total_steps = 120"), "{resolved}");
    let mut planned = RunSpec::from_toml_str(INDEX_SPEC, "index.toml").unwrap();
    planned.train.total_steps = 120;
    let planned = train(&planned, &options(&dir.path().join("planned"))).unwrap();
    assert_eq!(longer.summary.evals, planned.summary.evals);
    assert_eq!(
        metrics_without_timings(&longer.run_dir),
        metrics_without_timings(&planned.run_dir)
    );
}

#[test]
fn resuming_without_a_good_checkpoint_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let err = deer_run::trainer::resume(&dir.path().join("nowhere"), &options(dir.path()), None)
        .unwrap_err();
    assert!(err.to_string().contains("no such run folder"), "{err}");
    let spec = RunSpec::from_toml_str(INDEX_SPEC, "index.toml").unwrap();
    let mut chunked = options(dir.path());
    chunked.stop_after = Some(1);
    let run = train(&spec, &chunked).unwrap();
    let state = run.run_dir.join("checkpoint/trainer_state.json");
    std::fs::write(&state, "{\"steps\": ").unwrap();
    let err = deer_run::trainer::resume(&run.run_dir, &chunked, None).unwrap_err();
    assert!(err.to_string().contains("corrupt checkpoint"), "{err}");
    std::fs::remove_dir_all(run.run_dir.join("checkpoint")).unwrap();
    let err = deer_run::trainer::resume(&run.run_dir, &chunked, None).unwrap_err();
    assert!(
        err.to_string().contains("no checkpoint to resume from"),
        "{err}"
    );
}

#[test]
fn a_first_checkpoint_killed_before_its_swap_resumes_once_complete() {
    let dir = tempfile::tempdir().unwrap();
    let spec = RunSpec::from_toml_str(INDEX_SPEC, "index.toml").unwrap();
    let mut chunked = options(dir.path());
    chunked.stop_after = Some(1);
    let run = train(&spec, &chunked).unwrap();
    // As if killed after writing checkpoint.tmp (manifest last) but before renaming it.
    let (checkpoint, tmp) = (
        run.run_dir.join("checkpoint"),
        run.run_dir.join("checkpoint.tmp"),
    );
    std::fs::rename(&checkpoint, &tmp).unwrap();
    let copy = dir.path().join("copy");
    std::fs::create_dir_all(copy.join("checkpoint.tmp")).unwrap();
    for file in ["spec.toml", "metrics.csv"] {
        std::fs::copy(run.run_dir.join(file), copy.join(file)).unwrap();
    }
    for entry in std::fs::read_dir(&tmp).unwrap() {
        let path = entry.unwrap().path();
        if path.is_file() {
            std::fs::copy(
                &path,
                copy.join("checkpoint.tmp").join(path.file_name().unwrap()),
            )
            .unwrap();
        }
    }
    let resumed = deer_run::trainer::resume(&run.run_dir, &options(dir.path()), None).unwrap();
    assert_eq!(resumed.summary.status, RunStatus::Completed);
    // Killed earlier, before its manifest: incomplete, and the error says so.
    std::fs::remove_file(copy.join("checkpoint.tmp/SHA256SUMS")).unwrap();
    let err = deer_run::trainer::resume(&copy, &options(dir.path()), None).unwrap_err();
    assert!(
        err.to_string().contains("checkpoint.tmp, is incomplete"),
        "{err}"
    );
}

#[test]
fn a_run_ending_at_an_episode_end_extends_exactly_and_is_locked_while_it_runs() {
    // No delay and 20-step episodes: the 100th step ends an episode; evaluations every 30
    // steps, so the closing one at step 100 is not one a longer run would have.
    let text = INDEX_SPEC.replace(
        "type = \"random_dropping\"\nd_i = 1\nd_m = 2\nmu = 0.3",
        "type = \"constant\"\ndelay = 0",
    );
    let mut spec = RunSpec::from_toml_str(&text, "index.toml").unwrap();
    spec.eval.every = 30;
    let dir = tempfile::tempdir().unwrap();
    let short = train(&spec, &options(&dir.path().join("short"))).unwrap();
    assert_eq!(
        short.summary.evals.len(),
        4,
        "30, 60, 90 and the closing 100"
    );
    let run = deer_run::run_dir::RunDir::open(&short.run_dir).unwrap();
    let lock = run.lock().unwrap();
    let err =
        deer_run::trainer::resume(&short.run_dir, &options(dir.path()), Some(120)).unwrap_err();
    assert!(
        err.to_string().contains("in use by another deer process"),
        "{err}"
    );
    drop(lock);
    let longer =
        deer_run::trainer::resume(&short.run_dir, &options(dir.path()), Some(120)).unwrap();
    spec.train.total_steps = 120;
    let planned = train(&spec, &options(&dir.path().join("planned"))).unwrap();
    assert_eq!(longer.summary.evals, planned.summary.evals);
    assert_eq!(
        metrics_without_timings(&longer.run_dir),
        metrics_without_timings(&planned.run_dir)
    );
}
