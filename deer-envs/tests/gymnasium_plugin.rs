//! The `gymnasium` env plugin end to end: a user's own env module, and every bad input
//! (non-Box spaces, unknown ids, wrong kwargs, a missing module, exceptions in `reset` and
//! `step`, observations and actions of the wrong length) as a deer error, never a panic.
#![cfg(feature = "python")]
#![allow(clippy::unwrap_used)]

use deer_core::{Env, EnvSpec, Error, Step};
use deer_envs::python::GymnasiumSpec;
use deer_run::RunSpec;

/// The test envs' module, `tests/python/deer_test_envs.py`, by its dotted name.
///
/// The embedded interpreter puts the working folder (".") on `sys.path`, and cargo runs
/// integration tests in the package root (deer-envs/), so `tests` and `tests/python` are
/// found there as implicit namespace packages (PEP 420, no `__init__.py` needed). That holds
/// as long as no installed package is itself called `tests`: a regular package earlier on
/// `sys.path` would shadow them (neither the venv nor the base interpreter has one).
const MODULE: &str = "tests.python.deer_test_envs";

/// The env spec of a run whose `[env]` is `env` (a TOML inline table), parsed as a run file
/// is: the plugin's `type` checked against the registry, then deserialized by typetag.
fn spec(env: &str) -> Box<dyn EnvSpec> {
    RunSpec::from_toml_str(&format!("env = {env}\n"), "run.toml")
        .unwrap()
        .env
}

/// The error building `env` gives: a Python failure, as an env error.
fn build_error(env: &str) -> String {
    let err = match spec(env).build() {
        Ok(_) => panic!("{env}: built, but should have failed"),
        Err(err) => err,
    };
    assert!(matches!(err, Error::Env { .. }), "{env}: {err:?}");
    let text = err.to_string();
    eprintln!("{env}:\n{text}\n");
    text
}

/// One of the test module's envs, `DeerTest/{name}-v0`, with its registered arguments.
fn test_env(name: &str) -> Box<dyn Env> {
    spec(&format!(
        r#"{{ type = "gymnasium", id = "DeerTest/{name}-v0", module = "{MODULE}" }}"#
    ))
    .build()
    .unwrap()
}

fn step(obs: [f64; 2], reward: f64, terminated: bool, truncated: bool) -> Step {
    Step {
        obs: obs.to_vec(),
        reward,
        terminated,
        truncated,
    }
}

#[test]
fn a_users_module_env_runs_end_to_end_with_kwargs_and_time_limit() {
    let spec = spec(&format!(
        r#"{{ type = "gymnasium", id = "DeerTest/PointMass-v0", module = "{MODULE}",
              kwargs = {{ force = 0.25 }}, max_episode_steps = 3 }}"#
    ));
    assert_eq!(spec.label(), "gym-DeerTest/PointMass-v0");
    let mut env = spec.build().unwrap();
    assert_eq!(env.observation_space().shape(), [2]);
    assert_eq!(env.action_space().shape(), [1]);
    assert_eq!(env.action_space().low(), [-1.0]);
    assert_eq!(env.action_space().high(), [1.0]);

    // x0 = (seed mod 8) / 8 - 0.5; v += 0.25 * a * 0.5; x += v * 0.5; reward -|x|.
    assert_eq!(env.reset(Some(3)).unwrap(), [-0.125, 0.0]);
    assert_eq!(
        env.step(&[1.0]).unwrap(),
        step([-0.0625, 0.125], -0.0625, false, false)
    );
    assert_eq!(
        env.step(&[1.0]).unwrap(),
        step([0.0625, 0.25], -0.0625, false, false)
    );
    // max_episode_steps = 3 overrides the registered 5.
    assert_eq!(
        env.step(&[1.0]).unwrap(),
        step([0.25, 0.375], -0.25, false, true)
    );
    // Reseeding restarts it deterministically.
    assert_eq!(env.reset(Some(13)).unwrap(), [0.125, 0.0]);
    assert_eq!(
        env.step(&[-1.0]).unwrap(),
        step([0.0625, -0.125], -0.0625, false, false)
    );

    // No MuJoCo data and no `state`: no simulator state, and setting one is an error.
    assert_eq!(env.sim_state(), None);
    let err = env.set_sim_state(&[0.0, 0.0]);
    assert!(
        matches!(&err, Err(Error::Env { message, .. })
            if message.contains("TypeError") && message.contains("no settable state")),
        "{err:?}"
    );
}

