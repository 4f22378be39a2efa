//! Example deer plugins, written against deer's public API only:
//!
//! * delay `markov`: the delay follows a Markov chain over a set of delays (network jitter);
//! * encoder `pending_mean`: the received state, the mean of the pending actions and the
//!   delay as a fraction of its bound;
//! * model `tanh_rnn`: a seq2seq model on deer-nn's autodiff path (burn), which
//!   `deer pretrain` trains and the `gru_seq2seq` encoder runs.
//!
//! Linking this crate into a binary registers all three; see `src/bin/deer-example.rs` for a
//! `deer` command line that includes them, and README.md for the guide.

pub mod markov_delay;
pub mod pending_mean_encoder;
pub mod tanh_rnn_model;

pub use markov_delay::{MarkovDelay, MarkovDelaySpec};
pub use pending_mean_encoder::{PendingMeanEncoder, PendingMeanEncoderSpec};
pub use tanh_rnn_model::{TanhRnnModel, TanhRnnSpec};
