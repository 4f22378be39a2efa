//! The embedded Python interpreter: pointed at the project venv, errors turned into deer's.

use std::sync::Once;

use deer_core::Error;
use pyo3::prelude::*;
use pyo3::sync::OnceExt;
use pyo3::types::{PyDict, PyList};

/// The venv's `site-packages` baked in at build time (`scripts/setup-python`); the
/// environment variable `DEER_SITE_PACKAGES` overrides it at run time.
fn site_packages() -> String {
    std::env::var("DEER_SITE_PACKAGES").unwrap_or_else(|_| env!("DEER_SITE_PACKAGES").to_string())
}

/// Runs `f` holding the GIL, after pointing `sys.path` at the venv (once per process).
///
/// The embedded interpreter ignores `VIRTUAL_ENV`, and appending the venv (as
/// `site.addsitedir` does) lets the base interpreter's older packages shadow it, so the
/// venv's `site-packages` (with its `.pth` entries) goes to the front. The working folder is
/// added too, as `python -m` would, so a spec's `module` can be a file next to it.
pub fn with_python<R>(f: impl for<'py> FnOnce(Python<'py>) -> R) -> R {
    static PATHS: Once = Once::new();
    Python::attach(|py| {
        // Waiting on a plain `Once` while attached would deadlock with the thread running
        // the set-up once it lets go of the GIL: this one detaches while it waits.
        PATHS.call_once_py_attached(py, || {
            #[cfg(feature = "mujoco")]
            crate::mujoco::sim::route_mujoco_log();
            // A failure here shows up at the first import, with Python's own message.
            let _ = prepend_sys_path(py, &site_packages());
        });
        f(py)
    })
}

fn prepend_sys_path(py: Python<'_>, site_packages: &str) -> PyResult<()> {
    single_threaded_blas(py)?;
    let sys = py.import("sys")?;
    let path = sys.getattr("path")?.cast_into::<PyList>()?;
    let before: Vec<String> = path.extract()?;
    py.import("site")?
        .call_method1("addsitedir", (site_packages,))?;
    let after: Vec<String> = path.extract()?;
    let added: Vec<String> = after.into_iter().filter(|p| !before.contains(p)).collect();
    let mut front = added;
    front.push(".".to_string());
    let rest: Vec<String> = before.into_iter().filter(|p| !front.contains(p)).collect();
    front.extend(rest);
    sys.setattr("path", PyList::new(py, front)?)?;
    Ok(())
}

/// The BLAS thread-pool variables that [`single_threaded_blas`] sets.
const BLAS_THREAD_VARS: [&str; 3] = ["OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"];

/// Sets the BLAS pools of NumPy to one thread unless the user chose (before NumPy loads).
///
/// An env step makes tiny array operations; OpenBLAS's pool threads then spin between
/// them and take a core from deer's own loop (seen in `perf` as `blas_thread_server`).
fn single_threaded_blas(py: Python<'_>) -> PyResult<()> {
    let environ = py.import("os")?.getattr("environ")?;
    for var in BLAS_THREAD_VARS {
        environ.call_method1("setdefault", (var, "1"))?;
    }
    Ok(())
}

/// A Python exception as a deer error of env `env`: `context`, the exception's type and
/// message, and its traceback.
pub fn py_error(py: Python<'_>, env: &str, context: &str, err: PyErr) -> Error {
    let kind = err
        .get_type(py)
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "Exception".into());
    let traceback = err
        .traceback(py)
        .and_then(|tb| tb.format().ok())
        .unwrap_or_default();
    let message = err.value(py).to_string();
    let mut text = format!("{context}: Python raised {kind}: {message}");
    if !traceback.is_empty() {
        text.push('\n');
        text.push_str(traceback.trim_end());
    }
    Error::env(env, text)
}

/// A TOML value as the equivalent Python object (arrays → lists, tables → dicts, dates →
/// their TOML text; `inf` and `nan` stay floats).
pub fn toml_to_py<'py>(py: Python<'py>, value: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    use toml::Value;
    Ok(match value {
        Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        Value::Float(f) => f.into_pyobject(py)?.into_any(),
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(toml_to_py(py, item)?)?;
            }
            list.into_any()
        }
        Value::Table(table) => toml_table_to_py(py, table)?.into_any(),
    })
}

/// A TOML table as a Python dict.
pub fn toml_table_to_py<'py>(py: Python<'py>, table: &toml::Table) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    for (k, v) in table {
        dict.set_item(k, toml_to_py(py, v)?)?;
    }
    Ok(dict)
}

/// Loads deer's helper functions (`helpers.py`) as a module.
pub fn helpers(py: Python<'_>) -> PyResult<Bound<'_, PyModule>> {
    embedded_module(
        py,
        include_str!("helpers.py"),
        c"deer/helpers.py",
        c"deer_helpers",
    )
}

/// Python source embedded in deer (`code`) as the module `name`, reported as `file` in
/// tracebacks.
pub fn embedded_module<'py>(
    py: Python<'py>,
    code: &str,
    file: &std::ffi::CStr,
    name: &std::ffi::CStr,
) -> PyResult<Bound<'py, PyModule>> {
    let code = std::ffi::CString::new(code)
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
    PyModule::from_code(py, &code, file, name)
}
