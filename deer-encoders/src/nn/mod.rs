//! The NN blocks shared by encoders and agents, on burn's `flex` CPU backend.
//!
//! * [`activation`]: `exp`, `sigmoid` and `tanh` in plain arithmetic, which vectorise.
//! * [`dense`]: the same perceptron on flat `f32` buffers with a hand-written backward
//!   pass and no per-step allocation, for hot loops (SAC's update); [`matmul`] under it.
//! * [`gru`]: a GRU cell with PyTorch's `nn.GRU` arithmetic and initialisation.
//! * [`mlp`]: a ReLU multilayer perceptron with PyTorch's default initialisation.
//! * [`adam`]: Adam settings with PyTorch's defaults, Adam on flat vectors, and a scalar
//!   Adam for SAC's α.
//! * [`store`]: safetensors save/load of a module, in PyTorch's layout.
//! * [`tensor`]: conversions between `Vec<f32>` and tensors, and the devices.

pub mod activation;
pub mod adam;
pub mod dense;
pub mod gru;
pub mod matmul;
pub mod mlp;
pub mod store;
pub mod tensor;

pub use adam::{AdamSettings, ScalarAdam, SliceAdam};
pub use dense::{DenseMlp, Tape};
pub use mlp::{Mlp, MlpConfig};
