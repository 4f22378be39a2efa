//! Minari datasets through the embedded interpreter: [`import`] a local Minari dataset as
//! deer [`Trajectories`], [`export`] trajectories as a new local Minari dataset (in
//! Minari's own folder, `$MINARI_DATASETS_PATH` or `~/.minari/datasets`).
//!
//! Both formats hold an episode as `T + 1` observations and `T` actions, rewards,
//! terminations and truncations, so a round trip keeps every value (deer stores f32).

use std::path::PathBuf;

use deer_core::trajectories::Episode;
use deer_core::{EnvSpec, Error, Result, Trajectories};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::runtime::{embedded_module, py_error, toml_table_to_py, with_python};

/// Where Minari's errors say they come from.
const WHAT: &str = "minari";

fn bridge(py: Python<'_>) -> PyResult<Bound<'_, PyModule>> {
    embedded_module(
        py,
        include_str!("minari_bridge.py"),
        c"deer/minari_bridge.py",
        c"deer_minari_bridge",
    )
}

/// A flat numeric array of the bridge's dict as a vector.
fn array<T: numpy::Element + Copy>(dict: &Bound<'_, PyDict>, key: &str) -> PyResult<Vec<T>> {
    let value = dict
        .get_item(key)?
        .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(key.to_string()))?;
    let array = value.cast_into::<PyArray1<T>>()?;
    Ok(array.readonly().as_slice()?.to_vec())
}

/// Every episode of the local Minari dataset `dataset_id` (e.g. `deer/pendulum-random-v0`).
/// The metadata records the Minari id and, when the dataset names its env, a `gymnasium`
/// env spec for it.
pub fn import(dataset_id: &str) -> Result<Trajectories> {
    with_python(|py| {
        let fail = |context: &str, e: PyErr| py_error(py, WHAT, context, e);
        let context = format!("loading Minari dataset `{dataset_id}`");
        let dict = bridge(py)
            .and_then(|m| m.call_method1("load", (dataset_id,)))
            .and_then(|d| Ok(d.cast_into::<PyDict>()?))
            .map_err(|e| fail(&context, e))?;
        let read = || -> PyResult<_> {
            let dims: (usize, usize) = (
                dict.get_item("obs_dim")?.map_or(Ok(0), |v| v.extract())?,
                dict.get_item("action_dim")?
                    .map_or(Ok(0), |v| v.extract())?,
            );
            let env_id: Option<String> =
                dict.get_item("env_id")?.map_or(Ok(None), |v| v.extract())?;
            Ok((
                dims,
                env_id,
                array::<f32>(&dict, "observations")?,
                array::<f32>(&dict, "actions")?,
                array::<f32>(&dict, "rewards")?,
                array::<bool>(&dict, "terminations")?,
                array::<bool>(&dict, "truncations")?,
                array::<i64>(&dict, "lengths")?,
            ))
        };
        let ((o, a), env_id, observations, actions, rewards, terminated, truncated, lengths) =
            read().map_err(|e| fail(&context, e))?;
        let mut data = Trajectories::new(o, a);
        let (mut row, mut step) = (0usize, 0usize);
        for t in lengths {
            let t = usize::try_from(t).map_err(|e| Error::Other(format!("{context}: {e}")))?;
            let slice =
                |v: &[f32], from: usize, n: usize| v.get(from..from + n).map(<[f32]>::to_vec);
            let episode = (|| {
                Some((
                    slice(&observations, row * o, (t + 1) * o)?,
                    slice(&actions, step * a, t * a)?,
                    slice(&rewards, step, t)?,
                    terminated.get(step..step + t)?.to_vec(),
                    truncated.get(step..step + t)?.to_vec(),
                ))
            })()
            .ok_or_else(|| {
                Error::Other(format!(
                    "{context}: the episode arrays are shorter than their lengths"
                ))
            })?;
            data.push(Episode {
                observations: &episode.0,
                actions: &episode.1,
                rewards: &episode.2,
                terminated: &episode.3,
                truncated: &episode.4,
            })?;
            row += t + 1;
            step += t;
        }
        data.metadata
            .insert("minari_id".into(), dataset_id.to_string());
        if let Some(id) = env_id {
            data.metadata.insert(
                "env".into(),
                format!("type = \"gymnasium\"\nid = \"{id}\"\n"),
            );
        }
        data.metadata
            .insert("sources".into(), format!("minari {dataset_id}"));
        Ok(data)
    })
}

/// Writes `data` as the new local Minari dataset `dataset_id` and returns its folder. The
/// spaces come from the env spec in the data's metadata (`env`), and so does the env the
/// Minari dataset names: the gymnasium env that a native port is equivalent to.
pub fn export(data: &Trajectories, dataset_id: &str, description: &str) -> Result<PathBuf> {
    let env_toml = data.metadata.get("env").ok_or_else(|| {
        Error::spec("the trajectories name no env (`env` metadata), so their spaces are unknown")
    })?;
    let env_spec: Box<dyn EnvSpec> = toml::from_str(env_toml)
        .map_err(|e| Error::spec(format!("the trajectories' env spec does not parse: {e}")))?;
    let env = env_spec.build()?;
    let (obs_space, act_space) = (env.observation_space().clone(), env.action_space().clone());
    let equivalent = env_spec.gymnasium_equivalent()?;
    with_python(|py| {
        let context = format!("writing Minari dataset `{dataset_id}`");
        let fail = |e: PyErr| py_error(py, WHAT, &context, e);
        let call = || -> PyResult<String> {
            let (env_id, kwargs, max_steps) = match &equivalent {
                Some(g) => (
                    Some(g.id.clone()),
                    toml_table_to_py(py, &g.kwargs)?,
                    Some(g.max_episode_steps),
                ),
                None => (None, PyDict::new(py), None),
            };
            let lengths: Vec<i64> = data.episode_lengths().iter().map(|&t| t as i64).collect();
            let rewards: Vec<f32> = data.iter().flat_map(|e| e.rewards.to_vec()).collect();
            let terminated: Vec<bool> = data.iter().flat_map(|e| e.terminated.to_vec()).collect();
            let truncated: Vec<bool> = data.iter().flat_map(|e| e.truncated.to_vec()).collect();
            let args = PyDict::new(py);
            args.set_item("dataset_id", dataset_id)?;
            args.set_item(
                "observations",
                PyArray1::from_slice(py, data.observations()),
            )?;
            args.set_item("actions", PyArray1::from_slice(py, data.actions()))?;
            args.set_item("rewards", PyArray1::from_slice(py, &rewards))?;
            args.set_item("terminations", PyArray1::from_slice(py, &terminated))?;
            args.set_item("truncations", PyArray1::from_slice(py, &truncated))?;
            args.set_item("lengths", lengths)?;
            args.set_item("obs_dim", data.obs_dim())?;
            args.set_item("action_dim", data.action_dim())?;
            args.set_item("env_id", env_id)?;
            args.set_item("env_kwargs", kwargs)?;
            args.set_item("max_episode_steps", max_steps)?;
            args.set_item(
                "obs_bounds",
                (obs_space.low().to_vec(), obs_space.high().to_vec()),
            )?;
            args.set_item(
                "act_bounds",
                (act_space.low().to_vec(), act_space.high().to_vec()),
            )?;
            args.set_item("description", description)?;
            bridge(py)?.call_method("save", (), Some(&args))?.extract()
        };
        call().map(PathBuf::from).map_err(fail)
    })
}
