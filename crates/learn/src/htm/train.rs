//! HTM's training: the CVAE, then the energy model (its encoder initialised
//! from the CVAE's), then the actor on the energy model's latents. Each
//! stage is Adam with early stopping on its validation loss (the best
//! epoch's weights and batch-norm statistics are kept); the split into
//! training and validation trajectories is ELAST's (`data::split`).

use std::cell::Cell;
use std::path::Path;
use std::time::Instant;

use elast_sim::dataset::Dataset;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use super::model::{HtmMeta, HtmModel, HtmNets};
use super::nets::{Cvae, Energy, image_bytes, unit_images};
use super::{HTM_METRICS_FILE, HTM_MODEL_FILE, HtmConfig};
use crate::common::data;
use crate::common::io::{create_dir, write_json};
use crate::common::memory::peak_rss_mib;
use crate::common::metrics::{Mean, Metrics, median_train, metrics, scalar};
use crate::common::seed::{HtmStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, batch_plan, run_stage, train_batches};
use crate::error::{LearnError, Result};
use crate::progress::Progress;

/// The KL warm-up's hold ends once this fraction of validation
/// reconstructions is nearer its own frame than another ([`own_frame_match`]).
pub const KL_HOLD_MATCH: f64 = 0.9;

/// What [`train_htm`] did, for `htm-metrics.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct HtmReport {
    /// The env of the dataset.
    pub env: String,
    /// elast version.
    pub elast_version: String,
    /// The configuration used.
    pub config: HtmConfig,
    /// Frames in the dataset.
    pub frames: usize,
    /// Training trajectories.
    pub episodes_train: usize,
    /// Validation trajectories.
    pub episodes_val: usize,
    /// Every network's training (`cvae`, `energy`, `actor`).
    pub stages: Vec<StageReport>,
    /// Validation BCE (summed over an image's values) before training.
    pub cvae_val_bce_initial: f64,
    /// Validation BCE of the kept CVAE.
    pub cvae_val_bce: f64,
    /// Validation `KL(q || p)` of the kept CVAE.
    pub cvae_val_kl: f64,
    /// The BCE's floor on those images (their binary entropy; pixels are
    /// not binary, so the BCE cannot reach 0).
    pub cvae_val_bce_floor: f64,
    /// Validation InfoNCE top-1: the true successor scores above every negative.
    pub energy_val_top1: f64,
    /// Chance level of that top-1 (`1 / (1 + negatives per anchor)`).
    pub energy_chance_top1: f64,
    /// Validation: `f(o_t, o_{t+1}) > f(o_t, o_r)` for a random frame `o_r`
    /// of the same context (fraction of pairs).
    pub energy_val_pairwise: f64,
    /// Validation MSE of the actor's actions.
    pub actor_val_mse: f64,
    /// Median CVAE training throughput over epochs (images/s).
    pub cvae_images_per_second: f64,
    /// Wall time of the whole training.
    pub total_seconds: f64,
    /// Peak resident memory of the process so far (MiB; 0 where unknown).
    pub peak_rss_mib: f64,
}

/// A trained HTM model and how it was made.
#[derive(Debug)]
pub struct HtmTrained {
    /// The model.
    pub model: HtmModel,
    /// The report.
    pub report: HtmReport,
}

/// Images `idx` of a `[T, H, W, 3]` byte array as `[n, 3, H, W]` in `[0, 1]`.
fn gather(frames: &[u8], size: usize, idx: &[usize]) -> Result<Tensor> {
    let px = size * size * 3;
    let mut buf = Vec::with_capacity(idx.len() * px);
    for &t in idx {
        buf.extend_from_slice(&frames[t * px..(t + 1) * px]);
    }
    unit_images(&buf, size)
}

/// The context side of the dataset: one image per context and the context
/// of every frame.
struct Contexts {
    /// `[C, 3, H, W]` in `[0, 1]`; `None` without context.
    images: Option<Tensor>,
    /// Context index of every frame (0 without context).
    of_frame: Vec<usize>,
    count: usize,
}

