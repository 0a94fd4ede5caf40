//! The interface the planners plan over.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The error a model reports (a simulator that refuses a state, a network
/// whose buffers do not match); the planner passes it on.
pub type ModelError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What a [`LatentModel`]'s batched methods return.
pub type ModelResult = Result<(), ModelError>;

/// The thresholds and radii that come with a model (SPEC §3, paper Table 4).
///
/// A learned model derives them from its training data; a true model states
/// them (e.g. `tau_t = -1` for a 0 / -1e9 reachability density).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelThresholds {
    /// Density test: a transition `z -> z'` is plausible iff
    /// `log_density(z, z') >= tau_t`.
    pub tau_t: f32,
    /// Uncertainty test: an expansion is trusted iff `uncertainty <= tau_e`.
    pub tau_e: f32,
    /// Neighbourhood radius (mean latent step length).
    pub r_neigh: f32,
    /// Sparsification radius: a new node closer than this to a node is discarded.
    pub r_discard: f32,
}

impl ModelThresholds {
    /// Thresholds with `r_discard = 0.25 r_neigh`, the paper's ratio.
    pub fn new(tau_t: f32, tau_e: f32, r_neigh: f32) -> Self {
        Self {
            tau_t,
            tau_e,
            r_neigh,
            r_discard: 0.25 * r_neigh,
        }
    }
}

/// A latent model the planners can plan over: the learned ensemble and
/// density ([`crate::MlpLatentModel`]), or a simulator's true model.
///
/// Every method is batched over rows of flat, row-major `f32` buffers that the
/// caller owns: a network is only fast when it sees many rows at once, and a
/// simulator-backed model can simply loop. Methods take `&mut self` so that a
/// model may step a simulator or reuse internal scratch buffers.
///
/// Buffer lengths are always consistent: `n` rows of `latent_dim()` (or
/// `action_dim()`) values, and `n` values for per-row outputs.
///
/// A true model fits as follows: `expand` sets the simulator to each state,
/// steps it with the action and reads the state back, with uncertainty 0;
/// `log_density` is 0 where `z'` is reachable from `z` in one step and a large
/// negative number (e.g. -1e9) elsewhere; thresholds `tau_t = -1`,
/// `tau_e = 0.5`.
pub trait LatentModel {
    /// Dimension of a latent state.
    fn latent_dim(&self) -> usize;

    /// Dimension of an action.
    fn action_dim(&self) -> usize;

    /// Thresholds and radii of this model.
    fn thresholds(&self) -> ModelThresholds;

    /// Fills `actions` (`n x action_dim`) with random actions; the default is
    /// uniform in `[-1, 1]^action_dim`.
    fn sample_actions(&mut self, rng: &mut ChaCha8Rng, actions: &mut [f32]) {
        for a in actions {
            *a = rng.random_range(-1.0f32..=1.0);
        }
    }

    /// For each row, the predicted next state (ensemble mean) into `next` and
    /// the uncertainty (mean over dims of the per-dim variance across ensemble
    /// members; 0 for a deterministic model) into `unc`.
    ///
    /// `z`: `n x latent_dim`, `a`: `n x action_dim`, `next`: `n x latent_dim`,
    /// `unc`: `n`.
    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], unc: &mut [f32]) -> ModelResult;

    /// For each row, `log p(z_next | z)` into `out` (`n`).
    fn log_density(&mut self, z: &[f32], z_next: &[f32], out: &mut [f32]) -> ModelResult;
}

/// Implements [`LatentModel`] for a type by forwarding every method (the
/// provided `sample_actions` included, so an override of the inner model is
/// kept) to a model reached from `self`: the one way to write a wrapper's or
/// a smart pointer's impl.
///
/// `|s| inner` names `self` as `s` and says where the inner model is; it is
/// evaluated in every method (borrowed for the `&self` ones, mutably for the
/// `&mut self` ones), so it must be a place such as `**s` or `s.latent`, or
/// an expression that works through a shared borrow (`*s.0.borrow_mut()` of
/// a `RefCell`). Generic parameters go in brackets after `impl`:
///
/// ```
/// use elast_plan::toy::ToyModel;
/// use elast_plan::{LatentModel, delegate_latent_model};
///
/// /// A model with a name attached.
/// struct Named {
///     name: String,
///     model: ToyModel,
/// }
/// delegate_latent_model!(impl for Named => |s| s.model);
///
/// struct Wrapper<M>(M);
/// delegate_latent_model!(impl[M: LatentModel] for Wrapper<M> => |s| s.0);
///
/// let m = Named { name: "s".into(), model: ToyModel::s_corridor() };
/// assert_eq!(m.latent_dim(), 2);
/// assert_eq!(Wrapper(m).action_dim(), 2);
/// ```
#[macro_export]
macro_rules! delegate_latent_model {
    (impl $([$($gen:tt)*])? for $ty:ty => |$s:ident| $inner:expr) => {
        impl $(<$($gen)*>)? $crate::LatentModel for $ty {
            fn latent_dim(&self) -> usize {
                let $s = self;
                $crate::LatentModel::latent_dim(&$inner)
            }
            fn action_dim(&self) -> usize {
                let $s = self;
                $crate::LatentModel::action_dim(&$inner)
            }
            fn thresholds(&self) -> $crate::ModelThresholds {
                let $s = self;
                $crate::LatentModel::thresholds(&$inner)
            }
            fn sample_actions(
                &mut self,
                rng: &mut $crate::__private::ChaCha8Rng,
                actions: &mut [f32],
            ) {
                let $s = self;
                $crate::LatentModel::sample_actions(&mut $inner, rng, actions)
            }
            fn expand(&mut self, z: &[f32], a: &[f32], x: &mut [f32], u: &mut [f32]) -> $crate::ModelResult {
                let $s = self;
                $crate::LatentModel::expand(&mut $inner, z, a, x, u)
            }
            fn log_density(&mut self, z: &[f32], z2: &[f32], out: &mut [f32]) -> $crate::ModelResult {
                let $s = self;
                $crate::LatentModel::log_density(&mut $inner, z, z2, out)
            }
        }
    };
}

delegate_latent_model!(impl['m, M: LatentModel + ?Sized] for &'m mut M => |s| **s);
delegate_latent_model!(impl[M: LatentModel + ?Sized] for Box<M> => |s| **s);

/// Squared Euclidean distance.
#[inline]
pub fn dist2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Euclidean distance (the planner's edge cost).
#[inline]
pub fn dist(a: &[f32], b: &[f32]) -> f32 {
    dist2(a, b).sqrt()
}
