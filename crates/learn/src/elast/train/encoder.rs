//! The encoder `phi` and forward model `h_f`, trained with Eq. 1.

use std::time::Instant;

use elast_sim::dataset::Dataset;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::common::data::{self, Split};
use crate::common::metrics::{Mean, scalar};
use crate::common::nets::{Encoder, MlpNet, OutAct};
use crate::common::seed::{ElastStream, stream, torch_seed};
use crate::common::stage::{
    BatchOut, Restore, Stage, StageReport, batches, run_shuffled, train_batches,
};
use crate::elast::config::{ForwardInit, Precision, TrainConfig};
use crate::error::{LearnError, Result};
use crate::progress::Progress;

/// InfoNCE of Eq. 1 with critic `exp(-||pred_i - target_j||^2)`, the other
/// targets of the batch as negatives; returns (loss, top-1 accuracy).
pub fn infonce(pred: &Tensor, target: &Tensor) -> (Tensor, Tensor) {
    let b = pred.size()[0];
    let logits = -(pred.unsqueeze(1) - target.unsqueeze(0))
        .square()
        .sum_dim_intlist(-1, false, Kind::Float);
    let labels = Tensor::arange(b, (Kind::Int64, Device::Cpu));
    let loss = logits.cross_entropy_for_logits(&labels);
    let top1 = logits
        .argmax(-1, false)
        .eq_tensor(&labels)
        .to_kind(Kind::Float)
        .mean(Kind::Float);
    (loss, top1)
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
}

