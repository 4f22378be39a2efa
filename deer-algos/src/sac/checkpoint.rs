//! The SAC agent's checkpoint: everything a resumed run needs to continue exactly.
//!
//! | file | what |
//! |---|---|
//! | `actor.bpk`, `critic.bpk` | the trained networks in burn's format, which keeps the parameter ids the optimizer states are keyed by |
//! | `actor_optim.bpk`, `q1_optim.bpk`, `q2_optim.bpk` | the Adam moments and step counts |
//! | `replay.safetensors` | the replay buffer ([`ReplayBuffer::save`]) |
//! | `sac_state.json` | `log α`, its Adam state, the update count, the agent's RNG, the last actor/α losses |
//! | `actor.safetensors`, `critic.safetensors`, `critic_target.safetensors` | the weights in PyTorch's layout (read with `safetensors.torch.load_file`); the target critics are only kept here |

use std::path::Path;

use burn::module::Module;
use burn::optim::OptimizerRecord;
use burn::store::{BurnpackStore, ModuleSnapshot};
use deer_core::replay::ReplayBuffer;
use deer_core::{Error, Result};
use deer_encoders::nn::{ScalarAdam, store};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::Sac;

/// What `sac_state.json` holds.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScalarState {
    log_alpha: f64,
    alpha_optim: ScalarAdam,
    updates: u64,
    rng: ChaCha8Rng,
    last_actor_losses: Option<(f32, Option<f32>)>,
}

const STATE_FILE: &str = "sac_state.json";
const REPLAY_FILE: &str = "replay.safetensors";

/// Writes `sac`'s whole state into the folder `dir`.
pub(super) fn save(sac: &Sac, dir: &Path) -> Result<()> {
    save_native(&sac.actor, &dir.join("actor.bpk"))?;
    save_native(&sac.critic, &dir.join("critic.bpk"))?;
    save_optimizer(&sac.actor_optim, &dir.join("actor_optim.bpk"))?;
    let [q1_optim, q2_optim] = &sac.critic_optims;
    save_optimizer(q1_optim, &dir.join("q1_optim.bpk"))?;
    save_optimizer(q2_optim, &dir.join("q2_optim.bpk"))?;
    sac.buffer.save(&dir.join(REPLAY_FILE))?;
    store::save(&sac.actor, &dir.join("actor.safetensors"))?;
    store::save(&sac.critic, &dir.join("critic.safetensors"))?;
    store::save(&sac.target, &dir.join("critic_target.safetensors"))?;
    let state = ScalarState {
        log_alpha: sac.log_alpha,
        alpha_optim: sac.alpha_optim,
        updates: sac.updates,
        rng: sac.rng.clone(),
        last_actor_losses: sac.last_actor_losses,
    };
    let path = dir.join(STATE_FILE);
    let json = serde_json::to_vec(&state).map_err(|e| Error::Other(e.to_string()))?;
    std::fs::write(&path, json).map_err(|e| Error::io(&path, e))
}

/// Restores what [`save`] wrote into `sac`, which was built from the same spec and sizes.
/// Nothing is changed unless every file reads.
pub(super) fn load(sac: &mut Sac, dir: &Path) -> Result<()> {
    let path = dir.join(STATE_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let state: ScalarState = serde_json::from_str(&text)
        .map_err(|e| Error::Other(format!("{}: corrupt checkpoint: {e}", path.display())))?;
    let buffer = ReplayBuffer::load(
        &dir.join(REPLAY_FILE),
        sac.spec.buffer_size,
        sac.obs_dim,
        sac.action_dim,
    )?;
    let mut actor = sac.actor.clone();
    let mut critic = sac.critic.clone();
    let mut target = sac.target.clone();
    load_native(&mut actor, &dir.join("actor.bpk"))?;
    load_native(&mut critic, &dir.join("critic.bpk"))?;
    store::load(&mut target, &dir.join("critic_target.safetensors"))?;
    let actor_optim = load_optimizer(&dir.join("actor_optim.bpk"))?;
    let q1_optim = load_optimizer(&dir.join("q1_optim.bpk"))?;
    let q2_optim = load_optimizer(&dir.join("q2_optim.bpk"))?;
    sac.actor_optim = sac.spec.adam.config().init().load_record(actor_optim);
    let adam = sac.spec.adam.config();
    sac.critic_optims = [
        adam.init().load_record(q1_optim),
        adam.init().load_record(q2_optim),
    ];
    sac.acting_actor = actor.valid();
    sac.actor = actor;
    sac.critic = critic;
    sac.target = target;
    sac.buffer = buffer;
    sac.log_alpha = state.log_alpha;
    sac.alpha_optim = state.alpha_optim;
    sac.updates = state.updates;
    sac.rng = state.rng;
    sac.last_actor_losses = state.last_actor_losses;
    Ok(())
}

fn save_native<M: Module>(module: &M, path: &Path) -> Result<()> {
    let mut store = BurnpackStore::from_file(path).overwrite(true);
    module
        .save_into(&mut store)
        .map_err(|e| Error::Other(format!("saving {}: {e}", path.display())))
}

fn load_native<M: Module>(module: &mut M, path: &Path) -> Result<()> {
    if !path.is_file() {
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such checkpoint file"),
        ));
    }
    let mut store = BurnpackStore::from_file(path);
    let result = module
        .load_from(&mut store)
        .map_err(|e| Error::Other(format!("loading {}: {e}", path.display())))?;
    if !result.missing.is_empty() || !result.errors.is_empty() {
        return Err(Error::Other(format!(
            "loading {}: missing {:?}, errors {:?}",
            path.display(),
            result.missing,
            result.errors
        )));
    }
    Ok(())
}

fn save_optimizer(optim: &burn::optim::ModuleOptimizer, path: &Path) -> Result<()> {
    optim
        .to_record()
        .save(path)
        .map_err(|e| Error::Other(format!("saving {}: {e}", path.display())))
}

fn load_optimizer(path: &Path) -> Result<OptimizerRecord> {
    if !path.is_file() {
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such checkpoint file"),
        ));
    }
    OptimizerRecord::load(path)
        .map_err(|e| Error::Other(format!("loading {}: {e}", path.display())))
}
