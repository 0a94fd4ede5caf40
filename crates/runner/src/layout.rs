//! Where every file of a results folder lives, in one place.
//!
//! ```text
//! <out>/testcases/<suite>.json            fixed test cases (shared by all runs)
//! <out>/runs/<env>/seed<k>/data.npz       the run's dataset
//! <out>/runs/<env>/seed<k>/model/         ELAST checkpoint (with the CPC-BC policy), metrics.json, health.json, timing.json
//! <out>/runs/<env>/seed<k>/visual-bc/     Visual-BC model, metrics.json, timing.json
//! <out>/runs/<env>/seed<k>/htm/           HTM model htm.safetensors, htm-metrics.json, timing.json
//! <out>/runs/<env>/seed<k>/eval/<suite>/<method>.json   one cell (CellResult)
//! <out>/report/                           TABLE1.md, table1.csv, index.html
//! <out>/report/figures/                   training curves, Isomaps, GIFs, HTM graphs
//! ```

use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use elast_learn::htm::{HTM_METRICS_FILE, HTM_MODEL_FILE};
use elast_learn::{METRICS_FILE, MODEL_FILE};

use crate::method::id::Method;

/// The default results folder of every command that writes one.
pub const DEFAULT_RESULTS: &str = "results";

/// A folder of a known kind (`K`: [`ResultsFolder`] or [`RunFolder`]), whose
/// files the kind's methods name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Folder<K> {
    dir: PathBuf,
    kind: PhantomData<K>,
}

impl<K> Folder<K> {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Folder {
            dir: dir.into(),
            kind: PhantomData,
        }
    }
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// The kind of a results folder: test cases, runs and the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResultsFolder;

/// The kind of one (env, seed) run's folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunFolder;

/// A results folder.
pub type Results = Folder<ResultsFolder>;

/// The files of one (env, seed) run, or of any run folder
/// (`elast eval --run-dir`).
pub type RunLayout = Folder<RunFolder>;

impl Results {
    /// Folder of the test-case files.
    pub fn testcases(&self) -> PathBuf {
        self.dir.join("testcases")
    }
    /// Folder holding one folder per env, each one per seed.
    pub fn runs(&self) -> PathBuf {
        self.dir.join("runs")
    }
    pub fn run(&self, env: &str, seed: u64) -> RunLayout {
        RunLayout::new(self.runs().join(env).join(format!("seed{seed}")))
    }
    pub fn report(&self) -> PathBuf {
        self.dir.join("report")
    }
    pub fn figures(&self) -> PathBuf {
        self.report().join("figures")
    }
}

/// The test-case file of a suite inside a test-case folder.
pub fn suite_file(testcases: &Path, suite: &str) -> PathBuf {
    testcases.join(format!("{suite}.json"))
}

impl RunLayout {
    pub fn data(&self) -> PathBuf {
        self.dir.join("data.npz")
    }
    /// The ELAST training folder (checkpoint, metrics, curves, timing).
    pub fn elast_dir(&self) -> PathBuf {
        self.dir.join("model")
    }
    /// The ELAST checkpoint (encoder and heads; CPC-CEM and CPC-BC use it too).
    pub fn elast_model(&self) -> PathBuf {
        self.elast_dir().join(MODEL_FILE)
    }
    /// The ELAST training report (`elast_learn::TrainReport`).
    pub fn elast_metrics(&self) -> PathBuf {
        self.elast_dir().join(METRICS_FILE)
    }
    pub fn visual_bc_dir(&self) -> PathBuf {
        self.dir.join("visual-bc")
    }
    pub fn visual_bc_model(&self) -> PathBuf {
        self.visual_bc_dir().join(MODEL_FILE)
    }
    pub fn htm_dir(&self) -> PathBuf {
        self.dir.join("htm")
    }
    pub fn htm_model(&self) -> PathBuf {
        self.htm_dir().join(HTM_MODEL_FILE)
    }
    pub fn htm_metrics(&self) -> PathBuf {
        self.htm_dir().join(HTM_METRICS_FILE)
    }
    pub fn eval(&self) -> PathBuf {
        self.dir.join("eval")
    }
    /// One evaluated cell.
    pub fn cell(&self, suite: &str, method: Method) -> PathBuf {
        self.eval().join(suite).join(format!("{method}.json"))
    }
}

/// The timing record beside a trained model.
pub fn timing_file(model_dir: &Path) -> PathBuf {
    model_dir.join("timing.json")
}
