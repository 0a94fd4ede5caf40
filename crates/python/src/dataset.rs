//! Datasets of any env, recorded in Python: the paper's random actions and
//! the project's npz format, so that `elast train` learns on envs elast
//! has never heard of.

use std::path::PathBuf;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2, PyReadonlyArray4, PyUntypedArrayMethods};
use pyo3::prelude::*;

use elast_sim::dataset::{Dataset, ExternalRecording, episode_actions as actions_of};

use crate::error::err;

/// The paper's random actions (`[length, dim]`, in [-1, 1]) of episode
/// `episode` of a dataset with seed `seed`.
#[pyfunction]
pub fn episode_actions(
    py: Python<'_>,
    seed: u64,
    episode: usize,
    dim: usize,
    length: usize,
) -> PyResult<Bound<'_, PyArray2<f32>>> {
    if dim == 0 || length == 0 || dim.saturating_mul(length) > 1 << 28 {
        return Err(err(format!(
            "episode_actions: dim {dim} x length {length} must be positive and at most 2^28 values"
        )));
    }
    let flat: Vec<f32> = actions_of(seed, episode, dim, length)
        .into_iter()
        .flatten()
        .collect();
    Ok(Array2::from_shape_vec((length, dim), flat)
        .map_err(err)?
        .into_pyarray(py))
}

/// Writes a dataset of the external env `env_id` (its file's env is
/// `gym:<env_id>`) to `path` (.npz), atomically: `frames` `[T, S, S, 3]`
/// uint8, `actions` `[T, d_a]` in [-1, 1] (the action at each frame), the
/// frames per episode, and optionally `states` `[T, d_s]`. Returns the
/// number of frames.
#[pyfunction]
#[pyo3(signature = (path, env_id, frames, actions, episode_lengths, seed, states=None))]
pub fn write_dataset(
    path: PathBuf,
    env_id: &str,
    frames: PyReadonlyArray4<u8>,
    actions: PyReadonlyArray2<f32>,
    episode_lengths: Vec<usize>,
    seed: u64,
    states: Option<PyReadonlyArray2<f32>>,
) -> PyResult<usize> {
    if path.extension().is_none_or(|e| e != "npz") {
        return Err(err(format!(
            "{}: a dataset file must end in .npz",
            path.display()
        )));
    }
    let shape = frames.shape().to_vec();
    if shape.len() != 4 || shape[1] != shape[2] || shape[3] != 3 {
        return Err(err(format!(
            "frames: shape {shape:?}, expected [T, S, S, 3] (square RGB, uint8)"
        )));
    }
    let frame_bytes: Vec<u8> = frames.as_array().iter().copied().collect();
    let action_values: Vec<f32> = actions.as_array().iter().copied().collect();
    let (state_values, state_dim) = match &states {
        Some(s) => (s.as_array().iter().copied().collect(), s.shape()[1]),
        None => (Vec::new(), 0),
    };
    let ds = Dataset::from_external(&ExternalRecording {
        id: env_id,
        frames: &frame_bytes,
        image_size: shape[1],
        actions: &action_values,
        action_dim: actions.shape()[1],
        states: &state_values,
        state_dim,
        episode_lengths: &episode_lengths,
        seed,
    })
    .map_err(err)?;
    ds.save(&path).map_err(err)?;
    Ok(ds.len())
}

/// The metadata of a dataset file, as JSON text.
#[pyfunction]
pub fn read_dataset_meta(path: PathBuf) -> PyResult<String> {
    let ds = Dataset::load(&path).map_err(err)?;
    serde_json::to_string(&ds.meta).map_err(err)
}
