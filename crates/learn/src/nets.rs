//! The networks, in libtorch: encoder `phi`, batched MLPs (forward model,
//! ensemble, density, policy) and the context autoencoder.
//!
//! Every network keeps its parameters as plain tensors (created in a
//! `VarStore` for training, overwritten from a checkpoint for inference) and
//! names them the way the checkpoint stores them: PyTorch layout,
//! `{prefix}.{i}.weight` `[out, in]` for linear layers, `[out, in, kh, kw]`
//! for convolutions.

use std::collections::HashMap;

use tch::nn::{Init, Path};
use tch::{Device, Kind, Tensor};

use crate::config::Precision;
use crate::error::{LearnError, Result};

/// LeakyReLU slope everywhere (PyTorch's default; the planner's kernel
/// assumes it for exported MLPs).
pub const LEAKY_SLOPE: f64 = 0.01;

/// Filters, kernels and strides of the encoder's convolutions (paper Table 3).
pub const ENCODER_FILTERS: [i64; 6] = [16, 16, 16, 32, 64, 64];
/// Kernel sizes (paper Table 3).
pub const ENCODER_KERNELS: [i64; 6] = [3, 4, 4, 4, 4, 4];
/// Strides (paper Table 3).
pub const ENCODER_STRIDES: [i64; 6] = [1, 2, 1, 2, 2, 2];
/// Dense layers after the convolutions (paper Table 3).
pub const ENCODER_DENSE: [i64; 2] = [256, 128];

/// He-uniform bound for a layer followed by LeakyReLU, LeCun-uniform for a
/// network's last layer. Not PyTorch's default (`1/sqrt(fan_in)`): that one
/// shrinks activations by about 3x per layer, so through the encoder's nine
/// layers all latents start within 1e-3 of each other, InfoNCE starts at
/// exactly `log B` with vanishing gradients, and the MSE term of Eq. 1 then
/// pulls the encoder into the collapsed solution.
fn init_bound(fan_in: i64, last: bool) -> f64 {
    let gain2 = if last {
        1.0
    } else {
        2.0 / (1.0 + LEAKY_SLOPE * LEAKY_SLOPE)
    };
    (3.0 * gain2 / fan_in as f64).sqrt()
}

/// A variable under a dotted name (the VarStore wants one path component
/// per level).
fn var(p: &Path, name: &str, dims: &[i64], init: Init) -> Tensor {
    let mut parts: Vec<&str> = name.split('.').collect();
    let leaf = parts.pop().unwrap_or(name);
    match parts.split_first() {
        None => p.var(leaf, dims, init),
        Some((first, rest)) => rest
            .iter()
            .fold(p.sub(*first), |q, part| q.sub(*part))
            .var(leaf, dims, init),
    }
}

fn uniform(p: &Path, name: &str, dims: &[i64], bound: f64) -> Tensor {
    var(
        p,
        name,
        dims,
        Init::Uniform {
            lo: -bound,
            up: bound,
        },
    )
}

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

/// Output activation of an MLP (hidden layers are LeakyReLU).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutAct {
    /// Linear output.
    Identity,
    /// `tanh` (the policy's actions in `[-1, 1]`).
    Tanh,
}

/// `k` MLPs of one shape evaluated together (`k = 1` for a single network).
///
/// Inputs are standardised by a per-feature affine map and identity outputs
/// de-standardised by another, both fixed before training; [`MlpNet::fold`]
/// moves them into the first and last layers so that the network becomes a
/// plain MLP (what the checkpoint stores and the planner's kernel runs).
#[derive(Debug)]
pub struct MlpNet {
    weights: Vec<Tensor>,
    biases: Vec<Tensor>,
    out: OutAct,
    k: i64,
    in_shift: Tensor,
    in_scale: Tensor,
    out_shift: Tensor,
    out_scale: Tensor,
}

impl MlpNet {
    /// `k` networks with widths `dims` (`[in, hidden.., out]`) under `p`.
    pub fn new(p: &Path, k: usize, dims: &[usize], out: OutAct) -> MlpNet {
        let n = dims.len() - 1;
        let k = k as i64;
        let mut weights = Vec::with_capacity(n);
        let mut biases = Vec::with_capacity(n);
        for (i, w) in dims.windows(2).enumerate() {
            let (din, dout) = (w[0] as i64, w[1] as i64);
            let bound = init_bound(din, i + 1 == n);
            weights.push(uniform(p, &format!("{i}.weight"), &[k, dout, din], bound));
            biases.push(var(p, &format!("{i}.bias"), &[k, dout], Init::Const(0.0)));
        }
        let (din, dout) = (dims[0] as i64, dims[n] as i64);
        let f = (Kind::Float, Device::Cpu);
        MlpNet {
            weights,
            biases,
            out,
            k,
            in_shift: Tensor::zeros([din], f),
            in_scale: Tensor::ones([din], f),
            out_shift: Tensor::zeros([dout], f),
            out_scale: Tensor::ones([dout], f),
        }
    }

