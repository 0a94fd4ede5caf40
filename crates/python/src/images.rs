//! Images between numpy (`[H, W, 3]` uint8) and the envs' row-major buffers.

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::error::err;

/// A square RGB buffer of side `size` as a `[size, size, 3]` array.
pub fn to_numpy<'py>(
    py: Python<'py>,
    rgb: Vec<u8>,
    size: usize,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    Ok(Array3::from_shape_vec((size, size, 3), rgb)
        .map_err(err)?
        .into_pyarray(py))
}

/// A `[size, size, 3]` uint8 array as a row-major buffer; `what` names it in
/// errors.
pub fn from_numpy(image: &PyReadonlyArray3<u8>, size: usize, what: &str) -> PyResult<Vec<u8>> {
    let shape = image.shape();
    if shape != [size, size, 3] {
        return Err(err(format!(
            "{what}: shape {shape:?}, expected [{size}, {size}, 3] (uint8 RGB)"
        )));
    }
    Ok(image.as_array().iter().copied().collect())
}
