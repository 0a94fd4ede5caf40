//! What several commands share: the env flags, progress bars and lines.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};
use indicatif::{ProgressBar, ProgressStyle};

use elast_runner::Event;
use elast_runner::layout::DEFAULT_RESULTS;
use elast_runner::provenance::Status;
use elast_sim::ENV_NAMES;

/// The env a command works on.
#[derive(clap::Args)]
pub struct EnvArgs {
    /// Environment: block-s, block-asym, block-param, planar-robot or cable.
    #[arg(long, default_value = "block-s")]
    pub env: String,
    /// A block-world layout TOML file replacing the built-in layout (block envs).
    #[arg(long)]
    pub layout: Option<PathBuf>,
}

impl EnvArgs {
    pub fn layout(&self) -> Option<&Path> {
        self.layout.as_deref()
    }
    pub fn check(&self) -> Result<()> {
        check_env(&self.env, self.layout())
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
        self.env.check()?;
        let hash = layout_hash(self.env.layout())?;
        Ok(
            elast_runner::suites::select(&self.env.env, self.level.as_deref(), self.all)?
                .into_iter()
                .map(|id| id.in_layout(hash.clone()))
                .collect(),
        )
    }
}

/// The hash of a custom layout file (`BlockLayout::hash`), read and checked.
pub fn layout_hash(layout: Option<&Path>) -> Result<Option<String>> {
    Ok(match layout {
        Some(path) => Some(elast_sim::layout::BlockLayout::from_file(path)?.hash()),
        None => None,
    })
}

/// A built-in env's name (or, with a layout, any name).
pub fn check_env(name: &str, layout: Option<&Path>) -> Result<()> {
    if layout.is_none() && elast_sim::EnvKind::from_name(name).is_none() {
        bail!(
            "unknown environment '{name}'; known environments: {}",
            ENV_NAMES.join(", ")
        );
    }
    Ok(())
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
