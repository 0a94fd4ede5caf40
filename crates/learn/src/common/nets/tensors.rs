//! Tensors in and out of the networks: images, values, checkpoint entries,
//! layer widths.

use std::collections::HashMap;

use tch::{Kind, Tensor};

use crate::error::{LearnError, Result};

/// Scale images: `u8` `[n, H, W, 3]` (the dataset's layout) to `f32`
/// `[n, 3, H, W]` in `[-1, 1]`. The result keeps the NHWC memory layout
/// (channels-last strides) unless `contiguous`.
pub fn images_to_tensor(bytes: &[u8], size: usize, contiguous: bool) -> Result<Tensor> {
    let px = size * size * 3;
    if size == 0 || !bytes.len().is_multiple_of(px) {
        return Err(LearnError::Input(format!(
            "{} bytes is not a whole number of {size}x{size} RGB images",
            bytes.len()
        )));
    }
    let n = (bytes.len() / px) as i64;
    let s = size as i64;
    let t = Tensor::from_slice(bytes)
        .view([n, s, s, 3])
        .permute([0, 3, 1, 2])
        .to_kind(Kind::Float)
        * (2.0 / 255.0)
        - 1.0;
    Ok(if contiguous { t.contiguous() } else { t })
}

/// A tensor's values as `f32`, row-major.
pub fn tensor_to_vec(t: &Tensor) -> Result<Vec<f32>> {
    let t = t.detach().to_kind(Kind::Float).contiguous().view([-1]);
    Ok(Vec::<f32>::try_from(&t)?)
}

/// Context codes `[C, dc]` as row-major values (none without context).
pub fn codes_to_vec(codes: Option<&Tensor>) -> Result<Vec<f32>> {
    Ok(codes.map(tensor_to_vec).transpose()?.unwrap_or_default())
}

/// The tensor `name` from a checkpoint, checked for shape.
pub(crate) fn take(tensors: &HashMap<String, Tensor>, name: &str, shape: &[i64]) -> Result<Tensor> {
    let t = tensors.get(name).ok_or_else(|| LearnError::Checkpoint {
        path: String::new(),
        problem: format!("missing tensor `{name}`"),
    })?;
    if t.size() != shape {
        return Err(LearnError::Checkpoint {
            path: String::new(),
            problem: format!(
                "tensor `{name}` has shape {:?}, this model needs {shape:?}",
                t.size()
            ),
        });
    }
    Ok(t.shallow_clone())
}

/// Overwrites each of `dst` with the checkpoint tensor of its name.
pub(super) fn copy_named(
    dst: &[(String, Tensor)],
    tensors: &HashMap<String, Tensor>,
) -> Result<()> {
    for (name, t) in dst {
        let src = take(tensors, name, &t.size())?;
        tch::no_grad(|| t.shallow_clone().copy_(&src));
    }
    Ok(())
}

/// Layer widths of an MLP: `din`, `layers` hidden layers of `width`, `dout`.
pub fn mlp_widths(din: usize, layers: usize, width: usize, dout: usize) -> Vec<usize> {
    let mut v = vec![din];
    v.extend(std::iter::repeat_n(width, layers));
    v.push(dout);
    v
}
