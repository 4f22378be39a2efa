//! Devices, and conversions between plain vectors and burn tensors.

use burn::prelude::*;
use burn::tensor::TensorData;
use deer_core::{Error, Result};

/// burn's pure-Rust CPU device, with autodiff (for training).
pub fn train_device() -> Device {
    Device::flex().autodiff()
}

/// burn's pure-Rust CPU device, without autodiff (for acting, targets and tests).
pub fn plain_device() -> Device {
    Device::flex()
}

/// A `[rows, cols]` tensor from row-major `values`.
pub fn matrix(values: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(values, [rows, cols]), device)
}

/// A tensor's values, row-major.
pub fn values<const D: usize>(tensor: Tensor<D>) -> Result<Vec<f32>> {
    tensor
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| Error::Other(format!("reading a tensor: {e:?}")))
}
