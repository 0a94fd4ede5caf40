//! The encoder `phi` and forward model `h_f`, trained with Eq. 1.

use std::time::Instant;

use elast_sim::dataset::Dataset;
use rand::RngExt;
use rand::seq::SliceRandom;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use super::batches::{GroupKind, Grouping, neighbour_batches, pair_batches};
use crate::common::data::{self, Split};
use crate::common::metrics::{Mean, scalar};
use crate::common::nets::{Encoder, MlpNet, OutAct};
use crate::common::seed::{ElastStream, stream, torch_seed};
use crate::common::stage::{
    BatchOut, Restore, Stage, StageReport, batches, run_shuffled, train_batches,
};
use crate::elast::config::{ForwardInit, LagScale, Precision, TrainConfig};
use crate::error::{LearnError, Result};
use crate::progress::Progress;

/// InfoNCE of Eq. 1 with critic `exp(-||pred_i - target_j||^2)`, the other
/// targets of the batch as negatives; returns (loss, top-1 accuracy).
pub fn infonce(pred: &Tensor, target: &Tensor) -> (Tensor, Tensor) {
    let b = pred.size()[0];
    let logits = -(pred.unsqueeze(1) - target.unsqueeze(0))
        .square()
        .sum_dim_intlist(-1, false, Kind::Float);
    diagonal_cross_entropy(&logits, b)
}

/// Cross-entropy of `[b, b]` logits whose row `i` has its positive in
/// column `i`, with the top-1 accuracy.
fn diagonal_cross_entropy(logits: &Tensor, b: i64) -> (Tensor, Tensor) {
    let labels = Tensor::arange(b, (Kind::Int64, Device::Cpu));
    let loss = logits.cross_entropy_for_logits(&labels);
    let top1 = logits
        .argmax(-1, false)
        .eq_tensor(&labels)
        .to_kind(Kind::Float)
        .mean(Kind::Float);
    (loss, top1)
}

/// The multi-step InfoNCE of `encoder.lag_weight`: row `i` must pick its
/// own `k_i`-step frame `zk_i` out of the batch's, with critic
/// `exp(-||z_i - zk_j||^2 / w_i)` and no action, `w_i` the critic's width
/// for lag `k_i` (`k_i`, or `k_i` times the mean squared step under
/// `encoder.lag_scale = step`); returns (loss, top-1).
fn lagged_infonce(z: &Tensor, zk: &Tensor, width: &Tensor) -> (Tensor, Tensor) {
    let b = z.size()[0];
    let logits =
        -(z.unsqueeze(1) - zk.unsqueeze(0))
            .square()
            .sum_dim_intlist(-1, false, Kind::Float)
            / width.unsqueeze(1);
    diagonal_cross_entropy(&logits, b)
}

/// The multi-step critic's width for each row's lag (`encoder.lag_scale`):
/// the lag itself, or the lag times the batch's mean squared one-step
/// distance `||z1 - z0||^2`, with its gradient, so that the term is
/// unchanged by any scaling of the latent.
fn lag_widths(lags: &[usize], z0: &Tensor, z1: &Tensor, scale: LagScale) -> Tensor {
    let k: Vec<f32> = lags.iter().map(|&k| k as f32).collect();
    let k = Tensor::from_slice(&k);
    match scale {
        LagScale::Unit => k,
        LagScale::Step => {
            let step2 = (z1 - z0)
                .square()
                .sum_dim_intlist(-1, false, Kind::Float)
                .mean(Kind::Float)
                .clamp_min(1e-6);
            k * step2
        }
    }
}

/// Each transition's lag for the multi-step term: `draw(t, max)` picks one
/// in `2..=max` for transition `t`, cut at its episode's end (transition
/// `t` has frame `t + 1` in its episode, so a lag is at least 1).
fn lags_of(
    idx: &[usize],
    episode: &[i64],
    max_lag: usize,
    mut draw: impl FnMut(usize, usize) -> usize,
) -> Vec<usize> {
    idx.iter()
        .map(|&t| {
            let want = draw(t, max_lag);
            let mut k = 1;
            while k < want && episode.get(t + k + 1) == Some(&episode[t]) {
                k += 1;
            }
            k
        })
        .collect()
}

