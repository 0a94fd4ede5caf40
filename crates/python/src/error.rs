//! Every error of the Rust side reaches Python as `elast.ElastError` (a
//! `ValueError`), its message the Rust error's, which names the input.

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

create_exception!(
    _elast,
    ElastError,
    PyValueError,
    "An elast error: bad input (flag, file, field, value) or a failed step."
);

/// Converts any displayable error into an `ElastError`.
pub fn err(e: impl std::fmt::Display) -> PyErr {
    ElastError::new_err(e.to_string())
}
