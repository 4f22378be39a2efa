//! [`MujocoSim`]: a MuJoCo model and its data, stepped as gymnasium's `MujocoEnv` steps them.

use std::path::{Path, PathBuf};
use std::sync::Once;

use deer_core::{BoxSpace, Error, Result};
use mujoco_rs::prelude::*;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The folder of gymnasium's MuJoCo XML files in the project venv (set at build time by
/// `scripts/setup-python`; the environment variable `DEER_SITE_PACKAGES` overrides it).
pub fn gymnasium_assets_dir() -> PathBuf {
    let site = std::env::var_os("DEER_SITE_PACKAGES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("DEER_SITE_PACKAGES")));
    site.join("gymnasium/envs/mujoco/assets")
}

/// Resolves an `xml_file` as gymnasium's `expand_model_path` does: a path starting with `.`
/// or `/` is used as it is, `~` is the home folder, anything else is one of gymnasium's assets.
pub fn resolve_xml(xml_file: &str) -> PathBuf {
    if xml_file.starts_with('.') || xml_file.starts_with('/') {
        PathBuf::from(xml_file)
    } else if let Some(rest) = xml_file.strip_prefix("~/") {
        std::env::var_os("HOME")
            .map(|home| Path::new(&home).join(rest))
            .unwrap_or_else(|| PathBuf::from(xml_file))
    } else {
        gymnasium_assets_dir().join(xml_file)
    }
}

/// Sends MuJoCo's messages to the `log` crate (target `mujoco`) instead of stderr and
/// `MUJOCO_LOG.TXT` in the working folder. Installed once, before the first model loads
/// (native or through Python's `mujoco`, which shares the library).
pub fn route_mujoco_log() {
    static ROUTED: Once = Once::new();
    ROUTED.call_once(|| {
        // SAFETY: `Once` makes this the only call, and it runs before this process loads a
        // model or steps a simulation through deer (the hook is installed before `from_xml`).
        #[allow(unsafe_code)]
        unsafe {
            mujoco_rs::logging::install_logging_hook()
        };
    });
}

/// The most physics steps per env step that a spec may ask for: gymnasium's envs use 2 to 5,
/// and a huge `frame_skip` would make one env step run for hours.
pub const MAX_FRAME_SKIP: u32 = 1000;

/// A MuJoCo simulation as gymnasium's `MujocoEnv` holds it: the model, its data, the frame
/// skip, the initial `qpos`/`qvel` and the action space (the actuators' control ranges as
/// float32).
pub struct MujocoSim {
    name: String,
    data: MjData<Box<MjModel>>,
    frame_skip: u32,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    action_space: BoxSpace,
    ctrl: Vec<f64>,
    post_constraint: bool,
}

impl std::fmt::Debug for MujocoSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoSim")
            .field("nq", &self.init_qpos.len())
            .field("nv", &self.init_qvel.len())
            .field("frame_skip", &self.frame_skip)
            .finish_non_exhaustive()
    }
}

impl MujocoSim {
    /// Loads `xml_file` (see [`resolve_xml`]) with `frame_skip` physics steps per env step;
    /// a `frame_skip` of 0 or over [`MAX_FRAME_SKIP`] is a spec error.
    pub fn load(env: &str, xml_file: &str, frame_skip: u32) -> Result<Self> {
        if !(1..=MAX_FRAME_SKIP).contains(&frame_skip) {
            return Err(Error::spec(format!(
                "{env}: frame_skip = {frame_skip}, but it must be from 1 to {MAX_FRAME_SKIP}"
            )));
        }
        let path = resolve_xml(xml_file);
        if !path.is_file() {
            return Err(Error::env(
                env,
                format!(
                    "the model file {} does not exist (xml_file = {xml_file:?}); gymnasium's \
                     assets come with the project venv: run scripts/setup-python",
                    path.display()
                ),
            ));
        }
        route_mujoco_log();
        let model = MjModel::from_xml(&path).map_err(|e| {
            Error::env(
                env,
                format!("MuJoCo could not load {}: {e}", path.display()),
            )
        })?;
        let data = MjData::try_new(Box::new(model))
            .map_err(|e| Error::env(env, format!("MuJoCo could not allocate data: {e}")))?;
        let ranges = data.model().actuator_ctrlrange();
        // gymnasium: `Box(low, high, dtype=float32)` from `actuator_ctrlrange.astype(float32)`.
        let low = ranges.iter().map(|r| f64::from(r[0] as f32)).collect();
        let high = ranges.iter().map(|r| f64::from(r[1] as f32)).collect();
        let nu = ranges.len();
        let action_space = BoxSpace::new(low, high, vec![nu])?;
        Ok(Self {
            name: env.to_string(),
            init_qpos: data.qpos().to_vec(),
            init_qvel: data.qvel().to_vec(),
            data,
            frame_skip,
            action_space,
            ctrl: vec![0.0; nu],
            post_constraint: true,
        })
    }

    /// Skips `mj_rnePostConstraint` after each step, for a task whose observation and
    /// reward never read what it computes (`cacc`, `cfrc_int`, `cfrc_ext`): the state, the
    /// observations and the rewards stay bit-identical to gymnasium's, and a step is a few
    /// percent cheaper. Those three arrays (so [`MujocoSim::cfrc_ext`]) are then not current.
    pub fn without_post_constraint(mut self) -> Self {
        self.post_constraint = false;
        self
    }

