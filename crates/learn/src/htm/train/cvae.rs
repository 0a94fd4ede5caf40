//! HTM's CVAE: KL warm-up held until the reconstructions show the agent.

use std::cell::Cell;
use std::time::Instant;

use elast_sim::dataset::Dataset;
use rand::seq::SliceRandom;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use super::frames::{Contexts, episode_frames, episode_partners, gather};
use crate::common::data;
use crate::common::metrics::{Mean, Metrics, scalar};
use crate::common::seed::{HtmStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, run_shuffled, train_batches};
use crate::error::Result;
use crate::htm::config::HtmConfig;
use crate::htm::nets::Cvae;
use crate::progress::Progress;

/// The KL warm-up's hold ends once this fraction of validation
/// reconstructions is nearer its own frame than another ([`own_frame_match`]).
pub const KL_HOLD_MATCH: f64 = 0.9;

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

pub(super) struct CvaeOutcome {
    pub report: StageReport,
    pub bce_initial: f64,
    pub bce: f64,
    pub kl: f64,
    pub floor: f64,
    pub images_per_second: f64,
}

pub(super) fn train_cvae(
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
    let report = run_shuffled(
        Stage::new("htm-cvae", st, steps, Restore::AllVariables, vs, progress),
        (&mut order, &mut rng),
        |opt, bar, order, _| {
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
        images_per_second: report.median_train("images_per_s"),
        report,
    })
}
