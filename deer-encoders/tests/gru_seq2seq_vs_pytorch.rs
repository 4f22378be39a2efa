//! deer's GRU seq2seq against a PyTorch implementation of the paper's equations
//! (`scripts/gru_seq2seq_reference.py`), on the same weights and padded batch, for two
//! configurations (dot attention with ReLU embeddings and mixed teacher forcing;
//! scaled-dot attention, plain embeddings, always fed its own predictions): the burn
//! module the encoders run online (representation, predictions), and the flat-buffer path
//! pretraining runs (also the per-row errors, the loss and every parameter's gradient).

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::{Path, PathBuf};

use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::TensorData;
use deer_encoders::gru_seq2seq::dense::{DenseInput, DenseSeq2Seq, Seq2SeqTape};
use deer_encoders::gru_seq2seq::{
    Attention, EmbeddingActivation, Seq2Seq, Seq2SeqConfig, Seq2SeqInput,
};
use deer_encoders::info_state_dataset::Seq2SeqBatch;
use deer_encoders::nn::store;
use deer_encoders::nn::tensor::{train_device, values};
use rand::SeedableRng;
use safetensors::SafeTensors;
use safetensors::tensor::Dtype;

const STATE: usize = 3;
const ACTION: usize = 2;
const TOLERANCE: f32 = 1e-5;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// A fixture file's tensors: shape and values as f32 (int64 ones converted).
struct Data {
    bytes: Vec<u8>,
}

impl Data {
    fn get(&self, name: &str) -> (Vec<usize>, Vec<f32>) {
        let tensors = SafeTensors::deserialize(&self.bytes).unwrap();
        let view = tensors
            .tensor(name)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let values = match view.dtype() {
            Dtype::F32 => view
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
            Dtype::I64 => view
                .data()
                .chunks_exact(8)
                .map(|b| i64::from_le_bytes(b.try_into().unwrap()) as f32)
                .collect(),
            other => panic!("{name}: unexpected dtype {other:?}"),
        };
        (view.shape().to_vec(), values)
    }
}

fn assert_close(what: &str, ours: &[f32], theirs: &[f32]) {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths differ");
    let worst = ours
        .iter()
        .zip(theirs)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
        .fold(0.0f32, f32::max);
    assert!(worst < TOLERANCE, "{what}: max relative difference {worst}");
}

/// The `[rows, cols]` values of PyTorch's `[out, in]` weight in burn's `[in, out]` layout.
fn transpose(shape: &[usize], v: &[f32]) -> Vec<f32> {
    let (rows, cols) = (shape[0], shape[1]);
    (0..cols)
        .flat_map(|c| (0..rows).map(move |r| v[r * cols + c]))
        .collect()
}

fn linears(model: &Seq2Seq) -> Vec<(&'static str, &Linear)> {
    vec![
        ("state_embedding", &model.state_embedding),
        ("action_embedding", &model.action_embedding),
        ("encoder_gru.input", &model.encoder_gru.input),
        ("encoder_gru.hidden", &model.encoder_gru.hidden),
        ("decoder_state_embedding", &model.decoder_state_embedding),
        ("decoder_gru.input", &model.decoder_gru.input),
        ("decoder_gru.hidden", &model.decoder_gru.hidden),
        ("output", &model.output),
    ]
}

