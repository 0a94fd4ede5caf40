//! Writing output files.

use std::path::Path;

use crate::error::{LearnError, Result};

/// File names [`train_to_dir`](crate::train_to_dir) writes: the checkpoint.
pub const MODEL_FILE: &str = "model.safetensors";
/// Training report.
pub const METRICS_FILE: &str = "metrics.json";

/// Writes `bytes` to `path` atomically and durably: the workspace's one
/// atomic write ([`elast_sim::io::write_atomic`]: a uniquely named temporary
/// file, fsync, rename, fsync of the folder), with this crate's error.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    elast_sim::io::write_atomic(path, bytes).map_err(|e| LearnError::io(path, e))
}

/// `value` as pretty JSON, written atomically.
pub(crate) fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let json = serde_json::to_vec_pretty(value).map_err(|e| LearnError::Config(e.to_string()))?;
    write_atomic(path, &json)
}

/// Creates `dir` (and its parents).
pub(crate) fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| LearnError::io(dir, e))
}
