//! The training pipeline of SPEC §3: context autoencoder (context envs),
//! encoder and forward model (Eq. 1), ensemble, density, policy, thresholds.

mod batches;
mod calibrate;
mod context;
mod density;
mod encoder;
mod ensemble;
pub(crate) mod policy;
mod report;

use std::time::Instant;

use elast_plan::ModelThresholds;
use elast_sim::dataset::Dataset;
use tch::Tensor;

pub use crate::common::memory::peak_rss_mib;
pub use crate::common::metrics::Metrics;
pub use crate::common::stage::{EpochRecord, StageReport};
pub use crate::elast::latents::encode_frames;
pub use context::train_context;
pub use encoder::infonce;
pub use report::{FinalMetrics, TrainReport, Trained};

use crate::common::data::{self, Split, SplitCounts};
use crate::common::nets::{ContextAe, Encoder, MlpNet, codes_to_vec, images_to_tensor};
use crate::cpc_bc;
use crate::elast::config::TrainConfig;
use crate::elast::latents::Latents;
use crate::elast::model::{LearnedModel, ModelMeta, TorchNets};
use crate::error::{LearnError, Result};
use crate::progress::Progress;

/// Trains every model of SPEC §3 on `ds`.
pub fn train(ds: &Dataset, cfg: &TrainConfig, progress: Progress) -> Result<Trained> {
    cfg.validate()?;
    data::prepare(ds, cfg.threads)?;
    let t0 = Instant::now();
    let meta = &ds.meta;
    let latent_dim = data::latent_width(cfg.latent_dim, meta)?;
    let split = data::elast_split(ds, cfg.val_fraction, cfg.seed)?;
    let mut stages = Vec::new();

    // Context autoencoder -> one code per context, then per frame.
    let (context_ae, codes) = if meta.context_dim > 0 {
        let (ae, codes, report) = train_context(ds, cfg, progress)?;
        stages.push(report);
        (Some(ae), Some(codes))
    } else {
        (None, None)
    };
    let dc = codes.as_ref().map_or(0, |c| c.size()[1] as usize);
    let frame_c = codes.as_ref().map(|c| data::frame_codes(c, ds));

    // Encoder and forward model (Eq. 1).
    let actions = data::actions(ds);
    let (encoder, forward, enc_report, enc_final) = encoder::train_encoder(
        ds,
        cfg,
        &split,
        latent_dim,
        dc,
        &actions,
        frame_c.as_ref(),
        progress,
    )?;
    let pairs_per_s = enc_report.median_train("pairs_per_s");
    stages.push(enc_report);

    let encoder_part = EncoderPart {
        encoder,
        forward,
        context_ae,
        codes,
        top1_nce_chance: enc_final,
        pairs_per_s,
    };
    train_heads(
        ds,
        cfg,
        &split,
        latent_dim,
        encoder_part,
        stages,
        t0,
        progress,
    )
}

/// What the small networks are trained on top of: a trained encoder and
/// forward model (and context autoencoder), with how the encoder fared.
struct EncoderPart {
    encoder: Encoder,
    forward: MlpNet,
    context_ae: Option<ContextAe>,
    codes: Option<Tensor>,
    top1_nce_chance: (f64, f64, f64),
    pairs_per_s: f64,
}

/// Retrain the networks that work on frozen latents (ensemble, density,
/// policy) and the thresholds, keeping `base`'s encoder, forward model and
/// context autoencoder. `ds` may be the dataset `base` was trained on or
/// another of the same env (its scenes are then coded by the kept context
/// autoencoder); `cfg`'s encoder settings are unused.
/// Minutes instead of the encoder's hours, for tuning the small networks.
pub fn retrain_heads(
    base: LearnedModel,
    ds: &Dataset,
    cfg: &TrainConfig,
    progress: Progress,
) -> Result<Trained> {
    cfg.validate()?;
    data::prepare(ds, cfg.threads)?;
    base.check_fits(&ds.meta)?;
    let t0 = Instant::now();
    let (meta, encoder, context_ae, nets, context_codes) = base.into_parts();
    // The kept networks (`h_f`, and the policy's shape with them) are read
    // back with the config's shared width and depth: a retraining that
    // changed those would write a checkpoint whose kept forward model no
    // longer loads. The ensemble's and density's own widths may change,
    // since both are retrained.
    let kept = &meta.config;
    for (field, was, asked) in [
        ("mlp_width", kept.mlp_width, cfg.mlp_width),
        ("mlp_layers", kept.mlp_layers, cfg.mlp_layers),
    ] {
        if was != asked {
            return Err(LearnError::Config(format!(
                "{field} = {asked}, but the reused checkpoint's networks have {field} = {was}: \
                 retraining on a kept encoder keeps its network shape (set {field} = {was})"
            )));
        }
    }
    // The checkpoint records the encoder and context autoencoder it keeps,
    // not the ones `cfg` would have trained (`cfg` may be another env's
    // preset, or lack the cable's encoder settings, `TrainConfig::for_env`).
    let cfg = &TrainConfig {
        encoder: kept.encoder.clone(),
        context: kept.context.clone(),
        ..cfg.clone()
    };
    let codes = if meta.context_dim > 0 {
        let ae = context_ae.as_ref().ok_or_else(|| {
            LearnError::Data("the checkpoint has context codes but no context autoencoder".into())
        })?;
        Some(dataset_codes(ae, ds, &context_codes, meta.context_dim)?)
    } else {
        None
    };
    let split = data::elast_split(ds, cfg.val_fraction, cfg.seed)?;
    let encoder_part = EncoderPart {
        encoder,
        forward: nets.forward,
        context_ae,
        codes,
        top1_nce_chance: (0.0, 0.0, 0.0),
        pairs_per_s: 0.0,
    };
    train_heads(
        ds,
        cfg,
        &split,
        meta.latent_dim,
        encoder_part,
        Vec::new(),
        t0,
        progress,
    )
}

