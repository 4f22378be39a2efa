//! The models on deer-nn's autodiff path, `lstm_seq2seq` and `mlp_padded`, against
//! PyTorch implementations of their module docs (`scripts/seq2seq_models_reference.py`),
//! on the same weights and padded batch with delays 0..4: the teacher-forced predictions,
//! the loss and every parameter's gradient; the per-row errors of validation (the decoder
//! fed its own predictions); and the online steps (each row's representation and
//! predicted current state).

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::{Path, PathBuf};

use deer_encoders::Seq2SeqModel;
use deer_encoders::autodiff_model::AutodiffModel;
use deer_encoders::lstm_model::LstmModel;
use deer_encoders::mlp_padded_model::{MlpPaddedModel, MlpPaddedSpec};
use deer_encoders::seq2seq_model::ModelShape;
use deer_nn::autodiff::{params, values};
use deer_nn::burn::module::Module;
use deer_nn::burn::prelude::Tensor;
use deer_nn::fixture::{Fixture, assert_close};
use deer_nn::seq2seq::{Seq2SeqBatch, Seq2SeqConfig};
use deer_nn::weights::WeightsFile;

const STATE: usize = 3;
const ACTION: usize = 2;
const D: usize = 4;
const TOLERANCE: f32 = 1e-5;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn weights(model: &str) -> WeightsFile {
    WeightsFile::read_foreign_too(
        &fixture(&format!("{model}_weights.safetensors")),
        "pt",
        "fixture",
    )
    .unwrap()
}

fn batch(data: &Fixture) -> Seq2SeqBatch {
    let batch = data.seq2seq_batch().unwrap();
    assert_eq!(
        (batch.max_delay, batch.state_dim, batch.action_dim),
        (D, STATE, ACTION)
    );
    batch
}

/// The loss and its gradients against the fixture's.
fn check_loss<M: Module>(data: &Fixture, net: &M, loss: Tensor<1>, predictions: Tensor<3>) {
    let predicted = values(predictions).unwrap();
    assert_close(
        "predictions",
        &predicted,
        &data.values("predictions").unwrap(),
        TOLERANCE,
    );
    let value = values(loss.clone()).unwrap();
    assert_close("loss", &value, &data.values("loss").unwrap(), TOLERANCE);
    let grads = loss.backward();
    let named = params::named_gradients(net, &grads).unwrap();
    data.assert_named_close("grad", &named, TOLERANCE);
}

/// Validation's per-row errors, and each row's online representation (`width` values) and
/// predicted current state, against the fixture's.
fn check_validation_and_online(data: &Fixture, model: &mut dyn Seq2SeqModel, width: usize) {
    let batch = batch(data);
    let errors = model.row_errors(&batch).unwrap();
    assert_close(
        "row errors",
        &errors,
        &data.values("row_errors").unwrap(),
        TOLERANCE,
    );
    let representation = data.values("representation").unwrap();
    let own = data.values("own_predictions").unwrap();
    for (b, &d) in batch.delays.iter().enumerate() {
        let mut states = Vec::new();
        model
            .start(&batch.states[b * STATE..(b + 1) * STATE], &mut states)
            .unwrap();
        let actions = &batch.actions[b * D * ACTION..(b * D + d) * ACTION];
        if d > 0 {
            model.push_actions(actions, &mut states).unwrap();
        }
        assert_eq!(states.len(), (d + 1) * width, "row {b}: encoder states");
        assert_close(
            &format!("row {b}: representation"),
            &states[d * width..],
            &representation[b * width..(b + 1) * width],
            TOLERANCE,
        );
        if d > 0 {
            let predicted = model.predict_last(&states).unwrap();
            let at = (b * D + d - 1) * STATE;
            assert_close(
                &format!("row {b}: predicted state"),
                &predicted,
                &own[at..at + STATE],
                TOLERANCE,
            );
        }
    }
}

#[test]
fn lstm_seq2seq_matches_pytorch() {
    let data = Fixture::read(&fixture("lstm_seq2seq_data.safetensors")).unwrap();
    let config = Seq2SeqConfig {
        hidden: 8,
        embedding: 5,
        ..Seq2SeqConfig::default()
    };
    let model = LstmModel::new(&config, &ModelShape::new(STATE, ACTION, D), 0);
    let w = weights("lstm_seq2seq");
    let net = params::set_named(model.net().clone(), &mut |n, s| w.get(n, s)).unwrap();
    let model = model.with_net(net);
    let feed = data.values("true_state").unwrap();
    let (loss, predictions) = model.loss(&batch(&data), &feed).unwrap();
    check_loss(&data, model.net(), loss, predictions);
    check_validation_and_online(&data, &mut AutodiffModel::new(model), 8);
}

#[test]
fn mlp_padded_matches_pytorch() {
    let data = Fixture::read(&fixture("mlp_padded_data.safetensors")).unwrap();
    let spec = MlpPaddedSpec { hidden: vec![6, 7] };
    let model = MlpPaddedModel::new(&spec, &ModelShape::new(STATE, ACTION, D), 0);
    let w = weights("mlp_padded");
    let net = params::set_named(model.net().clone(), &mut |n, s| w.get(n, s)).unwrap();
    let model = model.with_net(net);
    let (loss, predictions) = model.loss(&batch(&data)).unwrap();
    check_loss(&data, model.net(), loss, predictions);
    check_validation_and_online(&data, &mut AutodiffModel::new(model), 7);
}

#[test]
fn a_batch_with_nothing_to_predict_is_no_step_and_no_error() {
    let shape = ModelShape::new(STATE, ACTION, D);
    let batch = Seq2SeqBatch {
        states: vec![0.5; 2 * STATE],
        actions: vec![0.0; 2 * D * ACTION],
        targets: vec![0.0; 2 * D * STATE],
        delays: vec![0, 0],
        max_delay: D,
        state_dim: STATE,
        action_dim: ACTION,
    };
    let config = Seq2SeqConfig {
        hidden: 4,
        embedding: 3,
        ..Seq2SeqConfig::default()
    };
    let spec = MlpPaddedSpec { hidden: vec![5] };
    let models: Vec<Box<dyn Seq2SeqModel>> = vec![
        Box::new(AutodiffModel::new(LstmModel::new(&config, &shape, 1))),
        Box::new(AutodiffModel::new(MlpPaddedModel::new(&spec, &shape, 1))),
    ];
    for mut model in models {
        let settings = deer_nn::AdamSettings::default();
        assert_eq!(model.train_step(&batch, &[], 1e-3, &settings).unwrap(), 0.0);
        assert_eq!(model.row_errors(&batch).unwrap(), [0.0, 0.0]);
    }
}
