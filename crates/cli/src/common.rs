//! What several commands share: the env flags, progress bars and lines.

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use elast_runner::Event;
use elast_runner::layout::DEFAULT_RESULTS;
use elast_runner::provenance::Status;
use elast_runner::suites::PAPER_FAMILY;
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
    /// strict suites of block-asym, block-param, planar-robot and cable (none: the
    /// paper's); `paper`: the env's paper-literal suites together. Without
    /// it, every suite of the env.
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
        let level = self.level.as_deref();
        if let (true, Some(l)) = (world.is_custom(), level.filter(|&l| l != PAPER_FAMILY)) {
            bail!(
                "--level {l}: a custom layout ({world}) has one suite, drawn by the oracle's \
                 path length (--level {PAPER_FAMILY} names it too); levels belong to the \
                 built-in envs"
            );
        }
        let hash = world.layout_hash();
        Ok(elast_runner::suites::select(world.name(), level, self.all)?
            .into_iter()
            .map(|id| id.in_layout(hash.clone()))
            .collect())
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

/// The progress of a grid run: one overall bar (stages done of all,
/// elapsed, an ETA from the stage times measured so far) above the current
/// training stage's bar, and one line per finished stage; training's
/// per-epoch lines go to each run's `train.log`.
pub struct GridProgress {
    began: Instant,
    multi: MultiProgress,
    state: RefCell<GridState>,
}

struct GridState {
    bar: Option<ProgressBar>,
    /// The kinds of the stages still to do, in order.
    todo: Vec<String>,
    /// Seconds and count of each kind of stage done (not found done).
    times: HashMap<String, (f64, usize)>,
    last: Instant,
}

impl GridState {
    /// Mean seconds of `kind`, else of every stage timed, if any.
    fn expected(&self, kind: &str) -> Option<f64> {
        if let Some(&(s, n)) = self.times.get(kind) {
            return Some(s / n as f64);
        }
        let (s, n) = self
            .times
            .values()
            .fold((0.0, 0), |(s, n), &(a, b)| (s + a, n + b));
        (n > 0).then(|| s / n as f64)
    }

    /// A stage of `kind` ended now: times it (unless it was found done),
    /// moves the bar and its ETA.
    fn done(&mut self, kind: &str, reused: bool) {
        let now = Instant::now();
        if !reused {
            let e = self.times.entry(kind.to_string()).or_insert((0.0, 0));
            e.0 += (now - self.last).as_secs_f64();
            e.1 += 1;
        }
        self.last = now;
        if let Some(i) = self.todo.iter().position(|k| k == kind) {
            self.todo.remove(i);
        }
        let eta: Option<f64> = self.todo.iter().map(|k| self.expected(k)).sum();
        if let Some(bar) = &self.bar {
            bar.inc(1);
            bar.set_message(match eta {
                Some(s) => format!("eta {} (from stage times so far); last: {kind}", hms(s)),
                None => format!("last: {kind}"),
            });
        }
    }
}

/// Seconds as `1h02m03s`.
fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}h{:02}m{:02}s", s / 3600, s / 60 % 60, s % 60)
}

impl GridProgress {
    pub fn new() -> Self {
        let multi = MultiProgress::new();
        elast_learn::set_sink(Some(elast_learn::Sink {
            multi: Some(multi.clone()),
            log: None,
        }));
        GridProgress {
            began: Instant::now(),
            multi,
            state: RefCell::new(GridState {
                bar: None,
                todo: Vec::new(),
                times: HashMap::new(),
                last: Instant::now(),
            }),
        }
    }

    fn println(&self, text: String) {
        if self.multi.is_hidden() {
            println!("{text}");
        } else {
            let _ = self.multi.println(text);
        }
    }

    /// Shows one event of the runner.
    pub fn on(&self, ev: Event) {
        let t = self.began.elapsed().as_secs_f64();
        let mut st = self.state.borrow_mut();
        match ev {
            Event::Plan { stages } => {
                let bar = self.multi.add(ProgressBar::new(stages.len() as u64));
                if let Ok(style) = ProgressStyle::with_template(
                    "{prefix:>10} [{bar:30}] {pos}/{len} stages {elapsed_precise} {msg}",
                ) {
                    bar.set_style(style.progress_chars("=> "));
                }
                bar.set_prefix("grid");
                st.bar = Some(bar);
                st.todo = stages.to_vec();
                st.last = Instant::now();
            }
            Event::Stage {
                env,
                seed,
                stage,
                status,
            } => {
                let how = match status {
                    Status::Made => "done".to_string(),
                    Status::Reused => "(done before, same settings)".to_string(),
                    Status::Redone(why) => {
                        format!("done again: the one there was not made so ({why})")
                    }
                };
                self.println(format!("[{t:>6.0} s] {env} seed {seed}: {stage} {how}"));
                // A cell evaluated again counts with its Cell event.
                if !stage.starts_with("eval ") {
                    st.done(stage, *status == Status::Reused);
                }
            }
            Event::StaleTemp { path } => {
                self.println(format!(
                    "[{t:>6.0} s] removed {}, left by a killed run",
                    path.display()
                ));
            }
            Event::Cell {
                env,
                seed,
                suite,
                method,
                success,
                reused,
            } => {
                let rate = success
                    .map(|s| format!("{s:.2}"))
                    .unwrap_or_else(|| "?".into());
                self.println(format!(
                    "[{t:>6.0} s] {env} seed {seed}: {suite} {method}: success {rate}"
                ));
                st.done(&format!("eval {method}"), reused);
            }
        }
    }
}

impl Default for GridProgress {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for GridProgress {
    fn drop(&mut self) {
        if let Some(bar) = &self.state.borrow().bar {
            bar.finish_and_clear();
        }
        elast_learn::set_sink(None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eta_sums_the_mean_time_of_each_kind_still_to_do() {
        let mut st = GridState {
            bar: None,
            todo: [
                "collect",
                "train",
                "eval elast",
                "eval elast",
                "eval random",
            ]
            .map(String::from)
            .to_vec(),
            times: HashMap::new(),
            last: Instant::now(),
        };
        assert_eq!(st.expected("train"), None);
        st.times.insert("collect".into(), (2.0, 1));
        st.times.insert("eval elast".into(), (10.0, 2));
        // A kind not timed yet is expected to take the mean of all (12 / 3).
        assert_eq!(st.expected("train"), Some(4.0));
        assert_eq!(st.expected("eval elast"), Some(5.0));
        st.done("collect", true);
        assert_eq!(st.todo.len(), 4);
        assert_eq!(
            st.times["collect"],
            (2.0, 1),
            "a stage found done is not timed"
        );
        st.done("eval elast", false);
        assert_eq!(st.todo, ["train", "eval elast", "eval random"]);
        assert_eq!(st.times["eval elast"].1, 3);
        assert_eq!(hms(3725.0), "1h02m05s");
    }
}
