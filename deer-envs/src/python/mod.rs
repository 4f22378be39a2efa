//! Python through pyo3: the embedded interpreter ([`runtime`]), the `gymnasium` env plugin
//! ([`gymnasium`]), the comparison of native ports with their originals ([`mod@verify`]) and
//! the env throughput benchmark ([`mod@bench`]), and Minari dataset import/export
//! ([`mod@minari`]).

pub mod bench;
pub mod gymnasium;
pub mod minari;
pub mod runtime;
pub mod verify;

pub use gymnasium::{GymnasiumEnv, GymnasiumSpec};
pub use verify::{Differences, EnvPair, verify};
