//! Training configuration and its two presets.
//!
//! The paper gives the architectures (A.3.1) but no optimisation schedule; the
//! numbers below are ours. Every stage is Adam (lr 1e-3) with early stopping
//! on its validation loss (the best epoch's weights are kept).
//!
//! | stage | full: epochs / patience / batch | quick |
//! |---|---|---|
//! | encoder + `h_f` (Eq. 1) | 30 / 4 / 128, at most 3000 steps (384k pairs; 1500 on block-s) | 8 / 3 / 128 |
//! | ensemble (k = 5, bootstrap) | 400 / 30 / 256 | 60 / 30 / 256 |
//! | density (NCE, 4 noise samples, scale 2) | 100 / 10 / 256 | 60 / 10 / 256 |
//! | policy (k in 1..=3) | 100 / 10 / 256 | 60 / 10 / 256 |
//! | CPC-BC goal policy (hindsight goals) | 100 / 10 / 256 | 60 / 10 / 256 |
//! | context AE (dim 8, + 3000 / 1000 rendered scenes) | 60 / 8 / 32 | 30 / 8 / 32 |
//!
//! The step cap bounds the encoder, which is nearly all of the time: on the
//! paper's datasets it is about 9 epochs of block-s (1500 steps there,
//! [`BLOCK_S_ENCODER_STEPS`]) and 9 of a context env (4.5 of planar-robot's
//! 200 contexts, whose encoder, with its multi-step term, also encodes a
//! third frame per transition).
//! `quick` trains in about a minute on a `CollectSize::quick` dataset, for
//! tests and demos.

use serde::{Deserialize, Serialize};

pub use crate::common::config::{Precision, StageConfig};
use crate::error::{LearnError, Result};

