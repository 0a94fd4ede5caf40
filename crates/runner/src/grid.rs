//! The experiment grid of SPEC §7: for every (env, seed) collect the data,
//! train the models the methods need, and evaluate every method on the
//! fixed test cases. Every (env, seed) pair is independent, with its own
//! folder; `shard (i, n)` takes every n-th pair, so a cluster job array can
//! run the grid. Every stage writes its artifact atomically and is skipped
//! when the artifact is already there, so an interrupted run resumes where
//! it stopped.

use elast_learn::Progress;
use std::path::{Path, PathBuf};

use elast_sim::World;
use elast_sim::testcases::TestSuite;

use crate::data::{SizeRequest, ensure_data};
use crate::evaluate::ensure_cell;
use crate::inspect::{HEALTH_FILE, held_out_seed, inspect, side_probe_level};
use crate::io::{read_json, sorted_entries};
use crate::layout::{Results, RunLayout, suite_file};
use crate::method::{Method, Stage, TrainPlan};
use crate::provenance::{self, Record, Status};
use crate::report::table::CellResult;
use crate::resume::{data_need, stage_need};
use crate::suites::{Generate, SuiteId, load_or_generate, suites_of};
use crate::{Result, RunError};

/// What to run.
#[derive(Debug, Clone)]
pub struct Grid {
    pub envs: Vec<String>,
    pub seeds: Vec<u64>,
    pub methods: Vec<Method>,
    /// Quick presets (small data, short training) instead of the paper's.
    pub quick: bool,
    /// Episodes (per context, on context envs) of the collected datasets,
    /// replacing the preset's: `elast demo` trains the quick preset on 400
    /// block-s episodes instead of 100, enough for ELAST to cross the S.
    pub episodes: Option<usize>,
    /// Contexts of the collected datasets of the context envs (block-param,
    /// planar-robot), replacing the preset's (`SizeRequest::resolve`); the
    /// other envs' datasets keep theirs.
    pub contexts: Option<usize>,
    /// Test cases per suite (100 in the paper).
    pub cases: usize,
    /// The convolutions' arithmetic in training (ELAST's encoder and
    /// Visual-BC's), replacing the presets'; `None`: the presets'.
    pub precision: Option<elast_learn::Precision>,
    pub out: Results,
    /// `(i, n)`: run the pairs whose index is `i` modulo `n`.
    pub shard: (usize, usize),
    /// A custom block world (a layout TOML file) instead of a built-in
    /// env: `envs` is then its name alone. Its runs, suites and cells are
    /// filed under the layout's name and hash ([`World::key`]).
    pub layout: Option<PathBuf>,
}

impl Grid {
    /// The (env, seed) pairs of this shard: every `n`-th of the grid's
    /// pairs (envs outer, seeds inner), starting at the `i`-th.
    pub fn share(&self) -> Vec<(&str, u64)> {
        let (i, n) = self.shard;
        self.envs
            .iter()
            .flat_map(|e| self.seeds.iter().map(move |&s| (e.as_str(), s)))
            .enumerate()
            .filter(|(k, _)| n > 0 && k % n == i)
            .map(|(_, p)| p)
            .collect()
    }

    /// The world of one of the grid's envs: the built-in env, or the
    /// grid's custom layout (which must be named `env`).
    pub fn world(&self, env: &str) -> Result<World> {
        Ok(World::resolve(Some(env), self.layout.as_deref())?)
    }

    /// The error unless the grid's shard and layout settings make sense.
    pub fn validate(&self) -> Result<()> {
        let (i, n) = self.shard;
        if n == 0 || i >= n {
            return Err(RunError::Invalid(format!(
                "--shard {i}/{n}: need 0 <= i < n"
            )));
        }
        if self.layout.is_some() && self.envs.len() != 1 {
            return Err(RunError::Invalid(format!(
                "--layout runs one world, the layout's; got {} envs ({})",
                self.envs.len(),
                self.envs.join(", ")
            )));
        }
        Ok(())
    }

    /// Whether `world` has contexts (block-param, planar-robot): their
    /// datasets take `contexts`, and Visual-BC borrows ELAST's context
    /// autoencoder there.
    pub fn has_contexts(&self, world: &World) -> Result<bool> {
        Ok(world.make(elast_sim::DEFAULT_RESOLUTION)?.context_dim() > 0)
    }

