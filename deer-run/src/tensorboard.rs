//! [`EventWriter`]: a TensorBoard event file of scalars, `events.out.tfevents.deer` in the
//! run's folder, so `tensorboard --logdir runs` shows every run.
//!
//! The format is TensorFlow's `TFRecord` of `Event` protocol buffers: each record is its
//! length (u64, little-endian), the masked CRC-32C of those 8 bytes, the bytes, and their
//! masked CRC-32C. The first event names the file version (`brain.Event:2`); each scalar
//! is an event with its step, wall time and a `Summary` of one `simple_value`.
//!
//! No maintained crate writes these without `protoc` at build time (`tensorboard-rs` is
//! unmaintained since 2022; `tboard` compiles TensorFlow's `.proto` files), so the three
//! messages are declared here with `prost`'s derive, and the records framed by hand; the
//! tests read them back with TensorBoard's own reader.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use prost::Message;

use deer_core::error::{Error, Result};

/// The event file's name in a run folder (TensorBoard finds files named `*tfevents*`).
pub const EVENTS_FILE: &str = "events.out.tfevents.deer";

/// `tensorflow.Event`: the fields deer writes (the others of its `oneof` keep their tags).
#[derive(Clone, PartialEq, Message)]
struct Event {
    #[prost(double, tag = "1")]
    wall_time: f64,
    #[prost(int64, tag = "2")]
    step: i64,
    #[prost(string, optional, tag = "3")]
    file_version: Option<String>,
    #[prost(message, optional, tag = "5")]
    summary: Option<Summary>,
}

/// `tensorflow.Summary`.
#[derive(Clone, PartialEq, Message)]
struct Summary {
    #[prost(message, repeated, tag = "1")]
    value: Vec<SummaryValue>,
}

/// `tensorflow.Summary.Value` with a `simple_value` (set even when 0: it is a `oneof`).
#[derive(Clone, PartialEq, Message)]
struct SummaryValue {
    #[prost(string, tag = "1")]
    tag: String,
    #[prost(float, optional, tag = "2")]
    simple_value: Option<f32>,
}

/// TFRecord's masked CRC-32C.
fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Appends scalar events to an event file.
pub struct EventWriter {
    path: PathBuf,
    out: BufWriter<File>,
    written: u64,
}

impl EventWriter {
    /// Creates `path` (it must not exist) with its file-version event.
    pub fn create(path: &Path) -> Result<Self> {
        let file = deer_core::files::create_new(path)?;
        let mut writer = Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            written: 0,
        };
        writer.record(&Event {
            wall_time: now(),
            step: 0,
            file_version: Some("brain.Event:2".into()),
            summary: None,
        })?;
        Ok(writer)
    }

    /// Reopens `path` as a checkpoint left it, `len` bytes long: later records (of a run
    /// that died before its next checkpoint) are cut off. A missing file (a run from before
    /// deer wrote event files), or `len` 0, starts a new one.
    pub fn resume(path: &Path, len: u64) -> Result<Self> {
        if len == 0 || !path.exists() {
            if path.exists() {
                std::fs::remove_file(path).map_err(|e| Error::io(path, e))?;
            }
            return Self::create(path);
        }
        let file = File::options()
            .write(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        let actual = file.metadata().map_err(|e| Error::io(path, e))?.len();
        if actual < len {
            return Err(Error::Other(format!(
                "{}: not the event file of this checkpoint (it should be at least {len} bytes \
                 long; it has {actual})",
                path.display()
            )));
        }
        let out = deer_core::files::cut_back(file, path, len)?;
        Ok(Self {
            path: path.to_path_buf(),
            out,
            written: len,
        })
    }

    /// Records `value` of `tag` at `step` (as TensorBoard's `float`).
    pub fn scalar(&mut self, step: u64, tag: &str, value: f64) -> Result<()> {
        self.record(&Event {
            wall_time: now(),
            step: i64::try_from(step).unwrap_or(i64::MAX),
            file_version: None,
            summary: Some(Summary {
                value: vec![SummaryValue {
                    tag: tag.to_string(),
                    simple_value: Some(value as f32),
                }],
            }),
        })
    }

    fn record(&mut self, event: &Event) -> Result<()> {
        let data = event.encode_to_vec();
        let len = (data.len() as u64).to_le_bytes();
        let mut record = Vec::with_capacity(data.len() + 16);
        record.extend_from_slice(&len);
        record.extend_from_slice(&masked_crc(&len).to_le_bytes());
        record.extend_from_slice(&data);
        record.extend_from_slice(&masked_crc(&data).to_le_bytes());
        self.out
            .write_all(&record)
            .map_err(|e| Error::io(&self.path, e))?;
        self.written += record.len() as u64;
        Ok(())
    }

    /// Writes buffered records and returns the file's length, for [`EventWriter::resume`].
    pub fn flushed_len(&mut self) -> Result<u64> {
        self.flush()?;
        Ok(self.written)
    }

    /// Writes buffered records to disk.
    pub fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::io(&self.path, e))
    }
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    /// The records of an event file, each checked against its CRCs.
    fn records(bytes: &[u8]) -> Vec<Event> {
        let mut out = Vec::new();
        let mut at = 0;
        while at < bytes.len() {
            let len_bytes = &bytes[at..at + 8];
            let len = u64::from_le_bytes(len_bytes.try_into().unwrap()) as usize;
            let crc = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap());
            assert_eq!(crc, masked_crc(len_bytes));
            let data = &bytes[at + 12..at + 12 + len];
            let crc = u32::from_le_bytes(bytes[at + 12 + len..at + 16 + len].try_into().unwrap());
            assert_eq!(crc, masked_crc(data));
            out.push(Event::decode(data).unwrap());
            at += 16 + len;
        }
        out
    }

    #[test]
    fn records_are_framed_and_resuming_cuts_what_came_after_the_checkpoint() {
        // The CRC-32C check value ("123456789" → 0xE3069283), then masked as TFRecord does.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(EVENTS_FILE);
        let mut w = EventWriter::create(&path).unwrap();
        w.scalar(1, "a/x", 0.0).unwrap();
        let len = w.flushed_len().unwrap();
        w.scalar(2, "a/x", 2.0).unwrap();
        w.flush().unwrap();
        drop(w);
        let mut w = EventWriter::resume(&path, len).unwrap();
        w.scalar(2, "a/y", -1.5).unwrap();
        w.flush().unwrap();
        let events = records(&std::fs::read(&path).unwrap());
        assert_eq!(events.len(), 3);
        assert_eq!(events[0].file_version.as_deref(), Some("brain.Event:2"));
        let scalar = |e: &Event| {
            let v = &e.summary.as_ref().unwrap().value[0];
            (e.step, v.tag.clone(), v.simple_value)
        };
        assert_eq!(scalar(&events[1]), (1, "a/x".into(), Some(0.0)));
        assert_eq!(scalar(&events[2]), (2, "a/y".into(), Some(-1.5)));
        assert!(EventWriter::resume(&path, 10_000).is_err());
    }
}
