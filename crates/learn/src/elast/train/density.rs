//! The transition density `psi`, by NCE against `N(z_t, sigma^2 I)`.

use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::common::metrics::{metrics, scalar};
use crate::common::nets::{MlpNet, OutAct};
use crate::common::seed::{ElastStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, batch_plan, run_shuffled, train_batches};
use crate::elast::config::TrainConfig;
use crate::elast::latents::Latents;
use crate::error::Result;
use crate::progress::Progress;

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

pub(super) fn train_density(
    cfg: &TrainConfig,
    lat: &Latents,
    progress: Progress,
) -> Result<(MlpNet, f64, StageReport)> {
    let dcfg = &cfg.density;
    let st = &dcfg.stage;
    torch_seed(cfg.seed, ElastStream::Density);
    let mut rng = stream(cfg.seed, ElastStream::Density);
    let (d, dc) = (lat.d, lat.dc);
    let sigma = noise_sigma(cfg, lat.mean_step(), d);
    let vs = VarStore::new(Device::Cpu);
    let mut net = MlpNet::new(
        &(vs.root() / "density"),
        1,
        &cfg.density_dims(2 * d + dc, 1),
        OutAct::Identity,
    );
    let (in_mean, in_std) = lat.pair_normalization();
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
    let (mut order, b, steps) = batch_plan(&lat.train, st.batch_size);
    let report = run_shuffled(
        Stage::new("density", st, steps, Restore::Trainable, &vs, progress),
        (&mut order, &mut rng),
        |opt, bar, order, _| {
            train_batches(opt, bar, order.chunks_exact(b), |idx| {
                let (z, z1, c) = pieces(idx);
                let noise = Tensor::randn([b as i64, nu, d as i64], (Kind::Float, Device::Cpu));
                let (loss, acc) = nce_loss(&net, &z, &z1, &c, &noise, sigma);
                let m = vec![("loss", scalar(&loss)), ("nce_acc", scalar(&acc))];
                Ok((loss, m))
            })
        },
        |_| {
            let (loss, acc) = nce_loss(&net, &vz, &vz1, &vc, &v_noise, sigma);
            Ok(metrics(&[
                ("loss", scalar(&loss)),
                ("nce_acc", scalar(&acc)),
            ]))
        },
    )?;
    net.fold();
    Ok((net, sigma, report))
}
