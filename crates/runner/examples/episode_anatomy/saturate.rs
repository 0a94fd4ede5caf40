//! `--saturated-expansions`: the tree's random actions stretched to the
//! action bound.
//!
//! The planner expands with `a ~ U([-1, 1]^m)` (SPEC), whose components
//! average |a| = 0.5: an edge moves the arm about half as far as a full
//! step, so a route of `n` full steps needs a branch of about `2n` edges.
//! Stretching each sampled action until its largest component is at the
//! bound (direction kept, as `ElastAgent::full_speed` does to the policy's
//! actions) asks whether the tree's depth, not its breadth, keeps it from
//! far goals.

use rand_chacha::ChaCha8Rng;

use elast_plan::{LatentModel, ModelResult, ModelThresholds};

/// `inner` with its expansion actions stretched to the bound when `on`.
pub struct Saturating<M> {
    pub inner: M,
    pub on: bool,
}

impl<M: LatentModel> LatentModel for Saturating<M> {
    fn latent_dim(&self) -> usize {
        self.inner.latent_dim()
    }
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    fn thresholds(&self) -> ModelThresholds {
        self.inner.thresholds()
    }
    fn sample_actions(&mut self, rng: &mut ChaCha8Rng, actions: &mut [f32]) {
        self.inner.sample_actions(rng, actions);
        if self.on {
            let m = self.inner.action_dim().max(1);
            for a in actions.chunks_mut(m) {
                let peak = a.iter().fold(0.0f32, |p, x| p.max(x.abs()));
                if peak > 1e-6 {
                    for x in a.iter_mut() {
                        *x = (*x / peak).clamp(-1.0, 1.0);
                    }
                }
            }
        }
    }
    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], unc: &mut [f32]) -> ModelResult {
        self.inner.expand(z, a, next, unc)
    }
    fn log_density(&mut self, z: &[f32], z_next: &[f32], out: &mut [f32]) -> ModelResult {
        self.inner.log_density(z, z_next, out)
    }
}

/// Whether `--saturated-expansions` was given (set once by `main`; read by
/// every query of the probes and by the agents).
pub static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();

/// Whether expansions are stretched in this run.
pub fn on() -> bool {
    ON.get().copied().unwrap_or(false)
}

/// A model borrowed for one query (so that a probe's model can be wrapped).
pub struct ByRef<'a, M: ?Sized>(pub &'a mut M);
elast_plan::delegate_latent_model!(impl['a, M: LatentModel + ?Sized] for ByRef<'a, M> => |s| *s.0);
