//! One content hash for every identity the project records (run records,
//! file hashes, custom layouts): FNV-1a, 64 bits, as 16 hex digits. An
//! identity for records and small files, not a defence against forgery.

pub fn hash_bytes(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashes_are_stable() {
        // FNV-1a's published test vector.
        assert_eq!(hash_bytes(b"a"), "af63dc4c8601ec8c");
    }
}
