//! [`MetricsWriter`]: the run's `metrics.csv`, one `step,metric,value` row per scalar.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Appends scalars to a CSV file in long format (`step,metric,value`), so new metric
/// names never change the header; pivot on `metric` to plot.
pub struct MetricsWriter {
    path: PathBuf,
    out: BufWriter<File>,
}

impl MetricsWriter {
    /// Creates `path` with its header (the file must not exist yet).
    pub fn create(path: &Path) -> Result<Self> {
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        let mut writer = Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
        };
        writer.write_line(format_args!("step,metric,value"))?;
        Ok(writer)
    }

    fn write_line(&mut self, line: std::fmt::Arguments<'_>) -> Result<()> {
        writeln!(self.out, "{line}").map_err(|e| Error::io(&self.path, e))
    }

    /// Records `value` of `metric` at `step`.
    pub fn log(&mut self, step: u64, metric: &str, value: f64) -> Result<()> {
        self.write_line(format_args!("{step},{metric},{value}"))
    }

    /// Writes buffered rows to disk.
    pub fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::io(&self.path, e))
    }
}
