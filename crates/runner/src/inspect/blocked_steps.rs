//! The health report's blocked steps: the sampled transitions the world cut
//! short, replayed in the simulator, and how the ensemble and the
//! planner's tests do on them against the free ones.

use elast_sim::dataset::Dataset;

use super::HealthMetrics;
use crate::Result;

/// Blocked transitions needed to report the ensemble's error on them.
pub const MIN_BLOCKED: usize = 20;

/// Whether the world cut transition `t` short, replayed in `env` (its
/// context set). A recorded state the env refuses is an error: the dataset
/// and the env disagree, and every blocked-step number would be wrong.
pub(super) fn replay_blocked(
    env: &mut dyn elast_sim::Env,
    data: &Dataset,
    t: usize,
) -> Result<bool> {
    env.set_state(data.state(t))?;
    Ok(env.step(data.action(t))?.blocked)
}

/// The blocked-step numbers of one sample ([`HealthMetrics`]' fields of
/// the same names).
pub(super) struct BlockedSteps {
    pub share: f64,
    pub ensemble_mse: Option<f64>,
    pub mean_sq_step: Option<f64>,
    pub accepted_blocked: Option<f64>,
    pub accepted_free: Option<f64>,
}

impl BlockedSteps {
    /// From per-sample flags and values: whether the step was blocked, the
    /// ensemble's squared error, the squared latent step, and whether the
    /// planner would grow the ensemble's prediction. The blocked means need
    /// [`MIN_BLOCKED`] blocked samples.
    pub fn measure(
        blocked: &[bool],
        sq_ensemble: &[f64],
        sq_step: &[f64],
        accepted: &[bool],
    ) -> Self {
        let n = blocked.len();
        let rows: Vec<usize> = (0..n).filter(|&i| blocked[i]).collect();
        let mean_over = |rows: &[usize], v: &dyn Fn(usize) -> f64| {
            rows.iter().map(|&i| v(i)).sum::<f64>() / rows.len() as f64
        };
        let enough = rows.len() >= MIN_BLOCKED;
        let free: Vec<usize> = (0..n).filter(|&i| !blocked[i]).collect();
        let grown = |i: usize| f64::from(u8::from(accepted[i]));
        Self {
            share: rows.len() as f64 / n.max(1) as f64,
            ensemble_mse: enough.then(|| mean_over(&rows, &|i| sq_ensemble[i])),
            mean_sq_step: enough.then(|| mean_over(&rows, &|i| sq_step[i])),
            accepted_blocked: enough.then(|| mean_over(&rows, &grown)),
            accepted_free: (!free.is_empty()).then(|| mean_over(&free, &grown)),
        }
    }
}

impl HealthMetrics {
    /// `share; ensemble MSE / step²` of the blocked steps, for tables.
    pub fn blocked_summary(&self) -> String {
        let Some(share) = self.blocked_share else {
            return "–".into();
        };
        match (self.ensemble_mse_blocked, self.mean_sq_step_blocked) {
            (Some(e), Some(st)) => format!("{share:.3}; {e:.4} / {st:.4}"),
            _ => format!("{share:.3}; –"),
        }
    }

    /// `blocked / free` shares of ensemble predictions the planner would
    /// grow ([`HealthMetrics::accepted_blocked`]), for tables.
    pub fn accepted_summary(&self) -> String {
        match (self.accepted_blocked, self.accepted_free) {
            (Some(b), Some(f)) => format!("{b:.3} / {f:.3}"),
            (None, Some(f)) => format!("– / {f:.3}"),
            _ => "–".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_and_free_shares_are_taken_over_their_own_rows() {
        // 20 blocked rows, all grown, error 2; 10 free rows, half grown.
        let blocked: Vec<bool> = (0..30).map(|i| i < 20).collect();
        let sq_ensemble: Vec<f64> = (0..30).map(|i| if i < 20 { 2.0 } else { 0.5 }).collect();
        let sq_step = vec![1.0; 30];
        let accepted: Vec<bool> = (0..30).map(|i| i < 20 || i % 2 == 0).collect();
        let s = BlockedSteps::measure(&blocked, &sq_ensemble, &sq_step, &accepted);
        assert!((s.share - 20.0 / 30.0).abs() < 1e-12);
        assert_eq!(s.ensemble_mse, Some(2.0));
        assert_eq!(s.accepted_blocked, Some(1.0));
        assert_eq!(s.accepted_free, Some(0.5));
        // Too few blocked rows: no blocked means, the free share stays.
        let few = BlockedSteps::measure(
            &blocked[10..],
            &sq_ensemble[10..],
            &sq_step[10..],
            &accepted[10..],
        );
        assert_eq!((few.ensemble_mse, few.accepted_blocked), (None, None));
        assert_eq!(few.accepted_free, Some(0.5));
    }
}
