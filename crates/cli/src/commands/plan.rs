//! `elast plan`: one ELAST query on an env's true model, written as JSON and
//! drawn over the scene.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;

use elast_control::TrueModel;
use elast_plan::{Planner, PlannerConfig, Termination};
use elast_runner::io::write_json;
use elast_runner::report::plan_picture::draw_plan;
use elast_runner::suites::SuiteId;
use elast_sim::DEFAULT_RESOLUTION;

use super::testcases::load_or_build;
use crate::common::{EnvArgs, default_testcases};

/// The latent models `elast plan` can plan on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PlanModel {
    /// The env's true dynamics (`elast_control::TrueModel`).
    Oracle,
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    env: EnvArgs,
    /// Which latent model to plan on.
    #[arg(long, value_enum, default_value = "oracle")]
    model: PlanModel,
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
    #[arg(long, default_value_os_t = default_testcases())]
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

fn parse_floats(text: &str, flag: &str) -> Result<Vec<f32>> {
    text.split(',')
        .map(|t| {
            let v: f32 = t
                .trim()
                .parse()
                .with_context(|| format!("--{flag}: '{t}' is not a number"))?;
            if !v.is_finite() {
                bail!("--{flag}: {v} is not finite");
            }
            Ok(v)
        })
        .collect()
}

/// Size of the picture's side in pixels.
const PICTURE: usize = 512;

pub fn run(a: &Args) -> Result<()> {
    let world = a.env.world()?;
    let png = a.png.clone().unwrap_or_else(|| {
        a.json
            .as_ref()
            .map(|j| j.with_extension("png"))
            .unwrap_or_else(|| PathBuf::from("plan.png"))
    });
    if let Some(path) = a.json.as_ref().filter(|j| **j == png) {
        bail!(
            "--json {0} and the picture {0} are the same file; give --png another name",
            path.display()
        );
    }
    let env_name = world.name();
    let layout = a.env.layout();
    let (context, start, goal) = match a.case {
        Some(k) => {
            let id = SuiteId::new(env_name, a.level.as_deref()).in_layout(world.layout_hash());
            let suite = load_or_build(&id, layout, &a.cases, 100)?;
            let case = suite.cases.get(k).with_context(|| {
                format!("--case {k}: the suite has {} cases", suite.cases.len())
            })?;
            let d = &case.draft;
            (d.context.clone(), d.start.clone(), d.goal.clone())
        }
        None => {
            let (Some(s), Some(g)) = (&a.start, &a.goal) else {
                bail!("give --start and --goal, or --case N");
            };
            let c = a.context.as_deref().map(|c| parse_floats(c, "context"));
            (
                c.transpose()?.unwrap_or_default(),
                parse_floats(s, "start")?,
                parse_floats(g, "goal")?,
            )
        }
    };
    let mut env = world.make(DEFAULT_RESOLUTION)?;
    env.set_context(&context)?;
    env.set_state(&start).context("--start")?;
    env.set_state(&goal).context("--goal")?;
    let mut model = TrueModel::new(env, a.seed)?;
    let (z_start, z_goal) = (model.latent_of(&start), model.latent_of(&goal));
    let mut planner = Planner::new(PlannerConfig {
        n_iter: a.iterations,
        seed: a.seed,
        ..PlannerConfig::default()
    })?;
    let termination = match a.time_budget {
        Some(t) if t > 0.0 && t.is_finite() && t <= 1e6 => {
            Termination::iterations_or_time(a.iterations, std::time::Duration::from_secs_f64(t))
        }
        Some(t) => bail!("--time-budget {t}: must be a number of seconds in (0, 1e6]"),
        None => Termination::iterations(a.iterations),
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
    if let Some(path) = &a.json {
        let states: Vec<Vec<f32>> = result.path.iter().map(|z| model.state_of(z)).collect();
        let record = serde_json::json!({
            "env": env_name, "model": a.model.to_possible_value().map(|v| v.get_name().to_string()), "context": context, "start": start, "goal": goal,
            "path_states": states, "result": result,
        });
        write_json(path, &record)?;
        println!("result: {}", path.display());
    }
    let embedding = model.embedding();
    let goal_position = model.env().agent_position(&goal);
    let mut draw_env = world.make(PICTURE)?;
    draw_env.set_context(&context)?;
    let probe = world.make(8)?;
    let position_of = |z: &[f32]| {
        let mut st = Vec::new();
        embedding.to_state(z, &mut st);
        probe.agent_position(&st)
    };
    draw_plan(
        draw_env.as_mut(),
        &start,
        goal_position,
        &result,
        &position_of,
        PICTURE,
        &png,
    )?;
    println!("picture: {}", png.display());
    Ok(())
}
