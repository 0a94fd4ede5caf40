//! Evaluating one method on one suite: its episodes in parallel, and the
//! evaluated cell written as a JSON record.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use elast_control::{EpisodeRecord, run_episode};
use elast_sim::testcases::TestSuite;
use elast_sim::{DEFAULT_RESOLUTION, SimError, World};

use crate::io::{train_seconds, write_json};
use crate::layout::RunLayout;
use crate::method::Method;
use crate::provenance::{self, Record, Status};
use crate::report::table::CellResult;
use crate::{Result, RunError};

/// The seed of the episode on case `case` of a run with seed `run_seed`.
pub fn episode_seed(run_seed: u64, case: usize) -> u64 {
    elast_sim::seed::mix(run_seed, case as u64)
}

/// One cell to evaluate.
#[derive(Clone, Copy)]
pub struct CellSpec<'a> {
    pub suite: &'a TestSuite,
    pub method: Method,
    /// The method's checkpoint, if it needs one.
    pub model: Option<&'a Path>,
    /// The run seed (with the case, the seed of each episode).
    pub seed: u64,
    /// The suite's world (a built-in env or a custom block world).
    pub world: &'a World,
}

/// The error unless `bytes`, the checkpoint of `method` read from `path`,
/// is an elast checkpoint trained in `world` (its env and, for a custom
/// block world, its layout's hash): a model trained on another world would
/// run, and mean nothing.
pub fn check_trained_on(method: Method, path: &Path, bytes: &[u8], world: &World) -> Result<()> {
    let trained = elast_learn::trained_world(bytes).map_err(|e| RunError::Load {
        method,
        path: path.to_path_buf(),
        source: Box::new(e.into()),
    })?;
    if trained != *world {
        return Err(RunError::Invalid(format!(
            "{}: the {method} model was trained on {trained}, not on {world} (the suite's world)",
            path.display()
        )));
    }
    Ok(())
}

/// The error unless `world` is the one `suite` was drawn in.
pub fn check_suite_world(suite: &TestSuite, world: &World) -> Result<()> {
    if suite.env != world.name() || suite.layout_hash != world.layout_hash() {
        return Err(RunError::Invalid(format!(
            "the suite {} was drawn in {}{}, not in {world}",
            suite.name(),
            suite.env,
            suite
                .layout_hash
                .as_ref()
                .map_or(String::new(), |h| format!(
                    " (custom layout {})",
                    &h[..h.len().min(8)]
                ))
        )));
    }
    Ok(())
}

/// Evaluates a cell, episodes in parallel. Results do not depend on the
/// thread count: every episode's randomness comes from its case and the
/// run seed.
pub fn evaluate(cell: &CellSpec, done: &(dyn Fn(usize) + Sync)) -> Result<CellResult> {
    let CellSpec {
        suite,
        method,
        model,
        seed,
        world,
    } = *cell;
    check_suite_world(suite, world)?;
    let bytes = match (method.needs_model(), model) {
        (true, Some(p)) => Some(std::fs::read(p).map_err(|e| SimError::io(p, e))?),
        (true, None) => return Err(RunError::MissingModel { method }),
        (false, _) => None,
    };
    if let (Some(b), Some(path)) = (bytes.as_deref(), model) {
        check_trained_on(method, path, b, world)?;
    }
    // Fail here, with the typed error, if the agent or the env cannot be
    // built at all; the workers then build their own.
    method
        .agent(world, bytes.as_deref())
        .map_err(|e| match model {
            Some(path) => RunError::Load {
                method,
                path: path.to_path_buf(),
                source: Box::new(e),
            },
            None => e,
        })?;
    world.make(DEFAULT_RESOLUTION)?;
    // One libtorch thread per episode worker: episodes are the parallelism.
    // The caller's setting comes back afterwards.
    let threads = tch::get_num_threads();
    tch::set_num_threads(1);
    let finished = AtomicUsize::new(0);
    let episodes = suite
        .cases
        .par_iter()
        .map_init(
            || -> Result<_> {
                Ok((
                    method.agent(world, bytes.as_deref())?,
                    world.make(DEFAULT_RESOLUTION)?,
                ))
            },
            |worker, case| -> Result<EpisodeRecord> {
                let (agent, world) = match worker {
                    Ok(w) => w,
                    // Only the first case of a failed worker sees its error.
                    Err(e) => return Err(std::mem::replace(e, RunError::WorkerFailed)),
                };
                let rec = run_episode(
                    world.as_mut(),
                    agent.as_mut(),
                    case,
                    episode_seed(seed, case.id),
                    None,
                )
                .map_err(|source| RunError::Episode {
                    method,
                    case: case.id,
                    source,
                })?;
                done(finished.fetch_add(1, Ordering::Relaxed) + 1);
                Ok(rec)
            },
        )
        .collect::<Result<Vec<_>>>();
    tch::set_num_threads(threads);
    Ok(CellResult {
        suite: suite.name(),
        suite_hash: Some(suite.hash.clone()),
        method,
        seed,
        episodes: episodes?,
        train_seconds: model
            .filter(|_| method.needs_model())
            .and_then(train_seconds),
    })
}

/// Stage: one evaluated cell of a run, written as JSON, unless one made
/// from the same suite (by its bytes, in `suite_file`), model (by its
/// record) and seed is there; returns its path and how it stood.
pub fn ensure_cell(
    run: &RunLayout,
    suite: (&TestSuite, &Path),
    method: Method,
    model: Option<&Path>,
    seed: u64,
    world: &World,
) -> Result<(PathBuf, Status)> {
    let (path, record) = cell_record(run, suite, method, model, seed, world)?;
    let suite = suite.0;
    let status = provenance::ensure(&path, &record, || {
        let spec = CellSpec {
            suite,
            method,
            model,
            seed,
            world,
        };
        write_json(&path, &evaluate(&spec, &|_| {})?)
    })?;
    Ok((path, status))
}

/// An evaluated cell's file and the record it is written with: the
/// method, seed and suite (by its bytes, in `suite.1`), the model's record
/// (read beside `model`, which itself need not be there) and, for ELAST's
/// variants, the env's planner settings.
pub fn cell_record(
    run: &RunLayout,
    suite: (&TestSuite, &Path),
    method: Method,
    model: Option<&Path>,
    seed: u64,
    world: &World,
) -> Result<(PathBuf, Record)> {
    let (suite, suite_file) = suite;
    let name = suite.name();
    let path = run.cell(&name, method);
    let mut record = Record::new(
        "eval",
        serde_json::json!({ "method": method, "seed": seed, "suite": name, "cases": suite.cases.len() }),
    )
    .input("suite", &provenance::file_id(suite_file)?);
    // ELAST's results depend on its planner settings, which differ by env.
    if let Some(v) = method.elast_variant() {
        for (key, value) in crate::method::elast::cell_settings(world.name(), v)? {
            record.settings[key] = value;
        }
    }
    if let Some(m) = model.filter(|_| method.needs_model()) {
        record = record.input("model", &provenance::id_of(m)?);
    }
    Ok((path, record))
}
