//! Frozen latents: every frame encoded once, with what the small networks
//! (ensemble, density, policies) train on.

use elast_sim::dataset::Dataset;
use tch::{Device, Kind, Tensor};

use crate::common::data::{self, Split};
use crate::common::nets::Encoder;
use crate::elast::config::Precision;
use crate::error::Result;

/// Encodes every frame of `ds` with `enc` (f32, no gradient): `[T, d]`.
pub fn encode_frames(enc: &Encoder, ds: &Dataset, frame_c: Option<&Tensor>) -> Result<Tensor> {
    tch::no_grad(|| {
        let n = ds.len();
        let mut out = Vec::new();
        let step = 512;
        for s in (0..n).step_by(step) {
            let idx: Vec<usize> = (s..(s + step).min(n)).collect();
            let x = data::frames(ds, &idx, true)?;
            let c = frame_c.map(|fc| fc.index_select(0, &data::index_tensor(&idx)));
            out.push(enc.forward(&x, c.as_ref(), Precision::Fp32));
        }
        Ok(Tensor::cat(&out, 0))
    })
}

/// Frozen latents and what the small networks train on.
pub(crate) struct Latents {
    /// `[T, d]`.
    pub(crate) z: Tensor,
    /// `[T, dA]`.
    pub(crate) a: Tensor,
    /// `[T, dc]` (width 0 without context).
    pub(crate) c: Tensor,
    pub(crate) d: usize,
    pub(crate) dc: usize,
    pub(crate) train: Vec<usize>,
    pub(crate) val: Vec<usize>,
    /// Mean and std of `z` over training frames.
    pub(crate) z_mean: Tensor,
    pub(crate) z_std: Tensor,
    pub(crate) c_mean: Tensor,
    pub(crate) c_std: Tensor,
    /// Last frame of each frame's episode.
    pub(crate) last: Vec<usize>,
    /// Context index of each frame.
    pub(crate) ctx: Vec<usize>,
}

impl Latents {
    /// Encodes every frame of `ds` with `enc` (under the per-frame codes
    /// `frame_c`) and prepares them for training on `split`.
    pub(crate) fn encode(
        enc: &Encoder,
        ds: &Dataset,
        frame_c: Option<&Tensor>,
        split: &Split,
    ) -> Result<Self> {
        let actions = data::actions(ds);
        let z = encode_frames(enc, ds, frame_c)?;
        Ok(Latents::new(ds, &z, &actions, frame_c, split))
    }

    pub(crate) fn new(
        ds: &Dataset,
        z: &Tensor,
        a: &Tensor,
        c: Option<&Tensor>,
        split: &Split,
    ) -> Self {
        let t = z.size()[0];
        let c = c.map_or_else(
            || Tensor::zeros([t, 0], (Kind::Float, Device::Cpu)),
            Tensor::shallow_clone,
        );
        let tr = data::index_tensor(&split.train);
        let zt = z.index_select(0, &tr);
        let ct = c.index_select(0, &tr);
        let (z_std, z_mean) = zt.std_mean_dim(0, true, false);
        let (c_std, c_mean) = if c.size()[1] > 0 {
            ct.std_mean_dim(0, true, false)
        } else {
            (
                ct.sum_dim_intlist(0, false, Kind::Float),
                ct.sum_dim_intlist(0, false, Kind::Float),
            )
        };
        Latents {
            d: z.size()[1] as usize,
            dc: c.size()[1] as usize,
            z: z.shallow_clone(),
            a: a.shallow_clone(),
            c,
            train: split.train.clone(),
            val: split.val.clone(),
            z_mean,
            z_std,
            c_mean,
            c_std,
            last: data::episode_last(ds),
            ctx: ds.context_id.iter().map(|&c| c as usize).collect(),
        }
    }

    pub(crate) fn rows(&self, t: &Tensor, idx: &[usize]) -> Tensor {
        t.index_select(0, &data::index_tensor(idx))
    }

    /// `[z_t, a_t, c_t]` and `z_{t+1} - z_t` for transitions `idx`.
    pub(crate) fn forward_io(&self, idx: &[usize]) -> (Tensor, Tensor) {
        let next: Vec<usize> = idx.iter().map(|t| t + 1).collect();
        let z0 = self.rows(&self.z, idx);
        let x = Tensor::cat(
            &[
                z0.shallow_clone(),
                self.rows(&self.a, idx),
                self.rows(&self.c, idx),
            ],
            1,
        );
        (x, self.rows(&self.z, &next) - z0)
    }

    /// Mean and std of the inputs `[z, z', c]` of the networks on pairs of
    /// latents (density, local and goal policies): latents standardised,
    /// context codes (tanh) only centred.
    pub(crate) fn pair_normalization(&self) -> (Tensor, Tensor) {
        let in_mean = Tensor::cat(&[&self.z_mean, &self.z_mean, &self.c_mean], 0);
        let in_std = Tensor::cat(&[&self.z_std, &self.z_std, &self.c_std.ones_like()], 0);
        (in_mean, in_std)
    }

    /// `[z_t, z_other, c_t]` and `a_t` for transitions `idx`, each paired
    /// with the frame of `other` (a subgoal, a goal).
    pub(crate) fn pair_io(&self, idx: &[usize], other: &[usize]) -> (Tensor, Tensor) {
        let x = Tensor::cat(
            &[
                self.rows(&self.z, idx),
                self.rows(&self.z, other),
                self.rows(&self.c, idx),
            ],
            1,
        );
        (x, self.rows(&self.a, idx))
    }

    pub(crate) fn mean_step(&self) -> f64 {
        let (_, dz) = self.forward_io(&self.train);
        dz.square()
            .sum_dim_intlist(-1, false, Kind::Float)
            .sqrt()
            .mean(Kind::Float)
            .double_value(&[])
    }
}
