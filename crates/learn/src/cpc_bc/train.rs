//! The CPC-BC baseline (paper Table 1, A.4.3): a goal-conditioned policy
//! `pi_bc(z, z_goal, c) -> a` on the frozen latents of the trained encoder,
//! regressed on hindsight goals: for a transition `t` the goal is the latent
//! of a frame drawn uniformly from `t+1..=last` of the same trajectory,
//! redrawn every epoch. MLP of `mlp_layers x mlp_width` (paper: 4 x 64),
//! LeakyReLU, tanh out; inputs standardised like the local policy's.

use elast_sim::dataset::Dataset;
use rand::RngExt;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use super::model::GOAL_POLICY_PREFIX;
use crate::common::data;
use crate::common::metrics::{Mean, Metrics, scalar};
use crate::common::nets::{MlpNet, OutAct};
use crate::common::seed::{ElastStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, run_stage};
use crate::config::TrainConfig;
use crate::elast::latents::{Latents, encode_frames};
use crate::elast::model::LearnedModel;
use crate::elast::train::mlp_dims;
use crate::error::{LearnError, Result};
use crate::progress::Progress;

/// Name of the stage in the training report.
pub(crate) const STAGE: &str = GOAL_POLICY_PREFIX;

/// A hindsight goal for transition `t`: uniform in `t+1..=last[t]`.
pub(crate) fn hindsight_goal(last: &[usize], t: usize, rng: &mut ChaCha8Rng) -> usize {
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
    torch_seed(cfg.seed, ElastStream::GoalPolicy);
    let mut rng = stream(cfg.seed, ElastStream::GoalPolicy);
    let (d, da, dc) = (lat.d, lat.a.size()[1] as usize, lat.dc);
    let vs = VarStore::new(Device::Cpu);
    let mut net = MlpNet::new(
        &(vs.root() / GOAL_POLICY_PREFIX),
        1,
        &mlp_dims(cfg, 2 * d + dc, da),
        OutAct::Tanh,
    );
    let (in_mean, in_std) = lat.pair_normalization();
    net.set_normalization(&in_mean, &in_std, None);
    let io = |idx: &[usize], other: &[usize]| lat.pair_io(idx, other);
    let mut vrng = stream(cfg.seed, ElastStream::GoalPolicyVal);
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
        Stage {
            name: STAGE,
            cfg: st,
            steps_per_epoch: steps,
            restore: Restore::Trainable,
        },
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
    let split = data::split(
        ds,
        cfg.val_fraction,
        &mut stream(cfg.seed, ElastStream::Split),
    )?;
    let actions = data::actions(ds);
    let z = encode_frames(model.encoder(), ds, frame_c.as_ref())?;
    let lat = Latents::new(ds, &z, &actions, frame_c.as_ref(), &split);
    let (net, report) = train_bc_policy(&cfg, &lat, progress)?;
    model.set_goal_policy(net)?;
    Ok(report)
}