/// Encoder `phi` and forward model `h_f` (Eq. 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EncoderConfig {
    /// Optimisation; `batch_size` is the InfoNCE batch (negatives = batch - 1).
    pub stage: StageConfig,
    /// Weight of the forward model's MSE beside InfoNCE.
    pub mse_weight: f64,
    /// Convolution arithmetic.
    pub precision: Precision,
    /// Draw every InfoNCE batch from one context (context envs), so that no
    /// negative can be told from the positive by the scene alone. Not in the
    /// paper, whose batches are drawn from all the data (`false`); on in
    /// both presets (README, "Design choices": planar-robot 0.00 -> 0.44,
    /// block-param 0.59 -> 0.91). Configs written before it existed read as
    /// `false`, which is how they were trained.
    #[serde(default)]
    pub context_batches: bool,
    /// Weight of a centring penalty on each one-context InfoNCE batch: the
    /// squared norm of the context's mean latent (estimated without the
    /// batch's sampling noise), which pulls every context's latents to the
    /// origin, so that no context can offset the whole latent space.
    /// InfoNCE and the critic only see differences within a batch, so with
    /// one-context batches nothing else stops the encoder from writing the
    /// scene into `z`. Applies only with `context_batches` on a context env;
    /// 0 (the default) is the paper's loss (README, "Design choices", has
    /// what it did). Left out of the JSON when 0, so configs written before
    /// it read as 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub centre_weight: f64,
    /// Build each InfoNCE batch from chunks of this many transitions of one
    /// episode each (`batch_size / episode_chunk` episodes a batch), so that
    /// some negatives are the same trajectory's other frames, a few steps
    /// from the positive: the encoder must then tell one step from the
    /// next, not only one region of the state space from another. For envs
    /// without contexts (on context envs one-context batches already hold
    /// hard negatives; asking for both is refused). 0 (the presets', but
    /// 8 on the cable, [`TrainConfig::for_env`]) is the paper's batches,
    /// drawn from all the data; left out of the JSON when 0, so configs
    /// written before it read as 0.
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub episode_chunk: usize,
    /// How `h_f` starts. The paper does not say; `no-change` (the default)
    /// zeroes its last layer, so that it first predicts `z_{t+1} = z_t`.
    /// Left out of the JSON when `no-change`, so configs written before it
    /// read as what they were trained with.
    #[serde(default, skip_serializing_if = "ForwardInit::is_no_change")]
    pub forward_init: ForwardInit,
    /// Weight of an inverse-dynamics term beside Eq. 1: a small MLP
    /// predicts `a_t` from `(z_t, z_{t+1})` and its squared error joins the
    /// loss, so that the encoder must write into `z` what the action moves
    /// (the gripper, the arm), which InfoNCE alone may leave out when the
    /// rest of the scene tells frames apart. The MLP is discarded after
    /// training. 0 (the presets', but 1 on the cable and planar-robot,
    /// [`TrainConfig::for_env`]) is the paper's loss; left out of the JSON
    /// when 0, so configs written before it read as 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub inverse_weight: f64,
    /// With episode chunks: the share of each batch's other chunks chosen
    /// as the chunks whose first frames the encoder of the epoch's start
    /// places nearest to a random seed chunk's (the rest drawn at random).
    /// Negatives the encoder cannot yet tell apart, such as the cable at the
    /// same gripper position wrapped the other way round the pole, then sit
    /// in one batch, and InfoNCE must separate them. With one-context
    /// batches (`context_batches` on a context env) the share of each batch
    /// that comes in pairs: a random transition and the one of another
    /// episode of the context whose latent lies nearest to it, such as the
    /// arm's deep elbow bends of opposite sign that an encoder folds
    /// together. 0 (every preset) is the batches as they are; left out of
    /// the JSON when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub neighbour_share: f64,
    /// Weight of a multi-step InfoNCE term beside Eq. 1: each transition's
    /// frame `t` is asked to pick out the frame `k` steps later in its
    /// episode (`k` drawn from `2..=lag_steps`, cut at the episode's end,
    /// down to 1) among the batch's other
    /// `k`-step frames, with no action and a critic `exp(-||z_t -
    /// z_{t+k}||^2 / k)` widened with the lag. Eq. 1 only asks a negative
    /// to lie a critic width or two from the prediction, so poses many
    /// steps apart may be encoded next to each other (the arm's folded
    /// latent, README, Status planar-robot); this term asks every pair to
    /// lie farther apart than the frames `k` steps along one episode. It
    /// encodes a third frame per transition (half as many again as Eq. 1).
    /// 0 (the presets', but [`CABLE_LAG_WEIGHT`] on the cable and
    /// [`PLANAR_ROBOT_LAG_WEIGHT`] on planar-robot, [`TrainConfig::for_env`])
    /// is the paper's loss; left out of the JSON when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lag_weight: f64,
    /// The longest lag of the multi-step term (`lag_weight`), in steps;
    /// unused when the term is off. Left out of the JSON at its default.
    #[serde(
        default = "default_lag_steps",
        skip_serializing_if = "is_default_lag_steps"
    )]
    pub lag_steps: usize,
    /// The multi-step critic's width beside the lag `k` (`lag_weight`).
    /// `unit` (the default) is `k` itself. `step` is `k` times the batch's
    /// mean squared one-step distance `||z_{t+1} - z_t||^2`, gradient
    /// included, so that the term is the same for the latent scaled by any
    /// factor: it shapes where poses lie relative to each other and leaves
    /// the scale to Eq. 1. Left out of the JSON at `unit`.
    #[serde(default, skip_serializing_if = "LagScale::is_unit")]
    pub lag_scale: LagScale,
}

/// The width of the multi-step critic ([`EncoderConfig::lag_scale`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LagScale {
    /// `exp(-||z_t - z_{t+k}||^2 / k)`: lag `k` may span `sqrt(k)` latent
    /// units.
    #[default]
    Unit,
    /// `exp(-||z_t - z_{t+k}||^2 / (k s^2))`, `s^2` the batch's mean
    /// squared one-step distance: lag `k` may span `sqrt(k)` steps.
    Step,
}

impl LagScale {
    fn is_unit(&self) -> bool {
        *self == LagScale::Unit
    }
}

impl std::str::FromStr for LagScale {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "unit" => Ok(LagScale::Unit),
            "step" => Ok(LagScale::Step),
            _ => Err(LearnError::Config(format!(
                "lag scale `{s}`: expected unit or step"
            ))),
        }
    }
}

/// [`EncoderConfig::lag_steps`] unless set: the arm's folded poses lie over
/// 8 joint steps apart.
pub const DEFAULT_LAG_STEPS: usize = 8;

fn default_lag_steps() -> usize {
    DEFAULT_LAG_STEPS
}

fn is_default_lag_steps(n: &usize) -> bool {
    *n == DEFAULT_LAG_STEPS
}

/// The starting point of the forward model `h_f` (Eq. 1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ForwardInit {
    /// The last layer zeroed: `h_f` predicts no change, and consecutive
    /// frames, near each other in any encoder, are the positives from the
    /// first batch on.
    #[default]
    NoChange,
    /// libtorch's default initialisation, as every other network: `h_f`
    /// starts with a random dependence on the action.
    Random,
}

