//! What the trained models share at inference: the context vector, scene
//! codes, batched image encoding and the rows fed to the planner's MLP
//! kernel.

use elast_plan::mlp::{Mlp, MlpScratch};
use tch::Tensor;

use super::nets::{ContextAe, images_to_tensor, tensor_to_vec};
use crate::error::{LearnError, Result};

/// Images per libtorch call when encoding (bounds the activations' memory).
const ENCODE_CHUNK: usize = 256;

/// The error unless `c` is a finite context vector of `dim` values.
pub(crate) fn check_context(c: &[f32], dim: usize, model: &str) -> Result<()> {
    if c.len() != dim {
        return Err(LearnError::Input(format!(
            "context has {} values, the {model} takes {dim}",
            c.len()
        )));
    }
    if c.iter().any(|v| !v.is_finite()) {
        return Err(LearnError::Input("context contains NaN or inf".into()));
    }
    Ok(())
}

/// The context in force after loading: the first training context's code
/// (zeros without context).
pub(crate) fn first_code(codes: &[f32], dim: usize) -> Vec<f32> {
    let mut context = vec![0.0; dim];
    if dim > 0 && codes.len() >= dim {
        context.copy_from_slice(&codes[..dim]);
    }
    context
}

/// The number of `size` x `size` RGB images in `images` (at least one).
pub(crate) fn image_count(images: &[u8], size: usize) -> Result<usize> {
    let px = size * size * 3;
    if images.is_empty() || !images.len().is_multiple_of(px) {
        return Err(LearnError::Input(format!(
            "{} bytes is not a whole number of {size}x{size} RGB images",
            images.len()
        )));
    }
    Ok(images.len() / px)
}

/// The code of one scene image (`H * W * 3` bytes, the scene without the
/// agent) from the context autoencoder.
pub(crate) fn scene_code(ae: &ContextAe, scene: &[u8], size: usize) -> Result<Vec<f32>> {
    let px = size * size * 3;
    if scene.len() != px {
        return Err(LearnError::Input(format!(
            "a scene image has {px} bytes, got {}",
            scene.len()
        )));
    }
    let x = images_to_tensor(scene, size, true)?;
    tensor_to_vec(&tch::no_grad(|| ae.encode(&x)))
}

/// `net` (without gradients) on `n` images in chunks: `n * width` values.
/// `net` gets `[m, 3, H, W]` in `[-1, 1]`.
pub(crate) fn encode_images(
    images: &[u8],
    size: usize,
    width: usize,
    net: impl Fn(&Tensor) -> Tensor,
) -> Result<Vec<f32>> {
    let n = image_count(images, size)?;
    let px = size * size * 3;
    let mut out = Vec::with_capacity(n * width);
    for chunk in images.chunks(ENCODE_CHUNK * px) {
        let x = images_to_tensor(chunk, size, true)?;
        out.extend(tensor_to_vec(&tch::no_grad(|| net(&x)))?);
    }
    Ok(out)
}

/// Rows `[a_i, b_i, c]` for a kernel MLP, and the kernel's scratch space.
#[derive(Debug)]
pub(crate) struct KernelRows {
    input: Vec<f32>,
    scratch: MlpScratch,
}

impl KernelRows {
    pub(crate) fn new() -> Self {
        KernelRows {
            input: Vec::new(),
            scratch: MlpScratch::new(),
        }
    }

    /// Runs `mlp` on rows `[a_i, b_i, c]` (`a`: `n x da`, `b`: `n x db`)
    /// into `out` (`n x dout`); `what` names the call in errors.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn run(
        &mut self,
        mlp: &Mlp,
        what: &str,
        (a, da): (&[f32], usize),
        (b, db): (&[f32], usize),
        c: &[f32],
        out: &mut [f32],
        dout: usize,
    ) -> Result<()> {
        let n = a.len() / da;
        if a.len() != n * da || b.len() != n * db || out.len() != n * dout {
            return Err(LearnError::Input(format!(
                "{what}: {n} rows need {} more inputs and {} outputs, got {} and {}",
                n * db,
                n * dout,
                b.len(),
                out.len()
            )));
        }
        self.input.clear();
        for i in 0..n {
            self.input.extend_from_slice(&a[i * da..(i + 1) * da]);
            self.input.extend_from_slice(&b[i * db..(i + 1) * db]);
            self.input.extend_from_slice(c);
        }
        mlp.forward(&self.input, out, &mut self.scratch)?;
        Ok(())
    }
}
