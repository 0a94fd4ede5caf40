//! CPC-CEM (paper A.4.1): CEM over action sequences with the forward model
//! `h_f` of Eq. 1 in the learned embedding, first action executed,
//! replanned every step. It runs on the ELAST checkpoint. Beside it,
//! `cpc-cem-ensemble` runs the same CEM on the mean of ELAST's dynamics
//! ensemble instead of `h_f` (README, "Design choices").

use elast_control::Agent;
use elast_control::agents::CemAgent;
use elast_plan::{CemConfig, LatentModel, ModelError, ModelResult, ModelThresholds};

use super::Method;
use super::elast::{Shared, shared};
use crate::Result;

/// The paper's Table 1 row.
pub const PAPER: [(f64, f64); 6] = [
    (0.39, 0.03),
    (0.03, 0.02),
    (0.21, 0.09),
    (0.13, 0.01),
    (0.66, 0.0),
    (0.03, 0.01),
];

/// The forward model `h_f` alone, as CPC-CEM plans with it: no
/// uncertainty, no density.
pub struct ForwardModel(pub Shared);

impl LatentModel for ForwardModel {
    fn latent_dim(&self) -> usize {
        LatentModel::latent_dim(&self.0)
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn thresholds(&self) -> ModelThresholds {
        self.0.thresholds()
    }
    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], u: &mut [f32]) -> ModelResult {
        self.0
            .0
            .borrow_mut()
            .predict_forward(z, a, next)
            .map_err(|e| Box::new(e) as ModelError)?;
        u.fill(0.0);
        Ok(())
    }
    fn log_density(&mut self, _z: &[f32], _z_next: &[f32], out: &mut [f32]) -> ModelResult {
        out.fill(0.0);
        Ok(())
    }
}

/// The agent on an ELAST checkpoint's bytes.
pub fn agent(bytes: &[u8]) -> Result<Box<dyn Agent>> {
    let m = shared(bytes)?;
    Ok(Box::new(CemAgent::new(
        m.clone(),
        ForwardModel(m),
        CemConfig::default(),
    )))
}

/// The same CEM on the mean of the checkpoint's dynamics ensemble (the
/// ELAST model as a [`LatentModel`]) instead of `h_f`.
pub fn ensemble_agent(bytes: &[u8]) -> Result<Box<dyn Agent>> {
    let m = shared(bytes)?;
    Ok(Box::new(
        CemAgent::new(m.clone(), m, CemConfig::default()).named(Method::CpcCemEnsemble.name()),
    ))
}
