//! Batched MLPs: the forward model, ensemble, density, policies and heads.

use std::collections::HashMap;

use tch::nn::{Init, Path};
use tch::{Device, Kind, Tensor};

use super::layers::LEAKY_SLOPE;
use super::layers::{init_bound, uniform, var};
use super::tensors::{take, tensor_to_vec};
use crate::error::{LearnError, Result};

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