impl EncoderData<'_> {
    /// Loss of one batch of transitions, with its metrics (loss, InfoNCE,
    /// MSE, top-1, the inverse-dynamics error where it is on, and the
    /// centring penalty where `centre` asks for it). Validation passes
    /// `centre = false`: its batches mix contexts, so their mean latent is
    /// no context's offset, and the kept epoch is chosen on Eq. 1 (with the
    /// inverse term, which means the same on any batch).
    fn batch(&self, enc: &Encoder, hf: &MlpNet, idx: &[usize], centre: bool) -> Result<BatchOut> {
        let b = idx.len() as i64;
        let mut all = idx.to_vec();
        all.extend(idx.iter().map(|t| t + 1));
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

/// Batches of `per_batch` chunks in which a share `share` of each batch's
/// chunks besides its first are the free chunks whose anchors (`z`, one
/// latent per chunk) lie nearest to the first one's, and the rest the next
/// free chunks in the (shuffled) order. The first chunk of a batch is the
/// first free one in order, so the draw stays the epoch's shuffle; a
/// remainder of fewer than `per_batch` chunks sits the epoch out, as in
/// [`Grouping::batches`].
fn neighbour_batches(
    chunks: &[Vec<usize>],
    z: &[Vec<f32>],
    per_batch: usize,
    share: f64,
) -> Vec<Vec<usize>> {
    let n = chunks.len();
    let near = ((per_batch.saturating_sub(1)) as f64 * share).round() as usize;
    let mut used = vec![false; n];
    let mut next = 0usize;
    let mut out = Vec::with_capacity(n / per_batch.max(1));
    let dist =
        |a: &[f32], b: &[f32]| -> f32 { a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum() };
    while out.len() < n / per_batch.max(1) {
        while next < n && used[next] {
            next += 1;
        }
        if next >= n {
            break;
        }
        let seed = next;
        used[seed] = true;
        let mut members = vec![seed];
        let mut free: Vec<(f32, usize)> = (0..n)
            .filter(|&j| !used[j])
            .map(|j| (dist(&z[seed], &z[j]), j))
            .collect();
        if near > 0 && free.len() > near {
            free.select_nth_unstable_by(near - 1, |a, b| a.0.total_cmp(&b.0));
        }
        for &(_, j) in free.iter().take(near) {
            used[j] = true;
            members.push(j);
        }
        let mut k = next;
        while members.len() < per_batch && k < n {
            if !used[k] {
                used[k] = true;
                members.push(k);
            }
            k += 1;
        }
        if members.len() < per_batch {
            break;
        }
        out.push(
            members
                .iter()
                .flat_map(|&m| chunks[m].iter().copied())
                .collect(),
        );
    }
    out
}

/// One key's batches of `b` from `run` (its transitions, in the epoch's
/// order; `z` their latents) in which a share `share` of each batch are
/// pairs: a seed, the next free transition in order, and the free one of
/// another episode whose latent lies nearest to the seed's. The rest are
/// the next free transitions in order. Within one context, another
/// episode rarely passes within a step of the seed's pose, so the nearest
/// latent elsewhere is either a true neighbour a few steps away or a pose
/// the encoder has folded onto the seed (the arm's deep elbow bends of
/// opposite sign); InfoNCE then has to keep the two apart. `run.len() / b`
/// batches at most, as without pairs; a seed with no partner (one episode
/// left) goes in alone.
fn pair_batches(
    run: &[usize],
    z: &[Vec<f32>],
    episode_of: &[i64],
    b: usize,
    share: f64,
) -> Vec<Vec<usize>> {
    let n = run.len();
    let b = b.max(1);
    let pairs = ((b as f64 * share) / 2.0).round() as usize;
    let dist =
        |a: &[f32], c: &[f32]| -> f32 { a.iter().zip(c).map(|(x, y)| (x - y) * (x - y)).sum() };
    let mut used = vec![false; n];
    let mut next = 0usize;
    let mut take_next = |used: &mut [bool]| -> Option<usize> {
        while next < n && used[next] {
            next += 1;
        }
        (next < n).then(|| {
            used[next] = true;
            next
        })
    };
    let mut out = Vec::with_capacity(n / b);
    while out.len() < n / b {
        let mut members = Vec::with_capacity(b);
        for _ in 0..pairs {
            if members.len() + 2 > b {
                break;
            }
            let Some(seed) = take_next(&mut used) else {
                break;
            };
            members.push(run[seed]);
            let partner = (0..n)
                .filter(|&j| !used[j] && episode_of[run[j]] != episode_of[run[seed]])
                .min_by(|&i, &j| dist(&z[seed], &z[i]).total_cmp(&dist(&z[seed], &z[j])));
            if let Some(j) = partner {
                used[j] = true;
                members.push(run[j]);
            }
        }
        while members.len() < b {
            let Some(k) = take_next(&mut used) else {
                break;
            };
            members.push(run[k]);
        }
        if members.len() < b {
            break;
        }
        out.push(members);
    }
    out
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
                ed.batch(&enc, &hf, b, true)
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
                mean.add(&ed.batch(&enc, &hf, b, false)?.1);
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

/// How InfoNCE batches are grouped: transitions sharing a key (their
/// context, or their episode) are cut into chunks of `chunk`, and a batch
/// is `b / chunk` whole chunks.
struct Grouping<'a> {
    key_of: &'a [i64],
    chunk: usize,
    /// What a key is, for the error message.
    kind: GroupKind,
}

#[derive(Clone, Copy)]
enum GroupKind {
    Context,
    Episode,
}

impl<'a> Grouping<'a> {
    /// One context a batch: a batch is one chunk.
    fn contexts(context_of: &'a [i64], b: usize) -> Self {
        Grouping {
            key_of: context_of,
            chunk: b.max(1),
            kind: GroupKind::Context,
        }
    }

    /// Chunks of `chunk` transitions of one episode each.
    fn episodes(episode_of: &'a [i64], chunk: usize) -> Self {
        Grouping {
            key_of: episode_of,
            chunk: chunk.max(1),
            kind: GroupKind::Episode,
        }
    }

    /// This epoch's batches from the (shuffled) `order`: each key's
    /// transitions in their shuffled order, cut into whole chunks (a key's
    /// remainder sits this epoch out), the chunks shuffled and joined
    /// `b / chunk` at a time (a remainder of chunks sits out too). With
    /// `chunk = b` these are one-context batches exactly as before episode
    /// chunks existed (the same draws of `rng`).
    fn batches(&self, order: &[usize], b: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<usize>> {
        let chunks = self.chunks(order, rng);
        let per_batch = (b / self.chunk).max(1);
        chunks
            .chunks_exact(per_batch)
            .map(<[Vec<usize>]>::concat)
            .collect()
    }

    /// Each key's transitions in `order`'s order, keys ascending.
    fn runs(&self, order: &[usize]) -> Vec<Vec<usize>> {
        let mut by_key: std::collections::BTreeMap<i64, Vec<usize>> = Default::default();
        for &t in order {
            by_key.entry(self.key_of[t]).or_default().push(t);
        }
        by_key.into_values().collect()
    }

    /// This epoch's whole chunks, shuffled (see [`Grouping::batches`]).
    fn chunks(&self, order: &[usize], rng: &mut ChaCha8Rng) -> Vec<Vec<usize>> {
        let mut chunks: Vec<Vec<usize>> = self
            .runs(order)
            .iter()
            .flat_map(|ts| ts.chunks_exact(self.chunk).map(<[usize]>::to_vec))
            .collect();
        chunks.shuffle(rng);
        chunks
    }

    /// Refuses, before the first epoch, a grouping that leaves every epoch
    /// without a batch (the encoder would never train).
    fn check(&self, train: &[usize], b: usize) -> Result<()> {
        let mut count: std::collections::BTreeMap<i64, usize> = Default::default();
        for &t in train {
            *count.entry(self.key_of[t]).or_default() += 1;
        }
        let chunks: usize = count.values().map(|n| n / self.chunk).sum();
        if chunks >= (b / self.chunk).max(1) {
            return Ok(());
        }
        let largest = count.values().copied().max().unwrap_or(0);
        Err(LearnError::Data(match self.kind {
            GroupKind::Context => format!(
                "one-context InfoNCE batches (encoder.context_batches) need a context with at \
                 least encoder.stage.batch_size = {b} training transitions, and the largest of \
                 the {} contexts has {largest}: collect more episodes per context, lower the \
                 batch size, or set encoder.context_batches = false",
                count.len()
            ),
            GroupKind::Episode => format!(
                "episode-chunk InfoNCE batches (encoder.episode_chunk = {}; the cable's preset \
                 uses 8) leave no batch of encoder.stage.batch_size = {b}: the {} training \
                 episodes hold at most {largest} transitions each and give {chunks} chunks; \
                 collect more or longer episodes, lower the chunk, or train on the paper's \
                 batches (elast train --episode-chunk 0, or --paper-batches)",
                self.chunk,
                count.len()
            ),
        }))
    }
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
    fn neighbour_batches_join_the_nearest_chunks_and_use_each_once() {
        // 12 chunks of 2 transitions; chunk i's anchor latent is [x_i] with
        // x in two far clusters (even chunks near 0, odd near 100),
        // shuffled so that the order alternates between them.
        let chunks: Vec<Vec<usize>> = (0..12).map(|i| vec![2 * i, 2 * i + 1]).collect();
        let z: Vec<Vec<f32>> = (0..12)
            .map(|i| {
                vec![if i % 2 == 0 {
                    i as f32
                } else {
                    100.0 + i as f32
                }]
            })
            .collect();
        let all = neighbour_batches(&chunks, &z, 3, 1.0);
        assert_eq!(all.len(), 4);
        let mut seen: Vec<usize> = all.concat();
        seen.sort_unstable();
        assert_eq!(seen, (0..24).collect::<Vec<_>>(), "each transition once");
        for b in &all {
            assert_eq!(b.len(), 6);
            // Every chunk of a batch from its first chunk's cluster.
            let cluster = |t: usize| (t / 2) % 2;
            assert!(b.iter().all(|&t| cluster(t) == cluster(b[0])), "{b:?}");
        }
        // With no neighbours the batches are the order's runs of chunks,
        // which alternate clusters.
        let plain = neighbour_batches(&chunks, &z, 3, 0.0);
        assert_eq!(plain[0], vec![0, 1, 2, 3, 4, 5]);
        // Half of the two others: one neighbour, one next in order.
        let half = neighbour_batches(&chunks, &z, 3, 0.5);
        assert_eq!(half[0], vec![0, 1, 4, 5, 2, 3]);
    }

    #[test]
    fn context_batches_hold_one_context_each_and_whole_batches_only() {
        use rand::SeedableRng;
        // 3 contexts of 10, 7 and 4 frames; batches of 4.
        let context_of: Vec<i64> = (0..21)
            .map(|t| [0, 1, 2][(t >= 10) as usize + (t >= 17) as usize])
            .collect();
        let order: Vec<usize> = (0..21).rev().collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let bs = Grouping::contexts(&context_of, 4).batches(&order, 4, &mut rng);
        assert_eq!(bs.len(), 2 + 1 + 1);
        for b in &bs {
            assert_eq!(b.len(), 4);
            assert!(
                b.iter().all(|&t| context_of[t] == context_of[b[0]]),
                "{b:?}"
            );
        }
    }

    #[test]
    fn pair_batches_pair_each_seed_with_its_nearest_latent_of_another_episode() {
        // 8 transitions of one context: episodes 0 and 1, four each. Latents
        // on a line; transition t of episode 0 has its nearest other-episode
        // latent at t + 4 (1.0 away), while its own episode's next frame
        // lies 0.5 away and must not be chosen.
        let run: Vec<usize> = vec![0, 1, 2, 3, 4, 5, 6, 7];
        let episode_of: Vec<i64> = vec![0, 0, 0, 0, 1, 1, 1, 1];
        let z: Vec<Vec<f32>> = [0.0, 10.5, 20.5, 30.5, 1.0, 11.5, 21.5, 31.5]
            .iter()
            .map(|&x| vec![x])
            .collect();
        // Whole batches of pairs: {0, 4, 1, 5} and {2, 6, 3, 7}.
        let all = pair_batches(&run, &z, &episode_of, 4, 1.0);
        assert_eq!(all, vec![vec![0, 4, 1, 5], vec![2, 6, 3, 7]]);
        // Half a batch of pairs: one pair and two in order.
        let half = pair_batches(&run, &z, &episode_of, 4, 0.5);
        assert_eq!(half, vec![vec![0, 4, 1, 2], vec![3, 7, 5, 6]]);
        // No share: the run's order, cut into whole batches.
        let none = pair_batches(&run, &z, &episode_of, 3, 0.0);
        assert_eq!(none, vec![vec![0, 1, 2], vec![3, 4, 5]]);
        // One episode only: seeds go in alone.
        let alone = pair_batches(&run[..4], &z[..4], &episode_of, 2, 1.0);
        assert_eq!(alone, vec![vec![0, 1], vec![2, 3]]);
    }

    #[test]
    fn runs_keep_each_contexts_transitions_in_the_orders_order() {
        // The one-context neighbour batches are built per run: every
        // transition once, in its own context's run, in the shuffled order.
        let context_of: Vec<i64> = vec![2, 0, 2, 1, 0, 2];
        let order = vec![5, 1, 0, 4, 3, 2];
        let runs = Grouping::contexts(&context_of, 2).runs(&order);
        assert_eq!(runs, vec![vec![1, 4], vec![3], vec![5, 0, 2]]);
    }

    #[test]
    fn contexts_too_small_for_one_batch_are_refused_by_name() {
        // 3 contexts of 3 frames each; a batch of 4 fits none of them.
        let context_of: Vec<i64> = (0..9).map(|t| t / 3).collect();
        let train: Vec<usize> = (0..9).collect();
        let e = Grouping::contexts(&context_of, 4)
            .check(&train, 4)
            .expect_err("too small");
        let msg = e.to_string();
        assert!(msg.contains("batch_size = 4"), "{msg}");
        assert!(msg.contains("has 3"), "{msg}");
        assert!(Grouping::contexts(&context_of, 3).check(&train, 3).is_ok());
    }

    #[test]
    fn episode_chunks_are_whole_runs_of_one_episode_joined_into_full_batches() {
        use rand::SeedableRng;
        // 5 episodes of 7 transitions; chunks of 3, batches of 6 (2 chunks).
        let episode_of: Vec<i64> = (0..35).map(|t| t / 7).collect();
        let order: Vec<usize> = (0..35).collect();
        let g = Grouping::episodes(&episode_of, 3);
        let bs = g.batches(&order, 6, &mut ChaCha8Rng::seed_from_u64(2));
        // 2 chunks an episode (the 7th transition sits out): 10 chunks, 5 batches.
        assert_eq!(bs.len(), 5);
        let mut seen = std::collections::BTreeSet::new();
        for b in &bs {
            assert_eq!(b.len(), 6);
            for c in b.chunks(3) {
                assert!(
                    c.iter().all(|&t| episode_of[t] == episode_of[c[0]]),
                    "{b:?}"
                );
            }
            for &t in b {
                assert!(seen.insert(t), "transition {t} twice");
            }
        }
        // Episodes shorter than a chunk give no batch, and that is refused.
        let e = Grouping::episodes(&episode_of, 8)
            .check(&order, 8)
            .expect_err("too short");
        assert!(e.to_string().contains("encoder.episode_chunk = 8"), "{e}");
        assert!(g.check(&order, 6).is_ok());
    }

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
}