    /// The size of the grid's datasets of `world` (`contexts` only where
    /// the world has contexts).
    pub fn size(&self, world: &World) -> Result<SizeRequest> {
        let context_env = self.has_contexts(world)?;
        Ok(SizeRequest {
            quick: self.quick,
            episodes: self.episodes,
            contexts: self.contexts.filter(|_| context_env),
            ..SizeRequest::default()
        })
    }

    /// The folder of an (env, seed) run of the grid.
    pub fn run(&self, env: &str, seed: u64) -> Result<RunLayout> {
        Ok(self.out.run(&self.world(env)?.key(), seed))
    }

    /// The suites of an env of the grid, keyed by its world's layout.
    pub fn suite_ids(&self, env: &str) -> Result<Vec<SuiteId>> {
        let hash = self.world(env)?.layout_hash();
        Ok(suites_of(env)
            .into_iter()
            .map(|id| id.in_layout(hash.clone()))
            .collect())
    }

    /// What a run of the grid trains for `env` in `run` from the dataset
    /// `data` (whose record's id is `data_id`).
    pub fn train_plan<'a>(
        &self,
        env: &'a str,
        run: &'a RunLayout,
        (data, data_id): (&'a Path, &'a str),
        seed: u64,
        progress: Progress,
    ) -> TrainPlan<'a> {
        TrainPlan {
            env,
            run,
            data,
            data_id,
            seed,
            quick: self.quick,
            precision: self.precision,
            progress,
        }
    }

    /// The first `cases` test cases of a suite of the grid's results folder.
    pub fn suite(&self, env: &str, index: usize) -> Result<Option<TestSuite>> {
        let Some(id) = self.suite_ids(env)?.into_iter().nth(index) else {
            return Ok(None);
        };
        let how = Generate {
            layout: self.layout.as_deref(),
            ..Generate::default()
        };
        let (suite, _) = load_or_generate(&self.out.testcases(), &id, self.cases, &how)?;
        Ok(Some(suite))
    }
}

