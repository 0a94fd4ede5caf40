//! HTM (paper A.4.2, Hallucinative Topological Memory): its resumable
//! training stage and its agent. The model lives in `<run>/htm/`
//! (`htm.safetensors`, `htm-metrics.json`, `timing.json`) and shares nothing
//! with the ELAST checkpoint; the picture of its graph is in
//! [`crate::report::htm_figure`].
//!
//! # Control
//!
//! Per episode the agent hallucinates [`PLAN_SAMPLES`] (500) observations for
//! the episode's scene, embeds them with the energy model and builds the dense
//! graph (on the first step, whose planning time includes it); the goal is
//! localised once. Every `replan_every` steps (default 10) it localises the
//! current observation and runs Dijkstra; between replans the waypoint moves
//! one node along the path every `waypoint_every` steps (default 2), the
//! goal observation itself coming after the path's last node, as in the
//! authors' `eval.py` (there: every 10 steps, replanning every 200, for
//! smaller motions per step than ours). The actor acts from the current
//! embedding towards the waypoint's.

use std::path::PathBuf;
use std::time::Instant;

use elast_control::{Agent, AgentError, Decision, EpisodeSetup, Observation};
use elast_learn::htm::graph::best_node;
use elast_learn::htm::{HtmConfig, HtmModel, HtmPlan, MemoryGraph, PLAN_SAMPLES, train_htm};
use elast_sim::SimError;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{Method, Stage, TrainPlan};
use crate::Result;
use crate::io::write_json;
use crate::layout::timing_file;
use crate::provenance::{Record, Status};

/// The paper's Table 1 row.
pub const PAPER: [(f64, f64); 6] = [
    (0.07, 0.03),
    (0.0, 0.0),
    (0.0, 0.0),
    (0.16, 0.02),
    (0.19, 0.03),
    (0.02, 0.0),
];

/// The run's HTM model and the record its training writes.
pub fn model_record(plan: &TrainPlan) -> Result<(PathBuf, Record)> {
    let record = plan.record(Stage::Htm, &plan.config::<HtmConfig>())?;
    Ok((plan.run.htm_model(), record))
}

/// Stage: the run's HTM model (quick or full preset, the run seed). The
/// checkpoint is written last, so that its presence means the stage is
/// complete.
pub fn ensure_model(plan: &TrainPlan) -> Result<(PathBuf, Status)> {
    let (path, record) = model_record(plan)?;
    let out = plan.run.htm_dir();
    let cfg = plan.config::<HtmConfig>();
    let status = plan.ensure(&path, &timing_file(&out), &record, |ds| {
        std::fs::create_dir_all(&out).map_err(|e| SimError::io(&out, e))?;
        let trained = train_htm(&ds, &cfg, plan.progress)?;
        write_json(&plan.run.htm_metrics(), &trained.report)?;
        // The checkpoint last: it is what marks the stage done.
        trained.model.save(&path)?;
        Ok(())
    })?;
    Ok((path, status))
}

/// The agent on its model's bytes.
pub fn agent(bytes: &[u8]) -> Result<Box<dyn Agent>> {
    Ok(Box::new(HtmAgent::new(
        HtmModel::from_bytes(bytes)?,
        HtmAgentConfig::default(),
    )))
}

/// How the HTM agent plans and follows its plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HtmAgentConfig {
    /// Observations hallucinated per episode (the graph's nodes).
    pub samples: usize,
    /// Steps per waypoint: the waypoint advances one node along the path
    /// every this many steps.
    pub waypoint_every: usize,
    /// Steps between replans (localise the current observation, Dijkstra).
    pub replan_every: usize,
}

impl Default for HtmAgentConfig {
    fn default() -> Self {
        HtmAgentConfig {
            samples: PLAN_SAMPLES,
            waypoint_every: 2,
            replan_every: 10,
        }
    }
}

/// The episode's memory: hallucinated observations and their graph.
pub struct Memory {
    /// `n * H * W * 3` bytes.
    pub images: Vec<u8>,
    /// Their embeddings, `n * latent`.
    pub latents: Vec<f32>,
    /// The dense graph over them.
    pub graph: MemoryGraph,
    /// `f(o_i, o_goal)` of every sample.
    pub goal_scores: Vec<f32>,
}

/// HTM in closed loop (see the module docs).
pub struct HtmAgent {
    model: HtmModel,
    cfg: HtmAgentConfig,
    seed: u64,
    goal: Vec<f32>,
    memory: Option<Memory>,
    plan: Option<HtmPlan>,
    since_plan: usize,
}

impl HtmAgent {
    /// An agent on a loaded model.
    pub fn new(model: HtmModel, cfg: HtmAgentConfig) -> Self {
        HtmAgent {
            model,
            cfg,
            seed: 0,
            goal: Vec::new(),
            memory: None,
            plan: None,
            since_plan: 0,
        }
    }