/// The encoder stage's inputs.
struct EncoderData<'a> {
    ds: &'a Dataset,
    actions: Tensor,
    /// `[T, dc]` context code of every frame.
    frame_c: Option<Tensor>,
    precision: Precision,
    mse_weight: f64,
    centre_weight: f64,
    /// The inverse-dynamics head and its weight (`encoder.inverse_weight`).
    inverse: Option<(MlpNet, f64)>,
    /// The multi-step term's weight and longest lag (`encoder.lag_weight`,
    /// `encoder.lag_steps`).
    lag: Option<(f64, usize)>,
    /// The multi-step critic's width (`encoder.lag_scale`).
    lag_scale: LagScale,
}

impl EncoderData<'_> {
    /// Loss of one batch of transitions, with its metrics (loss, InfoNCE,
    /// MSE, top-1, the inverse-dynamics error where it is on, and the
    /// centring penalty where `centre` asks for it). Validation passes
    /// `centre = false`: its batches mix contexts, so their mean latent is
    /// no context's offset, and the kept epoch is chosen on Eq. 1 (with the
    /// inverse and multi-step terms, which mean the same on any batch; the
    /// latter on lags fixed by the transition). `lags` holds each
    /// transition's lag for the multi-step term (where it is on). Two rows
    /// may share their lagged frame (one episode, `t + k` alike): each then
    /// counts the other's copy of its positive as a negative, which keeps
    /// their loss at `ln 2` or above and pushes nothing apart.
    fn batch(
        &self,
        enc: &Encoder,
        hf: &MlpNet,
        idx: &[usize],
        lags: &[usize],
        centre: bool,
    ) -> Result<BatchOut> {
        let b = idx.len() as i64;
        let mut all = idx.to_vec();
        all.extend(idx.iter().map(|t| t + 1));
        let lagged = self.lag.is_some() && lags.len() == idx.len();
        if lagged {
            all.extend(idx.iter().zip(lags).map(|(t, k)| t + k));
        }
        // Channels-last (the dataset's own NHWC layout) is what oneDNN's
        // convolutions are fastest on, in f32 too: 930 against 730 pairs/s
        // for NCHW on the 2-core development machine.
        let x = data::frames(self.ds, &all, false)?;
        let c = self
            .frame_c
            .as_ref()
            .map(|fc| fc.index_select(0, &data::index_tensor(&all)));
        let z = enc.forward(&x, c.as_ref(), self.precision);
        let (z0, z1) = (z.narrow(0, 0, b), z.narrow(0, b, b));
        let a = self.actions.index_select(0, &data::index_tensor(idx));
        let mut parts = vec![z0.shallow_clone(), a.shallow_clone()];
        if let Some(c) = &c {
            parts.push(c.narrow(0, 0, b));
        }
        let pred = &z0 + hf.forward1(&Tensor::cat(&parts, 1));
        let (nce, top1) = infonce(&pred, &z1);
        // Eq. 1's squared error, as a squared norm (the critic's scale).
        let mse = (&pred - &z1)
            .square()
            .sum_dim_intlist(-1, false, Kind::Float)
            .mean(Kind::Float);
        let mut loss = &nce + &mse * self.mse_weight;
        let mut metrics = vec![
            ("infonce", scalar(&nce)),
            ("mse", scalar(&mse)),
            ("top1", scalar(&top1)),
        ];
        if let (true, Some((w, _))) = (lagged, self.lag) {
            let zk = z.narrow(0, 2 * b, b);
            let width = lag_widths(lags, &z0, &z1, self.lag_scale);
            metrics.push(("lag_width", scalar(&width.mean(Kind::Float))));
            let (nce, top1) = lagged_infonce(&z0, &zk, &width);
            metrics.push(("lag_infonce", scalar(&nce)));
            metrics.push(("lag_top1", scalar(&top1)));
            loss += nce * w;
        }
        if let Some((inv, w)) = &self.inverse {
            // The action from the pair of latents; its error reaches the
            // encoder through both frames.
            let a_hat = inv.forward1(&Tensor::cat(&[&z0, &z1], 1));
            let inverse = (a_hat - &a)
                .square()
                .sum_dim_intlist(-1, false, Kind::Float)
                .mean(Kind::Float);
            metrics.push(("inverse", scalar(&inverse)));
            loss += inverse * *w;
        }
        if centre && self.centre_weight > 0.0 {
            // The squared norm of the context's mean latent, estimated
            // without bias from the batch's first frames: `|mean|^2` minus
            // the sampling noise `tr(cov) / b` it carries, so that the
            // penalty does not also shrink the spread. Either way it bends
            // the arm's embedding on planar-robot (README, "Design
            // choices"), which is why it is off by default.
            let mean = z0.mean_dim(0, false, Kind::Float);
            let noise = z0
                .var_dim(0, true, false)
                .sum(Kind::Float)
                .divide_scalar(b as f64);
            let centre = mean.square().sum(Kind::Float) - noise;
            metrics.push(("centre", scalar(&centre)));
            loss += centre * self.centre_weight;
        }
        metrics.insert(0, ("loss", scalar(&loss)));
        Ok((loss, metrics))
    }
}