fn check_case(case: &str, attention: Attention, activation: EmbeddingActivation) {
    let device = train_device();
    let config = Seq2SeqConfig {
        hidden: 8,
        embedding: 5,
        attention,
        embedding_activation: activation,
    };
    let mut model = config.init(
        STATE,
        ACTION,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(0),
        &device,
    );
    store::load(
        &mut model,
        &fixture(&format!("gru_seq2seq_{case}_weights.safetensors")),
    )
    .unwrap();
    let data = Data {
        bytes: std::fs::read(fixture(&format!("gru_seq2seq_{case}_data.safetensors"))).unwrap(),
    };
    let (shape, actions) = data.get("actions");
    let batch = Seq2SeqBatch {
        states: data.get("states").1,
        actions,
        targets: data.get("targets").1,
        delays: data.get("delays").1.iter().map(|&d| d as usize).collect(),
        max_delay: shape[1],
        state_dim: STATE,
        action_dim: ACTION,
    };
    let input = Seq2SeqInput::new(&batch, &device);
    let (tf_shape, tf) = data.get("true_state");
    let true_state = Tensor::from_data(TensorData::new(tf, [tf_shape[0], tf_shape[1]]), &device);
    let encoded = model.encode(&input);
    assert_close(
        &format!("{case}: representation"),
        &values(encoded.representation.clone()).unwrap(),
        &data.get("representation").1,
    );
    let predictions = model.decode(&encoded, &input, &true_state);
    assert_close(
        &format!("{case}: predictions"),
        &values(predictions.clone()).unwrap(),
        &data.get("predictions").1,
    );
    // Training runs on the flat-buffer path: the loss, the row errors and the gradients.
    check_dense(case, &model, &batch, &data);
}

/// The flat-buffer training path (pretraining's, `DenseSeq2Seq`) on the same weights and
/// batch: the representation, predictions, row errors, loss and every gradient.
fn check_dense(case: &str, model: &Seq2Seq, batch: &Seq2SeqBatch, data: &Data) {
    let dense = DenseSeq2Seq::from_model(model).unwrap();
    let input = DenseInput::new(batch, &data.get("true_state").1);
    let mut tape = Seq2SeqTape::default();
    let squared = dense.forward(&input, &mut tape);
    assert_close(
        &format!("{case} (dense): representation"),
        &dense.representation(&input, &tape),
        &data.get("representation").1,
    );
    // Past a row's delay the dense path computes nothing (PyTorch's padded steps are
    // masked out of the loss): compare the real steps, zeros elsewhere.
    let (shape, mut expected) = data.get("predictions");
    let (steps, state) = (shape[1], shape[2]);
    for (b, &d) in batch.delays.iter().enumerate() {
        expected[(b * steps + d) * state..(b + 1) * steps * state].fill(0.0);
    }
    assert_close(
        &format!("{case} (dense): predictions"),
        &dense.predictions_by_row(&input, &tape),
        &expected,
    );
    assert_close(
        &format!("{case} (dense): row errors"),
        &dense.row_errors(&input, &tape),
        &data.get("row_errors").1,
    );
    let values = (batch.delays.iter().sum::<usize>() * STATE) as f64;
    assert_close(
        &format!("{case} (dense): loss"),
        &[(squared / values) as f32],
        &data.get("loss").1,
    );
    let mut grads = vec![0.0; dense.params().len()];
    dense.backward(&input, &mut tape, (1.0 / values) as f32, &mut grads);
    for (name, _) in linears(model) {
        let (w, b) = dense.layer_of(&grads, name).unwrap();
        let (shape, expected) = data.get(&format!("grad.{name}.weight"));
        assert_close(
            &format!("{case} (dense): {name}.weight grad"),
            w,
            &transpose(&shape, &expected),
        );
        assert_close(
            &format!("{case} (dense): {name}.bias grad"),
            b,
            &data.get(&format!("grad.{name}.bias")).1,
        );
    }
    // Back to burn's module: the same parameters.
    let back = DenseSeq2Seq::from_model(&dense.to_model(&train_device())).unwrap();
    assert_eq!(back, dense);
}

#[test]
fn dot_attention_relu_embeddings_and_mixed_teacher_forcing_match_pytorch() {
    check_case("dot", Attention::Dot, EmbeddingActivation::Relu);
}

#[test]
fn scaled_dot_attention_fed_its_own_predictions_matches_pytorch() {
    check_case("scaled", Attention::ScaledDot, EmbeddingActivation::None);
}
