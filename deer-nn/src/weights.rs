//! The one weights format of both paths: safetensors files of named `f32` arrays in
//! PyTorch's layout (linear weights `[out, in]`, names as `state_dict` keys), readable
//! with `safetensors.torch.load_file`, tagged with a `format` entry that names the network.
//!
//! The fast path keeps `[in, out]` row-major weights ([`to_pytorch`] and [`from_pytorch`]
//! convert); the autodiff path's modules are read and written through
//! [`crate::autodiff::params`], which uses the same [`NamedTensor`]s.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;

use deer_core::tensor_file::{self, Column, TensorFile};
use deer_core::{Error, Result};

/// One named array of a network in PyTorch's layout (linear weights `[out, in]`).
#[derive(Clone, Debug, PartialEq)]
pub struct NamedTensor {
    /// The parameter's name, as PyTorch's `state_dict` key (e.g. `trunk.layers.0.weight`).
    pub name: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Its values, row-major.
    pub values: Vec<f32>,
}

/// Reads the named array of a given shape (from a [`WeightsFile`], or any other source).
pub type ReadNamed<'a> = dyn FnMut(&str, &[usize]) -> Result<Vec<f32>> + 'a;

/// Writes `tensors` to `path` with `format` as the file's `format` metadata.
pub fn save(path: &Path, tensors: &[NamedTensor], format: &str) -> Result<()> {
    let columns: Vec<Column> = tensors
        .iter()
        .map(|t| Column::f32(&t.name, t.shape.clone(), &t.values))
        .collect();
    let metadata = BTreeMap::from([("format".to_string(), format.to_string())]);
    tensor_file::write(path, &columns, &metadata)
}

/// A weights file read whole.
pub struct WeightsFile {
    file: TensorFile,
}

impl WeightsFile {
    /// Reads `path`, whose `format` must be `format`; `kind` ("SAC weights") names what
    /// was expected in errors.
    pub fn read(path: &Path, format: &str, kind: &str) -> Result<Self> {
        Ok(Self {
            file: TensorFile::read(path, format, kind)?,
        })
    }

    /// Reads `path`, whose `format` must be `format`, or one that no deer file has: absent,
    /// or another program's (`"pt"` from `safetensors.torch`, `"safetensors"` from burn's
    /// store, which deer used before this format). Another deer format (a `deer-…` tag
    /// that is not `format`) is refused. The names and shapes are checked as they are read.
    pub fn read_foreign_too(path: &Path, format: &str, kind: &str) -> Result<Self> {
        if !path.is_file() {
            return Err(Error::io(
                path,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such weights file"),
            ));
        }
        let file = TensorFile::open(path, kind)?;
        match file.metadata().get("format") {
            Some(f) if f != format && f.starts_with("deer-") => {
                Err(file.corrupt(&format!("format `{f}`, expected `{format}`")))
            }
            _ => Ok(Self { file }),
        }
    }

    /// The array `name`, which must be `f32` of `shape`, every value finite.
    pub fn get(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        self.file.finite_f32s(name, shape)
    }
}

/// The output columns `cols` of a `[fan_in, fan_out]` row-major weight, in PyTorch's
/// `[out, in]` layout (`cols.len()` rows of `fan_in`).
pub fn to_pytorch(weight: &[f32], fan_in: usize, fan_out: usize, cols: Range<usize>) -> Vec<f32> {
    let width = cols.len();
    (0..width * fan_in)
        .map(|k| weight[(k % fan_in) * fan_out + cols.start + k / fan_in])
        .collect()
}

/// The inverse of [`to_pytorch`]: writes `pytorch` (`[cols.len(), fan_in]`) into the
/// output columns `cols` of the `[fan_in, fan_out]` row-major `weight`.
///
/// # Panics
/// If `pytorch` does not hold `cols.len() · fan_in` values.
pub fn from_pytorch(
    pytorch: &[f32],
    weight: &mut [f32],
    fan_in: usize,
    fan_out: usize,
    cols: Range<usize>,
) {
    assert_eq!(pytorch.len(), cols.len() * fan_in, "from_pytorch: size");
    for (k, v) in pytorch.iter().enumerate() {
        weight[(k % fan_in) * fan_out + cols.start + k / fan_in] = *v;
    }
}

/// A `[fan_in, fan_out]` weight and its bias as the two named arrays `{prefix}.weight`
/// (PyTorch's `[out, in]`) and `{prefix}.bias`.
pub fn named_linear(prefix: &str, weight: &[f32], bias: &[f32], fan_in: usize) -> [NamedTensor; 2] {
    let fan_out = bias.len();
    [
        NamedTensor {
            name: format!("{prefix}.weight"),
            shape: vec![fan_out, fan_in],
            values: to_pytorch(weight, fan_in, fan_out, 0..fan_out),
        },
        NamedTensor {
            name: format!("{prefix}.bias"),
            shape: vec![fan_out],
            values: bias.to_vec(),
        },
    ]
}

/// Sets a `[fan_in, fan_out]` weight and its bias from the arrays `read` gives for
/// `{prefix}.weight` and `{prefix}.bias` (the inverse of [`named_linear`]).
pub fn read_linear(
    prefix: &str,
    weight: &mut [f32],
    bias: &mut [f32],
    fan_in: usize,
    read: &mut ReadNamed<'_>,
) -> Result<()> {
    let fan_out = bias.len();
    let w = read(&format!("{prefix}.weight"), &[fan_out, fan_in])?;
    let b = read(&format!("{prefix}.bias"), &[fan_out])?;
    from_pytorch(&w, weight, fan_in, fan_out, 0..fan_out);
    bias.copy_from_slice(&b);
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn pytorch_layout_round_trips_through_a_file() {
        let fan_in = 3;
        let weight: Vec<f32> = (0..6).map(|i| i as f32).collect();
        let bias = vec![0.5, -0.5];
        let named = named_linear("layer", &weight, &bias, fan_in);
        // Row 0 of PyTorch's weight is output 0: the [in, out] column 0.
        assert_eq!(named[0].values, vec![0.0, 2.0, 4.0, 1.0, 3.0, 5.0]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.safetensors");
        save(&path, &named, "deer-test-v1").unwrap();
        let file = WeightsFile::read(&path, "deer-test-v1", "test weights").unwrap();
        let (mut w, mut b) = (vec![0.0; 6], vec![0.0; 2]);
        read_linear("layer", &mut w, &mut b, fan_in, &mut |n, s| file.get(n, s)).unwrap();
        assert_eq!((w, b), (weight, bias));
        assert!(WeightsFile::read(&path, "deer-other-v1", "test weights").is_err());
        // Another deer format is refused; another program's (PyTorch's "pt", burn's
        // "safetensors") is read.
        assert!(WeightsFile::read_foreign_too(&path, "deer-other-v1", "test weights").is_err());
        save(&path, &named, "pt").unwrap();
        assert!(WeightsFile::read_foreign_too(&path, "deer-test-v1", "test weights").is_ok());
        let missing = dir.path().join("missing.safetensors");
        assert!(WeightsFile::read_foreign_too(&missing, "test-v1", "test weights").is_err());
    }
}
