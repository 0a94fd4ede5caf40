//! The experiment runner of SPEC §7: for every (env, seed) collect the data,
//! train the models, and evaluate every method on the fixed test cases;
//! then merge whatever is there into Table 1.
//!
//! Every (env, seed) pair is independent, with its own folder
//! `<out>/runs/<env>/seed<k>/`; `--shard i/n` takes every n-th pair, so a
//! cluster job array can run the grid. Every stage writes its artifact
//! atomically (temporary file + rename) and is skipped when the artifact is
//! already there, so an interrupted run resumes where it stopped and a killed
//! run leaves no half-written file.
//!
//! Layout:
//! ```text
//! <out>/testcases/<suite>.json            fixed test cases (shared by all runs)
//! <out>/runs/<env>/seed<k>/data.npz       the run's dataset
//! <out>/runs/<env>/seed<k>/model/         checkpoint, metrics.json, curves, timing.json
//! <out>/runs/<env>/seed<k>/visual-bc/     Visual-BC model, metrics.json, timing.json (if asked for)
//! <out>/runs/<env>/seed<k>/htm/           HTM model htm.safetensors, htm-metrics.json, timing.json (if asked for)
//! <out>/runs/<env>/seed<k>/eval/<suite>/<method>.json   one cell (CellResult)
//! <out>/report/                           TABLE1.md, table1.csv, index.html, figures
//! ```

pub mod bc;
pub mod figures;
pub mod htm;
pub mod methods;
pub mod report;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use elast_control::report::CellResult;
use elast_control::{EpisodeRecord, run_episode};
use elast_learn::{MODEL_FILE, Progress, TrainConfig, train_to_dir};
use elast_sim::dataset::{CollectSize, CollectSpec, Dataset, collect};
use elast_sim::testcases::{TEST_SEED, TestSuite, generate, levels, suite_name};
use elast_sim::{SimError, make_env};

pub use bc::{ensure_goal_policy, ensure_visual_bc, model_file};
pub use methods::{METHODS, make_agent, needs_model, uses_elast_model};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Learn(#[from] elast_learn::LearnError),
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, RunError>;

/// What to run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Grid {
    pub envs: Vec<String>,
    pub seeds: Vec<u64>,
    pub methods: Vec<String>,
    /// Quick presets (small data, short training) instead of the paper's.
    pub quick: bool,
    /// Episodes (per context, on context envs) of the collected datasets,
    /// replacing the preset's: `elast demo` trains the quick preset on 400
    /// block-s episodes instead of 100, enough for ELAST to cross the S.
    #[serde(default)]
    pub episodes: Option<usize>,
    /// Test cases per suite (100 in the paper).
    pub cases: usize,
    pub out: PathBuf,
    /// `(i, n)`: run the pairs whose index is `i` modulo `n`.
    pub shard: (usize, usize),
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
}

/// The (env, level) suites of an env.
pub fn suites_of(env: &str) -> Vec<Option<&'static str>> {
    let l = levels(env);
    if l.is_empty() {
        vec![None]
    } else {
        l.iter().map(|x| Some(*x)).collect()
    }
}

pub fn run_dir(out: &Path, env: &str, seed: u64) -> PathBuf {
    out.join("runs").join(env).join(format!("seed{seed}"))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_vec_pretty(value).map_err(|e| RunError::Invalid(e.to_string()))?;
    elast_sim::npz::write_atomic(path, |f| std::io::Write::write_all(f, &text))?;
    Ok(())
}

/// The suite's test cases: loaded if present (and checked), else generated.
pub fn test_suite(out: &Path, env: &str, level: Option<&str>, n: usize) -> Result<TestSuite> {
    let path = out
        .join("testcases")
        .join(format!("{}.json", suite_name(env, level)));
    if path.exists() {
        let s = TestSuite::load(&path)?;
        if s.env != env || s.level.as_deref() != level || s.cases.len() < n {
            return Err(RunError::Invalid(format!(
                "{}: holds {} cases of {} {:?}; expected {n} of {env} {level:?} (delete it to regenerate)",
                path.display(),
                s.cases.len(),
                s.env,
                s.level
            )));
        }
        return Ok(s);
    }
    let s = generate(env, level, None, n, TEST_SEED, &|_| {})?;
    s.save(&path)?;
    Ok(s)
}