#[test]
fn gymnasiums_module_colon_id_form_and_a_directly_built_spec_work_too() {
    let spec = GymnasiumSpec {
        id: format!("{MODULE}:DeerTest/PointMass-v0"),
        kwargs: Default::default(),
        module: None,
        max_episode_steps: None,
    };
    let mut env = spec.build().unwrap();
    assert_eq!(env.reset(Some(3)).unwrap(), [-0.125, 0.0]);
    assert_eq!(
        env.step(&[1.0]).unwrap(),
        step([0.125, 0.5], -0.125, false, false)
    );
    assert_eq!(
        env.step(&[1.0]).unwrap(),
        step([0.625, 1.0], -0.625, false, false)
    );
    assert_eq!(
        env.step(&[1.0]).unwrap(),
        step([1.375, 1.5], -1.375, true, false)
    );
}

#[test]
fn actions_are_sent_in_the_action_spaces_dtype() {
    for dtype in ["float32", "float64"] {
        let mut env = spec(&format!(
            r#"{{ type = "gymnasium", id = "DeerTest/PointMass-v0", module = "{MODULE}",
                  kwargs = {{ action_dtype = "{dtype}" }} }}"#
        ))
        .build()
        .unwrap();
        env.reset(Some(4)).unwrap();
        // The env raises a TypeError unless the action is an array of its space's dtype.
        assert_eq!(
            env.step(&[0.5]).unwrap(),
            step([0.125, 0.25], -0.125, false, false),
            "{dtype}"
        );
    }
}

