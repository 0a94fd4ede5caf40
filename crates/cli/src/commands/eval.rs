//! `elast eval`: one method on one env's test cases with a run folder's
//! trained model; one JSON record per cell, in the run folder.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use elast_runner::evaluate::check_trained_on;
use elast_runner::io::write_json;
use elast_runner::layout::suite_file;
use elast_runner::suites::{Generate, load_or_generate};
use elast_runner::{CellSpec, Method, RunLayout, evaluate};

use crate::common::{EnvArgs, SuiteArgs, bar, default_testcases};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    env: EnvArgs,
    /// Suite level: block-s medium, hard or medium-strict; `strict` for the
    /// strict suites of block-asym, block-param, planar-robot and cable (none: the
    /// paper's); `paper`: the env's paper-literal suites together. Without
    /// it, every suite of the env.
    #[arg(long)]
    level: Option<String>,
    /// elast, elast-paper, elast-rt, cpc-cem, cpc-cem-ensemble, cpc-bc, htm,
    /// visual-bc, random or oracle.
    #[arg(long, default_value = "elast")]
    method: Method,
    /// Run folder holding model/model.safetensors (from `elast reproduce` or
    /// `elast train --out <run-dir>/model`; visual-bc: visual-bc/model.safetensors
    /// from `elast reproduce --methods visual-bc`; htm: htm/htm.safetensors from
    /// `elast reproduce --methods htm`); results go to <run-dir>/eval/.
    #[arg(long)]
    run_dir: PathBuf,
    /// Folder of the test-case files (generated there when missing).
    #[arg(long, default_value_os_t = default_testcases())]
    cases: PathBuf,
    /// Evaluate only the first N test cases.
    #[arg(long, default_value_t = 100)]
    n: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Test cases generated when a suite file is missing (the paper's 100).
const SUITE_SIZE: usize = 100;

pub fn run(a: &Args) -> Result<()> {
    let world = a.env.world()?;
    let ids = SuiteArgs {
        env: a.env.clone(),
        level: a.level.clone(),
        all: false,
    }
    .suites()?;
    let run = RunLayout::new(&a.run_dir);
    let model = a.method.model_file(&run);
    if let Some(m) = model.as_ref().filter(|m| !m.exists()) {
        let how = match a.method {
            Method::VisualBc | Method::Htm => {
                format!("elast reproduce --methods {}", a.method)
            }
            _ => format!("elast train --data D --out {}", run.elast_dir().display()),
        };
        bail!(
            "{}: no trained {} model (run `{how}`)",
            m.display(),
            a.method
        );
    }
    // Refuse a bad or foreign checkpoint before any suite is generated.
    if let Some(m) = model.as_ref() {
        let bytes = std::fs::read(m).with_context(|| m.display().to_string())?;
        check_trained_on(a.method, m, &bytes, &world)?;
    }
    for id in ids {
        // A suite file that is there needs only the cases asked for; a new
        // one gets the paper's 100, so that later calls can use it too.
        let size = if suite_file(&a.cases, &id.name()).exists() {
            a.n
        } else {
            a.n.max(SUITE_SIZE)
        };
        let how = Generate {
            layout: a.env.layout(),
            ..Generate::default()
        };
        let (mut suite, _) = load_or_generate(&a.cases, &id, size, &how)?;
        suite.cases.truncate(a.n);
        let pb = bar(suite.cases.len(), a.method.name());
        let spec = CellSpec {
            suite: &suite,
            method: a.method,
            model: model.as_deref(),
            seed: a.seed,
            world: &world,
        };
        let cell = evaluate(&spec, &|k| pb.set_position(k as u64))?;
        pb.finish_and_clear();
        let path = run.cell(&id.name(), a.method);
        write_json(&path, &cell)?;
        let ok: Vec<_> = cell.episodes.iter().filter(|e| e.success).collect();
        // Mean steps of the successful episodes; none succeeded: no mean.
        let steps = match ok.len() {
            0 => "-".to_string(),
            n => format!(
                "{:.1}",
                ok.iter().map(|e| e.steps as f64).sum::<f64>() / n as f64
            ),
        };
        println!(
            "{} {}: success {:.2} ({} of {}), mean steps {steps}: {}",
            id.name(),
            a.method,
            cell.success_rate(),
            ok.len(),
            cell.episodes.len(),
            path.display()
        );
    }
    Ok(())
}
