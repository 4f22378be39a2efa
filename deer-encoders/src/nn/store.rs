//! Modules in safetensors files, in PyTorch's layout (readable with `safetensors.torch`).

use std::path::Path;

use burn::module::Module;
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot, PyTorchToBurnAdapter, SafetensorsStore};
use deer_core::{Error, Result};

/// Writes `module`'s parameters to `path` (linear weights transposed to PyTorch's
/// `[out, in]`; names as the module's field paths, e.g. `layers.0.weight`).
pub fn save<M: Module>(module: &M, path: &Path) -> Result<()> {
    let mut store = SafetensorsStore::from_file(path)
        .with_to_adapter(BurnToPyTorchAdapter)
        .overwrite(true);
    module
        .save_into(&mut store)
        .map_err(|e| Error::Other(format!("saving {}: {e}", path.display())))
}

/// Reads what [`save`] wrote (or a PyTorch `state_dict` saved with `safetensors.torch`) into
/// `module`, which must have the same structure; every parameter must be present.
pub fn load<M: Module>(module: &mut M, path: &Path) -> Result<()> {
    if !path.is_file() {
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such weights file"),
        ));
    }
    let mut store = SafetensorsStore::from_file(path).with_from_adapter(PyTorchToBurnAdapter);
    let result = module
        .load_from(&mut store)
        .map_err(|e| Error::Other(format!("loading {}: {e}", path.display())))?;
    if !result.missing.is_empty() || !result.errors.is_empty() {
        return Err(Error::Other(format!(
            "loading {}: missing {:?}, errors {:?}",
            path.display(),
            result.missing,
            result.errors
        )));
    }
    Ok(())
}