impl Contexts {
    fn new(ds: &Dataset) -> Result<Self> {
        let s = ds.meta.image_size;
        let px = s * s * 3;
        if ds.meta.context_dim == 0 {
            return Ok(Contexts {
                images: None,
                of_frame: vec![0; ds.len()],
                count: 1,
            });
        }
        let count = ds.context_images.len() / px;
        Ok(Contexts {
            images: Some(unit_images(&ds.context_images, s)?.contiguous()),
            of_frame: ds.context_id.iter().map(|&c| c as usize).collect(),
            count,
        })
    }

    /// Context images of frames (or of contexts, `by_context`).
    fn select(&self, idx: &[usize], by_context: bool) -> Option<Tensor> {
        self.images.as_ref().map(|im| {
            let ids: Vec<usize> = if by_context {
                idx.to_vec()
            } else {
                idx.iter().map(|&t| self.of_frame[t]).collect()
            };
            im.index_select(0, &data::index_tensor(&ids))
        })
    }
}

/// Every frame of the given episodes.
fn episode_frames(ds: &Dataset, episodes: &[usize]) -> Vec<usize> {
    episodes
        .iter()
        .flat_map(|&e| {
            let (s, end) = data::episode_range(ds, e);
            s..end
        })
        .collect()
}

/// Binary entropy (nats) summed per image, averaged: the floor of the BCE.
fn bce_floor(x: &Tensor) -> f64 {
    let p = x.clamp(1e-6, 1.0 - 1e-6);
    let one = p.ones_like();
    let h = -(&p * p.log() + (&one - &p) * (&one - &p).log());
    scalar(
        &h.sum_dim_intlist([1i64, 2, 3].as_slice(), false, Kind::Float)
            .mean(Kind::Float),
    )
}

/// Fraction of reconstructions `r` nearer (pixel L2) to their own image of
/// `x` than to `other` (another frame of the same episode, so of the same
/// scene): about 0.5 for a CVAE that does not draw the agent, near 1 when it
/// draws it where it is.
pub fn own_frame_match(r: &Tensor, x: &Tensor, other: &Tensor) -> f64 {
    let per = |a: &Tensor, b: &Tensor| {
        (a - b)
            .square()
            .sum_dim_intlist([1i64, 2, 3].as_slice(), false, Kind::Float)
    };
    let own = per(r, x);
    let other = per(r, other);
    scalar(&own.lt_tensor(&other).to_kind(Kind::Float).mean(Kind::Float))
}

/// For each frame `t` of `frames`, another frame of its episode 5 steps
/// away (later if the episode has it, else earlier; itself in episodes
/// shorter than 6 frames).
fn episode_partners(ds: &Dataset, frames: &[usize]) -> Vec<usize> {
    let last = data::episode_last(ds);
    frames
        .iter()
        .map(|&t| {
            if t + 5 <= last[t] {
                t + 5
            } else {
                t.saturating_sub(5)
                    .max(ds.episode_starts[ds.episode[t] as usize] as usize)
            }
        })
        .collect()
}

