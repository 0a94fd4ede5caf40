//! Training the Visual-BC baseline end to end: encoder and head jointly, by
//! action regression on hindsight goals.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use elast_sim::dataset::Dataset;
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use super::config::VisualBcConfig;
use super::model::{VisualBcMeta, VisualBcModel};
use crate::common::data::{self, Split, SplitCounts};
use crate::common::io::{create_dir, write_json};
use crate::common::memory::peak_rss_mib;
use crate::common::metrics::{metrics, scalar};
use crate::common::nets::{
    ContextAe, Encoder, MlpNet, OutAct, codes_to_vec, images_to_tensor, mlp_widths,
};
use crate::common::seed::{ElastStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, batch_plan, run_shuffled, train_batches};
use crate::cpc_bc::train::hindsight_goal;
use crate::elast::config::TrainConfig;
use crate::elast::model::LearnedModel;
use crate::error::{LearnError, Result};
use crate::progress::Progress;

/// Name of the Visual-BC stage in its report.
const VISUAL_STAGE: &str = "visual_bc";

/// A trained Visual-BC network.
struct VisualOutcome {
    /// Mean training frame `[1, 3, H, W]` (in `[-1, 1]`), subtracted from
    /// every image before the encoder.
    pub input_mean: Tensor,
    /// The image encoder.
    pub encoder: Encoder,
    /// The head (normalisation folded in).
    pub head: MlpNet,
    /// The stage's report.
    pub report: StageReport,
    /// Median training throughput (images per second).
    pub images_per_second: f64,
}

/// Images per chunk when averaging the training frames.
const MEAN_CHUNK: usize = 512;

