//! `elast testcases`: the fixed test cases of a suite, and their picture.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;

use elast_runner::layout::suite_file;
use elast_runner::report::inputs::testcase_panels;
use elast_runner::suites::{Generate, SuiteId, generate_into};
use elast_sim::testcases::{TEST_SEED, TestSuite};

use crate::common::{SuiteArgs, bar, default_testcases};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    suites: SuiteArgs,
    #[arg(long, default_value_t = 100)]
    n: usize,
    #[arg(long, default_value_t = TEST_SEED)]
    seed: u64,
    /// Output folder: <out>/<suite>.json and <suite>.png (default: results/testcases,
    /// the folder `elast reproduce` reads).
    #[arg(long, default_value_os_t = default_testcases())]
    out: PathBuf,
}

pub fn run(a: &Args) -> Result<()> {
    for id in a.suites.suites()? {
        build(&id, a.suites.env.layout(), a.n, a.seed, &a.out)?;
    }
    Ok(())
}

/// Generates a suite into `dir` with a progress bar, draws its panels, and
/// says what it wrote.
pub fn build(
    id: &SuiteId,
    layout: Option<&Path>,
    n: usize,
    seed: u64,
    dir: &Path,
) -> Result<TestSuite> {
    let name = id.name();
    let pb = bar(n, &name);
    let began = Instant::now();
    let how = Generate {
        layout,
        seed,
        progress: &|k| pb.set_position(k as u64),
    };
    let suite = generate_into(dir, id, n, &how)?;
    pb.finish_and_clear();
    let png = dir.join(format!("{name}.png"));
    testcase_panels(&suite, layout, 16, 160, &png)?;
    println!(
        "{name}: {} test cases in {:.1} s, witness mean {:.1} steps (max steps {}): {} and {}",
        suite.cases.len(),
        began.elapsed().as_secs_f64(),
        suite.mean_witness_steps(),
        suite.max_steps,
        suite_file(dir, &name).display(),
        png.display()
    );
    Ok(suite)
}

/// The suite's file in `dir` (checked), or built there with its picture.
pub fn load_or_build(
    id: &SuiteId,
    layout: Option<&Path>,
    dir: &Path,
    n: usize,
) -> Result<TestSuite> {
    if suite_file(dir, &id.name()).exists() {
        return Ok(elast_runner::suites::load(dir, id)?);
    }
    build(id, layout, n, TEST_SEED, dir)
}
