//! HTM's training: the CVAE, then the energy model (its encoder initialised
//! from the CVAE's), then the actor on the energy model's latents. Each
//! stage is Adam with early stopping on its validation loss (the best
//! epoch's weights and batch-norm statistics are kept); the split into
//! training and validation trajectories is ELAST's (`data::split`).

use std::path::Path;
use std::time::Instant;

use elast_sim::dataset::Dataset;
use serde::{Deserialize, Serialize};
use tch::Tensor;

use super::config::HtmConfig;
use super::model::{HTM_METRICS_FILE, HTM_MODEL_FILE};
use super::model::{HtmMeta, HtmModel, HtmNets};
use super::nets::image_bytes;
use crate::common::data;
use crate::common::io::{create_dir, write_json};
use crate::common::memory::peak_rss_mib;
use crate::common::seed::{HtmStream, stream, torch_seed};
use crate::common::stage::StageReport;
use crate::error::Result;
use crate::progress::Progress;

mod actor;
mod cvae;
mod energy;
mod frames;

use actor::train_actor;
use cvae::train_cvae;
pub use cvae::{KL_HOLD_MATCH, own_frame_match};
use energy::{copy_encoder, train_energy};
use frames::{Contexts, gather};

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
        elast_version: crate::common::meta::VERSION.to_string(),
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
        elast_version: crate::common::meta::VERSION.to_string(),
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
