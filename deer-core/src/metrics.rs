//! [`MetricsWriter`]: the run's `metrics.csv`, one `step,metric,value` row per scalar.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The first line of every metrics file.
const HEADER: &str = "step,metric,value";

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
        writer.write_line(format_args!("{HEADER}"))?;
        Ok(writer)
    }

    /// Reopens the `path` of a run being resumed after `step`: rows logged after `step`
    /// (by a run that died before its next checkpoint) are dropped, atomically, so the file
    /// reads as if the run had never stopped; new rows are appended.
    pub fn resume(path: &Path, step: u64) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut lines = text.lines();
        if lines.next() != Some(HEADER) {
            return Err(Error::Other(format!(
                "{}: not a deer metrics file (its first line is not `{HEADER}`)",
                path.display()
            )));
        }
        let mut kept = format!("{HEADER}\n");
        for (number, line) in lines.enumerate() {
            let row_step = line
                .split(',')
                .next()
                .and_then(|s| s.parse::<u64>().ok())
                .ok_or_else(|| {
                    Error::Other(format!(
                        "{}:{}: a row without a step: `{line}`",
                        path.display(),
                        number + 2
                    ))
                })?;
            if row_step <= step {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        if kept.len() != text.len() {
            crate::run_dir::RunDir::write_atomic(path, kept.as_bytes())?;
        }
        let file = File::options()
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
        })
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resuming_drops_the_rows_after_the_checkpoint_and_appends() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.csv");
        let mut w = MetricsWriter::create(&path).unwrap();
        for step in [1, 2, 3, 4] {
            w.log(step, "x", step as f64).unwrap();
        }
        w.flush().unwrap();
        drop(w);
        let mut w = MetricsWriter::resume(&path, 2).unwrap();
        w.log(3, "y", 0.5).unwrap();
        w.flush().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, "step,metric,value\n1,x,1\n2,x,2\n3,y,0.5\n");
        std::fs::write(&path, "something else\n").unwrap();
        assert!(MetricsWriter::resume(&path, 2).is_err());
    }
}