impl EncoderData<'_> {
    /// The latents of frames `idx` under the encoder as it is (no
    /// gradient), one row of the returned `[n][d]` each, in chunks of 256
    /// frames so that a whole epoch's anchors never sit in memory at once.
    fn encode(&self, enc: &Encoder, idx: &[usize]) -> Result<Vec<Vec<f32>>> {
        let mut out = Vec::with_capacity(idx.len());
        for part in idx.chunks(256) {
            let x = data::frames(self.ds, part, false)?;
            let c = self
                .frame_c
                .as_ref()
                .map(|fc| fc.index_select(0, &data::index_tensor(part)));
            let z = tch::no_grad(|| enc.forward(&x, c.as_ref(), self.precision));
            let rows: Vec<Vec<f32>> = Vec::<Vec<f32>>::try_from(z.to_kind(Kind::Float))
                .map_err(|e| LearnError::Config(format!("reading latents: {e}")))?;
            out.extend(rows);
        }
        Ok(out)
    }
}

/// Encoder, forward model, report, and (top-1, InfoNCE, chance) on validation.
type EncoderOutcome = (Encoder, MlpNet, StageReport, (f64, f64, f64));

#[allow(clippy::too_many_arguments)]
pub(super) fn train_encoder(
    ds: &Dataset,
    cfg: &TrainConfig,
    split: &Split,
    latent_dim: usize,
    dc: usize,
    actions: &Tensor,
    frame_c: Option<&Tensor>,
    progress: Progress,
) -> Result<EncoderOutcome> {
    let ec = &cfg.encoder;
    let st = &ec.stage;
    torch_seed(cfg.seed, ElastStream::Encoder);
    let vs = VarStore::new(Device::Cpu);
    let enc = Encoder::new(&(vs.root() / "encoder"), ds.meta.image_size, latent_dim, dc)?;
    let hf = MlpNet::new(
        &(vs.root() / "forward"),
        1,
        &cfg.mlp_dims(latent_dim + ds.meta.action_dim + dc, latent_dim),
        OutAct::Identity,
    );
    let mut enc = enc;
    let mut hf = hf;
    // h_f starts as "no change" (pred = z_t) unless asked otherwise:
    // consecutive frames are near each other in any encoder, so the
    // positives are right from the start.
    if ec.forward_init == ForwardInit::NoChange {
        hf.scale_last_layer(0.0);
    }
    {
        let probe = data::probe(
            &split.train,
            &mut stream(cfg.seed, ElastStream::EncoderProbe),
        );
        let x = data::frames(ds, &probe, true)?;
        let c = frame_c.map(|fc| fc.index_select(0, &data::index_tensor(&probe)));
        enc.spread_latents(&x, c.as_ref());
    }
    // Every InfoNCE batch from one context (context envs with
    // `context_batches`).
    let one_context = ec.context_batches && ds.meta.context_dim > 0;
    let ed = EncoderData {
        ds,
        actions: actions.shallow_clone(),
        frame_c: frame_c.map(Tensor::shallow_clone),
        precision: ec.precision,
        mse_weight: ec.mse_weight,
        // The penalty is a context's offset only when a batch is one
        // context; on mixed batches (no context, or the paper's batches)
        // it stays off.
        centre_weight: if one_context { ec.centre_weight } else { 0.0 },
        inverse: (ec.inverse_weight > 0.0).then(|| {
            let inv = MlpNet::new(
                &(vs.root() / "inverse"),
                1,
                &cfg.mlp_dims(2 * latent_dim, ds.meta.action_dim),
                OutAct::Identity,
            );
            (inv, ec.inverse_weight)
        }),
        lag: (ec.lag_weight > 0.0).then_some((ec.lag_weight, ec.lag_steps)),
        lag_scale: ec.lag_scale,
    };
    // The multi-step term's lags: drawn afresh for every training batch
    // from their own stream (the batch order stays that of the term off),
    // fixed by the transition on validation, so that epochs compare.
    let mut lag_rng = stream(cfg.seed, ElastStream::EncoderLag);
    let train_lags = |b: &[usize], rng: &mut rand_chacha::ChaCha8Rng| match ed.lag {
        Some((_, max)) => lags_of(b, &ds.episode, max, |_, m| rng.random_range(2..=m)),
        None => Vec::new(),
    };
    let val_lags = |b: &[usize]| match ed.lag {
        Some((_, max)) => lags_of(b, &ds.episode, max, |t, m| 2 + t % (m - 1)),
        None => Vec::new(),
    };
    let mut rng = stream(cfg.seed, ElastStream::Encoder);
    let mut order = split.train.clone();
    let mut val_order = split.val.clone();
    val_order.shuffle(&mut stream(cfg.seed, ElastStream::EncoderVal));
    // Hard negatives from the batch's own groups: one context a batch
    // (context envs with `context_batches`), or chunks of single episodes
    // (`episode_chunk`); otherwise the paper's batches over all the data.
    let groups = match (one_context, ec.episode_chunk) {
        (true, 0) => Some(Grouping::contexts(&ds.context_id, st.batch_size)),
        (false, 0) => None,
        (false, chunk) => Some(Grouping::episodes(&ds.episode, chunk)),
        (true, _) => {
            return Err(LearnError::Config(format!(
                "encoder.episode_chunk = {} with one-context batches on {}: pick one \
                 (set encoder.episode_chunk = 0, or encoder.context_batches = false)",
                ec.episode_chunk, ds.meta.env
            )));
        }
    };
    if let Some(g) = &groups {
        g.check(&order, st.batch_size)?;
    } else if ec.neighbour_share > 0.0 {
        return Err(LearnError::Config(format!(
            "encoder.neighbour_share = {} needs grouped InfoNCE batches, and {} has none: \
             set encoder.episode_chunk > 0 (or, on a context env, encoder.context_batches = \
             true), or encoder.neighbour_share = 0",
            ec.neighbour_share, ds.meta.env
        )));
    }
    let steps = batches(&order, st.batch_size).len();
    let val_batch = st.batch_size.min(val_order.len());
    let mut last_val = (0.0, 0.0);
    let report = run_shuffled(
        Stage::new("encoder", st, steps, Restore::Trainable, &vs, progress),
        (&mut order, &mut rng),
        |opt, bar, order, rng| {
            let t = Instant::now();
            let mut pairs = 0usize;
            let grouped;
            let epoch_batches = match &groups {
                Some(g) if ec.neighbour_share > 0.0 => {
                    grouped = match g.kind {
                        GroupKind::Episode => {
                            let chunks = g.chunks(order, rng);
                            let anchors: Vec<usize> = chunks.iter().map(|c| c[0]).collect();
                            let z = ed.encode(&enc, &anchors)?;
                            neighbour_batches(
                                &chunks,
                                &z,
                                (st.batch_size / g.chunk).max(1),
                                ec.neighbour_share,
                            )
                        }
                        // One context a batch, in which seeds bring their
                        // nearest latents from the context's other
                        // episodes: the poses the encoder may have folded
                        // onto them.
                        GroupKind::Context => {
                            let mut all = Vec::new();
                            for run in g.runs(order) {
                                let z = ed.encode(&enc, &run)?;
                                all.extend(pair_batches(
                                    &run,
                                    &z,
                                    &ds.episode,
                                    st.batch_size,
                                    ec.neighbour_share,
                                ));
                            }
                            all.shuffle(rng);
                            all
                        }
                    };
                    grouped.iter().map(Vec::as_slice).collect()
                }
                Some(g) => {
                    grouped = g.batches(order, st.batch_size, rng);
                    grouped.iter().map(Vec::as_slice).collect()
                }
                None => batches(order, st.batch_size),
            };
            let mut m = train_batches(opt, bar, epoch_batches, |b| {
                pairs += b.len();
                let lags = train_lags(b, &mut lag_rng);
                ed.batch(&enc, &hf, b, &lags, true)
            })?;
            m.insert(
                "pairs_per_s".into(),
                pairs as f64 / t.elapsed().as_secs_f64(),
            );
            Ok(m)
        },
        |epoch| {
            let mut mean = Mean::default();
            for b in batches(&val_order, val_batch) {
                mean.add(&ed.batch(&enc, &hf, b, &val_lags(b), false)?.1);
            }
            let m = mean.finish();
            let (nce, top1) = (m["infonce"], m["top1"]);
            last_val = (top1, nce);
            check_collapse(epoch, nce, top1, val_batch)?;
            Ok(m)
        },
    )?;
    // The kept epoch's numbers (the last validation may be a later epoch).
    let best = report.best().cloned().unwrap_or_default();
    let top1 = best.get("top1").copied().unwrap_or(last_val.0);
    let nce = best.get("infonce").copied().unwrap_or(last_val.1);
    check_collapse(usize::MAX, nce, top1, val_batch)?;
    Ok((enc, hf, report, (top1, nce, 1.0 / val_batch as f64)))
}

