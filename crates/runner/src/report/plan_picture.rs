//! Pictures of a planner's tree and path over the true scene.

use std::path::Path;

use elast_plan::PlanResult;
use elast_sim::render::{Canvas, save_png};
use elast_sim::{Env, SimError};

const TREE: [u8; 3] = [150, 150, 220];
const PATH: [u8; 3] = [255, 120, 0];
const GOAL: [u8; 3] = [140, 0, 200];

/// Draw the tree (edges between the agent positions of nodes), the returned
/// path and the goal over the scene rendered at the start state.
/// `position_of` maps a latent to a point in the workspace.
pub fn draw_plan(
    env: &mut dyn Env,
    start_state: &[f32],
    goal_position: [f32; 2],
    result: &PlanResult,
    position_of: &dyn Fn(&[f32]) -> [f32; 2],
    size: usize,
    path: &Path,
) -> Result<(), SimError> {
    let mut scene = vec![0u8; size * size * 3];
    env.set_state(start_state)?;
    env.render(&mut scene)?;
    let mut canvas = Canvas::from_rgb(size, &scene)?;
    let tree = &result.tree;
    for i in 0..tree.len() {
        if let Some(p) = tree.parents[i] {
            let (a, b) = (position_of(tree.latent(p)), position_of(tree.latent(i)));
            canvas.polyline(&[a, b], 0.006, TREE);
        }
    }
    let route: Vec<[f32; 2]> = result.path.iter().map(|z| position_of(z)).collect();
    canvas.polyline(&route, 0.02, PATH);
    canvas.ring(goal_position, 0.1, 0.015, GOAL);
    let mut rgb = vec![0u8; size * size * 3];
    canvas.write_rgb(&mut rgb)?;
    save_png(path, size, size, &rgb)
}