/// Events the caller may show (progress lines and bars).
pub enum Event<'a> {
    /// What the run is going to do, in order, before it starts: one kind
    /// per stage (`collect`, `train`, `inspect`, `train visual-bc`, `train
    /// htm`, `eval <method>`); every later `Stage` of these kinds and every
    /// `Cell` is one of them done.
    Plan { stages: &'a [String] },
    Stage {
        env: &'a str,
        seed: u64,
        stage: &'a str,
        status: &'a Status,
    },
    /// A temporary file a killed run left, removed at the start.
    StaleTemp { path: &'a std::path::Path },
    Cell {
        env: &'a str,
        seed: u64,
        suite: &'a str,
        method: Method,
        success: Option<f64>,
        /// Found done before, not evaluated now.
        reused: bool,
    },
}

/// The file of a run's per-epoch training lines (`elast reproduce`).
pub const TRAIN_LOG: &str = "train.log";

/// Runs the grid's share: data, models, every cell. Already finished stages
/// are found and not redone.
pub fn reproduce(grid: &Grid, on: &dyn Fn(Event)) -> Result<()> {
    grid.validate()?;
    for path in elast_sim::io::remove_stale_temps(grid.out.dir()) {
        on(Event::StaleTemp { path: &path });
    }
    let mut plan = Vec::new();
    for (env, _) in grid.share() {
        plan.push("collect".to_string());
        for s in Stage::needed_by(&grid.methods) {
            plan.push(s.label().to_string());
            if s == Stage::Elast {
                plan.push("inspect".to_string());
            }
        }
        for _ in grid.suite_ids(env)? {
            plan.extend(grid.methods.iter().map(|m| format!("eval {m}")));
        }
    }
    on(Event::Plan { stages: &plan });
    for (env, seed) in grid.share() {
        let world = grid.world(env)?;
        let run = grid.run(env, seed)?;
        let stage = |stage: &str, status: &Status| {
            on(Event::Stage {
                env,
                seed,
                stage,
                status,
            })
        };
        let data = run.data();
        // A dataset or checkpoint whose record matches is collected or
        // trained again only when something still to do reads it (it may
        // have been deleted: `resume`).
        let status = match data_need(grid, env, seed)? {
            Some(_) => ensure_data(&data, &world, seed, &grid.size(&world)?)?,
            None => Status::Reused,
        };
        stage("collect", &status);
        let data_id = provenance::id_of(&data)?;
        // Training's per-epoch lines go to the run's log, not the terminal.
        elast_learn::set_log(Some(run.dir().join(TRAIN_LOG)));
        let plan = grid.train_plan(env, &run, (&data, &data_id), seed, Progress::Bars);
        for s in Stage::needed_by(&grid.methods) {
            let (model, status) = match stage_need(grid, env, &plan, s)? {
                Some(_) => s.ensure(&plan)?,
                None => (s.model_record(&plan)?.0, Status::Reused),
            };
            stage(s.label(), &status);
            if s == Stage::Elast {
                // Current, or made now from the checkpoint, which is there
                // then (`stage_need` asks for it).
                let (health, record, suite, side) = health_record(grid, env, &model)?;
                let status = provenance::ensure(&health, &record, || {
                    let ds = elast_sim::dataset::Dataset::load(&data)?;
                    inspect(
                        &model,
                        &ds,
                        held_out_seed(ds.meta.seed),
                        suite.as_ref(),
                        side.as_ref(),
                    )?;
                    Ok(())
                })?;
                stage("inspect", &status);
            }
        }
        for (k, id) in grid.suite_ids(env)?.into_iter().enumerate() {
            let Some(suite) = grid.suite(env, k)? else {
                break;
            };
            let name = id.name();
            let file = suite_file(&grid.out.testcases(), &name);
            for &method in &grid.methods {
                let model = method.model_file(&run);
                let (path, status) = ensure_cell(
                    &run,
                    (&suite, &file),
                    method,
                    model.as_deref(),
                    seed,
                    &world,
                )?;
                if let Status::Redone(why) = &status {
                    stage(
                        &format!("eval {name} {method}"),
                        &Status::Redone(why.clone()),
                    );
                }
                let success = read_json::<CellResult>(&path)
                    .ok()
                    .map(|c| c.success_rate());
                on(Event::Cell {
                    env,
                    seed,
                    suite: &name,
                    method,
                    success,
                    reused: status == Status::Reused,
                });
            }
        }
    }
    elast_learn::set_log(None);
    Ok(())
}

/// The model health report of an ELAST checkpoint, beside it, the record
/// it is written with (the model's, the first suite's and the side probe's
/// suite's) and those suites, generated if they are not there yet.
pub(crate) fn health_record(
    grid: &Grid,
    env: &str,
    model: &Path,
) -> Result<(PathBuf, Record, Option<TestSuite>, Option<TestSuite>)> {
    let suite = grid.suite(env, 0)?;
    // The cable's report also holds the side probe, on its strict suite
    // (all of the grid's cases of it): a new input and setting, so that
    // reports written before it, or on other cases, are made again.
    let ids = grid.suite_ids(env)?;
    let side_index = side_probe_level(env)
        .and_then(|level| ids.iter().position(|id| id.level.as_deref() == Some(level)));
    let side = match side_index {
        Some(i) => grid.suite(env, i)?,
        None => None,
    };
    // The settings name the report's version: reports written before the
    // blocked-step rows and the context probe rerun (cheap) instead of
    // passing for measured zeros.
    let settings = match &side {
        Some(s) => serde_json::json!({ "metrics": 2, "side cases": s.cases.len() }),
        None => serde_json::json!({ "metrics": 2 }),
    };
    // By bytes: a rebuilt checkpoint gets its own report (provenance).
    let mut record =
        Record::new("inspect", settings).input("model", &provenance::content_id_of(model)?);
    if let Some(first) = grid.suite_ids(env)?.first().filter(|_| suite.is_some()) {
        let file = suite_file(&grid.out.testcases(), &first.name());
        record = record.input("suite", &provenance::file_id(&file)?);
    }
    if let Some(i) = side_index.filter(|_| side.is_some()) {
        let file = suite_file(&grid.out.testcases(), &ids[i].name());
        record = record.input("side suite", &provenance::file_id(&file)?);
    }
    Ok((model.with_file_name(HEALTH_FILE), record, suite, side))
}

/// Whether an (env, seed) pair of the grid is done: its dataset's and its
/// models' records are the ones this run would write (the files
/// themselves need not be there), and so are its health report's and
/// every cell's, which are there. A finished pair needs no data and no
/// model again: a finished grid can delete them (`data.npz`, the
/// checkpoints; README, "Commands") to keep only what the table and its
/// provenance are made of, and still resumes without training. Like a run,
/// it generates the env's test suites where they are missing.
pub fn finished(grid: &Grid, env: &str, seed: u64) -> Result<bool> {
    Ok(crate::resume::pending(grid, env, seed)?.is_empty())
}

/// The hash each suite's cells must carry: the one of its file in
/// `testcases/` when that reads, else the first cell's, so that cells of
/// two different suites under one name are never averaged together. A cell
/// without a hash (made before suites had one) is left out.
#[derive(Default)]
struct SuiteHashes(std::collections::BTreeMap<String, String>);

impl SuiteHashes {
    fn check(&mut self, out: &Results, cell: &CellResult) -> std::result::Result<(), String> {
        let Some(have) = &cell.suite_hash else {
            return Err(format!(
                "records no suite hash (made before suites had one): evaluate {} again",
                cell.suite
            ));
        };
        let want = self.0.entry(cell.suite.clone()).or_insert_with(|| {
            TestSuite::load(&suite_file(&out.testcases(), &cell.suite))
                .map(|s| s.hash)
                .unwrap_or_else(|_| have.clone())
        });
        if want == have {
            return Ok(());
        }
        Err(format!(
            "made on another suite {} (suite hash {have}, the suite's is {want}): evaluate it again",
            cell.suite
        ))
    }
}

/// A results file the report left out, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    pub path: std::path::PathBuf,
    pub reason: String,
}

