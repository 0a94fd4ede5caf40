//! Policies on frozen latents, `[z, z_target, c] -> a` (tanh), regressed on
//! the actions: ELAST's local policy `pi(z, z_sub)` with subgoals
//! `z_{t+k}`, and the same loop for CPC-BC's goal policy with hindsight
//! goals (`cpc_bc/train.rs`).

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use tch::nn::VarStore;
use tch::{Device, Kind};

use crate::common::metrics::{metrics, scalar};
use crate::common::nets::{MlpNet, OutAct};
use crate::common::seed::{ElastStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, batch_plan, run_shuffled, train_batches};
use crate::elast::config::{StageConfig, TrainConfig};
use crate::elast::latents::Latents;
use crate::error::Result;
use crate::progress::Progress;

/// One latent policy to train.
pub(crate) struct LatentPolicy<'a, F> {
    /// Stage name, and the prefix of the network's variables.
    pub name: &'a str,
    /// Optimisation.
    pub stage: &'a StageConfig,
    /// Stream of initialisation, batch order and training targets.
    pub stream: ElastStream,
    /// Stream of the fixed validation targets.
    pub val_stream: ElastStream,
    /// The target frame of transition `t`.
    pub target: F,
    /// Also report the validation MSE of predicting no action at all (the
    /// floor a policy that learned nothing about the goal sits near).
    pub zero_action_mse: bool,
}

/// Trains `spec`'s policy on `lat`; returns it (normalisation folded in)
/// and the stage's report. Training targets are redrawn every epoch.
pub(crate) fn train_latent_policy<F: Fn(usize, &mut ChaCha8Rng) -> usize>(
    spec: LatentPolicy<'_, F>,
    cfg: &TrainConfig,
    lat: &Latents,
    progress: Progress,
) -> Result<(MlpNet, StageReport)> {
    let st = spec.stage;
    let target = &spec.target;
    torch_seed(cfg.seed, spec.stream);
    let mut rng = stream(cfg.seed, spec.stream);
    let (d, da, dc) = (lat.d, lat.a.size()[1] as usize, lat.dc);
    let vs = VarStore::new(Device::Cpu);
    let mut net = MlpNet::new(
        &(vs.root() / spec.name),
        1,
        &cfg.mlp_dims(2 * d + dc, da),
        OutAct::Tanh,
    );
    let (in_mean, in_std) = lat.pair_normalization();
    net.set_normalization(&in_mean, &in_std, None);
    let mut vrng = stream(cfg.seed, spec.val_stream);
    let vtarget: Vec<usize> = lat.val.iter().map(|&t| target(t, &mut vrng)).collect();
    let (vx, vy) = lat.pair_io(&lat.val, &vtarget);
    let zero_mse = scalar(&vy.square().mean(Kind::Float));
    let (mut order, b, steps) = batch_plan(&lat.train, st.batch_size);
    let report = run_shuffled(
        Stage::new(spec.name, st, steps, Restore::Trainable, &vs, progress),
        (&mut order, &mut rng),
        |opt, bar, order, rng| {
            train_batches(opt, bar, order.chunks_exact(b), |idx| {
                let sub: Vec<usize> = idx.iter().map(|&t| target(t, &mut *rng)).collect();
                let (x, y) = lat.pair_io(idx, &sub);
                let loss = net.forward1(&x).mse_loss(&y, tch::Reduction::Mean);
                let l = scalar(&loss);
                Ok((loss, vec![("loss", l)]))
            })
        },
        |_| {
            let loss = scalar(&net.forward1(&vx).mse_loss(&vy, tch::Reduction::Mean));
            Ok(if spec.zero_action_mse {
                metrics(&[("loss", loss), ("zero_action_mse", zero_mse)])
            } else {
                metrics(&[("loss", loss)])
            })
        },
    )?;
    net.fold();
    Ok((net, report))
}

/// ELAST's local policy: subgoal `z_{t+k}`, `k` uniform in `1..=H`, within
/// the episode.
pub(super) fn train_policy(
    cfg: &TrainConfig,
    lat: &Latents,
    progress: Progress,
) -> Result<(MlpNet, StageReport)> {
    let h = cfg.policy.max_horizon;
    let spec = LatentPolicy {
        name: "policy",
        stage: &cfg.policy.stage,
        stream: ElastStream::Policy,
        val_stream: ElastStream::PolicyVal,
        target: |t: usize, rng: &mut ChaCha8Rng| {
            let max = (lat.last[t] - t).min(h).max(1);
            t + rng.random_range(1..=max)
        },
        zero_action_mse: false,
    };
    train_latent_policy(spec, cfg, lat, progress)
}
