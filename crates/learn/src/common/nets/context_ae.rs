//! The context autoencoder (the code `c` of the context envs).

use std::collections::HashMap;

use tch::nn::{Init, Path};
use tch::{Device, Kind, Tensor};

use super::layers::{Conv, dense, init_bound, uniform, var};
use super::tensors::copy_named;
use crate::error::{LearnError, Result};

/// Context autoencoder: 64x64 scene image (no agent) -> `c` in `[-1, 1]^dim`
/// -> image. Its code is the context vector of SPEC §2.
///
/// Scenes of one env differ in a few percent of their pixels (the wall, the
/// disk), so the autoencoder works on the difference from the mean training
/// scene: otherwise it settles on reproducing the mean and its code carries
/// nothing.
#[derive(Debug)]
pub struct ContextAe {
    /// `[1, 3, H, W]` mean training scene (in `[-1, 1]`), subtracted from inputs.
    mean: Tensor,
    enc_convs: Vec<Conv>,
    enc_dense: Vec<(Tensor, Tensor)>,
    dec_dense: Vec<(Tensor, Tensor)>,
    dec_convs: Vec<(Tensor, Tensor)>,
    dim: usize,
    image_size: usize,
}

const AE_FILTERS: [i64; 4] = [16, 32, 32, 64];

impl ContextAe {
    /// An autoencoder for `image_size` images (multiple of 16) with a
    /// `dim`-wide code.
    pub fn new(p: &Path, image_size: usize, dim: usize) -> Result<Self> {
        if image_size < 16 || !image_size.is_multiple_of(16) {
            return Err(LearnError::Config(format!(
                "the context autoencoder needs an image size that is a multiple of 16, got {image_size}"
            )));
        }
        let mut enc_convs = Vec::new();
        let (mut cin, mut size) = (3i64, image_size as i64);
        for (i, &f) in AE_FILTERS.iter().enumerate() {
            enc_convs.push(Conv::new(
                &(p / "enc_conv"),
                &i.to_string(),
                cin,
                f,
                4,
                2,
                size,
            ));
            cin = f;
            size /= 2;
        }
        let flat = cin * size * size;
        let d = dim as i64;
        let enc_dense = vec![
            dense(&(p / "enc_dense"), "0", flat, 128, false),
            dense(&(p / "enc_dense"), "1", 128, d, true),
        ];
        let dec_dense = vec![
            dense(&(p / "dec_dense"), "0", d, 128, false),
            dense(&(p / "dec_dense"), "1", 128, flat, false),
        ];
        let chans = [64i64, 32, 32, 16, 3];
        let dec_convs = (0..4)
            .map(|i| {
                let (ci, co) = (chans[i], chans[i + 1]);
                // conv_transpose weights are [in, out, kh, kw]; fan-in is out * k * k.
                let bound = init_bound(co * 16, i == 3);
                (
                    uniform(
                        &(p / "dec_conv"),
                        &format!("{i}.weight"),
                        &[ci, co, 4, 4],
                        bound,
                    ),
                    var(
                        &(p / "dec_conv"),
                        &format!("{i}.bias"),
                        &[co],
                        Init::Const(0.0),
                    ),
                )
            })
            .collect();
        let s = image_size as i64;
        Ok(ContextAe {
            mean: Tensor::zeros([1, 3, s, s], (Kind::Float, Device::Cpu)),
            enc_convs,
            enc_dense,
            dec_dense,
            dec_convs,
            dim,
            image_size,
        })
    }

    /// Code width.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Image side in pixels.
    pub fn image_size(&self) -> usize {
        self.image_size
    }

    /// Sets the mean scene from training images `[B, 3, H, W]`.
    pub fn set_mean(&mut self, x: &Tensor) {
        self.mean = x.mean_dim(0, true, Kind::Float).detach();
    }

