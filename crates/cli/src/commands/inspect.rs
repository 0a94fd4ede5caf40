//! `elast inspect`: the model health report of an ELAST checkpoint, printed
//! and written as `health.json` beside it.

use std::path::PathBuf;

use anyhow::{Result, bail};

use elast_runner::RunLayout;
use elast_runner::inspect::{
    GoalRegion, HEALTH_FILE, HealthMetrics, SideProbe, WITNESS_CASES, held_out_seed, inspect,
    side_probe_level,
};
use elast_runner::layout::suite_file;
use elast_runner::suites::{SuiteId, load, suites_of};
use elast_sim::dataset::Dataset;
use elast_sim::testcases::{TEST_SEED, generate_in};

use crate::common::default_testcases;

#[derive(clap::Args)]
pub struct Args {
    /// Run folder (from `elast reproduce`): model/model.safetensors and data.npz.
    #[arg(long, required_unless_present = "model")]
    run_dir: Option<PathBuf>,
    /// The checkpoint, instead of the run folder's.
    #[arg(long, requires = "data")]
    model: Option<PathBuf>,
    /// The dataset the checkpoint was trained on, instead of the run folder's.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Folder of the test-case files for the witness following (the env's
    /// first suite) and the cable's side probe (its strict suite); a missing
    /// file's first cases are generated, not saved.
    #[arg(long, default_value_os_t = default_testcases())]
    cases: PathBuf,
}

pub fn run(a: &Args) -> Result<()> {
    let run = a.run_dir.as_ref().map(RunLayout::new);
    let (Some(model), Some(data)) = (
        a.model
            .clone()
            .or_else(|| run.as_ref().map(|r| r.elast_model())),
        a.data.clone().or_else(|| run.as_ref().map(|r| r.data())),
    ) else {
        bail!("give --run-dir, or --model and --data");
    };
    let ds = Dataset::load(&data)?;
    let seed = held_out_seed(ds.meta.seed);
    let world = elast_sim::World::from_record(&ds.meta.env, ds.meta.layout.as_deref())?;
    // A suite's file if there is one; else its first cases, made here and
    // not saved (a short file would stop `elast reproduce` from using the
    // folder; the first cases of a suite do not depend on its size).
    let suite_of = |id: SuiteId| -> Result<_> {
        let id = id.in_layout(world.layout_hash());
        Ok(if suite_file(&a.cases, &id.name()).exists() {
            load(&a.cases, &id)?
        } else {
            generate_in(
                &world,
                id.level.as_deref(),
                WITNESS_CASES,
                TEST_SEED,
                &|_| {},
            )?
        })
    };
    let suite = suite_of(suites_of(world.name()).remove(0))?;
    let side = side_probe_level(world.name())
        .map(|level| suite_of(SuiteId::new(world.name(), Some(level))))
        .transpose()?;
    let r = inspect(&model, &ds, seed, Some(&suite), side.as_ref())?;
    println!(
        "{} (latent {}), {}: training data | held-out data (seed {seed})",
        r.env,
        r.latent_dim,
        model.display()
    );
    let (t, h) = (&r.training, &r.held_out);
    let row = |name: &str, f: &dyn Fn(&HealthMetrics) -> String| {
        println!("  {name:<44} {:>18} | {:>18}", f(t), f(h));
    };
    let num = |v: f64| format!("{v:.3}");
    row("transitions / contexts", &|m| {
        format!("{} / {}", m.transitions, m.contexts)
    });
    row("linear probe R² of agent x, y (per context)", &|m| {
        format!("{:.2}, {:.2}", m.probe_r2[0], m.probe_r2[1])
    });
    row("linear probe R² of the whole state (mean)", &|m| {
        m.state_probe_r2.map_or("–".into(), num)
    });
    row("latent variance explained by context", &|m| {
        m.context_variance_share.map_or("–".into(), num)
    });
    row("density AUC vs shuffled successors", &|m| {
        num(m.density_auc_shuffled)
    });
    row("density AUC vs reversed transitions", &|m| {
        num(m.density_auc_reversed)
    });
    row("density AUC vs Gaussian steps", &|m| {
        num(m.density_auc_noise)
    });
    row("real transitions passing tau_t", &|m| {
        num(m.density_pass_rate)
    });
    row("ensemble MSE / mean squared step", &|m| {
        format!("{:.4} / {:.4}", m.ensemble_mse, m.mean_sq_step)
    });
    row("blocked steps: share; ensemble MSE / step²", &|m| {
        m.blocked_summary()
    });
    row("ensemble steps the planner grows: blocked / free", &|m| {
        m.accepted_summary()
    });
    row("goal region: false arrivals; missed arrivals", &|m| {
        GoalRegion::summary(m.goal_region.as_ref())
    });
    row("forward model h_f MSE", &|m| {
        format!("{:.4}", m.forward_mse)
    });
    row("policy MSE / zero-action MSE", &|m| {
        format!("{:.3} / {:.3}", m.policy_mse, m.zero_action_mse)
    });
    row("mean |a|: policy / data", &|m| {
        format!(
            "{:.3} / {:.3}",
            m.policy_mean_abs_action, m.data_mean_abs_action
        )
    });
    if let Some(p) = &r.context_probe {
        println!(
            "  R² of the true context parameters from c (fresh scenes), linear ({}-nearest neighbours): {}",
            elast_runner::inspect::CONTEXT_PROBE_NEIGHBOURS,
            p.summary()
        );
    }
    if let Some(w) = &r.witness {
        println!(
            "  policy on encoded witness routes: {} of {} {} cases reach the goal (mean final distance {:.3})",
            w.successes, w.cases, w.suite, w.mean_final_distance
        );
    }
    if let Some(p) = &r.side_probe {
        println!(
            "  side probe on {} {} cases: wrap confusers inside the goal region {}",
            p.cases,
            p.suite,
            SideProbe::summary(Some(p))
        );
    }
    println!("report: {}", model.with_file_name(HEALTH_FILE).display());
    Ok(())
}
