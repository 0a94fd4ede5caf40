//! Cross-entropy method over action sequences (the CPC-CEM baseline, SPEC §6,
//! paper A.4.1): horizon 25, 100 samples, 5 iterations, 10 elites.
//!
//! Each iteration samples action sequences from a diagonal Gaussian (clipped
//! to `[-1, 1]`), rolls all of them out at once through
//! [`LatentModel::expand`] (one batched call per time step), scores them, and
//! refits the Gaussian to the elites; MPC executes the first action of the
//! final Gaussian's mean, as A.4.1 says ([`CemExecute::BestSample`]
//! executes the best sample instead). The cost is the Euclidean latent
//! distance of the *final* predicted state to the goal by default, which is
//! what "reach the goal after the horizon" means to MPC; [`CemCost::MinOverRollout`]
//! scores the closest state of the rollout instead, for goals nearer than the
//! horizon.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::model::{LatentModel, dist};
use crate::params::{Param, Range, check_all, count};
use crate::result::PlanError;

/// How a rollout is scored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CemCost {
    /// Distance of the last predicted state to the goal.
    Final,
    /// Smallest distance of any predicted state to the goal.
    MinOverRollout,
}

/// Which action sequence MPC executes (its first action).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CemExecute {
    /// The final Gaussian's mean (paper A.4.1).
    Mean,
    /// The lowest-cost sample of any iteration (before 2026-12: what
    /// elast executed).
    BestSample,
}

/// CEM parameters; defaults are the paper's Table 5.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CemConfig {
    /// Planning horizon (25).
    pub horizon: usize,
    /// Samples per iteration (100).
    pub samples: usize,
    /// Iterations (5).
    pub iterations: usize,
    /// Elites refitted per iteration (10).
    pub elites: usize,
    /// Initial standard deviation of every action component (1.0: the whole
    /// action box is explored at first).
    pub init_std: f32,
    /// Floor of the refitted standard deviation (0: none).
    pub min_std: f32,
    /// Rollout score.
    pub cost: CemCost,
    /// The sequence returned and executed.
    pub execute: CemExecute,
    /// Seed of the random stream.
    pub seed: u64,
}

impl Default for CemConfig {
    fn default() -> Self {
        Self {
            horizon: 25,
            samples: 100,
            iterations: 5,
            elites: 10,
            init_std: 1.0,
            min_std: 0.0,
            cost: CemCost::Final,
            execute: CemExecute::Mean,
            seed: 0,
        }
    }
}

/// An invalid [`CemConfig`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CemConfigError {
    /// A count that must be positive is 0.
    #[error("{0} must be at least 1")]
    Zero(&'static str),
    /// More elites than samples.
    #[error("elites ({elites}) must not exceed samples ({samples})")]
    TooManyElites {
        /// Elites.
        elites: usize,
        /// Samples.
        samples: usize,
    },
    /// A negative or non-finite standard deviation.
    #[error("{name} = {value} must be finite and >= 0")]
    BadStd {
        /// Parameter.
        name: &'static str,
        /// Value.
        value: f32,
    },
}

impl CemConfig {
    /// The range-checked parameters, in the order they are checked: counts
    /// at least 1, standard deviations finite and `>= 0`.
    fn params(&self) -> [Param<CemConfigError>; 6] {
        let zero = |name, _| CemConfigError::Zero(name);
        let std = |name, value: f64| CemConfigError::BadStd {
            name,
            value: value as f32,
        };
        [
            Param::new("horizon", count(self.horizon), Range::AtLeastOne, zero),
            Param::new("samples", count(self.samples), Range::AtLeastOne, zero),
            Param::new(
                "iterations",
                count(self.iterations),
                Range::AtLeastOne,
                zero,
            ),
            Param::new("elites", count(self.elites), Range::AtLeastOne, zero),
            Param::new(
                "init_std",
                f64::from(self.init_std),
                Range::NonNegative,
                std,
            ),
            Param::new("min_std", f64::from(self.min_std), Range::NonNegative, std),
        ]
    }

