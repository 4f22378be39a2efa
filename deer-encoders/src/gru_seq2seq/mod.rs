//! DEER's GRU seq2seq: the network ([`model`]) and its pretraining on info-state datasets.

pub mod model;

pub use model::{Attention, EmbeddingActivation, Seq2Seq, Seq2SeqConfig, Seq2SeqInput};
