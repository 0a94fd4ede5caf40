//! What a resumed (env, seed) pair of the grid must make again, read from
//! the records alone.
//!
//! A stage runs when its record differs from the one this run would write
//! (or there is none). A stage whose record matches but whose artifact is
//! gone (checkpoints and datasets are not committed: a clean clone of a
//! finished grid has their records only) runs only when something still to
//! do reads its bytes: a cell of a method that acts with it, the health
//! report, or another stage that trains from it. So a grid resumed on a
//! clean clone trains nothing when every cell is current, and a new or
//! stale cell trains only the model it acts with.

use std::path::{Path, PathBuf};

use crate::Result;
use crate::data::collect_plan;
use crate::evaluate::cell_record;
use crate::grid::{Grid, health_record};
use crate::layout::{RunLayout, suite_file};
use crate::method::{Stage, TrainPlan};
use crate::provenance::{self, Record, Status};

/// Why something must be done, for people (`None`: nothing to do).
pub type Why = Option<String>;

/// A cell still to evaluate: `eval <suite> <method>`, and why.
struct PendingCell {
    label: String,
    why: String,
}

/// The cells of the pair acting with the model at `artifact` (`None`: the
/// methods without one) that are not current; all of them, or the first
/// only. With `renewed`, every such cell is listed: its model is made anew
/// with a new record, which no cell was made from.
fn pending_cells(
    grid: &Grid,
    (env, seed): (&str, u64),
    artifact: Option<&Path>,
    all: bool,
    renewed: bool,
) -> Result<Vec<PendingCell>> {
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
            let why = match renewed {
                true => Some("its model is trained anew".to_string()),
                false => {
                    let (cell, record) = cell_record(
                        &run,
                        (&suite, &file),
                        method,
                        model.as_deref(),
                        seed,
                        &world,
                    )?;
                    not_current(&provenance::check(&cell, &record))
                }
            };
            if let Some(why) = why {
                pending.push(PendingCell {
                    label: format!("eval {} {method}", id.name()),
                    why,
                });
                if !all {
                    return Ok(pending);
                }
            }
        }
    }
    Ok(pending)
}

/// The health report's reason to be made again, if it has one (of the
/// ELAST stage's checkpoint `model`, whose record is current).
pub fn pending_health(grid: &Grid, env: &str, model: &Path) -> Result<Why> {
    let (health, record, _, _) = health_record(grid, env, model)?;
    Ok(not_current(&provenance::check(&health, &record)))
}

/// Whether `stage` must run now, and why: its record is not the one the
/// run writes, or its artifact is gone and a cell, the health report or a
/// later stage still to be made reads it. The records of the stages
/// before it must be current (this run's): Visual-BC's record names
/// ELAST's.
pub fn stage_need(grid: &Grid, env: &str, plan: &TrainPlan, stage: Stage) -> Result<Why> {
    let (model, record) = stage.model_record(plan)?;
    if let Some(why) = not_current(&record_status(&model, &record)) {
        return Ok(Some(why));
    }
    if model.exists() {
        return Ok(None);
    }
    let needed_by = |what: String| Some(format!("missing; needed by {what}"));
    if let Some(cell) = pending_cells(grid, (env, plan.seed), Some(&model), false, false)?
        .into_iter()
        .next()
    {
        return Ok(needed_by(format!("{} ({})", cell.label, cell.why)));
    }
    if stage != Stage::Elast {
        return Ok(None);
    }
    if let Some(why) = pending_health(grid, env, &model)? {
        return Ok(needed_by(format!("inspect ({why})")));
    }
    // On context envs Visual-BC trains from ELAST's context autoencoder.
    let later = Stage::needed_by(&grid.methods);
    if grid.has_contexts(&grid.world(env)?)?
        && later.contains(&Stage::VisualBc)
        && stage_need(grid, env, plan, Stage::VisualBc)?.is_some()
    {
        return Ok(needed_by(Stage::VisualBc.label().to_string()));
    }
    Ok(None)
}

/// The pair's dataset, the record its collection writes, and whether that
/// record is current.
fn data_of(grid: &Grid, env: &str, seed: u64) -> Result<(PathBuf, Record, Status)> {
    let world = grid.world(env)?;
    let data = grid.run(env, seed)?.data();
    let (_, collect) = collect_plan(&world, seed, &grid.size(&world)?)?;
    let status = record_status(&data, &collect);
    Ok((data, collect, status))
}

