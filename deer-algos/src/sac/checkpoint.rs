//! The SAC agent's checkpoint: everything a resumed run needs to continue exactly.
//!
//! | file | what |
//! |---|---|
//! | `actor.safetensors`, `critic.safetensors`, `critic_target.safetensors` | the networks in PyTorch's layout and names (read with `safetensors.torch.load_file`) |
//! | `optimizer.safetensors` | the Adam moments of the actor and of each critic, flat |
//! | `replay.safetensors` | the replay buffer ([`ReplayBuffer::save`]) |
//! | `sac_state.json` | `log α`, its Adam state, the Adam step counts, the update count, the agent's RNG, the last actor/α losses |

use std::collections::BTreeMap;
use std::path::Path;

use deer_core::replay::ReplayBuffer;
use deer_core::tensor_file::{self, Column, TensorFile};
use deer_core::{Error, Result, state_file};
use deer_nn::weights::NamedTensor;
use deer_nn::{ScalarAdam, SliceAdam};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::Sac;

/// What `sac_state.json` holds.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScalarState {
    log_alpha: f64,
    alpha_optim: ScalarAdam,
    /// Adam's step counts: the actor's, then each critic's.
    optim_steps: [u64; 3],
    updates: u64,
    rng: ChaCha8Rng,
    last_actor_losses: Option<(f32, Option<f32>)>,
}

const STATE_FILE: &str = "sac_state.json";
const REPLAY_FILE: &str = "replay.safetensors";
const OPTIMIZER_FILE: &str = "optimizer.safetensors";
const WEIGHTS_FORMAT: &str = "deer-sac-weights-v1";
const OPTIMIZER_FORMAT: &str = "deer-sac-optimizer-v1";

/// Writes `sac`'s whole state into the folder `dir`.
pub(super) fn save(sac: &Sac, dir: &Path) -> Result<()> {
    // A diverged agent's checkpoint could not be loaded (weights and moments must be
    // finite): fail the run here instead of writing it.
    let finite = |values: &[f32]| values.iter().all(|v| v.is_finite());
    let [q1, q2] = &sac.critic_optims;
    let scalars = [sac.log_alpha, sac.alpha_optim.m, sac.alpha_optim.v];
    if !(finite(sac.actor.net.params())
        && finite(sac.critic.q[0].params())
        && finite(sac.critic.q[1].params())
        && finite(sac.target.q[0].params())
        && finite(sac.target.q[1].params())
        && [&sac.actor_optim, q1, q2]
            .iter()
            .all(|adam| finite(&adam.m) && finite(&adam.v))
        && scalars.iter().all(|v| v.is_finite()))
    {
        return Err(Error::Other(
            "sac: the agent diverged (a weight, an Adam moment or log α is not finite); no \
             checkpoint is written from it (try smaller learning rates)"
                .into(),
        ));
    }
    let critic = |c: &super::TwinCritic| c.named([c.q[0].params(), c.q[1].params()]);
    write_weights(
        &dir.join("actor.safetensors"),
        &sac.actor.named(sac.actor.net.params()),
    )?;
    write_weights(&dir.join("critic.safetensors"), &critic(&sac.critic))?;
    write_weights(&dir.join("critic_target.safetensors"), &critic(&sac.target))?;
    let [q1, q2] = &sac.critic_optims;
    let mut columns = Vec::new();
    for (name, adam) in [("actor", &sac.actor_optim), ("q1", q1), ("q2", q2)] {
        columns.push(Column::f32(
            &format!("{name}.m"),
            vec![adam.m.len()],
            &adam.m,
        ));
        columns.push(Column::f32(
            &format!("{name}.v"),
            vec![adam.v.len()],
            &adam.v,
        ));
    }
    let metadata = BTreeMap::from([("format".to_string(), OPTIMIZER_FORMAT.to_string())]);
    tensor_file::write(&dir.join(OPTIMIZER_FILE), &columns, &metadata)?;
    sac.buffer.save(&dir.join(REPLAY_FILE))?;
    let state = ScalarState {
        log_alpha: sac.log_alpha,
        alpha_optim: sac.alpha_optim,
        optim_steps: [sac.actor_optim.t, q1.t, q2.t],
        updates: sac.updates,
        rng: sac.rng.clone(),
        last_actor_losses: sac.last_actor_losses,
    };
    state_file::write(&dir.join(STATE_FILE), &state)
}

/// Writes named arrays as a safetensors file (in PyTorch's layout).
fn write_weights(path: &Path, tensors: &[NamedTensor]) -> Result<()> {
    deer_nn::weights::save(path, tensors, WEIGHTS_FORMAT)
}

/// Restores what [`save`] wrote into `sac`, which was built from the same spec and sizes.
/// Nothing is changed unless every file reads.
pub(super) fn load(sac: &mut Sac, dir: &Path) -> Result<()> {
    let state: ScalarState = state_file::read(&dir.join(STATE_FILE))?;
    let buffer = ReplayBuffer::load(
        &dir.join(REPLAY_FILE),
        sac.spec.buffer_size,
        sac.obs_dim,
        sac.action_dim,
    )?;
    let mut actor = sac.actor.clone();
    let mut critic = sac.critic.clone();
    let mut target = sac.target.clone();
    let weights = |name: &str| TensorFile::read(&dir.join(name), WEIGHTS_FORMAT, "SAC weights");
    let file = weights("actor.safetensors")?;
    actor.set_named(&mut |name, shape| file.finite_f32s(name, shape))?;
    let file = weights("critic.safetensors")?;
    critic.set_named(&mut |name, shape| file.finite_f32s(name, shape))?;
    let file = weights("critic_target.safetensors")?;
    target.set_named(&mut |name, shape| file.finite_f32s(name, shape))?;
    let file = TensorFile::read(
        &dir.join(OPTIMIZER_FILE),
        OPTIMIZER_FORMAT,
        "SAC optimizer state",
    )?;
    let moments = |name: &str, len: usize, t: u64| -> Result<SliceAdam> {
        Ok(SliceAdam {
            m: file.finite_f32s(&format!("{name}.m"), &[len])?,
            v: file.finite_f32s(&format!("{name}.v"), &[len])?,
            t,
        })
    };
    let [t_actor, t1, t2] = state.optim_steps;
    let actor_optim = moments("actor", actor.net.params().len(), t_actor)?;
    let q1 = moments("q1", critic.q[0].params().len(), t1)?;
    let q2 = moments("q2", critic.q[1].params().len(), t2)?;
    sac.actor = actor;
    sac.critic = critic;
    sac.target = target;
    sac.actor_optim = actor_optim;
    sac.critic_optims = [q1, q2];
    sac.buffer = buffer;
    sac.log_alpha = state.log_alpha;
    sac.alpha_optim = state.alpha_optim;
    sac.updates = state.updates;
    sac.rng = state.rng;
    sac.last_actor_losses = state.last_actor_losses;
    Ok(())
}
