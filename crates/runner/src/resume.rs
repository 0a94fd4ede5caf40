//! What a resumed (env, seed) pair of the grid must make again, read from
//! the records alone.
//!
//! A stage runs when its record differs from the one this run would write
//! (or has none). A stage whose record matches but whose artifact is gone
//! (checkpoints and datasets are not committed: a clean clone of a
//! finished grid has their records only) runs only when something still to
//! do reads its bytes: a cell of a method that acts with it, the health
//! report, or another stage that trains from it. So a grid resumed on a
//! clean clone trains nothing when every cell is current, and a new or
//! stale cell trains only the model it needs.

use std::path::Path;

use crate::Result;
use crate::data::collect_plan;
use crate::evaluate::cell_record;
use crate::grid::{Grid, health_record};
use crate::layout::suite_file;
use crate::method::{Stage, TrainPlan};
use crate::provenance::{self, Status};

/// Why something must be done, for people (`None`: nothing to do).
pub type Why = Option<String>;

/// The cells of the pair acting with the model at `artifact` (`None`: the
/// methods without one) that are not current, and why; all of them, or
/// the first only.
fn pending_cells(
    grid: &Grid,
    env: &str,
    seed: u64,
    artifact: Option<&Path>,
    all: bool,
) -> Result<Vec<String>> {
    let world = grid.world(env)?;
    let run = grid.run(env, seed)?;
    let mut pending = Vec::new();
    for (k, id) in grid.suite_ids(env)?.into_iter().enumerate() {
        let Some(suite) = grid.suite(env, k)? else {
            break;
        };
        let file = suite_file(&grid.out.testcases(), &id.name());
        for &method in &grid.methods {
            let model = method.model_file(&run);
            if model.as_deref() != artifact {
                continue;
            }
            let (cell, record) = cell_record(
                &run,
                (&suite, &file),
                method,
                model.as_deref(),
                seed,
                &world,
            )?;
            if let Some(why) = not_current(&provenance::check(&cell, &record)) {
                pending.push(format!("cell {} {method} {why}", id.name()));
                if !all {
                    return Ok(pending);
                }
            }
        }
    }
    Ok(pending)
}

/// The first cell of the pair acting with the model at `artifact` (or with
/// no model, for `None`) that is not current, and why.
pub fn pending_cell(grid: &Grid, env: &str, seed: u64, artifact: Option<&Path>) -> Result<Why> {
    Ok(pending_cells(grid, env, seed, artifact, false)?
        .into_iter()
        .next())
}

/// The health report's reason to be made again, if it has one (only for
/// the ELAST stage's checkpoint).
pub fn pending_health(grid: &Grid, env: &str, model: &Path) -> Result<Why> {
    let (health, record, _, _) = health_record(grid, env, model)?;
    Ok(not_current(&provenance::check(&health, &record)).map(|w| format!("health report {w}")))
}

/// Whether `stage` must run now, and why: its record is not the one the
/// run writes, or its artifact is gone and a cell, the health report or a
/// later stage still to be made reads it. Called in training order, after
/// the stages before it ran (their records are this run's).
pub fn stage_need(grid: &Grid, env: &str, plan: &TrainPlan, stage: Stage) -> Result<Why> {
    let (model, record) = stage.model_record(plan)?;
    if let Some(why) = not_current(&provenance::check_record(&model, &record)) {
        return Ok(Some(why));
    }
    if model.exists() {
        return Ok(None);
    }
    let gone = |why: String| Some(format!("its checkpoint is gone and {why} reads it"));
    if let Some(why) = pending_cell(grid, env, plan.seed, Some(&model))? {
        return Ok(gone(why));
    }
    if stage != Stage::Elast {
        return Ok(None);
    }
    if let Some(why) = pending_health(grid, env, &model)? {
        return Ok(gone(why));
    }
    // On context envs Visual-BC trains from ELAST's context autoencoder.
    let lends = grid
        .world(env)?
        .make(elast_sim::DEFAULT_RESOLUTION)?
        .context_dim()
        > 0;
    let later = Stage::needed_by(&grid.methods);
    if lends
        && later.contains(&Stage::VisualBc)
        && stage_need(grid, env, plan, Stage::VisualBc)?.is_some()
    {
        return Ok(gone("Visual-BC's training".into()));
    }
    Ok(None)
}

