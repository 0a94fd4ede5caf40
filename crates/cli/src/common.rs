//! What several commands share: the env flags, progress bars and lines.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};
use indicatif::{ProgressBar, ProgressStyle};

use elast_runner::Event;
use elast_runner::layout::DEFAULT_RESULTS;
use elast_runner::provenance::Status;
use elast_sim::World;

/// The env a command works on: a built-in env, or a custom block world.
#[derive(clap::Args, Clone)]
pub struct EnvArgs {
    /// Environment: block-s (the default), block-asym, block-param,
    /// planar-robot or cable; with --layout, the layout's name (may be left out).
    #[arg(long)]
    pub env: Option<String>,
    /// A block-world layout TOML file: a custom world, named by its `name`
    /// field, its artifacts keyed by the layout's hash.
    #[arg(long)]
    pub layout: Option<PathBuf>,
}

impl EnvArgs {
    pub fn layout(&self) -> Option<&Path> {
        self.layout.as_deref()
    }
    /// The world named (checked: a built-in env, or a readable layout whose
    /// name `--env`, if given, is).
    pub fn world(&self) -> Result<World> {
        Ok(World::resolve(self.env.as_deref(), self.layout())?)
    }
}

/// The suites a command works on: one env's (one level of it), or all.
#[derive(clap::Args)]
pub struct SuiteArgs {
    #[command(flatten)]
    pub env: EnvArgs,
    /// Suite level: block-s medium, hard or medium-strict; `strict` for the
    /// strict suites of block-asym, block-param and planar-robot (none: the
    /// paper's). Without it, every suite of the env.
    #[arg(long)]
    pub level: Option<String>,
    /// Every env's suites.
    #[arg(long)]
    pub all: bool,
}

impl SuiteArgs {
    /// The suites addressed, keyed by the custom layout's hash if any.
    pub fn suites(&self) -> Result<Vec<elast_runner::suites::SuiteId>> {
        let world = self.env.world()?;
        if world.is_custom() && self.all {
            bail!("--all names the built-in envs' suites; leave out --layout or --all");
        }
        if let (true, Some(l)) = (world.is_custom(), &self.level) {
            bail!(
                "--level {l}: a custom layout ({world}) has one suite, drawn by the oracle's \
                 path length; levels belong to the built-in envs"
            );
        }
        let hash = world.layout_hash();
        Ok(
            elast_runner::suites::select(world.name(), self.level.as_deref(), self.all)?
                .into_iter()
                .map(|id| id.in_layout(hash.clone()))
                .collect(),
        )
    }
}

/// The test-case folder every command reads and writes by default: the one
/// `elast reproduce` uses in its default results folder.
pub fn default_testcases() -> PathBuf {
    elast_runner::Results::new(DEFAULT_RESULTS).testcases()
}

/// A progress bar of `len` steps labelled `what`.
pub fn bar(len: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    if let Ok(style) =
        ProgressStyle::with_template("{msg:>14} [{bar:36}] {pos}/{len} ({elapsed}, eta {eta})")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

/// One progress line of the runner.
pub fn show_event(began: Instant, ev: Event) {
    let t = began.elapsed().as_secs_f64();
    match ev {
        Event::Stage {
            env,
            seed,
            stage,
            status,
        } => {
            let how = match status {
                Status::Made => "done".to_string(),
                Status::Reused => "(done before, same settings)".to_string(),
                Status::Redone(why) => format!("done again: the one there was not made so ({why})"),
            };
            println!("[{t:>6.0} s] {env} seed {seed}: {stage} {how}");
        }
        Event::StaleTemp { path } => {
            println!(
                "[{t:>6.0} s] removed {}, left by a killed run",
                path.display()
            );
        }
        Event::Cell {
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
