//! The HTM baseline in the runner: its resumable training stage, its agent
//! and the picture of its graph and path.
//!
//! The model lives in `<run>/htm/`: `htm.safetensors`, `htm-metrics.json`,
//! `timing.json`; [`ensure_htm_model`] trains it only when `htm` is among
//! the methods asked for (it shares nothing with the ELAST checkpoint).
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

use std::path::{Path, PathBuf};
use std::time::Instant;

use elast_control::{Agent, AgentError, Decision, EpisodeSetup, Observation};
use elast_learn::Progress;
use elast_learn::htm::graph::best_node;
use elast_learn::htm::{
    HTM_METRICS_FILE, HTM_MODEL_FILE, HtmConfig, HtmModel, HtmPlan, MemoryGraph, PLAN_SAMPLES,
    train_htm,
};
use elast_sim::dataset::Dataset;
use elast_sim::render::{Canvas, save_png, tile_images};
use elast_sim::testcases::TestCase;
use elast_sim::{Env, SimError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::{Result, RunError, Timing, write_json};

/// Folder of the HTM model in a run folder.
pub const HTM_DIR: &str = "htm";

/// The HTM checkpoint of run folder `run_dir`.
pub fn htm_model_path(run_dir: &Path) -> PathBuf {
    run_dir.join(HTM_DIR).join(HTM_MODEL_FILE)
}

/// The run's HTM model (trained if missing): quick or full preset, seeded
/// with the run seed. The checkpoint is written last, so that its presence
/// means the stage is complete.
pub fn ensure_htm_model(
    dir: &Path,
    data: &Path,
    seed: u64,
    quick: bool,
    progress: Progress,
) -> Result<PathBuf> {
    let path = htm_model_path(dir);
    if path.exists() {
        return Ok(path);
    }
    let out = dir.join(HTM_DIR);
    std::fs::create_dir_all(&out).map_err(|e| SimError::io(&out, e))?;
    let ds = Dataset::load(data)?;
    let mut cfg = if quick {
        HtmConfig::quick()
    } else {
        HtmConfig::full()
    };
    cfg.seed = seed;
    let began = Instant::now();
    let trained = train_htm(&ds, &cfg, progress)?;
    write_json(&out.join(HTM_METRICS_FILE), &trained.report)?;
    write_json(
        &out.join("timing.json"),
        &Timing {
            train_seconds: began.elapsed().as_secs_f64(),
        },
    )?;
    trained.model.save(&path)?;
    Ok(path)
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

fn model_err(e: impl std::fmt::Display) -> AgentError {
    AgentError::model(e)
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
        let images = self.model.sample_images(n, &mut rng).map_err(model_err)?;
        let latents = self.model.embed_samples(&images).map_err(model_err)?;
        let scores = self
            .model
            .score_matrix(&latents, &latents)
            .map_err(model_err)?;
        let graph = MemoryGraph::from_scores(&scores, n).map_err(model_err)?;
        let goal_scores = self
            .model
            .score_matrix(&latents, &self.goal)
            .map_err(model_err)?;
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
            .map_err(model_err)?;
        let bad = || AgentError::Model("htm: non-finite localisation scores".into());
        let start_node = best_node(&start_scores).ok_or_else(bad)?;
        let goal_node = best_node(&memory.goal_scores).ok_or_else(bad)?;
        Ok(
            match memory
                .graph
                .shortest_path(start_node, goal_node)
                .map_err(model_err)?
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
        "htm"
    }

    fn begin(&mut self, setup: &EpisodeSetup) -> std::result::Result<(), AgentError> {
        self.model.set_scene(setup.scene_image).map_err(model_err)?;
        self.goal = self
            .model
            .embed_observations(setup.goal_image)
            .map_err(model_err)?;
        self.seed = setup.seed;
        self.memory = None;
        self.plan = None;
        self.since_plan = 0;
        Ok(())
    }

    fn act(&mut self, obs: &Observation) -> std::result::Result<Decision, AgentError> {
        if self.goal.is_empty() {
            return Err(AgentError::Model("htm: act before begin (no goal)".into()));
        }
        let z = self
            .model
            .embed_observations(obs.image)
            .map_err(model_err)?;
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
        let action = self.model.act(&z, &waypoints[k]).map_err(model_err)?;
        self.since_plan += 1;
        Ok(Decision {
            action,
            planning_seconds,
            plan: Some(waypoints),
            latent: Some(z),
        })
    }
}

/// Agent positions of reference renderings of the scene, to place
/// hallucinated images: each goes where its nearest rendering (in 16 x 16
/// average-pooled RGB) has the agent.
struct PlaceIndex {
    thumbs: Vec<f32>,
    positions: Vec<[f32; 2]>,
    size: usize,
}

const THUMB: usize = 16;

fn thumbnail(img: &[u8], size: usize) -> Vec<f32> {
    let f = size / THUMB;
    let mut out = vec![0.0f32; THUMB * THUMB * 3];
    for r in 0..size {
        for c in 0..size {
            for ch in 0..3 {
                out[((r / f) * THUMB + c / f) * 3 + ch] += f32::from(img[(r * size + c) * 3 + ch]);
            }
        }
    }
    let norm = 1.0 / (f * f) as f32 / 255.0;
    out.iter_mut().for_each(|v| *v *= norm);
    out
}

impl PlaceIndex {
    /// `n` random valid states of `env` (its context already set).
    fn new(env: &mut dyn Env, n: usize, seed: u64) -> std::result::Result<Self, SimError> {
        let size = env.resolution();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut img = vec![0u8; size * size * 3];
        let (mut thumbs, mut positions) = (Vec::new(), Vec::new());
        for _ in 0..n {
            env.reset(&mut rng);
            env.render(&mut img)?;
            thumbs.extend(thumbnail(&img, size));
            positions.push(env.agent_position(&env.state()));
        }
        Ok(PlaceIndex {
            thumbs,
            positions,
            size,
        })
    }

    /// Position of the nearest rendering and the squared thumbnail distance.
    fn nearest(&self, img: &[u8]) -> ([f32; 2], f32) {
        let t = thumbnail(img, self.size);
        let w = t.len();
        let mut best = (f32::INFINITY, [0.0, 0.0]);
        for (k, p) in self.positions.iter().enumerate() {
            let d: f32 = self.thumbs[k * w..(k + 1) * w]
                .iter()
                .zip(&t)
                .map(|(a, b)| (a - b) * (a - b))
                .sum();
            if d < best.0 {
                best = (d, *p);
            }
        }
        (best.1, best.0)
    }
}

const NODE: [u8; 3] = [150, 150, 150];
const FAINT: [u8; 3] = [240, 150, 150];
const EDGE: [u8; 3] = [170, 190, 235];
const PATH: [u8; 3] = [255, 110, 0];
const START: [u8; 3] = [0, 150, 0];
const GOAL: [u8; 3] = [140, 0, 200];

/// What [`htm_case_figure`] drew.
#[derive(Debug, Clone)]
pub struct HtmFigure {
    /// The PNG written.
    pub path: PathBuf,
    /// Samples that show no agent (nearer the empty scene than any
    /// rendering of the agent).
    pub faint_samples: usize,
    /// Nodes of the planned path (sample indices).
    pub nodes: Vec<usize>,
    /// Planning time of the first decision (graph included), seconds.
    pub planning_seconds: f64,
}

/// The picture of HTM's graph and path for one test case: on top the scene
/// at the start state (`draw_size` px) with the 500 hallucinated
/// observations as grey dots (placed where their nearest rendering of the
/// true scene has the agent; light red: the sample shows no agent, it is
/// nearer the empty scene), each node's cheapest out-edge in light blue,
/// the planned path in orange, start (green) and goal (purple ring); below,
/// the path as images: the start observation, the waypoint samples in
/// order, the goal observation (bordered in green / purple).
pub fn htm_case_figure(
    model: HtmModel,
    env_name: &str,
    case: &TestCase,
    seed: u64,
    draw_size: usize,
    path: &Path,
) -> Result<HtmFigure> {
    let mut world = elast_sim::make_env(env_name, None, model.meta().image_size)?;
    let mut agent = HtmAgent::new(model, HtmAgentConfig::default());
    let episode_seed = seed.wrapping_mul(1_000_003).wrapping_add(case.id as u64);
    // One decision of a real episode: the agent builds its memory and plans.
    let d = &case.draft;
    let res = world.resolution();
    let px = res * res * 3;
    world.set_context(&d.context)?;
    let mut scene = vec![0u8; px];
    world.render_scene(&mut scene)?;
    let mut goal_image = vec![0u8; px];
    world.set_state(&d.goal)?;
    world.render(&mut goal_image)?;
    let mut start_image = vec![0u8; px];
    world.set_state(&d.start)?;
    world.render(&mut start_image)?;
    let setup = EpisodeSetup {
        env: env_name,
        context: &d.context,
        scene_image: &scene,
        goal_image: &goal_image,
        goal_state: &d.goal,
        resolution: res,
        action_dim: world.action_dim(),
        max_steps: world.max_steps(),
        seed: episode_seed,
    };
    let invalid = |e: AgentError| RunError::Invalid(format!("htm on case {}: {e}", case.id));
    agent.begin(&setup).map_err(invalid)?;
    let start_state = world.state();
    let decision = agent
        .act(&Observation {
            image: &start_image,
            state: &start_state,
            step: 0,
        })
        .map_err(invalid)?;
    let (Some(memory), Some(plan)) = (agent.memory(), agent.plan()) else {
        return Err(RunError::Invalid(
            "htm: no plan after the first step".into(),
        ));
    };
    let index = PlaceIndex::new(world.as_mut(), 3000, 17)?;
    let empty = thumbnail(&scene, res);
    let n = memory.graph.len();
    // A sample nearer the empty scene than any rendering shows no agent
    // (drawn light red, at its nearest rendering's position all the same).
    let (places, faint): (Vec<[f32; 2]>, Vec<bool>) = (0..n)
        .map(|i| {
            let img = &memory.images[i * px..(i + 1) * px];
            let (p, d) = index.nearest(img);
            let d_empty: f32 = thumbnail(img, res)
                .iter()
                .zip(&empty)
                .map(|(a, b)| (a - b) * (a - b))
                .sum();
            (p, d_empty < d)
        })
        .unzip();
    // Top: the scene with the graph.
    let mut draw = elast_sim::make_env(env_name, None, draw_size)?;
    draw.set_context(&d.context)?;
    draw.set_state(&d.start)?;
    let mut rgb = vec![0u8; draw_size * draw_size * 3];
    draw.render(&mut rgb)?;
    let mut canvas = Canvas::from_rgb(draw_size, &rgb)?;
    for (i, (j, w)) in memory.graph.best_successors().into_iter().enumerate() {
        if w.is_finite() && j != i {
            canvas.polyline(&[places[i], places[j]], 0.004, EDGE);
        }
    }
    for (p, &f) in places.iter().zip(&faint) {
        canvas.fill_circle(*p, 0.012, if f { FAINT } else { NODE });
    }
    let start_pos = draw.agent_position(&d.start);
    let goal_pos = draw.agent_position(&d.goal);
    let mut route = vec![start_pos];
    route.extend(plan.nodes.iter().map(|&i| places[i]));
    route.push(goal_pos);
    canvas.polyline(&route, 0.014, PATH);
    for &i in &plan.nodes {
        canvas.fill_circle(places[i], 0.02, PATH);
    }
    canvas.fill_circle(start_pos, 0.035, START);
    canvas.ring(goal_pos, 0.1, 0.015, GOAL);
    canvas.write_rgb(&mut rgb)?;
    // Below: the path as images.
    let frame = |img: &[u8], colour: [u8; 3]| {
        let mut v = img.to_vec();
        for r in 0..res {
            for c in 0..res {
                if r < 2 || c < 2 || r + 2 >= res || c + 2 >= res {
                    v[(r * res + c) * 3..(r * res + c) * 3 + 3].copy_from_slice(&colour);
                }
            }
        }
        v
    };
    let mut tiles = vec![frame(&start_image, START)];
    tiles.extend(
        plan.nodes
            .iter()
            .map(|&i| memory.images[i * px..(i + 1) * px].to_vec()),
    );
    tiles.push(frame(&goal_image, GOAL));
    let cols = (draw_size / (res + 2)).max(1);
    let (tw, th, montage) = tile_images(&tiles, res, cols);
    let width = draw_size.max(tw);
    let height = draw_size + th;
    let mut out = vec![255u8; width * height * 3];
    for r in 0..draw_size {
        out[r * width * 3..r * width * 3 + draw_size * 3]
            .copy_from_slice(&rgb[r * draw_size * 3..(r + 1) * draw_size * 3]);
    }
    for r in 0..th {
        let at = (draw_size + r) * width * 3;
        out[at..at + tw * 3].copy_from_slice(&montage[r * tw * 3..(r + 1) * tw * 3]);
    }
    save_png(path, width, height, &out)?;
    Ok(HtmFigure {
        path: path.to_path_buf(),
        faint_samples: faint.iter().filter(|&&f| f).count(),
        nodes: plan.nodes.clone(),
        planning_seconds: decision.planning_seconds.unwrap_or(0.0),
    })
}

/// The HTM figure of a run for the first case of `suite`, into
/// `<out>/report/figures/`, if the run has an HTM model.
pub fn run_htm_figure(
    out: &Path,
    env: &str,
    seed: u64,
    suite: &elast_sim::testcases::TestSuite,
) -> Result<Option<PathBuf>> {
    let model_path = htm_model_path(&crate::run_dir(out, env, seed));
    let Some(case) = suite.cases.first() else {
        return Ok(None);
    };
    if !model_path.exists() {
        return Ok(None);
    }
    let model = HtmModel::load(&model_path)?;
    let figs = out.join("report").join("figures");
    std::fs::create_dir_all(&figs).map_err(|e| SimError::io(&figs, e))?;
    let name = elast_sim::testcases::suite_name(env, suite.level.as_deref());
    let to = figs.join(format!(
        "{env}-seed{seed}-{name}-case{}-htm-graph.png",
        case.id
    ));
    htm_case_figure(model, env, case, seed, 448, &to)?;
    Ok(Some(to))
}
