//! Native MuJoCo environments: gymnasium's v5 locomotion and reaching tasks on `mujoco-rs`.
//!
//! Each env loads gymnasium's own XML from the project venv and follows its v5 source:
//! frame skip, observation, every reward term, termination, the reset noise law and the
//! time limit, with its constructor arguments as spec fields. Steps are bit-identical to
//! gymnasium from the same state (`deer env verify`, and the cross-check tests).
//!
//! * [`half_cheetah`], HalfCheetah-v5.
//! * [`hopper`], Hopper-v5.
//! * [`walker2d`], Walker2d-v5.
//! * [`ant`], Ant-v5.
//! * [`swimmer`], Swimmer-v5.
//! * [`reacher`], Reacher-v5.

pub mod ant;
mod common;
pub mod env;
pub mod half_cheetah;
pub mod hopper;
pub mod reacher;
pub mod sim;
pub mod swimmer;
pub mod walker2d;

pub use ant::{Ant, AntSpec, BodyRef};
pub use env::{MujocoEnv, MujocoTask};
pub use half_cheetah::{HalfCheetah, HalfCheetahSpec};
pub use hopper::{Hopper, HopperSpec};
pub use reacher::{Reacher, ReacherSpec};
pub use sim::MujocoSim;
pub use swimmer::{Swimmer, SwimmerSpec};
pub use walker2d::{Walker2d, Walker2dSpec};
