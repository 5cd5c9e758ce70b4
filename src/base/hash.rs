//! FNV-1a (64-bit): the project's fixed, documented content hash.
//!
//! Offset basis 0xcbf29ce484222325, prime 0x100000001b3 (Fowler–Noll–Vo, FNV-1a). Used for spec
//! hashes and test digests; stable across machines and releases, unlike `DefaultHasher`.

/// FNV-1a 64-bit offset basis.
pub const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
/// FNV-1a 64-bit prime.
pub const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// An incremental FNV-1a hasher.
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Fnv1a(FNV_OFFSET)
    }
}

impl Fnv1a {
    /// Feeds bytes.
    pub fn update(&mut self, bytes: &[u8]) {
        let mut h = self.0;
        for &b in bytes {
            h ^= b as u64;
            h = h.wrapping_mul(FNV_PRIME);
        }
        self.0 = h;
    }
    /// Feeds f32 values as little-endian bytes.
    pub fn update_f32(&mut self, xs: &[f32]) {
        for x in xs {
            self.update(&x.to_le_bytes());
        }
    }
    /// Feeds f64 values as little-endian bytes.
    pub fn update_f64(&mut self, xs: &[f64]) {
        for x in xs {
            self.update(&x.to_le_bytes());
        }
    }
    /// The digest so far.
    pub fn finish(&self) -> u64 {
        self.0
    }
}

/// FNV-1a 64 of `bytes`.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h = Fnv1a::default();
    h.update(bytes);
    h.finish()
}

/// Formats a digest as 16 lowercase hex digits.
pub fn hex(h: u64) -> String {
    format!("{h:016x}")
}
