//! The local policy `pi(z, z_sub)`, regressed on `(z_t, z_{t+k}) -> a_t`.

use rand::RngExt;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::Device;
use tch::nn::VarStore;

use super::mlp_dims;
use crate::common::metrics::{Mean, Metrics, scalar};
use crate::common::nets::{MlpNet, OutAct};
use crate::common::seed::{ElastStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, run_stage};
use crate::config::TrainConfig;
use crate::elast::latents::Latents;
use crate::error::Result;
use crate::progress::Progress;

pub(super) fn train_policy(
    cfg: &TrainConfig,
    lat: &Latents,
    progress: Progress,
) -> Result<(MlpNet, StageReport)> {
    let pc = &cfg.policy;
    let st = &pc.stage;
    torch_seed(cfg.seed, ElastStream::Policy);
    let mut rng = stream(cfg.seed, ElastStream::Policy);
    let (d, da, dc) = (lat.d, lat.a.size()[1] as usize, lat.dc);
    let vs = VarStore::new(Device::Cpu);
    let mut net = MlpNet::new(
        &(vs.root() / "policy"),
        1,
        &mlp_dims(cfg, 2 * d + dc, da),
        OutAct::Tanh,
    );
    let (in_mean, in_std) = lat.pair_normalization();
    net.set_normalization(&in_mean, &in_std, None);
    // Subgoal z_{t+k}, k uniform in 1..=H, within the episode.
    let horizon = |t: usize, rng: &mut ChaCha8Rng| {
        let max = (lat.last[t] - t).min(pc.max_horizon).max(1);
        t + rng.random_range(1..=max)
    };
    let io = |idx: &[usize], other: &[usize]| lat.pair_io(idx, other);
    let mut vrng = stream(cfg.seed, ElastStream::PolicyVal);
    let vsub: Vec<usize> = lat.val.iter().map(|&t| horizon(t, &mut vrng)).collect();
    let (vx, vy) = io(&lat.val, &vsub);
    let mut order = lat.train.clone();
    let b = st.batch_size.min(order.len());
    let steps = order.len() / b;
    let report = run_stage(
        Stage {
            name: "policy",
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
