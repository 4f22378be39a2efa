//! DEER's GRU seq2seq, the paper's encoder-decoder (appendix, "Details of the pretrained
//! model"), on the fast path: one flat network ([`Seq2Seq`]) that pretraining trains, the
//! online encoders run and checkpoints store.
//!
//! Encoder, for an information state `(s_t, a_t, ..., a_{t+d-1})`:
//!
//! ```text
//! h_1 = GRU_en(MLP_S1(s_t), 0)
//! h_i = GRU_en(MLP_A(a_{t+i-2}), h_{i-1})          i = 2..d+1
//! ```
//!
//! `h_{d+1}` is the representation the agent acts on. Decoder, with attention over `(h_1, ..., h_{d+1})` (padding masked):
//!
//! ```text
//! h̄_0 = h_{d+1},   c_i = Attention((h_1..h_{d+1}), h̄_i)
//! h̄_1 = GRU_de(MLP_S2(0) ⊕ c_0, h̄_0)
//! h̄_i = GRU_de(MLP_S2(x_{i-1}) ⊕ c_{i-1}, h̄_{i-1})  i = 2..d
//! ŝ_{t+i} = MLP_S3(h̄_i ⊕ c_{i-1})                   i = 1..d
//! ```
//!
//! where `x_{i-1}` is the true `s_{t+i-1}` with the teacher-forcing probability and the
//! prediction `ŝ_{t+i-1}` otherwise (gradients flow through a fed prediction).

//!
//! The GRU's gates are in [`gru`]'s module doc. How it runs: all parameters are one flat
//! vector (Adam is one loop); a training batch is laid out step-major with its rows
//! sorted by delay, longest first ([`StepMajorBatch`]), so the rows still running at step
//! `i` are a prefix and padded steps cost nothing; every intermediate lives in a reusable
//! [`Seq2SeqTape`]; the GRU's gates and the attention are fused loops over
//! [`crate::activation`]'s vectorising `exp`/`sigmoid`/`tanh`, and each step's weight
//! products cover all its rows at once. `tests/seq2seq_vs_pytorch.rs` checks the
//! representation, the predictions, the loss and every gradient against PyTorch
//! (`scripts/gru_seq2seq_reference.py`).
//!
//! * [`config`]: [`Seq2SeqConfig`] (`K1`, `K2`, the attention score, the embeddings'
//!   activation).
//! * [`batch`]: [`Seq2SeqBatch`], padded pairs; [`input`]: [`StepMajorBatch`].
//! * [`network`]: the parameters, their initialisation and weights files.
//! * [`forward`], [`backward`]: training's passes; [`online`]: the incremental encoder.
//! * [`gru`]: the GRU cell; `rows`: row-wise helpers.

pub mod backward;
pub mod batch;
pub mod config;
pub mod forward;
pub mod gru;
pub mod input;
pub mod network;
pub mod online;
mod projection_memo;
mod rows;

pub use batch::Seq2SeqBatch;
pub use config::{Attention, EmbeddingActivation, Seq2SeqConfig};
pub use forward::Seq2SeqTape;
pub use input::StepMajorBatch;
pub use network::{Seq2Seq, WEIGHTS_FORMAT};
pub use online::OnlineScratch;
