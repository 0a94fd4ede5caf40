//! Progress bars and the per-epoch log lines of training.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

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
        bar
    }

    pub(crate) fn line(self, bar: &ProgressBar, text: &str) {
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
