//! deer's encoders of information states, each an [`deer_core::EncoderSpec`] plugin, and
//! the seq2seq models they run.
//!
//! * `augmented` ([`augmented`]): the augmented state of SACAS (received state +
//!   zero-padded action slots).
//! * `pretrained_seq2seq` (also `gru_seq2seq`, its former name) and `predicted_state`
//!   ([`seq2seq_encoder`]): DEER's and DOLPS's encoders over a pretrained seq2seq model,
//!   frozen.
//! * `online_seq2seq` ([`online_seq2seq`]): online-DEER, refit on the agent's own
//!   interaction.
//!
//! The models: [`seq2seq_model`] (the [`Seq2SeqModel`] trait and its `[model]` plugins),
//! [`gru_model`] (the built-in `gru`, on deer-nn's fast path), [`lstm_model`]
//! (`lstm_seq2seq`) and [`mlp_padded_model`] (`mlp_padded`), both on the autodiff path with
//! [`autodiff_batch`]'s helpers, [`pretrain`] (`deer pretrain`, for any model), and
//! [`info_state_dataset`] (the supervised pairs, optionally standardised by
//! [`state_normalization`]). The networks themselves are in
//! `deer-nn`. [`probe`] is `deer probe`'s engine: how much of the true current state each
//! representation carries.

pub mod augmented;
pub mod autodiff_batch;
pub mod autodiff_model;
pub mod gru_model;
pub mod info_state_dataset;
pub mod lstm_model;
pub mod mlp_padded_model;
pub mod model_spec;
pub mod online_seq2seq;
pub mod pretrain;
pub mod probe;
pub mod seq2seq_encoder;
pub mod seq2seq_model;
pub mod state_normalization;

/// [`seq2seq_encoder`]'s path before it was named for the type it holds,
/// [`Seq2SeqEncoder`] (CHANGELOG.md).
#[deprecated(since = "0.1.0", note = "renamed `deer::encoders::seq2seq_encoder`")]
pub mod pretrained_encoder {
    pub use crate::seq2seq_encoder::*;
}

/// The network toolkit's path before it became a crate of its own (`deer-nn`, reached as
/// `deer::nn`): kept so that plugins written against it still build (CHANGELOG.md).
#[deprecated(
    since = "0.1.0",
    note = "the network toolkit is `deer::nn` (the deer-nn crate)"
)]
pub mod nn {
    pub use deer_nn::*;
}

pub use augmented::{AugmentedEncoder, AugmentedEncoderSpec};
pub use model_spec::ModelSpec;
pub use online_seq2seq::OnlineSeq2SeqSpec;
pub use seq2seq_encoder::{
    GruSeq2SeqEncoderSpec, PredictedStateEncoderSpec, PretrainedSeq2Seq,
    PretrainedSeq2SeqEncoderSpec, Seq2SeqEncoder,
};
pub use seq2seq_model::{ModelShape, OnlinePrecision, Seq2SeqModel, Seq2SeqModelSpec};
pub use state_normalization::StateNormalization;
