//! The planner's goal region against the env's success test, on pairs of
//! sampled states ([`GoalRegion`]).

use serde::{Deserialize, Serialize};

use elast_sim::dataset::Dataset;

use super::{Sample, sum_sq_dist};
use crate::Result;

/// Does a latent within `r_neigh` of the goal's (the planner's default goal
/// region) mean the env's success test is met? Measured on every pair of
/// distinct sampled states of one context, the second taken as the goal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalRegion {
    /// Pairs whose latents lie within `r_neigh` of each other.
    pub pairs_within: usize,
    /// Of those, the share that fail the success test (`None`: no such
    /// pair): the planner counts the goal reached where the world says not,
    /// and the policy is left to close a gap the latent barely shows (what
    /// a latent that resolves the agent but not the rest of the state, e.g.
    /// the cable's body, would give).
    pub false_arrival_share: Option<f64>,
    /// Pairs that pass the success test.
    pub pairs_successful: usize,
    /// Of those, the share whose latents lie beyond `r_neigh` (`None`: no
    /// such pair): the planner would not count them arrived.
    pub missed_share: Option<f64>,
}

impl GoalRegion {
    /// `false arrivals of pairs within; missed of successful pairs`, for tables.
    pub fn summary(region: Option<&GoalRegion>) -> String {
        let share = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.3}"));
        region.map_or("–".into(), |g| {
            format!(
                "{} of {}; {} of {}",
                share(g.false_arrival_share),
                g.pairs_within,
                share(g.missed_share),
                g.pairs_successful
            )
        })
    }
}

/// [`GoalRegion`] over every pair of distinct sampled states within each
/// context group (`z`: the samples' latents of `dz` values each, in sample
/// order). Within means `|z_i - z_j| <= r_neigh`, the planner's own test.
pub(super) fn goal_region(
    env: &mut dyn elast_sim::Env,
    data: &Dataset,
    samples: &[Sample],
    groups: &[(usize, usize)],
    z: &[f32],
    dz: usize,
    r_neigh: f32,
) -> Result<GoalRegion> {
    debug_assert_eq!(z.len(), samples.len() * dz);
    let r2 = f64::from(r_neigh) * f64::from(r_neigh);
    let (mut within, mut false_arrivals, mut successful, mut missed) = (0usize, 0, 0, 0);
    let dctx = data.meta.context_dim;
    for &(a, b) in groups {
        if dctx > 0 {
            let c = samples[a].context;
            env.set_context(&data.contexts[c * dctx..(c + 1) * dctx])?;
        }
        for i in a..b {
            for j in i + 1..b {
                // The same transition drawn twice is no pair.
                if samples[i].t == samples[j].t {
                    continue;
                }
                let close = sum_sq_dist(&z[i * dz..(i + 1) * dz], &z[j * dz..(j + 1) * dz]) <= r2;
                let success = env.is_success(data.state(samples[i].t), data.state(samples[j].t));
                within += usize::from(close);
                false_arrivals += usize::from(close && !success);
                successful += usize::from(success);
                missed += usize::from(success && !close);
            }
        }
    }
    let share = |k: usize, n: usize| (n > 0).then(|| k as f64 / n as f64);
    Ok(GoalRegion {
        pairs_within: within,
        false_arrival_share: share(false_arrivals, within),
        pairs_successful: successful,
        missed_share: share(missed, successful),
    })
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use elast_sim::dataset::{CollectSize, CollectSpec, collect};

    use super::*;
    use crate::inspect::sample;

    /// A latent that is the block's position scaled by 10 (goal region
    /// `r_neigh` 0.5, i.e. 0.05 in the world, inside the success test's 0.1)
    /// never arrives falsely and misses the pairs 0.05 to 0.1 apart; a
    /// collapsed latent (every state at the origin) arrives falsely on every
    /// unsuccessful pair and misses none.
    #[test]
    fn the_goal_region_tells_a_resolving_latent_from_a_collapsed_one() {
        let world = elast_sim::World::from_record("block-s", None).expect("block-s exists");
        let data = collect(
            &CollectSpec {
                world: &world,
                resolution: 64,
                size: CollectSize {
                    contexts: 1,
                    episodes_per_context: 20,
                    episode_len: 25,
                },
                seed: 5,
            },
            &|_| {},
        )
        .expect("collects");
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let samples = sample(&data, &mut rng);
        let groups = [(0, samples.len())];
        let mut env = world.make(8).expect("makes block-s");
        let scaled: Vec<f32> = samples
            .iter()
            .flat_map(|s| data.state(s.t)[..2].iter().map(|v| 10.0 * v))
            .collect();
        let good =
            goal_region(env.as_mut(), &data, &samples, &groups, &scaled, 2, 0.5).expect("measures");
        assert_eq!(good.false_arrival_share, Some(0.0), "{good:?}");
        let missed = good.missed_share.expect("successful pairs");
        assert!(missed > 0.2 && missed < 1.0, "{good:?}");
        let collapsed = vec![0.0f32; samples.len() * 2];
        let bad = goal_region(env.as_mut(), &data, &samples, &groups, &collapsed, 2, 0.5)
            .expect("measures");
        assert!(
            bad.false_arrival_share.expect("pairs within") > 0.9,
            "{bad:?}"
        );
        assert_eq!(bad.missed_share, Some(0.0));
        // Pairs across two groups (two contexts) are not compared: the
        // collapsed latent's pairs within are those inside each half.
        let n = samples.len();
        let halves = [(0, n / 2), (n / 2, n)];
        let split = goal_region(env.as_mut(), &data, &samples, &halves, &collapsed, 2, 0.5)
            .expect("measures");
        assert!(
            split.pairs_within < bad.pairs_within * 2 / 3,
            "{split:?} vs {bad:?}"
        );
    }
}
