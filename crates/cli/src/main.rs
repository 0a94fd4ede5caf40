//! `elast`: the command line over the elast libraries.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use elast_sim::dataset::{CollectSize, CollectSpec, Dataset, collect};
use elast_sim::figures::{dataset_montage, testcase_panels};
use elast_sim::oracle::{OracleEpisode, SearchConfig, run_closed_loop};
use elast_sim::testcases::{SUITES, TEST_SEED, TestSuite, generate, levels, suite_name};
use elast_sim::{ENV_NAMES, make_env};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

#[derive(Parser)]
#[command(
    name = "elast",
    version,
    about = "Expansive Latent Space Trees: long-horizon control from images by planning in a learned latent space",
    long_about = "Expansive Latent Space Trees: long-horizon control from images by planning in a learned latent space.\n\n\
        Environments: block-s (levels medium, hard), block-asym, block-param, planar-robot, cable.\n\
        Start with `elast demo`; every subcommand has its own --help."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Quick end-to-end demo on block-s: collect a small dataset, train every
    /// model (quick preset), evaluate every method on a few test cases, and
    /// write the table, figures and an HTML page under --out.
    Demo(DemoArgs),
    /// Collect a random-interaction dataset (.npz) and a montage PNG of its frames.
    Collect(CollectArgs),
    /// Build the fixed test cases of an env (JSON), each with a witness action
    /// sequence that proves it solvable, and a PNG of them drawn on the scene.
    Testcases(TestcasesArgs),
    /// Run the true-state oracle planner in closed loop on test cases and print
    /// its success rate and mean steps beside the witnesses' mean length.
    Oracle(OracleArgs),
    /// Plan one query with ELAST and write the tree and path (JSON and a PNG
    /// over the scene). `--model oracle` plans on the env's true model.
    Plan(PlanArgs),
    /// Evaluate one method on one env's test cases with a run folder's trained
    /// model; writes one JSON record per episode (success, steps, planning time).
    Eval(EvalArgs),
    /// Reproduce Table 1: for every env and seed collect data, train every
    /// model and evaluate every method. Resumable; `--shard i/n` for job arrays.
    Reproduce(ReproduceArgs),
    /// Merge every evaluated cell under --out into TABLE1.md, table1.csv and
    /// report/index.html.
    Report(ReportArgs),
    /// Train every learned model (encoder, forward model, ensemble, density,
    /// policy, context autoencoder) on a dataset; writes the checkpoint,
    /// metrics.json and training-curves.png under --out.
    Train(TrainArgs),
}

#[derive(Args)]
struct TrainArgs {
    /// Env the dataset comes from (checked against the dataset).
    #[arg(long)]
    env: String,
    /// Dataset (.npz) written by `elast collect`.
    #[arg(long)]
    data: PathBuf,
    /// Output folder (model.safetensors, metrics.json, training-curves.png).
    #[arg(long)]
    out: PathBuf,
    /// The quick preset (about a minute on a `collect --quick` dataset).
    #[arg(long)]
    quick: bool,
    /// Training config as JSON (a full elast_learn::TrainConfig; replaces the preset).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seed of every random choice (default: the config's, 0).
    #[arg(long)]
    seed: Option<u64>,
    /// Encoder convolutions: fp32 or bf16.
    #[arg(long)]
    precision: Option<elast_learn::Precision>,
    /// libtorch threads (default: the cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Keep this checkpoint's encoder, forward model and context autoencoder
    /// and retrain only the networks on frozen latents (ensemble, density,
    /// policy) and the thresholds: for tuning those in minutes.
    #[arg(long, value_name = "MODEL")]
    reuse_encoder: Option<PathBuf>,
}