#[test]
fn non_box_spaces_are_errors() {
    let msg = build_error(r#"{ type = "gymnasium", id = "CartPole-v1" }"#);
    assert!(msg.contains("environment `CartPole-v1`"), "{msg}");
    assert!(msg.contains("Python raised TypeError"), "{msg}");
    assert!(
        msg.contains("the action space is Discrete(2); deer supports only Box spaces"),
        "{msg}"
    );
    let msg = build_error(r#"{ type = "gymnasium", id = "FrozenLake-v1" }"#);
    assert!(msg.contains("Python raised TypeError"), "{msg}");
    assert!(
        msg.contains("the observation space is Discrete(16); deer supports only Box spaces"),
        "{msg}"
    );
}

#[test]
fn unknown_ids_are_errors() {
    let msg = build_error(r#"{ type = "gymnasium", id = "NoSuchEnv-v0" }"#);
    assert!(
        msg.contains("gymnasium.make: Python raised NameNotFound"),
        "{msg}"
    );
    assert!(msg.contains("NoSuchEnv"), "{msg}");
    let msg = build_error(r#"{ type = "gymnasium", id = "HalfCheetah-v99" }"#);
    assert!(
        msg.contains("gymnasium.make: Python raised VersionNotFound"),
        "{msg}"
    );
    assert!(msg.contains("v99"), "{msg}");
}

#[test]
fn wrong_kwargs_are_errors() {
    let msg = build_error(
        r#"{ type = "gymnasium", id = "HalfCheetah-v5", kwargs = { no_such_arg = 1 } }"#,
    );
    assert!(
        msg.contains("gymnasium.make: Python raised TypeError"),
        "{msg}"
    );
    assert!(
        msg.contains("unexpected keyword argument 'no_such_arg'"),
        "{msg}"
    );
    assert!(msg.contains("Traceback"), "{msg}");
}

#[test]
fn a_missing_module_is_an_error() {
    let msg = build_error(
        r#"{ type = "gymnasium", id = "Pendulum-v1", module = "no_such_module_for_deer" }"#,
    );
    assert!(
        msg.contains("importing module `no_such_module_for_deer`"),
        "{msg}"
    );
    assert!(
        msg.contains(
            "Python raised ModuleNotFoundError: No module named 'no_such_module_for_deer'"
        ),
        "{msg}"
    );
}

/// Checks an env error from a Python exception raised in the test module.
fn assert_python_error(result: Result<impl std::fmt::Debug, Error>, expected: &[&str]) {
    let err = match result {
        Ok(value) => panic!("succeeded with {value:?}, but should have failed"),
        Err(err) => err,
    };
    let text = err.to_string();
    eprintln!("{text}\n");
    assert!(matches!(err, Error::Env { .. }), "{err:?}");
    for part in expected {
        assert!(text.contains(part), "no {part:?} in: {text}");
    }
    assert!(text.contains("Traceback (most recent call last)"), "{text}");
    assert!(
        text.lines()
            .any(|l| l.contains("File") && l.contains("deer_test_envs.py")),
        "no traceback line in the test module: {text}"
    );
}

#[test]
fn an_exception_in_step_is_an_error_with_the_traceback() {
    let mut env = test_env("StepRaises");
    env.reset(Some(0)).unwrap();
    env.step(&[0.0]).unwrap();
    env.step(&[0.0]).unwrap();
    assert_python_error(
        env.step(&[0.0]),
        &[
            "environment `DeerTest/StepRaises-v0`",
            "step: Python raised RuntimeError: deer-test: step 3 exploded on purpose",
        ],
    );
    // The env is still usable: a new episode starts and steps.
    assert_eq!(env.reset(Some(1)).unwrap(), [-0.375, 0.0]);
    env.step(&[0.0]).unwrap();
}

#[test]
fn an_exception_in_reset_is_an_error_with_the_traceback() {
    let mut env = test_env("ResetRaises");
    assert_python_error(
        env.reset(Some(0)),
        &["reset: Python raised ValueError: deer-test: reset refused on purpose"],
    );
}

#[test]
fn an_observation_of_the_wrong_length_is_an_error() {
    let mut env = test_env("BadObs");
    env.reset(Some(0)).unwrap();
    env.step(&[0.0]).unwrap();
    let err = env.step(&[0.0]);
    eprintln!("{err:?}");
    let expected = "DeerTest/BadObs-v0: step observation has 3 elements but its space has 2";
    assert!(
        matches!(&err, Err(Error::Space(msg)) if msg.contains(expected)),
        "{err:?}"
    );
}

#[test]
fn an_action_of_the_wrong_length_is_an_error() {
    let mut env = test_env("PointMass");
    assert_eq!(env.reset(Some(4)).unwrap(), [0.0, 0.0]);
    for action in [&[][..], &[0.5, 0.5][..]] {
        let err = env.step(action);
        eprintln!("{err:?}");
        let expected = format!(
            "DeerTest/PointMass-v0 action has {} elements but its space has 1",
            action.len()
        );
        assert!(
            matches!(&err, Err(Error::Space(msg)) if msg.contains(&expected)),
            "{err:?}"
        );
    }
    // Nothing reached Python: the episode goes on from where it was.
    assert_eq!(
        env.step(&[1.0]).unwrap(),
        step([0.25, 0.5], -0.25, false, false)
    );
}

#[test]
fn half_cheetah_sim_state_round_trips() {
    let mut env = spec(r#"{ type = "gymnasium", id = "HalfCheetah-v5" }"#)
        .build()
        .unwrap();
    env.reset(Some(7)).unwrap();
    let initial = env.sim_state().unwrap();
    assert_eq!(initial.len(), 18, "qpos (9) then qvel (9)");
    let state: Vec<f64> = (0..18).map(|i| f64::from(i) * 0.125 - 1.0).collect();
    assert_ne!(state, initial);
    let obs = env.set_sim_state(&state).unwrap();
    assert_eq!(env.sim_state().unwrap(), state);
    // HalfCheetah's observation is qpos without the x position, then qvel.
    assert_eq!(obs, state[1..]);
    // Stepping goes on from the state that was set.
    let next = env.step(&[0.0; 6]).unwrap();
    assert_eq!(next.obs.len(), 17);
    assert_ne!(env.sim_state().unwrap(), state);
}
