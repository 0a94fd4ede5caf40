//! The CPC-BC baseline (paper Table 1, A.4.3): a goal-conditioned policy
//! `pi_bc(z, z_goal, c) -> a` on the frozen latents of the trained encoder,
//! regressed on hindsight goals: for a transition `t` the goal is the latent
//! of a frame drawn uniformly from `t+1..=last` of the same trajectory,
//! redrawn every epoch. MLP of `mlp_layers x mlp_width` (paper: 4 x 64),
//! LeakyReLU, tanh out; inputs standardised like the local policy's.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::model::GOAL_POLICY_PREFIX;
use crate::common::nets::MlpNet;
use crate::common::seed::ElastStream;
use crate::common::stage::StageReport;
use crate::elast::config::TrainConfig;
use crate::elast::latents::Latents;
use crate::elast::train::policy::{LatentPolicy, train_latent_policy};
use crate::error::Result;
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
