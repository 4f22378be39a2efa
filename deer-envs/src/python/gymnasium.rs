//! `gymnasium`: any registered gymnasium env with Box spaces, through the embedded interpreter.

use deer_core::{BoxSpace, Env, EnvSpec, Error, Result, Step};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use serde::{Deserialize, Serialize};

use super::runtime::{helpers, py_error, toml_table_to_py, with_python};

/// A gymnasium env by id: `{ type = "gymnasium", id = "HalfCheetah-v5", kwargs = { ... } }`.
///
/// `gymnasium.make(id, max_episode_steps=..., **kwargs)` after importing `module` (if set), so
/// an env that a user's module registers works too. Both spaces must be `Box`es; observations
/// are flattened to float64, actions are sent as arrays of the action space's dtype. Every
/// Python exception (unknown id, wrong kwargs, a failure in `reset` or `step`) becomes an
/// error carrying Python's message and traceback.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymnasiumSpec {
    /// The registered env id, e.g. `HalfCheetah-v5` (gymnasium's `module:Id` form works too).
    pub id: String,
    /// Keyword arguments of `gymnasium.make` (the env's constructor arguments); `inf` and
    /// `nan` reach Python as floats.
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub kwargs: toml::Table,
    /// A Python module to import first (it may register the env); searched in the venv and
    /// the working folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub module: Option<String>,
    /// Overrides the registered time limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_episode_steps: Option<u64>,
}

#[typetag::serde(name = "gymnasium")]
impl EnvSpec for GymnasiumSpec {
    fn validate(&self) -> Result<()> {
        if self.id.trim().is_empty() {
            return Err(deer_core::Error::spec(
                "gymnasium: id is empty: give a registered env id, e.g. \"Pendulum-v1\"",
            ));
        }
        if let Some(steps) = self.max_episode_steps {
            deer_core::bounds::count("gymnasium: max_episode_steps", steps, 1)?;
        }
        Ok(())
    }

    fn build(&self) -> Result<Box<dyn Env>> {
        self.validate()?;
        Ok(Box::new(GymnasiumEnv::make(self)?))
    }

    fn label(&self) -> String {
        format!("gym-{}", self.id)
    }
}

deer_core::register_plugin!(
    Env,
    "gymnasium",
    "any gymnasium env with Box spaces, by id (kwargs, module), through embedded Python"
);

/// A live gymnasium env (the object `gymnasium.make` returned).
pub struct GymnasiumEnv {
    id: String,
    env: Py<PyAny>,
    step_method: Py<PyAny>,
    reset_method: Py<PyAny>,
    helpers: Py<PyModule>,
    /// The action space's dtype, or `None` when it is float32 (sent as made, no copy).
    action_dtype: Option<Py<PyAny>>,
    /// The action space's shape when it is not flat (actions are reshaped to it).
    action_shape: Option<Vec<usize>>,
    observation_space: BoxSpace,
    action_space: BoxSpace,
}

impl std::fmt::Debug for GymnasiumEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GymnasiumEnv")
            .field("id", &self.id)
            .finish_non_exhaustive()
    }
}

impl GymnasiumEnv {
    /// Imports `spec.module`, then `gymnasium.make`s the env and reads its spaces.
    pub fn make(spec: &GymnasiumSpec) -> Result<Self> {
        let id = spec.id.clone();
        with_python(|py| {
            let fail = |context: &str, err: PyErr| py_error(py, &id, context, err);
            if let Some(module) = &spec.module {
                py.import(module.as_str())
                    .map_err(|e| fail(&format!("importing module `{module}`"), e))?;
            }
            let gymnasium = py.import("gymnasium").map_err(|e| {
                fail(
                    "importing gymnasium (the project venv provides it: run scripts/setup-python)",
                    e,
                )
            })?;
            if spec.kwargs.contains_key("render_mode") {
                return Err(Error::spec(format!(
                    "gymnasium env `{id}`: kwargs.render_mode is not supported (deer steps envs \
                     headless; rendering windows would need a display)"
                )));
            }
            let kwargs = toml_table_to_py(py, &spec.kwargs).map_err(|e| fail("kwargs", e))?;
            if let Some(steps) = spec.max_episode_steps {
                kwargs
                    .set_item("max_episode_steps", steps)
                    .map_err(|e| fail("kwargs", e))?;
            }
            let env = gymnasium
                .call_method("make", (id.as_str(),), Some(&kwargs))
                .map_err(|e| fail("gymnasium.make", e))?;
            let helpers = helpers(py).map_err(|e| fail("loading deer's helpers", e))?;
            let space = |name: &str| -> Result<(BoxSpace, Bound<'_, PyAny>)> {
                let space = env.getattr(name).map_err(|e| fail(name, e))?;
                let what = name.trim_end_matches("_space");
                let bounds = helpers
                    .call_method1("box_bounds", (&space, what))
                    .map_err(|e| fail(name, e))?;
                let (low, high, shape): (Vec<f64>, Vec<f64>, Vec<usize>) =
                    bounds.extract().map_err(|e| fail(name, e))?;
                let dtype = space.getattr("dtype").map_err(|e| fail(name, e))?;
                Ok((BoxSpace::new(low, high, shape)?, dtype))
            };
            let (observation_space, _) = space("observation_space")?;
            let (action_space, action_dtype) = space("action_space")?;
            let method = |name: &str| env.getattr(name).map_err(|e| fail(name, e));
            Ok(Self {
                step_method: method("step")?.unbind(),
                reset_method: method("reset")?.unbind(),
                env: env.clone().unbind(),
                helpers: helpers.unbind(),
                action_dtype: if is_float32(&action_dtype).map_err(|e| fail("action_space", e))? {
                    None
                } else {
                    Some(action_dtype.unbind())
                },
                action_shape: (action_space.shape().len() != 1)
                    .then(|| action_space.shape().to_vec()),
                observation_space,
                action_space,
                id: id.clone(),
            })
        })
    }

