//! The process's peak memory, for training reports, and the estimate that
//! refuses a training the machine cannot hold before it starts.

/// Peak resident set size of this process in MiB (Linux; 0 elsewhere).
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// Memory a training needs beyond the loaded dataset, in bytes, for a
/// dataset of `frame_bytes` bytes of frames: an upper bound fitted to the
/// measured peaks of the full presets (peak RSS minus the frames: block-s
/// 0.8 GiB over 0.29 GiB of frames, planar-robot 2.1 GiB over 0.57 GiB), i.e.
/// four times the frames (batches, latents, the context autoencoder's
/// scenes, libtorch's caches) plus 256 MiB for libtorch itself.
pub fn training_bytes(frame_bytes: usize) -> Option<u64> {
    u64::try_from(frame_bytes)
        .ok()?
        .checked_mul(4)?
        .checked_add(256 << 20)
}

/// Refuses a training whose estimate ([`training_bytes`]) exceeds the memory
/// available now (the dataset itself is already loaded).
pub fn check_training_fits(frame_bytes: usize) -> crate::Result<()> {
    let what = format!(
        "training on {} of frames",
        elast_sim::limits::human(frame_bytes as u64)
    );
    elast_sim::limits::check_fits(&what, training_bytes(frame_bytes))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_covers_the_measured_peaks_and_refuses_the_impossible() {
        let gib = |b: u64| b as f64 / f64::from(1u32 << 30);
        // Frames of the full presets and their measured extra peaks (GiB).
        for (frames, measured) in [(25_000usize, 0.8), (50_000, 2.1)] {
            let est = training_bytes(frames * 64 * 64 * 3).expect("fits u64");
            assert!(gib(est) >= measured, "{frames} frames: {} GiB", gib(est));
            assert!(
                gib(est) <= 3.0 * measured,
                "{frames} frames: {} GiB",
                gib(est)
            );
        }
        assert!(training_bytes(usize::MAX).is_none());
        let e = check_training_fits(usize::MAX / 8).unwrap_err().to_string();
        assert!(e.contains("training on") && e.contains("memory"), "{e}");
        assert!(check_training_fits(1 << 20).is_ok());
    }
}