impl ForwardInit {
    fn is_no_change(&self) -> bool {
        *self == ForwardInit::NoChange
    }
}

fn is_zero_usize(n: &usize) -> bool {
    *n == 0
}

fn is_zero(w: &f64) -> bool {
    *w == 0.0
}

/// The encoder's step cap on block-s ([`TrainConfig::for_env`], where a
/// preset has a cap): half the full preset's 3000, i.e. 9 epochs of the
/// paper's 1000 x 25 frames instead of 18. Over seeds 0, 1 and 2 ELAST
/// solved the same share of the three block-s suites with either cap
/// (README, "Design choices"), and the encoder is most of a run's
/// training time.
pub const BLOCK_S_ENCODER_STEPS: usize = 1500;

/// `encoder.episode_chunk` of both presets on the cable
/// ([`TrainConfig::for_env`]): a cable episode holds 24 transitions, so a
/// batch of 128 joins chunks of 16 episodes.
pub const CABLE_EPISODE_CHUNK: usize = 8;

/// `encoder.inverse_weight` of both presets on the cable and planar-robot
/// ([`TrainConfig::for_env`]).
pub const TUNED_INVERSE_WEIGHT: f64 = 1.0;

/// `encoder.lag_weight` of both presets on the cable
/// ([`TrainConfig::for_env`]): the multi-step term at a tenth of Eq. 1
/// moves the cable's wrong-side shapes out of the goal region (side
/// probe: 62 and 10 of 100 confusers inside it on seeds 0 and 1 without
/// the term, 1 and 1 with it) and leaves the one-step moves the planner
/// needs; higher weights blur them (README, "Design choices").
/// `elast train --lag-weight 0` is the paper's loss.
pub const CABLE_LAG_WEIGHT: f64 = 0.1;

/// `encoder.lag_weight` of both presets on planar-robot
/// ([`TrainConfig::for_env`]): Eq. 1 alone folds the arm's latent, poses
/// of opposite elbow bends lying within a reach radius or two of each
/// other (fold probe on seed 1's model of 200 contexts: 0.110 of the
/// far pose pairs within 1.5 `r_neigh`; 0.002 with the term at 0.3), and
/// the tree cannot tell them apart. With the runner's deeper search on
/// the arm (`ELAST_PLANAR_ROBOT_UNSOLVED_FACTOR`) the unfolded latent
/// solves about twice the elbow flips (seeds 0 and 1, in the
/// `episode_anatomy` example's episodes; README, "Design choices").
/// `elast train --lag-weight 0` is the paper's loss.
pub const PLANAR_ROBOT_LAG_WEIGHT: f64 = 0.3;

/// Dynamics ensemble `H_f`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnsembleConfig {
    /// Optimisation (all members step together).
    pub stage: StageConfig,
    /// Number of members `k`.
    pub members: usize,
    /// Train each member on a bootstrap resample of the training transitions.
    pub bootstrap: bool,
    /// Hidden width of each member; `None`: `mlp_width` (the paper's 64).
    /// Left out of the JSON when `None`, so that stage records written
    /// before the field existed still match (no retraining on resume).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<usize>,
    /// Steps each member's prediction is chained over in the loss: 1 is
    /// the paper's one-step MSE; `H > 1` rolls each member out on its own
    /// predictions along `H` recorded actions of an episode and averages
    /// the squared error of every step, so that the tree's chained
    /// predictions drift less. Left out of the JSON when 1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub rollout_steps: usize,
    /// Std of Gaussian noise added to the context code `c` of every
    /// training input, in units of each code dimension's std over the
    /// training contexts (0, the paper's, adds none). A context env has
    /// only 100 training contexts, so the members can learn each context's
    /// contacts by its code alone; noise asks them to be smooth in `c`, so
    /// that a new context's code lands among contacts they learned. Left
    /// out of the JSON when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub context_noise: f64,
    /// With `bootstrap`, resample contexts, not transitions: each member
    /// trains on the transitions of its own draw (with replacement) of the
    /// training contexts, so that the members disagree where a new
    /// context's contacts differ from those they saw and the uncertainty
    /// test `tau_e` can catch the moves they all get wrong. Off (the
    /// paper's per-transition bootstrap) by default; envs without contexts
    /// ignore it. Left out of the JSON when off.
    #[serde(default, skip_serializing_if = "is_false")]
    pub bootstrap_contexts: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

