//! The context probe of the health report: how well the context code `c`
//! (the context autoencoder's, which every context-conditioned network
//! reads) tells the true context parameters of freshly drawn scenes.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use elast_learn::LearnedModel;

use super::{probe_r2, sum_sq_dist};
use crate::Result;

/// Scenes the context probe draws.
const CONTEXT_PROBE_SCENES: usize = 3000;

/// How well the context code `c` tells the true context parameters, on
/// [`CONTEXT_PROBE_SCENES`] freshly drawn scenes (fitted on even scenes,
/// scored on odd ones), per parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContextProbe {
    /// R² of a linear map from `c` (`None`: the parameter does not vary,
    /// as a custom layout's fixed range, so there is nothing to explain).
    pub linear_r2: Vec<Option<f64>>,
    /// R² of the mean of the [`CONTEXT_PROBE_NEIGHBOURS`] nearest fitted
    /// codes: what `c` holds in any form, up to the sampling's resolution.
    /// Low: the autoencoder loses the scene; high beside a bad held-out
    /// ensemble: the networks on `c` fail to generalise.
    pub knn_r2: Vec<Option<f64>>,
}

impl ContextProbe {
    /// `linear R², ... (kNN R², ...)`, for tables.
    pub fn summary(&self) -> String {
        let list = |v: &[Option<f64>]| {
            v.iter()
                .map(|x| x.map_or("–".to_string(), |x| format!("{x:.2}")))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!("{} (kNN {})", list(&self.linear_r2), list(&self.knn_r2))
    }
}

/// Neighbours of the nonlinear context probe.
pub const CONTEXT_PROBE_NEIGHBOURS: usize = 5;

/// Probes the model's context code on freshly drawn scenes of `world`.
pub fn context_probe(
    model: &LearnedModel,
    world: &elast_sim::World,
    resolution: usize,
    seed: u64,
) -> Result<ContextProbe> {
    let mut env = world.make(resolution)?;
    let mut rng = ChaCha8Rng::seed_from_u64(elast_sim::seed::mix(seed, 0x0043_5458));
    let mut scene = vec![0u8; resolution * resolution * 3];
    let (mut codes, mut params) = (Vec::new(), Vec::new());
    for _ in 0..CONTEXT_PROBE_SCENES {
        env.sample_context(&mut rng);
        env.render_scene(&mut scene)?;
        codes.extend(model.scene_code(&scene)?);
        params.push(env.context());
    }
    let dc = codes.len() / CONTEXT_PROBE_SCENES;
    let dp = params.first().map_or(0, Vec::len);
    let column = |k: usize| -> Vec<f64> { params.iter().map(|p| f64::from(p[k])).collect() };
    Ok(ContextProbe {
        linear_r2: (0..dp)
            .map(|k| Some(probe_r2(&codes, dc, &column(k))).filter(|r| r.is_finite()))
            .collect(),
        knn_r2: (0..dp)
            .map(|k| knn_r2(&codes, dc, &column(k), CONTEXT_PROBE_NEIGHBOURS))
            .collect(),
    })
}

/// R² of a `k`-nearest-neighbour regression from the rows of `x` (`dim`
/// wide) to `y`: neighbours among the even rows, scored on the odd.
/// `None` where it cannot be scored: `k = 0`, fewer than `k` even rows, no
/// odd row, or a constant `y`.
pub fn knn_r2(x: &[f32], dim: usize, y: &[f64], k: usize) -> Option<f64> {
    let row = |i: usize| &x[i * dim..(i + 1) * dim];
    let fit: Vec<usize> = (0..y.len()).step_by(2).collect();
    let test: Vec<usize> = (1..y.len()).step_by(2).collect();
    if k == 0 || fit.len() < k || test.is_empty() || x.len() < y.len() * dim {
        return None;
    }
    let mean = test.iter().map(|&i| y[i]).sum::<f64>() / test.len() as f64;
    let (mut ss_res, mut ss_tot) = (0.0, 0.0);
    for &i in &test {
        let mut near: Vec<(f64, usize)> = fit
            .iter()
            .map(|&j| (sum_sq_dist(row(i), row(j)), j))
            .collect();
        near.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
        let pred = near[..k].iter().map(|&(_, j)| y[j]).sum::<f64>() / k as f64;
        ss_res += (y[i] - pred).powi(2);
        ss_tot += (y[i] - mean).powi(2);
    }
    (ss_tot > 0.0).then(|| 1.0 - ss_res / ss_tot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn neighbours_recover_a_curved_code_that_a_linear_probe_misses() {
        // A position on a circle, coded by its angle's cosine and sine (as
        // an autoencoder's curved code): the angle is no linear function of
        // the code, yet the nearest codes tell it.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let angles: Vec<f64> = (0..2000).map(|_| rng.random_range(0.0..6.0)).collect();
        let x: Vec<f32> = angles
            .iter()
            .flat_map(|&t| [t.cos() as f32, t.sin() as f32])
            .collect();
        let y: Vec<f64> = angles.iter().map(|t| (3.0 * t).sin()).collect();
        assert!(probe_r2(&x, 2, &y) < 0.2);
        assert!(knn_r2(&x, 2, &y, 5).expect("scored") > 0.98);
        let noise: Vec<f64> = (0..2000).map(|_| rng.random_range(-1.0f64..1.0)).collect();
        assert!(knn_r2(&x, 2, &noise, 5).expect("scored") < 0.1);
        // Nothing to explain, or no neighbours asked for: no score, no NaN.
        assert_eq!(knn_r2(&x, 2, &vec![0.5; 2000], 5), None);
        assert_eq!(knn_r2(&x, 2, &y, 0), None);
    }
}
