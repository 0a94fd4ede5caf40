//! `--experience`: the ensemble corrected by the episode's own transitions.
//!
//! About a third of the planar-robot failures push the arm into the
//! obstacle for half the episode: in new contexts the ensemble predicts the
//! free move where the obstacle stops the arm (README, Status), so every
//! replan grows a tree through the obstacle again, from a latent that no
//! longer moves. The agent sees each of its own steps, though. This model
//! keeps them, `(z, a) -> z'` as encoded, and adds to each prediction the
//! kernel-weighted residual of the nearby ones (Nadaraya-Watson on the
//! ensemble's error, bandwidth one `r_neigh` in the latent and 0.5 in the
//! action): a step the world blocked is predicted blocked from there on, and
//! the tree has to find another way. Beyond the paper; whether it closes
//! the obstacle share of the failures is what this flag measures.

use std::cell::RefCell;
use std::rc::Rc;

use rand_chacha::ChaCha8Rng;

use elast_plan::{LatentModel, ModelResult, ModelThresholds, dist2};

/// The transitions an episode has seen, and the ensemble's error on each.
#[derive(Default)]
pub struct Memory {
    /// `(z, a, z')` of each step taken.
    seen: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)>,
    /// `z' - prediction` for the first `residuals.len() / latent_dim` of
    /// `seen` (filled on the next expansion, with the ensemble at hand).
    residuals: Vec<f32>,
    /// The last decision's latent and action, waiting for the next latent.
    pending: Option<(Vec<f32>, Vec<f32>)>,
}

impl Memory {
    /// Forgets the episode (a new one begins).
    pub fn clear(&mut self) {
        *self = Memory::default();
    }

    /// Records a decision: its latent closes the previous step's
    /// transition, and its (clamped) action opens the next one.
    pub fn observe(&mut self, z: &[f32], action: &[f32]) {
        if let Some((z0, a0)) = self.pending.take() {
            self.seen.push((z0, a0, z.to_vec()));
        }
        let a = action.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
        self.pending = Some((z.to_vec(), a));
    }
}

/// A shared handle on an episode's memory (the run loop writes it, the
/// model reads it).
pub type Handle = Rc<RefCell<Memory>>;

/// `inner` whose predictions are corrected by `memory` when `on`.
pub struct Experienced<M> {
    pub inner: M,
    pub memory: Handle,
    pub on: bool,
}

impl<M: LatentModel> Experienced<M> {
    /// The ensemble's error on every remembered step not yet scored.
    fn score_new(&mut self) -> ModelResult {
        let d = self.inner.latent_dim();
        let mut m = self.memory.borrow_mut();
        let done = m.residuals.len() / d.max(1);
        if done >= m.seen.len() {
            return Ok(());
        }
        let fresh = &m.seen[done..];
        let z: Vec<f32> = fresh.iter().flat_map(|s| s.0.iter().copied()).collect();
        let a: Vec<f32> = fresh.iter().flat_map(|s| s.1.iter().copied()).collect();
        let mut next = vec![0.0f32; z.len()];
        let mut unc = vec![0.0f32; fresh.len()];
        self.inner.expand(&z, &a, &mut next, &mut unc)?;
        let r: Vec<f32> = fresh
            .iter()
            .zip(next.chunks(d))
            .flat_map(|(s, p)| s.2.iter().zip(p).map(|(t, q)| t - q).collect::<Vec<_>>())
            .collect();
        m.residuals.extend(r);
        Ok(())
    }
}

impl<M: LatentModel> LatentModel for Experienced<M> {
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
    }
    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], unc: &mut [f32]) -> ModelResult {
        if self.on {
            self.score_new()?;
        }
        self.inner.expand(z, a, next, unc)?;
        let m = self.memory.borrow();
        if !self.on || m.residuals.is_empty() {
            return Ok(());
        }
        let (d, k) = (self.inner.latent_dim(), self.inner.action_dim());
        let r = self.inner.thresholds().r_neigh.max(1e-6);
        let (sz, sa) = (2.0 * r * r, 2.0 * 0.5 * 0.5);
        for ((zi, ai), out) in z.chunks(d).zip(a.chunks(k)).zip(next.chunks_mut(d)) {
            let mut total = 0.0f32;
            let mut shift = vec![0.0f32; d];
            for ((zm, am, _), res) in m.seen.iter().zip(m.residuals.chunks(d)) {
                let w = (-dist2(zi, zm) / sz - dist2(ai, am) / sa).exp();
                if w < 1e-4 {
                    continue;
                }
                total += w;
                for (s, e) in shift.iter_mut().zip(res) {
                    *s += w * e;
                }
            }
            // A weighted mean of the nearby errors, shrunk toward none
            // where fewer than one remembered step is near.
            let norm = total.max(1.0);
            for (o, s) in out.iter_mut().zip(&shift) {
                *o += s / norm;
            }
        }
        Ok(())
    }
    fn log_density(&mut self, z: &[f32], z_next: &[f32], out: &mut [f32]) -> ModelResult {
        self.inner.log_density(z, z_next, out)
    }
}