/// Transition density `psi` (NCE).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DensityConfig {
    /// Optimisation.
    pub stage: StageConfig,
    /// Per-dimension noise std is `noise_scale * r_neigh / sqrt(d)`, i.e. the
    /// noise's expected length is about `noise_scale` mean data steps.
    pub noise_scale: f64,
    /// Noise samples per data transition (NCE's `nu`).
    pub noise_samples: usize,
    /// `tau_t` = this percentile of `psi` over the data transitions.
    pub percentile: f64,
    /// Hidden width; `None`: `mlp_width` (the paper's 64); left out of the
    /// JSON when `None`, as `EnsembleConfig::width`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<usize>,
}

/// Local policy `pi(z, z_sub)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyConfig {
    /// Optimisation.
    pub stage: StageConfig,
    /// Subgoals are `z_{t+k}` with `k` uniform in `1..=max_horizon`.
    pub max_horizon: usize,
}

/// Context autoencoder (context envs only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContextConfig {
    /// Optimisation.
    pub stage: StageConfig,
    /// Width of the context vector `c`.
    pub dim: usize,
    /// Scenes rendered from the environment in addition to the dataset's
    /// context images (scenes are free; 100 images alone overfit). 0: only the
    /// dataset's.
    pub extra_scenes: usize,
}

impl ContextConfig {
    /// The error unless the autoencoder can be trained.
    pub fn check(&self) -> Result<()> {
        self.stage.check("context")?;
        if self.dim == 0 {
            return Err(LearnError::Config("context.dim must be positive".into()));
        }
        Ok(())
    }
}

/// Everything `train` needs besides the data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Preset name this config started from (for the record).
    pub preset: String,
    /// Seed of every random choice (splits, batches, initialisations, noise).
    pub seed: u64,
    /// Latent width; `None`: the env's (8 for block-s / block-asym, else 16).
    pub latent_dim: Option<usize>,
    /// Fraction of trajectories held out for validation.
    pub val_fraction: f64,
    /// Hidden layers of every MLP (paper: 4).
    pub mlp_layers: usize,
    /// Width of every MLP hidden layer (paper: 64).
    pub mlp_width: usize,
    /// libtorch intra-op threads; `None`: libtorch's default (the cores).
    pub threads: Option<usize>,
    /// Encoder and forward model.
    pub encoder: EncoderConfig,
    /// Dynamics ensemble.
    pub ensemble: EnsembleConfig,
    /// Transition density.
    pub density: DensityConfig,
    /// `tau_e` = this percentile of the ensemble uncertainty over the data.
    pub uncertainty_percentile: f64,
    /// Local policy.
    pub policy: PolicyConfig,
    /// The CPC-BC baseline's goal-conditioned policy `pi_bc(z, z_goal, c)`
    /// (hindsight goals anywhere later in the trajectory). Configs written
    /// before it existed parse with the full preset's value.
    #[serde(default = "default_bc_policy")]
    pub bc_policy: StageConfig,
    /// Context autoencoder.
    pub context: ContextConfig,
}

/// The full preset's stage of the density and the policies: 100 / 10 / 256.
fn small_net_stage() -> StageConfig {
    StageConfig::adam(100, 10, 256)
}

fn default_bc_policy() -> StageConfig {
    TrainConfig::full().bc_policy
}

impl TrainConfig {
    /// The full preset: what `elast train` uses and Table 1 is made with,
    /// with the per-env settings of [`TrainConfig::for_env`].
    pub fn full() -> Self {
        TrainConfig {
            preset: "full".into(),
            seed: 0,
            latent_dim: None,
            val_fraction: 0.1,
            mlp_layers: 4,
            mlp_width: 64,
            threads: None,
            encoder: EncoderConfig {
                stage: StageConfig::adam(30, 4, 128).capped(3000),
                mse_weight: 1.0,
                precision: Precision::Fp32,
                context_batches: true,
                // Off, the paper's loss: the plain penalty lowered ELAST on
                // planar-robot (README, "Design choices").
                centre_weight: 0.0,
                episode_chunk: 0,
                forward_init: ForwardInit::NoChange,
                inverse_weight: 0.0,
                neighbour_share: 0.0,
                lag_weight: 0.0,
                lag_steps: DEFAULT_LAG_STEPS,
                lag_scale: LagScale::Unit,
            },
            // Still improving at 100 epochs on block-s (validation MSE
            // 0.075 -> 0.065 by 400); an epoch costs about 0.1 s.
            ensemble: EnsembleConfig {
                stage: StageConfig::adam(400, 30, 256),
                members: 5,
                bootstrap: true,
                width: None,
                rollout_steps: 1,
                context_noise: 0.0,
                bootstrap_contexts: false,
            },
            density: DensityConfig {
                stage: small_net_stage(),
                noise_scale: 2.0,
                noise_samples: 4,
                percentile: 2.0,
                width: None,
            },
            uncertainty_percentile: 98.0,
            policy: PolicyConfig {
                stage: small_net_stage(),
                max_horizon: 3,
            },
            bc_policy: small_net_stage(),
            context: ContextConfig {
                stage: StageConfig::adam(60, 8, 32),
                dim: 8,
                extra_scenes: 3000,
            },
        }
    }