    fn fail(&self, py: Python<'_>, context: &str, err: PyErr) -> Error {
        py_error(py, &self.id, context, err)
    }

    /// A Python observation as float64 values, checked against the observation space.
    fn observation(
        &self,
        py: Python<'_>,
        obs: &Bound<'_, PyAny>,
        context: &str,
    ) -> Result<Vec<f64>> {
        let values = match obs.cast::<PyArray1<f64>>() {
            Ok(array) => match array.readonly().as_slice() {
                Ok(slice) => slice.to_vec(),
                Err(_) => array
                    .to_vec()
                    .map_err(|e| Error::env(&self.id, e.to_string()))?,
            },
            Err(_) => py
                .import("numpy")
                .and_then(|np| np.call_method1("asarray", (obs, "float64")))
                .and_then(|a| a.call_method0("ravel"))
                .and_then(|a| a.extract::<Vec<f64>>())
                .map_err(|e| self.fail(py, &format!("{context}: the observation"), e))?,
        };
        self.observation_space
            .check_len(&values, &format!("{}: {context} observation", self.id))?;
        Ok(values)
    }
}

/// Whether a NumPy dtype is float32.
fn is_float32(dtype: &Bound<'_, PyAny>) -> PyResult<bool> {
    Ok(dtype.getattr("name")?.extract::<String>()? == "float32")
}

impl Env for GymnasiumEnv {
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        with_python(|py| {
            let kwargs = PyDict::new(py);
            if let Some(seed) = seed {
                kwargs
                    .set_item("seed", seed)
                    .map_err(|e| self.fail(py, "reset", e))?;
            }
            let result = self
                .reset_method
                .bind(py)
                .call((), Some(&kwargs))
                .map_err(|e| self.fail(py, "reset", e))?;
            let obs = result
                .cast::<PyTuple>()
                .map_err(|e| self.fail(py, "reset", e.into()))
                .and_then(|t| t.get_item(0).map_err(|e| self.fail(py, "reset", e)))?;
            self.observation(py, &obs, "reset")
        })
    }

    fn step(&mut self, action: &[f32]) -> Result<Step> {
        self.action_space
            .check_len(action, &format!("{} action", self.id))?;
        with_python(|py| {
            let mut array = PyArray1::from_slice(py, action).into_any();
            if let Some(shape) = &self.action_shape {
                array = array
                    .call_method1("reshape", (shape.clone(),))
                    .map_err(|e| self.fail(py, "step", e))?;
            }
            if let Some(dtype) = &self.action_dtype {
                array = array
                    .call_method1("astype", (dtype.bind(py),))
                    .map_err(|e| self.fail(py, "step", e))?;
            }
            let result = self
                .step_method
                .bind(py)
                .call1((array,))
                .map_err(|e| self.fail(py, "step", e))?;
            let parts = result
                .cast::<PyTuple>()
                .map_err(|e| self.fail(py, "step", e.into()))?;
            if parts.len() != 5 {
                return Err(Error::env(
                    &self.id,
                    format!(
                        "step returned {} values; gymnasium's API has 5",
                        parts.len()
                    ),
                ));
            }
            let item = |i: usize| parts.get_item(i).map_err(|e| self.fail(py, "step", e));
            let obs = self.observation(py, &item(0)?, "step")?;
            let reward: f64 = item(1)?
                .extract()
                .map_err(|e| self.fail(py, "step: the reward", e))?;
            let flag = |i: usize, what: &str| -> Result<bool> {
                item(i)?
                    .is_truthy()
                    .map_err(|e| self.fail(py, &format!("step: {what}"), e))
            };
            Ok(Step {
                obs,
                reward,
                terminated: flag(2, "terminated")?,
                truncated: flag(3, "truncated")?,
            })
        })
    }

    /// MuJoCo envs: `qpos` then `qvel`; classic envs: `unwrapped.state`.
    fn sim_state(&self) -> Option<Vec<f64>> {
        with_python(|py| {
            let state = self
                .helpers
                .bind(py)
                .call_method1("get_state", (self.env.bind(py),))
                .ok()?;
            if state.is_none() {
                return None;
            }
            state.extract::<Vec<f64>>().ok()
        })
    }

    fn set_sim_state(&mut self, state: &[f64]) -> Result<Vec<f64>> {
        with_python(|py| {
            let obs = self
                .helpers
                .bind(py)
                .call_method1("set_state", (self.env.bind(py), state.to_vec()))
                .map_err(|e| self.fail(py, "set_state", e))?;
            self.observation(py, &obs, "set_state")
        })
    }
}
