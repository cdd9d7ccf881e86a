//! The road under the wheels at the stage times of a chunk's control step.

use super::Chunk;
use crate::env::shared::Shared;
use crate::env::{L, LANES};
use crate::real::Lanes;
use crate::road::RoadProfile;

/// How far ahead (in control steps) the road is prefetched.
const PREFETCH_CONTROL_STEPS: f64 = 3.0;

thread_local! {
    /// The road under the wheels at the stage times of one chunk's control step, one per
    /// thread (reused by every chunk and step; it stays in cache).
    static ROAD: std::cell::RefCell<Vec<L>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// This thread's road buffer (give it back with [`put_road_buffer`]); taken out and put back
/// rather than borrowed in a closure, so that the chunk step stays inlined into its
/// vector-unit-specific callers.
pub(super) fn take_road_buffer() -> Vec<L> {
    ROAD.with(|cell| cell.take())
}

/// Give this thread's road buffer back.
pub(super) fn put_road_buffer(buffer: Vec<L>) {
    ROAD.with(|cell| cell.replace(buffer));
}

impl<const W: usize, const S: usize> Chunk<W, S> {
    /// Fill `road_buffer` with the road heights under every wheel of every lane at the stage
    /// times of the coming control step. Sampled roads are read through one window per lane,
    /// all lanes together, each height computed independently of the previous one (no
    /// loop-carried dependency); other roads, and windows that wrap around, lane by lane.
    #[inline(always)]
    pub(in crate::env) fn sample_road(&self, shared: &Shared<W, S>, road_buffer: &mut [L]) {
        const NO_ROAD: [f64; 2] = [0.0; 2];
        let active = self.slots.len();
        let count = road_buffer.len() / W;
        let half_dt = 0.5 * shared.physics_dt;
        for lane in 0..active {
            let slot = &self.slots[lane];
            let ahead = (slot.physics_steps as f64 * shared.physics_dt)
                + PREFETCH_CONTROL_STEPS * shared.config.control_dt;
            slot.road
                .prefetch_under_wheels(slot.front_start + slot.speed * ahead, &shared.wheels);
        }
        for w in 0..W {
            let mut windows: [&[f64]; LANES] = [&NO_ROAD; LANES];
            let mut start = [0.0; LANES];
            let mut advance = [0.0; LANES];
            let mut by_lane = [false; LANES];
            for lane in 0..active {
                let slot = &self.slots[lane];
                let front0 =
                    slot.front_start + slot.speed * (slot.physics_steps as f64 * shared.physics_dt);
                let x0 = front0 - shared.wheels.behind[w];
                let step = slot.speed * half_dt;
                match &slot.road {
                    RoadProfile::Sampled(tracks) => {
                        match RoadProfile::track_of(tracks, shared.wheels.track[w])
                            .window(x0, step, count)
                        {
                            Some((window, u0, du)) => {
                                (windows[lane], start[lane], advance[lane]) = (window, u0, du)
                            }
                            None => by_lane[lane] = true,
                        }
                    }
                    _ => by_lane[lane] = true,
                }
            }
            let windows = Windows {
                last: std::array::from_fn(|lane| windows[lane].len() - 2),
                windows,
                start,
                advance,
            };
            windows.interpolate::<W>(road_buffer, w);
            continue_by_lane(self, shared, road_buffer, w, &by_lane);
        }
    }
}

/// One wheel's road window per lane for a control step: lane i's height at stage k
/// interpolates `windows[i]` linearly at `u = start[i] + k * advance[i]` (in samples).
/// Invariant (`SampledProfile::window` guarantees it; the unused lanes have u = 0): every u
/// of the step is finite and in [0, len - 2), so `floor(u) <= last` and the `min` of the
/// interpolations never binds (it only guards the loads).
struct Windows<'a> {
    windows: [&'a [f64]; LANES],
    start: [f64; LANES],
    advance: [f64; LANES],
    /// `windows[i].len() - 2`.
    last: [usize; LANES],
}

impl Windows<'_> {
    /// Write the heights of every stage k into `road_buffer[k * W + w]`, with AVX-512 gathers
    /// where the processor has them: the two paths perform the same IEEE operations in the
    /// same order, so they give the same bits.
    #[inline(always)]
    fn interpolate<const W: usize>(&self, road_buffer: &mut [L], w: usize) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512dq")
        {
            // SAFETY: the features were just detected; the bounds hold (type invariant).
            return unsafe { self.interpolate_gathered::<W>(road_buffer, w) };
        }
        self.interpolate_portable::<W>(road_buffer, w)
    }

    /// [`Self::interpolate`] without gathers.
    #[inline(always)]
    fn interpolate_portable<const W: usize>(&self, road_buffer: &mut [L], w: usize) {
        let Self {
            windows,
            start,
            advance,
            last,
        } = self;
        for (k, sample) in road_buffer.chunks_exact_mut(W).enumerate() {
            // Separate passes, so that the position and interpolation arithmetic run across
            // the lanes at once and only the loads go lane by lane.
            let mut u = [0.0; LANES];
            let mut floor = [0.0; LANES];
            let mut j = [0usize; LANES];
            let k = k as f64;
            for lane in 0..LANES {
                u[lane] = start[lane] + k * advance[lane];
                floor[lane] = u[lane].floor();
                debug_assert!(u[lane] >= 0.0 && floor[lane] <= last[lane] as f64);
                // SAFETY: floor(u) is a finite, non-negative integer below the window's
                // length (type invariant), so it is representable as usize.
                j[lane] = unsafe { floor[lane].to_int_unchecked::<usize>() }.min(last[lane]);
            }
            let mut h0 = [0.0; LANES];
            let mut h1 = [0.0; LANES];
            for lane in 0..LANES {
                // SAFETY: j <= last = len - 2 (above), so j and j + 1 are in the window.
                unsafe {
                    h0[lane] = *windows[lane].get_unchecked(j[lane]);
                    h1[lane] = *windows[lane].get_unchecked(j[lane] + 1);
                }
            }
            let mut heights = [0.0; LANES];
            for lane in 0..LANES {
                // u - floor(u) is u - j exactly (j = floor(u), above).
                heights[lane] = h0[lane] + (u[lane] - floor[lane]) * (h1[lane] - h0[lane]);
            }
            sample[w] = Lanes(heights);
        }
    }

    /// [`Self::interpolate`] with the eight lanes' samples fetched by two AVX-512 gathers per
    /// stage instead of sixteen scalar loads (the portable loop's index arithmetic does not
    /// vectorise; this is 13 % of the half car's step here).
    ///
    /// # Safety
    /// The processor has AVX-512F and AVX-512DQ.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq")]
    #[inline]
    unsafe fn interpolate_gathered<const W: usize>(&self, road_buffer: &mut [L], w: usize) {
        use std::arch::x86_64::*;
        // Every lane's window addressed from the first lane's: lane i's samples at the offset
        // (in samples) between its window and lane 0's, which may lie in another allocation
        // (each lane has its road); the gathers only read, inside each lane's own window.
        let base = self.windows[0].as_ptr();
        let offsets: [i64; LANES] = std::array::from_fn(|lane| {
            (self.windows[lane].as_ptr() as isize - base as isize) as i64
                / std::mem::size_of::<f64>() as i64
        });
        let last: [i64; LANES] = std::array::from_fn(|lane| self.last[lane] as i64);
        // SAFETY: the features are enabled (caller); the loads read arrays of LANES (= 8)
        // values; lane i gathers windows[i][j] and windows[i][j + 1], in bounds as j <= last.
        unsafe {
            let (offsets, last) = (
                _mm512_loadu_si512(offsets.as_ptr().cast()),
                _mm512_loadu_si512(last.as_ptr().cast()),
            );
            let (start, advance) = (
                _mm512_loadu_pd(self.start.as_ptr()),
                _mm512_loadu_pd(self.advance.as_ptr()),
            );
            let one = _mm512_set1_epi64(1);
            for (k, sample) in road_buffer.chunks_exact_mut(W).enumerate() {
                let u = _mm512_add_pd(start, _mm512_mul_pd(_mm512_set1_pd(k as f64), advance));
                let floor =
                    _mm512_roundscale_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(u);
                // Clamped to [0, last] (the type invariant makes both bounds idle; they only
                // guard the loads, as the portable loop's `min` does).
                let j = _mm512_max_epi64(
                    _mm512_min_epi64(_mm512_cvttpd_epi64(floor), last),
                    _mm512_setzero_si512(),
                );
                let index = _mm512_add_epi64(offsets, j);
                let h0 = _mm512_i64gather_pd::<8>(index, base.cast());
                let h1 = _mm512_i64gather_pd::<8>(_mm512_add_epi64(index, one), base.cast());
                let heights = _mm512_add_pd(
                    h0,
                    _mm512_mul_pd(_mm512_sub_pd(u, floor), _mm512_sub_pd(h1, h0)),
                );
                _mm512_store_pd(sample[w].0.as_mut_ptr(), heights);
            }
        }
    }
}

