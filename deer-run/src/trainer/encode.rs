//! The trainer's one call of an encoder, with the checks of what it returns.

use deer_core::{Encoder, Error, InfoState, Result};

/// Encodes `info`, checking that the encoder keeps its promised length and, when `finite`,
/// that what it returns is finite (so the agent never trains on NaN).
pub(crate) fn encode(
    encoder: &mut dyn Encoder,
    info: &InfoState,
    finite: bool,
) -> Result<Vec<f32>> {
    let h = encoder.encode(info)?;
    if h.len() != encoder.dim() {
        return Err(Error::Other(format!(
            "the encoder returned {} values but its dim() is {}",
            h.len(),
            encoder.dim()
        )));
    }
    if finite && let Some(i) = h.iter().position(|v| !v.is_finite()) {
        return Err(Error::Other(format!(
            "the encoder returned {} at index {i} for the information state at time {} \
             (its state from time {}); deer does not train on non-finite values",
            h[i], info.time, info.state_time
        )));
    }
    Ok(h)
}
