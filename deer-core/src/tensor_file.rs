//! Named arrays in safetensors files with string metadata: the on-disk form of deer's
//! datasets and buffers (readable from Python with the `safetensors` package).
//!
//! [`write()`] takes [`Column`]s and writes atomically; [`TensorFile::read`] checks a file's
//! `format` metadata, and its columns' dtypes and shapes, with errors that name the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::{Error, Result};

/// One array to write: its name, element type, shape and little-endian bytes.
#[derive(Clone, Debug)]
pub struct Column {
    name: String,
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl Column {
    /// An `f32` array.
    pub fn f32(name: &str, shape: Vec<usize>, values: &[f32]) -> Self {
        Self {
            name: name.to_string(),
            dtype: Dtype::F32,
            shape,
            bytes: values.iter().flat_map(|x| x.to_le_bytes()).collect(),
        }
    }

    /// A `u8` array of flags (`true` as 1).
    pub fn flags(name: &str, shape: Vec<usize>, values: &[bool]) -> Self {
        Self {
            name: name.to_string(),
            dtype: Dtype::U8,
            shape,
            bytes: values.iter().map(|&b| u8::from(b)).collect(),
        }
    }

    /// A `u64` array.
    pub fn u64(name: &str, shape: Vec<usize>, values: &[u64]) -> Self {
        Self {
            name: name.to_string(),
            dtype: Dtype::U64,
            shape,
            bytes: values.iter().flat_map(|x| x.to_le_bytes()).collect(),
        }
    }
}

/// The metadata key of the arrays' content hash.
const HASH_KEY: &str = "sha256";
/// A second key, with the hash's algorithm as its value, that every hashed file also has:
/// a bit flip in one of the two key names leaves the other to say the file was hashed.
const HASHED_KEY: &str = "content_hash";

/// The SHA-256 of a file's metadata (but the hash itself), in key order, then of its
/// arrays given as (name, dtype, shape, bytes), in name order, each as its name, a zero
/// byte, its dtype, its shape's sizes and its bytes: independent of where safetensors puts
/// them in the file.
fn content_sha256(
    metadata: &BTreeMap<String, String>,
    mut parts: Vec<(&str, Dtype, &[usize], &[u8])>,
) -> String {
    use sha2::{Digest, Sha256};
    parts.sort_by(|a, b| a.0.cmp(b.0));
    let mut hasher = Sha256::new();
    for (key, value) in metadata.iter().filter(|(k, _)| k.as_str() != HASH_KEY) {
        for text in [key, value] {
            hasher.update((text.len() as u64).to_le_bytes());
            hasher.update(text.as_bytes());
        }
    }
    for (name, dtype, shape, bytes) in parts {
        hasher.update(name.as_bytes());
        hasher.update([0]);
        hasher.update(format!("{dtype:?}").as_bytes());
        for &n in shape {
            hasher.update((n as u64).to_le_bytes());
        }
        hasher.update((bytes.len() as u64).to_le_bytes());
        hasher.update(bytes);
    }
    crate::files::hex(&hasher.finalize())
}

/// Writes `columns` and `metadata` (which must hold a `format` entry naming the file's
/// kind and version) to `path`, atomically: a crash leaves the old file or none, never a
/// torn one. The same columns and metadata always give the same bytes.
pub fn write(path: &Path, columns: &[Column], metadata: &BTreeMap<String, String>) -> Result<()> {
    let mut views = Vec::with_capacity(columns.len());
    for c in columns {
        let view = TensorView::new(c.dtype, c.shape.clone(), &c.bytes)
            .map_err(|e| Error::Other(format!("{}: column `{}`: {e}", path.display(), c.name)))?;
        views.push((c.name.as_str(), view));
    }
    let mut metadata = metadata.clone();
    metadata.insert(HASHED_KEY.to_string(), HASH_KEY.to_string());
    let parts: Vec<(&str, Dtype, &[usize], &[u8])> = columns
        .iter()
        .map(|c| {
            (
                c.name.as_str(),
                c.dtype,
                c.shape.as_slice(),
                c.bytes.as_slice(),
            )
        })
        .collect();
    let hash = content_sha256(&metadata, parts);
    metadata.insert(HASH_KEY.to_string(), hash);
    let bytes = safetensors::serialize(views, None)
        .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
    let bytes = with_metadata(&bytes, &metadata)
        .map_err(|why| Error::Other(format!("{}: {why}", path.display())))?;
    crate::files::write_atomic(path, &bytes)
}

/// The length of a safetensors file's header-size prefix, and the multiple its header is
/// padded to with spaces.
const HEADER_ALIGN: usize = 8;

/// `file`, a safetensors file that safetensors wrote without metadata, with `metadata` as
/// its header's first entry, in key order. `safetensors::serialize` takes the metadata as a
/// `HashMap`, whose order changes from one process to the next, so two writes of one
/// content would differ in their bytes.
fn with_metadata(
    file: &[u8],
    metadata: &BTreeMap<String, String>,
) -> std::result::Result<Vec<u8>, String> {
    let size = file
        .get(..HEADER_ALIGN)
        .and_then(|b| <[u8; HEADER_ALIGN]>::try_from(b).ok())
        .map(u64::from_le_bytes)
        .and_then(|n| usize::try_from(n).ok())
        .ok_or("safetensors wrote no header size")?;
    let header = file
        .get(HEADER_ALIGN..HEADER_ALIGN + size)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or("safetensors wrote a header that is not text")?;
    let tensors = header
        .trim_end_matches(' ')
        .strip_prefix('{')
        .ok_or("safetensors wrote a header that is not a JSON object")?;
    let metadata = serde_json::to_string(metadata).map_err(|e| e.to_string())?;
    let separator = if tensors.starts_with('}') { "" } else { "," };
    let mut header = format!("{{\"__metadata__\":{metadata}{separator}{tensors}").into_bytes();
    header.resize(header.len().next_multiple_of(HEADER_ALIGN), b' ');
    let mut bytes = Vec::with_capacity(HEADER_ALIGN + header.len() + file.len());
    bytes.extend_from_slice(&(header.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(&file[HEADER_ALIGN + size..]);
    Ok(bytes)
}

/// A safetensors file read whole, for typed access to its columns and metadata.
pub struct TensorFile {
    path: PathBuf,
    kind: String,
    bytes: Vec<u8>,
    metadata: BTreeMap<String, String>,
    hashed: bool,
}

impl TensorFile {
    /// Reads `path`, which must carry `format = <format>` metadata; `kind` ("a replay
    /// buffer", "a trajectory dataset") names what was expected in errors.
    pub fn read(path: &Path, format: &str, kind: &str) -> Result<Self> {
        let file = Self::open(path, kind)?;
        if file.metadata.get("format").map(String::as_str) != Some(format) {
            let found = file
                .metadata
                .get("format")
                .map_or_else(|| "none".to_string(), |f| format!("`{f}`"));
            return Err(file.corrupt(&format!("format {found}, expected `{format}`")));
        }
        Ok(file)
    }

    /// Reads `path` whatever its `format` metadata (a file another program wrote, e.g. a
    /// PyTorch `state_dict`); the caller checks [`TensorFile::metadata`] as it needs.
    pub fn open(path: &Path, kind: &str) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let mut file = Self {
            path: path.to_path_buf(),
            kind: kind.to_string(),
            bytes,
            metadata: BTreeMap::new(),
            hashed: false,
        };
        let (_, header) =
            SafeTensors::read_metadata(&file.bytes).map_err(|e| file.corrupt(&e.to_string()))?;
        file.metadata = header
            .metadata()
            .clone()
            .unwrap_or_default()
            .into_iter()
            .collect();
        let marked = file.metadata.remove(HASHED_KEY);
        let hash = file.metadata.remove(HASH_KEY);
        if marked.is_some() || hash.is_some() {
            let (Some(HASH_KEY), Some(expected)) = (marked.as_deref(), hash) else {
                return Err(file.corrupt(&format!(
                    "its metadata lacks `{HASHED_KEY} = {HASH_KEY}` or `{HASH_KEY}`, which \
                     every file deer writes has"
                )));
            };
            file.hashed = true;
            let tensors =
                SafeTensors::deserialize(&file.bytes).map_err(|e| file.corrupt(&e.to_string()))?;
            let views = tensors.iter().collect::<Vec<_>>();
            let parts = views
                .iter()
                .map(|(name, view)| (*name, view.dtype(), view.shape(), view.data()))
                .collect();
            let mut hashed_metadata = file.metadata.clone();
            hashed_metadata.insert(HASHED_KEY.to_string(), HASH_KEY.to_string());
            let actual = content_sha256(&hashed_metadata, parts);
            if actual != expected {
                return Err(file.corrupt(&format!(
                    "its arrays hash to {actual}, but its metadata says {expected}: the file \
                     changed after deer wrote it"
                )));
            }
        }
        Ok(file)
    }

    /// An error saying that this file is not what was expected, and why.
    pub fn corrupt(&self, why: &str) -> Error {
        Error::Other(format!(
            "{}: not {} deer can read ({why})",
            self.path.display(),
            self.kind
        ))
    }

    /// Whether the file carried the hash of its arrays (every file this deer writes does;
    /// those of a deer from before did not), which [`TensorFile::open`] checked.
    pub fn hashed(&self) -> bool {
        self.hashed
    }

    /// The file's metadata.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// The metadata entry `key` as a number.
    pub fn number(&self, key: &str) -> Result<usize> {
        self.metadata
            .get(key)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| self.corrupt(&format!("metadata `{key}` missing or not a number")))
    }

    /// The shape of column `name`.
    pub fn shape(&self, name: &str) -> Result<Vec<usize>> {
        Ok(self.view(name)?.shape().to_vec())
    }

    fn view(&self, name: &str) -> Result<TensorView<'_>> {
        let tensors =
            SafeTensors::deserialize(&self.bytes).map_err(|e| self.corrupt(&e.to_string()))?;
        tensors
            .tensor(name)
            .map_err(|e| self.corrupt(&format!("column `{name}`: {e}")))
    }