/// Stage 1: the run's dataset: the quick or the paper's size, with
/// `episodes` (per context) in place of the preset's if given.
pub fn ensure_data(
    dir: &Path,
    env: &str,
    seed: u64,
    quick: bool,
    episodes: Option<usize>,
) -> Result<PathBuf> {
    let path = dir.join("data.npz");
    if !path.exists() {
        let probe = make_env(env, None, 64)?;
        let ctx = probe.context_dim() > 0;
        let mut size = if quick {
            CollectSize::quick(ctx)
        } else {
            CollectSize::paper(ctx)
        };
        if let Some(n) = episodes {
            if n == 0 {
                return Err(RunError::Invalid(
                    "episodes per context must be positive".into(),
                ));
            }
            size.episodes_per_context = n;
        }
        let data = collect(
            &CollectSpec {
                env,
                layout: None,
                resolution: 64,
                size,
                seed,
            },
            &|_| {},
        )?;
        data.save(&path)?;
    }
    Ok(path)
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Timing {
    pub train_seconds: f64,
}

/// Stage 2: the run's trained models.
pub fn ensure_model(
    dir: &Path,
    data: &Path,
    seed: u64,
    quick: bool,
    progress: Progress,
) -> Result<PathBuf> {
    let model_dir = dir.join("model");
    let path = model_dir.join(MODEL_FILE);
    if !path.exists() {
        let ds = Dataset::load(data)?;
        let mut cfg = if quick {
            TrainConfig::quick()
        } else {
            TrainConfig::full()
        };
        cfg.seed = seed;
        let began = Instant::now();
        train_to_dir(&ds, &cfg, &model_dir, progress)?;
        write_json(
            &model_dir.join("timing.json"),
            &Timing {
                train_seconds: began.elapsed().as_secs_f64(),
            },
        )?;
    }
    Ok(path)
}

fn train_seconds(model: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(model.with_file_name("timing.json")).ok()?;
    serde_json::from_str::<Timing>(&text)
        .ok()
        .map(|t| t.train_seconds)
}

/// Evaluate one method on a suite's cases, episodes in parallel. Results do
/// not depend on the thread count: every episode's randomness comes from
/// its case and the run seed.
pub fn evaluate(
    env: &str,
    suite: &TestSuite,
    method: &str,
    model: Option<&Path>,
    seed: u64,
    done: &(dyn Fn(usize) + Sync),
) -> Result<CellResult> {
    let bytes = match (needs_model(method), model) {
        (true, Some(p)) => Some(std::fs::read(p).map_err(|e| SimError::io(p, e))?),
        (true, None) => {
            return Err(RunError::Invalid(format!(
                "method {method} needs a trained model"
            )));
        }
        (false, _) => None,
    };
    // One libtorch thread per episode worker: episodes are the parallelism.
    tch::set_num_threads(1);
    let finished = AtomicUsize::new(0);
    let episodes: Vec<EpisodeRecord> = suite
        .cases
        .par_iter()
        .map_init(
            || {
                (
                    make_agent(method, env, bytes.as_deref()),
                    make_env(env, None, 64),
                )
            },
            |(agent, world), case| -> Result<EpisodeRecord> {
                let agent = agent.as_mut().map_err(|e| RunError::Invalid(e.clone()))?;
                let world = world
                    .as_mut()
                    .map_err(|e| RunError::Invalid(e.to_string()))?;
                let episode_seed = seed.wrapping_mul(1_000_003).wrapping_add(case.id as u64);
                let rec = run_episode(world.as_mut(), agent.as_mut(), case, episode_seed, None)
                    .map_err(|e| RunError::Invalid(format!("{method} on case {}: {e}", case.id)))?;
                done(finished.fetch_add(1, Ordering::Relaxed) + 1);
                Ok(rec)
            },
        )
        .collect::<Result<_>>()?;
    Ok(CellResult {
        suite: suite_name(&suite.env, suite.level.as_deref()),
        method: method.to_string(),
        seed,
        episodes,
        train_seconds: model
            .filter(|_| needs_model(method))
            .and_then(train_seconds),
    })
}

/// Stage 3: one evaluated cell, written as JSON.
pub fn ensure_cell(
    dir: &Path,
    suite: &TestSuite,
    method: &str,
    model: Option<&Path>,
    seed: u64,
) -> Result<PathBuf> {
    let name = suite_name(&suite.env, suite.level.as_deref());
    let path = dir.join("eval").join(&name).join(format!("{method}.json"));
    if !path.exists() {
        let cell = evaluate(&suite.env, suite, method, model, seed, &|_| {})?;
        write_json(&path, &cell)?;
    }
    Ok(path)
}

/// Events the caller may show (progress lines).
pub enum Event<'a> {
    Stage {
        env: &'a str,
        seed: u64,
        stage: &'a str,
        skipped: bool,
    },
    Cell {
        env: &'a str,
        seed: u64,
        suite: &'a str,
        method: &'a str,
        success: Option<f64>,
    },
}

