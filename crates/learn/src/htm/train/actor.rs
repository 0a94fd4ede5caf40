//! HTM's actor: an MLP on frozen energy latents of consecutive frames.

use elast_sim::dataset::Dataset;
use tch::Tensor;
use tch::nn::VarStore;

use crate::common::data;
use crate::common::metrics::{metrics, scalar};
use crate::common::seed::{HtmStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, batch_plan, run_shuffled, train_batches};
use crate::error::Result;
use crate::htm::config::HtmConfig;
use crate::progress::Progress;

pub(super) fn train_actor(
    ds: &Dataset,
    cfg: &HtmConfig,
    actor: &mut crate::common::nets::MlpNet,
    vs: &VarStore,
    split: &data::Split,
    z_all: &Tensor,
    progress: Progress,
) -> Result<(StageReport, f64)> {
    let st = &cfg.actor;
    torch_seed(cfg.seed, HtmStream::Actor);
    let mut rng = stream(cfg.seed, HtmStream::Actor);
    let actions = data::actions(ds);
    let io = |idx: &[usize]| {
        let nxt: Vec<usize> = idx.iter().map(|t| t + 1).collect();
        let x = Tensor::cat(
            &[
                z_all.index_select(0, &data::index_tensor(idx)),
                z_all.index_select(0, &data::index_tensor(&nxt)),
            ],
            1,
        );
        (x, actions.index_select(0, &data::index_tensor(idx)))
    };
    let (x_tr, _) = io(&split.train);
    let (std, mean) = x_tr.std_mean_dim(0, true, false);
    actor.set_normalization(&mean, &std, None);
    let (vx, vy) = io(&split.val);
    let (mut order, b, steps) = batch_plan(&split.train, st.batch_size);
    let report = run_shuffled(
        Stage::new("htm-actor", st, steps, Restore::AllVariables, vs, progress),
        (&mut order, &mut rng),
        |opt, bar, order, _| {
            train_batches(opt, bar, order.chunks_exact(b), |idx| {
                let (x, y) = io(idx);
                let loss = actor.forward1(&x).mse_loss(&y, tch::Reduction::Mean);
                let l = scalar(&loss);
                Ok((loss, vec![("loss", l)]))
            })
        },
        |_| {
            let loss = actor.forward1(&vx).mse_loss(&vy, tch::Reduction::Mean);
            Ok(metrics(&[("loss", scalar(&loss))]))
        },
    )?;
    actor.fold();
    let mse = report
        .best()
        .and_then(|m| m.get("loss").copied())
        .unwrap_or(f64::NAN);
    Ok((report, mse))
}