/// The codes of `ds`'s contexts under the kept context autoencoder: the
/// checkpoint's own codes where `ds` holds the contexts it was trained on
/// (so that retraining on its own data reproduces it), else the scenes of
/// `ds` encoded afresh, as the agent encodes a new scene (a larger or
/// another dataset of the env).
fn dataset_codes(ae: &ContextAe, ds: &Dataset, kept: &[f32], dim: usize) -> Result<Tensor> {
    let size = ds.meta.image_size;
    let x = images_to_tensor(&ds.context_images, size, true)?;
    let fresh = tch::no_grad(|| ae.encode(&x)).detach();
    let n = fresh.size()[0];
    if kept.len() == n as usize * dim {
        let stored = Tensor::from_slice(kept).view([n, dim as i64]);
        let gap = (&stored - &fresh).abs().max().double_value(&[]);
        // The same scenes give the same codes up to the batch's rounding.
        if gap < 1e-3 {
            return Ok(stored);
        }
    }
    Ok(fresh)
}

#[allow(clippy::too_many_arguments)]
fn train_heads(
    ds: &Dataset,
    cfg: &TrainConfig,
    split: &Split,
    latent_dim: usize,
    part: EncoderPart,
    mut stages: Vec<StageReport>,
    t0: Instant,
    progress: Progress,
) -> Result<Trained> {
    let meta = &ds.meta;
    let (encoder, forward, codes) = (part.encoder, part.forward, part.codes);
    let (enc_final, pairs_per_s) = (part.top1_nce_chance, part.pairs_per_s);
    let dc = codes.as_ref().map_or(0, |c| c.size()[1] as usize);
    let frame_c = codes.as_ref().map(|c| data::frame_codes(c, ds));

    // Frozen latents for everything downstream.
    let lat = Latents::encode(&encoder, ds, frame_c.as_ref(), split)?;

    let (ensemble, ens_report) = ensemble::train_ensemble(cfg, &lat, progress)?;
    stages.push(ens_report);
    let (density, sigma, den_report) = density::train_density(cfg, &lat, progress)?;
    stages.push(den_report);
    let (policy, pol_report) = policy::train_policy(cfg, &lat, progress)?;
    stages.push(pol_report);
    // The CPC-BC baseline's goal policy (cpc_bc/train.rs).
    let (bc_policy, bc_report) = cpc_bc::train::train_bc_policy(cfg, &lat, progress)?;
    stages.push(bc_report);

    // Export to the planner's kernel and derive the thresholds with it, so
    // that they are exactly what the planner will compare against.
    let nets = TorchNets {
        forward,
        ensemble,
        density,
        policy,
    };
    let mut latent_model = nets.latent_model(ModelThresholds::new(0.0, 0.0, 1.0))?;
    let (thresholds, final_part) =
        calibrate::calibrate(&mut latent_model, cfg, &lat, codes.as_ref())?;
    latent_model.set_thresholds(thresholds);

    let model_meta = ModelMeta {
        env: meta.env.clone(),
        layout: meta.layout.clone(),
        latent_dim,
        action_dim: meta.action_dim,
        context_dim: dc,
        image_size: meta.image_size,
        frames_per_observation: meta.frames_per_observation,
        ensemble_size: cfg.ensemble.members,
        thresholds,
        noise_sigma: sigma,
        config: cfg.clone(),
        elast_version: crate::common::meta::VERSION.to_string(),
    };
    let context_codes = codes_to_vec(codes.as_ref())?;
    let mut model = LearnedModel::from_parts(
        model_meta,
        encoder,
        part.context_ae,
        nets,
        latent_model,
        context_codes,
    )?;
    model.set_goal_policy(bc_policy)?;
    let mut final_metrics = final_part;
    final_metrics.val_infonce_top1 = enc_final.0;
    final_metrics.val_infonce_loss = enc_final.1;
    final_metrics.chance_top1 = enc_final.2;
    let get = |name: &str, key: &str| {
        stages
            .iter()
            .find(|s| s.name == name)
            .and_then(|s| s.best())
            .and_then(|m| m.get(key))
            .copied()
            .unwrap_or(0.0)
    };
    final_metrics.val_density_nce_accuracy = get("density", "nce_acc");
    final_metrics.val_ensemble_mse = get("ensemble", "mean_mse");
    final_metrics.val_policy_mse = get("policy", "loss");
    final_metrics.val_bc_policy_mse = get(cpc_bc::train::STAGE, "loss");
    let report = TrainReport {
        env: meta.env.clone(),
        elast_version: crate::common::meta::VERSION.to_string(),
        config: cfg.clone(),
        data: SplitCounts::of(ds, split),
        latent_dim,
        context_dim: dc,
        thresholds,
        noise_sigma: sigma,
        stages,
        final_metrics,
        encoder_pairs_per_second: pairs_per_s,
        total_seconds: t0.elapsed().as_secs_f64(),
        peak_rss_mib: peak_rss_mib(),
    };
    Ok(Trained { model, report })
}