    /// The model.
    pub fn model(&self) -> &HtmModel {
        &self.model
    }

    /// This episode's memory (after the first step).
    pub fn memory(&self) -> Option<&Memory> {
        self.memory.as_ref()
    }

    /// The current plan (after the first step).
    pub fn plan(&self) -> Option<&HtmPlan> {
        self.plan.as_ref()
    }

    /// Hallucinates and embeds the samples, builds the graph, scores the goal.
    fn build_memory(&self) -> std::result::Result<Memory, AgentError> {
        let n = self.cfg.samples;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x4854_4d5f_6d65_6d00);
        let images = self
            .model
            .sample_images(n, &mut rng)
            .map_err(AgentError::model)?;
        let latents = self
            .model
            .embed_samples(&images)
            .map_err(AgentError::model)?;
        let scores = self
            .model
            .score_matrix(&latents, &latents)
            .map_err(AgentError::model)?;
        let graph = MemoryGraph::from_scores(&scores, n).map_err(AgentError::model)?;
        let goal_scores = self
            .model
            .score_matrix(&latents, &self.goal)
            .map_err(AgentError::model)?;
        Ok(Memory {
            images,
            latents,
            graph,
            goal_scores,
        })
    }

    /// Localises `z` and the goal and runs Dijkstra. Where no finite route
    /// exists, the plan is the start node alone (the actor then heads for
    /// the goal directly).
    fn replan(&self, memory: &Memory, z: &[f32]) -> std::result::Result<HtmPlan, AgentError> {
        let start_scores = self
            .model
            .score_matrix(z, &memory.latents)
            .map_err(AgentError::model)?;
        let bad = || AgentError::model("htm: non-finite localisation scores");
        let start_node = best_node(&start_scores).ok_or_else(bad)?;
        let goal_node = best_node(&memory.goal_scores).ok_or_else(bad)?;
        Ok(
            match memory
                .graph
                .shortest_path(start_node, goal_node)
                .map_err(AgentError::model)?
            {
                Some((nodes, cost)) => HtmPlan {
                    start_node,
                    goal_node,
                    nodes,
                    cost,
                },
                None => HtmPlan {
                    start_node,
                    goal_node,
                    nodes: vec![start_node],
                    cost: f64::INFINITY,
                },
            },
        )
    }

    /// The waypoints of the current plan: the path's sample latents, then the
    /// goal's.
    fn waypoints(&self) -> Vec<Vec<f32>> {
        let d = self.model.latent_dim();
        let mut w: Vec<Vec<f32>> = match (&self.memory, &self.plan) {
            (Some(m), Some(p)) => p
                .nodes
                .iter()
                .map(|&i| m.latents[i * d..(i + 1) * d].to_vec())
                .collect(),
            _ => Vec::new(),
        };
        w.push(self.goal.clone());
        w
    }
}

impl Agent for HtmAgent {
    fn name(&self) -> &str {
        Method::Htm.name()
    }

    fn begin(&mut self, setup: &EpisodeSetup) -> std::result::Result<(), AgentError> {
        self.model
            .set_scene(setup.scene_image)
            .map_err(AgentError::model)?;
        self.goal = self
            .model
            .embed_observations(setup.goal_image)
            .map_err(AgentError::model)?;
        self.seed = setup.seed;
        self.memory = None;
        self.plan = None;
        self.since_plan = 0;
        Ok(())
    }

    fn act(&mut self, obs: &Observation) -> std::result::Result<Decision, AgentError> {
        if self.goal.is_empty() {
            return Err(AgentError::model("htm: act before begin (no goal)"));
        }
        let z = self
            .model
            .embed_observations(obs.image)
            .map_err(AgentError::model)?;
        let began = Instant::now();
        let mut planned = false;
        if self.memory.is_none() {
            self.memory = Some(self.build_memory()?);
        }
        if self.plan.is_none() || self.since_plan >= self.cfg.replan_every.max(1) {
            if let Some(m) = &self.memory {
                self.plan = Some(self.replan(m, &z)?);
            }
            self.since_plan = 0;
            planned = true;
        }
        let planning_seconds = planned.then(|| began.elapsed().as_secs_f64());
        let waypoints = self.waypoints();
        // Node 0 of the path is where the observation was localised.
        let k = (1 + self.since_plan / self.cfg.waypoint_every.max(1)).min(waypoints.len() - 1);
        let action = self
            .model
            .act(&z, &waypoints[k])
            .map_err(AgentError::model)?;
        self.since_plan += 1;
        Ok(Decision {
            action,
            planning_seconds,
            plan: Some(waypoints),
            latent: Some(z),
        })
    }
}