    /// Checks every parameter against its range (the table in `CemConfig::params`), and
    /// that there are no more elites than samples.
    pub fn validate(&self) -> Result<(), CemConfigError> {
        let params = self.params();
        // The elite count is compared with the samples once both are counts.
        let (counts, stds) = params.split_at(4);
        check_all(counts)?;
        if self.elites > self.samples {
            return Err(CemConfigError::TooManyElites {
                elites: self.elites,
                samples: self.samples,
            });
        }
        check_all(stds)
    }
}

/// The action sequence to execute ([`CemExecute`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CemResult {
    /// `horizon x action_dim` actions, row-major; MPC executes the first.
    pub actions: Vec<f32>,
    /// Its cost (the same score as the samples', of its own rollout).
    pub cost: f32,
    /// Its predicted latents, `(horizon + 1) x latent_dim` (the start first).
    pub predicted: Vec<f32>,
    /// The final Gaussian mean (`horizon x action_dim`), to warm-start the
    /// next MPC step with [`CemResult::shifted_mean`].
    pub mean: Vec<f32>,
    /// Action dimension.
    pub action_dim: usize,
}

impl CemResult {
    /// The first action.
    pub fn first_action(&self) -> &[f32] {
        &self.actions[..self.action_dim.min(self.actions.len())]
    }

    /// The mean shifted one step forward, the last step repeated: the usual
    /// warm start for the next MPC step.
    pub fn shifted_mean(&self) -> Vec<f32> {
        let da = self.action_dim;
        let mut m = self.mean.clone();
        if da > 0 && m.len() >= 2 * da {
            m.drain(..da);
            let last = m[m.len() - da..].to_vec();
            m.extend(last);
        }
        m
    }
}

/// The CEM planner: configuration and a seeded random stream.
#[derive(Clone, Debug)]
pub struct Cem {
    config: CemConfig,
    rng: ChaCha8Rng,
}

impl Cem {
    /// A planner with a validated configuration.
    pub fn new(config: CemConfig) -> Result<Cem, CemConfigError> {
        config.validate()?;
        let rng = ChaCha8Rng::seed_from_u64(config.seed);
        Ok(Cem { config, rng })
    }

    /// The configuration.
    pub fn config(&self) -> &CemConfig {
        &self.config
    }

