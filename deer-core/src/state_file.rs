//! The JSON state file of a checkpoint (an agent's `sac_state.json`, an encoder's
//! `online_state.json`): the small values beside the tensor files, written compact and
//! read back with one wording of the error for a file that does not hold what it should.
//! The trainer reads its `trainer_state.json` through [`read`] too (it writes it
//! pretty-printed, as it always has).

use std::fmt::Display;
use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{Error, Result};

/// Writes `state` to `path` as compact JSON.
pub fn write<T: Serialize>(path: &Path, state: &T) -> Result<()> {
    let json = serde_json::to_vec(state).map_err(|e| Error::Other(e.to_string()))?;
    std::fs::write(path, json).map_err(|e| Error::io(path, e))
}

/// Reads the state that [`write()`] wrote to `path`; JSON that does not parse as `T` is a
/// [`corrupt`] checkpoint.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_slice(&text).map_err(|e| corrupt(path, e))
}

/// The error for a checkpoint file at `path` that does not hold what it should:
/// `<path>: corrupt checkpoint: <what>`.
pub fn corrupt(path: &Path, what: impl Display) -> Error {
    Error::Other(format!("{}: corrupt checkpoint: {what}", path.display()))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests fail loudly on purpose

    use super::*;

    #[test]
    fn a_state_reads_back_and_a_bad_one_is_a_corrupt_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x_state.json");
        write(&path, &(3u64, vec![0.5f64])).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "[3,[0.5]]");
        assert_eq!(read::<(u64, Vec<f64>)>(&path).unwrap(), (3, vec![0.5]));
        std::fs::write(&path, "{nope").unwrap();
        let err = read::<(u64, Vec<f64>)>(&path).unwrap_err().to_string();
        assert!(
            err.starts_with(&format!("{}: corrupt checkpoint: ", path.display())),
            "{err}"
        );
        let missing = read::<u64>(&dir.path().join("absent.json")).unwrap_err();
        assert!(missing.to_string().contains("absent.json"), "{missing}");
    }
}
