//! The random number generator of every environment and road, and the few draws we need.
//!
//! ChaCha8 (rand_chacha) is fast, portable and reproducible across platforms: a seed gives the
//! same stream everywhere.

pub use rand_chacha::ChaCha8Rng as EnvRng;
use rand_chacha::rand_core::{Rng, SeedableRng};

/// Generator seeded from a 64-bit seed.
pub fn rng_from_seed(seed: u64) -> EnvRng {
    EnvRng::seed_from_u64(seed)
}

/// Uniform draw in [0, 1) with 53 bits of resolution.
#[inline]
pub fn uniform01(rng: &mut EnvRng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Uniform draw in [lo, hi] (exactly lo when lo == hi).
#[inline]
pub fn uniform_range(rng: &mut EnvRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * uniform01(rng)
}

/// Uniform index in 0..n (n > 0), without modulo bias worth mentioning for small n.
#[inline]
pub fn uniform_index(rng: &mut EnvRng, n: usize) -> usize {
    ((uniform01(rng) * n as f64) as usize).min(n - 1)
}

/// A raw 64-bit draw.
#[inline]
pub fn next_u64(rng: &mut EnvRng) -> u64 {
    rng.next_u64()
}

/// Save a generator's exact position.
pub fn save_rng(rng: &EnvRng, w: &mut crate::serial::Writer) {
    w.blob(&rng.get_seed());
    w.u64(rng.get_stream());
    w.u128(rng.get_word_pos());
}

/// Restore a generator saved by [`save_rng`].
pub fn load_rng(r: &mut crate::serial::Reader<'_>) -> crate::Result<EnvRng> {
    let seed: [u8; 32] = r
        .blob()?
        .try_into()
        .map_err(|_| crate::Error::invalid("state", "saved generator seed has the wrong length"))?;
    let mut rng = EnvRng::from_seed(seed);
    rng.set_stream(r.u64()?);
    rng.set_word_pos(r.u128()?);
    Ok(rng)
}
