//! deer's GRU seq2seq against a PyTorch implementation of the paper's equations
//! (`scripts/gru_seq2seq_reference.py`), on the same weights and padded batch, for two
//! configurations (dot attention with ReLU embeddings and mixed teacher forcing;
//! scaled-dot attention, plain embeddings, always fed its own predictions): the training
//! pass (representation, predictions, per-row errors, the loss and every parameter's
//! gradient) and the online encoder's incremental steps (each row's representation, and
//! its predicted current state where the decoder was fed its own predictions).

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::{Path, PathBuf};

use deer_nn::seq2seq::{
    Attention, EmbeddingActivation, OnlineScratch, Seq2Seq, Seq2SeqBatch, Seq2SeqConfig,
    Seq2SeqTape, StepMajorBatch,
};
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
    deer_nn::fixture::assert_close(what, ours, theirs, TOLERANCE);
}

/// The `[rows, cols]` values of PyTorch's `[out, in]` weight in burn's `[in, out]` layout.
fn transpose(shape: &[usize], v: &[f32]) -> Vec<f32> {
    let (rows, cols) = (shape[0], shape[1]);
    (0..cols)
        .flat_map(|c| (0..rows).map(move |r| v[r * cols + c]))
        .collect()
}

const LAYERS: [&str; 8] = [
    "state_embedding",
    "action_embedding",
    "encoder_gru.input",
    "encoder_gru.hidden",
    "decoder_state_embedding",
    "decoder_gru.input",
    "decoder_gru.hidden",
    "output",
];

fn check_case(case: &str, attention: Attention, activation: EmbeddingActivation) {
    let config = Seq2SeqConfig {
        hidden: 8,
        embedding: 5,
        attention,
        embedding_activation: activation,
    };
    let mut net = Seq2Seq::zeros(&config, STATE, ACTION);
    net.load(&fixture(&format!("gru_seq2seq_{case}_weights.safetensors")))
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
    let (_, true_state) = data.get("true_state");
    let input = StepMajorBatch::new(&batch, &true_state);
    let mut tape = Seq2SeqTape::default();
    let squared = net.forward(&input, &mut tape);
    assert_close(
        &format!("{case}: representation"),
        &net.representation(&input, &tape),
        &data.get("representation").1,
    );
    // Past a row's delay deer computes nothing (PyTorch's padded steps are masked out of
    // the loss): compare the real steps, zeros elsewhere.
    let (shape, mut expected) = data.get("predictions");
    let (steps, state) = (shape[1], shape[2]);
    for (b, &d) in batch.delays.iter().enumerate() {
        expected[(b * steps + d) * state..(b + 1) * steps * state].fill(0.0);
    }
    assert_close(
        &format!("{case}: predictions"),
        &net.predictions_by_row(&input, &tape),
        &expected,
    );
    assert_close(
        &format!("{case}: row errors"),
        &net.row_errors(&input, &tape),
        &data.get("row_errors").1,
    );
    let values = (batch.delays.iter().sum::<usize>() * STATE) as f64;
    assert_close(
        &format!("{case}: loss"),
        &[(squared / values) as f32],
        &data.get("loss").1,
    );
    let mut grads = vec![0.0; net.params().len()];
    net.backward(&input, &mut tape, (1.0 / values) as f32, &mut grads);
    for name in LAYERS {
        let (w, b) = net.layer_of(&grads, name).unwrap();
        let (shape, expected) = data.get(&format!("grad.{name}.weight"));
        assert_close(
            &format!("{case}: {name}.weight grad"),
            w,
            &transpose(&shape, &expected),
        );
        assert_close(
            &format!("{case}: {name}.bias grad"),
            b,
            &data.get(&format!("grad.{name}.bias")).1,
        );
    }
    check_online(case, &net, &batch, &data, &true_state);
    // The weights file round-trips.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.safetensors");
    net.save(&path).unwrap();
    let mut back = Seq2Seq::zeros(&config, STATE, ACTION);
    back.load(&path).unwrap();
    assert_eq!(back, net);
}

/// The online encoder, one row at a time: `start` and `push_actions` (all actions at once,
/// or one at a time) give each row's representation; where the decoder was fed only its
/// own predictions, `predict_last` gives the row's last prediction.
fn check_online(case: &str, net: &Seq2Seq, batch: &Seq2SeqBatch, data: &Data, feed: &[f32]) {
    let representation = data.get("representation").1;
    let (shape, predictions) = data.get("predictions");
    let steps = shape[1];
    let (h, d) = (net.hidden_size(), batch.max_delay);
    let mut scratch = OnlineScratch::default();
    let mut states = Vec::new();
    let mut predicted = 0;
    for (b, &delay) in batch.delays.iter().enumerate() {
        let state = &batch.states[b * STATE..(b + 1) * STATE];
        let actions = &batch.actions[b * d * ACTION..(b * d + delay) * ACTION];
        net.start(state, &mut states, &mut scratch);
        let mut one_by_one = states.clone();
        net.push_actions(actions, &mut states, &mut scratch);
        // One at a time, with nothing kept from the pushes above: the same bits.
        let mut fresh = OnlineScratch::default();
        for action in actions.chunks_exact(ACTION) {
            net.push_actions(action, &mut one_by_one, &mut fresh);
        }
        assert_eq!(one_by_one, states, "{case}: row {b} one action at a time");
        assert_close(
            &format!("{case}: online representation of row {b}"),
            &states[delay * h..],
            &representation[b * h..(b + 1) * h],
        );
        check_half_precision(case, b, net, state, actions, &states);
        let own_predictions = feed[b * steps..b * steps + delay].iter().all(|&f| f == 0.0);
        if delay > 0 && own_predictions {
            let last = (b * steps + delay - 1) * STATE;
            assert_close(
                &format!("{case}: online predicted state of row {b}"),
                &net.predict_last(&states, &mut scratch),
                &predictions[last..last + STATE],
            );
            predicted += 1;
        }
    }
    if case == "scaled" {
        assert!(predicted > 0, "no row was fed only its own predictions");
    }
}

/// The online steps on the half-precision copies of `W_i` and `W_h` stay within 2e-3 of
/// the `f32` states (`full`), and differ from them (the copies are what ran).
fn check_half_precision(
    case: &str,
    row: usize,
    net: &Seq2Seq,
    state: &[f32],
    actions: &[f32],
    full: &[f32],
) {
    let mut scratch = OnlineScratch::default();
    scratch.use_half_precision(net).unwrap();
    let mut states = Vec::new();
    net.start(state, &mut states, &mut scratch);
    net.push_actions(actions, &mut states, &mut scratch);
    let worst = states
        .iter()
        .zip(full)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst <= 2e-3,
        "{case}: row {row}'s half-precision states are {worst} from f32's"
    );
    assert!(
        worst > 0.0,
        "{case}: row {row}: the half-precision copies did not run"
    );
}

#[test]
fn dot_attention_relu_embeddings_and_mixed_teacher_forcing_match_pytorch() {
    check_case("dot", Attention::Dot, EmbeddingActivation::Relu);
}

#[test]
fn scaled_dot_attention_fed_its_own_predictions_matches_pytorch() {
    check_case("scaled", Attention::ScaledDot, EmbeddingActivation::None);
}
