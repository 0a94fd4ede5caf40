//! The training pipeline of SPEC §3: context autoencoder (context envs),
//! encoder and forward model (Eq. 1), ensemble, density, policy, thresholds.

use std::collections::BTreeMap;
use std::time::Instant;

use elast_plan::{LatentModel, MlpLatentModel, ModelThresholds, percentile};
use elast_sim::dataset::Dataset;
use indicatif::ProgressBar;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::{self, OptimizerConfig, VarStore};
use tch::{Device, Kind, Tensor};

use crate::config::{Precision, StageConfig, TrainConfig};
use crate::data::{self, Split};
use crate::error::{LearnError, Result};
use crate::model::{LearnedModel, ModelMeta, TorchNets};
use crate::nets::{ContextAe, Encoder, MlpNet, OutAct, images_to_tensor, tensor_to_vec};
use crate::progress::Progress;
use crate::stats;

mod bc;
pub use bc::add_goal_policy;
pub(crate) use bc::{VisualOutcome, train_visual, visual_split_rng};

/// Metric name -> value for one epoch of one split.
pub type Metrics = BTreeMap<String, f64>;

/// One epoch of one network.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 1-based epoch.
    pub epoch: usize,
    /// Training-split means over the epoch's batches (`loss` and others).
    pub train: Metrics,
    /// Validation metrics after the epoch.
    pub val: Metrics,
    /// Wall time of the epoch (training and validation).
    pub seconds: f64,
}

/// The training of one network.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageReport {
    /// `context_ae`, `encoder`, `ensemble`, `density` or `policy`.
    pub name: String,
    /// Every epoch run.
    pub epochs: Vec<EpochRecord>,
    /// The epoch whose weights were kept (lowest validation loss).
    pub best_epoch: usize,
    /// Stopped by early stopping rather than by `max_epochs`.
    pub stopped_early: bool,
    /// Wall time of the stage.
    pub seconds: f64,
}

impl StageReport {
    /// Validation metrics of the kept epoch.
    pub fn best(&self) -> Option<&Metrics> {
        self.epochs
            .iter()
            .find(|e| e.epoch == self.best_epoch)
            .map(|e| &e.val)
    }
}

/// Validation numbers of the final models.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct FinalMetrics {
    /// InfoNCE top-1 accuracy on validation batches (chance: `chance_top1`).
    pub val_infonce_top1: f64,
    /// `1 / batch` of those batches.
    pub chance_top1: f64,
    /// InfoNCE loss on validation batches (collapse: `ln(batch)`).
    pub val_infonce_loss: f64,
    /// NCE accuracy of the density on validation data vs noise.
    pub val_density_nce_accuracy: f64,
    /// AUC of `psi` for validation transitions against shuffled pairs.
    pub val_density_auc_shuffled: f64,
    /// MSE (squared latent distance) of the ensemble mean on validation.
    pub val_ensemble_mse: f64,
    /// Mean uncertainty on validation transitions.
    pub val_ensemble_uncertainty: f64,
    /// MSE of the policy's actions on validation.
    pub val_policy_mse: f64,
    /// MSE of the CPC-BC goal policy's actions on validation (hindsight goals).
    #[serde(default)]
    pub val_bc_policy_mse: f64,
}

/// What `train` did, for `metrics.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainReport {
    /// The env of the dataset.
    pub env: String,
    /// elast version.
    pub elast_version: String,
    /// The configuration used.
    pub config: TrainConfig,
    /// Frames in the dataset.
    pub frames: usize,
    /// Training / validation trajectories.
    pub episodes_train: usize,
    /// Validation trajectories.
    pub episodes_val: usize,
    /// Training transitions.
    pub transitions_train: usize,
    /// Validation transitions.
    pub transitions_val: usize,
    /// Latent width.
    pub latent_dim: usize,
    /// Context width (0 without context).
    pub context_dim: usize,
    /// Thresholds and radii derived from the data.
    pub thresholds: ModelThresholds,
    /// Per-dimension std of the density's noise.
    pub noise_sigma: f64,
    /// Every network's training.
    pub stages: Vec<StageReport>,
    /// Final validation numbers.
    pub final_metrics: FinalMetrics,
    /// Median encoder training throughput over epochs (image pairs/s).
    pub encoder_pairs_per_second: f64,
    /// Wall time of the whole training.
    pub total_seconds: f64,
    /// Peak resident memory of the process so far (MiB; 0 where unknown).
    pub peak_rss_mib: f64,
}

/// A trained model and how it was made.
#[derive(Debug)]
pub struct Trained {
    /// The model (encoder in libtorch, the rest exported to the kernel).
    pub model: LearnedModel,
    /// The report.
    pub report: TrainReport,
}

/// Peak resident set size of this process in MiB (Linux; 0 elsewhere).
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

fn seed_stream(seed: u64, stage: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stage);
    rng
}

fn torch_seed(seed: u64, stage: u64) {
    tch::manual_seed((seed.wrapping_mul(1000).wrapping_add(stage) & 0x7fff_ffff_ffff) as i64);
}

fn scalar(t: &Tensor) -> f64 {
    t.double_value(&[])
}

