//! The autodiff path: burn (re-exported as [`crate::burn`], so a plugin needs no version
//! pin of its own) and the few blocks every learning agent or encoder needs on it.
//!
//! * [`Mlp`], [`linear`] and [`xavier_linear`]: perceptrons and layers with PyTorch's
//!   initialisations from a seeded RNG ([`crate::init`], the fast path's draws).
//! * [`Adam`]: PyTorch's Adam, with a state that saves and loads.
//! * [`params`]: parameters as flat vectors and named arrays; [`params::polyak`]
//!   (target networks); [`params::save`] / [`params::load`] in [`crate::weights`]' format.
//! * [`TwinQ`]: the twin action values of the off-policy agents.
//! * [`tensor`]: the devices ([`train_device`] with autodiff, [`plain_device`] without) and
//!   conversions between `Vec<f32>` and tensors.
//!
//! A training step: build the loss on [`train_device`], `let grads = loss.backward()`,
//! `model = adam.step(model, &grads, lr)?`. Act and compute targets on `model.valid()`
//! (the same weights without autodiff). burn initialises lazily: build parameters with
//! `Param::from_tensor` (as [`linear`] does), and test that each one receives a gradient.

pub mod adam;
pub mod mlp;
pub mod params;
pub mod tensor;
pub mod twin_q;

pub use adam::Adam;
pub use mlp::{Mlp, linear, xavier_linear};
pub use tensor::{matrix, plain_device, train_device, values};
pub use twin_q::TwinQ;