/// Whether the pair's dataset must be collected now, and why: its record
/// is not this run's, or the file is gone and a stage must train or the
/// health report be made.
pub fn data_need(grid: &Grid, env: &str, seed: u64) -> Result<Why> {
    let world = grid.world(env)?;
    let run = grid.run(env, seed)?;
    let data = run.data();
    let (_, collect) = collect_plan(&world, seed, &grid.size(&world)?)?;
    if let Some(why) = not_current(&provenance::check_record(&data, &collect)) {
        return Ok(Some(why));
    }
    if data.exists() {
        return Ok(None);
    }
    let data_id = provenance::id_of(&data)?;
    let plan = grid.train_plan(
        world.name(),
        &run,
        (&data, &data_id),
        seed,
        elast_learn::Progress::Quiet,
    );
    for s in Stage::needed_by(&grid.methods) {
        if let Some(why) = stage_need(grid, env, &plan, s)? {
            return Ok(Some(format!(
                "it is gone and {} must run ({why})",
                s.label()
            )));
        }
        if s == Stage::Elast {
            // The report reads the dataset too (its held-out episodes).
            let (model, _) = s.model_record(&plan)?;
            if let Some(why) = pending_health(grid, env, &model)? {
                return Ok(Some(format!("it is gone and the {why}")));
            }
        }
    }
    Ok(None)
}

/// The reason in a status that is not `Reused`.
fn not_current(status: &Status) -> Why {
    match status {
        Status::Reused => None,
        Status::Made => Some("is not made yet".into()),
        Status::Redone(why) => Some(format!("is out of date: {why}")),
    }
}

/// What resuming the pair would do, a line each, in order, without doing
/// it (`elast reproduce --dry-run`). Past a stage whose record changes
/// (which changes the records of everything made from it), the lines stop
/// with what follows from it.
pub fn pending(grid: &Grid, env: &str, seed: u64) -> Result<Vec<String>> {
    let world = grid.world(env)?;
    let run = grid.run(env, seed)?;
    let data = run.data();
    let (_, collect) = collect_plan(&world, seed, &grid.size(&world)?)?;
    let mut lines = Vec::new();
    if let Some(why) = data_need(grid, env, seed)? {
        lines.push(format!("collect: the dataset {why}"));
    }
    if !provenance::check_record(&data, &collect).reused() {
        lines.push("then every model and cell of the pair, made from the new dataset".into());
        return Ok(lines);
    }
    let data_id = provenance::id_of(&data)?;
    let plan = grid.train_plan(
        world.name(),
        &run,
        (&data, &data_id),
        seed,
        elast_learn::Progress::Quiet,
    );
    for s in Stage::needed_by(&grid.methods) {
        let (model, record) = s.model_record(&plan)?;
        if let Some(why) = stage_need(grid, env, &plan, s)? {
            lines.push(format!("{}: the model {why}", s.label()));
            if !provenance::check_record(&model, &record).reused() {
                lines.push(format!(
                    "then every stage and cell made from {}",
                    model.display()
                ));
                return Ok(lines);
            }
        }
        if s == Stage::Elast {
            // A rebuilt checkpoint whose bytes differ gets its own report.
            let why = match stage_need(grid, env, &plan, s)? {
                Some(_) => {
                    Some("health report, if the rebuilt checkpoint's bytes differ".to_string())
                }
                None => pending_health(grid, env, &model)?,
            };
            if let Some(why) = why {
                lines.push(format!("inspect: the {why}"));
            }
        }
    }
    let mut artifacts: Vec<Option<std::path::PathBuf>> = Vec::new();
    for m in &grid.methods {
        let file = m.model_file(&run);
        if !artifacts.contains(&file) {
            artifacts.push(file);
        }
    }
    for artifact in &artifacts {
        for why in pending_cells(grid, env, seed, artifact.as_deref(), true)? {
            lines.push(format!("eval: {why}"));
        }
    }
    Ok(lines)
}
