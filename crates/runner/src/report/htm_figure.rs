//! The picture of HTM's graph and path for one test case.

use std::path::{Path, PathBuf};

use elast_control::{Agent, AgentError, EpisodeStart, Observation};
use elast_learn::htm::HtmModel;
use elast_sim::render::{Canvas, save_png, tile_images};
use elast_sim::testcases::{TestCase, TestSuite};
use elast_sim::{Env, SimError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::evaluate::episode_seed;
use crate::layout::{Results, RunLayout};
use crate::method::Method;
use crate::method::htm::{HtmAgent, HtmAgentConfig};
use crate::{Result, RunError};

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
    case: &TestCase,
    seed: u64,
    draw_size: usize,
    path: &Path,
) -> Result<HtmFigure> {
    // The model's world: its env, in its recorded block layout.
    let world_of =
        elast_sim::World::from_record(&model.meta().env, model.meta().layout.as_deref())?;
    let mut world = world_of.make(model.meta().image_size)?;
    let mut agent = HtmAgent::new(model, HtmAgentConfig::default());
    let episode_seed = episode_seed(seed, case.id);
    // One decision of a real episode: the agent builds its memory and plans.
    let d = &case.draft;
    let res = world.resolution();
    let px = res * res * 3;
    let start = EpisodeStart::prepare(world.as_mut(), case)?;
    let (scene, goal_image) = (&start.scene, &start.goal_image);
    let mut start_image = vec![0u8; px];
    world.render(&mut start_image)?;
    let setup = start.setup(world_of.name(), world.as_ref(), case, episode_seed);
    let invalid = |source: AgentError| RunError::Episode {
        method: Method::Htm,
        case: case.id,
        source,
    };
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
        return Err(RunError::Episode {
            method: Method::Htm,
            case: case.id,
            source: AgentError::model("no plan after the first step"),
        });
    };
    let index = PlaceIndex::new(world.as_mut(), 3000, 17)?;
    let empty = thumbnail(scene, res);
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
    let mut draw = world_of.make(draw_size)?;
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
    tiles.push(frame(goal_image, GOAL));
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

/// The HTM figure of a run for the first case of `suite`, into the report's
/// figures folder, if the run has an HTM model.
pub fn run_htm_figure(
    results: &Results,
    run: &RunLayout,
    tag: &str,
    seed: u64,
    suite: &TestSuite,
) -> Result<Option<PathBuf>> {
    let model_path = run.htm_model();
    let Some(case) = suite.cases.first() else {
        return Ok(None);
    };
    if !model_path.exists() {
        return Ok(None);
    }
    let model = HtmModel::load(&model_path)?;
    let figs = results.figures();
    std::fs::create_dir_all(&figs).map_err(|e| SimError::io(&figs, e))?;
    let name = suite.name();
    let to = figs.join(format!("{tag}-{name}-case{}-htm-graph.png", case.id));
    htm_case_figure(model, case, seed, 448, &to)?;
    Ok(Some(to))
}