    /// Optimises an action sequence from `start` towards `goal`, the Gaussian
    /// starting at `init_mean` (`horizon x action_dim`) or at 0.
    pub fn plan<M: LatentModel + ?Sized>(
        &mut self,
        model: &mut M,
        start: &[f32],
        goal: &[f32],
        init_mean: Option<&[f32]>,
    ) -> Result<CemResult, PlanError> {
        let d = model.latent_dim();
        let da = model.action_dim();
        let (h, s) = (self.config.horizon, self.config.samples);
        for (what, v, want) in [("start", start, d), ("goal", goal, d)] {
            if v.len() != want {
                return Err(PlanError::Dimension {
                    what,
                    expected: want,
                    got: v.len(),
                });
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(PlanError::NonFinite(what));
            }
        }
        let mut mean = match init_mean {
            Some(m) if m.len() == h * da => m.iter().map(|v| v.clamp(-1.0, 1.0)).collect(),
            Some(m) => {
                return Err(PlanError::Dimension {
                    what: "init_mean (horizon x action_dim)",
                    expected: h * da,
                    got: m.len(),
                });
            }
            None => vec![0.0f32; h * da],
        };
        let mut std = vec![self.config.init_std; h * da];
        // Sequences are stored [sample][t][action].
        let mut seqs = vec![0.0f32; s * h * da];
        let mut state = vec![0.0f32; s * d];
        let mut next = vec![0.0f32; s * d];
        let mut unc = vec![0.0f32; s];
        let mut act_t = vec![0.0f32; s * da];
        let mut costs = vec![0.0f32; s];
        let mut best: Option<(f32, Vec<f32>)> = None;
        let mut order: Vec<usize> = (0..s).collect();
        for _ in 0..self.config.iterations {
            for (i, v) in seqs.iter_mut().enumerate() {
                let j = i % (h * da);
                let eps: f32 = StandardNormal.sample(&mut self.rng);
                *v = (mean[j] + std[j] * eps).clamp(-1.0, 1.0);
            }
            for k in 0..s {
                state[k * d..(k + 1) * d].copy_from_slice(start);
            }
            let track_min = self.config.cost == CemCost::MinOverRollout;
            for (k, c) in costs.iter_mut().enumerate() {
                *c = if track_min {
                    dist(&state[k * d..(k + 1) * d], goal)
                } else {
                    f32::INFINITY
                };
            }
            for t in 0..h {
                for k in 0..s {
                    let src = (k * h + t) * da;
                    act_t[k * da..(k + 1) * da].copy_from_slice(&seqs[src..src + da]);
                }
                model
                    .expand(&state, &act_t, &mut next, &mut unc)
                    .map_err(PlanError::Model)?;
                std::mem::swap(&mut state, &mut next);
                if track_min {
                    for (k, c) in costs.iter_mut().enumerate() {
                        *c = c.min(dist(&state[k * d..(k + 1) * d], goal));
                    }
                }
            }
            if !track_min {
                for (k, c) in costs.iter_mut().enumerate() {
                    *c = dist(&state[k * d..(k + 1) * d], goal);
                }
            }
            // NaN predictions sort last and never become elites.
            let key = |c: f32| if c.is_nan() { f32::INFINITY } else { c };
            order.sort_by(|&a, &b| key(costs[a]).total_cmp(&key(costs[b])).then(a.cmp(&b)));
            let top = order[0];
            if best.as_ref().is_none_or(|(c, _)| key(costs[top]) < *c) {
                best = Some((
                    key(costs[top]),
                    seqs[top * h * da..(top + 1) * h * da].to_vec(),
                ));
            }
            let e = self.config.elites;
            let ef = e as f32;
            for j in 0..h * da {
                let m = order[..e]
                    .iter()
                    .map(|&k| seqs[k * h * da + j])
                    .sum::<f32>()
                    / ef;
                let v = order[..e]
                    .iter()
                    .map(|&k| {
                        let x = seqs[k * h * da + j] - m;
                        x * x
                    })
                    .sum::<f32>()
                    / ef;
                mean[j] = m;
                std[j] = v.sqrt().max(self.config.min_std);
            }
        }
        let actions = match (self.config.execute, best) {
            (CemExecute::BestSample, Some((_, seq))) => seq,
            // The mean lies in the box: every sample was clipped to it.
            (CemExecute::Mean, _) | (_, None) => mean.clone(),
        };
        // Roll the executed sequence out once more for its predicted
        // latents and its cost.
        let mut predicted = Vec::with_capacity((h + 1) * d);
        predicted.extend_from_slice(start);
        let mut z = start.to_vec();
        let mut zn = vec![0.0; d];
        let mut u = [0.0f32];
        let mut closest = dist(start, goal);
        for t in 0..h {
            model
                .expand(&z, &actions[t * da..(t + 1) * da], &mut zn, &mut u)
                .map_err(PlanError::Model)?;
            predicted.extend_from_slice(&zn);
            closest = closest.min(dist(&zn, goal));
            std::mem::swap(&mut z, &mut zn);
        }
        let cost = match self.config.cost {
            CemCost::Final => dist(&z, goal),
            CemCost::MinOverRollout => closest,
        };
        let cost = if cost.is_nan() { f32::INFINITY } else { cost };
        Ok(CemResult {
            actions,
            cost,
            predicted,
            mean,
            action_dim: da,
        })
    }
}
