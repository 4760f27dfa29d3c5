//! The content hashes of the package, each said once: the hash that names a scenario (with
//! the engine version, so a new engine gives a new name), request fingerprints, ETags.
//! None is cryptographic: they name content, they do not authenticate it.

use quadsim_core::ENGINE_VERSION;

/// FNV-1a 64-bit: a stable content hash with no dependency (not cryptographic; it names
/// a scenario, it does not authenticate one).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// A 64-bit hash of a result's bytes for its ETag, eight bytes at a time (FNV-1a's
/// byte-at-a-time loop took 1.1 ms of the worker's time for a 1 MB result; this takes
/// 0.17 ms, BENCHMARKS.md). Not stable across versions and not cryptographic: it only has to change when
/// the bytes do, and a job's result bytes never change.
pub fn etag_hash(bytes: &[u8]) -> u64 {
    // Multiply-rotate mixing per word (as in rustc's FxHash), then a murmur3 finaliser so
    // that every input bit reaches every output bit.
    const K: u64 = 0x517c_c1b7_2722_0a95;
    let mut h = bytes.len() as u64;
    let mut words = bytes.chunks_exact(8);
    for w in &mut words {
        let mut word = [0u8; 8];
        word.copy_from_slice(w);
        h = (h.rotate_left(5) ^ u64::from_le_bytes(word)).wrapping_mul(K);
    }
    let mut tail = [0u8; 8];
    tail[..words.remainder().len()].copy_from_slice(words.remainder());
    h = (h.rotate_left(5) ^ u64::from_le_bytes(tail)).wrapping_mul(K);
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    h ^ (h >> 33)
}

/// A hash as the 16 lowercase hex digits every identifier, ETag and fingerprint uses.
pub fn hex(hash: u64) -> String {
    format!("{hash:016x}")
}

/// FNV-1a of `bytes` in hex: request fingerprints, group spec hashes, derived ETags.
pub fn content_hash(bytes: &[u8]) -> String {
    hex(fnv1a64(bytes))
}

/// The hash of a scenario's canonical JSON under this engine: a stored job's `spec_hash`
/// and a result's `scenario_hash` (the same run gives the same bytes only under the same
/// engine).
pub fn scenario_hash(canonical_json: &str) -> String {
    content_hash(format!("{canonical_json}\n{ENGINE_VERSION}").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn etag_hash_changes_with_any_byte_and_with_length() {
        let base: Vec<u8> = (0..1000u32).map(|i| (i * 7 % 251) as u8).collect();
        let h = etag_hash(&base);
        assert_eq!(h, etag_hash(&base.clone()), "deterministic");
        // Every single-bit flip, in whole words and in the tail, changes the hash.
        for i in (0..base.len()).step_by(37).chain([base.len() - 1]) {
            for bit in 0..8 {
                let mut b = base.clone();
                b[i] ^= 1 << bit;
                assert_ne!(etag_hash(&b), h, "byte {i} bit {bit}");
            }
        }
        // Trailing zeros are not lost in the padded tail.
        let mut longer = base.clone();
        longer.push(0);
        assert_ne!(etag_hash(&longer), h);
        assert_ne!(etag_hash(&[]), etag_hash(&[0]));
    }

    #[test]
    fn fnv1a64_matches_its_published_test_vectors() {
        // From the FNV reference (isthe.com/chongo/tech/comp/fnv): "" and "a".
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(content_hash(b"a"), "af63dc4c8601ec8c");
    }
}
