//! HTM's energy model: InfoNCE against reconstructions and CVAE samples
//! of the anchor's context.

use elast_sim::dataset::Dataset;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use super::frames::{Contexts, gather};
use crate::common::data;
use crate::common::metrics::{Mean, scalar};
use crate::common::seed::{HtmStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, run_stage, train_batches};
use crate::error::{LearnError, Result};
use crate::htm::config::HtmConfig;
use crate::htm::nets::{Cvae, Energy};
use crate::progress::Progress;

/// Copies the CVAE's encoder (weights and batch-norm statistics) into the
/// energy model's (the authors' `load_state_dict` of the shared encoder).
pub(super) fn copy_encoder(cvae_vs: &VarStore, energy_vs: &VarStore) -> Result<()> {
    let src = cvae_vs.variables();
    for (name, dst) in energy_vs.variables() {
        let Some(rest) = name.strip_prefix("energy.encoder.") else {
            continue;
        };
        let from = format!("cvae.encoder.{rest}");
        let s = src.get(&from).ok_or_else(|| {
            LearnError::Config(format!("htm: the CVAE has no `{from}` for `{name}`"))
        })?;
        if s.size() != dst.size() {
            return Err(LearnError::Config(format!(
                "htm: `{from}` {:?} does not fit `{name}` {:?}",
                s.size(),
                dst.size()
            )));
        }
        tch::no_grad(|| dst.shallow_clone().copy_(s));
    }
    Ok(())
}

/// CVAE samples to draw negatives from: `pool` images per context, `[C *
/// pool, 3, H, W]` as `u8` (0..=255).
fn draw_pool(cvae: &Cvae, ctx: &Contexts, pool: usize, rng: &mut ChaCha8Rng) -> Result<Tensor> {
    tch::no_grad(|| {
        let d = cvae.latent_dim();
        let mut out = Vec::with_capacity(ctx.count);
        for c in 0..ctx.count {
            let ci = ctx.select(&[c], true);
            let mut left = pool;
            while left > 0 {
                let m = left.min(256);
                let eps: Vec<f32> = (0..m * d).map(|_| StandardNormal.sample(rng)).collect();
                let eps = Tensor::from_slice(&eps).view([m as i64, d as i64]);
                let x = cvae.sample(ci.as_ref(), &eps);
                out.push((x * 255.0).round().to_kind(Kind::Uint8).contiguous());
                left -= m;
            }
        }
        Ok(Tensor::cat(&out, 0))
    })
}

/// Batches of `b` anchors as `groups` runs of `b / groups` anchors from one
/// context each (one run per batch without context).
fn energy_batches(
    anchors: &[usize],
    ctx: &Contexts,
    b: usize,
    groups: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<usize>> {
    let groups = if ctx.images.is_some() { groups } else { 1 };
    let g = (b / groups).max(1);
    let mut by_ctx: Vec<Vec<usize>> = vec![Vec::new(); ctx.count];
    for &t in anchors {
        by_ctx[ctx.of_frame[t]].push(t);
    }
    let mut pieces: Vec<Vec<usize>> = Vec::new();
    for list in &mut by_ctx {
        list.shuffle(rng);
        pieces.extend(list.chunks_exact(g).map(<[usize]>::to_vec));
    }
    pieces.shuffle(rng);
    pieces.chunks_exact(groups).map(|p| p.concat()).collect()
}

struct EnergyBatch {
    loss: Tensor,
    top1: Tensor,
    pairwise: Tensor,
}

impl EnergyBatch {
    fn metrics(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("loss", scalar(&self.loss)),
            ("top1", scalar(&self.top1)),
            ("pairwise", scalar(&self.pairwise)),
        ]
    }
}

pub(super) struct EnergyOutcome {
    pub report: StageReport,
    pub top1: f64,
    pub chance: f64,
    pub pairwise: f64,
}

