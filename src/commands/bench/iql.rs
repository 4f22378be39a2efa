//! `deer bench iql-update`: deer's IQL update (what `iql` and `pex` run offline and online)
//! against the PyTorch reference's, 1 and 2 threads.

use crate::algos::iql::bench::{IqlShapes, update_micros};
use crate::torch_reference::print_side_by_side;
use crate::{Error, Result};

/// The PyTorch reference (`scripts/iql_reference.py --bench`), embedded.
const TORCH_SCRIPT: &str = include_str!("../../../scripts/iql_reference.py");

/// Prints both engines' median ms per update and their ratio at 1 and 2 threads, each
/// thread count running deer and PyTorch back to back (without PyTorch, deer's alone).
pub fn iql_update(repeats: u64, torch_python: &str) -> Result<()> {
    let repeats = usize::try_from(repeats).map_err(|e| Error::spec(e.to_string()))?;
    let s = IqlShapes::default();
    let title = format!(
        "IQL update (value, critic and policy steps, backward, Adam, Polyak), features {} \
         action {} hidden {}x{} batch {}: median of {repeats} updates",
        s.features, s.action, s.hidden, s.hidden, s.batch
    );
    let shape = [
        ("features", s.features),
        ("action", s.action),
        ("hidden", s.hidden),
        ("batch", s.batch),
    ];
    print_side_by_side(
        title,
        torch_python,
        TORCH_SCRIPT,
        repeats,
        &shape,
        |threads| update_micros(s, threads, repeats),
    )
}
