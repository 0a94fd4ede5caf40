//! The dynamics ensemble `H_f` (k members, bootstrap) on frozen latents.

use rand::RngExt;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::common::data;
use crate::common::metrics::{metrics, scalar};
use crate::common::nets::{MlpNet, OutAct};
use crate::common::seed::{ElastStream, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, run_stage, train_batches};
use crate::elast::config::TrainConfig;
use crate::elast::latents::Latents;
use crate::error::{LearnError, Result};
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
    let h = ec.rollout_steps;
    // The transitions a member's rollout may start from: every training one
    // for the one-step loss, else those with `h` more steps in the episode.
    let starts = rollout_starts(lat, &lat.train, h)?;
    let val_starts = rollout_starts(lat, &lat.val, h).ok();
    let n = starts.len();
    // Member m trains on its own bootstrap resample (positions in `starts`,
    // which for one step are the rows of x_tr), of transitions or, with
    // `bootstrap_contexts`, of contexts (`context_resample`).
    let by_context = context_groups(lat, &starts).filter(|g| ec.bootstrap_contexts && g.len() > 1);
    let mut member_idx: Vec<Vec<usize>> = (0..k)
        .map(|_| match (&by_context, ec.bootstrap) {
            (Some(groups), true) => context_resample(groups, n, &mut rng),
            (None, true) => (0..n).map(|_| rng.random_range(0..n)).collect(),
            (_, false) => (0..n).collect(),
        })
        .collect();
    let b = st.batch_size.min(n);
    let steps = n / b;
    // Per-dimension std of the training noise on `c` (none without it).
    let c_noise = (ec.context_noise > 0.0 && dc > 0).then(|| &lat.c_std * ec.context_noise);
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
                if h > 1 {
                    let abs: Vec<usize> = idx.iter().map(|&i| starts[i]).collect();
                    let loss = rollout_sq_error(&net, lat, &abs, k, h, c_noise.as_ref()) * k as f64;
                    let l = scalar(&loss) / k as f64;
                    return Ok((loss, vec![("loss", l)]));
                }
                let it = data::index_tensor(&idx);
                let mut x = x_tr.index_select(0, &it).view([k as i64, b as i64, -1]);
                if let Some(sd) = &c_noise {
                    let noise =
                        Tensor::randn([k as i64, b as i64, dc as i64], (Kind::Float, Device::Cpu))
                            * sd;
                    let zeros = Tensor::zeros(
                        [k as i64, b as i64, (d + da) as i64],
                        (Kind::Float, Device::Cpu),
                    );
                    x += Tensor::cat(&[zeros, noise], -1);
                }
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
            let mut m = vec![
                ("loss", scalar(&member)),
                ("mean_mse", scalar(&ens)),
                ("uncertainty", scalar(&unc)),
            ];
            // With a rollout loss, the kept epoch is the one whose members
            // roll out best on the validation episodes (the one-step MSE
            // stays beside it).
            if let (true, Some(vs)) = (h > 1, val_starts.as_ref()) {
                let all: Vec<usize> = (0..k).flat_map(|_| vs.iter().copied()).collect();
                let roll = tch::no_grad(|| rollout_sq_error(&net, lat, &all, k, h, None));
                m[0] = ("loss", scalar(&roll));
                m.push(("one_step_loss", scalar(&member)));
            }
            Ok(metrics(&m))
        },
    )?;
    net.fold();
    Ok((net, report))
}

/// The positions in `starts` grouped by their transition's context, in
/// order of first appearance (`None` without any).
fn context_groups(lat: &Latents, starts: &[usize]) -> Option<Vec<Vec<usize>>> {
    let mut slot = std::collections::HashMap::new();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (p, &t) in starts.iter().enumerate() {
        let c = *lat.ctx.get(t)?;
        let g = *slot.entry(c).or_insert_with(|| {
            groups.push(Vec::new());
            groups.len() - 1
        });
        groups[g].push(p);
    }
    (!groups.is_empty()).then_some(groups)
}