    /// The quick preset: about a minute on a `CollectSize::quick` dataset.
    pub fn quick() -> Self {
        let mut c = TrainConfig::full();
        c.preset = "quick".into();
        c.encoder.stage.max_epochs = 8;
        c.encoder.stage.patience = 3;
        c.ensemble.stage.max_epochs = 60;
        c.density.stage.max_epochs = 60;
        c.policy.stage.max_epochs = 60;
        c.bc_policy.max_epochs = 60;
        c.context.stage.max_epochs = 30;
        c.context.extra_scenes = 1000;
        c
    }

    /// Layer widths of one of its MLPs (`mlp_layers` of `mlp_width`).
    pub fn mlp_dims(&self, din: usize, dout: usize) -> Vec<usize> {
        crate::common::nets::mlp_widths(din, self.mlp_layers, self.mlp_width, dout)
    }

    /// Layer widths of an ensemble member.
    pub fn ensemble_dims(&self, din: usize, dout: usize) -> Vec<usize> {
        let width = self.ensemble.width.unwrap_or(self.mlp_width);
        crate::common::nets::mlp_widths(din, self.mlp_layers, width, dout)
    }

    /// Layer widths of the density.
    pub fn density_dims(&self, din: usize, dout: usize) -> Vec<usize> {
        let width = self.density.width.unwrap_or(self.mlp_width);
        crate::common::nets::mlp_widths(din, self.mlp_layers, width, dout)
    }

    /// The narrowest hidden width of any of its MLPs.
    pub fn min_width(&self) -> usize {
        [self.ensemble.width, self.density.width]
            .into_iter()
            .flatten()
            .fold(self.mlp_width, usize::min)
    }

    /// The preset as it trains `env` (a dataset's env name): the cable's
    /// encoder learns from episode-chunk InfoNCE batches
    /// ([`CABLE_EPISODE_CHUNK`]) with the inverse-dynamics term
    /// ([`TUNED_INVERSE_WEIGHT`]); without them its forward model can end
    /// predicting no change. It also gets the multi-step term
    /// ([`CABLE_LAG_WEIGHT`]), which sets apart the cable wrapped round
    /// the pole either way. planar-robot's encoder gets the inverse term
    /// beside its one-context batches, and the multi-step term
    /// ([`PLANAR_ROBOT_LAG_WEIGHT`]), which unfolds the arm's latent
    /// (README, "Design choices", has the measurements). block-s's encoder stops at [`BLOCK_S_ENCODER_STEPS`]
    /// where the preset caps it (the full one). Every other env, and any
    /// custom world, keeps the preset as it is.
    pub fn for_env(mut self, env: &str) -> Self {
        use elast_sim::EnvKind::{BlockS, Cable, PlanarRobot};
        match elast_sim::EnvKind::from_name(env) {
            Some(Cable) => {
                self.encoder.episode_chunk = CABLE_EPISODE_CHUNK;
                self.encoder.inverse_weight = TUNED_INVERSE_WEIGHT;
                self.encoder.lag_weight = CABLE_LAG_WEIGHT;
            }
            Some(PlanarRobot) => {
                self.encoder.inverse_weight = TUNED_INVERSE_WEIGHT;
                self.encoder.lag_weight = PLANAR_ROBOT_LAG_WEIGHT;
            }
            Some(BlockS) => {
                let cap = &mut self.encoder.stage.max_steps;
                *cap = cap.map(|c| c.min(BLOCK_S_ENCODER_STEPS));
            }
            _ => {}
        }
        self
    }

    /// A preset by name (`quick` | `full`).
    pub fn preset(name: &str) -> Result<Self> {
        crate::common::config::preset_by_name("", name, TrainConfig::quick, TrainConfig::full)
    }

