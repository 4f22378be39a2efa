//! `deer env verify` and `deer bench env`: the CLI's side (building, timing, printing).

use std::process::ExitCode;

use crate::registry::{self, PluginKind};
use crate::{EnvSpec, Error, Result};

/// The native env spec with default arguments for plugin `name` (suggesting a close name).
fn default_env_spec(name: &str) -> Result<Box<dyn EnvSpec>> {
    registry::check_known(PluginKind::Env, name).map_err(Error::spec)?;
    toml::from_str(&format!("type = {}", toml::Value::from(name))).map_err(|e| {
        Error::spec(format!(
            "env `{name}` needs arguments ({}); this command takes a native env with its \
             defaults, such as `half_cheetah`",
            e.message().trim()
        ))
    })
}

/// Prints the comparison of `name` with gymnasium; exits 1 when anything differs.
#[cfg(feature = "python")]
pub fn verify(name: &str, steps: u64, seed: u64) -> Result<ExitCode> {
    let spec = default_env_spec(name)?;
    let steps = usize::try_from(steps).map_err(|e| Error::spec(e.to_string()))?;
    let (id, d) = crate::envs::python::verify(spec.as_ref(), steps, seed)?;
    let times = |n: usize| if n == 1 { "time" } else { "times" };
    deer_run::output::print_lines([
        format!(
            "{name} (native) vs gymnasium {id}: {} steps, {} episode{}, seed {seed}",
            d.steps,
            d.episodes,
            if d.episodes == 1 { "" } else { "s" }
        ),
        format!(
            "  observations  {:>7} compared  {:>5} differ  max |diff| {:e}",
            d.steps + d.episodes,
            d.obs_mismatches,
            d.max_obs_diff
        ),
        format!(
            "  rewards       {:>7} compared  {:>5} differ  max |diff| {:e}",
            d.steps, d.reward_mismatches, d.max_reward_diff
        ),
        format!(
            "  terminated    {:>7} compared  {:>5} differ  (gymnasium terminated {} {})",
            d.steps,
            d.terminated_mismatches,
            d.terminations,
            times(d.terminations)
        ),
        format!(
            "  truncated     {:>7} compared  {:>5} differ  (gymnasium truncated {} {})",
            d.steps,
            d.truncated_mismatches,
            d.truncations,
            times(d.truncations)
        ),
        if d.identical() {
            "bit-identical: yes".to_string()
        } else {
            "bit-identical: NO".to_string()
        },
    ])?;
    Ok(if d.identical() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Without the `python` feature there is no gymnasium to compare with.
#[cfg(not(feature = "python"))]
pub fn verify(name: &str, _steps: u64, _seed: u64) -> Result<ExitCode> {
    default_env_spec(name)?;
    Err(Error::spec(
        "`deer env verify` needs gymnasium: this deer was built without the `python` feature \
         (rebuild with the default features)",
    ))
}

/// Prints steps/s natively, through pyo3 and in plain Python, with the ratios.
#[cfg(all(feature = "python", feature = "mujoco"))]
pub fn bench_env(steps: u64, repeats: u64, seed: u64) -> Result<()> {
    use crate::envs::python::bench::{python_steps_per_second, random_actions, steps_per_second};
    use crate::envs::python::{GymnasiumEnv, GymnasiumSpec};

    /// The envs measured: (native plugin, gymnasium id).
    const BENCH_ENVS: [(&str, &str); 2] =
        [("half_cheetah", "HalfCheetah-v5"), ("hopper", "Hopper-v5")];

    let steps = usize::try_from(steps).map_err(|e| Error::spec(e.to_string()))?;
    let median = |mut xs: Vec<f64>| {
        xs.sort_by(f64::total_cmp);
        xs[xs.len() / 2]
    };
    deer_run::output::print_lines([
        format!("env steps/s, median of {repeats} runs of {steps} steps (one thread each)"),
        format!(
            "{:<16} {:>12} {:>14} {:>14} {:>15} {:>14}",
            "env", "native", "pyo3+gym", "python+gym", "native/python", "pyo3/python"
        ),
    ])?;
    for (name, id) in BENCH_ENVS {
        let mut native = default_env_spec(name)?.build()?;
        let mut gym = GymnasiumEnv::make(&GymnasiumSpec {
            id: id.to_string(),
            kwargs: Default::default(),
            module: None,
            max_episode_steps: None,
        })?;
        let actions = random_actions(native.as_ref(), steps, seed);
        let (mut n, mut g, mut p) = (Vec::new(), Vec::new(), Vec::new());
        // Interleaved, so that a slow spell of the machine hits all three alike.
        for _ in 0..repeats {
            n.push(steps_per_second(native.as_mut(), &actions, seed)?);
            g.push(steps_per_second(&mut gym, &actions, seed)?);
            p.push(python_steps_per_second(id, steps, seed)?);
        }
        let (n, g, p) = (median(n), median(g), median(p));
        deer_run::output::print_lines([format!(
            "{:<16} {:>12.0} {:>14.0} {:>14.0} {:>14.2}x {:>13.2}x",
            id,
            n,
            g,
            p,
            n / p,
            g / p
        )])?;
    }
    Ok(())
}

/// Without both features there is nothing to compare.
#[cfg(not(all(feature = "python", feature = "mujoco")))]
pub fn bench_env(_steps: u64, _repeats: u64, _seed: u64) -> Result<()> {
    Err(Error::spec(
        "`deer bench env` needs the `mujoco` and `python` features (rebuild with the defaults)",
    ))
}