/// Trains HTM's three networks on `ds`.
pub fn train_htm(ds: &Dataset, cfg: &HtmConfig, progress: Progress) -> Result<HtmTrained> {
    cfg.validate()?;
    data::check_dataset(ds)?;
    cfg.check_image_size(ds.meta.image_size)?;
    if let Some(n) = cfg.threads {
        tch::set_num_threads(n as i32);
    }
    let t0 = Instant::now();
    let size = ds.meta.image_size;
    let meta = HtmMeta {
        env: ds.meta.env.clone(),
        layout: ds.meta.layout.clone(),
        image_size: size,
        action_dim: ds.meta.action_dim,
        latent_dim: cfg.latent_dim,
        context: ds.meta.context_dim > 0,
        config: cfg.clone(),
        elast_version: crate::VERSION.to_string(),
    };
    torch_seed(cfg.seed, HtmStream::Init);
    let nets = HtmNets::new(&meta);
    let split = data::split(ds, cfg.val_fraction, &mut stream(cfg.seed, HtmStream::Init))?;
    let ctx = Contexts::new(ds)?;
    let mut stages = Vec::new();

    // 1. The CVAE.
    let cv = train_cvae(ds, cfg, &nets.cvae, &nets.cvae_vs, &split, &ctx, progress)?;
    stages.push(cv.report);

    // Reconstructions of every frame: what the energy model and the actor see.
    let recon = tch::no_grad(|| -> Result<Vec<u8>> {
        let mut out = Vec::with_capacity(ds.frames.len());
        let all: Vec<usize> = (0..ds.len()).collect();
        for idx in all.chunks(256) {
            let x = gather(&ds.frames, size, idx)?;
            let c = ctx.select(idx, false);
            out.extend(image_bytes(&nets.cvae.reconstruct(&x, c.as_ref()))?);
        }
        Ok(out)
    })?;

    // 2. The energy model, starting from the CVAE's encoder.
    copy_encoder(&nets.cvae_vs, &nets.energy_vs)?;
    let en = train_energy(
        ds,
        cfg,
        &nets.cvae,
        &nets.energy,
        &nets.energy_vs,
        &split,
        &ctx,
        &recon,
        progress,
    )?;
    stages.push(en.report);

    // 3. The actor on frozen energy latents of consecutive frames.
    let z_all = tch::no_grad(|| -> Result<Tensor> {
        let all: Vec<usize> = (0..ds.len()).collect();
        let mut out = Vec::new();
        for idx in all.chunks(256) {
            let x = gather(&recon, size, idx)?;
            let c = ctx.select(idx, false);
            out.push(nets.energy.embed(&x, c.as_ref(), false));
        }
        Ok(Tensor::cat(&out, 0))
    })?;
    let mut nets = nets;
    let (actor_report, actor_mse) = train_actor(
        ds,
        cfg,
        &mut nets.actor,
        &nets.actor_vs,
        &split,
        &z_all,
        progress,
    )?;
    stages.push(actor_report);

    let report = HtmReport {
        env: ds.meta.env.clone(),
        elast_version: crate::VERSION.to_string(),
        config: cfg.clone(),
        frames: ds.len(),
        episodes_train: split.train_episodes.len(),
        episodes_val: split.val_episodes.len(),
        stages,
        cvae_val_bce_initial: cv.bce_initial,
        cvae_val_bce: cv.bce,
        cvae_val_kl: cv.kl,
        cvae_val_bce_floor: cv.floor,
        energy_val_top1: en.top1,
        energy_chance_top1: en.chance,
        energy_val_pairwise: en.pairwise,
        actor_val_mse: actor_mse,
        cvae_images_per_second: cv.images_per_second,
        total_seconds: t0.elapsed().as_secs_f64(),
        peak_rss_mib: peak_rss_mib(),
    };
    Ok(HtmTrained {
        model: HtmModel::from_nets(meta, nets),
        report,
    })
}

/// Trains on `ds` and writes `out_dir/htm.safetensors` and
/// `htm-metrics.json` (each atomically). Returns the model and report.
pub fn train_htm_to_dir(
    ds: &Dataset,
    cfg: &HtmConfig,
    out_dir: &Path,
    progress: Progress,
) -> Result<HtmTrained> {
    create_dir(out_dir)?;
    let trained = train_htm(ds, cfg, progress)?;
    write_json(&out_dir.join(HTM_METRICS_FILE), &trained.report)?;
    // Last: a checkpoint on disk means the training finished.
    trained.model.save(out_dir.join(HTM_MODEL_FILE))?;
    Ok(trained)
}

struct CvaeOutcome {
    report: StageReport,
    bce_initial: f64,
    bce: f64,
    kl: f64,
    floor: f64,
    images_per_second: f64,
}