    /// Number of member networks.
    pub fn members(&self) -> usize {
        self.k as usize
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.weights[0].size()[2] as usize
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.weights[self.weights.len() - 1].size()[1] as usize
    }

    /// Output activation.
    pub fn out_act(&self) -> OutAct {
        self.out
    }

    /// Standardise inputs with `(x - mean) / std` and (identity outputs only)
    /// produce `y * out_std + out_mean`. `std` values are floored at 1e-6.
    pub fn set_normalization(
        &mut self,
        in_mean: &Tensor,
        in_std: &Tensor,
        out: Option<(&Tensor, &Tensor)>,
    ) {
        self.in_shift = in_mean.detach().to_kind(Kind::Float).copy();
        self.in_scale = in_std
            .detach()
            .to_kind(Kind::Float)
            .clamp_min(1e-6)
            .reciprocal();
        if let (Some((m, s)), OutAct::Identity) = (out, self.out) {
            self.out_shift = m.detach().to_kind(Kind::Float).copy();
            self.out_scale = s.detach().to_kind(Kind::Float).copy();
        }
    }

    /// `[k, B, in] -> [k, B, out]`: member `m` sees row block `m`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let n = self.weights.len();
        let mut h = (x - &self.in_shift) * &self.in_scale;
        for (i, (w, b)) in self.weights.iter().zip(&self.biases).enumerate() {
            h = b.unsqueeze(1).baddbmm(&h, &w.transpose(1, 2), 1.0, 1.0);
            if i + 1 < n {
                h = h.leaky_relu();
            }
        }
        match self.out {
            OutAct::Tanh => h.tanh(),
            OutAct::Identity => h * &self.out_scale + &self.out_shift,
        }
    }

    /// `[B, in] -> [k, B, out]`: every member sees the same rows.
    pub fn forward_shared(&self, x: &Tensor) -> Tensor {
        let s = x.size();
        self.forward(&x.unsqueeze(0).expand([self.k, s[0], s[1]], false))
    }

    /// `[B, in] -> [B, out]` for a single network.
    pub fn forward1(&self, x: &Tensor) -> Tensor {
        debug_assert_eq!(self.k, 1);
        self.forward(&x.unsqueeze(0)).squeeze_dim(0)
    }

    /// Folds the normalisation into the weights (same function, plain MLP).
    pub fn fold(&mut self) {
        let (ws, bs) = self.folded();
        tch::no_grad(|| {
            for (w, f) in self.weights.iter_mut().zip(&ws) {
                w.copy_(f);
            }
            for (b, f) in self.biases.iter_mut().zip(&bs) {
                b.copy_(f);
            }
        });
        self.in_shift = self.in_shift.zeros_like();
        self.in_scale = self.in_scale.ones_like();
        self.out_shift = self.out_shift.zeros_like();
        self.out_scale = self.out_scale.ones_like();
    }

    /// The layers with the normalisation folded in: `[k, out, in]`, `[k, out]`.
    fn folded(&self) -> (Vec<Tensor>, Vec<Tensor>) {
        tch::no_grad(|| {
            let mut ws: Vec<Tensor> = self.weights.iter().map(|w| w.detach().copy()).collect();
            let mut bs: Vec<Tensor> = self.biases.iter().map(|b| b.detach().copy()).collect();
            // W (x - m) * s + b = (W * s) x + (b - (W * s) m)
            let w0 = &ws[0] * &self.in_scale;
            bs[0] = &bs[0] - w0.matmul(&self.in_shift);
            ws[0] = w0;
            let last = ws.len() - 1;
            if self.out == OutAct::Identity {
                ws[last] = &ws[last] * self.out_scale.unsqueeze(1);
                bs[last] = &bs[last] * &self.out_scale + &self.out_shift;
            }
            (ws, bs)
        })
    }

    /// Trainable tensors (for the optimiser's snapshot/restore).
    pub fn parameters(&self) -> Vec<Tensor> {
        self.weights
            .iter()
            .chain(&self.biases)
            .map(|t| t.shallow_clone())
            .collect()
    }

    /// Checkpoint names and tensors (normalisation folded in): member `m` of an
    /// ensemble under `{prefix}.{m}`, a single network under `{prefix}`.
    pub fn named_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let (ws, bs) = self.folded();
        let mut out = Vec::new();
        for m in 0..self.k {
            let p = if self.k == 1 {
                prefix.to_string()
            } else {
                format!("{prefix}.{m}")
            };
            for (i, (w, b)) in ws.iter().zip(&bs).enumerate() {
                out.push((format!("{p}.{i}.weight"), w.get(m)));
                out.push((format!("{p}.{i}.bias"), b.get(m)));
            }
        }
        out
    }

    /// Overwrites the parameters from checkpoint tensors (names as in
    /// [`MlpNet::named_tensors`]); the normalisation becomes the identity.
    pub fn load(&mut self, prefix: &str, tensors: &HashMap<String, Tensor>) -> Result<()> {
        // Same order as `named_tensors`: member, layer, weight then bias.
        let mut expected = self.named_tensors(prefix).into_iter();
        for m in 0..self.k {
            for (w, b) in self.weights.iter().zip(&self.biases) {
                for dst in [w, b] {
                    let (name, want) = expected.next().ok_or_else(|| LearnError::Checkpoint {
                        path: String::new(),
                        problem: format!("`{prefix}` has fewer tensors than layers"),
                    })?;
                    let src = take(tensors, &name, &want.size())?;
                    tch::no_grad(|| dst.get(m).copy_(&src));
                }
            }
        }
        self.in_shift = self.in_shift.zeros_like();
        self.in_scale = self.in_scale.ones_like();
        self.out_shift = self.out_shift.zeros_like();
        self.out_scale = self.out_scale.ones_like();
        Ok(())
    }

    /// Multiplies the last layer's weights and biases by `s` (`0` makes the
    /// network start as the zero function, e.g. a forward model that starts
    /// as "no change").
    pub fn scale_last_layer(&mut self, s: f64) {
        let last = self.weights.len() - 1;
        tch::no_grad(|| {
            let w = &self.weights[last] * s;
            let b = &self.biases[last] * s;
            self.weights[last].copy_(&w);
            self.biases[last].copy_(&b);
        });
    }

    /// Member `m` as the planner's kernel network (normalisation folded in).
    pub fn to_kernel(&self, m: usize) -> Result<elast_plan::mlp::Mlp> {
        use elast_plan::mlp::{Activation, LayerWeights, Mlp};
        let (ws, bs) = self.folded();
        let n = ws.len();
        let layers = ws
            .iter()
            .zip(&bs)
            .enumerate()
            .map(|(i, (w, b))| {
                let w = w.get(m as i64);
                let s = w.size();
                Ok(LayerWeights {
                    weight: tensor_to_vec(&w)?,
                    bias: tensor_to_vec(&b.get(m as i64))?,
                    in_dim: s[1] as usize,
                    out_dim: s[0] as usize,
                    activation: if i + 1 < n {
                        Activation::LeakyRelu {
                            slope: LEAKY_SLOPE as f32,
                        }
                    } else {
                        match self.out {
                            OutAct::Identity => Activation::Identity,
                            OutAct::Tanh => Activation::Tanh,
                        }
                    },
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Mlp::new(layers)?)
    }
}

/// A tensor's values as `f32`, row-major.
pub fn tensor_to_vec(t: &Tensor) -> Result<Vec<f32>> {
    let t = t.detach().to_kind(Kind::Float).contiguous().view([-1]);
    Ok(Vec::<f32>::try_from(&t)?)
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

/// One convolution with "same"-style padding (`out = ceil(in / stride)`,
/// the odd pixel of padding on the right and bottom, as PyTorch's `same`).
#[derive(Debug)]
struct Conv {
    w: Tensor,
    b: Tensor,
    stride: i64,
    /// `[left, right, top, bottom]`.
    pad: [i64; 4],
}

impl Conv {
    fn new(p: &Path, name: &str, cin: i64, cout: i64, k: i64, stride: i64, size_in: i64) -> Self {
        let out = (size_in + stride - 1) / stride;
        let total = ((out - 1) * stride + k - size_in).max(0);
        let lo = total / 2;
        let bound = init_bound(cin * k * k, false);
        Conv {
            w: uniform(p, &format!("{name}.weight"), &[cout, cin, k, k], bound),
            b: var(p, &format!("{name}.bias"), &[cout], Init::Const(0.0)),
            stride,
            pad: [lo, total - lo, lo, total - lo],
        }
    }

    fn forward(&self, x: &Tensor, kind: Kind) -> Tensor {
        let (w, b) = if kind == Kind::Float {
            (self.w.shallow_clone(), self.b.shallow_clone())
        } else {
            (self.w.to_kind(kind), self.b.to_kind(kind))
        };
        let [l, r, t, bt] = self.pad;
        if l == r && t == bt {
            x.conv2d(&w, Some(&b), [self.stride; 2], [t, l], [1, 1], 1)
        } else {
            x.constant_pad_nd([l, r, t, bt]).conv2d(
                &w,
                Some(&b),
                [self.stride; 2],
                [0, 0],
                [1, 1],
                1,
            )
        }
    }
}

fn dense(p: &Path, name: &str, din: i64, dout: i64, last: bool) -> (Tensor, Tensor) {
    (
        uniform(
            p,
            &format!("{name}.weight"),
            &[dout, din],
            init_bound(din, last),
        ),
        var(p, &format!("{name}.bias"), &[dout], Init::Const(0.0)),
    )
}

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

fn copy_named(dst: &[(String, Tensor)], tensors: &HashMap<String, Tensor>) -> Result<()> {
    for (name, t) in dst {
        let src = take(tensors, name, &t.size())?;
        tch::no_grad(|| t.shallow_clone().copy_(&src));
    }
    Ok(())
}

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
