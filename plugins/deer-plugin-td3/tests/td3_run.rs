//! The td3 plugin from a TOML run spec through deer's trainer: it is registered, logs its
//! losses, and a stopped run resumed equals the run never stopped.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use deer::RunSpec;
use deer::registry::{self, PluginKind};
use deer::trainer::{self, TrainOptions};
use deer_plugin_td3 as _;

const SPEC: &str = r#"
seed = 3
[env]
type = "pendulum"
[delay]
type = "constant"
delay = 2
[encoder]
type = "augmented"
[agent]
type = "td3"
hidden = [16, 16]
batch_size = 32
learning_starts = 64
[train]
total_steps = 500
warmup_steps = 64
log_every = 10
[eval]
every = 250
episodes = 1
"#;

/// `metrics.csv` without the wall-clock rows (`time/…`), which differ between runs.
fn metrics_without_timings(run_dir: &Path) -> Vec<String> {
    std::fs::read_to_string(run_dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.contains(",time/"))
        .map(str::to_string)
        .collect()
}

#[test]
fn td3_is_registered_beside_the_builtins() {
    assert!(registry::names(PluginKind::Agent).contains(&"td3"));
    deer::spec::check_registry().unwrap();
}

#[test]
fn a_stopped_td3_run_resumed_equals_the_run_never_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let spec = RunSpec::from_toml_str(SPEC, "td3.toml").unwrap();
    let whole = trainer::train(&spec, &TrainOptions::new(dir.path().join("whole"))).unwrap();
    let mut chunked = TrainOptions::new(dir.path().join("chunked"));
    chunked.stop_after = Some(150);
    let first = trainer::train(&spec, &chunked).unwrap();
    assert_eq!(first.summary.steps, 198);
    let resumed = trainer::resume(&first.run_dir, &TrainOptions::new(dir.path()), None).unwrap();
    assert_eq!(resumed.summary.steps, 500);
    assert_eq!(resumed.summary.evals, whole.summary.evals);
    let (got, want) = (
        metrics_without_timings(&resumed.run_dir),
        metrics_without_timings(&whole.run_dir),
    );
    // Every loss after the resume, bit for bit: the six networks, both Adams, the replay
    // buffer and the RNG all came back.
    assert!(got.iter().any(|l| l.starts_with("490,losses/actor")));
    assert_eq!(got, want);
}

#[test]
fn bad_td3_fields_are_spec_errors_naming_the_field() {
    for (field, bad) in [
        ("tau", "tau = 1.5"),
        ("batch_size", "batch_size = 0"),
        ("policy_noise", "policy_noise = -1.0"),
        ("learning_rate", "learning_rate = 2.0"),
        // More than the buffer holds: no update would ever run.
        ("learning_starts", "buffer_size = 10"),
    ] {
        let text = SPEC.replace(
            "learning_starts = 64",
            &format!("learning_starts = 64\n{bad}"),
        );
        let err = RunSpec::from_toml_str(&text, "td3.toml")
            .and_then(|s| s.validate())
            .unwrap_err()
            .to_string();
        assert!(err.contains(field), "{bad}: {err}");
    }
}