/// Trains the Visual-BC baseline end to end: a fresh encoder of `phi`'s
/// architecture (no context input, `feature_dim` outputs) applied to the
/// observation and to the goal image, the two feature vectors and the
/// context code (`frame_c`, `[T, dc]`) concatenated into an MLP with tanh
/// out, all regressed jointly on `a_t` with hindsight goals uniform in
/// `t+1..=last` of the trajectory (redrawn every epoch).
fn train_visual(
    ds: &Dataset,
    cfg: &VisualBcConfig,
    split: &Split,
    feature_dim: usize,
    frame_c: Option<&Tensor>,
    progress: Progress,
) -> Result<VisualOutcome> {
    let st = &cfg.stage;
    torch_seed(cfg.seed, ElastStream::VisualBc);
    let mut rng = stream(cfg.seed, ElastStream::VisualBc);
    let size = ds.meta.image_size;
    let da = ds.meta.action_dim;
    let dc = frame_c.map_or(0, |c| c.size()[1] as usize);
    let vs = VarStore::new(Device::Cpu);
    let mut enc = Encoder::new(&(vs.root() / "encoder"), size, feature_dim, 0)?;
    let dims = mlp_widths(2 * feature_dim + dc, cfg.mlp_layers, cfg.mlp_width, da);
    let mut head = MlpNet::new(&(vs.root() / "head"), 1, &dims, OutAct::Tanh);
    // The encoder sees each image minus the mean training frame: the walls
    // and background cancel and what is left is mostly the agent. Without
    // it the features of all frames share a large common part, the data-
    // dependent initialisation below amplifies it, and the first optimiser
    // steps move it far enough to saturate the tanh output for good.
    let input_mean = tch::no_grad(|| -> Result<Tensor> {
        let mut sum = Tensor::zeros([1, 3, size as i64, size as i64], (Kind::Float, Device::Cpu));
        for chunk in split.train.chunks(MEAN_CHUNK) {
            sum += data::frames(ds, chunk, true)?.sum_dim_intlist(0, true, Kind::Float);
        }
        Ok(sum / split.train.len().max(1) as f64)
    })?;
    {
        let probe = data::probe(
            &split.train,
            &mut stream(cfg.seed, ElastStream::VisualBcProbe),
        );
        let x = data::frames(ds, &probe, true)? - &input_mean;
        enc.spread_latents(&x, None);
    }
    // Features start centred with std 0.3 (spread_latents); the head sees
    // them at unit scale. Context codes (tanh) are only centred.
    let f = (Kind::Float, Device::Cpu);
    let c_mean = match frame_c {
        Some(fc) => fc
            .index_select(0, &data::index_tensor(&split.train))
            .mean_dim(0, false, Kind::Float),
        None => Tensor::zeros([0], f),
    };
    let in_mean = Tensor::cat(&[Tensor::zeros([2 * feature_dim as i64], f), c_mean], 0);
    let in_std = Tensor::cat(
        &[
            Tensor::full([2 * feature_dim as i64], 0.3, f),
            Tensor::ones([dc as i64], f),
        ],
        0,
    );
    head.set_normalization(&in_mean, &in_std, None);
    let actions = data::actions(ds);
    let last = data::episode_last(ds);
    let precision = cfg.precision;
    let predict = |enc: &Encoder, head: &MlpNet, idx: &[usize], goal: &[usize]| {
        let b = idx.len() as i64;
        let mut all = idx.to_vec();
        all.extend_from_slice(goal);
        // Channels-last, as the encoder stage (oneDNN is fastest on it).
        let x = data::frames(ds, &all, false)? - &input_mean;
        let feat = enc.forward(&x, None, precision);
        let mut parts = vec![feat.narrow(0, 0, b), feat.narrow(0, b, b)];
        let it = data::index_tensor(idx);
        if let Some(fc) = frame_c {
            parts.push(fc.index_select(0, &it));
        }
        let pred = head.forward1(&Tensor::cat(&parts, 1));
        Ok::<_, LearnError>((pred, actions.index_select(0, &it)))
    };
    let mut vrng = stream(cfg.seed, ElastStream::VisualBcVal);
    let vgoal: Vec<usize> = split
        .val
        .iter()
        .map(|&t| hindsight_goal(&last, t, &mut vrng))
        .collect();
    let vy = actions.index_select(0, &data::index_tensor(&split.val));
    let zero_mse = scalar(&vy.square().mean(Kind::Float));
    let (mut order, b, steps) = batch_plan(&split.train, st.batch_size);
    let report = run_shuffled(
        Stage::new(VISUAL_STAGE, st, steps, Restore::Trainable, &vs, progress),
        (&mut order, &mut rng),
        |opt, bar, order, rng| {
            let t0 = std::time::Instant::now();
            let mut images = 0usize;
            let mut m = train_batches(opt, bar, order.chunks_exact(b), |idx| {
                let goal: Vec<usize> = idx
                    .iter()
                    .map(|&t| hindsight_goal(&last, t, &mut *rng))
                    .collect();
                let (pred, y) = predict(&enc, &head, idx, &goal)?;
                let loss = pred.mse_loss(&y, tch::Reduction::Mean);
                images += 2 * idx.len();
                let l = scalar(&loss);
                Ok((loss, vec![("loss", l)]))
            })?;
            m.insert(
                "images_per_s".into(),
                images as f64 / t0.elapsed().as_secs_f64(),
            );
            Ok(m)
        },
        |_| {
            let (mut sq, mut dot, mut n) = (0.0, 0.0, 0usize);
            for (idx, goal) in split.val.chunks(256).zip(vgoal.chunks(256)) {
                let (pred, y) = predict(&enc, &head, idx, goal)?;
                sq += scalar(&(&pred - &y).square().sum(Kind::Float));
                dot += scalar(&Tensor::cosine_similarity(&pred, &y, 1, 1e-8).sum(Kind::Float));
                n += idx.len();
            }
            let n = n.max(1) as f64;
            Ok(metrics(&[
                ("loss", sq / (n * da as f64)),
                ("cos", dot / n),
                ("zero_action_mse", zero_mse),
            ]))
        },
    )?;
    let throughput = report.median_train("images_per_s");
    head.fold();
    Ok(VisualOutcome {
        input_mean,
        encoder: enc,
        head,
        report,
        images_per_second: throughput,
    })
}

/// What training the Visual-BC baseline did (its `metrics.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VisualBcReport {
    /// Env of the dataset.
    pub env: String,
    /// elast version.
    pub elast_version: String,
    /// The configuration used.
    pub config: VisualBcConfig,
    /// Frames, trajectories and transitions trained and validated on.
    #[serde(flatten)]
    pub data: SplitCounts,
    /// Encoder output width per image.
    pub feature_dim: usize,
    /// Context width (0 without context).
    pub context_dim: usize,
    /// Where `c` came from: `none`, `trained` (its own autoencoder) or
    /// `elast-model` (the ELAST model's autoencoder).
    pub context_source: String,
    /// The stages run (`context_ae` if trained, `visual_bc`).
    pub stages: Vec<StageReport>,
    /// Validation action MSE of the kept epoch (hindsight goals).
    pub val_mse: f64,
    /// Validation MSE of predicting zero actions (the floor to beat).
    pub val_zero_action_mse: f64,
    /// Mean cosine between predicted and true validation actions.
    pub val_cos: f64,
    /// Median training throughput (images per second; two per sample).
    pub images_per_second: f64,
    /// Wall time of the whole training.
    pub total_seconds: f64,
    /// Peak resident memory of the process so far (MiB).
    pub peak_rss_mib: f64,
}

/// A trained Visual-BC model and how it was made.
#[derive(Debug)]
pub struct VisualBcTrained {
    /// The model.
    pub model: VisualBcModel,
    /// The report.
    pub report: VisualBcReport,
}

