//! The `transformer` model against PyTorch's `nn.TransformerEncoderLayer`
//! (`scripts/transformer_reference.py`), on the same weights and padded batch with delays
//! 0..4: the representations, the predictions, the loss and every parameter's gradient;
//! validation's per-row errors; and the online steps (each row's representation and
//! predicted current state).

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::{Path, PathBuf};

use deer::encoders::autodiff_model::{AutodiffModel, AutodiffSeq2Seq};
use deer::encoders::{ModelShape, Seq2SeqModel};
use deer::nn::autodiff::{params, values};
use deer::nn::fixture::{Fixture, assert_close};
use deer::nn::seq2seq::Seq2SeqBatch;
use deer::nn::weights::WeightsFile;
use deer_plugin_transformer::{TransformerModel, TransformerSpec};

const STATE: usize = 3;
const ACTION: usize = 2;
const D: usize = 4;
const DIM: usize = 8;
const TOLERANCE: f32 = 1e-5;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn model() -> TransformerModel {
    let spec = TransformerSpec {
        dim: DIM,
        heads: 4,
        layers: 2,
        feedforward: 12,
    };
    let model = TransformerModel::new(&spec, &ModelShape::new(STATE, ACTION, D), 0);
    let w =
        WeightsFile::read_foreign_too(&fixture("weights.safetensors"), "pt", "fixture").unwrap();
    let net = params::set_named(model.net().clone(), &mut |n, s| w.get(n, s)).unwrap();
    model.with_net(net)
}

fn batch(data: &Fixture) -> Seq2SeqBatch {
    let batch = data.seq2seq_batch().unwrap();
    assert_eq!(
        (batch.max_delay, batch.state_dim, batch.action_dim),
        (D, STATE, ACTION)
    );
    batch
}

#[test]
fn the_training_pass_matches_pytorch() {
    let data = Fixture::read(&fixture("data.safetensors")).unwrap();
    let model = model();
    let (loss, representation, predictions) = model.loss(&batch(&data)).unwrap();
    let expected = data.values("representation").unwrap();
    assert_close(
        "representation",
        &values(representation).unwrap(),
        &expected,
        TOLERANCE,
    );
    let expected = data.values("predictions").unwrap();
    assert_close(
        "predictions",
        &values(predictions).unwrap(),
        &expected,
        TOLERANCE,
    );
    let value = values(loss.clone()).unwrap();
    assert_close("loss", &value, &data.values("loss").unwrap(), TOLERANCE);
    let named = params::named_gradients(model.net(), &loss.backward()).unwrap();
    data.assert_named_close("grad", &named, TOLERANCE);
}

#[test]
fn validation_and_the_online_steps_match_pytorch() {
    let data = Fixture::read(&fixture("data.safetensors")).unwrap();
    let mut model = AutodiffModel::new(model());
    let batch = batch(&data);
    let errors = model.row_errors(&batch).unwrap();
    assert_close(
        "row errors",
        &errors,
        &data.values("row_errors").unwrap(),
        TOLERANCE,
    );
    let representation = data.values("representation").unwrap();
    let predictions = data.values("predictions").unwrap();
    for (b, &d) in batch.delays.iter().enumerate() {
        let mut states = Vec::new();
        model
            .start(&batch.states[b * STATE..(b + 1) * STATE], &mut states)
            .unwrap();
        if d > 0 {
            let actions = &batch.actions[b * D * ACTION..(b * D + d) * ACTION];
            model.push_actions(actions, &mut states).unwrap();
        }
        assert_eq!(states.len(), (d + 1) * DIM, "row {b}: encoder states");
        assert_close(
            &format!("row {b}: representation"),
            &states[d * DIM..],
            &representation[b * DIM..(b + 1) * DIM],
            TOLERANCE,
        );
        if d > 0 {
            let at = (b * D + d - 1) * STATE;
            assert_close(
                &format!("row {b}: predicted state"),
                &model.predict_last(&states).unwrap(),
                &predictions[at..at + STATE],
                TOLERANCE,
            );
        }
    }
}