/// Whether the pair's dataset must be collected now, and why: its record
/// is not this run's, or the file is gone and a stage must train or the
/// health report be made (they read it).
pub fn data_need(grid: &Grid, env: &str, seed: u64) -> Result<Why> {
    let (data, _, status) = data_of(grid, env, seed)?;
    if let Some(why) = not_current(&status) {
        return Ok(Some(why));
    }
    if data.exists() {
        return Ok(None);
    }
    let (run, data_id) = (grid.run(env, seed)?, provenance::id_of(&data)?);
    let plan = quiet_plan(grid, env, &run, (&data, &data_id), seed);
    for s in Stage::needed_by(&grid.methods) {
        if stage_need(grid, env, &plan, s)?.is_some() {
            return Ok(Some(format!("missing; needed by {}", s.label())));
        }
        if s == Stage::Elast {
            // The report reads the dataset too (its held-out episodes).
            let (model, _) = s.model_record(&plan)?;
            if pending_health(grid, env, &model)?.is_some() {
                return Ok(Some("missing; needed by inspect".into()));
            }
        }
    }
    Ok(None)
}

/// What resuming the pair would do, a line each, in order, without doing
/// it (`elast reproduce --dry-run`; like a run, it generates the env's
/// test suites where they are missing). A model trained with a new record
/// (new settings or data) renews everything made from it: Visual-BC's
/// training on ELAST's, every cell acting with it, its health report.
pub fn pending(grid: &Grid, env: &str, seed: u64) -> Result<Vec<String>> {
    let run = grid.run(env, seed)?;
    let stages = Stage::needed_by(&grid.methods);
    let mut lines = Vec::new();
    // The artifacts made anew with a new record.
    let mut renewed: Vec<PathBuf> = Vec::new();
    let (data, _, data_status) = data_of(grid, env, seed)?;
    if let Some(why) = data_need(grid, env, seed)? {
        lines.push(format!("collect: {why}"));
    }
    if data_status.reused() {
        let data_id = provenance::id_of(&data)?;
        let plan = quiet_plan(grid, env, &run, (&data, &data_id), seed);
        for &s in &stages {
            let model = s.artifact(&run);
            // Visual-BC's record names ELAST's, which changes.
            let from_renewed =
                s == Stage::VisualBc && renewed.contains(&Stage::Elast.artifact(&run));
            let need = match from_renewed {
                true => Some("its input, the ELAST model, is trained anew".to_string()),
                false => stage_need(grid, env, &plan, s)?,
            };
            if let Some(why) = &need {
                lines.push(format!("{}: {why}", s.label()));
                let (_, record) = s.model_record(&plan)?;
                if from_renewed || !record_status(&model, &record).reused() {
                    renewed.push(model.clone());
                }
            }
            if s != Stage::Elast {
                continue;
            }
            // A rebuilt checkpoint whose bytes differ gets its own report.
            let why = match (renewed.contains(&model), pending_health(grid, env, &model)?) {
                (true, _) => Some("its model is trained anew".to_string()),
                (false, Some(why)) => Some(why),
                (false, None) if need.is_some() => {
                    Some("made again if the rebuilt checkpoint's bytes differ".to_string())
                }
                (false, None) => None,
            };
            if let Some(why) = why {
                lines.push(format!("inspect: {why}"));
            }
        }
    } else {
        for &s in &stages {
            lines.push(format!("{}: trained on the new dataset", s.label()));
            renewed.push(s.artifact(&run));
        }
        if stages.contains(&Stage::Elast) {
            lines.push("inspect: of the new model".into());
        }
    }
    let mut artifacts: Vec<Option<PathBuf>> = Vec::new();
    for m in &grid.methods {
        let file = m.model_file(&run);
        if !artifacts.contains(&file) {
            artifacts.push(file);
        }
    }
    for artifact in &artifacts {
        let anew = artifact.as_ref().is_some_and(|a| renewed.contains(a));
        for cell in pending_cells(grid, (env, seed), artifact.as_deref(), true, anew)? {
            lines.push(format!("{}: {}", cell.label, cell.why));
        }
    }
    Ok(lines)
}

/// A plan of the grid for reading records (no progress shown).
fn quiet_plan<'a>(
    grid: &Grid,
    env: &'a str,
    run: &'a RunLayout,
    data: (&'a Path, &'a str),
    seed: u64,
) -> TrainPlan<'a> {
    grid.train_plan(env, run, data, seed, elast_learn::Progress::Quiet)
}

