//! `deer bench env`: steps/s of an env natively, through pyo3, and in a plain Python loop.

use std::process::Command;
use std::time::Instant;

use deer_core::{Env, Error, Result};

use super::verify::random_action;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The reference loop, `scripts/bench_env.py`, embedded so the binary runs it anywhere.
const PYTHON_LOOP: &str = include_str!("../../../scripts/bench_env.py");

/// `steps` actions uniform in `env`'s action box, made before timing.
pub fn random_actions(env: &dyn Env, steps: usize, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..steps)
        .map(|_| random_action(env, 0.0, &mut rng))
        .collect()
}

/// Steps/s of `env` over `actions`, resetting whenever an episode ends (the reset is timed,
/// as in the Python loop).
pub fn steps_per_second(env: &mut dyn Env, actions: &[Vec<f32>], seed: u64) -> Result<f64> {
    env.reset(Some(seed))?;
    let start = Instant::now();
    for action in actions {
        if env.step(action)?.done() {
            env.reset(None)?;
        }
    }
    Ok(actions.len() as f64 / start.elapsed().as_secs_f64())
}

/// Steps/s of gymnasium env `id` in a plain Python loop, run by the venv's interpreter in
/// isolated mode (`-I`: no working folder or user paths on `sys.path`) inside a private
/// temporary folder, which takes the `MUJOCO_LOG.TXT` that Python's `mujoco` writes.
pub fn python_steps_per_second(id: &str, steps: usize, seed: u64) -> Result<f64> {
    let python = env!("DEER_PYTHON");
    let scratch = tempfile::tempdir()
        .map_err(|e| Error::env(id, format!("cannot make a temporary folder: {e}")))?;
    let output = Command::new(python)
        .current_dir(scratch.path())
        .args(["-I", "-c", PYTHON_LOOP, "--id", id])
        .args(["--steps", &steps.to_string(), "--seed", &seed.to_string()])
        .output()
        .map_err(|e| Error::env(id, format!("cannot run {python}: {e}")))?;
    if !output.status.success() {
        return Err(Error::env(
            id,
            format!(
                "the Python benchmark loop failed:\n{}",
                String::from_utf8_lossy(&output.stderr)
            ),
        ));
    }
    let line = String::from_utf8_lossy(&output.stdout);
    let value: serde_json::Value = serde_json::from_str(line.trim())
        .map_err(|e| Error::env(id, format!("the Python loop printed {line:?}: {e}")))?;
    value["steps_per_s"].as_f64().ok_or_else(|| {
        Error::env(
            id,
            format!("the Python loop printed no steps_per_s: {line}"),
        )
    })
}
