//! DC/AC's checkpoint: the actor and critics (`dcac.safetensors`), the target critics, the
//! one Adam's state, the replay of sub-trajectories and the RNG
//! (`dcac_state.json`).

use std::path::Path;

use deer_core::{Result, state_file};
use deer_nn::autodiff::{Adam, params};
use deer_nn::noise::SeededRng;
use serde::{Deserialize, Serialize};

use super::Dcac;
use super::replay::TrajectoryReplay;

/// What `dcac_state.json` holds beside the weight files.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct State {
    rng: SeededRng,
}

/// The `format` tag of DC/AC's weight files.
const WEIGHTS: &str = "deer-dcac-v1";

/// Writes the whole agent into `dir`: the networks, the target critics, Adam's state, the
/// replay and `dcac_state.json`.
pub(super) fn save(dcac: &Dcac, dir: &Path) -> Result<()> {
    params::save(&dcac.nets, &dir.join("dcac.safetensors"), WEIGHTS)?;
    params::save(
        &dcac.targets,
        &dir.join("dcac_target_critics.safetensors"),
        WEIGHTS,
    )?;
    dcac.adam.save(&dir.join("dcac_adam.safetensors"))?;
    dcac.replay.save(&dir.join("dcac_memory.safetensors"))?;
    state_file::write(
        &dir.join("dcac_state.json"),
        &State {
            rng: dcac.rng.clone(),
        },
    )
}

/// Restores what [`save`] wrote into `dcac`, built from the same spec and sizes; nothing
/// changes unless every file reads.
pub(super) fn load(dcac: &mut Dcac, dir: &Path) -> Result<()> {
    // Everything is read before anything is replaced.
    let state: State = state_file::read(&dir.join("dcac_state.json"))?;
    let nets = params::load(dcac.nets.clone(), &dir.join("dcac.safetensors"), WEIGHTS)?;
    let targets = params::load(
        dcac.targets.clone(),
        &dir.join("dcac_target_critics.safetensors"),
        WEIGHTS,
    )?;
    let mut adam = Adam::new(dcac.spec.adam);
    adam.load(&dir.join("dcac_adam.safetensors"))?;
    let replay = TrajectoryReplay::load(
        &dir.join("dcac_memory.safetensors"),
        dcac.spec.buffer_size,
        dcac.shape.width(),
        dcac.shape.slots,
    )?;
    (dcac.nets, dcac.targets, dcac.adam, dcac.replay) = (nets, targets, adam, replay);
    dcac.rng = state.rng;
    Ok(())
}
