//! The run's pictures for the report: training curves, a Fig.-4-like Isomap
//! of the encoded data with planned trees and paths, and episode GIFs.

use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;

use elast_control::{EpisodeTrace, run_episode};
use elast_learn::LearnedModel;
use elast_plan::Planner;
use elast_sim::dataset::{Dataset, sample_frame_indices};
use elast_sim::testcases::TestSuite;
use elast_sim::{SimError, World};

use super::curves::training_curves;
use super::figures::{DrawnPlan, episode_gif, isomap_figure};
use super::htm_figure::run_htm_figure;
use super::isomap::{Isomap, LatentIndex};
use crate::evaluate::episode_seed;
use crate::grid::Grid;
use crate::io::read_json;
use crate::layout::Results;
use crate::method::Method;
use crate::method::elast::{Shared, agent as elast_agent, planner_config};
use crate::{Result, RunError};

/// The figures of every (env, seed) run of the grid's share that has
/// none yet (its first suite's episode GIFs are missing): [`run_figures`]
/// on that suite with two episodes. Returns the files written.
pub fn grid_figures(grid: &Grid) -> Result<Vec<PathBuf>> {
    let figs = grid.out.figures();
    let mut written = Vec::new();
    for (env, seed) in grid.share() {
        let world = grid.world(env)?;
        if !grid.run(env, seed)?.dir().exists() {
            continue;
        }
        let Some(first) = grid.suite_ids(env)?.into_iter().next() else {
            continue;
        };
        let prefix = format!("{}-seed{seed}-{}-case", world.key(), first.name());
        let done = std::fs::read_dir(&figs).is_ok_and(|d| {
            d.flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        });
        if done {
            continue;
        }
        let Some(suite) = grid.suite(env, 0)? else {
            continue;
        };
        written.extend(run_figures(&grid.out, &world, seed, &suite, 2)?);
    }
    for (env, seed) in grid.share() {
        let world = grid.world(env)?;
        if !grid.run(env, seed)?.dir().exists() {
            continue;
        }
        let Some(suite) = grid.suite(env, 0)? else {
            continue;
        };
        for &method in &grid.methods {
            written.extend(failure_gifs(
                &grid.out,
                &world,
                seed,
                &suite,
                method,
                FAILURE_GIFS,
            )?);
        }
    }
    Ok(written)
}

/// Failed episodes shown per method and run (the first suite's).
pub const FAILURE_GIFS: usize = 2;

/// What the failure GIFs of one (run, suite, method) were drawn from: the
/// id of the cell file's bytes, so that a cell evaluated again (a new
/// model, a new preset) has its GIFs redrawn instead of showing episodes
/// it no longer has.
#[derive(serde::Serialize, serde::Deserialize)]
struct FailureGifs {
    cell: String,
}