/// The evaluated cells under `out/runs/<env>/seed<N>/eval/<suite>/`, sorted
/// by path, and what was left out: a folder that is not `seed<N>` (a
/// `seed0.bak` copy would count twice), a file that does not read as a
/// cell, or one whose seed or suite disagrees with its folder. One bad file
/// never hides the others.
pub fn load_cells(out: &Results) -> (Vec<CellResult>, Vec<Skipped>) {
    let (mut cells, mut skipped) = (Vec::new(), Vec::new());
    let mut skip = |path: &std::path::Path, reason: String| {
        skipped.push(Skipped {
            path: path.to_path_buf(),
            reason,
        })
    };
    let mut suite_hashes = SuiteHashes::default();
    for env in sorted_entries(&out.runs()) {
        for seed_dir in sorted_entries(&env) {
            let name = seed_dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
            let Some(seed) = name
                .strip_prefix("seed")
                .and_then(|n| n.parse::<u64>().ok())
            else {
                skip(&seed_dir, "not a seed<N> run folder".into());
                continue;
            };
            for suite in sorted_entries(&seed_dir.join("eval")) {
                let suite_name = suite.file_name().and_then(|n| n.to_str()).unwrap_or("");
                for path in sorted_entries(&suite)
                    .into_iter()
                    .filter(|p| p.extension().is_some_and(|e| e == "json"))
                    .filter(|p| !provenance::is_record_file(p))
                {
                    match read_json::<CellResult>(&path) {
                        Err(e) => skip(&path, e.to_string()),
                        Ok(c) if c.seed != seed => {
                            skip(&path, format!("holds seed {}, in folder {name}", c.seed))
                        }
                        Ok(c) if c.suite != suite_name => skip(
                            &path,
                            format!("holds suite {}, in folder {suite_name}", c.suite),
                        ),
                        Ok(c) => match suite_hashes.check(out, &c) {
                            Err(why) => skip(&path, why),
                            Ok(()) => cells.push(c),
                        },
                    }
                }
            }
        }
    }
    (cells, skipped)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `--contexts` sizes the context envs' datasets and leaves the others'.
    #[test]
    fn contexts_size_only_the_context_envs_datasets() {
        let grid = Grid {
            envs: vec!["block-s".into(), "planar-robot".into()],
            seeds: vec![0],
            methods: vec![Method::Elast],
            quick: false,
            episodes: None,
            contexts: Some(150),
            cases: 100,
            precision: None,
            out: Results::new(Path::new("unused")),
            shard: (0, 1),
            layout: None,
        };
        let size = |env: &str| {
            let world = grid.world(env).expect("world");
            grid.size(&world)
                .expect("size")
                .resolve(&world)
                .expect("resolve")
        };
        assert_eq!(size("planar-robot").contexts, 150);
        assert_eq!(size("block-param").contexts, 150);
        let block_s = size("block-s");
        assert_eq!(block_s, elast_sim::dataset::CollectSize::paper(false));
    }
}
