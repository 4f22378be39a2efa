//! The example plugins used from a TOML run spec, through deer's public API only.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use deer::registry::{self, PluginKind};
use deer::trainer::{TrainOptions, train};
use deer::{RunSpec, trace};
use deer_plugin_example as _;

const SPEC: &str = r#"
seed = 11

[env]
type = "pendulum"

[delay]
type = "markov"
delays = [1, 2, 4]
transitions = [[0.8, 0.2, 0.0], [0.3, 0.5, 0.2], [0.1, 0.4, 0.5]]

[encoder]
type = "pending_mean"

[agent]
type = "random"

[train]
total_steps = 400
warmup_steps = 50

[eval]
every = 200
episodes = 2
"#;

#[test]
fn plugins_are_registered_beside_the_builtins() {
    assert!(registry::names(PluginKind::Delay).contains(&"markov"));
    assert!(registry::names(PluginKind::Encoder).contains(&"pending_mean"));
    deer::spec::check_registry().unwrap();
}

#[test]
fn a_run_spec_using_both_plugins_trains_from_toml() {
    let spec = RunSpec::from_toml_str(SPEC, "plugin.toml").unwrap();
    let parts = spec.build().unwrap();
    assert_eq!(parts.encoder.dim(), 3 + 1 + 1);
    assert_eq!(parts.env.max_delay(), 4);
    let dir = tempfile::tempdir().unwrap();
    let outcome = train(&spec, &TrainOptions::new(dir.path())).unwrap();
    assert_eq!(outcome.summary.status, deer::run_dir::RunStatus::Completed);
    assert_eq!(outcome.summary.steps, 400);
    assert_eq!(outcome.summary.evals.len(), 2);
    assert!(
        outcome
            .run_dir
            .ends_with("pendulum__random-pending_mean__markov1-2-4__s11")
    );
    // Pendulum-v1 returns lie in [-16.27 * 200, 0].
    let ret = outcome.summary.final_eval_return.unwrap();
    assert!((-3300.0..=0.0).contains(&ret), "{ret}");
}

#[test]
fn markov_delays_stay_on_the_chain() {
    let (model, fill) = trace::parse_delay_file(SPEC, "plugin.toml").unwrap();
    let rows: Vec<trace::TraceRow> = trace::delay_trace(model.build().unwrap(), fill, 500, 3)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for row in rows.iter().filter(|r| !r.fill) {
        seen.insert(row.z);
        if let Some(j) = row.received {
            assert!([1, 2, 4].contains(&(row.t - j)), "{row:?}");
        }
    }
    assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![1, 2, 3, 4]);
}

#[test]
fn a_bad_transition_matrix_is_a_clear_spec_error() {
    let text = SPEC.replace("[0.8, 0.2, 0.0]", "[0.8, 0.1, 0.0]");
    // Refused when the spec is read (so by `deer check` too), naming the table.
    let err = RunSpec::from_toml_str(&text, "plugin.toml").unwrap_err();
    assert!(err.is_usage(), "{err}");
    assert!(
        err.to_string()
            .contains("[delay] markov: transitions row 0 must be probabilities summing to 1"),
        "{err}"
    );
    let text = SPEC.replace("type = \"markov\"", "type = \"markv\"");
    let err = RunSpec::from_toml_str(&text, "plugin.toml").unwrap_err();
    assert!(err.to_string().contains("did you mean `markov`?"), "{err}");
}
