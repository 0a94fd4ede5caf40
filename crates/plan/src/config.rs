//! Planner configuration (paper Table 4) and termination conditions.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::model::ModelThresholds;
use crate::params::{Param, Range, check_all, count, opt};

/// ELAST planner parameters; the defaults are the paper's (Table 4, A.3.2).
///
/// Missing fields take their defaults when deserialised, unknown fields are an
/// error (a misspelt parameter must not be silently ignored).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Sampling iterations per query, rejected samples included (5000; the
    /// paper uses 2500 for block-param, planar-robot and cable).
    pub n_iter: usize,
    /// Probability of picking the node to expand uniformly (0.2).
    pub p_uniform: f64,
    /// Probability of picking it with weight `1 / (1 + #reachable
    /// neighbours)` (0.78).
    pub p_bias: f64,
    /// Probability of picking the node closest to the goal (0.02).
    pub p_goal: f64,
    /// Choose the cheapest reachable neighbour as the new node's parent
    /// (paper Fig. 5d). Off: the expanded node is always the parent.
    pub choose_parent: bool,
    /// Rewire neighbours through the new node when that lowers their cost
    /// (paper Fig. 5e-f).
    pub rewire: bool,
    /// Goal region radius; `None`: `goal_radius_factor` x the (effective)
    /// `r_neigh`, or `r_neigh` itself (SPEC §4, the paper's "vicinity").
    pub goal_radius: Option<f32>,
    /// `goal_radius` as this multiple of the (effective) `r_neigh`, where
    /// `goal_radius` itself is not given. Left out of the serialised config
    /// while unset, so that records written before it existed still match.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal_radius_factor: Option<f32>,
    /// Override of the model's `r_neigh`.
    pub r_neigh: Option<f32>,
    /// Override of the model's `r_discard`.
    pub r_discard: Option<f32>,
    /// `r_discard` as this multiple of the (effective) `r_neigh`, where
    /// `r_discard` itself is not given. The paper's Table 4 gives 0.25; on
    /// our learned block-s latents 0.75 plans far better (see the README).
    pub r_discard_factor: Option<f32>,
    /// Override of the model's `tau_t`.
    pub tau_t: Option<f32>,
    /// Override of the model's `tau_e`.
    pub tau_e: Option<f32>,
    /// Candidates drawn, expanded and density-checked per network call (not
    /// in the paper; see the crate docs). 1 is the paper's strictly
    /// sequential loop.
    pub batch_size: usize,
    /// Stop as soon as a node reaches the goal region instead of using every
    /// iteration to improve the path (off, as in the paper's fixed `n_iter`).
    pub stop_at_goal: bool,
    /// Whether a candidate discarded for lying within `r_discard` of a node
    /// counts towards `n_iter`. SPEC §4 and the paper's Table 4 count
    /// *rejected* samples (density, uncertainty) and name discarding as a
    /// separate step, so by default discards do not count; `true` counts
    /// every sample. Either way a query stops after `MAX_SAMPLES_PER_ITER *
    /// n_iter` samples, so a saturated tree cannot loop forever.
    pub count_discarded: bool,
    /// Seed of the planner's random stream.
    pub seed: u64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            n_iter: 5000,
            p_uniform: 0.2,
            p_bias: 0.78,
            p_goal: 0.02,
            choose_parent: true,
            rewire: true,
            goal_radius: None,
            goal_radius_factor: None,
            r_neigh: None,
            r_discard: None,
            r_discard_factor: None,
            tau_t: None,
            tau_e: None,
            batch_size: 16,
            stop_at_goal: false,
            count_discarded: false,
            seed: 0,
        }
    }
}

/// A configuration or threshold that cannot be planned with.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A probability outside `[0, 1]` (or NaN).
    #[error("{name} = {value} is not a probability in [0, 1]")]
    Probability {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// `p_uniform + p_bias + p_goal` is not 1.
    #[error("p_uniform + p_bias + p_goal = {sum}, must be 1")]
    MixtureSum {
        /// The sum.
        sum: f64,
    },
    /// A radius below zero (or NaN or infinite).
    #[error("{name} = {value} must be a finite radius >= 0")]
    NegativeRadius {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f32,
    },
    /// `r_neigh` must be strictly positive: it sizes the neighbour search.
    #[error("r_neigh = {0} must be > 0")]
    ZeroNeighbourRadius(f32),
    /// A threshold that is NaN.
    #[error("{0} is NaN")]
    NanThreshold(&'static str),
    /// `n_iter = 0`.
    #[error("n_iter must be at least 1")]
    ZeroIterations,
    /// `batch_size = 0`.
    #[error("batch_size must be at least 1")]
    ZeroBatch,
}

/// The thresholds a query runs with: the model's, overridden by the config.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EffectiveThresholds {
    /// Model thresholds after overrides.
    pub model: ModelThresholds,
    /// Goal region radius.
    pub goal_radius: f32,
}