/// Everything an energy step needs besides the batch.
struct EnergyData<'a> {
    size: usize,
    recon: &'a [u8],
    ctx: &'a Contexts,
    groups: usize,
    /// Negatives per group: reconstructions of frames of the group's
    /// context, then CVAE samples of it.
    real_per_group: usize,
    sampled_per_group: usize,
    pool_size: usize,
}

impl EnergyData<'_> {
    fn batch(
        &self,
        energy: &Energy,
        anchors: &[usize],
        pool: &Tensor,
        real: &[Vec<usize>],
        rng: &mut ChaCha8Rng,
        train: bool,
    ) -> Result<EnergyBatch> {
        let b = anchors.len();
        let groups = self.groups.min(b).max(1);
        let g = b / groups;
        let nxt: Vec<usize> = anchors.iter().map(|t| t + 1).collect();
        let xa = gather(self.recon, self.size, anchors)?;
        let xp = gather(self.recon, self.size, &nxt)?;
        // Negatives of each group's context: reconstructions of random
        // frames, then CVAE samples from the pool.
        let (nr, ns) = (self.real_per_group, self.sampled_per_group);
        let per_group = nr + ns;
        let mut real_idx = Vec::with_capacity(groups * nr);
        let mut pool_idx = Vec::with_capacity(groups * ns);
        let mut real_ctx = Vec::with_capacity(groups * nr);
        let mut pool_ctx = Vec::with_capacity(groups * ns);
        for k in 0..groups {
            let c = self.ctx.of_frame[anchors[k * g]];
            let frames = &real[c];
            for _ in 0..nr {
                real_idx.push(frames[rng.random_range(0..frames.len())]);
                real_ctx.push(c);
            }
            for _ in 0..ns {
                pool_idx.push(c * self.pool_size + rng.random_range(0..self.pool_size));
                pool_ctx.push(c);
            }
        }
        let mut parts = vec![xa, xp];
        if nr > 0 {
            parts.push(gather(self.recon, self.size, &real_idx)?);
        }
        if ns > 0 {
            parts.push(
                pool.index_select(0, &data::index_tensor(&pool_idx))
                    .to_kind(Kind::Float)
                    / 255.0,
            );
        }
        let x = Tensor::cat(&parts, 0);
        let mut all: Vec<usize> = anchors.iter().map(|&t| self.ctx.of_frame[t]).collect();
        all.extend(anchors.iter().map(|&t| self.ctx.of_frame[t]));
        all.extend(&real_ctx);
        all.extend(&pool_ctx);
        let c = self.ctx.select(&all, true);
        let z = energy.embed(&x, c.as_ref(), train);
        let bi = b as i64;
        let za = z.narrow(0, 0, bi);
        let zp = z.narrow(0, bi, bi);
        let d = za.size()[1];
        let (gi, nri, nsi) = (groups as i64, nr as i64, ns as i64);
        let zn = Tensor::cat(
            &[
                z.narrow(0, 2 * bi, gi * nri).view([gi, nri, d]),
                z.narrow(0, 2 * bi + gi * nri, gi * nsi).view([gi, nsi, d]),
            ],
            1,
        );
        let pos = energy.score_pairs(&za, &zp);
        let zaw = za.matmul(&energy.w.tr());
        let neg = zaw
            .view([groups as i64, g as i64, d])
            .bmm(&zn.transpose(1, 2))
            .view([bi, per_group as i64]);
        let logits = Tensor::cat(&[pos.unsqueeze(1), neg], 1);
        let labels = Tensor::zeros([bi], (Kind::Int64, Device::Cpu));
        let loss = logits.cross_entropy_for_logits(&labels);
        let top1 = logits
            .argmax(-1, false)
            .eq(0)
            .to_kind(Kind::Float)
            .mean(Kind::Float);
        // Pairwise: the true successor against another anchor's successor
        // of the same group (same context).
        let rolled = zp
            .view([groups as i64, g as i64, d])
            .roll([1], [1])
            .view([bi, d]);
        let pairwise = pos
            .gt_tensor(&energy.score_pairs(&za, &rolled))
            .to_kind(Kind::Float)
            .mean(Kind::Float);
        Ok(EnergyBatch {
            loss,
            top1,
            pairwise,
        })
    }
}

