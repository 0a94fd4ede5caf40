//! Progress bars and the per-epoch log lines of training.
//!
//! A caller that draws its own overall bar (`elast reproduce`'s grid bar)
//! sets a [`Sink`] with [`set_sink`]: the stage bars then join its
//! `MultiProgress` (drawn below the overall bar), and the per-epoch lines go
//! to its log file instead of the terminal.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How training reports progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    /// Nothing (tests, library use).
    Quiet,
    /// One log line per epoch on stderr, no bars.
    Lines,
    /// A bar per stage on stderr and a line per epoch; falls back to lines
    /// when stderr is not a terminal.
    Bars,
}

/// Where bars and lines go instead of stderr alone.
#[derive(Clone, Default)]
pub struct Sink {
    /// The stage bars join this (drawn with the caller's own bars).
    pub multi: Option<MultiProgress>,
    /// Per-epoch lines are appended here instead of printed.
    pub log: Option<PathBuf>,
}

static SINK: Mutex<Option<Sink>> = Mutex::new(None);

/// Sets (or, with `None`, clears) the process-wide [`Sink`] of training's
/// bars and lines.
pub fn set_sink(sink: Option<Sink>) {
    if let Ok(mut s) = SINK.lock() {
        *s = sink;
    }
}

/// Sends the per-epoch lines to `log` (or, with `None`, back to stderr),
/// keeping the sink's `MultiProgress`.
pub fn set_log(log: Option<PathBuf>) {
    if let Ok(mut s) = SINK.lock() {
        s.get_or_insert_with(Sink::default).log = log;
    }
}

fn sink() -> Option<Sink> {
    SINK.lock().ok().and_then(|s| s.clone())
}

/// Appends `text` as a line to `path`; false if that failed.
fn append(path: &Path, text: &str) -> bool {
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .and_then(|mut f| writeln!(f, "{text}"))
        .is_ok()
}

impl Progress {
    pub(crate) fn bar(self, stage: &str, len: u64) -> ProgressBar {
        if self != Progress::Bars {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
        let style = ProgressStyle::with_template(
            "{prefix:>10} [{bar:30}] {pos}/{len} steps {elapsed_precise} eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
        bar.set_style(style);
        bar.set_prefix(stage.to_string());
        match sink().and_then(|s| s.multi) {
            Some(multi) => multi.add(bar),
            None => bar,
        }
    }

    pub(crate) fn line(self, bar: &ProgressBar, text: &str) {
        if self == Progress::Quiet {
            return;
        }
        if let Some(log) = sink().and_then(|s| s.log)
            && append(&log, text)
        {
            return;
        }
        match self {
            Progress::Quiet => {}
            Progress::Lines => eprintln!("{text}"),
            Progress::Bars => {
                if bar.is_hidden() {
                    eprintln!("{text}");
                } else {
                    bar.println(text);
                }
            }
        }
    }
}
