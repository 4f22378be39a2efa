//! Helpers shared by the integration tests that run the `deer` binary.

#![allow(dead_code, clippy::unwrap_used)] // each test file uses some of them

use std::path::Path;
use std::process::{Command, Output};

/// Runs `deer args...` in `cwd` and waits for it.
pub fn deer(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_deer"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

/// The run's stdout, as text.
pub fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The run's stderr, as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A run folder's `metrics.csv` rows less the wall-clock ones (`time/...`), which differ
/// between any two runs; everything else must not.
pub fn metrics_without_timings(run_dir: &Path) -> Vec<String> {
    std::fs::read_to_string(run_dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.contains(",time/"))
        .map(str::to_string)
        .collect()
}

/// Every shipped spec (`configs/` and its `datasets/`, `pretrain/`, `experiments/` and the
/// sweep files of `paper/`)
/// that this build can check: without MuJoCo or Python, the configs that use them are
/// left out (and `delay-example.toml`, a bare delay table, always).
pub fn shipped_configs() -> Vec<std::path::PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut configs = Vec::new();
    for folder in [
        "configs",
        "configs/datasets",
        "configs/pretrain",
        "configs/experiments",
        "configs/paper",
    ] {
        if let Ok(entries) = std::fs::read_dir(root.join(folder)) {
            configs.extend(entries.map(|e| e.unwrap().path()));
        }
    }
    configs.sort();
    configs.retain(|path| {
        if path.extension().is_none_or(|e| e != "toml") || path.ends_with("delay-example.toml") {
            return false;
        }
        buildable(&std::fs::read_to_string(path).unwrap())
    });
    configs
}

/// Whether this build can build the spec `text`: without MuJoCo or Python, a spec that
/// names a MuJoCo or gymnasium env is not.
pub fn buildable(text: &str) -> bool {
    let needs_features = [
        "half_cheetah",
        "hopper",
        "walker2d",
        "ant",
        "swimmer",
        "reacher",
        "gymnasium",
    ]
    .iter()
    .any(|env| text.contains(&format!("type = \"{env}\"")));
    !needs_features || cfg!(all(feature = "mujoco", feature = "python"))
}

/// `f` of every item, two at a time (each call runs a `deer` process; CI has two cores), in
/// the items' order.
pub fn on_two_threads<T: Sync, R: Send>(items: &[T], f: impl Fn(usize, &T) -> R + Sync) -> Vec<R> {
    let f = &f;
    std::thread::scope(|scope| {
        let halves: Vec<_> = (0..2)
            .map(|worker| {
                scope.spawn(move || {
                    (worker..items.len())
                        .step_by(2)
                        .map(|i| (i, f(i, &items[i])))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut all: Vec<(usize, R)> = halves.into_iter().flat_map(|h| h.join().unwrap()).collect();
        all.sort_by_key(|(i, _)| *i);
        all.into_iter().map(|(_, r)| r).collect()
    })
}

/// A fixed pseudo-random stream (splitmix64) for the hostile tests' choices.
pub fn splitmix(seed: u64) -> impl FnMut() -> u64 {
    let mut state = seed;
    move || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

/// `episodes` random Pendulum episodes (200 steps each) in a trajectory file under `dir`,
/// for a run's `[offline]` data.
pub fn random_pendulum_episodes(dir: &Path, episodes: usize) -> std::path::PathBuf {
    let dataset = deer::DatasetSpec::from_toml_str(
        &format!(
            "seed = 5\n[env]\ntype = \"pendulum\"\n[[sources]]\npolicy = \"random\"\n\
             episodes = {episodes}\n"
        ),
        "offline.toml",
    )
    .unwrap();
    let data = dataset
        .collect(&deer::ArtifactStore::new(dir.join("artifacts")), false)
        .unwrap();
    let path = dir.join("offline.safetensors");
    data.save(&path).unwrap();
    path
}
