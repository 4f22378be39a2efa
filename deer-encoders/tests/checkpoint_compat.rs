//! A pretrained checkpoint written by deer before deer-nn (commit da83536: weights through
//! burn's store, tagged `format = "safetensors"`, and a `model.toml` without a model
//! `type`) still loads, and loads the weights it holds: every array, named and laid out
//! as PyTorch's `state_dict` (linear weights `[out, in]`), comes back unchanged.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::Path;

use deer_core::{Encoder, InfoState};
use deer_encoders::Seq2SeqEncoder;
use deer_encoders::pretrain::{MODEL_FILE, ModelInfo};
use deer_encoders::seq2seq_encoder::Output;
use deer_nn::seq2seq::{Seq2Seq, Seq2SeqConfig};
use safetensors::SafeTensors;

#[test]
fn a_checkpoint_of_the_previous_format_loads_its_weights() {
    let dir =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/seq2seq-checkpoint-da83536");
    let (info, model) = ModelInfo::load(&dir).unwrap();
    assert_eq!((info.state_dim, info.action_dim, info.max_delay), (3, 1, 3));
    assert_eq!(info.model.0.typetag_name(), "gru");
    assert_eq!(model.representation_dim(), 8);

    // The same file read into the network directly, and compared array by array.
    let config = Seq2SeqConfig {
        hidden: 8,
        embedding: 4,
        ..Seq2SeqConfig::default()
    };
    let mut net = Seq2Seq::zeros(&config, 3, 1);
    net.load(&dir.join(MODEL_FILE)).unwrap();
    let bytes = std::fs::read(dir.join(MODEL_FILE)).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let named = net.named(net.params());
    assert_eq!(named.len(), file.len());
    for t in &named {
        let view = file.tensor(&t.name).unwrap();
        assert_eq!(view.shape(), &t.shape[..], "{}", t.name);
        let stored: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert_eq!(stored, t.values, "{}", t.name);
    }

    // And it encodes.
    let mut encoder = Seq2SeqEncoder::new(model, Output::Representation);
    let info = InfoState {
        state: vec![0.1, -0.2, 0.3],
        actions: vec![0.5, -0.5],
        action_dim: 1,
        time: 9,
        state_time: 7,
    };
    let h = encoder.encode(&info).unwrap();
    assert_eq!(h.len(), 8);
    assert!(h.iter().all(|v| v.is_finite()));
}
