//! Training from Python: the same `elast_learn::train_to_dir` as `elast
//! train`, into a run folder's `model/` (where `Agent.load` looks).

use std::path::PathBuf;

use pyo3::prelude::*;

use elast_learn::{Progress, TrainConfig};
use elast_runner::RunLayout;
use elast_sim::dataset::Dataset;

use crate::error::err;

/// Trains ELAST's models (encoder, forward model, ensemble, density,
/// policies, thresholds) on the dataset `data` into `run_dir/model/`;
/// returns the training report (metrics.json's text). `quick`: the quick
/// preset; `config`: a full TrainConfig as JSON text instead of a preset
/// (used as given; a preset gets its per-env settings, `TrainConfig::for_env`).
#[pyfunction]
#[pyo3(signature = (data, run_dir, quick=false, seed=None, threads=None, config=None, verbose=true))]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    data: PathBuf,
    run_dir: PathBuf,
    quick: bool,
    seed: Option<u64>,
    threads: Option<usize>,
    config: Option<String>,
    verbose: bool,
) -> PyResult<String> {
    let ds = Dataset::load(&data).map_err(err)?;
    let mut cfg = match &config {
        Some(text) => serde_json::from_str::<TrainConfig>(text)
            .map_err(|e| err(format!("config: not a training config: {e}")))?,
        None if quick => TrainConfig::quick().for_env(&ds.meta.env),
        None => TrainConfig::full().for_env(&ds.meta.env),
    };
    if let Some(s) = seed {
        cfg.seed = s;
    }
    if threads.is_some() {
        cfg.threads = threads;
    }
    cfg.validate().map_err(err)?;
    let out = RunLayout::new(&run_dir).elast_dir();
    let progress = if verbose {
        Progress::Lines
    } else {
        Progress::Quiet
    };
    // Training takes minutes: let other Python threads run meanwhile.
    py.detach(|| {
        elast_learn::tune_malloc();
        let t = elast_learn::train_to_dir(&ds, &cfg, &out, progress)?;
        serde_json::to_string(&t.report).map_err(|e| elast_learn::LearnError::Data(e.to_string()))
    })
    .map_err(err)
}