/// Run the grid's share: data, models, every cell. Already finished stages
/// are found and not redone.
pub fn reproduce(grid: &Grid, on: &dyn Fn(Event)) -> Result<()> {
    let (i, n) = grid.shard;
    if n == 0 || i >= n {
        return Err(RunError::Invalid(format!("shard {i}/{n}: need 0 <= i < n")));
    }
    for m in &grid.methods {
        if !METHODS.contains(&m.as_str()) {
            return Err(RunError::Invalid(format!(
                "unknown method '{m}'; known: {}",
                METHODS.join(", ")
            )));
        }
    }
    for (env, seed) in grid.share() {
        let dir = run_dir(&grid.out, env, seed);
        let had = dir.join("data.npz").exists();
        let data = ensure_data(&dir, env, seed, grid.quick, grid.episodes)?;
        on(Event::Stage {
            env,
            seed,
            stage: "collect",
            skipped: had,
        });
        let model = if grid.methods.iter().any(|m| uses_elast_model(m)) {
            let had = dir.join("model").join(MODEL_FILE).exists();
            let p = ensure_model(&dir, &data, seed, grid.quick, Progress::Bars)?;
            on(Event::Stage {
                env,
                seed,
                stage: "train",
                skipped: had,
            });
            if grid.methods.iter().any(|m| m == "cpc-bc") {
                // Checkpoints from before the bc_policy stage get it added.
                let added = ensure_goal_policy(&p, &data, Progress::Bars)?;
                on(Event::Stage {
                    env,
                    seed,
                    stage: "train cpc-bc policy",
                    skipped: !added,
                });
            }
            Some(p)
        } else {
            None
        };
        let visual_bc = if grid.methods.iter().any(|m| m == "visual-bc") {
            let had = model_file(&dir, "visual-bc").exists();
            let p = ensure_visual_bc(
                &dir,
                &data,
                seed,
                grid.quick,
                model.as_deref(),
                Progress::Bars,
            )?;
            on(Event::Stage {
                env,
                seed,
                stage: "train visual-bc",
                skipped: had,
            });
            Some(p)
        } else {
            None
        };
        let htm = if grid.methods.iter().any(|m| m == "htm") {
            let had = htm::htm_model_path(&dir).exists();
            let p = htm::ensure_htm_model(&dir, &data, seed, grid.quick, Progress::Bars)?;
            on(Event::Stage {
                env,
                seed,
                stage: "train htm",
                skipped: had,
            });
            Some(p)
        } else {
            None
        };
        for level in suites_of(env) {
            let suite = test_suite(&grid.out, env, level, grid.cases)?;
            let suite = TestSuite {
                cases: suite.cases.into_iter().take(grid.cases).collect(),
                ..suite
            };
            let name = suite_name(env, level);
            for method in &grid.methods {
                let uses = if method == "visual-bc" {
                    visual_bc.as_deref()
                } else if method == "htm" {
                    htm.as_deref()
                } else {
                    model.as_deref()
                };
                let path = ensure_cell(&dir, &suite, method, uses, seed)?;
                let success = std::fs::read_to_string(&path)
                    .ok()
                    .and_then(|t| serde_json::from_str::<CellResult>(&t).ok())
                    .map(|c| c.success_rate());
                on(Event::Cell {
                    env,
                    seed,
                    suite: &name,
                    method,
                    success,
                });
            }
        }
    }
    Ok(())
}

/// Every cell under `<out>/runs`.
pub fn load_cells(out: &Path) -> Result<Vec<CellResult>> {
    let mut cells = Vec::new();
    let runs = out.join("runs");
    let Ok(envs) = std::fs::read_dir(&runs) else {
        return Ok(cells);
    };
    let mut paths = Vec::new();
    for env in envs.flatten() {
        for seed in std::fs::read_dir(env.path())
            .into_iter()
            .flatten()
            .flatten()
        {
            for suite in std::fs::read_dir(seed.path().join("eval"))
                .into_iter()
                .flatten()
                .flatten()
            {
                for cell in std::fs::read_dir(suite.path())
                    .into_iter()
                    .flatten()
                    .flatten()
                {
                    let p = cell.path();
                    if p.extension().is_some_and(|e| e == "json") {
                        paths.push(p);
                    }
                }
            }
        }
    }
    paths.sort();
    for p in paths {
        let text = std::fs::read_to_string(&p).map_err(|e| SimError::io(&p, e))?;
        let cell: CellResult = serde_json::from_str(&text)
            .map_err(|e| SimError::file(&p, format!("not a cell result: {e}")))?;
        cells.push(cell);
    }
    Ok(cells)
}