    fn checked(&self, name: &str, dtype: Dtype, shape: &[usize]) -> Result<TensorView<'_>> {
        let view = self.view(name)?;
        if view.dtype() != dtype || view.shape() != shape {
            return Err(self.corrupt(&format!(
                "column `{name}` is {:?} {:?}, expected {dtype:?} {shape:?}",
                view.dtype(),
                view.shape()
            )));
        }
        Ok(view)
    }

    /// Column `name`, which must be `f32` of `shape`.
    pub fn f32s(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        // The column's own size, checked against `shape`, sizes the allocation: a `shape`
        // made from a corrupt file's metadata never allocates more than the file holds.
        let len = self.checked(name, Dtype::F32, shape)?.data().len() / 4;
        let mut values = vec![0.0; len];
        self.f32s_into(name, shape, &mut values)?;
        Ok(values)
    }

    /// Column `name`, which must be `f32` of `shape` with every value finite (network
    /// weights, optimizer moments: a NaN there is corruption, not data).
    pub fn finite_f32s(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let values = self.f32s(name, shape)?;
        match values.iter().position(|v| !v.is_finite()) {
            None => Ok(values),
            Some(i) => {
                Err(self.corrupt(&format!("column `{name}` holds {} at index {i}", values[i])))
            }
        }
    }

    /// Column `name`, which must be `f32` of `shape`, decoded into the start of `into`
    /// (which must be at least that long).
    pub fn f32s_into(&self, name: &str, shape: &[usize], into: &mut [f32]) -> Result<()> {
        let view = self.checked(name, Dtype::F32, shape)?;
        let len = view.data().len() / 4;
        let into = into.get_mut(..len).ok_or_else(|| {
            self.corrupt(&format!(
                "column `{name}` holds {len} values, room for fewer"
            ))
        })?;
        for (dst, c) in into.iter_mut().zip(view.data().chunks_exact(4)) {
            *dst = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
        Ok(())
    }

    /// Column `name`, which must be `u8` flags of `shape` (each 0 or 1).
    pub fn flags(&self, name: &str, shape: &[usize]) -> Result<Vec<bool>> {
        let mut values = vec![false; self.checked(name, Dtype::U8, shape)?.data().len()];
        self.flags_into(name, shape, &mut values)?;
        Ok(values)
    }

    /// Column `name`, which must be `u8` flags of `shape`, decoded into the start of `into`.
    pub fn flags_into(&self, name: &str, shape: &[usize], into: &mut [bool]) -> Result<()> {
        let view = self.checked(name, Dtype::U8, shape)?;
        let len = view.data().len();
        let into = into.get_mut(..len).ok_or_else(|| {
            self.corrupt(&format!(
                "column `{name}` holds {len} values, room for fewer"
            ))
        })?;
        for (i, (dst, &b)) in into.iter_mut().zip(view.data()).enumerate() {
            if b > 1 {
                return Err(self.corrupt(&format!(
                    "column `{name}` holds the flag byte {b} at index {i} (flags are 0 or 1)"
                )));
            }
            *dst = b == 1;
        }
        Ok(())
    }

    /// Column `name`, which must be `u64` of `shape`.
    pub fn u64s(&self, name: &str, shape: &[usize]) -> Result<Vec<u64>> {
        let view = self.checked(name, Dtype::U64, shape)?;
        Ok(view
            .data()
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    /// The columns and metadata of a test file.
    type Contents = (Vec<f32>, Vec<bool>, BTreeMap<String, String>);

    /// The columns and metadata of `path` as read, or the error.
    fn contents(path: &Path) -> Result<Contents> {
        let file = TensorFile::read(path, "deer-test-v1", "a test file")?;
        Ok((
            file.f32s("x", &[2, 3])?,
            file.flags("done", &[4])?,
            file.metadata().clone(),
        ))
    }

    #[test]
    fn one_content_written_twice_gives_the_same_bytes_with_the_metadata_in_key_order() {
        let dir = tempfile::tempdir().unwrap();
        // Enough keys that two `HashMap`s (each with its own random order) would almost
        // surely list them differently.
        let mut metadata: BTreeMap<String, String> = (0..24)
            .map(|i| (format!("key{i:02}"), format!("value \"{i}\"")))
            .collect();
        metadata.insert("format".to_string(), "deer-test-v1".to_string());
        let columns = [
            Column::f32("x", vec![2, 3], &[0.5, -1.0, 2.0, 3.5, 0.0, 1e-3]),
            Column::flags("done", vec![4], &[false, true, false, true]),
        ];
        let paths = [
            dir.path().join("a.safetensors"),
            dir.path().join("b.safetensors"),
        ];
        for path in &paths {
            write(path, &columns, &metadata).unwrap();
        }
        let bytes = paths.each_ref().map(|p| std::fs::read(p).unwrap());
        assert_eq!(bytes[0], bytes[1]);
        let (_, header) = SafeTensors::read_metadata(&bytes[0]).unwrap();
        assert_eq!(header.metadata().clone().unwrap().len(), metadata.len() + 2);
        let text = String::from_utf8_lossy(&bytes[0]);
        let at = |key: &str| text.find(&format!("\"{key}\"")).unwrap();
        let keys: Vec<&String> = metadata.keys().collect();
        assert!(keys.windows(2).all(|w| at(w[0]) < at(w[1])), "{text}");
        assert_eq!(contents(&paths[0]).unwrap().2, metadata);
    }

    #[test]
    fn every_single_bit_flip_of_a_file_is_refused_or_reads_the_same() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.safetensors");
        let metadata = BTreeMap::from([
            ("format".to_string(), "deer-test-v1".to_string()),
            ("env".to_string(), "type = \"pendulum\"".to_string()),
        ]);
        let columns = [
            Column::f32("x", vec![2, 3], &[0.5, -1.0, 2.0, 3.5, 0.0, 1e-3]),
            Column::flags("done", vec![4], &[false, true, false, true]),
        ];
        write(&path, &columns, &metadata).unwrap();
        let original = contents(&path).unwrap();
        assert_eq!(original.2, metadata);
        assert!(TensorFile::open(&path, "a test file").unwrap().hashed());
        let bytes = std::fs::read(&path).unwrap();
        let flipped = dir.path().join("f.safetensors");
        let mut refused = 0;
        for at in 0..bytes.len() {
            for bit in 0..8 {
                let mut copy = bytes.clone();
                copy[at] ^= 1 << bit;
                std::fs::write(&flipped, &copy).unwrap();
                match contents(&flipped) {
                    Err(_) => refused += 1,
                    Ok(read) => assert_eq!(read, original, "byte {at} bit {bit} changed it"),
                }
            }
        }
        // Only flips that leave the contents equal (JSON whitespace) may be read.
        assert!(
            refused > bytes.len() * 8 * 9 / 10,
            "{refused} of {}",
            bytes.len() * 8
        );
    }
}
