//! The two behavioural-cloning baselines of Table 1 in the runner.
//!
//! - `cpc-bc`: the goal-conditioned latent policy `pi_bc(z, z_goal)` stored in
//!   the ELAST checkpoint (stage `bc_policy` of its training). A checkpoint
//!   from before that stage existed gets the policy added in place
//!   ([`ensure_goal_policy`]), on the run's own dataset, without retraining
//!   anything else.
//! - `visual-bc`: its own model, `<run>/visual-bc/model.safetensors` (with
//!   `metrics.json` and `timing.json`), trained by [`ensure_visual_bc`] only
//!   when the method is asked for. On context envs it takes the ELAST
//!   model's context autoencoder when that model is there, so both see the
//!   same context code `c`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use elast_control::{Agent, AgentError, Decision, EpisodeSetup, Observation, TargetPolicy};
use elast_learn::{LearnedModel, MODEL_FILE, Progress, VisualBcConfig, VisualBcModel};
use elast_sim::dataset::Dataset;

use crate::methods::Shared;
use crate::{Result, Timing, write_json};

/// Folder of the Visual-BC model in a run folder.
pub const VISUAL_BC_DIR: &str = "visual-bc";

/// The checkpoint a method reads in run folder `run_dir`: the Visual-BC
/// model for `visual-bc`, the ELAST checkpoint for every other method
/// (methods without a model ignore it).
pub fn model_file(run_dir: &Path, method: &str) -> PathBuf {
    if method == "visual-bc" {
        run_dir.join(VISUAL_BC_DIR).join(MODEL_FILE)
    } else if method == "htm" {
        crate::htm::htm_model_path(run_dir)
    } else {
        run_dir.join("model").join(MODEL_FILE)
    }
}

/// The CPC-BC goal policy of a shared ELAST model as a [`TargetPolicy`]
/// (`target` is the goal latent).
pub struct GoalPolicy(pub Shared);

impl TargetPolicy for GoalPolicy {
    fn act(&mut self, z: &[f32], target: &[f32]) -> std::result::Result<Vec<f32>, AgentError> {
        let mut m = self.0.0.borrow_mut();
        let mut a = vec![0.0; m.meta().action_dim];
        m.act_goal(z, target, &mut a).map_err(AgentError::model)?;
        Ok(a)
    }
}

/// The Visual-BC agent: encodes the goal image once per episode and the
/// observation every step, and acts with the policy head.
pub struct VisualBcAgent {
    model: VisualBcModel,
    goal: Vec<f32>,
    action: Vec<f32>,
}

impl VisualBcAgent {
    /// An agent on a loaded Visual-BC model.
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
        "visual-bc"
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
            return Err(AgentError::Model(
                "visual-bc: act before begin (no goal)".into(),
            ));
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

/// Adds the CPC-BC goal policy to the ELAST checkpoint at `model` if it has
/// none (a checkpoint from before the `bc_policy` stage), training it on the
/// run's dataset `data`; the file is rewritten atomically. Returns whether
/// it trained.
pub fn ensure_goal_policy(model: &Path, data: &Path, progress: Progress) -> Result<bool> {
    let mut m = LearnedModel::load(model)?;
    if m.has_goal_policy() {
        return Ok(false);
    }
    let ds = Dataset::load(data)?;
    let began = Instant::now();
    elast_learn::train::add_goal_policy(&mut m, &ds, progress)?;
    m.save(model)?;
    write_json(
        &model.with_file_name("bc_policy_timing.json"),
        &Timing {
            train_seconds: began.elapsed().as_secs_f64(),
        },
    )?;
    Ok(true)
}

/// The run's Visual-BC model (trained if missing): quick or full preset,
/// seeded with the run seed. `context_model` (the run's ELAST checkpoint, if
/// trained) lends its context autoencoder on context envs.
pub fn ensure_visual_bc(
    dir: &Path,
    data: &Path,
    seed: u64,
    quick: bool,
    context_model: Option<&Path>,
    progress: Progress,
) -> Result<PathBuf> {
    let out = dir.join(VISUAL_BC_DIR);
    let path = out.join(MODEL_FILE);
    if path.exists() {
        return Ok(path);
    }
    let ds = Dataset::load(data)?;
    let mut cfg = if quick {
        VisualBcConfig::quick()
    } else {
        VisualBcConfig::full()
    };
    cfg.seed = seed;
    let lender = match context_model {
        Some(p) if ds.meta.context_dim > 0 && p.exists() => Some(LearnedModel::load(p)?),
        _ => None,
    };
    let began = Instant::now();
    elast_learn::train_visual_bc_to_dir(&ds, &cfg, lender.as_ref(), &out, progress)?;
    write_json(
        &out.join("timing.json"),
        &Timing {
            train_seconds: began.elapsed().as_secs_f64(),
        },
    )?;
    Ok(path)
}
