//! Pictures of a run's inputs: a dataset's frames and a suite's test cases.

use std::path::Path;

use elast_sim::dataset::{Dataset, sample_frame_indices};
use elast_sim::oracle::replay;
use elast_sim::render::{Canvas, save_png, tile_images};
use elast_sim::testcases::TestSuite;
use elast_sim::{SimError, make_env};

/// Frames in a dataset montage.
pub const MONTAGE_FRAMES: usize = 64;

const TRAIL: [u8; 3] = [255, 140, 0];
const GOAL: [u8; 3] = [140, 0, 200];

/// A grid of `n` frames sampled from the dataset.
pub fn dataset_montage(data: &Dataset, n: usize, path: &Path) -> Result<(), SimError> {
    let idx = sample_frame_indices(data.len(), n, data.meta.seed);
    let frames: Vec<Vec<u8>> = idx.iter().map(|&t| data.frame(t).to_vec()).collect();
    let cols = (frames.len() as f32).sqrt().ceil() as usize;
    let (w, h, img) = tile_images(&frames, data.meta.image_size, cols);
    save_png(path, w, h, &img)
}

/// One panel per test case (up to `max_cases`): the scene at the start, the
/// witness's route of the agent's reference point, the goal as a ring and
/// (for arms and cables) the goal configuration drawn faintly.
pub fn testcase_panels(
    suite: &TestSuite,
    layout: Option<&Path>,
    max_cases: usize,
    size: usize,
    path: &Path,
) -> Result<(), SimError> {
    let mut env = make_env(&suite.env, layout, size)?;
    let mut panels = Vec::new();
    for case in suite.cases.iter().take(max_cases) {
        let d = &case.draft;
        env.set_context(&d.context)?;
        let mut goal_img = vec![0u8; size * size * 3];
        env.set_state(&d.goal)?;
        env.render(&mut goal_img)?;
        let mut start_img = vec![0u8; size * size * 3];
        env.set_state(&d.start)?;
        env.render(&mut start_img)?;
        // Goal configuration at 35 % over the start scene.
        let blended: Vec<u8> = start_img
            .iter()
            .zip(&goal_img)
            .map(|(&s, &g)| {
                if s == g {
                    s
                } else {
                    ((s as u16 * 65 + g as u16 * 35) / 100) as u8
                }
            })
            .collect();
        let mut canvas = Canvas::from_rgb(size, &blended)?;
        let mut trail = vec![env.agent_position(&d.start)];
        replay(env.as_mut(), &d.start, &d.goal, &[])?;
        for a in &d.witness {
            env.step(a)?;
            trail.push(env.agent_position(&env.state()));
        }
        canvas.polyline(&trail, 0.02, TRAIL);
        canvas.ring(env.agent_position(&d.goal), 0.1, 0.02, GOAL);
        let mut rgb = vec![0u8; size * size * 3];
        canvas.write_rgb(&mut rgb)?;
        panels.push(rgb);
    }
    let cols = (panels.len() as f32).sqrt().ceil() as usize;
    let (w, h, img) = tile_images(&panels, size, cols);
    save_png(path, w, h, &img)
}