#[derive(Args)]
struct EvalArgs {
    #[arg(long, default_value = "block-s")]
    env: String,
    /// Level for block-s (medium, hard); without it, every level.
    #[arg(long)]
    level: Option<String>,
    /// elast, cpc-cem, cpc-bc, htm, visual-bc, random or oracle.
    #[arg(long, default_value = "elast")]
    method: String,
    /// Run folder holding model/model.safetensors (from `elast reproduce` or
    /// `elast train --out <run-dir>/model`; visual-bc: visual-bc/model.safetensors
    /// from `elast reproduce --methods visual-bc`; htm: htm/htm.safetensors from
    /// `elast reproduce --methods htm`); results go to <run-dir>/eval/.
    #[arg(long)]
    run_dir: PathBuf,
    /// Folder of the test-case files (generated there when missing).
    #[arg(long, default_value = "data/testcases")]
    cases: PathBuf,
    /// Evaluate only the first N test cases.
    #[arg(long, default_value_t = 100)]
    n: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Args)]
struct ReproduceArgs {
    /// Envs, comma-separated (default: all five).
    #[arg(long, value_delimiter = ',')]
    env: Option<Vec<String>>,
    /// Methods, comma-separated (default: every method of Table 1 the runner
    /// knows: elast,cpc-cem,cpc-bc,htm,visual-bc,random,oracle).
    #[arg(long, value_delimiter = ',')]
    methods: Option<Vec<String>>,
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
    /// Test cases per suite.
    #[arg(long, default_value_t = 100)]
    cases: usize,
    /// Take share i of n of the (env, seed) grid, e.g. 0/4.
    #[arg(long, default_value = "0/1")]
    shard: String,
    #[arg(long, default_value = "results")]
    out: PathBuf,
}

#[derive(Args)]
struct ReportArgs {
    #[arg(long, default_value = "results")]
    out: PathBuf,
}

#[derive(Args)]
struct PlanArgs {
    #[command(flatten)]
    env: EnvArgs,
    /// Which latent model to plan on: `oracle` (the env's true dynamics).
    #[arg(long, default_value = "oracle")]
    model: String,
    /// Start state, comma-separated (block: x,y; arm: q1,q2).
    #[arg(long, allow_hyphen_values = true)]
    start: Option<String>,
    /// Goal state, comma-separated.
    #[arg(long, allow_hyphen_values = true)]
    goal: Option<String>,
    /// Context parameters for context envs (block-param: height,cx,cy; arm: radius,cx,cy).
    #[arg(long, allow_hyphen_values = true)]
    context: Option<String>,
    /// Take start, goal and context from test case N of the env's suite instead.
    #[arg(long)]
    case: Option<usize>,
    /// Level of the suite for --case (block-s: medium or hard).
    #[arg(long)]
    level: Option<String>,
    /// Folder of test-case files for --case.
    #[arg(long, default_value = "data/testcases")]
    cases: PathBuf,
    /// Sampling iterations (rejected samples included).
    #[arg(long, default_value_t = 5000)]
    iterations: usize,
    /// Wall-clock budget in seconds (whichever comes first).
    #[arg(long)]
    time_budget: Option<f64>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the result (path, tree, counts) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Picture of the tree and path over the scene (default: beside --json, or plan.png).
    #[arg(long)]
    png: Option<PathBuf>,
}

#[derive(Args)]
struct EnvArgs {
    /// Environment: block-s, block-asym, block-param, planar-robot or cable.
    #[arg(long, default_value = "block-s")]
    env: String,
    /// A block-world layout TOML file replacing the built-in layout (block envs).
    #[arg(long)]
    layout: Option<PathBuf>,
}