impl PlannerConfig {
    /// The range-checked parameters, in the order they are checked, with
    /// their ranges: counts at least 1, probabilities in `[0, 1]`, radii
    /// finite and `>= 0` (`r_neigh > 0`), thresholds not NaN (unset
    /// overrides are valid; [`PlannerConfig::effective`] checks the values a
    /// query runs with by the same rows).
    fn params(&self) -> [Param<ConfigError>; 13] {
        let probability = |name, value| ConfigError::Probability { name, value };
        [
            Param::new("n_iter", count(self.n_iter), Range::AtLeastOne, |_, _| {
                ConfigError::ZeroIterations
            }),
            Param::new(
                "batch_size",
                count(self.batch_size),
                Range::AtLeastOne,
                |_, _| ConfigError::ZeroBatch,
            ),
            Param::new("p_uniform", self.p_uniform, Range::Probability, probability),
            Param::new("p_bias", self.p_bias, Range::Probability, probability),
            Param::new("p_goal", self.p_goal, Range::Probability, probability),
            radius("goal_radius", self.goal_radius),
            radius("goal_radius_factor", self.goal_radius_factor),
            radius("r_neigh", self.r_neigh),
            radius("r_discard", self.r_discard),
            radius("r_discard_factor", self.r_discard_factor),
            neighbour_radius(self.r_neigh),
            threshold("tau_t", self.tau_t),
            threshold("tau_e", self.tau_e),
        ]
    }

    /// Checks every parameter against its range (the table in `PlannerConfig::params`),
    /// and that the three node-picking probabilities sum to 1; see
    /// [`ConfigError`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let params = self.params();
        // The mixture is checked once its three probabilities are.
        let (counts_and_probabilities, rest) = params.split_at(5);
        check_all(counts_and_probabilities)?;
        let sum = self.p_uniform + self.p_bias + self.p_goal;
        if (sum - 1.0).abs() > 1e-6 {
            return Err(ConfigError::MixtureSum { sum });
        }
        check_all(rest)
    }

    /// The model's thresholds with this config's overrides applied, checked
    /// against the same ranges as the overrides.
    pub fn effective(&self, model: ModelThresholds) -> Result<EffectiveThresholds, ConfigError> {
        let r_neigh = self.r_neigh.unwrap_or(model.r_neigh);
        let r_discard = match (self.r_discard, self.r_discard_factor) {
            (Some(r), _) => r,
            (None, Some(f)) => f * r_neigh,
            (None, None) => model.r_discard,
        };
        let m = ModelThresholds {
            tau_t: self.tau_t.unwrap_or(model.tau_t),
            tau_e: self.tau_e.unwrap_or(model.tau_e),
            r_neigh,
            r_discard,
        };
        let goal_radius = match (self.goal_radius, self.goal_radius_factor) {
            (Some(r), _) => r,
            (None, Some(f)) => f * m.r_neigh,
            (None, None) => m.r_neigh,
        };
        check_all(&[
            radius("r_neigh", Some(m.r_neigh)),
            neighbour_radius(Some(m.r_neigh)),
            radius("r_discard", Some(m.r_discard)),
            threshold("tau_t", Some(m.tau_t)),
            threshold("tau_e", Some(m.tau_e)),
            radius("goal_radius", Some(goal_radius)),
        ])?;
        Ok(EffectiveThresholds {
            model: m,
            goal_radius,
        })
    }
}

/// A radius row: finite and `>= 0`.
fn radius(name: &'static str, value: Option<f32>) -> Param<ConfigError> {
    Param::new(name, opt(value), Range::NonNegative, |name, value| {
        ConfigError::NegativeRadius {
            name,
            value: value as f32,
        }
    })
}

/// `r_neigh` sizes the neighbour search, so beyond being a radius it must be `> 0`.
fn neighbour_radius(value: Option<f32>) -> Param<ConfigError> {
    Param::new("r_neigh", opt(value), Range::Positive, |_, value| {
        ConfigError::ZeroNeighbourRadius(value as f32)
    })
}

/// A threshold row: any value but NaN.
fn threshold(name: &'static str, value: Option<f32>) -> Param<ConfigError> {
    Param::new(name, opt(value), Range::NotNan, |name, _| {
        ConfigError::NanThreshold(name)
    })
}

/// When a query stops: after an iteration count and/or a wall-clock budget,
/// whichever comes first (like OMPL's combined termination conditions).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Termination {
    /// Maximum sampling iterations (rejected samples included).
    pub max_iterations: Option<usize>,
    /// Maximum wall-clock time. Checked between candidates, so a query may
    /// overrun by one batch of network calls.
    pub time_budget: Option<Duration>,
}

impl Termination {
    /// Stop after `n` iterations.
    pub fn iterations(n: usize) -> Self {
        Self {
            max_iterations: Some(n),
            time_budget: None,
        }
    }

    /// Stop after `d` of wall-clock time.
    pub fn time(d: Duration) -> Self {
        Self {
            max_iterations: None,
            time_budget: Some(d),
        }
    }

    /// Stop after `n` iterations or `d`, whichever comes first.
    pub fn iterations_or_time(n: usize, d: Duration) -> Self {
        Self {
            max_iterations: Some(n),
            time_budget: Some(d),
        }
    }

    /// The config's `n_iter`.
    pub fn from_config(config: &PlannerConfig) -> Self {
        Self::iterations(config.n_iter)
    }
}