/// The collapsed solution maps every image to one point: InfoNCE then sits
/// at `ln B` and top-1 at chance `1 / B`. Give it two epochs to leave that
/// plateau; after that, or at the end, fail loudly.
fn check_collapse(epoch: usize, nce: f64, top1: f64, batch: usize) -> Result<()> {
    let b = batch as f64;
    let chance = 1.0 / b;
    if epoch >= 2 && nce > 0.97 * b.ln() && top1 < 2.0 * chance {
        return Err(LearnError::Collapsed(format!(
            "after epoch {} the validation InfoNCE loss is {nce:.4} (ln B = {:.4}) and the \
             top-1 accuracy {top1:.4} (chance {chance:.4}): every image maps to about the \
             same latent. Try another seed, a lower learning rate or a lower mse_weight.",
            if epoch == usize::MAX {
                "the last".to_string()
            } else {
                epoch.to_string()
            },
            b.ln()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collapse_is_detected_after_the_grace_epochs() {
        let ln_b = (128f64).ln();
        assert!(check_collapse(1, 0.999 * ln_b, 1.0 / 128.0, 128).is_ok());
        let e = check_collapse(2, 0.999 * ln_b, 1.0 / 128.0, 128).expect_err("collapsed");
        assert!(matches!(e, LearnError::Collapsed(_)));
        assert!(e.to_string().contains("same latent"));
        assert!(check_collapse(usize::MAX, 0.99 * ln_b, 0.0, 128).is_err());
        // Slow but learning: loss still high, accuracy well above chance.
        assert!(check_collapse(3, 0.98 * ln_b, 0.1, 128).is_ok());
        assert!(check_collapse(3, 2.0, 0.5, 128).is_ok());
    }

    #[test]
    fn infonce_of_perfect_and_collapsed_predictions() {
        let t = Tensor::from_slice(&[0.0f32, 0.0, 10.0, 0.0, 0.0, 10.0, 10.0, 10.0]).view([4, 2]);
        let (loss, top1) = infonce(&t, &t);
        assert!(scalar(&loss) < 1e-6);
        assert_eq!(scalar(&top1), 1.0);
        let z = Tensor::zeros([4, 2], (Kind::Float, Device::Cpu));
        let (loss, _) = infonce(&z, &z);
        assert!((scalar(&loss) - (4f64).ln()).abs() < 1e-6);
    }

    #[test]
    fn lags_stop_at_the_episode_end() {
        // Two episodes of 5 frames: transitions 0..=3 and 5..=8.
        let episode = [0i64, 0, 0, 0, 0, 1, 1, 1, 1, 1];
        let lags = lags_of(&[0, 1, 2, 3, 5, 8], &episode, 8, |_, m| m);
        // From frame t the episode's last frame lies 4 - t steps on.
        assert_eq!(lags, vec![4, 3, 2, 1, 4, 1]);
        let lags = lags_of(&[0, 5], &episode, 8, |_, _| 2);
        assert_eq!(lags, vec![2, 2]);
    }

    #[test]
    fn lagged_infonce_prefers_the_own_lagged_frame_and_widens_with_the_lag() {
        let z = Tensor::from_slice(&[0.0f32, 0.0, 2.0, 0.0, 0.0, 2.0]).view([3, 2]);
        let zk = &z + 0.5;
        let (good, top1) = lagged_infonce(&z, &zk, &Tensor::from_slice(&[1.0f32, 1.0, 1.0]));
        assert_eq!(scalar(&top1), 1.0);
        // Swapped targets: every row's own frame is the far one.
        let swapped = zk.index_select(0, &Tensor::from_slice(&[1i64, 2, 0]));
        let (bad, top1) = lagged_infonce(&z, &swapped, &Tensor::from_slice(&[1.0f32, 1.0, 1.0]));
        assert!(scalar(&bad) > scalar(&good) + 3.0);
        assert_eq!(scalar(&top1), 0.0);
        // A longer lag divides the squared distances: the same frames give
        // a softer (higher) loss, still above chance.
        let (wide, _) = lagged_infonce(&z, &zk, &Tensor::from_slice(&[8.0f32, 8.0, 8.0]));
        assert!(scalar(&wide) > scalar(&good));
        assert!(scalar(&wide) < (3f64).ln());
    }

    #[test]
    fn the_step_scaled_lag_critic_ignores_the_latent_scale() {
        let z0 = Tensor::from_slice(&[0.0f32, 0.0, 2.0, 0.0, 0.0, 2.0]).view([3, 2]);
        let z1 = &z0 + 0.3;
        let zk = &z0 + 0.8;
        let lags = [2, 4, 8];
        let loss = |scale: f64, how: LagScale| {
            let (a, b, c) = (&z0 * scale, &z1 * scale, &zk * scale);
            scalar(&lagged_infonce(&a, &c, &lag_widths(&lags, &a, &b, how)).0)
        };
        // Step-scaled: one loss at every scale of the latent.
        let base = loss(1.0, LagScale::Step);
        for f in [0.1, 3.0, 10.0] {
            assert!((loss(f, LagScale::Step) - base).abs() < 1e-4, "scale {f}");
        }
        // The unit critic's loss moves with the scale (here a larger latent
        // lowers it): the pull on the scale that the step width removes.
        assert!(loss(3.0, LagScale::Unit) < loss(1.0, LagScale::Unit) - 0.1);
        // The widths: the lags, or the lags times the mean squared step
        // (2 x 0.3^2 = 0.18).
        let unit: Vec<f32> =
            Vec::try_from(lag_widths(&lags, &z0, &z1, LagScale::Unit)).expect("f32");
        assert_eq!(unit, vec![2.0, 4.0, 8.0]);
        let step: Vec<f32> =
            Vec::try_from(lag_widths(&lags, &z0, &z1, LagScale::Step)).expect("f32");
        for (w, k) in step.iter().zip([2.0f32, 4.0, 8.0]) {
            assert!((w - 0.18 * k).abs() < 1e-5, "{w} against {}", 0.18 * k);
        }
    }
}
