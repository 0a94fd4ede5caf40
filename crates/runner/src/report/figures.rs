//! Pictures of what the planner did: the Fig.-4-like Isomap of the latent
//! data with planned trees and paths, and episode animations (GIF) of the
//! true scene with the goal, the agent's trail and the current plan.

use std::path::Path;

use elast_plan::Tree;
use elast_sim::render::{Canvas, save_png};
use elast_sim::{Env, SimError};

use elast_control::EpisodeTrace;

use super::isomap::{Isomap, LatentIndex};

const TREE: [u8; 3] = [120, 120, 200];
const PATH: [u8; 3] = [255, 110, 0];
const START: [u8; 3] = [0, 150, 0];
const GOAL: [u8; 3] = [140, 0, 200];
const TRAIL: [u8; 3] = [0, 110, 255];

/// A colour for a data point from its true agent position (x: red, y: blue),
/// so that the picture shows whether the latent space keeps the layout.
fn position_colour(p: [f32; 2]) -> [u8; 3] {
    let u = ((p[0] + 1.0) * 0.5).clamp(0.0, 1.0);
    let v = ((p[1] + 1.0) * 0.5).clamp(0.0, 1.0);
    [(60.0 + 180.0 * u) as u8, 200, (60.0 + 180.0 * v) as u8]
}

/// One planned query to draw in the Isomap: its tree and path (latents).
pub struct DrawnPlan<'a> {
    pub tree: &'a Tree,
    pub path: &'a [Vec<f32>],
    pub goal: &'a [f32],
}

/// The Isomap of the data (dots coloured by true position) with the trees
/// (thin) and paths (thick) of some queries, start and goal marked.
pub fn isomap_figure(
    iso: &Isomap,
    positions: &[[f32; 2]],
    plans: &[DrawnPlan],
    size: usize,
    path: &Path,
) -> Result<(), SimError> {
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for c in &iso.coords {
        for k in 0..2 {
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
    }
    let scale = 1.8 / (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-6);
    let to_canvas = |c: [f32; 2]| {
        [
            (c[0] - 0.5 * (lo[0] + hi[0])) * scale,
            (c[1] - 0.5 * (lo[1] + hi[1])) * scale,
        ]
    };
    let mut canvas = Canvas::new(size)?;
    canvas.clear([255, 255, 255]);
    for (c, p) in iso.coords.iter().zip(positions) {
        canvas.fill_circle(to_canvas(*c), 0.008, position_colour(*p));
    }
    for plan in plans {
        let t = plan.tree;
        for i in 0..t.len() {
            if let Some(p) = t.parents[i] {
                let (a, b) = (
                    to_canvas(iso.project(t.latent(p))),
                    to_canvas(iso.project(t.latent(i))),
                );
                canvas.polyline(&[a, b], 0.003, TREE);
            }
        }
        let route: Vec<[f32; 2]> = plan
            .path
            .iter()
            .map(|z| to_canvas(iso.project(z)))
            .collect();
        canvas.polyline(&route, 0.012, PATH);
        if let Some(s) = route.first() {
            canvas.fill_circle(*s, 0.02, START);
        }
        canvas.ring(to_canvas(iso.project(plan.goal)), 0.03, 0.008, GOAL);
    }
    let mut rgb = vec![0u8; size * size * 3];
    canvas.write_rgb(&mut rgb)?;
    save_png(path, size, size, &rgb)
}

/// An animated GIF of an episode: each frame the true scene, the goal ring,
/// the agent's trail so far and the current plan (latent nodes drawn at the
/// true position of their nearest training latent).
pub fn episode_gif(
    env: &mut dyn Env,
    context: &[f32],
    goal_state: &[f32],
    trace: &EpisodeTrace,
    index: Option<&LatentIndex>,
    size: usize,
    path: &Path,
) -> crate::Result<()> {
    env.set_context(context)?;
    let goal = env.agent_position(goal_state);
    let mut frames = Vec::with_capacity(trace.states.len());
    let mut trail = Vec::new();
    let mut rgb = vec![0u8; size * size * 3];
    for (t, state) in trace.states.iter().enumerate() {
        env.set_state(state)?;
        env.render(&mut rgb)?;
        let mut canvas = Canvas::from_rgb(size, &rgb)?;
        trail.push(env.agent_position(state));
        canvas.polyline(&trail, 0.012, TRAIL);
        if let (Some(index), Some(Some(plan))) = (index, trace.plans.get(t)) {
            let route: Vec<[f32; 2]> = plan.iter().map(|z| index.position(z)).collect();
            canvas.polyline(&route, 0.01, PATH);
        }
        canvas.ring(goal, 0.1, 0.015, GOAL);
        canvas.write_rgb(&mut rgb)?;
        frames.push(rgb.clone());
    }
    write_gif(path, size, &frames, 12)
}

/// Write RGB frames as an endlessly looping GIF, atomically.
pub fn write_gif(path: &Path, size: usize, frames: &[Vec<u8>], delay_cs: u16) -> crate::Result<()> {
    let side =
        u16::try_from(size).map_err(|_| SimError::Invalid(format!("GIF side {size} too large")))?;
    let encode = || -> Result<Vec<u8>, gif::EncodingError> {
        let mut bytes = Vec::new();
        {
            let mut enc = gif::Encoder::new(&mut bytes, side, side, &[])?;
            enc.set_repeat(gif::Repeat::Infinite)?;
            for rgb in frames {
                let mut frame = gif::Frame::from_rgb_speed(side, side, rgb, 10);
                frame.delay = delay_cs;
                enc.write_frame(&frame)?;
            }
        }
        Ok(bytes)
    };
    let bytes = encode().map_err(|e| SimError::file(path, format!("GIF encoding: {e}")))?;
    crate::io::write_file(path, &bytes)
}