/// A copy of `ae` (own tensors).
fn copy_context_ae(ae: &ContextAe) -> Result<ContextAe> {
    let vs = VarStore::new(Device::Cpu);
    let mut copy = ContextAe::new(&(vs.root() / "context_ae"), ae.image_size(), ae.dim())?;
    let tensors: HashMap<String, Tensor> = ae
        .named_tensors("context_ae")
        .into_iter()
        .map(|(n, t)| (n, t.detach().copy()))
        .collect();
    copy.load("context_ae", &tensors)?;
    Ok(copy)
}

/// Trains the Visual-BC baseline on `ds`.
///
/// Context envs need the code `c` of each scene: with `context_from` (the
/// ELAST model trained on the same dataset) its context autoencoder is
/// copied into this model, so both methods see the same `c`; without it an
/// autoencoder is trained here as ELAST's training does
/// (`cfg.context`). `context_from` is ignored for envs without context.
pub fn train_visual_bc(
    ds: &Dataset,
    cfg: &VisualBcConfig,
    context_from: Option<&LearnedModel>,
    progress: Progress,
) -> Result<VisualBcTrained> {
    cfg.validate()?;
    data::prepare(ds, cfg.threads)?;
    let t0 = Instant::now();
    let meta = &ds.meta;
    let feature_dim = data::latent_width(cfg.feature_dim, meta)?;
    let mut stages = Vec::new();
    let (context_ae, codes, context_source) = if meta.context_dim > 0 {
        match context_from.and_then(|m| m.context_autoencoder().map(|ae| (m, ae))) {
            Some((m, ae)) => {
                m.check_fits(meta)?;
                let ae = copy_context_ae(ae)?;
                let x = images_to_tensor(&ds.context_images, meta.image_size, true)?;
                let codes = tch::no_grad(|| ae.encode(&x)).detach();
                (Some(ae), Some(codes), "elast-model")
            }
            None => {
                let tc = TrainConfig {
                    seed: cfg.seed,
                    context: cfg.context.clone(),
                    ..TrainConfig::full()
                };
                let (ae, codes, report) = crate::elast::train::train_context(ds, &tc, progress)?;
                stages.push(report);
                (Some(ae), Some(codes), "trained")
            }
        }
    } else {
        (None, None, "none")
    };
    let dc = codes.as_ref().map_or(0, |c| c.size()[1] as usize);
    let frame_c = codes.as_ref().map(|c| data::frame_codes(c, ds));
    let split = data::elast_split(ds, cfg.val_fraction, cfg.seed)?;
    let VisualOutcome {
        input_mean,
        encoder,
        head,
        report,
        images_per_second,
    } = train_visual(ds, cfg, &split, feature_dim, frame_c.as_ref(), progress)?;
    let best = report.best().cloned().unwrap_or_default();
    stages.push(report);
    let context_codes = codes_to_vec(codes.as_ref())?;
    let vmeta = VisualBcMeta {
        env: meta.env.clone(),
        layout: meta.layout.clone(),
        action_dim: meta.action_dim,
        context_dim: dc,
        image_size: meta.image_size,
        feature_dim,
        config: cfg.clone(),
        elast_version: crate::common::meta::VERSION.to_string(),
    };
    let model =
        VisualBcModel::from_parts(vmeta, input_mean, encoder, head, context_ae, context_codes)?;
    let get = |k: &str| best.get(k).copied().unwrap_or(f64::NAN);
    let report = VisualBcReport {
        env: meta.env.clone(),
        elast_version: crate::common::meta::VERSION.to_string(),
        config: cfg.clone(),
        data: SplitCounts::of(ds, &split),
        feature_dim,
        context_dim: dc,
        context_source: context_source.into(),
        stages,
        val_mse: get("loss"),
        val_zero_action_mse: get("zero_action_mse"),
        val_cos: get("cos"),
        images_per_second,
        total_seconds: t0.elapsed().as_secs_f64(),
        peak_rss_mib: peak_rss_mib(),
    };
    Ok(VisualBcTrained { model, report })
}

/// [`train_visual_bc`], then writes `out_dir/model.safetensors` and
/// `out_dir/metrics.json` (each atomically).
pub fn train_visual_bc_to_dir(
    ds: &Dataset,
    cfg: &VisualBcConfig,
    context_from: Option<&LearnedModel>,
    out_dir: &Path,
    progress: Progress,
) -> Result<VisualBcTrained> {
    create_dir(out_dir)?;
    let trained = train_visual_bc(ds, cfg, context_from, progress)?;
    write_json(
        &out_dir.join(crate::common::io::METRICS_FILE),
        &trained.report,
    )?;
    // Last: a checkpoint on disk means the training finished.
    trained
        .model
        .save(out_dir.join(crate::common::io::MODEL_FILE))?;
    Ok(trained)
}
