//! `elast reproduce`: the resumable, shardable Table 1 grid, its figures
//! and the report.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use elast_runner::layout::DEFAULT_RESULTS;
use elast_runner::report::run_figures::grid_figures;
use elast_runner::report::write_report;
use elast_runner::{Grid, Method, Results, reproduce};
use elast_sim::{ENV_NAMES, World};

use crate::common::GridProgress;

#[derive(clap::Args)]
pub struct Args {
    /// Envs, comma-separated (default: all five).
    #[arg(long, value_delimiter = ',')]
    env: Option<Vec<String>>,
    /// Methods, comma-separated (default: every method of Table 1:
    /// elast,cpc-cem,cpc-bc,htm,visual-bc,random,oracle; also known:
    /// elast-paper, ELAST with the paper's Table 4 settings unchanged;
    /// elast-rt, ELAST with real-time replanning, each replan re-rooting
    /// the previous tree; cpc-cem-ensemble, CPC-CEM's CEM on ELAST's
    /// dynamics ensemble instead of h_f).
    #[arg(long, value_delimiter = ',')]
    methods: Option<Vec<Method>>,
    /// Seeds, comma-separated: each is an independent run (data, training).
    #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
    seeds: Vec<u64>,
    /// Quick presets (small data, short training) for a first look.
    #[arg(long)]
    quick: bool,
    /// Episodes per context of the collected datasets, replacing the
    /// preset's (100 quick, 1000 or 25 per context full).
    #[arg(long)]
    episodes: Option<usize>,
    /// Contexts of the collected datasets of block-param and planar-robot,
    /// replacing the full preset's (block-param 100, the paper's;
    /// planar-robot 200, `--contexts 100` for the paper's); the other envs
    /// keep theirs.
    #[arg(long)]
    contexts: Option<usize>,
    /// Test cases per suite.
    #[arg(long, default_value_t = 100)]
    cases: usize,
    /// Arithmetic of the convolutions in training, ELAST's encoder and
    /// Visual-BC's: fp32 or bf16 (default: the presets'). A run trained
    /// with the other trains again: the setting is part of its record.
    #[arg(long)]
    precision: Option<elast_learn::Precision>,
    /// Take share i of n of the (env, seed) grid, e.g. 0/4.
    #[arg(long, default_value = "0/1")]
    shard: String,
    #[arg(long, default_value = DEFAULT_RESULTS)]
    out: PathBuf,
    /// A custom block world (layout TOML) instead of the built-in envs: the
    /// grid runs on it alone, filed under its name and hash.
    #[arg(long)]
    layout: Option<PathBuf>,
    /// Print what the run would collect, train and evaluate, and why, for
    /// every (env, seed) pair of the share, and do none of it.
    #[arg(long)]
    dry_run: bool,
}

pub fn run(a: &Args) -> Result<()> {
    let envs = match (&a.layout, &a.env) {
        (Some(path), envs) => {
            let world = match envs.as_deref() {
                None => World::resolve(None, Some(path))?,
                Some([one]) => World::resolve(Some(one), Some(path))?,
                Some(many) => bail!(
                    "--env {} --layout {}: a custom layout is one world; leave --env out",
                    many.join(","),
                    path.display()
                ),
            };
            vec![world.name().to_string()]
        }
        (None, Some(envs)) => {
            for e in envs {
                World::builtin(e)?;
            }
            envs.clone()
        }
        (None, None) => ENV_NAMES.iter().map(|s| s.to_string()).collect(),
    };
    let shard = a
        .shard
        .split_once('/')
        .and_then(|(i, n)| Some((i.trim().parse().ok()?, n.trim().parse().ok()?)))
        .with_context(|| format!("--shard '{}': expected i/n, e.g. 0/4", a.shard))?;
    let grid = Grid {
        envs,
        seeds: a.seeds.clone(),
        methods: a.methods.clone().unwrap_or_else(|| Method::TABLE1.to_vec()),
        quick: a.quick,
        episodes: a.episodes,
        contexts: a.contexts,
        cases: a.cases,
        precision: a.precision,
        out: Results::new(&a.out),
        shard,
        layout: a.layout.clone(),
    };
    match a.dry_run {
        true => dry_run(&grid),
        false => run_grid(&grid),
    }
}

/// Prints what resuming each pair of the grid's share would do.
fn dry_run(grid: &Grid) -> Result<()> {
    grid.validate()?;
    for (env, seed) in grid.share() {
        let lines = elast_runner::resume::pending(grid, env, seed)?;
        let run = grid.run(env, seed)?;
        match lines.is_empty() {
            true => println!("{env} seed {seed}: done ({})", run.dir().display()),
            false => println!(
                "{env} seed {seed}: {} to do ({})",
                lines.len(),
                run.dir().display()
            ),
        }
        for line in lines {
            println!("  {line}");
        }
    }
    Ok(())
}

/// Runs the grid's share, draws the figures its runs lack, writes the report.
pub fn run_grid(grid: &Grid) -> Result<()> {
    elast_learn::tune_malloc();
    let began = Instant::now();
    {
        let progress = GridProgress::new();
        reproduce(grid, &|ev| progress.on(ev))?;
    }
    let figures = grid_figures(grid)?;
    if !figures.is_empty() {
        println!(
            "[{:>6.0} s] figures: {} written",
            began.elapsed().as_secs_f64(),
            figures.len()
        );
    }
    let written = write_report(&grid.out)?;
    for s in &written.skipped {
        eprintln!("report: skipped {}: {}", s.path.display(), s.reason);
    }
    let dir = written.dir;
    println!(
        "report: {}/TABLE1.md and {}/index.html",
        dir.display(),
        dir.display()
    );
    Ok(())
}
