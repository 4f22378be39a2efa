//! The error type shared by every deer library.

use std::path::PathBuf;

/// A deer result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in deer's libraries.
///
/// [`Error::is_usage`] tells a front end whether the user's input was at fault
/// (the CLI exits with code 2 for those) or something failed while running.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A spec is malformed or inconsistent: unknown plugin, wrong field, bad value.
    #[error("{0}")]
    Spec(String),
    /// An action or observation does not fit its space.
    #[error("{0}")]
    Space(String),
    /// An environment failed while resetting or stepping.
    #[error("environment `{env}`: {message}")]
    Env {
        /// Which environment.
        env: String,
        /// What went wrong, with the underlying message.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder involved.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// Anything else, with its message (plugins use this for their own failures).
    #[error("{0}")]
    Other(String),
}

impl Error {
    /// Whether the user's input caused this error (a usage error), rather than a run-time failure.
    pub fn is_usage(&self) -> bool {
        matches!(self, Error::Spec(_))
    }

    /// A spec error with the given message.
    pub fn spec(message: impl Into<String>) -> Self {
        Error::Spec(message.into())
    }

    /// Prefixes a spec error's message with the file it came from (other errors unchanged).
    pub fn with_origin(self, origin: &str) -> Self {
        match self {
            Error::Spec(msg) if !msg.starts_with(origin) => Error::Spec(format!("{origin}: {msg}")),
            other => other,
        }
    }

    /// An environment failure of `env` (a plugin name or gymnasium id).
    pub fn env(env: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Env {
            env: env.into(),
            message: message.into(),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
