//! The CPC-BC baseline (paper Table 1, A.4.3): a goal-conditioned policy
//! `pi_bc(z, z_goal, c) -> a` on the frozen latents of the trained encoder,
//! regressed on hindsight goals: for a transition `t` the goal is the latent
//! of a frame drawn uniformly from `t+1..=last` of the same trajectory,
//! redrawn every epoch. MLP of `mlp_layers x mlp_width` (paper: 4 x 64),
//! LeakyReLU, tanh out; inputs standardised like the local policy's.

use elast_sim::dataset::Dataset;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

use super::model::GOAL_POLICY_PREFIX;
use crate::common::data;
use crate::common::nets::MlpNet;
use crate::common::seed::ElastStream;
use crate::common::stage::StageReport;
use crate::config::TrainConfig;
use crate::elast::latents::Latents;
use crate::elast::model::LearnedModel;
use crate::elast::train::policy::{LatentPolicy, train_latent_policy};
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
    let spec = LatentPolicy {
        name: STAGE,
        stage: &cfg.bc_policy,
        stream: ElastStream::GoalPolicy,
        val_stream: ElastStream::GoalPolicyVal,
        target: |t: usize, rng: &mut ChaCha8Rng| hindsight_goal(&lat.last, t, rng),
        zero_action_mse: true,
    };
    train_latent_policy(spec, cfg, lat, progress)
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
    model.check_fits(&ds.meta)?;
    let cfg = model.meta().config.clone();
    cfg.validate()?;
    data::prepare(ds, cfg.threads)?;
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
        Some(data::frame_codes(&codes, ds))
    } else {
        None
    };
    let split = data::elast_split(ds, cfg.val_fraction, cfg.seed)?;
    let lat = Latents::encode(model.encoder(), ds, frame_c.as_ref(), &split)?;
    let (net, report) = train_bc_policy(&cfg, &lat, progress)?;
    model.set_goal_policy(net)?;
    Ok(report)
}
