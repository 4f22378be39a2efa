//! The CLI's logger: `log` records (MuJoCo's messages among them) as lines on stderr.

use std::collections::HashSet;
use std::io::Write;
use std::sync::Mutex;

use log::{Level, LevelFilter, Log, Metadata, Record};

/// Writes `warning: mujoco: ...`-style lines to stderr, each distinct message once (MuJoCo
/// repeats a model's deprecation warning at every load). The level is `DEER_LOG`
/// (`error`, `warn`, `info`, `debug`, `trace`, `off`; default `warn`).
struct StderrLogger {
    seen: Mutex<HashSet<String>>,
}

impl Log for StderrLogger {
    fn enabled(&self, metadata: &Metadata<'_>) -> bool {
        metadata.level() <= log::max_level()
    }

    fn log(&self, record: &Record<'_>) {
        if !self.enabled(record.metadata()) {
            return;
        }
        let level = match record.level() {
            Level::Error => "error",
            Level::Warn => "warning",
            Level::Info => "info",
            Level::Debug => "debug",
            Level::Trace => "trace",
        };
        let line = format!("{level}: {}: {}", record.target(), record.args());
        let first_time = self
            .seen
            .lock()
            .map(|mut seen| seen.insert(line.clone()))
            .unwrap_or(true);
        if first_time {
            let _ = writeln!(std::io::stderr(), "{}", line.trim_end());
        }
    }

    fn flush(&self) {}
}

/// Installs the logger (once; later calls do nothing).
pub fn init() {
    let level = std::env::var("DEER_LOG")
        .ok()
        .and_then(|v| v.parse::<LevelFilter>().ok())
        .unwrap_or(LevelFilter::Warn);
    let logger = Box::new(StderrLogger {
        seen: Mutex::new(HashSet::new()),
    });
    if log::set_boxed_logger(logger).is_ok() {
        log::set_max_level(level);
    }
}
