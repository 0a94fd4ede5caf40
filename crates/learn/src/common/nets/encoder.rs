//! The encoder `phi` (paper Table 3).

use std::collections::HashMap;

use tch::nn::Path;
use tch::{Kind, Tensor};

use super::layers::{Conv, dense};
use super::tensors::copy_named;
use crate::common::config::Precision;
use crate::error::{LearnError, Result};

/// Filters, kernels and strides of the encoder's convolutions (paper Table 3).
pub const ENCODER_FILTERS: [i64; 6] = [16, 16, 16, 32, 64, 64];
/// Kernel sizes (paper Table 3).
pub const ENCODER_KERNELS: [i64; 6] = [3, 4, 4, 4, 4, 4];
/// Strides (paper Table 3).
pub const ENCODER_STRIDES: [i64; 6] = [1, 2, 1, 2, 2, 2];
/// Dense layers after the convolutions (paper Table 3).
pub const ENCODER_DENSE: [i64; 2] = [256, 128];

/// The image encoder `phi` (paper Table 3): six convolutions, LeakyReLU,
/// dense `[256, 128]`, then the latent. The context vector joins the
/// flattened features at the first dense layer.
#[derive(Debug)]
pub struct Encoder {
    convs: Vec<Conv>,
    dense: Vec<(Tensor, Tensor)>,
    latent_dim: usize,
    context_dim: usize,
    image_size: usize,
}

impl Encoder {
    /// An encoder for `image_size`-pixel square RGB images (a multiple of 16;
    /// 64 gives the paper's 64-32-32-16-8-4 geometry).
    pub fn new(p: &Path, image_size: usize, latent_dim: usize, context_dim: usize) -> Result<Self> {
        if image_size < 16 || !image_size.is_multiple_of(16) {
            return Err(LearnError::Config(format!(
                "the encoder's strides need an image size that is a multiple of 16 (>= 16), got {image_size}"
            )));
        }
        let mut convs = Vec::new();
        let (mut cin, mut size) = (3i64, image_size as i64);
        for i in 0..6 {
            let c = Conv::new(
                &(p / "conv"),
                &i.to_string(),
                cin,
                ENCODER_FILTERS[i],
                ENCODER_KERNELS[i],
                ENCODER_STRIDES[i],
                size,
            );
            size = (size + ENCODER_STRIDES[i] - 1) / ENCODER_STRIDES[i];
            cin = ENCODER_FILTERS[i];
            convs.push(c);
        }
        let flat = cin * size * size;
        let widths = [
            flat + context_dim as i64,
            ENCODER_DENSE[0],
            ENCODER_DENSE[1],
            latent_dim as i64,
        ];
        let dense = (0..3)
            .map(|i| {
                dense(
                    &(p / "dense"),
                    &i.to_string(),
                    widths[i],
                    widths[i + 1],
                    i == 2,
                )
            })
            .collect();
        Ok(Encoder {
            convs,
            dense,
            latent_dim,
            context_dim,
            image_size,
        })
    }

    /// Latent width.
    pub fn latent_dim(&self) -> usize {
        self.latent_dim
    }
    /// Context width (0 without context).
    pub fn context_dim(&self) -> usize {
        self.context_dim
    }
    /// Image side in pixels.
    pub fn image_size(&self) -> usize {
        self.image_size
    }

    /// `x`: `[B, 3, H, W]` in `[-1, 1]` (from [`images_to_tensor`]); `c`:
    /// `[B, context_dim]` or `None` without context. Returns `[B, latent]`.
    pub fn forward(&self, x: &Tensor, c: Option<&Tensor>, precision: Precision) -> Tensor {
        let kind = match precision {
            Precision::Fp32 => Kind::Float,
            Precision::Bf16 => Kind::BFloat16,
        };
        let mut h = if kind == Kind::Float {
            x.shallow_clone()
        } else {
            x.to_kind(kind)
        };
        for conv in &self.convs {
            h = conv.forward(&h, kind).leaky_relu();
        }
        let mut h = h.to_kind(Kind::Float).flatten(1, -1);
        if let Some(c) = c {
            h = Tensor::cat(&[h, c.shallow_clone()], 1);
        }
        let n = self.dense.len();
        for (i, (w, b)) in self.dense.iter().enumerate() {
            h = h.linear(w, Some(b));
            if i + 1 < n {
                h = h.leaky_relu();
            }
        }
        h
    }

    /// Data-dependent initialisation of the last layer: rescales it so that
    /// the latents of the images `x` are centred with std 0.3 per dimension. Consecutive frames differ in a few pixels only, so with
    /// any input-independent init all latents start within a small fraction
    /// of a unit of each other, InfoNCE starts at `ln B` with tiny
    /// gradients, and the MSE term of Eq. 1 pulls towards the collapsed
    /// solution; spreading them first makes the positives stand out from
    /// the first step.
    pub fn spread_latents(&mut self, x: &Tensor, c: Option<&Tensor>) {
        tch::no_grad(|| {
            let z = self.forward(x, c, Precision::Fp32);
            let (std, mean) = z.std_mean_dim(0, true, false);
            // 0.3 rather than 1: large enough that InfoNCE starts off its
            // ln B plateau, small enough that the MSE term does not dominate
            // the first epochs (quick-preset validation top-1 on block-s /
            // block-asym: 0.38 / 0.62 at 0.3, 0.38 / 0.42 at 1, 0.22 / 0.21 at 3).
            let inv = std.clamp_min(1e-8).reciprocal() * 0.3;
            if let Some((w, b)) = self.dense.last_mut() {
                let nw = &*w * inv.unsqueeze(1);
                let nb = (&*b - &mean) * &inv;
                w.copy_(&nw);
                b.copy_(&nb);
            }
        });
    }

    /// Trainable tensors.
    pub fn parameters(&self) -> Vec<Tensor> {
        let mut v = Vec::new();
        for c in &self.convs {
            v.push(c.w.shallow_clone());
            v.push(c.b.shallow_clone());
        }
        for (w, b) in &self.dense {
            v.push(w.shallow_clone());
            v.push(b.shallow_clone());
        }
        v
    }

    /// Checkpoint names and tensors.
    pub fn named_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut v = Vec::new();
        for (i, c) in self.convs.iter().enumerate() {
            v.push((format!("{prefix}.conv.{i}.weight"), c.w.detach()));
            v.push((format!("{prefix}.conv.{i}.bias"), c.b.detach()));
        }
        for (i, (w, b)) in self.dense.iter().enumerate() {
            v.push((format!("{prefix}.dense.{i}.weight"), w.detach()));
            v.push((format!("{prefix}.dense.{i}.bias"), b.detach()));
        }
        v
    }

    /// Overwrites the parameters from checkpoint tensors.
    pub fn load(&mut self, prefix: &str, tensors: &HashMap<String, Tensor>) -> Result<()> {
        copy_named(&self.named_tensors(prefix), tensors)
    }
}
