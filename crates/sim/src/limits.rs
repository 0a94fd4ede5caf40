//! What this machine can hold, and the checks that refuse work before it
//! allocates what it cannot: sizes come from users and from file headers,
//! and neither may make elast abort.

use crate::SimError;

/// Memory available to a new allocation, in bytes (Linux `MemAvailable`);
/// `None` where the system does not say.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// Bytes assumed available where the system does not say.
const UNKNOWN_AVAILABLE: u64 = 16 << 30;

/// Refuses a job needing `bytes` (from [`checked_bytes`]; `None` for a size
/// that overflows) when it exceeds the memory available. `what` names the
/// job and its sizes, for the error.
pub fn check_fits(what: &str, bytes: Option<u64>) -> Result<(), SimError> {
    let available = available_memory().unwrap_or(UNKNOWN_AVAILABLE);
    match bytes {
        Some(b) if b <= available => Ok(()),
        Some(b) => Err(SimError::Invalid(format!(
            "{what} needs about {} of memory; {} is available",
            human(b),
            human(available)
        ))),
        None => Err(SimError::Invalid(format!(
            "{what} is too large to count in bytes"
        ))),
    }
}

/// The product of sizes in bytes, `None` on overflow.
pub fn checked_bytes(factors: &[usize]) -> Option<u64> {
    factors
        .iter()
        .try_fold(1u64, |acc, &f| acc.checked_mul(u64::try_from(f).ok()?))
}

/// A byte count for people: "1.5 GiB".
pub fn human(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_that_overflow_are_none_and_huge_jobs_are_refused() {
        assert_eq!(checked_bytes(&[2, 3, 4]), Some(24));
        assert_eq!(checked_bytes(&[usize::MAX, usize::MAX]), None);
        let e = check_fits(
            "a dataset of 10^15 frames",
            checked_bytes(&[1 << 50, 12288]),
        );
        let msg = e.unwrap_err().to_string();
        assert!(
            msg.contains("10^15 frames") && msg.contains("available"),
            "{msg}"
        );
        assert!(check_fits("nothing", Some(0)).is_ok());
        assert!(check_fits("overflow", None).is_err());
        assert_eq!(human(1536 << 20), "1.5 GiB");
    }
}
