//! Initialisation and the convolution and dense layers of the encoder and
//! the context autoencoder.

use tch::nn::{Init, Path};
use tch::{Kind, Tensor};

/// LeakyReLU slope everywhere (PyTorch's default; the planner's kernel
/// assumes it for exported MLPs).
pub const LEAKY_SLOPE: f64 = 0.01;

/// He-uniform bound for a layer followed by LeakyReLU, LeCun-uniform for a
/// network's last layer. Not PyTorch's default (`1/sqrt(fan_in)`): that one
/// shrinks activations by about 3x per layer, so through the encoder's nine
/// layers all latents start within 1e-3 of each other, InfoNCE starts at
/// exactly `log B` with vanishing gradients, and the MSE term of Eq. 1 then
/// pulls the encoder into the collapsed solution.
pub(super) fn init_bound(fan_in: i64, last: bool) -> f64 {
    let gain2 = if last {
        1.0
    } else {
        2.0 / (1.0 + LEAKY_SLOPE * LEAKY_SLOPE)
    };
    (3.0 * gain2 / fan_in as f64).sqrt()
}

/// A variable under a dotted name (the VarStore wants one path component
/// per level).
pub(super) fn var(p: &Path, name: &str, dims: &[i64], init: Init) -> Tensor {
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

pub(super) fn uniform(p: &Path, name: &str, dims: &[i64], bound: f64) -> Tensor {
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

/// One convolution with "same"-style padding (`out = ceil(in / stride)`,
/// the odd pixel of padding on the right and bottom, as PyTorch's `same`).
#[derive(Debug)]
pub(super) struct Conv {
    pub(super) w: Tensor,
    pub(super) b: Tensor,
    stride: i64,
    /// `[left, right, top, bottom]`.
    pad: [i64; 4],
}

impl Conv {
    pub(super) fn new(
        p: &Path,
        name: &str,
        cin: i64,
        cout: i64,
        k: i64,
        stride: i64,
        size_in: i64,
    ) -> Self {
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

    pub(super) fn forward(&self, x: &Tensor, kind: Kind) -> Tensor {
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

pub(super) fn dense(p: &Path, name: &str, din: i64, dout: i64, last: bool) -> (Tensor, Tensor) {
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