#[allow(clippy::too_many_arguments)]
pub(super) fn train_energy(
    ds: &Dataset,
    cfg: &HtmConfig,
    cvae: &Cvae,
    energy: &Energy,
    vs: &VarStore,
    split: &data::Split,
    ctx: &Contexts,
    recon: &[u8],
    progress: Progress,
) -> Result<EnergyOutcome> {
    let st = &cfg.energy;
    torch_seed(cfg.seed, HtmStream::Energy);
    let mut rng = stream(cfg.seed, HtmStream::Energy);
    let groups = if ctx.images.is_some() {
        cfg.context_groups
    } else {
        1
    };
    let pool_size = if ctx.images.is_some() {
        cfg.pool_per_context
    } else {
        cfg.pool_without_context
    };
    let per_group = cfg.negatives_per_batch / groups;
    let real_per_group =
        ((per_group as f64 * cfg.real_negative_fraction).round() as usize).min(per_group);
    // Frames to draw real negatives from, by context (each split its own).
    let by_ctx = |transitions: &[usize]| {
        let mut v: Vec<Vec<usize>> = vec![Vec::new(); ctx.count];
        for &t in transitions {
            v[ctx.of_frame[t]].push(t + 1);
        }
        v
    };
    let (real_train, real_val) = (by_ctx(&split.train), by_ctx(&split.val));
    let data = EnergyData {
        size: ds.meta.image_size,
        recon,
        ctx,
        groups,
        real_per_group,
        sampled_per_group: per_group - real_per_group,
        pool_size,
    };
    let b = st.batch_size;
    // Validation: fixed batches, a fixed pool and fixed negatives.
    let mut vrng = stream(cfg.seed, HtmStream::EnergyVal);
    let mut val_batches = energy_batches(&split.val, ctx, b, groups, &mut vrng);
    val_batches.truncate(8);
    if val_batches.is_empty() {
        return Err(LearnError::Data(format!(
            "htm energy: the validation split has too few transitions for one batch of {b} \
             ({groups} context group(s)); lower htm energy.batch_size"
        )));
    }
    let val_pool = draw_pool(cvae, ctx, pool_size, &mut vrng)?;
    let val_seed = vrng.random::<u64>();
    let steps = energy_batches(
        &split.train,
        ctx,
        b,
        groups,
        &mut stream(cfg.seed, HtmStream::EnergySteps),
    )
    .len();
    if steps == 0 {
        return Err(LearnError::Data(format!(
            "htm energy: too few training transitions for one batch of {b}"
        )));
    }
    let report = run_stage(
        Stage::new("htm-energy", st, steps, Restore::AllVariables, vs, progress),
        |opt, bar| {
            let pool = draw_pool(cvae, ctx, pool_size, &mut rng)?;
            let order = energy_batches(&split.train, ctx, b, groups, &mut rng);
            train_batches(opt, bar, order, |idx| {
                let r = data.batch(energy, &idx, &pool, &real_train, &mut rng, true)?;
                let m = r.metrics();
                Ok((r.loss, m))
            })
        },
        |_| {
            let mut r = ChaCha8Rng::seed_from_u64(val_seed);
            let mut mean = Mean::default();
            for idx in &val_batches {
                let v = data.batch(energy, idx, &val_pool, &real_val, &mut r, false)?;
                mean.add(&v.metrics());
            }
            Ok(mean.finish())
        },
    )?;
    let best = report.best().cloned().unwrap_or_default();
    Ok(EnergyOutcome {
        top1: best.get("top1").copied().unwrap_or(f64::NAN),
        chance: 1.0 / (1.0 + per_group as f64),
        pairwise: best.get("pairwise").copied().unwrap_or(f64::NAN),
        report,
    })
}
