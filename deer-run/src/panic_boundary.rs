//! A boundary that turns a panic (a bug in deer or a plugin: an index out of range, an
//! `unwrap` on a bad value) into an ordinary [`Error`] carrying the panic's message and
//! where it happened, so that a run still records itself as failed in `summary.json` and
//! the command line ends with an error instead of an abort.
//!
//! Out-of-memory aborts are not panics and cannot be caught: [`deer_core::memory`] refuses
//! what does not fit beforehand.

use std::any::Any;
use std::panic::{self, AssertUnwindSafe};
use std::sync::{Mutex, Once};

use deer_core::error::{Error, Result};

/// Where the last panic happened, `file:line:column`, on whichever thread (a panic in a
/// worker thread reaches the boundary on the thread that joined it).
static LAST_LOCATION: Mutex<Option<String>> = Mutex::new(None);

/// Installs (once per process) a panic hook that remembers each panic's location for
/// [`catch`], then runs the hook that was there before (which prints the panic).
fn install_hook() {
    static INSTALL: Once = Once::new();
    INSTALL.call_once(|| {
        let previous = panic::take_hook();
        panic::set_hook(Box::new(move |info| {
            let location = info
                .location()
                .map(|l| format!("{}:{}:{}", l.file(), l.line(), l.column()));
            if let Ok(mut last) = LAST_LOCATION.lock() {
                *last = location;
            }
            previous(info);
        }));
    });
}

/// The text of a panic's payload (a `&str` or `String` for `panic!` and `unwrap`).
fn payload_text(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

/// Runs `f`; a panic inside it becomes `Error::Other("{what} panicked at {location}:
/// {message} ...")`. `f`'s captures are taken as unwind-safe: after a panic the caller
/// only reports the error (and writes the summary), it does not use them again.
pub fn catch<T>(what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
    install_hook();
    panic::catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| {
        let location = LAST_LOCATION
            .lock()
            .ok()
            .and_then(|mut last| last.take())
            .map_or_else(String::new, |l| format!(" at {l}"));
        Err(Error::Other(format!(
            "{what} panicked{location}: {} (a bug: please report it with the spec)",
            payload_text(payload.as_ref())
        )))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_an_error_with_its_message_and_location() {
        let ok = catch("the test", || Ok(3));
        assert_eq!(ok.unwrap(), 3);
        let values: Vec<u32> = Vec::new();
        let index = values.len() + 2;
        let e = catch("the test", || Ok(values[index]))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("the test panicked at "), "{e}");
        assert!(e.contains("panic_boundary.rs"), "{e}");
        assert!(e.contains("index out of bounds"), "{e}");
        let e = catch::<()>("the test", || panic!("{} apples", 2))
            .unwrap_err()
            .to_string();
        assert!(e.contains(": 2 apples (a bug"), "{e}");
        let errors = catch::<()>("the test", || Err(Error::spec("plain")));
        assert_eq!(errors.unwrap_err().to_string(), "plain");
    }
}