fn train_cvae(
    ds: &Dataset,
    cfg: &HtmConfig,
    cvae: &Cvae,
    vs: &VarStore,
    split: &data::Split,
    ctx: &Contexts,
    progress: Progress,
) -> Result<CvaeOutcome> {
    let size = ds.meta.image_size;
    let st = &cfg.cvae;
    torch_seed(cfg.seed, HtmStream::Cvae);
    let mut rng = stream(cfg.seed, HtmStream::Cvae);
    let mut order = episode_frames(ds, &split.train_episodes);
    let mut val = episode_frames(ds, &split.val_episodes);
    val.shuffle(&mut rng);
    val.truncate(1024);
    let val_other = episode_partners(ds, &val);
    let d = cfg.latent_dim as i64;
    let val_eps = Tensor::randn([val.len() as i64, d], (Kind::Float, Device::Cpu));
    let validate = || -> Result<Metrics> {
        let mut m = Mean::default();
        let mut weight = 0.0;
        let mut sums = [0.0f64; 4];
        for (k, idx) in val.chunks(256).enumerate() {
            let x = gather(&ds.frames, size, idx)?;
            let c = ctx.select(idx, false);
            let eps = val_eps.narrow(0, (k * 256) as i64, idx.len() as i64);
            let l = cvae.loss(&x, c.as_ref(), &eps, cfg.beta, false);
            let w = idx.len() as f64;
            sums[0] += w * scalar(&l.loss);
            sums[1] += w * scalar(&l.bce);
            sums[2] += w * scalar(&l.kl);
            let other = gather(&ds.frames, size, &val_other[k * 256..k * 256 + idx.len()])?;
            sums[3] += w * own_frame_match(&cvae.reconstruct(&x, c.as_ref()), &x, &other);
            weight += w;
        }
        m.add(&[
            ("loss", sums[0] / weight),
            ("bce", sums[1] / weight),
            ("kl", sums[2] / weight),
            ("own_match", sums[3] / weight),
        ]);
        Ok(m.finish())
    };
    // The mean training image (of up to 2048 frames) as the decoder's bias.
    {
        let mut some = order.clone();
        some.shuffle(&mut rng);
        some.truncate(2048);
        let mean = tch::no_grad(|| -> Result<Tensor> {
            let mut sum =
                Tensor::zeros([1, 3, size as i64, size as i64], (Kind::Float, Device::Cpu));
            for idx in some.chunks(256) {
                sum += gather(&ds.frames, size, idx)?.sum_dim_intlist(0, true, Kind::Float);
            }
            Ok(sum / some.len().max(1) as f64)
        })?;
        cvae.decoder.set_pixel_bias(&mean);
    }
    let initial = tch::no_grad(validate)?;
    let floor = {
        let x = gather(&ds.frames, size, &val)?;
        bce_floor(&x)
    };
    let b = st.batch_size.min(order.len());
    let steps = order.len() / b;
    // KL warm-up: 0 until the reconstructions show the agent (validation
    // own-frame match >= KL_HOLD_MATCH, checked after each epoch) or
    // `kl_hold_steps`, whichever first; then a linear ramp to `beta`.
    let step = Cell::new(0usize);
    let ramp_from: Cell<Option<usize>> = Cell::new(None);
    let beta_at = |s: usize| {
        let start = ramp_from
            .get()
            .map_or(cfg.kl_hold_steps, |r| r.min(cfg.kl_hold_steps));
        cfg.beta * (s.saturating_sub(start) as f64 / cfg.kl_warmup_steps.max(1) as f64).min(1.0)
    };
    let validate_cvae = || -> Result<Metrics> {
        let mut m = validate()?;
        if ramp_from.get().is_none() && m.get("own_match").is_some_and(|&v| v >= KL_HOLD_MATCH) {
            ramp_from.set(Some(step.get()));
        }
        let warming = beta_at(step.get()) < cfg.beta;
        m.insert("warmup".into(), if warming { 1.0 } else { 0.0 });
        Ok(m)
    };
    let report = run_stage(
        Stage::new("htm-cvae", st, steps, Restore::AllVariables),
        vs,
        progress,
        |opt, bar| {
            order.shuffle(&mut rng);
            let began = Instant::now();
            let mut m = train_batches(opt, bar, order.chunks_exact(b), |idx| {
                let x = gather(&ds.frames, size, idx)?;
                let c = ctx.select(idx, false);
                let eps = Tensor::randn([b as i64, d], (Kind::Float, Device::Cpu));
                step.set(step.get() + 1);
                let beta = beta_at(step.get());
                let l = cvae.loss(&x, c.as_ref(), &eps, beta, true);
                let m = vec![
                    ("loss", scalar(&l.loss)),
                    ("bce", scalar(&l.bce)),
                    ("kl", scalar(&l.kl)),
                    ("beta", beta),
                ];
                Ok((l.loss, m))
            })?;
            m.insert(
                "images_per_s".into(),
                (steps * b) as f64 / began.elapsed().as_secs_f64().max(1e-9),
            );
            Ok(m)
        },
        |_| validate_cvae(),
    )?;
    let best = report.best().cloned().unwrap_or_default();
    Ok(CvaeOutcome {
        bce_initial: initial.get("bce").copied().unwrap_or(f64::NAN),
        bce: best.get("bce").copied().unwrap_or(f64::NAN),
        kl: best.get("kl").copied().unwrap_or(f64::NAN),
        floor,
        images_per_second: median_train(&report, "images_per_s"),
        report,
    })
}