/// GIFs of the first `n` cases of `suite` that `method` missed in the run
/// (by its evaluated cell), replayed with the cell's episode seeds, unless
/// the run has such GIFs from this cell already. GIFs drawn from an earlier
/// cell (`{tag}failures.json` names another, or, written before that file
/// existed, they show other cases than the cell's first misses) are
/// replaced, but only where the method's model is still there to replay
/// them; otherwise they stay. Returns the files written.
pub fn failure_gifs(
    out: &Results,
    world: &World,
    seed: u64,
    suite: &TestSuite,
    method: Method,
    n: usize,
) -> Result<Vec<PathBuf>> {
    let run = out.run(&world.key(), seed);
    let figs = out.figures();
    let name = suite.name();
    let tag = format!("{}-seed{seed}-{name}-{method}-", world.key());
    // The GIFs there already, by case.
    let existing: Vec<(usize, PathBuf)> = std::fs::read_dir(&figs)
        .map(|d| {
            d.flatten()
                .filter_map(|e| {
                    let file = e.file_name().to_string_lossy().into_owned();
                    let case = file
                        .strip_prefix(&tag)?
                        .strip_prefix("case")?
                        .strip_suffix("-failure.gif")?
                        .parse()
                        .ok()?;
                    Some((case, e.path()))
                })
                .collect()
        })
        .unwrap_or_default();
    let cell_path = run.cell(&name, method);
    let Ok(cell) = read_json::<crate::report::table::CellResult>(&cell_path) else {
        return Ok(Vec::new());
    };
    if cell.suite_hash.as_deref() != Some(suite.hash.as_str()) {
        return Ok(Vec::new());
    }
    let cell_id = crate::provenance::file_id(&cell_path)?;
    let record = figs.join(format!("{tag}failures.json"));
    // ELAST's first cases have their GIFs from `run_figures` already.
    let drawn = |case: usize| {
        method == Method::Elast
            && figs
                .join(format!(
                    "{}-seed{seed}-{name}-case{case}-failure.gif",
                    world.key()
                ))
                .exists()
    };
    let missed: Vec<usize> = cell
        .episodes
        .iter()
        .filter(|e| !e.success && !drawn(e.case))
        .map(|e| e.case)
        .take(n)
        .collect();
    if !existing.is_empty() {
        match read_json::<FailureGifs>(&record) {
            Ok(r) if r.cell == cell_id => return Ok(Vec::new()),
            Ok(_) => {}
            Err(_) => {
                let mut drawn: Vec<usize> = existing.iter().map(|e| e.0).collect();
                drawn.sort_unstable();
                let mut now = missed.clone();
                now.sort_unstable();
                if drawn == now {
                    // GIFs from before the record, of the cell's misses:
                    // name the cell, so that a later evaluation is noticed
                    // even where the same cases fail again.
                    crate::io::write_json(&record, &FailureGifs { cell: cell_id })?;
                    return Ok(Vec::new());
                }
            }
        }
    }
    let model = method.model_file(&run);
    if model
        .as_ref()
        .is_some_and(|p| method.needs_model() && !p.exists())
    {
        // Deleted since the cell was made (a finished grid keeps no models):
        // old GIFs, if any, stay rather than leave the run without any.
        return Ok(Vec::new());
    }
    for (_, path) in &existing {
        std::fs::remove_file(path).map_err(|e| SimError::io(path, e))?;
    }
    if missed.is_empty() {
        if existing.is_empty() {
            return Ok(Vec::new());
        }
        crate::io::write_json(&record, &FailureGifs { cell: cell_id })?;
        return Ok(Vec::new());
    }
    let bytes = match model.as_ref().filter(|_| method.needs_model()) {
        Some(p) => Some(std::fs::read(p).map_err(|e| SimError::io(p, e))?),
        None => None,
    };
    let mut agent = method.agent(world, bytes.as_deref())?;
    std::fs::create_dir_all(&figs).map_err(|e| SimError::io(&figs, e))?;
    let mut sim = world.make(elast_sim::DEFAULT_RESOLUTION)?;
    let mut draw = world.make(192)?;
    let mut written = Vec::new();
    for case in suite.cases.iter().filter(|c| missed.contains(&c.id)) {
        let mut trace = EpisodeTrace::default();
        run_episode(
            sim.as_mut(),
            agent.as_mut(),
            case,
            episode_seed(seed, case.id),
            Some(&mut trace),
        )
        .map_err(|source| RunError::Episode {
            method,
            case: case.id,
            source,
        })?;
        let to = figs.join(format!("{tag}case{}-failure.gif", case.id));
        episode_gif(
            draw.as_mut(),
            &case.draft.context,
            &case.draft.goal,
            &trace,
            None,
            192,
            &to,
        )?;
        written.push(to);
    }
    crate::io::write_json(&record, &FailureGifs { cell: cell_id })?;
    Ok(written)
}

