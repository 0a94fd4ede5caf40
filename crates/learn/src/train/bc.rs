//! The CPC-BC baseline (paper Table 1, A.4.3): a goal-conditioned policy
//! `pi_bc(z, z_goal, c) -> a` on the frozen latents of the trained encoder,
//! regressed on hindsight goals: for a transition `t` the goal is the latent
//! of a frame drawn uniformly from `t+1..=last` of the same trajectory,
//! redrawn every epoch. MLP of `mlp_layers x mlp_width` (paper: 4 x 64),
//! LeakyReLU, tanh out; inputs standardised like the local policy's.
//!
//! Also the training loop of the Visual-BC baseline ([`train_visual`]), the
//! same policy learned end to end from images (its model and checkpoint are
//! in [`crate::visual_bc`]).

use elast_sim::dataset::Dataset;
use rand::RngExt;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use super::{
    Latents, Mean, Metrics, StageReport, encode_frames, mlp_dims, run_stage, scalar, seed_stream,
    torch_seed,
};
use crate::config::TrainConfig;
use crate::data::{self, Split};
use crate::error::{LearnError, Result};
use crate::model::{GOAL_POLICY_PREFIX, LearnedModel};
use crate::nets::{Encoder, MlpNet, OutAct};
use crate::progress::Progress;
use crate::visual_bc::VisualBcConfig;

/// Name of the stage in the training report.
pub(crate) const STAGE: &str = GOAL_POLICY_PREFIX;

/// Seed stream of this stage (the others use 0..=7, 20, 21, 50, 60).
const STREAM: u64 = 8;
/// Stream of the fixed validation goals.
const VAL_STREAM: u64 = 80;

/// A hindsight goal for transition `t`: uniform in `t+1..=last[t]`.
fn hindsight_goal(last: &[usize], t: usize, rng: &mut ChaCha8Rng) -> usize {
    let hi = last[t].max(t + 1);
    rng.random_range(t + 1..=hi)
}

/// Trains `pi_bc` on the frozen latents `lat`; returns it (normalisation
/// folded in) and the stage's report (`bc_policy`).
pub(crate) fn train_bc_policy(
    cfg: &TrainConfig,
    lat: &Latents,
    progress: Progress,
) -> Result<(MlpNet, StageReport)> {
    let st = &cfg.bc_policy;
    torch_seed(cfg.seed, STREAM);
    let mut rng = seed_stream(cfg.seed, STREAM);
    let (d, da, dc) = (lat.d, lat.a.size()[1] as usize, lat.dc);
    let vs = VarStore::new(Device::Cpu);
    let mut net = MlpNet::new(
        &(vs.root() / GOAL_POLICY_PREFIX),
        1,
        &mlp_dims(cfg, 2 * d + dc, da),
        OutAct::Tanh,
    );
    let in_mean = Tensor::cat(&[&lat.z_mean, &lat.z_mean, &lat.c_mean], 0);
    let in_std = Tensor::cat(&[&lat.z_std, &lat.z_std, &lat.c_std.ones_like()], 0);
    net.set_normalization(&in_mean, &in_std, None);
    let io = |idx: &[usize], goal: &[usize]| {
        let x = Tensor::cat(
            &[
                lat.rows(&lat.z, idx),
                lat.rows(&lat.z, goal),
                lat.rows(&lat.c, idx),
            ],
            1,
        );
        (x, lat.rows(&lat.a, idx))
    };
    let mut vrng = seed_stream(cfg.seed, VAL_STREAM);
    let vgoal: Vec<usize> = lat
        .val
        .iter()
        .map(|&t| hindsight_goal(&lat.last, t, &mut vrng))
        .collect();
    let (vx, vy) = io(&lat.val, &vgoal);
    // What predicting no action at all scores (the floor a policy that
    // learned nothing about the goal sits near).
    let zero_mse = scalar(&vy.square().mean(Kind::Float));
    let mut order = lat.train.clone();
    let b = st.batch_size.min(order.len());
    let steps = order.len() / b;
    let report = run_stage(
        STAGE,
        st,
        steps,
        &vs,
        progress,
        |opt, bar| {
            order.shuffle(&mut rng);
            let mut mean = Mean::default();
            for idx in order.chunks_exact(b) {
                // Goals are redrawn every epoch.
                let goal: Vec<usize> = idx
                    .iter()
                    .map(|&t| hindsight_goal(&lat.last, t, &mut rng))
                    .collect();
                let (x, y) = io(idx, &goal);
                let loss = net.forward1(&x).mse_loss(&y, tch::Reduction::Mean);
                opt.backward_step(&loss);
                mean.add(&[("loss", scalar(&loss))]);
                bar.inc(1);
            }
            Ok(mean.finish())
        },
        |_| {
            let loss = net.forward1(&vx).mse_loss(&vy, tch::Reduction::Mean);
            Ok(Metrics::from([
                ("loss".to_string(), scalar(&loss)),
                ("zero_action_mse".to_string(), zero_mse),
            ]))
        },
    )?;
    net.fold();
    Ok((net, report))
}