#[derive(Args)]
struct CollectArgs {
    #[command(flatten)]
    env: EnvArgs,
    /// Small dataset for tests and demos instead of the paper's size.
    #[arg(long)]
    quick: bool,
    /// Override the number of episodes (per context for context envs).
    #[arg(long)]
    episodes: Option<usize>,
    /// Override the number of contexts (context envs only).
    #[arg(long)]
    contexts: Option<usize>,
    /// Override the frames per episode.
    #[arg(long)]
    episode_len: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Image side in pixels.
    #[arg(long, default_value_t = 64)]
    resolution: usize,
    /// Output file (default data/<env>-seed<seed>.npz); the montage goes beside it.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args)]
struct TestcasesArgs {
    #[command(flatten)]
    env: EnvArgs,
    /// Level (block-s: medium or hard). Without it, every level of the env.
    #[arg(long)]
    level: Option<String>,
    /// Build every env's suites.
    #[arg(long)]
    all: bool,
    #[arg(long, default_value_t = 100)]
    n: usize,
    #[arg(long, default_value_t = TEST_SEED)]
    seed: u64,
    /// Output folder: <out>/<suite>.json and <suite>.png.
    #[arg(long, default_value = "data/testcases")]
    out: PathBuf,
}

#[derive(Args)]
struct OracleArgs {
    #[command(flatten)]
    env: EnvArgs,
    #[arg(long)]
    level: Option<String>,
    /// Every env's suites.
    #[arg(long)]
    all: bool,
    /// Folder of test-case files; missing suites are generated into it first.
    #[arg(long, default_value = "data/testcases")]
    cases: PathBuf,
    /// Number of test cases when they must be generated.
    #[arg(long, default_value_t = 100)]
    n: usize,
    /// Write per-episode results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Args)]
struct DemoArgs {
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Test cases per block-s level.
    #[arg(long, default_value_t = 4)]
    cases: usize,
}

fn bar(len: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    if let Ok(style) =
        ProgressStyle::with_template("{msg:>14} [{bar:36}] {pos}/{len} ({elapsed}, eta {eta})")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

fn check_env(name: &str, layout: Option<&Path>) -> Result<()> {
    if layout.is_none() && !ENV_NAMES.contains(&name) {
        bail!(
            "unknown environment '{name}'; known environments: {}",
            ENV_NAMES.join(", ")
        );
    }
    Ok(())
}

fn run_collect(args: &CollectArgs) -> Result<PathBuf> {
    let env = &args.env.env;
    check_env(env, args.env.layout.as_deref())?;
    let probe = make_env(env, args.env.layout.as_deref(), args.resolution)?;
    let context_env = probe.context_dim() > 0;
    let mut size = if args.quick {
        CollectSize::quick(context_env)
    } else {
        CollectSize::paper(context_env)
    };
    if let Some(e) = args.episodes {
        size.episodes_per_context = e;
    }
    if let Some(c) = args.contexts {
        if !context_env {
            bail!(
                "--contexts is only for context envs (block-param, planar-robot); {env} has none"
            );
        }
        size.contexts = c;
    }
    if let Some(l) = args.episode_len {
        size.episode_len = l;
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| elast_sim::dataset::default_path(env, args.seed));
    let pb = bar(size.episodes(), "episodes");
    let began = Instant::now();
    let spec = CollectSpec {
        env,
        layout: args.env.layout.as_deref(),
        resolution: args.resolution,
        size,
        seed: args.seed,
    };
    let data = collect(&spec, &|done| pb.set_position(done as u64))?;
    pb.finish_and_clear();
    let collected = began.elapsed();
    data.save(&out)
        .with_context(|| format!("writing {}", out.display()))?;
    let montage = out.with_extension("png");
    dataset_montage(&data, 64, &montage)?;
    println!(
        "collected {} frames ({} episodes) of {env} in {:.2} s (saved in {:.2} s total): {}\nmontage: {}",
        data.len(),
        size.episodes(),
        collected.as_secs_f64(),
        began.elapsed().as_secs_f64(),
        out.display(),
        montage.display()
    );
    Ok(out)
}

/// The suites a command addresses: one, every level of one env, or all.
fn suites_for(env: &str, level: Option<&str>, all: bool) -> Result<Vec<(String, Option<String>)>> {
    if all {
        return Ok(SUITES
            .iter()
            .map(|(e, l)| (e.to_string(), l.map(str::to_string)))
            .collect());
    }
    let lv = levels(env);
    match level {
        Some(l) => {
            if !lv.contains(&l) {
                bail!(
                    "level '{l}' is not a level of {env} (levels: {})",
                    if lv.is_empty() {
                        "none".into()
                    } else {
                        lv.join(", ")
                    }
                );
            }
            Ok(vec![(env.to_string(), Some(l.to_string()))])
        }
        None if lv.is_empty() => Ok(vec![(env.to_string(), None)]),
        None => Ok(lv
            .iter()
            .map(|l| (env.to_string(), Some(l.to_string())))
            .collect()),
    }
}

fn build_suite(
    env: &str,
    level: Option<&str>,
    layout: Option<&Path>,
    n: usize,
    seed: u64,
    out: &Path,
) -> Result<TestSuite> {
    let name = suite_name(env, level);
    let pb = bar(n, &name);
    let began = Instant::now();
    let suite = generate(env, level, layout, n, seed, &|k| pb.set_position(k as u64))?;
    pb.finish_and_clear();
    let json = out.join(format!("{name}.json"));
    suite.save(&json)?;
    let png = out.join(format!("{name}.png"));
    testcase_panels(&suite, layout, 16, 160, &png)?;
    println!(
        "{name}: {} test cases in {:.1} s, witness mean {:.1} steps (max steps {}): {} and {}",
        suite.cases.len(),
        began.elapsed().as_secs_f64(),
        suite.mean_witness_steps(),
        suite.max_steps,
        json.display(),
        png.display()
    );
    Ok(suite)
}

fn run_testcases(args: &TestcasesArgs) -> Result<()> {
    check_env(&args.env.env, args.env.layout.as_deref())?;
    for (env, level) in suites_for(&args.env.env, args.level.as_deref(), args.all)? {
        build_suite(
            &env,
            level.as_deref(),
            args.env.layout.as_deref(),
            args.n,
            args.seed,
            &args.out,
        )?;
    }
    Ok(())
}

fn load_or_build(
    env: &str,
    level: Option<&str>,
    layout: Option<&Path>,
    dir: &Path,
    n: usize,
) -> Result<TestSuite> {
    let path = dir.join(format!("{}.json", suite_name(env, level)));
    if path.exists() {
        let suite = TestSuite::load(&path)?;
        if suite.env != env || suite.level.as_deref() != level {
            bail!(
                "{}: holds test cases of {} {:?}, not {env} {level:?}",
                path.display(),
                suite.env,
                suite.level
            );
        }
        return Ok(suite);
    }
    build_suite(env, level, layout, n, TEST_SEED, dir)
}

fn run_oracle_suite(suite: &TestSuite, layout: Option<&Path>) -> Result<Vec<OracleEpisode>> {
    let cfg = SearchConfig::for_env(&suite.env);
    let pb = bar(suite.cases.len(), "oracle");
    let done = std::sync::atomic::AtomicUsize::new(0);
    let episodes: Vec<OracleEpisode> = suite
        .cases
        .par_iter()
        .map_init(
            || {
                (
                    make_env(&suite.env, layout, 32),
                    make_env(&suite.env, layout, 32),
                )
            },
            |(world, model), case| -> Result<OracleEpisode> {
                let (Ok(world), Ok(model)) = (world.as_mut(), model.as_mut()) else {
                    bail!("cannot build env {}", suite.env);
                };
                let d = &case.draft;
                let ep = run_closed_loop(
                    world.as_mut(),
                    model.as_mut(),
                    &d.context,
                    &d.start,
                    &d.goal,
                    &cfg,
                )?;
                pb.set_position(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) as u64 + 1);
                Ok(ep)
            },
        )
        .collect::<Result<_>>()?;
    pb.finish_and_clear();
    Ok(episodes)
}

fn run_oracle(args: &OracleArgs) -> Result<()> {
    check_env(&args.env.env, args.env.layout.as_deref())?;
    let mut records = Vec::new();
    println!(
        "{:<16} {:>7} {:>8} {:>10} {:>10} {:>9}",
        "suite", "cases", "success", "steps", "witness", "plan s"
    );
    for (env, level) in suites_for(&args.env.env, args.level.as_deref(), args.all)? {
        let suite = load_or_build(
            &env,
            level.as_deref(),
            args.env.layout.as_deref(),
            &args.cases,
            args.n,
        )?;
        let began = Instant::now();
        let eps = run_oracle_suite(&suite, args.env.layout.as_deref())?;
        let ok: Vec<&OracleEpisode> = eps.iter().filter(|e| e.success).collect();
        let rate = ok.len() as f64 / eps.len().max(1) as f64;
        let steps = ok.iter().map(|e| e.steps as f64).sum::<f64>() / ok.len().max(1) as f64;
        let plan: f64 =
            eps.iter().map(|e| e.planning_seconds).sum::<f64>() / eps.len().max(1) as f64;
        println!(
            "{:<16} {:>7} {:>8.2} {:>10.1} {:>10.1} {:>9.3}   ({:.1} s)",
            suite_name(&env, level.as_deref()),
            eps.len(),
            rate,
            steps,
            suite.mean_witness_steps(),
            plan,
            began.elapsed().as_secs_f64()
        );
        records.push(serde_json::json!({
            "suite": suite_name(&env, level.as_deref()),
            "success_rate": rate,
            "mean_steps_successful": steps,
            "mean_witness_steps": suite.mean_witness_steps(),
            "episodes": eps,
        }));
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&records)?;
        elast_sim::npz::write_atomic(path, |f| std::io::Write::write_all(f, text.as_bytes()))?;
        println!("per-episode results: {}", path.display());
    }
    Ok(())
}

fn parse_floats(text: &str, what: &str) -> Result<Vec<f32>> {
    text.split(',')
        .map(|t| {
            let v: f32 = t
                .trim()
                .parse()
                .with_context(|| format!("--{what}: '{t}' is not a number"))?;
            if !v.is_finite() {
                bail!("--{what}: {v} is not finite");
            }
            Ok(v)
        })
        .collect()
}

fn run_plan(args: &PlanArgs) -> Result<()> {
    use elast_control::TrueModel;
    use elast_plan::{Planner, PlannerConfig, Termination};
    let env_name = &args.env.env;
    check_env(env_name, args.env.layout.as_deref())?;
    if args.model != "oracle" {
        bail!(
            "--model {}: only `oracle` (the env's true model) is available so far",
            args.model
        );
    }
    let layout = args.env.layout.as_deref();
    let (context, start, goal) = match args.case {
        Some(k) => {
            let suite = load_or_build(env_name, args.level.as_deref(), layout, &args.cases, 100)?;
            let case = suite.cases.get(k).with_context(|| {
                format!("--case {k}: the suite has {} cases", suite.cases.len())
            })?;
            (
                case.draft.context.clone(),
                case.draft.start.clone(),
                case.draft.goal.clone(),
            )
        }
        None => {
            let (Some(s), Some(g)) = (&args.start, &args.goal) else {
                bail!("give --start and --goal, or --case N");
            };
            let c = args
                .context
                .as_deref()
                .map(|c| parse_floats(c, "context"))
                .transpose()?
                .unwrap_or_default();
            (c, parse_floats(s, "start")?, parse_floats(g, "goal")?)
        }
    };
    let mut env = make_env(env_name, layout, 64)?;
    env.set_context(&context)?;
    env.set_state(&start).context("--start")?;
    env.set_state(&goal).context("--goal")?;
    let mut model = TrueModel::new(env, args.seed)?;
    let (z_start, z_goal) = (model.latent_of(&start), model.latent_of(&goal));
    let mut planner = Planner::new(PlannerConfig {
        n_iter: args.iterations,
        seed: args.seed,
        ..PlannerConfig::default()
    })?;
    let termination = match args.time_budget {
        Some(t) if t > 0.0 && t.is_finite() => {
            Termination::iterations_or_time(args.iterations, std::time::Duration::from_secs_f64(t))
        }
        Some(t) => bail!("--time-budget {t} must be a positive number of seconds"),
        None => Termination::iterations(args.iterations),
    };
    let result = planner.solve(&mut model, &z_start, &z_goal, termination)?;
    let s = &result.stats;
    println!(
        "{} path of {} nodes, cost {:.3}, goal distance {:.3}; tree {} nodes after {} iterations \
         (rejected: {} density, {} uncertainty; {} discarded; {} rewirings) in {:.1} ms",
        if result.exact { "exact" } else { "APPROXIMATE" },
        result.path.len(),
        result.cost,
        result.goal_distance,
        s.nodes,
        s.iterations,
        s.rejected_density,
        s.rejected_uncertainty,
        s.discarded,
        s.rewirings,
        s.elapsed.as_secs_f64() * 1e3
    );
    let png = args.png.clone().unwrap_or_else(|| {
        args.json
            .as_ref()
            .map(|j| j.with_extension("png"))
            .unwrap_or_else(|| PathBuf::from("plan.png"))
    });
    if let Some(path) = &args.json {
        let states: Vec<Vec<f32>> = result.path.iter().map(|z| model.state_of(z)).collect();
        let record = serde_json::json!({
            "env": env_name, "model": args.model, "context": context, "start": start, "goal": goal,
            "path_states": states, "result": result,
        });
        let text = serde_json::to_string(&record)?;
        elast_sim::npz::write_atomic(path, |f| std::io::Write::write_all(f, text.as_bytes()))?;
        println!("result: {}", path.display());
    }
    let embedding = model.embedding();
    let goal_position = model.env().agent_position(&goal);
    let mut draw_env = make_env(env_name, layout, 512)?;
    draw_env.set_context(&context)?;
    let probe = make_env(env_name, layout, 8)?;
    let position_of = |z: &[f32]| {
        let mut st = Vec::new();
        embedding.to_state(z, &mut st);
        probe.agent_position(&st)
    };
    elast_control::picture::draw_plan(
        draw_env.as_mut(),
        &start,
        goal_position,
        &result,
        &position_of,
        512,
        &png,
    )?;
    println!("picture: {}", png.display());
    Ok(())
}

fn run_eval(a: &EvalArgs) -> Result<()> {
    use elast_runner::{evaluate, needs_model, suites_of, test_suite};
    check_env(&a.env, None)?;
    let levels: Vec<Option<String>> = match &a.level {
        Some(l) => vec![Some(l.clone())],
        None => suites_of(&a.env)
            .into_iter()
            .map(|l| l.map(str::to_string))
            .collect(),
    };
    let model = elast_runner::model_file(&a.run_dir, &a.method);
    if needs_model(&a.method) && !model.exists() {
        if a.method == "visual-bc" {
            bail!(
                "{}: no trained Visual-BC model (run `elast reproduce --methods visual-bc`)",
                model.display()
            );
        }
        if a.method == "htm" {
            bail!(
                "{}: no trained HTM model (run `elast reproduce --methods htm`)",
                model.display()
            );
        }
        bail!(
            "{}: no trained model (run `elast train --data D --out {}`)",
            model.display(),
            a.run_dir.join("model").display()
        );
    }
    for level in levels {
        let suite = test_suite(&a.cases, &a.env, level.as_deref(), a.n.max(100))?;
        let suite = TestSuite {
            cases: suite.cases.into_iter().take(a.n).collect(),
            ..suite
        };
        let name = suite_name(&a.env, level.as_deref());
        let pb = bar(suite.cases.len(), &a.method);
        let cell = evaluate(&a.env, &suite, &a.method, Some(&model), a.seed, &|k| {
            pb.set_position(k as u64)
        })?;
        pb.finish_and_clear();
        let path = a
            .run_dir
            .join("eval")
            .join(&name)
            .join(format!("{}.json", a.method));
        let text = serde_json::to_vec_pretty(&cell)?;
        elast_sim::npz::write_atomic(&path, |f| std::io::Write::write_all(f, &text))?;
        let ok: Vec<_> = cell.episodes.iter().filter(|e| e.success).collect();
        println!(
            "{name} {}: success {:.2} ({} of {}), mean steps {:.1}: {}",
            a.method,
            cell.success_rate(),
            ok.len(),
            cell.episodes.len(),
            ok.iter().map(|e| e.steps as f64).sum::<f64>() / ok.len().max(1) as f64,
            path.display()
        );
    }
    Ok(())
}

/// One progress line of the runner.
fn show_event(began: Instant, ev: elast_runner::Event) {
    let t = began.elapsed().as_secs_f64();
    match ev {
        elast_runner::Event::Stage {
            env,
            seed,
            stage,
            skipped,
        } => {
            let how = if skipped { "(done before)" } else { "done" };
            println!("[{t:>6.0} s] {env} seed {seed}: {stage} {how}");
        }
        elast_runner::Event::Cell {
            env,
            seed,
            suite,
            method,
            success,
        } => {
            let rate = success
                .map(|s| format!("{s:.2}"))
                .unwrap_or_else(|| "?".into());
            println!("[{t:>6.0} s] {env} seed {seed}: {suite} {method}: success {rate}");
        }
    }
}

fn run_reproduce(a: &ReproduceArgs) -> Result<()> {
    let envs = a
        .env
        .clone()
        .unwrap_or_else(|| ENV_NAMES.iter().map(|s| s.to_string()).collect());
    for e in &envs {
        check_env(e, None)?;
    }
    let shard = a
        .shard
        .split_once('/')
        .and_then(|(i, n)| Some((i.trim().parse().ok()?, n.trim().parse().ok()?)))
        .with_context(|| format!("--shard '{}': expected i/n, e.g. 0/4", a.shard))?;
    let grid = elast_runner::Grid {
        envs,
        seeds: a.seeds.clone(),
        methods: a.methods.clone().unwrap_or_else(|| {
            elast_runner::METHODS
                .iter()
                .map(|s| s.to_string())
                .collect()
        }),
        quick: a.quick,
        episodes: a.episodes,
        cases: a.cases,
        out: a.out.clone(),
        shard,
    };
    elast_learn::tune_malloc();
    let began = Instant::now();
    elast_runner::reproduce(&grid, &|ev| show_event(began, ev))?;
    let figures = elast_runner::figures::grid_figures(&grid)?;
    if !figures.is_empty() {
        println!(
            "[{:>6.0} s] figures: {} written",
            began.elapsed().as_secs_f64(),
            figures.len()
        );
    }
    let dir = elast_runner::report::write_report(&a.out)?;
    println!(
        "report: {}/TABLE1.md and {}/index.html",
        dir.display(),
        dir.display()
    );
    Ok(())
}

fn run_report(a: &ReportArgs) -> Result<()> {
    let dir = elast_runner::report::write_report(&a.out)?;
    print!("{}", std::fs::read_to_string(dir.join("TABLE1.md"))?);
    println!(
        "\nreport: {}/TABLE1.md, table1.csv and index.html",
        dir.display()
    );
    Ok(())
}

/// Episodes of the demo's dataset. The quick preset's 100 leave ELAST's
/// latents too coarse to cross the S (0 of 4 medium cases); 400 solve 12 of
/// the first 20 medium cases with quick training, in under 2 minutes of it.
const DEMO_EPISODES: usize = 400;

fn run_demo(args: &DemoArgs) -> Result<()> {
    elast_learn::tune_malloc();
    let began = Instant::now();
    let out = &args.out;
    println!(
        "elast demo: block-s, quick training preset on {DEMO_EPISODES} random episodes, output in {}",
        out.display()
    );
    let grid = elast_runner::Grid {
        envs: vec!["block-s".into()],
        seeds: vec![args.seed],
        methods: elast_runner::METHODS
            .iter()
            .map(|s| s.to_string())
            .collect(),
        quick: true,
        episodes: Some(DEMO_EPISODES),
        cases: args.cases,
        out: out.clone(),
        shard: (0, 1),
    };
    elast_runner::reproduce(&grid, &|ev| show_event(began, ev))?;
    let run = elast_runner::run_dir(out, "block-s", args.seed);
    let figs = out.join("report").join("figures");
    let data = Dataset::load(&run.join("data.npz"))?;
    dataset_montage(&data, 64, &figs.join("block-s-dataset-frames.png"))?;
    for level in ["medium", "hard"] {
        let suite = elast_runner::test_suite(out, "block-s", Some(level), args.cases)?;
        testcase_panels(
            &suite,
            None,
            16,
            160,
            &figs.join(format!("block-s-{level}-testcases.png")),
        )?;
        if level == "medium" {
            elast_runner::figures::run_figures(out, "block-s", args.seed, &suite, 2)?;
        }
    }
    let report = elast_runner::report::write_report(out)?;
    print!("{}", std::fs::read_to_string(report.join("TABLE1.md"))?);
    println!(
        "\ndone in {:.0} s. Open {}/index.html (table, training curves, Isomap with planned trees, episode GIFs).",
        began.elapsed().as_secs_f64(),
        report.display()
    );
    Ok(())
}

fn run_train(a: &TrainArgs) -> Result<()> {
    elast_learn::tune_malloc();
    check_env(&a.env, None)?;
    let ds = Dataset::load(&a.data)?;
    if ds.meta.env != a.env {
        bail!(
            "{}: holds {} data, not {}",
            a.data.display(),
            ds.meta.env,
            a.env
        );
    }
    let mut cfg = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            serde_json::from_str::<elast_learn::TrainConfig>(&text)
                .with_context(|| format!("{}: not a training config", path.display()))?
        }
        None => elast_learn::TrainConfig::preset(if a.quick { "quick" } else { "full" })?,
    };
    if let Some(seed) = a.seed {
        cfg.seed = seed;
    }
    if let Some(p) = a.precision {
        cfg.encoder.precision = p;
    }
    if a.threads.is_some() {
        cfg.threads = a.threads;
    }
    cfg.validate()?;
    let began = Instant::now();
    let t = match &a.reuse_encoder {
        Some(base) => {
            let base = elast_learn::LearnedModel::load(base)?;
            elast_learn::retrain_heads_to_dir(base, &ds, &cfg, &a.out, elast_learn::Progress::Bars)?
        }
        None => elast_learn::train_to_dir(&ds, &cfg, &a.out, elast_learn::Progress::Bars)?,
    };
    let m = &t.report.final_metrics;
    println!(
        "trained {} in {:.0} s: InfoNCE top-1 {:.3} (chance {:.3}), density AUC vs shuffled {:.3}, NCE accuracy {:.3}; \
         tau_t {:.3}, tau_e {:.4}, r_neigh {:.4}\nmodel: {}",
        t.report.env,
        began.elapsed().as_secs_f64(),
        m.val_infonce_top1,
        m.chance_top1,
        m.val_density_auc_shuffled,
        m.val_density_nce_accuracy,
        t.report.thresholds.tau_t,
        t.report.thresholds.tau_e,
        t.report.thresholds.r_neigh,
        a.out.join(elast_learn::MODEL_FILE).display()
    );
    Ok(())
}

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Demo(a) => run_demo(a),
        Command::Collect(a) => run_collect(a).map(|_| ()),
        Command::Testcases(a) => run_testcases(a),
        Command::Oracle(a) => run_oracle(a),
        Command::Plan(a) => run_plan(a),
        Command::Eval(a) => run_eval(a),
        Command::Reproduce(a) => run_reproduce(a),
        Command::Report(a) => run_report(a),
        Command::Train(a) => run_train(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
