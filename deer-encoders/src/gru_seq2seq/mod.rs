//! DEER's GRU seq2seq: the network ([`model`]) and its pretraining on info-state datasets.

pub mod bench;
pub mod dense;
pub mod encoder;
pub mod model;
pub mod online;
pub mod pretrain;

pub use encoder::{
    GruSeq2SeqEncoderSpec, PredictedStateEncoderSpec, PretrainedSeq2Seq, Seq2SeqEncoder,
};
pub use model::{Attention, EmbeddingActivation, Seq2Seq, Seq2SeqConfig, Seq2SeqInput};
pub use online::OnlineSeq2SeqSpec;