/// Trains the CPC-BC goal policy for a model trained before that stage
/// existed (its checkpoint lacks `bc_policy.*`), on the dataset it was
/// trained on: the same split (from the model's config and seed), the
/// model's encoder and context codes. Replaces any goal policy it has.
pub fn add_goal_policy(
    model: &mut LearnedModel,
    ds: &Dataset,
    progress: Progress,
) -> Result<StageReport> {
    data::check_dataset(ds)?;
    model.check_fits(&ds.meta)?;
    let cfg = model.meta().config.clone();
    cfg.validate()?;
    if let Some(n) = cfg.threads {
        tch::set_num_threads(n as i32);
    }
    let dc = model.meta().context_dim;
    let codes = model.context_codes();
    // `None` without context (dc = 0).
    let frame_c = if let Some(n_ctx) = codes.len().checked_div(dc) {
        let px = ds.meta.image_size * ds.meta.image_size * 3;
        if ds.context_images.len() / px != n_ctx {
            return Err(LearnError::Data(format!(
                "the dataset has {} contexts, the model holds codes for {n_ctx}: is it the \
                 dataset the model was trained on?",
                ds.context_images.len() / px
            )));
        }
        let codes = Tensor::from_slice(codes).view([n_ctx as i64, dc as i64]);
        Some(codes.index_select(0, &data::context_ids(ds)))
    } else {
        None
    };
    let split = data::split(ds, cfg.val_fraction, &mut seed_stream(cfg.seed, 0))?;
    let actions = data::actions(ds);
    let z = encode_frames(model.encoder(), ds, frame_c.as_ref())?;
    let lat = Latents::new(ds, &z, &actions, frame_c.as_ref(), &split);
    let (net, report) = train_bc_policy(&cfg, &lat, progress)?;
    model.set_goal_policy(net)?;
    Ok(report)
}

/// Seed stream of the Visual-BC stage.
const VISUAL_STREAM: u64 = 9;
/// Stream of its fixed validation goals.
const VISUAL_VAL_STREAM: u64 = 90;
/// Name of the Visual-BC stage in its report.
pub(crate) const VISUAL_STAGE: &str = "visual_bc";

/// A trained Visual-BC network.
pub(crate) struct VisualOutcome {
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
pub(crate) fn train_visual(
    ds: &Dataset,
    cfg: &VisualBcConfig,
    split: &Split,
    feature_dim: usize,
    frame_c: Option<&Tensor>,
    progress: Progress,
) -> Result<VisualOutcome> {
    let st = &cfg.stage;
    torch_seed(cfg.seed, VISUAL_STREAM);
    let mut rng = seed_stream(cfg.seed, VISUAL_STREAM);
    let size = ds.meta.image_size;
    let da = ds.meta.action_dim;
    let dc = frame_c.map_or(0, |c| c.size()[1] as usize);
    let vs = VarStore::new(Device::Cpu);
    let mut enc = Encoder::new(&(vs.root() / "encoder"), size, feature_dim, 0)?;
    let mut dims = vec![2 * feature_dim + dc];
    dims.extend(std::iter::repeat_n(cfg.mlp_width, cfg.mlp_layers));
    dims.push(da);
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
        let mut probe = split.train.clone();
        probe.shuffle(&mut seed_stream(cfg.seed, VISUAL_STREAM + 100));
        probe.truncate(256);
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
    let mut vrng = seed_stream(cfg.seed, VISUAL_VAL_STREAM);
    let vgoal: Vec<usize> = split
        .val
        .iter()
        .map(|&t| hindsight_goal(&last, t, &mut vrng))
        .collect();
    let vy = actions.index_select(0, &data::index_tensor(&split.val));
    let zero_mse = scalar(&vy.square().mean(Kind::Float));
    let mut order = split.train.clone();
    let b = st.batch_size.min(order.len());
    let steps = order.len() / b;
    let report = run_stage(
        VISUAL_STAGE,
        st,
        steps,
        &vs,
        progress,
        |opt, bar| {
            order.shuffle(&mut rng);
            let mut mean = Mean::default();
            let t0 = std::time::Instant::now();
            let mut images = 0usize;
            for idx in order.chunks_exact(b) {
                let goal: Vec<usize> = idx
                    .iter()
                    .map(|&t| hindsight_goal(&last, t, &mut rng))
                    .collect();
                let (pred, y) = predict(&enc, &head, idx, &goal)?;
                let loss = pred.mse_loss(&y, tch::Reduction::Mean);
                opt.backward_step(&loss);
                images += 2 * idx.len();
                mean.add(&[("loss", scalar(&loss))]);
                bar.inc(1);
            }
            let mut m = mean.finish();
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
            Ok(Metrics::from([
                ("loss".to_string(), sq / (n * da as f64)),
                ("cos".to_string(), dot / n),
                ("zero_action_mse".to_string(), zero_mse),
            ]))
        },
    )?;
    let throughput = crate::stats::median(
        &report
            .epochs
            .iter()
            .filter_map(|e| e.train.get("images_per_s").copied())
            .collect::<Vec<_>>(),
    );
    head.fold();
    Ok(VisualOutcome {
        input_mean,
        encoder: enc,
        head,
        report,
        images_per_second: throughput,
    })
}

/// The split's random stream for Visual-BC: the same as ELAST's training
/// (stream 0), so that with one seed both hold out the same trajectories.
pub(crate) fn visual_split_rng(seed: u64) -> ChaCha8Rng {
    seed_stream(seed, 0)
}
