//! Writing the runner's JSON records atomically, the timing beside a model,
//! and listing a results folder.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::{Result, RunError};

/// Writes `value` as pretty JSON, atomically, creating its folder.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_vec_pretty(value).map_err(|source| RunError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    write_file(path, &text)
}

/// Writes `bytes` to `path` atomically (the workspace's one atomic write),
/// creating the folder first.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |e| elast_sim::SimError::io(path, e);
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    elast_sim::io::write_atomic(path, bytes).map_err(io)?;
    Ok(())
}

/// Reads a JSON record.
pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| elast_sim::SimError::io(path, e))?;
    serde_json::from_str(&text).map_err(|source| RunError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// How long a model took to train (`timing.json` beside it).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Timing {
    pub train_seconds: f64,
}

/// Writes the training time since `began` to `path`.
pub fn write_timing(path: &Path, began: Instant) -> Result<()> {
    write_json(
        path,
        &Timing {
            train_seconds: began.elapsed().as_secs_f64(),
        },
    )
}

/// The training time recorded beside a model file, if any.
pub fn train_seconds(model: &Path) -> Option<f64> {
    let dir = model.parent().unwrap_or(Path::new(""));
    read_json::<Timing>(&crate::layout::timing_file(dir))
        .ok()
        .map(|t| t.train_seconds)
}

/// The entries of `dir`, sorted by path; none where it cannot be read (a
/// results folder that is not there yet has nothing to report). Sorting
/// makes reports and their order independent of the file system's.
pub fn sorted_entries(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .collect();
    v.sort();
    v
}
