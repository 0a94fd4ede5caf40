//! How the encoder's InfoNCE batches are drawn: one context a batch,
//! chunks of single episodes, and the hard-negative variants of either
//! (latent-neighbour chunks, nearest-latent pairs).

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::error::{LearnError, Result};

/// Batches of `per_batch` chunks in which a share `share` of each batch's
/// chunks besides its first are the free chunks whose anchors (`z`, one
/// latent per chunk) lie nearest to the first one's, and the rest the next
/// free chunks in the (shuffled) order. The first chunk of a batch is the
/// first free one in order, so the draw stays the epoch's shuffle; a
/// remainder of fewer than `per_batch` chunks sits the epoch out, as in
/// [`Grouping::batches`].
pub(super) fn neighbour_batches(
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
pub(super) fn pair_batches(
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

/// How InfoNCE batches are grouped: transitions sharing a key (their
/// context, or their episode) are cut into chunks of `chunk`, and a batch
/// is `b / chunk` whole chunks.
pub(super) struct Grouping<'a> {
    key_of: &'a [i64],
    pub(super) chunk: usize,
    /// What a key is, for the error message.
    pub(super) kind: GroupKind,
}

#[derive(Clone, Copy)]
pub(super) enum GroupKind {
    Context,
    Episode,
}

impl<'a> Grouping<'a> {
    /// One context a batch: a batch is one chunk.
    pub(super) fn contexts(context_of: &'a [i64], b: usize) -> Self {
        Grouping {
            key_of: context_of,
            chunk: b.max(1),
            kind: GroupKind::Context,
        }
    }

    /// Chunks of `chunk` transitions of one episode each.
    pub(super) fn episodes(episode_of: &'a [i64], chunk: usize) -> Self {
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
    pub(super) fn batches(
        &self,
        order: &[usize],
        b: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<usize>> {
        let chunks = self.chunks(order, rng);
        let per_batch = (b / self.chunk).max(1);
        chunks
            .chunks_exact(per_batch)
            .map(<[Vec<usize>]>::concat)
            .collect()
    }

    /// Each key's transitions in `order`'s order, keys ascending.
    pub(super) fn runs(&self, order: &[usize]) -> Vec<Vec<usize>> {
        let mut by_key: std::collections::BTreeMap<i64, Vec<usize>> = Default::default();
        for &t in order {
            by_key.entry(self.key_of[t]).or_default().push(t);
        }
        by_key.into_values().collect()
    }

    /// This epoch's whole chunks, shuffled (see [`Grouping::batches`]).
    pub(super) fn chunks(&self, order: &[usize], rng: &mut ChaCha8Rng) -> Vec<Vec<usize>> {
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
    pub(super) fn check(&self, train: &[usize], b: usize) -> Result<()> {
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
}
