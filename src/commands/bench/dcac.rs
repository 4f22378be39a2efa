//! `deer bench dcac-update`: deer's DC/AC update against the PyTorch reference's, 1 and 2
//! threads.

use crate::algos::dcac::bench::{DcacShapes, update_micros};
use crate::torch_reference::print_side_by_side;
use crate::{Error, Result};

/// The PyTorch reference (`scripts/dcac_reference.py --bench`), embedded.
const TORCH_SCRIPT: &str = include_str!("../../../scripts/dcac_reference.py");

/// Prints both engines' median ms per update and their ratio at 1 and 2 threads, each
/// thread count running deer and PyTorch back to back (without PyTorch, deer's alone).
pub fn dcac_update(repeats: u64, torch_python: &str) -> Result<()> {
    let repeats = usize::try_from(repeats).map_err(|e| Error::spec(e.to_string()))?;
    let s = DcacShapes::default();
    let title = format!(
        "DC/AC update (losses over {} resampled steps, backward, Adam, Polyak), state {} \
         action {} K {} hidden {}x{} batch {}: median of {repeats} updates",
        s.slots, s.state, s.action, s.slots, s.hidden, s.hidden, s.batch
    );
    let shape = [
        ("state", s.state),
        ("action", s.action),
        ("slots", s.slots),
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
