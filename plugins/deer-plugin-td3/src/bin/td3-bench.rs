//! `td3-bench [--torch-python PY] [--repeats N]`: one td3 update (HalfCheetah's shapes:
//! 17-d observations, 6-d actions, 256×256 layers, batch 256), the plugin against CleanRL's
//! update in PyTorch (`scripts/bench_td3_update.py`, embedded), at 1 and 2 threads, run
//! side by side; prints both medians and their ratio.

use std::time::Instant;

use deer::torch_reference::{median_micros, script_args};
use deer::{Agent, AgentContext, BoxSpace, Error, Result, Transition};
use deer_plugin_td3::{Td3, Td3Spec};

const TORCH_SCRIPT: &str = include_str!("../../scripts/bench_td3_update.py");
const OBS: usize = 17;
const ACT: usize = 6;
const BATCH: usize = 256;

/// Median µs per update over `repeats` pairs of updates (one critic-only, one with the
/// actor step and Polyak), after 10 warm-up updates, on a `threads`-thread pool.
fn ours(threads: usize, repeats: usize) -> Result<f64> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Other(e.to_string()))?;
    pool.install(|| {
        let spec = Td3Spec {
            learning_starts: 1,
            ..Td3Spec::default()
        };
        let space = BoxSpace::uniform(-1.0, 1.0, ACT)?;
        let mut td3 = Td3::new(spec, &AgentContext::new(OBS, space, 0, 0))?;
        // A filled buffer of random transitions (the update's cost does not depend on them).
        let info = deer::InfoState {
            state: vec![0.0; OBS],
            actions: Vec::new(),
            action_dim: ACT,
            time: 0,
            state_time: 0,
        };
        let mut x = 0.5f32;
        let mut next = |n: usize| -> Vec<f32> {
            (0..n)
                .map(|_| {
                    x = (x * 3.7 + 0.13).fract();
                    2.0 * x - 1.0
                })
                .collect()
        };
        for _ in 0..10_000 {
            let (obs, action, next_obs) = (next(OBS), next(ACT), next(OBS));
            td3.observe(&Transition {
                obs: &obs,
                info: &info,
                action: &action,
                reward: f64::from(next(1)[0]),
                next_obs: &next_obs,
                next_info: &info,
                terminated: false,
                truncated: false,
            })?;
        }
        for _ in 0..10 {
            td3.update()?;
        }
        let mut times = Vec::with_capacity(repeats);
        for _ in 0..repeats {
            let start = Instant::now();
            td3.update()?;
            td3.update()?;
            times.push(start.elapsed().as_secs_f64() * 1e6 / 2.0);
        }
        times.sort_by(f64::total_cmp);
        Ok(times[times.len() / 2])
    })
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let python = value("--torch-python").unwrap_or_else(|| "python3".into());
    let repeats: usize = value("--repeats")
        .and_then(|r| r.parse().ok())
        .unwrap_or(30)
        .max(1);
    println!(
        "td3 update, obs {OBS} act {ACT} hidden 256x256 batch {BATCH}: median µs per update of {repeats} pairs"
    );
    println!(
        "{:<8} {:>12} {:>12} {:>14}",
        "threads", "plugin µs", "PyTorch µs", "plugin/PyTorch"
    );
    for threads in [1, 2] {
        let mine = match ours(threads, repeats) {
            Ok(m) => m,
            Err(e) => {
                eprintln!("td3-bench: {e}");
                return std::process::ExitCode::FAILURE;
            }
        };
        let script_args = script_args(&[
            ("threads", threads),
            ("repeats", repeats),
            ("obs", OBS),
            ("act", ACT),
            ("batch", BATCH),
        ]);
        match median_micros(&python, TORCH_SCRIPT, &script_args) {
            Ok(theirs) => println!(
                "{threads:<8} {mine:>12.0} {theirs:>12.0} {:>13.2}x",
                mine / theirs
            ),
            Err(e) => println!(
                "{threads:<8} {mine:>12.0} {:>12} {:>14}   (PyTorch unavailable: {e}; pass --torch-python)",
                "-", "-"
            ),
        }
    }
    std::process::ExitCode::SUCCESS
}
