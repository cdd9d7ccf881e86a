//! Reading fuzz bytes as numbers.

/// The `i`-th little-endian f64 of `data` (missing bytes read as zero).
pub fn f64_at(data: &[u8], i: usize) -> f64 {
    let mut b = [0u8; 8];
    for (k, byte) in b.iter_mut().enumerate() {
        *byte = *data.get(i * 8 + k).unwrap_or(&0);
    }
    f64::from_le_bytes(b)
}
