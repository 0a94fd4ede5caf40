//! Atomic file writes: the one way the workspace writes a file that a killed
//! run must never leave half-written under its real name (datasets, test
//! suites, checkpoints, reports, figures).
//!
//! The bytes go to a temporary file in the target's own folder (a rename is
//! only atomic within one file system), the file is flushed to disk, renamed
//! over the target, and the folder is flushed so that the rename itself
//! survives a crash.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

/// Writes `bytes` to `path` atomically (see the module docs).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// Writes to `path` atomically what `write` writes into the (temporary) file,
/// for writers that stream (an `.npz` archive). On any error the temporary
/// file is removed and the target is left as it was.
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut File) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let tmp = temp_path(path);
    let result = (|| {
        let mut f = File::create(&tmp)?;
        write(&mut f)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        // Best effort: the write already failed, and that error is the one to report.
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    sync_dir(path)
}

/// A temporary path beside `path`, unique across processes (pid, host) and
/// across writes of one process (a counter, the time in nanoseconds), so
/// that concurrent writers of the same target never share a temporary file.
pub fn temp_path(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(
        ".{name}.{}.{}.{n}.{nanos}.tmp",
        hostname(),
        std::process::id()
    ))
}

/// The host's name where it is cheap to read (Linux), else "host"; kept to
/// characters that are safe in a file name.
fn hostname() -> &'static str {
    static NAME: OnceLock<String> = OnceLock::new();
    NAME.get_or_init(|| {
        let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
        let clean: String = raw
            .trim()
            .chars()
            .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
            .take(32)
            .collect();
        if clean.is_empty() {
            "host".into()
        } else {
            clean
        }
    })
}

/// Removes the temporary files that killed writers left under `root` (its
/// whole tree), and returns them. A temporary file of a process still
/// running on this host is kept; one of another host (a cluster sharing the
/// folder) only once it is a day old, since that host's processes cannot be
/// seen from here.
pub fn remove_stale_temps(root: &Path) -> Vec<PathBuf> {
    const OTHER_HOST_AGE: std::time::Duration = std::time::Duration::from_secs(24 * 3600);
    let mut removed = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            let Ok(kind) = e.file_type() else { continue };
            if kind.is_dir() {
                stack.push(path);
                continue;
            }
            let name = e.file_name().to_string_lossy().into_owned();
            let Some((host, pid)) = temp_owner(&name) else {
                continue;
            };
            let stale = if host == hostname() && cfg!(target_os = "linux") {
                !Path::new(&format!("/proc/{pid}")).exists()
            } else {
                e.metadata()
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| t.elapsed().ok())
                    .is_some_and(|age| age > OTHER_HOST_AGE)
            };
            if stale && std::fs::remove_file(&path).is_ok() {
                removed.push(path);
            }
        }
    }
    removed
}

/// The host and process id in a name made by [`temp_path`]
/// (`.{name}.{host}.{pid}.{n}.{nanos}.tmp`), if it is one.
fn temp_owner(file_name: &str) -> Option<(&str, u32)> {
    let rest = file_name.strip_prefix('.')?.strip_suffix(".tmp")?;
    let mut parts = rest.rsplitn(5, '.');
    let (nanos, n, pid, host) = (parts.next()?, parts.next()?, parts.next()?, parts.next()?);
    parts.next()?; // the target's own name
    let numeric = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    // `hostname()` keeps letters, digits and '-' only.
    let host_like =
        !host.is_empty() && host.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-');
    if !(numeric(nanos) && numeric(n) && host_like) {
        return None;
    }
    Some((host, pid.parse().ok()?))
}

/// Flushes the folder holding `path`, so that a completed rename survives a
/// crash. File systems that cannot sync a folder (they answer "invalid
/// input" or "unsupported") give no stronger guarantee to ask for, so those
/// answers are not errors; on non-Unix systems a folder cannot be opened as a
/// file at all, and the rename is all there is.
fn sync_dir(path: &Path) -> std::io::Result<()> {
    if !cfg!(unix) {
        return Ok(());
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    match File::open(dir).and_then(|d| d.sync_all()) {
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::InvalidInput | std::io::ErrorKind::Unsupported
            ) =>
        {
            Ok(())
        }
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_replaces_and_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("elast-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("a.txt");
        write_atomic(&path, b"one").expect("first write");
        write_atomic(&path, b"two").expect("second write");
        assert_eq!(std::fs::read(&path).expect("read back"), b"two");
        let failed = write_atomic_with(&path, |_| Err(std::io::Error::other("boom")));
        assert!(failed.is_err());
        assert_eq!(std::fs::read(&path).expect("read back"), b"two");
        let names: Vec<_> = std::fs::read_dir(&dir)
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.txt")]);
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    #[test]
    fn stale_temporary_files_are_removed_and_live_ones_kept() {
        let dir = std::env::temp_dir().join(format!("elast-io-stale-{}", std::process::id()));
        let sub = dir.join("runs/seed0");
        std::fs::create_dir_all(&sub).expect("temp dir");
        let target = sub.join("model.safetensors");
        // Ours (this process is alive), and one of a process that is gone.
        let live = temp_path(&target);
        let dead = sub.join(format!(
            ".model.safetensors.{}.{}.0.1.tmp",
            hostname(),
            u32::MAX - 7
        ));
        let unrelated = sub.join(".hidden.tmp");
        for p in [&live, &dead, &unrelated, &target] {
            std::fs::write(p, b"x").expect("write");
        }
        let removed = remove_stale_temps(&dir);
        if cfg!(target_os = "linux") {
            assert_eq!(removed, vec![dead.clone()]);
            assert!(!dead.exists());
        }
        assert!(live.exists() && unrelated.exists() && target.exists());
        assert_eq!(temp_owner("a.b"), None);
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    #[test]
    fn temporary_names_differ_between_writes() {
        let p = Path::new("/x/y.npz");
        let (a, b) = (temp_path(p), temp_path(p));
        assert_ne!(a, b);
        assert_eq!(a.parent(), p.parent());
        assert!(a.to_string_lossy().ends_with(".tmp"));
    }
}
