//! Minari round trips through the CLI: a dataset made by Minari's own `DataCollector` is
//! imported value for value, exported back and re-imported unchanged, and a dataset deer
//! collected exports to one that Minari loads with the env it names.

#![cfg(feature = "python")]
#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

mod common;

use std::path::Path;
use std::process::Command;

use common::{stderr, stdout};

fn venv_python() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python")
}

/// Runs `code` with the project venv's Python, Minari's datasets in `minari_dir`.
fn python(code: &str, minari_dir: &Path) -> String {
    let out = Command::new(venv_python())
        .args(["-c", code])
        .env("MINARI_DATASETS_PATH", minari_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn deer(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_deer"))
        .args(args)
        .current_dir(dir)
        .env("MINARI_DATASETS_PATH", dir.join("minari"))
        .output()
        .unwrap()
}

const COLLECT: &str = r#"
import json
import gymnasium as gym
import minari
import numpy as np

env = minari.DataCollector(gym.make("Pendulum-v1", max_episode_steps=60))
for episode in range(3):
    env.reset(seed=episode)
    env.action_space.seed(episode)
    while True:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            break
dataset = env.create_dataset(dataset_id="test/pendulum-random-v0", algorithm_name="random")
first = next(dataset.iterate_episodes())
print(json.dumps({
    "episodes": dataset.total_episodes,
    "steps": dataset.total_steps,
    "first_observations": np.asarray(first.observations, dtype=np.float32).ravel().tolist(),
    "first_actions": np.asarray(first.actions, dtype=np.float32).ravel().tolist(),
    "first_rewards": np.asarray(first.rewards, dtype=np.float32).tolist(),
}))
"#;

#[test]
fn minari_datasets_import_and_export_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let minari_dir = dir.path().join("minari");
    let made: serde_json::Value =
        serde_json::from_str(python(COLLECT, &minari_dir).trim()).unwrap();
    assert_eq!(
        (made["episodes"].as_u64(), made["steps"].as_u64()),
        (Some(3), Some(180))
    );

    let out = deer(
        &[
            "minari",
            "import",
            "test/pendulum-random-v0",
            "--out",
            "a.safetensors",
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("3 episodes, 180 steps"),
        "{}",
        stdout(&out)
    );
    let imported = deer::Trajectories::load(&dir.path().join("a.safetensors")).unwrap();
    assert_eq!((imported.obs_dim(), imported.action_dim()), (3, 1));
    let first = imported.episode(0).unwrap();
    let floats = |key: &str| -> Vec<f32> {
        made[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect()
    };
    assert_eq!(first.observations, floats("first_observations").as_slice());
    assert_eq!(first.actions, floats("first_actions").as_slice());
    assert_eq!(first.rewards, floats("first_rewards").as_slice());
    assert!(first.truncated[59] && !first.terminated.iter().any(|&t| t));
    assert!(imported.metadata["env"].contains("Pendulum-v1"));

    // Back out to Minari and in again: the same episodes.
    let out = deer(
        &["minari", "export", "a.safetensors", "test/round-trip-v0"],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let out = deer(
        &[
            "minari",
            "import",
            "test/round-trip-v0",
            "--out",
            "b.safetensors",
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let again = deer::Trajectories::load(&dir.path().join("b.safetensors")).unwrap();
    assert_eq!(again.episode_lengths(), imported.episode_lengths());
    assert!(
        again.observations() == imported.observations() && again.actions() == imported.actions()
    );
    assert!(
        again
            .iter()
            .zip(imported.iter())
            .all(|(a, b)| a.rewards == b.rewards
                && a.terminated == b.terminated
                && a.truncated == b.truncated)
    );

    // A dataset deer collected natively exports with the gymnasium env it is equivalent to.
    std::fs::write(
        dir.path().join("d.toml"),
        "[env]\ntype = \"pendulum\"\n[[sources]]\npolicy = \"random\"\nepisodes = 2\n",
    )
    .unwrap();
    let out = deer(
        &["collect", "d.toml", "--quiet", "--out", "d.safetensors"],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let out = deer(
        &["minari", "export", "d.safetensors", "deer/pendulum-v0"],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let check = python(
        "import minari\nd = minari.load_dataset('deer/pendulum-v0')\n\
         print(d.total_episodes, d.total_steps, d.spec.env_spec.id)",
        &minari_dir,
    );
    assert_eq!(check.trim(), "2 400 Pendulum-v1");

    // A missing dataset is an error naming it.
    let out = deer(&["minari", "import", "test/missing-v0"], dir.path());
    assert!(!out.status.success());
    assert!(stderr(&out).contains("test/missing-v0"), "{}", stderr(&out));
}
