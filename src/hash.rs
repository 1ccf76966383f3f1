//! Small hashing helpers shared by every stage: hex encoding and a canonical byte writer.

use sha2::{Digest, Sha256};

/// Lowercase hex of a byte string (two digits a byte from a table: verify writes a few hashes
/// a step, where formatting each byte took 7 % of its time).
pub fn hex(bytes: &[u8]) -> String {
    let mut digits = vec![0; bytes.len() * 2];
    hex_into(bytes, &mut digits);
    String::from_utf8(digits).unwrap_or_default()
}

/// Writes the lowercase hex digits of `bytes` into `out` (two a byte).
fn hex_into(bytes: &[u8], out: &mut [u8]) {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    for (&b, pair) in bytes.iter().zip(out.chunks_exact_mut(2)) {
        pair[0] = DIGITS[usize::from(b >> 4)];
        pair[1] = DIGITS[usize::from(b & 15)];
    }
}

/// A SHA-256 digest that serialises as its lowercase hex string ([`hex`]) without allocating
/// one: a step message holds two.
pub struct HexDigest<'a>(pub &'a [u8; 32]);

impl serde::Serialize for HexDigest<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut digits = [0; 64];
        hex_into(self.0, &mut digits);
        serializer.serialize_str(std::str::from_utf8(&digits).unwrap_or_default())
    }
}

/// A SHA-256 over a canonical little-endian encoding of values, as the determinism contract
/// prescribes for state, episode and test-set hashes.
#[derive(Clone, Default)]
pub struct CanonicalHasher(Sha256);

impl CanonicalHasher {
    /// A hasher whose input starts with a domain tag, so hashes of different kinds never collide.
    pub fn new(tag: &str) -> Self {
        let mut h = CanonicalHasher(Sha256::new());
        h.bytes(tag.as_bytes());
        h
    }

    /// Adds a length-prefixed byte string.
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.0.update((b.len() as u64).to_le_bytes());
        self.0.update(b);
        self
    }

    /// Adds a `u64`.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.0.update(v.to_le_bytes());
        self
    }

    /// Adds an `f64` by its bit pattern, so `-0.0` and `0.0` differ and NaNs are exact.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.0.update(v.to_bits().to_le_bytes());
        self
    }

    /// Adds a boolean as one byte.
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.0.update([u8::from(v)]);
        self
    }

    /// The digest.
    pub fn finish(self) -> [u8; 32] {
        self.0.finalize().into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_is_two_lowercase_digits_a_byte() {
        assert_eq!(hex(&[0x00, 0x0f, 0xa5, 0xff, 0x10]), "000fa5ff10");
        assert_eq!(hex(&[]), "");
        let all: Vec<u8> = (0..=255).collect();
        let formatted: String = all.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex(&all), formatted);
    }
}
