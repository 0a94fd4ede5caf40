//! Visual-BC (paper A.4.3): the goal-conditioned policy from images, end to
//! end. Its own model (`<run>/visual-bc/model.safetensors`, with
//! `metrics.json` and `timing.json`), trained only when the method is asked
//! for. On context envs it borrows the ELAST model's context autoencoder,
//! so that both see the same context code `c` (the grid trains ELAST first).

use std::path::PathBuf;

use elast_control::{Agent, AgentError, Decision, EpisodeSetup, Observation};
use elast_learn::{LearnedModel, VisualBcConfig, VisualBcModel};

use super::{Method, Stage, TrainPlan};
use crate::Result;
use crate::layout::timing_file;
use crate::provenance::{self, Record, Status};

/// The paper's Table 1 row.
pub const PAPER: [(f64, f64); 6] = [
    (0.25, 0.08),
    (0.0, 0.0),
    (0.04, 0.06),
    (0.35, 0.02),
    (0.56, 0.01),
    (0.02, 0.01),
];

/// Encodes the goal image once per episode and the observation every step,
/// and acts with the policy head.
pub struct VisualBcAgent {
    model: VisualBcModel,
    goal: Vec<f32>,
    action: Vec<f32>,
}

impl VisualBcAgent {
    pub fn new(model: VisualBcModel) -> Self {
        let da = model.meta().action_dim;
        VisualBcAgent {
            model,
            goal: Vec::new(),
            action: vec![0.0; da],
        }
    }
}

impl Agent for VisualBcAgent {
    fn name(&self) -> &str {
        Method::VisualBc.name()
    }
    fn begin(&mut self, setup: &EpisodeSetup) -> std::result::Result<(), AgentError> {
        if self.model.meta().context_dim > 0 {
            self.model
                .set_scene(setup.scene_image)
                .map_err(AgentError::model)?;
        }
        self.goal = self
            .model
            .features(setup.goal_image)
            .map_err(AgentError::model)?;
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> std::result::Result<Decision, AgentError> {
        if self.goal.is_empty() {
            return Err(AgentError::model("visual-bc: act before begin (no goal)"));
        }
        let f = self.model.features(obs.image).map_err(AgentError::model)?;
        self.model
            .act_features(&f, &self.goal, &mut self.action)
            .map_err(AgentError::model)?;
        Ok(Decision {
            action: self.action.clone(),
            ..Decision::default()
        })
    }
}

/// The agent on its model's bytes.
pub fn agent(bytes: &[u8]) -> Result<Box<dyn Agent>> {
    Ok(Box::new(VisualBcAgent::new(VisualBcModel::from_bytes(
        bytes,
    )?)))
}

/// The Visual-BC config a plan trains: its preset, with the env's own
/// settings ([`VisualBcConfig::for_env`]; the run seed).
fn config(plan: &TrainPlan) -> VisualBcConfig {
    plan.config::<VisualBcConfig>().for_env(plan.env)
}

/// The run's Visual-BC model and the record its training writes.
pub fn model_record(plan: &TrainPlan) -> Result<(PathBuf, Record)> {
    let cfg = config(plan);
    // The grid trains ELAST before Visual-BC (`Stage::needed_by`); on
    // context envs Visual-BC borrows its context autoencoder.
    let record = plan
        .record(Stage::VisualBc, &cfg)?
        .input("elast model", &provenance::id_of(&plan.run.elast_model())?);
    Ok((plan.run.visual_bc_model(), record))
}

/// Stage: the run's Visual-BC model (quick or full preset, the run seed).
pub fn ensure_model(plan: &TrainPlan) -> Result<(PathBuf, Status)> {
    let (path, record) = model_record(plan)?;
    let out = plan.run.visual_bc_dir();
    let cfg = config(plan);
    let elast = plan.run.elast_model();
    let status = plan.ensure(&path, &timing_file(&out), &record, |ds| {
        let lender = if ds.meta.context_dim > 0 {
            Some(LearnedModel::load(&elast)?)
        } else {
            None
        };
        elast_learn::train_visual_bc_to_dir(&ds, &cfg, lender.as_ref(), &out, plan.progress)?;
        Ok(())
    })?;
    Ok((path, status))
}
