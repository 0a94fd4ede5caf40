//! The safetensors container shared by every checkpoint of this crate (the
//! ELAST model, Visual-BC, HTM): f32 tensors in PyTorch layout plus string
//! metadata. Reading checks what a damaged or foreign file could break
//! (dtype, finiteness) and names the file in every error.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use tch::Tensor;

use crate::common::nets::{ContextAe, tensor_to_vec};
use crate::error::{LearnError, Result};

/// Where an in-memory checkpoint's errors say they come from; [`read_file`]
/// replaces it with the file's path.
pub(crate) const IN_MEMORY: &str = "<memory>";

/// A checkpoint problem of a file not yet named (see [`read_file`]).
pub(crate) fn problem(problem: String) -> LearnError {
    LearnError::Checkpoint {
        path: IN_MEMORY.into(),
        problem,
    }
}

/// Serialises named f32 tensors and metadata into one safetensors file.
pub(crate) fn to_bytes(
    tensors: &[(String, Tensor)],
    metadata: HashMap<String, String>,
) -> Result<Vec<u8>> {
    let data: Vec<(&str, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(n, t)| {
            let shape = t.size().iter().map(|&s| s as usize).collect();
            let bytes = tensor_to_vec(t)?
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            Ok((n.as_str(), shape, bytes))
        })
        .collect::<Result<_>>()?;
    let views = data
        .iter()
        .map(|(n, s, b)| {
            TensorView::new(Dtype::F32, s.clone(), b)
                .map(|v| (n.to_string(), v))
                .map_err(|e| problem(e.to_string()))
        })
        .collect::<Result<Vec<_>>>()?;
    safetensors::serialize(views, Some(metadata)).map_err(|e| problem(e.to_string()))
}

/// A decoded checkpoint: its metadata and its tensors by name.
pub(crate) struct Decoded {
    pub metadata: HashMap<String, String>,
    pub tensors: HashMap<String, Tensor>,
}

/// The env a checkpoint of any kind (ELAST, HTM, Visual-BC) was trained
/// on, from its header alone (`elast.env`).
pub fn trained_env(bytes: &[u8]) -> Result<String> {
    let (_, header) = SafeTensors::read_metadata(bytes)
        .map_err(|e| problem(format!("not a readable safetensors file (truncated?): {e}")))?;
    header
        .metadata()
        .as_ref()
        .and_then(|m| m.get("elast.env"))
        .cloned()
        .ok_or_else(|| problem("metadata has no `elast.env`: not an elast checkpoint".into()))
}

/// The world a checkpoint of any kind was trained in: its env and, for a
/// custom block world, its layout (`elast.layout`), so that a model of a
/// custom world never passes for a built-in env's.
pub fn trained_world(bytes: &[u8]) -> Result<elast_sim::World> {
    let env = trained_env(bytes)?;
    let (_, header) = SafeTensors::read_metadata(bytes)
        .map_err(|e| problem(format!("not a readable safetensors file (truncated?): {e}")))?;
    let layout = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get("elast.layout"))
        .cloned();
    elast_sim::World::from_record(&env, layout.as_deref())
        .map_err(|e| problem(format!("metadata `elast.layout`: {e}")))
}

/// The error unless a file of `file_bytes` can hold networks of at least
/// `min_parameters` f32 parameters. A checkpoint's header says how large
/// its networks are, and they are allocated before any tensor is compared:
/// each dimension has a cap, this bounds their product by the file.
pub(crate) fn check_holds(file_bytes: usize, min_parameters: u64) -> Result<()> {
    let values = file_bytes as u64 / 4;
    if min_parameters > values {
        return Err(problem(format!(
            "metadata asks for networks of at least {min_parameters} parameters; the file holds {values} values"
        )));
    }
    Ok(())
}