    /// The duration of one env step: `timestep * frame_skip` (gymnasium's `dt`).
    pub fn dt(&self) -> f64 {
        self.data.model().ffi().opt.timestep * f64::from(self.frame_skip)
    }

    /// The actuators' control ranges, as float32 bounds.
    pub fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    /// Generalized positions.
    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    /// Generalized velocities.
    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    /// `qpos` at load time (gymnasium's `init_qpos`).
    pub fn init_qpos(&self) -> &[f64] {
        &self.init_qpos
    }

    /// `qvel` at load time (gymnasium's `init_qvel`).
    pub fn init_qvel(&self) -> &[f64] {
        &self.init_qvel
    }

    /// The id of body `name`, if the model has one of that name.
    pub fn body_id(&self, name: &str) -> Option<usize> {
        // MuJoCo's names are C strings: one with a NUL cannot be a body's (and `name_to_id`
        // would panic on it).
        if name.contains('\0') {
            return None;
        }
        self.data.model().name_to_id(MjtObjBase::mjOBJ_BODY, name)
    }

    /// The names of the bodies in id order, the world's (`world`) first; unnamed bodies are
    /// left out.
    pub fn body_names(&self) -> Vec<&str> {
        let model = self.data.model();
        (0..self.nbody())
            .filter_map(|id| model.id_to_name(MjtObjBase::mjOBJ_BODY, id))
            .filter(|name| !name.is_empty())
            .collect()
    }

    /// The Cartesian position of body `id` (gymnasium's `get_body_com`, i.e. `data.body(..).xpos`).
    pub fn body_xpos(&self, id: usize) -> [f64; 3] {
        self.data.xpos()[id]
    }

    /// The number of bodies, the world (body 0) included.
    pub fn nbody(&self) -> usize {
        self.data.xpos().len()
    }

    /// The com-based external force on each body, the world first (gymnasium's
    /// `data.cfrc_ext`, current after [`MujocoSim::do_simulation`]).
    pub fn cfrc_ext(&self) -> &[[f64; 6]] {
        self.data.cfrc_ext()
    }

    /// `mj_resetData`, as gymnasium's `reset` does before `reset_model`.
    pub fn reset_data(&mut self) {
        self.data.reset();
    }

    /// Sets `qpos` and `qvel` and runs `mj_forward` (gymnasium's `set_state`).
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<()> {
        if qpos.len() != self.init_qpos.len() || qvel.len() != self.init_qvel.len() {
            return Err(Error::env(
                &self.name,
                format!(
                    "set_state: qpos has {} values and qvel {}, the model needs {} and {}",
                    qpos.len(),
                    qvel.len(),
                    self.init_qpos.len(),
                    self.init_qvel.len()
                ),
            ));
        }
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        Ok(())
    }

    /// `qpos` and `qvel` concatenated (gymnasium's `state_vector`).
    pub fn state_vector(&self) -> Vec<f64> {
        let mut state = self.qpos().to_vec();
        state.extend_from_slice(self.qvel());
        state
    }

    /// Sets the state from [`MujocoSim::state_vector`]'s layout.
    pub fn set_state_vector(&mut self, state: &[f64]) -> Result<()> {
        let nq = self.init_qpos.len();
        if state.len() != nq + self.init_qvel.len() {
            return Err(Error::env(
                &self.name,
                format!(
                    "set_state: the state has {} values, the model needs nq + nv = {}",
                    state.len(),
                    nq + self.init_qvel.len()
                ),
            ));
        }
        self.set_state(&state[..nq], &state[nq..])
    }

    /// gymnasium's `do_simulation`: sets the controls to `action` (float32 widened), runs
    /// `frame_skip` `mj_step`s, then `mj_rnePostConstraint` (so `cfrc_ext` is current),
    /// unless [`MujocoSim::without_post_constraint`] said it is not needed.
    pub fn do_simulation(&mut self, action: &[f32]) -> Result<()> {
        self.action_space.check_len(action, "action")?;
        for (c, &a) in self.ctrl.iter_mut().zip(action) {
            *c = f64::from(a);
        }
        self.data.ctrl_mut().copy_from_slice(&self.ctrl);
        for _ in 0..self.frame_skip {
            self.data.step();
        }
        if self.post_constraint {
            self.data.rne_post_constraint();
        }
        Ok(())
    }

    /// `init + U[-scale, scale)` for each value of `init` (NumPy's `uniform(low, high, size)`
    /// law, drawn with deer's RNG).
    pub fn uniform_noise(rng: &mut ChaCha8Rng, init: &[f64], scale: f64) -> Vec<f64> {
        init.iter()
            .map(|&x| {
                let u: f64 = rng.random();
                x + (-scale + (scale - -scale) * u)
            })
            .collect()
    }

    /// `init + scale * N(0, 1)` for each value of `init` (NumPy's `standard_normal` law).
    pub fn normal_noise(rng: &mut ChaCha8Rng, init: &[f64], scale: f64) -> Vec<f64> {
        init.iter()
            .map(|&x| {
                let n: f64 = rng.sample(StandardNormal);
                x + scale * n
            })
            .collect()
    }
}