/// The heights of wheel `w` of the lanes not read through a window (roads other than sampled
/// ones, and windows that wrap around), walked lane by lane into `road_buffer`.
#[inline(always)]
fn continue_by_lane<const W: usize, const S: usize>(
    chunk: &Chunk<W, S>,
    shared: &Shared<W, S>,
    road_buffer: &mut [L],
    w: usize,
    by_lane: &[bool; LANES],
) {
    let half_dt = 0.5 * shared.physics_dt;
    for (lane, slot) in chunk.slots.iter().enumerate() {
        if by_lane[lane] {
            let front0 =
                slot.front_start + slot.speed * (slot.physics_steps as f64 * shared.physics_dt);
            let heights = road_buffer
                .chunks_exact_mut(W)
                .map(|sample| &mut sample[w].0[lane]);
            slot.road
                .walk_under_wheel(w, front0, slot.speed * half_dt, &shared.wheels, heights);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::{rng_from_seed, uniform_index, uniform_range};
    use crate::real::Real;

    /// The gathered and the portable interpolation give the same bits, over windows of every
    /// length a step can need, at fractional and integer positions.
    #[test]
    fn gathered_and_portable_interpolation_agree_bit_for_bit() {
        #[cfg(target_arch = "x86_64")]
        if !(std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512dq"))
        {
            eprintln!("no AVX-512 here: only the portable path runs");
            return;
        }
        const W: usize = 2;
        let count = 21;
        let mut rng = rng_from_seed(7);
        let road: Vec<Vec<f64>> = (0..LANES)
            .map(|_| {
                (0..400)
                    .map(|_| uniform_range(&mut rng, -0.05, 0.05))
                    .collect()
            })
            .collect();
        for trial in 0..200 {
            let mut windows = Windows {
                windows: [&road[0][..2]; LANES],
                start: [0.0; LANES],
                advance: [0.0; LANES],
                last: [0; LANES],
            };
            for lane in 0..LANES {
                // Every tenth trial: stage positions on the samples themselves (u integer).
                let on_samples = trial % 10 == 0;
                let advance = if on_samples {
                    0.25
                } else {
                    uniform_range(&mut rng, 0.0, 0.5)
                };
                let start = if on_samples {
                    0.0
                } else {
                    uniform_range(&mut rng, 0.0, 1.0)
                };
                let needed = (start + advance * (count - 1) as f64) as usize + 2;
                let from = uniform_index(&mut rng, 300);
                windows.windows[lane] = &road[lane][from..=from + needed];
                windows.start[lane] = start;
                windows.advance[lane] = advance;
                windows.last[lane] = windows.windows[lane].len() - 2;
            }
            let mut portable = vec![L::splat(f64::NAN); count * W];
            let mut gathered = portable.clone();
            for w in 0..W {
                windows.interpolate_portable::<W>(&mut portable, w);
                #[cfg(target_arch = "x86_64")]
                // SAFETY: the features were detected above.
                unsafe {
                    windows.interpolate_gathered::<W>(&mut gathered, w)
                };
            }
            let bits = |v: &[L]| {
                v.iter()
                    .flat_map(|l| l.0.map(f64::to_bits))
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&portable), bits(&gathered), "trial {trial}");
        }
    }
}
