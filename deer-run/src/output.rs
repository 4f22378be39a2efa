//! How the commands write: lines to stdout that end quietly at a closed pipe, messages to
//! stderr.

use std::io::{ErrorKind, Write};

use deer_core::Error;

/// Writes a line to stderr; a closed stderr is ignored rather than a panic.
pub fn to_stderr(line: &str) {
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// Writes lines to stdout; a closed pipe (`deer list | head`) ends the output quietly.
pub fn print_lines(lines: impl IntoIterator<Item = String>) -> deer_core::Result<()> {
    let mut out = std::io::stdout().lock();
    for line in lines {
        if !write_line(&mut out, &line)? {
            break;
        }
    }
    Ok(())
}

/// Writes and flushes one line; `Ok(false)` when the reader has gone (a closed pipe).
pub fn write_line(out: &mut impl Write, line: &str) -> deer_core::Result<bool> {
    match writeln!(out, "{line}").and_then(|()| out.flush()) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(Error::io("<stdout>", e)),
    }
}