    /// Checks every value for range.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(LearnError::Config(m));
        crate::common::config::check_val_fraction(self.val_fraction).or_else(bad)?;
        if self.mlp_layers == 0 || self.mlp_width == 0 {
            return bad("MLPs need at least one hidden layer of width > 0".into());
        }
        for (name, w) in [
            ("ensemble.width", self.ensemble.width),
            ("density.width", self.density.width),
        ] {
            if let Some(w) = w.filter(|w| !(1..=4096).contains(w)) {
                return bad(format!("{name} = {w} outside 1..=4096"));
            }
        }
        if self.latent_dim == Some(0) {
            return bad("latent_dim must be positive".into());
        }
        for (name, s) in [
            ("encoder", &self.encoder.stage),
            ("ensemble", &self.ensemble.stage),
            ("density", &self.density.stage),
            ("policy", &self.policy.stage),
            ("bc_policy", &self.bc_policy),
        ] {
            s.check(name)?;
        }
        if !(1..=64).contains(&self.ensemble.rollout_steps) {
            return bad(format!(
                "ensemble.rollout_steps = {} outside 1..=64",
                self.ensemble.rollout_steps
            ));
        }
        let w = self.ensemble.context_noise;
        if !(w.is_finite() && (0.0..=10.0).contains(&w)) {
            return bad(format!(
                "ensemble.context_noise = {w}: must be finite and within 0..=10"
            ));
        }
        let w = self.encoder.centre_weight;
        if !(w.is_finite() && w >= 0.0) {
            return bad(format!(
                "encoder.centre_weight = {w}: must be finite and >= 0"
            ));
        }
        let w = self.encoder.inverse_weight;
        if !(w.is_finite() && w >= 0.0) {
            return bad(format!(
                "encoder.inverse_weight = {w}: must be finite and >= 0"
            ));
        }
        let (chunk, b) = (self.encoder.episode_chunk, self.encoder.stage.batch_size);
        if chunk > 0 && b % chunk != 0 {
            return bad(format!(
                "encoder.episode_chunk = {chunk} must divide encoder.stage.batch_size = {b}"
            ));
        }
        let share = self.encoder.neighbour_share;
        if !(0.0..=1.0).contains(&share) {
            return bad(format!(
                "encoder.neighbour_share = {share}: must be in [0, 1]"
            ));
        }
        if share > 0.0 && chunk == 0 && !self.encoder.context_batches {
            return bad(format!(
                "encoder.neighbour_share = {share} needs episode-chunk batches \
                 (encoder.episode_chunk > 0) or one-context batches \
                 (encoder.context_batches = true, context envs)"
            ));
        }
        let (lw, lag) = (self.encoder.lag_weight, self.encoder.lag_steps);
        if !lw.is_finite() || lw < 0.0 {
            return bad(format!(
                "encoder.lag_weight = {lw}: must be finite and >= 0"
            ));
        }
        if lw == 0.0 && lag != DEFAULT_LAG_STEPS {
            return bad(format!(
                "encoder.lag_steps = {lag} without the multi-step term: set \
                 encoder.lag_weight > 0 (elast train --lag-weight W), or leave lag_steps \
                 at {DEFAULT_LAG_STEPS}"
            ));
        }
        if lw == 0.0 && self.encoder.lag_scale != LagScale::Unit {
            return bad("encoder.lag_scale = step without the multi-step term: set \
                 encoder.lag_weight > 0 (elast train --lag-weight W)"
                .into());
        }
        if lw > 0.0 && lag < 2 {
            return bad(format!(
                "encoder.lag_steps = {lag}: the multi-step term (encoder.lag_weight = {lw}) \
                 needs lags of at least 2 steps"
            ));
        }
        if self.ensemble.members < 2 {
            return bad("the ensemble needs at least 2 members for an uncertainty".into());
        }
        if self.density.noise_samples == 0
            || self.density.noise_scale.is_nan()
            || self.density.noise_scale <= 0.0
        {
            return bad("density: noise_samples >= 1 and noise_scale > 0".into());
        }
        for p in [self.density.percentile, self.uncertainty_percentile] {
            if !(0.0..=100.0).contains(&p) {
                return bad(format!("percentile {p} outside 0..=100"));
            }
        }
        if self.policy.max_horizon == 0 {
            return bad("policy.max_horizon must be >= 1".into());
        }
        self.context.check()?;
        crate::common::config::check_threads(self.threads)
    }
}

#[cfg(test)]
mod tests;