    fn pre_code(&self, x: &Tensor) -> Tensor {
        let mut h = x - &self.mean;
        for c in &self.enc_convs {
            h = c.forward(&h, Kind::Float).leaky_relu();
        }
        let h = h.flatten(1, -1);
        let (w0, b0) = &self.enc_dense[0];
        let (w1, b1) = &self.enc_dense[1];
        h.linear(w0, Some(b0)).leaky_relu().linear(w1, Some(b1))
    }

    /// Data-dependent initialisation: rescales the code layer so that the
    /// pre-`tanh` codes of `x` have zero mean and unit variance per dimension
    /// (spread, not saturated), for the same reason as
    /// [`Encoder::spread_latents`].
    pub fn spread_codes(&mut self, x: &Tensor) {
        tch::no_grad(|| {
            let (std, mean) = self.pre_code(x).std_mean_dim(0, true, false);
            let inv = std.clamp_min(1e-8).reciprocal();
            let (w, b) = &mut self.enc_dense[1];
            let nw = &*w * inv.unsqueeze(1);
            let nb = (&*b - &mean) * &inv;
            w.copy_(&nw);
            b.copy_(&nb);
        });
    }

    /// `[B, 3, H, W]` in `[-1, 1]` -> `[B, dim]` in `[-1, 1]`.
    pub fn encode(&self, x: &Tensor) -> Tensor {
        self.pre_code(x).tanh()
    }

    /// Mean squared reconstruction error of `x` (in units of `[-1, 1]` images).
    pub fn reconstruction_loss(&self, x: &Tensor) -> Tensor {
        self.decode_residual(&self.encode(x))
            .mse_loss(&(x - &self.mean), tch::Reduction::Mean)
    }

    /// `[B, dim]` -> `[B, 3, H, W]` images in `[-1, 1]`.
    pub fn decode(&self, c: &Tensor) -> Tensor {
        (self.decode_residual(c) + &self.mean).clamp(-1.0, 1.0)
    }

    /// `[B, dim]` -> difference from the mean scene.
    fn decode_residual(&self, c: &Tensor) -> Tensor {
        let (w0, b0) = &self.dec_dense[0];
        let (w1, b1) = &self.dec_dense[1];
        let s = (self.image_size / 16) as i64;
        let mut h = c
            .linear(w0, Some(b0))
            .leaky_relu()
            .linear(w1, Some(b1))
            .leaky_relu()
            .view([-1, 64, s, s]);
        let n = self.dec_convs.len();
        for (i, (w, b)) in self.dec_convs.iter().enumerate() {
            h = h.conv_transpose2d(w, Some(b), [2, 2], [1, 1], [0, 0], 1, [1, 1]);
            if i + 1 < n {
                h = h.leaky_relu();
            }
        }
        h
    }

    /// Trainable tensors.
    pub fn parameters(&self) -> Vec<Tensor> {
        self.named_tensors("")
            .into_iter()
            .skip(1)
            .map(|(_, t)| t)
            .collect()
    }

    /// Checkpoint names and tensors.
    pub fn named_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut v = vec![(format!("{prefix}.mean"), self.mean.shallow_clone())];
        for (i, c) in self.enc_convs.iter().enumerate() {
            v.push((format!("{prefix}.enc_conv.{i}.weight"), c.w.shallow_clone()));
            v.push((format!("{prefix}.enc_conv.{i}.bias"), c.b.shallow_clone()));
        }
        for (group, layers) in [
            ("enc_dense", &self.enc_dense),
            ("dec_dense", &self.dec_dense),
            ("dec_conv", &self.dec_convs),
        ] {
            for (i, (w, b)) in layers.iter().enumerate() {
                v.push((format!("{prefix}.{group}.{i}.weight"), w.shallow_clone()));
                v.push((format!("{prefix}.{group}.{i}.bias"), b.shallow_clone()));
            }
        }
        v
    }

    /// Overwrites the parameters from checkpoint tensors.
    pub fn load(&mut self, prefix: &str, tensors: &HashMap<String, Tensor>) -> Result<()> {
        copy_named(&self.named_tensors(prefix), tensors)
    }
}
