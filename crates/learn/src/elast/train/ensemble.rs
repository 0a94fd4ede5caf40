//! The dynamics ensemble `H_f` (k members, bootstrap) on frozen latents.

use rand::RngExt;
use rand::seq::SliceRandom;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::common::data;
use crate::common::metrics::{metrics, scalar};
use crate::common::nets::{MlpNet, OutAct};
use crate::common::seed::{ElastStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, run_stage, train_batches};
use crate::elast::config::TrainConfig;
use crate::elast::latents::Latents;
use crate::error::Result;
use crate::progress::Progress;

pub(super) fn train_ensemble(
    cfg: &TrainConfig,
    lat: &Latents,
    progress: Progress,
) -> Result<(MlpNet, StageReport)> {
    let ec = &cfg.ensemble;
    let st = &ec.stage;
    let k = ec.members;
    torch_seed(cfg.seed, ElastStream::Ensemble);
    let mut rng = stream(cfg.seed, ElastStream::Ensemble);
    let (d, da, dc) = (lat.d, lat.a.size()[1] as usize, lat.dc);
    let vs = VarStore::new(Device::Cpu);
    let mut net = MlpNet::new(
        &(vs.root() / "ensemble"),
        k,
        &cfg.ensemble_dims(d + da + dc, d),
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
        Stage::new("ensemble", st, steps, Restore::Trainable, &vs, progress),
        |opt, bar| {
            for m in &mut member_idx {
                m.shuffle(&mut rng);
            }
            train_batches(opt, bar, 0..steps, |s| {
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
                let l = scalar(&loss) / k as f64;
                Ok((loss, vec![("loss", l)]))
            })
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
            Ok(metrics(&[
                ("loss", scalar(&member)),
                ("mean_mse", scalar(&ens)),
                ("uncertainty", scalar(&unc)),
            ]))
        },
    )?;
    net.fold();
    Ok((net, report))
}
