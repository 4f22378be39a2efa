//! `deer minari import|export`: Minari datasets in and out, through the embedded Python.

use std::path::Path;

#[cfg(feature = "python")]
use crate::Trajectories;
use crate::{Error, Result};

/// Imports the local Minari dataset `id` as a trajectory file at `out`.
#[cfg(feature = "python")]
pub fn import(id: &str, out: &Path) -> Result<()> {
    let data = crate::envs::python::minari::import(id)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    data.save(out)?;
    deer_run::output::print_lines([format!(
        "{}: {} episodes, {} steps from Minari dataset `{id}`",
        out.display(),
        data.episodes(),
        data.steps()
    )])
}

/// Exports the trajectory file `file` as the new local Minari dataset `id`.
#[cfg(feature = "python")]
pub fn export(file: &Path, id: &str) -> Result<()> {
    let data = Trajectories::load(file)?;
    let description = format!(
        "Exported by deer from {} ({}).",
        file.display(),
        data.metadata
            .get("sources")
            .map_or("unknown sources", String::as_str)
    );
    let folder = crate::envs::python::minari::export(&data, id, &description)?;
    deer_run::output::print_lines([format!(
        "Minari dataset `{id}`: {} episodes, {} steps in {}",
        data.episodes(),
        data.steps(),
        folder.display()
    )])
}

/// Without the `python` feature there is no Minari.
#[cfg(not(feature = "python"))]
pub fn import(_id: &str, _out: &Path) -> Result<()> {
    Err(unavailable())
}

/// Without the `python` feature there is no Minari.
#[cfg(not(feature = "python"))]
pub fn export(_file: &Path, _id: &str) -> Result<()> {
    Err(unavailable())
}

#[cfg(not(feature = "python"))]
fn unavailable() -> Error {
    Error::spec(
        "`deer minari` needs Python: this deer was built without the `python` feature \
         (rebuild with the default features)",
    )
}