/// Parses a safetensors file of finite f32 tensors.
pub(crate) fn from_bytes(bytes: &[u8]) -> Result<Decoded> {
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| problem(format!("not a readable safetensors file (truncated?): {e}")))?;
    let (_, header) = SafeTensors::read_metadata(bytes)
        .map_err(|e| problem(format!("unreadable header: {e}")))?;
    let metadata = header.metadata().clone().unwrap_or_default();
    let mut tensors = HashMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(problem(format!(
                "tensor `{name}` is {:?}, expected F32",
                view.dtype()
            )));
        }
        let values: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(problem(format!("tensor `{name}` value {i} is not finite")));
        }
        let shape: Vec<i64> = view.shape().iter().map(|&s| s as i64).collect();
        tensors.insert(name, Tensor::from_slice(&values).view(shape.as_slice()));
    }
    Ok(Decoded { metadata, tensors })
}

/// Reads `path` and decodes it with `decode`, naming the file in the
/// checkpoint errors that `decode` reports for in-memory bytes.
pub(crate) fn read_file<T>(path: &Path, decode: impl FnOnce(&[u8]) -> Result<T>) -> Result<T> {
    let bytes = std::fs::read(path).map_err(|e| LearnError::io(path, e))?;
    decode(&bytes).map_err(|e| match e {
        LearnError::Checkpoint { problem, .. } => LearnError::Checkpoint {
            path: path.display().to_string(),
            problem,
        },
        other => other,
    })
}

/// The error unless a checkpoint trained for `trained_env` at
/// `trained_size` px serves `env` at `image_size` px.
pub(crate) fn check_trained_for(
    path: &Path,
    (trained_env, trained_size): (&str, usize),
    env: &str,
    image_size: usize,
) -> Result<()> {
    if trained_env != env || trained_size != image_size {
        return Err(LearnError::Checkpoint {
            path: path.display().to_string(),
            problem: format!(
                "trained for env `{trained_env}` at {trained_size} px, asked for `{env}` at {image_size} px"
            ),
        });
    }
    Ok(())
}

/// Turns the errors of a network's `load` into errors of this checkpoint
/// (which file is filled in by [`read_file`]).
pub(crate) fn in_checkpoint(e: LearnError) -> LearnError {
    match e {
        LearnError::Checkpoint { problem: p, .. } => problem(p),
        other => other,
    }
}

/// The context autoencoder and the training contexts' codes
/// (`context_codes`, `[contexts, context_dim]`) as checkpoint tensors.
pub(crate) fn context_tensors(
    ae: &ContextAe,
    codes: &[f32],
    context_dim: usize,
) -> Vec<(String, Tensor)> {
    let dc = context_dim.max(1);
    let mut tensors = ae.named_tensors("context_ae");
    tensors.push((
        "context_codes".into(),
        Tensor::from_slice(codes).view([(codes.len() / dc) as i64, dc as i64]),
    ));
    tensors
}

/// Reads what [`context_tensors`] wrote, into a new autoencoder under
/// `root / "context_ae"`; `(None, [])` for an env without context
/// (`context_dim` 0).
pub(crate) fn load_context(
    root: &tch::nn::Path,
    image_size: usize,
    context_dim: usize,
    tensors: &HashMap<String, Tensor>,
) -> Result<(Option<ContextAe>, Vec<f32>)> {
    if context_dim == 0 {
        return Ok((None, Vec::new()));
    }
    let mut ae = ContextAe::new(&(root / "context_ae"), image_size, context_dim)?;
    ae.load("context_ae", tensors).map_err(in_checkpoint)?;
    let codes = tensors
        .get("context_codes")
        .ok_or_else(|| problem("missing tensor `context_codes`".into()))?;
    let s = codes.size();
    if s.len() != 2 || s[1] != context_dim as i64 {
        return Err(problem(format!(
            "`context_codes` has shape {s:?}, expected [_, {context_dim}]"
        )));
    }
    Ok((Some(ae), tensor_to_vec(codes)?))
}
