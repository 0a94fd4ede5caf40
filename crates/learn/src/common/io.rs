//! Writing output files.

use std::path::Path;

use crate::error::{LearnError, Result};

/// File names [`train_to_dir`](crate::train_to_dir) writes: the checkpoint.
pub const MODEL_FILE: &str = "model.safetensors";
/// Training report.
pub const METRICS_FILE: &str = "metrics.json";
/// Training curves.
pub const CURVES_FILE: &str = "training-curves.png";

/// Writes `bytes` to `path` through a temporary file in the same folder and
/// a rename, so that a reader never sees a partial file. The one place this
/// crate writes files: swapping in a stronger version (fsync) is one line.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{}.tmp", std::process::id()));
    let tmp = std::path::PathBuf::from(tmp);
    let res = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, path));
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(LearnError::io(path, e));
    }
    Ok(())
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
