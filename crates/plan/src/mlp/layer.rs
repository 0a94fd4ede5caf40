//! One dense layer as the kernel stores it (weights transposed and padded
//! for wide layers, PyTorch's layout for narrow ones).

use super::Activation;

/// Layers narrower than this are computed as dot products (see module docs).
const NARROW: usize = 8;

/// One dense layer, stored for the kernel.
#[derive(Clone, Debug)]
pub(super) struct Linear {
    pub(super) in_dim: usize,
    pub(super) out_dim: usize,
    /// Row stride of `w` (and length of `bias`): `out_dim` rounded up to 8 for
    /// wide layers, `in_dim` for narrow ones.
    pub(super) out_pad: usize,
    /// Wide: `[in_dim][out_pad]` (transposed, zero padded). Narrow:
    /// `[out_dim][in_dim]` (PyTorch layout).
    pub(super) w: Vec<f32>,
    pub(super) bias: Vec<f32>,
    pub(super) act: Activation,
}

impl Linear {
    pub(super) fn narrow(&self) -> bool {
        self.out_dim < NARROW
    }

    pub(super) fn from_torch(
        weight: &[f32],
        bias: &[f32],
        out_dim: usize,
        in_dim: usize,
        act: Activation,
    ) -> Linear {
        if out_dim < NARROW {
            return Linear {
                in_dim,
                out_dim,
                out_pad: out_dim,
                w: weight.to_vec(),
                bias: bias.to_vec(),
                act,
            };
        }
        let out_pad = out_dim.next_multiple_of(8);
        let mut w = vec![0.0; in_dim * out_pad];
        for o in 0..out_dim {
            for i in 0..in_dim {
                w[i * out_pad + o] = weight[o * in_dim + i];
            }
        }
        let mut b = vec![0.0; out_pad];
        b[..out_dim].copy_from_slice(bias);
        Linear {
            in_dim,
            out_dim,
            out_pad,
            w,
            bias: b,
            act,
        }
    }

    pub(super) fn weight_torch(&self) -> Vec<f32> {
        if self.narrow() {
            return self.w.clone();
        }
        let mut out = vec![0.0; self.out_dim * self.in_dim];
        for o in 0..self.out_dim {
            for i in 0..self.in_dim {
                out[o * self.in_dim + i] = self.w[i * self.out_pad + o];
            }
        }
        out
    }

    pub(super) fn bias_torch(&self) -> &[f32] {
        &self.bias[..self.out_dim]
    }

    pub(super) fn scale(&mut self, s: f32) {
        for v in &mut self.w {
            *v *= s;
        }
        for v in &mut self.bias {
            *v *= s;
        }
    }
}
