//! deer's encoders of information states, each an [`deer_core::EncoderSpec`] plugin.
//!
//! * `augmented`: the augmented state of SACAS (received state + zero-padded action slots).
//!
//! The GRU seq2seq of DEER, the decoder-prediction encoder of DOLPS, info-state datasets,
//! pretraining and the shared NN blocks land here too.

pub mod augmented;
pub mod gru_seq2seq;
pub mod info_state_dataset;
pub mod nn;

pub use augmented::{AugmentedEncoder, AugmentedEncoderSpec};