fn fmt_metrics(m: &Metrics) -> String {
    m.iter()
        .map(|(k, v)| format!("{k} {v:.4}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Runs epochs with early stopping on the validation `loss`; keeps the best
/// epoch's parameters.
#[allow(clippy::too_many_arguments)]
fn run_stage(
    name: &str,
    cfg: &StageConfig,
    steps_per_epoch: usize,
    vs: &VarStore,
    progress: Progress,
    mut train_epoch: impl FnMut(&mut nn::Optimizer, &ProgressBar) -> Result<Metrics>,
    mut validate: impl FnMut(usize) -> Result<Metrics>,
) -> Result<StageReport> {
    let t0 = Instant::now();
    let mut opt = nn::Adam::default().build(vs, cfg.lr)?;
    let params = vs.trainable_variables();
    let max_epochs = cfg.epochs(steps_per_epoch);
    let bar = progress.bar(name, (max_epochs * steps_per_epoch) as u64);
    let mut best: Option<(f64, usize, Vec<Tensor>)> = None;
    let mut epochs = Vec::new();
    let mut stopped_early = false;
    for epoch in 1..=max_epochs {
        let te = Instant::now();
        bar.set_message(format!("epoch {epoch}/{max_epochs}"));
        let train = train_epoch(&mut opt, &bar)?;
        let val = tch::no_grad(|| validate(epoch))?;
        let loss = val.get("loss").copied().unwrap_or(f64::INFINITY);
        if !loss.is_finite() {
            return Err(LearnError::Data(format!(
                "{name}: validation loss became {loss} in epoch {epoch} (diverged)"
            )));
        }
        let improved = best.as_ref().is_none_or(|(b, _, _)| loss < *b);
        if improved {
            let snap = tch::no_grad(|| params.iter().map(|p| p.detach().copy()).collect());
            best = Some((loss, epoch, snap));
        }
        let seconds = te.elapsed().as_secs_f64();
        progress.line(
            &bar,
            &format!(
                "{name:>10} epoch {epoch:>3}/{}  train: {} | val: {}{}  ({seconds:.1} s)",
                max_epochs,
                fmt_metrics(&train),
                fmt_metrics(&val),
                if improved { " *" } else { "" }
            ),
        );
        epochs.push(EpochRecord {
            epoch,
            train,
            val,
            seconds,
        });
        let best_epoch = best.as_ref().map_or(epoch, |b| b.1);
        if epoch - best_epoch >= cfg.patience && epoch < max_epochs {
            stopped_early = true;
            break;
        }
    }
    bar.finish_and_clear();
    let (_, best_epoch, snap) =
        best.ok_or_else(|| LearnError::Data(format!("{name}: no epoch ran")))?;
    tch::no_grad(|| {
        for (p, s) in params.iter().zip(&snap) {
            p.shallow_clone().copy_(s);
        }
    });
    Ok(StageReport {
        name: name.to_string(),
        epochs,
        best_epoch,
        stopped_early,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Batches of `b` from `order` (the remainder is dropped, unless it is all
/// there is), so that every InfoNCE batch has the same chance level.
fn batches(order: &[usize], b: usize) -> Vec<&[usize]> {
    if order.len() <= b {
        return vec![order];
    }
    order.chunks_exact(b).collect()
}

/// Mean of each metric over batches.
#[derive(Default)]
struct Mean {
    sums: BTreeMap<String, f64>,
    n: f64,
}

impl Mean {
    fn add(&mut self, items: &[(&str, f64)]) {
        for (k, v) in items {
            *self.sums.entry((*k).to_string()).or_default() += v;
        }
        self.n += 1.0;
    }
    fn finish(self) -> Metrics {
        let n = self.n.max(1.0);
        self.sums.into_iter().map(|(k, v)| (k, v / n)).collect()
    }
}

/// InfoNCE of Eq. 1 with critic `exp(-||pred_i - target_j||^2)`, the other
/// targets of the batch as negatives; returns (loss, top-1 accuracy).
pub fn infonce(pred: &Tensor, target: &Tensor) -> (Tensor, Tensor) {
    let b = pred.size()[0];
    let logits = -(pred.unsqueeze(1) - target.unsqueeze(0))
        .square()
        .sum_dim_intlist(-1, false, Kind::Float);
    let labels = Tensor::arange(b, (Kind::Int64, Device::Cpu));
    let loss = logits.cross_entropy_for_logits(&labels);
    let top1 = logits
        .argmax(-1, false)
        .eq_tensor(&labels)
        .to_kind(Kind::Float)
        .mean(Kind::Float);
    (loss, top1)
}

/// The encoder stage's inputs.
struct EncoderData<'a> {
    ds: &'a Dataset,
    actions: Tensor,
    /// `[T, dc]` context code of every frame.
    frame_c: Option<Tensor>,
    precision: Precision,
    mse_weight: f64,
}

impl EncoderData<'_> {
    /// Loss, InfoNCE, MSE and top-1 of one batch of transitions.
    fn batch(
        &self,
        enc: &Encoder,
        hf: &MlpNet,
        idx: &[usize],
    ) -> Result<(Tensor, Tensor, Tensor, Tensor)> {
        let b = idx.len() as i64;
        let mut all = idx.to_vec();
        all.extend(idx.iter().map(|t| t + 1));
        // Channels-last (the dataset's own NHWC layout) is what oneDNN's
        // convolutions are fastest on, in f32 too: 930 against 730 pairs/s
        // for NCHW on the 2-core development machine.
        let x = data::frames(self.ds, &all, false)?;
        let c = self
            .frame_c
            .as_ref()
            .map(|fc| fc.index_select(0, &data::index_tensor(&all)));
        let z = enc.forward(&x, c.as_ref(), self.precision);
        let (z0, z1) = (z.narrow(0, 0, b), z.narrow(0, b, b));
        let a = self.actions.index_select(0, &data::index_tensor(idx));
        let mut parts = vec![z0.shallow_clone(), a];
        if let Some(c) = &c {
            parts.push(c.narrow(0, 0, b));
        }
        let pred = &z0 + hf.forward1(&Tensor::cat(&parts, 1));
        let (nce, top1) = infonce(&pred, &z1);
        // Eq. 1's squared error, as a squared norm (the critic's scale).
        let mse = (&pred - &z1)
            .square()
            .sum_dim_intlist(-1, false, Kind::Float)
            .mean(Kind::Float);
        let loss = &nce + &mse * self.mse_weight;
        Ok((loss, nce, mse, top1))
    }
}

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

/// Trains every model of SPEC §3 on `ds`.
pub fn train(ds: &Dataset, cfg: &TrainConfig, progress: Progress) -> Result<Trained> {
    cfg.validate()?;
    data::check_dataset(ds)?;
    if let Some(n) = cfg.threads {
        tch::set_num_threads(n as i32);
    }
    let t0 = Instant::now();
    let meta = &ds.meta;
    let latent_dim = match cfg.latent_dim {
        Some(d) => d,
        None => crate::model::env_for(meta)?.latent_dim(),
    };
    let split = data::split(ds, cfg.val_fraction, &mut seed_stream(cfg.seed, 0))?;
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
    let frame_c = codes
        .as_ref()
        .map(|c| c.index_select(0, &data::context_ids(ds)));

    // Encoder and forward model (Eq. 1).
    let actions = data::actions(ds);
    let (encoder, forward, enc_report, enc_final) = train_encoder(
        ds,
        cfg,
        &split,
        latent_dim,
        dc,
        &actions,
        frame_c.as_ref(),
        progress,
    )?;
    let pairs_per_s = stats::median(
        &enc_report
            .epochs
            .iter()
            .filter_map(|e| e.train.get("pairs_per_s").copied())
            .collect::<Vec<_>>(),
    );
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
/// context autoencoder. `ds` must be the dataset `base` was trained on (or
/// one of the same env and contexts); `cfg`'s encoder settings are unused.
/// Minutes instead of the encoder's hours, for tuning the small networks.
pub fn retrain_heads(
    base: LearnedModel,
    ds: &Dataset,
    cfg: &TrainConfig,
    progress: Progress,
) -> Result<Trained> {
    cfg.validate()?;
    data::check_dataset(ds)?;
    base.check_fits(&ds.meta)?;
    if let Some(n) = cfg.threads {
        tch::set_num_threads(n as i32);
    }
    let t0 = Instant::now();
    let (meta, encoder, context_ae, nets, context_codes) = base.into_parts();
    let codes = if meta.context_dim > 0 {
        let n_ctx = context_codes
            .len()
            .checked_div(meta.context_dim)
            .unwrap_or(0);
        let want = ds
            .contexts
            .len()
            .checked_div(ds.meta.context_dim)
            .unwrap_or(0);
        if n_ctx != want {
            return Err(LearnError::Data(format!(
                "the model holds codes of {n_ctx} contexts but the dataset has {want}: \
                 retrain the heads on the dataset the model was trained on"
            )));
        }
        Some(Tensor::from_slice(&context_codes).view([n_ctx as i64, meta.context_dim as i64]))
    } else {
        None
    };
    let split = data::split(ds, cfg.val_fraction, &mut seed_stream(cfg.seed, 0))?;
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
    let EncoderPart {
        encoder,
        forward,
        context_ae,
        codes,
        top1_nce_chance: enc_final,
        pairs_per_s,
    } = part;
    let dc = codes.as_ref().map_or(0, |c| c.size()[1] as usize);
    let frame_c = codes
        .as_ref()
        .map(|c| c.index_select(0, &data::context_ids(ds)));
    let actions = data::actions(ds);

    // Frozen latents for everything downstream.
    let z_all = encode_frames(&encoder, ds, frame_c.as_ref())?;
    let lat = Latents::new(ds, &z_all, &actions, frame_c.as_ref(), split);

    let (ensemble, ens_report) = train_ensemble(cfg, &lat, progress)?;
    stages.push(ens_report);
    let (density, sigma, den_report) = train_density(cfg, &lat, progress)?;
    stages.push(den_report);
    let (policy, pol_report) = train_policy(cfg, &lat, progress)?;
    stages.push(pol_report);
    // The CPC-BC baseline's goal policy (train/bc.rs).
    let (bc_policy, bc_report) = bc::train_bc_policy(cfg, &lat, progress)?;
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
    let (thresholds, final_part) = calibrate(&mut latent_model, cfg, &lat, codes.as_ref())?;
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
        elast_version: crate::VERSION.to_string(),
    };
    let context_codes = codes
        .as_ref()
        .map(tensor_to_vec)
        .transpose()?
        .unwrap_or_default();
    let mut model = LearnedModel::from_parts(
        model_meta,
        encoder,
        context_ae,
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
    final_metrics.val_bc_policy_mse = get(bc::STAGE, "loss");
    let report = TrainReport {
        env: meta.env.clone(),
        elast_version: crate::VERSION.to_string(),
        config: cfg.clone(),
        frames: ds.len(),
        episodes_train: split.train_episodes.len(),
        episodes_val: split.val_episodes.len(),
        transitions_train: split.train.len(),
        transitions_val: split.val.len(),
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

/// Scene images for the context autoencoder: the dataset's, plus freshly
/// rendered scenes of newly drawn contexts where the env can be rebuilt.
fn context_images(ds: &Dataset, cfg: &TrainConfig) -> Result<Vec<u8>> {
    let mut images = ds.context_images.clone();
    if cfg.context.extra_scenes == 0 {
        return Ok(images);
    }
    let Ok(mut env) = crate::model::env_for(&ds.meta) else {
        return Ok(images);
    };
    let px = ds.meta.image_size * ds.meta.image_size * 3;
    let mut buf = vec![0u8; px];
    // A stream of its own, so that the scenes never repeat the dataset's
    // contexts' draws (the dataset seeds its own streams).
    let mut rng = seed_stream(cfg.seed ^ 0x005e_ed5c_eee5_u64, 7);
    for _ in 0..cfg.context.extra_scenes {
        env.sample_context(&mut rng);
        env.render_scene(&mut buf)?;
        images.extend_from_slice(&buf);
    }
    Ok(images)
}

/// Trains the context autoencoder on the dataset's scene images (plus
/// `cfg.context.extra_scenes` freshly rendered ones); returns it with the
/// codes of the dataset's contexts (`[C, dim]`).
pub fn train_context(
    ds: &Dataset,
    cfg: &TrainConfig,
    progress: Progress,
) -> Result<(ContextAe, Tensor, StageReport)> {
    let size = ds.meta.image_size;
    let images = context_images(ds, cfg)?;
    let x_all = images_to_tensor(&images, size, true)?;
    let n = x_all.size()[0] as usize;
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = seed_stream(cfg.seed, 1);
    order.shuffle(&mut rng);
    let n_val = (n / 10).max(1).min(n.saturating_sub(1));
    if n < 2 {
        return Err(LearnError::Data(
            "the context autoencoder needs at least 2 scene images".into(),
        ));
    }
    let val_idx = data::index_tensor(&order[..n_val]);
    let mut train_idx: Vec<usize> = order[n_val..].to_vec();
    torch_seed(cfg.seed, 1);
    let vs = VarStore::new(Device::Cpu);
    let mut ae = ContextAe::new(&(vs.root() / "context_ae"), size, cfg.context.dim)?;
    let x_train = x_all.index_select(0, &data::index_tensor(&train_idx));
    ae.set_mean(&x_train);
    ae.spread_codes(&x_train.narrow(0, 0, x_train.size()[0].min(512)));
    drop(x_train);
    let st = &cfg.context.stage;
    let steps = batches(&train_idx, st.batch_size).len();
    let x_val = x_all.index_select(0, &val_idx);
    let report = run_stage(
        "context_ae",
        st,
        steps,
        &vs,
        progress,
        |opt, bar| {
            train_idx.shuffle(&mut rng);
            let mut mean = Mean::default();
            for b in batches(&train_idx, st.batch_size) {
                let x = x_all.index_select(0, &data::index_tensor(b));
                let loss = ae.reconstruction_loss(&x);
                opt.backward_step(&loss);
                mean.add(&[("loss", scalar(&loss))]);
                bar.inc(1);
            }
            Ok(mean.finish())
        },
        |_| {
            let loss = ae.reconstruction_loss(&x_val);
            Ok(Metrics::from([("loss".to_string(), scalar(&loss))]))
        },
    )?;
    let px = size * size * 3;
    let n_ctx = ds.context_images.len() / px;
    let codes = tch::no_grad(|| ae.encode(&x_all.narrow(0, 0, n_ctx as i64)));
    Ok((ae, codes.detach(), report))
}

/// Encoder, forward model, report, and (top-1, InfoNCE, chance) on validation.
type EncoderOutcome = (Encoder, MlpNet, StageReport, (f64, f64, f64));

#[allow(clippy::too_many_arguments)]
fn train_encoder(
    ds: &Dataset,
    cfg: &TrainConfig,
    split: &Split,
    latent_dim: usize,
    dc: usize,
    actions: &Tensor,
    frame_c: Option<&Tensor>,
    progress: Progress,
) -> Result<EncoderOutcome> {
    let ec = &cfg.encoder;
    let st = &ec.stage;
    torch_seed(cfg.seed, 2);
    let vs = VarStore::new(Device::Cpu);
    let enc = Encoder::new(&(vs.root() / "encoder"), ds.meta.image_size, latent_dim, dc)?;
    let hf = MlpNet::new(
        &(vs.root() / "forward"),
        1,
        &mlp_dims(cfg, latent_dim + ds.meta.action_dim + dc, latent_dim),
        OutAct::Identity,
    );
    let mut enc = enc;
    let mut hf = hf;
    // h_f starts as "no change" (pred = z_t): consecutive frames are near
    // each other in any encoder, so the positives are right from the start.
    hf.scale_last_layer(0.0);
    {
        let mut probe = split.train.clone();
        probe.shuffle(&mut seed_stream(cfg.seed, 21));
        probe.truncate(256);
        let x = data::frames(ds, &probe, true)?;
        let c = frame_c.map(|fc| fc.index_select(0, &data::index_tensor(&probe)));
        enc.spread_latents(&x, c.as_ref());
    }
    let ed = EncoderData {
        ds,
        actions: actions.shallow_clone(),
        frame_c: frame_c.map(Tensor::shallow_clone),
        precision: ec.precision,
        mse_weight: ec.mse_weight,
    };
    let mut rng = seed_stream(cfg.seed, 2);
    let mut order = split.train.clone();
    let mut val_order = split.val.clone();
    val_order.shuffle(&mut seed_stream(cfg.seed, 20));
    let steps = batches(&order, st.batch_size).len();
    let val_batch = st.batch_size.min(val_order.len());
    let mut last_val = (0.0, 0.0);
    let report = run_stage(
        "encoder",
        st,
        steps,
        &vs,
        progress,
        |opt, bar| {
            order.shuffle(&mut rng);
            let mut mean = Mean::default();
            let t = Instant::now();
            let mut pairs = 0usize;
            for b in batches(&order, st.batch_size) {
                let (loss, nce, mse, top1) = ed.batch(&enc, &hf, b)?;
                opt.backward_step(&loss);
                pairs += b.len();
                mean.add(&[
                    ("loss", scalar(&loss)),
                    ("infonce", scalar(&nce)),
                    ("mse", scalar(&mse)),
                    ("top1", scalar(&top1)),
                ]);
                bar.inc(1);
            }
            let mut m = mean.finish();
            m.insert(
                "pairs_per_s".into(),
                pairs as f64 / t.elapsed().as_secs_f64(),
            );
            Ok(m)
        },
        |epoch| {
            let mut mean = Mean::default();
            for b in batches(&val_order, val_batch) {
                let (loss, nce, mse, top1) = ed.batch(&enc, &hf, b)?;
                mean.add(&[
                    ("loss", scalar(&loss)),
                    ("infonce", scalar(&nce)),
                    ("mse", scalar(&mse)),
                    ("top1", scalar(&top1)),
                ]);
            }
            let m = mean.finish();
            let (nce, top1) = (m["infonce"], m["top1"]);
            last_val = (top1, nce);
            check_collapse(epoch, nce, top1, val_batch)?;
            Ok(m)
        },
    )?;
    // The kept epoch's numbers (the last validation may be a later epoch).
    let best = report.best().cloned().unwrap_or_default();
    let top1 = best.get("top1").copied().unwrap_or(last_val.0);
    let nce = best.get("infonce").copied().unwrap_or(last_val.1);
    check_collapse(usize::MAX, nce, top1, val_batch)?;
    Ok((enc, hf, report, (top1, nce, 1.0 / val_batch as f64)))
}

/// The collapsed solution maps every image to one point: InfoNCE then sits
/// at `ln B` and top-1 at chance `1 / B`. Give it two epochs to leave that
/// plateau; after that, or at the end, fail loudly.
fn check_collapse(epoch: usize, nce: f64, top1: f64, batch: usize) -> Result<()> {
    let b = batch as f64;
    let chance = 1.0 / b;
    if epoch >= 2 && nce > 0.97 * b.ln() && top1 < 2.0 * chance {
        return Err(LearnError::Collapsed(format!(
            "after epoch {} the validation InfoNCE loss is {nce:.4} (ln B = {:.4}) and the \
             top-1 accuracy {top1:.4} (chance {chance:.4}): every image maps to about the \
             same latent. Try another seed, a lower learning rate or a lower mse_weight.",
            if epoch == usize::MAX {
                "the last".to_string()
            } else {
                epoch.to_string()
            },
            b.ln()
        )));
    }
    Ok(())
}

fn mlp_dims(cfg: &TrainConfig, din: usize, dout: usize) -> Vec<usize> {
    let mut v = vec![din];
    v.extend(std::iter::repeat_n(cfg.mlp_width, cfg.mlp_layers));
    v.push(dout);
    v
}

/// Frozen latents and what the small networks train on.
struct Latents {
    /// `[T, d]`.
    z: Tensor,
    /// `[T, dA]`.
    a: Tensor,
    /// `[T, dc]` (width 0 without context).
    c: Tensor,
    d: usize,
    dc: usize,
    train: Vec<usize>,
    val: Vec<usize>,
    /// Mean and std of `z` over training frames.
    z_mean: Tensor,
    z_std: Tensor,
    c_mean: Tensor,
    c_std: Tensor,
    /// Last frame of each frame's episode.
    last: Vec<usize>,
    /// Context index of each frame.
    ctx: Vec<usize>,
}

impl Latents {
    fn new(ds: &Dataset, z: &Tensor, a: &Tensor, c: Option<&Tensor>, split: &Split) -> Self {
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

    fn rows(&self, t: &Tensor, idx: &[usize]) -> Tensor {
        t.index_select(0, &data::index_tensor(idx))
    }

    /// `[z_t, a_t, c_t]` and `z_{t+1} - z_t` for transitions `idx`.
    fn forward_io(&self, idx: &[usize]) -> (Tensor, Tensor) {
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

    fn mean_step(&self) -> f64 {
        let (_, dz) = self.forward_io(&self.train);
        dz.square()
            .sum_dim_intlist(-1, false, Kind::Float)
            .sqrt()
            .mean(Kind::Float)
            .double_value(&[])
    }
}

fn train_ensemble(
    cfg: &TrainConfig,
    lat: &Latents,
    progress: Progress,
) -> Result<(MlpNet, StageReport)> {
    let ec = &cfg.ensemble;
    let st = &ec.stage;
    let k = ec.members;
    torch_seed(cfg.seed, 3);
    let mut rng = seed_stream(cfg.seed, 3);
    let (d, da, dc) = (lat.d, lat.a.size()[1] as usize, lat.dc);
    let vs = VarStore::new(Device::Cpu);
    let mut net = MlpNet::new(
        &(vs.root() / "ensemble"),
        k,
        &mlp_dims(cfg, d + da + dc, d),
        OutAct::Identity,
    );
    let (x_tr, y_tr) = lat.forward_io(&lat.train);
    let (x_val, y_val) = lat.forward_io(&lat.val);
    // Latents are standardised; actions (already in [-1, 1]) and context
    // codes (tanh) only centred, so that a context dimension that hardly
    // varies is not blown up.
    let da_zeros = Tensor::zeros([da as i64], (Kind::Float, Device::Cpu));
    let in_mean = Tensor::cat(&[&lat.z_mean, &da_zeros, &lat.c_mean], 0);
    let in_std = Tensor::cat(
        &[&lat.z_std, &da_zeros.ones_like(), &lat.c_std.ones_like()],
        0,
    );
    let (out_std, out_mean) = y_tr.std_mean_dim(0, true, false);
    net.set_normalization(
        &in_mean,
        &in_std,
        Some((&out_mean, &out_std.clamp_min(1e-6))),
    );
    let n = lat.train.len();
    // Member m trains on its own bootstrap resample (indices into x_tr).
    let mut member_idx: Vec<Vec<usize>> = (0..k)
        .map(|_| {
            if ec.bootstrap {
                (0..n).map(|_| rng.random_range(0..n)).collect()
            } else {
                (0..n).collect()
            }
        })
        .collect();
    let b = st.batch_size.min(n);
    let steps = n / b;
    let report = run_stage(
        "ensemble",
        st,
        steps,
        &vs,
        progress,
        |opt, bar| {
            for m in &mut member_idx {
                m.shuffle(&mut rng);
            }
            let mut mean = Mean::default();
            for s in 0..steps {
                let idx: Vec<usize> = member_idx
                    .iter()
                    .flat_map(|m| m[s * b..(s + 1) * b].iter().copied())
                    .collect();
                let it = data::index_tensor(&idx);
                let x = x_tr.index_select(0, &it).view([k as i64, b as i64, -1]);
                let y = y_tr.index_select(0, &it).view([k as i64, b as i64, -1]);
                // Squared latent distance per row, mean over rows, summed over
                // members: each member's gradient is its own.
                let per = (net.forward(&x) - y)
                    .square()
                    .sum_dim_intlist(-1, false, Kind::Float);
                let loss = per.mean(Kind::Float) * k as f64;
                opt.backward_step(&loss);
                mean.add(&[("loss", scalar(&loss) / k as f64)]);
                bar.inc(1);
            }
            Ok(mean.finish())
        },
        |_| {
            let out = net.forward_shared(&x_val);
            let member = (&out - y_val.unsqueeze(0))
                .square()
                .sum_dim_intlist(-1, false, Kind::Float)
                .mean(Kind::Float);
            let ens = (out.mean_dim(0, false, Kind::Float) - &y_val)
                .square()
                .sum_dim_intlist(-1, false, Kind::Float)
                .mean(Kind::Float);
            let unc = out.var_dim(0, false, false).mean(Kind::Float);
            Ok(Metrics::from([
                ("loss".to_string(), scalar(&member)),
                ("mean_mse".to_string(), scalar(&ens)),
                ("uncertainty".to_string(), scalar(&unc)),
            ]))
        },
    )?;
    net.fold();
    Ok((net, report))
}

/// Per-dimension noise std of the density's NCE.
fn noise_sigma(cfg: &TrainConfig, r_neigh: f64, d: usize) -> f64 {
    cfg.density.noise_scale * r_neigh / (d as f64).sqrt()
}

/// NCE of `psi` against `N(z_t, sigma^2 I)`: returns (loss, accuracy).
fn nce_loss(
    net: &MlpNet,
    z: &Tensor,
    z1: &Tensor,
    c: &Tensor,
    noise: &Tensor,
    sigma: f64,
) -> (Tensor, Tensor) {
    let (b, nu, d) = {
        let s = noise.size();
        (s[0], s[1], s[2])
    };
    let dc = c.size()[1];
    let log_nu = (nu as f64).ln();
    let norm = 0.5 * d as f64 * (2.0 * std::f64::consts::PI * sigma * sigma).ln();
    let log_pn = |x: &Tensor, z0: &Tensor| {
        -(x - z0).square().sum_dim_intlist(-1, false, Kind::Float) / (2.0 * sigma * sigma) - norm
    };
    let zn = z.unsqueeze(1) + noise * sigma; // [B, nu, d]
    let data_in = Tensor::cat(
        &[z.shallow_clone(), z1.shallow_clone(), c.shallow_clone()],
        1,
    );
    let zr = z.unsqueeze(1).expand([b, nu, d], false);
    let cr = c.unsqueeze(1).expand([b, nu, dc], false);
    let noise_in = Tensor::cat(&[zr.shallow_clone(), zn.shallow_clone(), cr], 2).view([b * nu, -1]);
    let psi_d = net.forward1(&data_in).squeeze_dim(-1);
    let psi_n = net.forward1(&noise_in).squeeze_dim(-1).view([b, nu]);
    let g_d = psi_d - log_nu - log_pn(z1, z);
    let g_n = psi_n - log_nu - log_pn(&zn, &zr);
    let loss = (-&g_d).softplus().mean(Kind::Float)
        + g_n
            .softplus()
            .sum_dim_intlist(-1, false, Kind::Float)
            .mean(Kind::Float);
    let acc = (g_d.gt(0.0).to_kind(Kind::Float).mean(Kind::Float)
        + g_n.lt(0.0).to_kind(Kind::Float).mean(Kind::Float))
        * 0.5;
    (loss, acc)
}

fn train_density(
    cfg: &TrainConfig,
    lat: &Latents,
    progress: Progress,
) -> Result<(MlpNet, f64, StageReport)> {
    let dcfg = &cfg.density;
    let st = &dcfg.stage;
    torch_seed(cfg.seed, 4);
    let mut rng = seed_stream(cfg.seed, 4);
    let (d, dc) = (lat.d, lat.dc);
    let sigma = noise_sigma(cfg, lat.mean_step(), d);
    let vs = VarStore::new(Device::Cpu);
    let mut net = MlpNet::new(
        &(vs.root() / "density"),
        1,
        &mlp_dims(cfg, 2 * d + dc, 1),
        OutAct::Identity,
    );
    let in_mean = Tensor::cat(&[&lat.z_mean, &lat.z_mean, &lat.c_mean], 0);
    let in_std = Tensor::cat(&[&lat.z_std, &lat.z_std, &lat.c_std.ones_like()], 0);
    // psi has to produce log-densities on the noise's scale (for d = 16 and a
    // small sigma that is +10 or more); starting its output there, at the
    // noise's mean log-density of the data steps, spares the first epochs of
    // only moving the bias.
    let (_, dz) = lat.forward_io(&lat.train);
    let norm = 0.5 * d as f64 * (2.0 * std::f64::consts::PI * sigma * sigma).ln();
    let log_pn_data =
        -dz.square().sum_dim_intlist(-1, false, Kind::Float) / (2.0 * sigma * sigma) - norm;
    let (pn_std, pn_mean) = log_pn_data.std_mean_dim(0, true, true);
    net.set_normalization(&in_mean, &in_std, Some((&pn_mean, &pn_std.clamp_min(1.0))));
    let nu = dcfg.noise_samples as i64;
    let pieces = |idx: &[usize]| {
        let next: Vec<usize> = idx.iter().map(|t| t + 1).collect();
        (
            lat.rows(&lat.z, idx),
            lat.rows(&lat.z, &next),
            lat.rows(&lat.c, idx),
        )
    };
    let (vz, vz1, vc) = pieces(&lat.val);
    let v_noise = Tensor::randn(
        [lat.val.len() as i64, nu, d as i64],
        (Kind::Float, Device::Cpu),
    );
    let mut order = lat.train.clone();
    let b = st.batch_size.min(order.len());
    let steps = order.len() / b;
    let report = run_stage(
        "density",
        st,
        steps,
        &vs,
        progress,
        |opt, bar| {
            order.shuffle(&mut rng);
            let mut mean = Mean::default();
            for idx in order.chunks_exact(b) {
                let (z, z1, c) = pieces(idx);
                let noise = Tensor::randn([b as i64, nu, d as i64], (Kind::Float, Device::Cpu));
                let (loss, acc) = nce_loss(&net, &z, &z1, &c, &noise, sigma);
                opt.backward_step(&loss);
                mean.add(&[("loss", scalar(&loss)), ("nce_acc", scalar(&acc))]);
                bar.inc(1);
            }
            Ok(mean.finish())
        },
        |_| {
            let (loss, acc) = nce_loss(&net, &vz, &vz1, &vc, &v_noise, sigma);
            Ok(Metrics::from([
                ("loss".to_string(), scalar(&loss)),
                ("nce_acc".to_string(), scalar(&acc)),
            ]))
        },
    )?;
    net.fold();
    Ok((net, sigma, report))
}

fn train_policy(
    cfg: &TrainConfig,
    lat: &Latents,
    progress: Progress,
) -> Result<(MlpNet, StageReport)> {
    let pc = &cfg.policy;
    let st = &pc.stage;
    torch_seed(cfg.seed, 5);
    let mut rng = seed_stream(cfg.seed, 5);
    let (d, da, dc) = (lat.d, lat.a.size()[1] as usize, lat.dc);
    let vs = VarStore::new(Device::Cpu);
    let mut net = MlpNet::new(
        &(vs.root() / "policy"),
        1,
        &mlp_dims(cfg, 2 * d + dc, da),
        OutAct::Tanh,
    );
    let in_mean = Tensor::cat(&[&lat.z_mean, &lat.z_mean, &lat.c_mean], 0);
    let in_std = Tensor::cat(&[&lat.z_std, &lat.z_std, &lat.c_std.ones_like()], 0);
    net.set_normalization(&in_mean, &in_std, None);
    // Subgoal z_{t+k}, k uniform in 1..=H, within the episode.
    let horizon = |t: usize, rng: &mut ChaCha8Rng| {
        let max = (lat.last[t] - t).min(pc.max_horizon).max(1);
        t + rng.random_range(1..=max)
    };
    let io = |idx: &[usize], sub: &[usize]| {
        let x = Tensor::cat(
            &[
                lat.rows(&lat.z, idx),
                lat.rows(&lat.z, sub),
                lat.rows(&lat.c, idx),
            ],
            1,
        );
        (x, lat.rows(&lat.a, idx))
    };
    let mut vrng = seed_stream(cfg.seed, 50);
    let vsub: Vec<usize> = lat.val.iter().map(|&t| horizon(t, &mut vrng)).collect();
    let (vx, vy) = io(&lat.val, &vsub);
    let mut order = lat.train.clone();
    let b = st.batch_size.min(order.len());
    let steps = order.len() / b;
    let report = run_stage(
        "policy",
        st,
        steps,
        &vs,
        progress,
        |opt, bar| {
            order.shuffle(&mut rng);
            let mut mean = Mean::default();
            for idx in order.chunks_exact(b) {
                let sub: Vec<usize> = idx.iter().map(|&t| horizon(t, &mut rng)).collect();
                let (x, y) = io(idx, &sub);
                let loss = net.forward1(&x).mse_loss(&y, tch::Reduction::Mean);
                opt.backward_step(&loss);
                mean.add(&[("loss", scalar(&loss))]);
                bar.inc(1);
            }
            Ok(mean.finish())
        },
        |_| {
            let loss = net.forward1(&vx).mse_loss(&vy, tch::Reduction::Mean);
            Ok(Metrics::from([("loss".to_string(), scalar(&loss))]))
        },
    )?;
    net.fold();
    Ok((net, report))
}

/// Thresholds from the training transitions, evaluated by the planner's
/// kernel context by context; plus final validation numbers.
fn calibrate(
    model: &mut MlpLatentModel,
    cfg: &TrainConfig,
    lat: &Latents,
    codes: Option<&Tensor>,
) -> Result<(ModelThresholds, FinalMetrics)> {
    let d = lat.d;
    let z = tensor_to_vec(&lat.z)?;
    let a = tensor_to_vec(&lat.a)?;
    let da = lat.a.size()[1] as usize;
    let code_rows = codes.map(tensor_to_vec).transpose()?;
    let dc = lat.dc;
    // Group transitions by context so that each group runs with its code set.
    let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &t in &lat.train {
        groups.entry(lat.ctx[t]).or_default().push(t);
    }
    let eval = |model: &mut MlpLatentModel,
                idx: &[usize],
                ctx: usize,
                pairs: &[(usize, usize)]|
     -> Result<(Vec<f32>, Vec<f32>)> {
        if let Some(rows) = &code_rows {
            model.set_context(&rows[ctx * dc..(ctx + 1) * dc])?;
        }
        let mut zs = Vec::with_capacity(idx.len() * d);
        let mut zn = Vec::with_capacity(idx.len() * d);
        let mut acts = Vec::with_capacity(idx.len() * da);
        for (&t, &(from, to)) in idx.iter().zip(pairs) {
            zs.extend_from_slice(&z[from * d..(from + 1) * d]);
            zn.extend_from_slice(&z[to * d..(to + 1) * d]);
            acts.extend_from_slice(&a[t * da..(t + 1) * da]);
        }
        let n = idx.len();
        let mut psi = vec![0.0; n];
        model
            .log_density(&zs, &zn, &mut psi)
            .map_err(|e| LearnError::Input(e.to_string()))?;
        let mut next = vec![0.0; n * d];
        let mut unc = vec![0.0; n];
        model
            .expand(&zs, &acts, &mut next, &mut unc)
            .map_err(|e| LearnError::Input(e.to_string()))?;
        Ok((psi, unc))
    };
    let mut psi_all = Vec::new();
    let mut unc_all = Vec::new();
    let mut step_sum = 0.0f64;
    for (&ctx, idx) in &groups {
        let pairs: Vec<(usize, usize)> = idx.iter().map(|&t| (t, t + 1)).collect();
        let (psi, unc) = eval(model, idx, ctx, &pairs)?;
        psi_all.extend(psi);
        unc_all.extend(unc);
        for &t in idx {
            step_sum += f64::from(elast_plan::dist(
                &z[t * d..(t + 1) * d],
                &z[(t + 1) * d..(t + 2) * d],
            ));
        }
    }
    let r_neigh = (step_sum / lat.train.len() as f64) as f32;
    let tau_t = percentile(&psi_all, cfg.density.percentile)
        .ok_or_else(|| LearnError::Data("density values contain NaN".into()))?;
    let tau_e = percentile(&unc_all, cfg.uncertainty_percentile)
        .ok_or_else(|| LearnError::Data("uncertainties contain NaN".into()))?;
    // Validation: real transitions against shuffled pairs (same context).
    let mut vgroups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &t in &lat.val {
        vgroups.entry(lat.ctx[t]).or_default().push(t);
    }
    let mut rng = seed_stream(cfg.seed, 60);
    let (mut pos, mut neg, mut unc_val) = (Vec::new(), Vec::new(), Vec::new());
    for (&ctx, idx) in &vgroups {
        let real: Vec<(usize, usize)> = idx.iter().map(|&t| (t, t + 1)).collect();
        let shuffled: Vec<(usize, usize)> = idx
            .iter()
            .map(|&t| (t, idx[rng.random_range(0..idx.len())] + 1))
            .collect();
        let (p, u) = eval(model, idx, ctx, &real)?;
        let (q, _) = eval(model, idx, ctx, &shuffled)?;
        pos.extend(p.iter().map(|&v| f64::from(v)));
        neg.extend(q.iter().map(|&v| f64::from(v)));
        unc_val.extend(u.iter().map(|&v| f64::from(v)));
    }
    let fm = FinalMetrics {
        val_density_auc_shuffled: stats::auc(&pos, &neg),
        val_ensemble_uncertainty: unc_val.iter().sum::<f64>() / unc_val.len().max(1) as f64,
        ..FinalMetrics::default()
    };
    Ok((ModelThresholds::new(tau_t, tau_e, r_neigh), fm))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collapse_is_detected_after_the_grace_epochs() {
        let ln_b = (128f64).ln();
        assert!(check_collapse(1, 0.999 * ln_b, 1.0 / 128.0, 128).is_ok());
        let e = check_collapse(2, 0.999 * ln_b, 1.0 / 128.0, 128).expect_err("collapsed");
        assert!(matches!(e, LearnError::Collapsed(_)));
        assert!(e.to_string().contains("same latent"));
        assert!(check_collapse(usize::MAX, 0.99 * ln_b, 0.0, 128).is_err());
        // Slow but learning: loss still high, accuracy well above chance.
        assert!(check_collapse(3, 0.98 * ln_b, 0.1, 128).is_ok());
        assert!(check_collapse(3, 2.0, 0.5, 128).is_ok());
    }

    #[test]
    fn infonce_of_perfect_and_collapsed_predictions() {
        let t = Tensor::from_slice(&[0.0f32, 0.0, 10.0, 0.0, 0.0, 10.0, 10.0, 10.0]).view([4, 2]);
        let (loss, top1) = infonce(&t, &t);
        assert!(scalar(&loss) < 1e-6);
        assert_eq!(scalar(&top1), 1.0);
        let z = Tensor::zeros([4, 2], (Kind::Float, Device::Cpu));
        let (loss, _) = infonce(&z, &z);
        assert!((scalar(&loss) - (4f64).ln()).abs() < 1e-6);
    }
}
