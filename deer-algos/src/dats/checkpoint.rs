//! DATS's checkpoint: the ensemble (`dats_model.safetensors`), its Adam moments
//! (`dats_optimizer.safetensors`), the warm-start plans of the training and evaluation
//! streams (`dats_plans.safetensors`), the one-step transitions (`dats_data.safetensors`)
//! and the rest in `dats_state.json`.

use std::collections::BTreeMap;
use std::path::Path;

use deer_core::state_file;
use deer_core::tensor_file::{self, Column, TensorFile};
use deer_core::{Error, Result};
use deer_nn::SliceAdam;
use deer_nn::noise::SeededRng;
use serde::{Deserialize, Serialize};

use super::ensemble::EnsembleOptimizer;
use super::model_data::ModelData;
use super::{Dats, RetrainFigures};

/// What `dats_state.json` holds beside the tensor files.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct State {
    rng: SeededRng,
    /// Each stream's CEM generator and particle generator.
    streams: [(SeededRng, SeededRng); 2],
    train_last_time: Option<u64>,
    eval_last_time: Option<u64>,
    retrainings: u64,
    retrain_pending: bool,
    last_figures: Option<RetrainFigures>,
    /// Adam's step counts: each member's, then the bounds'.
    adam_steps: Vec<u64>,
}

const MODEL_FORMAT: &str = "deer-dats-model-v1";
const OPTIMIZER_FORMAT: &str = "deer-dats-optimizer-v1";
const PLAN_FORMAT: &str = "deer-dats-plans-v1";

/// Writes the whole agent into `dir`: the ensemble, its optimiser, both planning streams' plans,
/// the model data and `dats_state.json`.
pub(super) fn save(dats: &Dats, dir: &Path) -> Result<()> {
    if !dats.model.is_finite() {
        return Err(Error::Other(
            "dats: the model diverged (a weight is not finite); no checkpoint is written \
             from it"
                .into(),
        ));
    }
    deer_nn::weights::save(
        &dir.join("dats_model.safetensors"),
        &dats.model.named(),
        MODEL_FORMAT,
    )?;
    let mut columns = Vec::new();
    let adams = dats.optim.members.iter().chain([&dats.optim.bounds]);
    for (k, adam) in adams.enumerate() {
        columns.push(Column::f32(&format!("{k}.m"), vec![adam.m.len()], &adam.m));
        columns.push(Column::f32(&format!("{k}.v"), vec![adam.v.len()], &adam.v));
    }
    let meta = |format: &str| BTreeMap::from([("format".to_string(), format.to_string())]);
    tensor_file::write(
        &dir.join("dats_optimizer.safetensors"),
        &columns,
        &meta(OPTIMIZER_FORMAT),
    )?;
    let plans = [
        Column::f32(
            "train",
            vec![dats.train_stream.cem.plan().len()],
            dats.train_stream.cem.plan(),
        ),
        Column::f32(
            "eval",
            vec![dats.eval_stream.cem.plan().len()],
            dats.eval_stream.cem.plan(),
        ),
    ];
    tensor_file::write(
        &dir.join("dats_plans.safetensors"),
        &plans,
        &meta(PLAN_FORMAT),
    )?;
    dats.data.save(&dir.join("dats_data.safetensors"))?;
    let state = State {
        rng: dats.rng.clone(),
        streams: [&dats.train_stream, &dats.eval_stream].map(|s| (s.rng.clone(), s.noise.clone())),
        train_last_time: dats.train_stream.last_time,
        eval_last_time: dats.eval_stream.last_time,
        retrainings: dats.retrainings,
        retrain_pending: dats.retrain_pending,
        last_figures: dats.last_figures,
        adam_steps: dats
            .optim
            .members
            .iter()
            .chain([&dats.optim.bounds])
            .map(|a| a.t)
            .collect(),
    };
    state_file::write(&dir.join("dats_state.json"), &state)
}

/// Restores what [`save`] wrote into `dats`, built from the same spec and sizes; nothing
/// changes unless every file reads.
pub(super) fn load(dats: &mut Dats, dir: &Path) -> Result<()> {
    // Everything is read before anything is replaced.
    let path = dir.join("dats_state.json");
    let state: State = state_file::read(&path)?;
    let members = dats.optim.members.len();
    if state.adam_steps.len() != members + 1 {
        return Err(state_file::corrupt(
            &path,
            format!(
                "{} Adam step counts for {members} members and the bounds",
                state.adam_steps.len()
            ),
        ));
    }
    let mut model = dats.model.clone();
    model.set_named(&TensorFile::read(
        &dir.join("dats_model.safetensors"),
        MODEL_FORMAT,
        "DATS model",
    )?)?;
    let file = TensorFile::read(
        &dir.join("dats_optimizer.safetensors"),
        OPTIMIZER_FORMAT,
        "DATS optimizer state",
    )?;
    let mut adams = Vec::with_capacity(members + 1);
    for (k, (old, &t)) in dats
        .optim
        .members
        .iter()
        .chain([&dats.optim.bounds])
        .zip(&state.adam_steps)
        .enumerate()
    {
        let len = old.m.len();
        adams.push(SliceAdam {
            m: file.finite_f32s(&format!("{k}.m"), &[len])?,
            v: file.finite_f32s(&format!("{k}.v"), &[len])?,
            t,
        });
    }
    let plans = TensorFile::read(
        &dir.join("dats_plans.safetensors"),
        PLAN_FORMAT,
        "DATS plans",
    )?;
    let len = dats.train_stream.cem.plan().len();
    let (mut train_cem, mut eval_cem) =
        (dats.train_stream.cem.clone(), dats.eval_stream.cem.clone());
    train_cem.set_plan(&plans.finite_f32s("train", &[len])?)?;
    eval_cem.set_plan(&plans.finite_f32s("eval", &[len])?)?;
    let data = ModelData::load(
        &dir.join("dats_data.safetensors"),
        dats.state_dim,
        dats.action_dim,
    )?;
    let bounds = adams.pop().unwrap_or_default();
    dats.model = model;
    dats.optim = EnsembleOptimizer {
        members: adams,
        bounds,
    };
    dats.data = data;
    dats.train_stream.cem = train_cem;
    dats.eval_stream.cem = eval_cem;
    let [train, eval] = state.streams;
    (dats.train_stream.rng, dats.train_stream.noise) = train;
    (dats.eval_stream.rng, dats.eval_stream.noise) = eval;
    dats.train_stream.last_time = state.train_last_time;
    dats.eval_stream.last_time = state.eval_last_time;
    dats.rng = state.rng;
    dats.retrainings = state.retrainings;
    dats.retrain_pending = state.retrain_pending;
    dats.last_figures = state.last_figures;
    Ok(())
}