/// How the record of `artifact` stands against `expected`, whether or not
/// the artifact is there; `Made` when neither the artifact nor a record is.
fn record_status(artifact: &Path, expected: &Record) -> Status {
    if !artifact.exists() && !provenance::record_file(artifact).exists() {
        return Status::Made;
    }
    provenance::check_record(artifact, expected)
}

/// The reason in a status that is not `Reused`.
fn not_current(status: &Status) -> Why {
    match status {
        Status::Reused => None,
        Status::Made => Some("not made yet".into()),
        Status::Redone(why) => Some(format!("out of date: {why}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::{write_file, write_json};
    use crate::method::Method;
    use crate::{Results, RunError};

    /// Writes the records a finished pair of `grid` keeps on a clean clone
    /// (dataset, ELAST and Visual-BC models: records only; the health
    /// report: file and record), and no cell. Returns the pair's folder.
    fn clean_clone(grid: &Grid, env: &str) -> std::result::Result<RunLayout, RunError> {
        let world = grid.world(env)?;
        let run = grid.run(env, 0)?;
        let (_, collect) = collect_plan(&world, 0, &grid.size(&world)?)?;
        write_json(&provenance::record_file(&run.data()), &collect)?;
        let (data, data_id) = (run.data(), provenance::id_of(&run.data())?);
        let plan = quiet_plan(grid, env, &run, (&data, &data_id), 0);
        for s in [Stage::Elast, Stage::VisualBc] {
            let (model, record) = s.model_record(&plan)?;
            write_json(&provenance::record_file(&model), &record)?;
        }
        let (health, record, _, _) = health_record(grid, env, &run.elast_model())?;
        write_file(&health, b"{}")?;
        write_json(&provenance::record_file(&health), &record)?;
        Ok(run)
    }

    /// Visual-BC borrows ELAST's context autoencoder on a context env, so
    /// a Visual-BC cell still to do there needs the ELAST checkpoint
    /// rebuilt first; on block-s it does not.
    #[test]
    fn visual_bc_to_train_needs_elast_only_on_context_envs() {
        let out = std::env::temp_dir().join(format!("elast-resume-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        for (env, lends) in [("planar-robot", true), ("block-s", false)] {
            let grid = Grid {
                envs: vec![env.into()],
                seeds: vec![0],
                methods: vec![Method::VisualBc],
                quick: true,
                episodes: None,
                contexts: None,
                cases: 2,
                precision: None,
                out: Results::new(&out),
                shard: (0, 1),
                layout: None,
            };
            let run = clean_clone(&grid, env).expect("records written");
            let data = run.data();
            let data_id = provenance::id_of(&data).expect("data record");
            let plan = quiet_plan(&grid, env, &run, (&data, &data_id), 0);
            let bc = stage_need(&grid, env, &plan, Stage::VisualBc).expect("reads");
            assert!(
                bc.as_deref()
                    .is_some_and(|w| w.starts_with("missing; needed by eval")),
                "{env}: {bc:?}"
            );
            let elast = stage_need(&grid, env, &plan, Stage::Elast).expect("reads");
            match lends {
                true => assert_eq!(
                    elast.as_deref(),
                    Some("missing; needed by train visual-bc"),
                    "{env}"
                ),
                false => assert_eq!(elast, None, "{env}"),
            }
            let data = data_need(&grid, env, 0).expect("reads");
            // The first stage to train reads the dataset.
            let first = if lends { "train" } else { "train visual-bc" };
            assert_eq!(data, Some(format!("missing; needed by {first}")), "{env}");
            // With Visual-BC's cells current, nothing needs either model.
            for (k, id) in grid.suite_ids(env).expect("ids").into_iter().enumerate() {
                let suite = grid.suite(env, k).expect("suite").expect("generated");
                let file = suite_file(&grid.out.testcases(), &id.name());
                let model = run.visual_bc_model();
                let world = grid.world(env).expect("world");
                let (cell, record) = cell_record(
                    &run,
                    (&suite, &file),
                    Method::VisualBc,
                    Some(&model),
                    0,
                    &world,
                )
                .expect("record");
                write_file(&cell, b"{}").expect("cell");
                write_json(&provenance::record_file(&cell), &record).expect("cell record");
            }
            assert_eq!(pending(&grid, env, 0).expect("reads"), Vec::<String>::new());
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}