/// Copies the CVAE's encoder (weights and batch-norm statistics) into the
/// energy model's (the authors' `load_state_dict` of the shared encoder).
fn copy_encoder(cvae_vs: &VarStore, energy_vs: &VarStore) -> Result<()> {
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

struct EnergyOutcome {
    report: StageReport,
    top1: f64,
    chance: f64,
    pairwise: f64,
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
fn train_energy(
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
        Stage::new("htm-energy", st, steps, Restore::AllVariables),
        vs,
        progress,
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

fn train_actor(
    ds: &Dataset,
    cfg: &HtmConfig,
    actor: &mut crate::common::nets::MlpNet,
    vs: &VarStore,
    split: &data::Split,
    z_all: &Tensor,
    progress: Progress,
) -> Result<(StageReport, f64)> {
    let st = &cfg.actor;
    torch_seed(cfg.seed, HtmStream::Actor);
    let mut rng = stream(cfg.seed, HtmStream::Actor);
    let actions = data::actions(ds);
    let io = |idx: &[usize]| {
        let nxt: Vec<usize> = idx.iter().map(|t| t + 1).collect();
        let x = Tensor::cat(
            &[
                z_all.index_select(0, &data::index_tensor(idx)),
                z_all.index_select(0, &data::index_tensor(&nxt)),
            ],
            1,
        );
        (x, actions.index_select(0, &data::index_tensor(idx)))
    };
    let (x_tr, _) = io(&split.train);
    let (std, mean) = x_tr.std_mean_dim(0, true, false);
    actor.set_normalization(&mean, &std, None);
    let (vx, vy) = io(&split.val);
    let (mut order, b, steps) = batch_plan(&split.train, st.batch_size);
    let report = run_stage(
        Stage::new("htm-actor", st, steps, Restore::AllVariables),
        vs,
        progress,
        |opt, bar| {
            order.shuffle(&mut rng);
            train_batches(opt, bar, order.chunks_exact(b), |idx| {
                let (x, y) = io(idx);
                let loss = actor.forward1(&x).mse_loss(&y, tch::Reduction::Mean);
                let l = scalar(&loss);
                Ok((loss, vec![("loss", l)]))
            })
        },
        |_| {
            let loss = actor.forward1(&vx).mse_loss(&vy, tch::Reduction::Mean);
            Ok(metrics(&[("loss", scalar(&loss))]))
        },
    )?;
    actor.fold();
    let mse = report
        .best()
        .and_then(|m| m.get("loss").copied())
        .unwrap_or(f64::NAN);
    Ok((report, mse))
}