/// Writes the figures of one run into the report's figures folder; returns
/// their paths.
pub fn run_figures(
    out: &Results,
    world: &World,
    seed: u64,
    suite: &TestSuite,
    episodes: usize,
) -> Result<Vec<PathBuf>> {
    let env = world.name();
    let run = out.run(&world.key(), seed);
    let figs = out.figures();
    std::fs::create_dir_all(&figs).map_err(|e| SimError::io(&figs, e))?;
    let mut written = Vec::new();
    let tag = format!("{}-seed{seed}", world.key());
    let metrics = run.elast_metrics();
    if metrics.exists() {
        let to = figs.join(format!("{tag}-training-curves.png"));
        training_curves(&read_json(&metrics)?, &to)?;
        written.push(to);
    }
    // HTM's graph and path for the suite's first case (if HTM was trained).
    written.extend(run_htm_figure(out, &run, &tag, seed, suite)?);
    let model_path = run.elast_model();
    let data_path = run.data();
    if !model_path.exists() || !data_path.exists() {
        return Ok(written);
    }
    let data = Dataset::load(&data_path)?;
    let model = Rc::new(RefCell::new(LearnedModel::load(&model_path)?));
    // Encode a sample of the data (per context, under its own scene code).
    let idx = sample_frame_indices(data.len(), 700, seed);
    let (mut latents, mut positions) = (Vec::new(), Vec::new());
    let probe = world.make(data.meta.image_size)?;
    let per_context = data.meta.context_dim > 0;
    for &t in &idx {
        if per_context {
            let c = data.context_id[t] as usize;
            let px = data.meta.image_size * data.meta.image_size * 3;
            model
                .borrow_mut()
                .set_scene(&data.context_images[c * px..(c + 1) * px])?;
        }
        latents.extend(model.borrow().encode(data.frame(t))?);
        positions.push(probe.agent_position(data.state(t)));
    }
    let dz = model.borrow().meta().latent_dim;
    let name = suite.name();
    // Trees and paths of a few test cases, planned on the learned model.
    let mut env_r = world.make(data.meta.image_size)?;
    let mut plans = Vec::new();
    let px = data.meta.image_size * data.meta.image_size * 3;
    for case in suite.cases.iter().take(3) {
        let d = &case.draft;
        env_r.set_context(&d.context)?;
        let mut scene = vec![0u8; px];
        env_r.render_scene(&mut scene)?;
        if per_context {
            model.borrow_mut().set_scene(&scene)?;
        }
        let mut img = vec![0u8; px];
        env_r.set_state(&d.start)?;
        env_r.render(&mut img)?;
        let zs = model.borrow().encode(&img)?;
        env_r.set_state(&d.goal)?;
        env_r.render(&mut img)?;
        let zg = model.borrow().encode(&img)?;
        let mut planner = Planner::new(planner_config(env))?;
        let mut shared = Shared(model.clone());
        let r = planner.solve_default(&mut shared, &zs, &zg)?;
        plans.push((r, zg));
    }
    if !per_context {
        // One Isomap per scene makes sense only without context (the latent
        // of a context env depends on its scene).
        let iso = Isomap::fit(&latents, dz, 10)?;
        let drawn: Vec<DrawnPlan> = plans
            .iter()
            .map(|(r, g)| DrawnPlan {
                tree: &r.tree,
                path: &r.path,
                goal: g,
            })
            .collect();
        let to = figs.join(format!("{tag}-{name}-isomap.png"));
        isomap_figure(&iso, &positions, &drawn, 700, &to)?;
        written.push(to);
    }
    // Episode animations with the plan drawn over the true scene.
    let index = LatentIndex::new(dz, latents, positions);
    let mut agent = elast_agent(Shared(model.clone()), env);
    let mut draw = world.make(192)?;
    let mut world = world.make(data.meta.image_size)?;
    for case in suite.cases.iter().take(episodes) {
        let mut trace = EpisodeTrace::default();
        // The case's recorded episode: the same episode seed as in evaluation.
        let episode = episode_seed(seed, case.id);
        let rec = run_episode(world.as_mut(), &mut agent, case, episode, Some(&mut trace))
            .map_err(|source| RunError::Episode {
                method: Method::Elast,
                case: case.id,
                source,
            })?;
        let verdict = if rec.success { "success" } else { "failure" };
        let to = figs.join(format!("{tag}-{name}-case{}-{verdict}.gif", case.id));
        // The index maps latents of the episode's own scene only without context.
        let index = (!per_context).then_some(&index);
        episode_gif(
            draw.as_mut(),
            &case.draft.context,
            &case.draft.goal,
            &trace,
            index,
            192,
            &to,
        )?;
        written.push(to);
    }
    Ok(written)
}
