//! Content hashes of what deer writes, checked when it reads them back, so that a changed
//! byte (a bit flip, a hand edit, two files swapped, a file cut short) is refused with an
//! error naming the file instead of being trained on.
//!
//! A folder deer writes whole (a checkpoint, a pretrained model) gets a `SHA256SUMS` file
//! listing the SHA-256 of each file in it, in the format of `sha256sum` (so
//! `sha256sum -c SHA256SUMS` checks it by hand too). [`verify`] checks every listed file.
//! Safetensors files also carry the hash of their arrays in their own metadata
//! ([`deer_core::tensor_file`]), which covers a dataset file on its own.

use std::fmt::Write as _;
use std::io::Read;
use std::path::{Path, PathBuf};

use deer_core::files::hex;
use sha2::{Digest, Sha256};

use deer_core::error::{Error, Result};

/// The manifest's file name.
pub const MANIFEST_FILE: &str = "SHA256SUMS";

/// The lowercase hex SHA-256 of `bytes` (moved to [`deer_core::files::sha256_hex`]; kept
/// here for the paths written before).
pub use deer_core::files::sha256_hex;

fn file_sha256(path: &Path) -> Result<String> {
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut hasher = Sha256::new();
    let mut buffer = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buffer).map_err(|e| Error::io(path, e))?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

/// The files under `dir`, as paths relative to it with `/` separators, sorted.
fn files_under(dir: &Path, prefix: &str, out: &mut Vec<String>) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .map(|entry| entry.map(|e| e.path()).map_err(|e| Error::io(dir, e)))
        .collect::<Result<_>>()?;
    entries.sort();
    for path in entries {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let relative = format!("{prefix}{name}");
        if path.is_dir() {
            files_under(&path, &format!("{relative}/"), out)?;
        } else if relative != MANIFEST_FILE {
            out.push(relative);
        }
    }
    Ok(())
}

/// Writes `dir/SHA256SUMS` for every file under `dir` (call it last, once the folder is
/// complete).
pub fn write(dir: &Path) -> Result<()> {
    let mut files = Vec::new();
    files_under(dir, "", &mut files)?;
    write_files(dir, &files)
}

/// Writes `dir/SHA256SUMS` for `files` (paths relative to `dir`) only: the files a loader
/// reads, leaving others in the folder (logs, summaries) free to change.
pub fn write_files(dir: &Path, files: &[String]) -> Result<()> {
    let mut text = String::new();
    for file in files {
        let _ = writeln!(text, "{}  {file}", file_sha256(&dir.join(file))?);
    }
    let path = dir.join(MANIFEST_FILE);
    std::fs::write(&path, text).map_err(|e| Error::io(&path, e))
}

/// Whether a folder's contents were checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verified {
    /// Every file the manifest lists is there with its hash.
    Yes,
    /// The folder has no manifest (written by a deer from before manifests): nothing
    /// could be checked.
    NoManifest,
}

/// Checks every file that `dir/SHA256SUMS` lists against its hash; a missing, changed or
/// unlisted-but-expected file is an error naming it. A folder without a manifest is
/// [`Verified::NoManifest`] (the caller decides whether to warn).
pub fn verify(dir: &Path) -> Result<Verified> {
    let path = dir.join(MANIFEST_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Verified::NoManifest),
        Err(e) => return Err(Error::io(&path, e)),
    };
    let corrupt = |why: String| Error::Other(format!("{}: corrupt: {why}", dir.display()));
    let mut listed = 0;
    for (n, line) in text.lines().enumerate() {
        let Some((hash, file)) = line.split_once("  ") else {
            return Err(corrupt(format!(
                "line {} of {MANIFEST_FILE} is not `<sha256>  <file>`",
                n + 1
            )));
        };
        let target = dir.join(file);
        if file.split('/').any(|part| part == ".." || part.is_empty()) || !target.is_file() {
            return Err(corrupt(format!(
                "{MANIFEST_FILE} lists `{file}`, which is missing"
            )));
        }
        let actual = file_sha256(&target)?;
        if actual != hash {
            return Err(Error::Other(format!(
                "{}: corrupt: its SHA-256 is {actual}, but {} says {hash} (the file \
                 changed after deer wrote it)",
                target.display(),
                path.display()
            )));
        }
        listed += 1;
    }
    if listed == 0 {
        return Err(corrupt(format!("{MANIFEST_FILE} lists no files")));
    }
    Ok(Verified::Yes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_verifies_until_a_byte_changes_or_a_file_goes() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("encoder")).unwrap();
        std::fs::write(dir.path().join("a.json"), b"{\"steps\": 3}").unwrap();
        std::fs::write(dir.path().join("encoder/w.bin"), [1u8, 2, 3]).unwrap();
        assert_eq!(verify(dir.path()).unwrap(), Verified::NoManifest);
        write(dir.path()).unwrap();
        let text = std::fs::read_to_string(dir.path().join(MANIFEST_FILE)).unwrap();
        assert_eq!(
            text,
            format!(
                "{}  a.json\n{}  encoder/w.bin\n",
                sha256_hex(b"{\"steps\": 3}"),
                sha256_hex(&[1, 2, 3])
            )
        );
        assert_eq!(verify(dir.path()).unwrap(), Verified::Yes);
        std::fs::write(dir.path().join("a.json"), b"{\"steps\": 4}").unwrap();
        let e = verify(dir.path()).unwrap_err().to_string();
        assert!(e.contains("a.json: corrupt: its SHA-256 is"), "{e}");
        std::fs::remove_file(dir.path().join("a.json")).unwrap();
        let e = verify(dir.path()).unwrap_err().to_string();
        assert!(e.contains("lists `a.json`, which is missing"), "{e}");
    }

    #[test]
    fn sha256_matches_the_standard_test_vector() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