/// A two-stage bootstrap of `n` positions: draw as many contexts as there
/// are, with replacement, then `n` positions uniformly from the pooled
/// transitions of the drawn ones (a context drawn twice weighs twice).
fn context_resample(groups: &[Vec<usize>], n: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let drawn: Vec<&Vec<usize>> = (0..groups.len())
        .map(|_| &groups[rng.random_range(0..groups.len())])
        .collect();
    let total: usize = drawn.iter().map(|g| g.len()).sum();
    (0..n)
        .map(|_| {
            let mut i = rng.random_range(0..total);
            for g in &drawn {
                if i < g.len() {
                    return g[i];
                }
                i -= g.len();
            }
            unreachable!("i < total")
        })
        .collect()
}

/// The transitions of `idx` a rollout of `h` steps can start from: those
/// whose episode records `h` more actions (all of them for one step).
fn rollout_starts(lat: &Latents, idx: &[usize], h: usize) -> Result<Vec<usize>> {
    let starts: Vec<usize> = idx
        .iter()
        .copied()
        .filter(|&t| t + h <= lat.last[t])
        .collect();
    if starts.is_empty() {
        return Err(LearnError::Data(format!(
            "ensemble.rollout_steps = {h}: no episode has {h} transitions after a start; \
             lower it below the episode length"
        )));
    }
    Ok(starts)
}

/// Each member rolled out on its own predictions from the latents of its
/// rows of `idx` (`k` member-major blocks of start transitions) along the
/// `h` recorded actions: the mean over members, rows and steps of the
/// squared latent error. `c_noise`: per-dimension std of noise on each
/// rollout's context code (one draw per rollout, training only).
fn rollout_sq_error(
    net: &MlpNet,
    lat: &Latents,
    idx: &[usize],
    k: usize,
    h: usize,
    c_noise: Option<&Tensor>,
) -> Tensor {
    let rows = (idx.len() / k) as i64;
    // Explicit widths: a context-free env's `c` has none, and -1 cannot be
    // inferred for an empty tensor.
    let shape = |t: &Tensor| [k as i64, rows, t.size()[1]];
    let shifted = |s: usize| -> Vec<usize> { idx.iter().map(|t| t + s).collect() };
    let mut c = lat.rows(&lat.c, idx).view(shape(&lat.c));
    if let Some(sd) = c_noise {
        c = &c + c.randn_like() * sd;
    }
    let mut z = lat.rows(&lat.z, idx).view(shape(&lat.z));
    let mut total = Tensor::zeros([], (Kind::Float, Device::Cpu));
    for s in 0..h {
        let a = lat.rows(&lat.a, &shifted(s)).view(shape(&lat.a));
        z = &z + net.forward(&Tensor::cat(&[&z, &a, &c], -1));
        let target = lat.rows(&lat.z, &shifted(s + 1)).view(shape(&lat.z));
        total += (&z - target)
            .square()
            .sum_dim_intlist(-1, false, Kind::Float)
            .mean(Kind::Float);
    }
    total / h as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_context_resample_draws_whole_contexts_and_leaves_about_a_third_out() {
        // 200 contexts of 5 positions each.
        let groups: Vec<Vec<usize>> = (0..200).map(|c| (5 * c..5 * c + 5).collect()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let draw = context_resample(&groups, 1000, &mut rng);
        assert_eq!(draw.len(), 1000);
        let mut seen = [false; 200];
        for &p in &draw {
            assert!(p < 1000, "{p} is no position");
            seen[p / 5] = true;
        }
        // A bootstrap of 200 contexts misses each with probability
        // (1 - 1/200)^200 = 0.37 (73 expected, std 7); 1000 positions
        // drawn from the pooled 1000 of the 200 draws reach nearly all of
        // the drawn contexts.
        let missed = seen.iter().filter(|s| !**s).count();
        assert!((50..=100).contains(&missed), "{missed} contexts missed");
        // A per-transition bootstrap of the same size misses few contexts:
        // the two differ in what they leave out, which is the point.
        let n = 1000;
        let flat: Vec<usize> = (0..n).map(|_| rng.random_range(0..n)).collect();
        let mut seen_flat = [false; 200];
        for &p in &flat {
            seen_flat[p / 5] = true;
        }
        assert!(seen_flat.iter().filter(|s| !**s).count() < 10);
    }
}
