//! Realised road profiles and their sampling under the wheels.
//!
//! The front wheels travel at `speed` from their start position; the rear wheels follow the
//! same tracks `wheelbase` metres behind, i.e. they see the front profiles delayed by
//! wheelbase / speed. A road has one track (quarter and half car) or two (the full car's left
//! and right wheels), see [`WheelTracks`]. A random road is named by a key (see
//! [`super::iso8608::road_key`]) and synthesised as far as a run needs; a [`SampledProfile`]
//! wraps around past its end, which no run reaches.

use super::bump::Bump;
use super::iso8608::{Iso8608, IsoRoad, SynthScratch, TrackCoherence};
use crate::error::Result;
use crate::vehicle::{BodyMotion, VehicleParams};

/// Where each wheel meets the road: its track (0 = the left or only track, 1 = the right) and
/// its distance behind the front axle (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WheelTracks<const W: usize> {
    /// The track each wheel drives on.
    pub track: [usize; W],
    /// Each wheel's distance behind the front wheels (m): 0 front, the wheelbase rear.
    pub behind: [f64; W],
}

impl<const W: usize> WheelTracks<W> {
    /// The wheels of a vehicle: left and right wheels (of a rolling body) on their own tracks,
    /// the rear axle a wheelbase behind the front one.
    pub fn of(params: &VehicleParams) -> Self {
        let shape = params.model.shape();
        let two_tracks = shape.has(BodyMotion::Roll);
        let wheelbase = params.wheelbase();
        Self {
            track: std::array::from_fn(|w| if two_tracks { w % 2 } else { 0 }),
            behind: std::array::from_fn(|w| shape.wheel_axle[w] as f64 * wheelbase),
        }
    }
}

/// How many tracks a road has, and how they relate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Tracks {
    /// One track under every wheel.
    One,
    /// A left and a right track.
    Two(TrackCoherence),
}

/// What road to drive on. Random roads are realised from an RNG, see [`RoadGenerator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RoadSpec {
    /// A flat road (free vibration only).
    Flat,
    /// The half-sine bump of eq 5.1.
    Bump(Bump),
    /// An ISO 8608 random road sampled every `dx` metres, named by a seed.
    Iso8608 {
        /// PSD and band.
        psd: Iso8608,
        /// Sample spacing (m).
        dx: f64,
        /// One track, or two related ones.
        tracks: Tracks,
    },
}

/// A profile sampled at regular spacing and linearly interpolated, periodic with period N*dx.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SampledProfile {
    /// N + 1 heights (m); the last repeats the first so interpolation never wraps an index.
    heights: Vec<f64>,
    dx: f64,
    inv_dx: f64,
}

impl SampledProfile {
    /// Take ownership of `heights` (m) spaced `dx` (m).
    pub fn from_heights(mut heights: Vec<f64>, dx: f64) -> Self {
        if let Some(&first) = heights.first() {
            heights.push(first);
        }
        Self {
            heights,
            dx,
            inv_dx: 1.0 / dx,
        }
    }

    /// Period of the profile (m).
    #[cfg(test)]
    pub fn period(&self) -> f64 {
        (self.heights.len() - 1) as f64 * self.dx
    }

    /// Sample index and fraction of the way to the next sample at distance `x`, wrapped into
    /// one period.
    #[inline(always)]
    fn locate(&self, x: f64) -> (usize, f64) {
        let n = self.heights.len() - 1;
        let mut u = x * self.inv_dx;
        if !(u >= 0.0 && u < n as f64) {
            // Only past the end of the synthesised length (or before its start).
            u = u.rem_euclid(n as f64);
        }
        let i = (u as usize).min(n - 1);
        (i, u - i as f64)
    }

    /// Height (m) at distance `x` (m), wrapping periodically.
    #[inline]
    pub fn height_at(&self, x: f64) -> f64 {
        let (i, frac) = self.locate(x);
        let h0 = self.heights[i];
        h0 + frac * (self.heights[i + 1] - h0)
    }

    /// Write the heights at `x0 + k * step` (step >= 0, less than the period) into the
    /// successive slots of `out`, walking along the samples instead of locating each position
    /// afresh.
    #[inline(always)]
    pub fn walk_into<'a>(
        &self,
        x0: f64,
        step: f64,
        out: impl ExactSizeIterator<Item = &'a mut f64>,
    ) {
        let heights = &self.heights[..];
        let n = heights.len() - 1;
        let (mut i, mut frac) = self.locate(x0);
        let advance = step * self.inv_dx;
        // Samples the walk moves across, plus a margin for rounding.
        let span = (frac + advance * out.len() as f64) as usize + 2;
        if advance >= 1.0 && i + span < n {
            // Samples further apart than the profile's (the preview): no wrap-around, each
            // position straight from the first (no walk across the samples in between).
            let window = &heights[i..=i + span];
            for (k, height) in out.enumerate() {
                let u = frac + k as f64 * advance;
                let j = u as usize;
                let (h0, h1) = (window[j], window[j + 1]);
                *height = h0 + (u - j as f64) * (h1 - h0);
            }
            return;
        }
        if advance < 1.0 && i + span < n {
            // The common case: no wrap-around, at most one sample per step.
            let window = &heights[i..=i + span];
            let mut j = 0;
            for height in out {
                debug_assert!(j + 1 < window.len());
                // SAFETY: j grows by at most one per output and by floor(frac + advance * len)
                // <= span - 2 in all, so j + 1 <= span - 1 < window.len().
                let (h0, h1) = unsafe { (*window.get_unchecked(j), *window.get_unchecked(j + 1)) };
                *height = h0 + frac * (h1 - h0);
                frac += advance;
                let crossed = frac >= 1.0;
                frac -= if crossed { 1.0 } else { 0.0 };
                j += usize::from(crossed);
            }
            return;
        }
        for height in out {
            let pair = &heights[i..i + 2];
            *height = pair[0] + frac * (pair[1] - pair[0]);
            frac += advance;
            while frac >= 1.0 {
                frac -= 1.0;
                i += 1;
                if i == n {
                    i = 0;
                }
            }
        }
    }

    /// The samples that positions `x0 + k * step`, k in 0..count, fall between, as a window
    /// starting at the sample before `x0`, with the position of `x0` in it and the advance per
    /// step, both in samples: the height at step k interpolates `window` at `u0 + k * du`.
    /// `None` if the positions wrap around the end of the profile.
    #[inline(always)]
    pub fn window(&self, x0: f64, step: f64, count: usize) -> Option<(&[f64], f64, f64)> {
        let n = self.heights.len() - 1;
        let (i, u0) = self.locate(x0);
        let du = step * self.inv_dx;
        // The last position's sample, plus one for interpolation and one for rounding.
        let last = i + (u0 + du * count.saturating_sub(1) as f64) as usize + 2;
        // (NaN positions fail the comparisons: the caller then walks lane by lane.)
        (du.is_finite() && du >= 0.0 && u0 >= 0.0 && last <= n)
            .then(|| (&self.heights[i..=last], u0, du))
    }

    /// Hint the processor to fetch the samples around `x` into cache (a no-op where there is
    /// no prefetch instruction). The engine asks for the road a few control steps ahead, since
    /// each sub-environment reads its own road sequentially, a stream the hardware prefetcher
    /// cannot follow among hundreds of others.
    #[inline]
    pub fn prefetch(&self, x: f64) {
        // No wrap-around here: past the end the hint is simply wasted.
        let i = ((x * self.inv_dx) as usize).min(self.heights.len() - 1);
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `i` is in bounds; a prefetch neither reads nor writes architecturally.
        unsafe {
            use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
            _mm_prefetch::<_MM_HINT_T0>(self.heights.as_ptr().add(i) as *const i8);
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = i;
    }
}

/// A realised road.
#[derive(Clone, Debug, PartialEq)]
pub enum RoadProfile {
    /// Flat road.
    Flat,
    /// Analytic half-sine bump.
    Bump(Bump),
    /// Sampled random profiles, one per track (a track beyond the last is the last).
    Sampled(Vec<SampledProfile>),
}

impl RoadProfile {
    /// Height (m) of track `track` at distance `x` (m) along the road.
    #[inline]
    pub fn height_at(&self, track: usize, x: f64) -> f64 {
        match self {
            Self::Flat => 0.0,
            Self::Bump(b) => {
                if b.side.covers(track) {
                    b.height_at(x)
                } else {
                    0.0
                }
            }
            Self::Sampled(tracks) => Self::track_of(tracks, track).height_at(x),
        }
    }

    /// Heights (m) of track `track` at `x0 + k * step` (m, `step` >= 0 and less than the
    /// period) into the successive slots of `out`: [`SampledProfile::walk_into`] on a sampled
    /// road, [`Self::height_at`] at each position on the others.
    #[inline]
    pub fn walk_track_into(&self, track: usize, x0: f64, step: f64, out: &mut [f64]) {
        match self {
            Self::Sampled(tracks) => {
                Self::track_of(tracks, track).walk_into(x0, step, out.iter_mut())
            }
            _ => {
                for (k, height) in out.iter_mut().enumerate() {
                    *height = self.height_at(track, x0 + k as f64 * step);
                }
            }
        }
    }

    /// Track `track` of sampled profiles.
    #[inline(always)]
    pub fn track_of(tracks: &[SampledProfile], track: usize) -> &SampledProfile {
        &tracks[track.min(tracks.len() - 1)]
    }

    /// Start position of the front wheel (m): on a random road the rear wheel starts at the
    /// beginning of the profile; on the bump road the front wheel starts at 0, as in eq 5.1.
    pub fn front_start(&self, wheelbase: f64) -> f64 {
        match self {
            Self::Sampled(_) => wheelbase,
            _ => 0.0,
        }
    }

    /// Write the road heights under wheel `wheel` when the front wheels are at
    /// `front0 + k * step` into the successive slots of `out`.
    #[inline(always)]
    pub fn walk_under_wheel<'a, const W: usize>(
        &self,
        wheel: usize,
        front0: f64,
        step: f64,
        wheels: &WheelTracks<W>,
        out: impl ExactSizeIterator<Item = &'a mut f64>,
    ) {
        let x0 = front0 - wheels.behind[wheel];
        let track = wheels.track[wheel];
        match self {
            Self::Sampled(tracks) => Self::track_of(tracks, track).walk_into(x0, step, out),
            _ => {
                for (k, height) in out.enumerate() {
                    *height = self.height_at(track, x0 + k as f64 * step);
                }
            }
        }
    }

    /// Prefetch the road under the `W` wheels when the front wheels are at `front` (m).
    #[inline]
    pub fn prefetch_under_wheels<const W: usize>(&self, front: f64, wheels: &WheelTracks<W>) {
        if let Self::Sampled(tracks) = self {
            for w in 0..W {
                Self::track_of(tracks, wheels.track[w]).prefetch(front - wheels.behind[w]);
            }
        }
    }

    /// Road heights under the `W` wheels when the front wheels are at `front` (m).
    #[inline]
    pub fn under_wheels<const W: usize>(&self, front: f64, wheels: &WheelTracks<W>) -> [f64; W] {
        std::array::from_fn(|w| self.height_at(wheels.track[w], front - wheels.behind[w]))
    }
}

/// Realises roads of one spec over and over (one new random profile per episode).
#[derive(Clone, Debug)]
pub struct RoadGenerator {
    kind: GeneratorKind,
}

#[derive(Clone, Debug)]
enum GeneratorKind {
    Flat,
    Bump(Bump),
    Iso(IsoRoad),
}

impl RoadGenerator {
    /// Prepare the generation of `spec`.
    pub fn new(spec: &RoadSpec) -> Result<Self> {
        let kind = match *spec {
            RoadSpec::Flat => GeneratorKind::Flat,
            RoadSpec::Bump(b) => {
                b.validate()?;
                GeneratorKind::Bump(b)
            }
            RoadSpec::Iso8608 { psd, dx, tracks } => {
                let road = IsoRoad::new(psd, dx, "road_dx")?;
                GeneratorKind::Iso(match tracks {
                    Tracks::One => road,
                    Tracks::Two(coherence) => road.with_second_track(coherence)?,
                })
            }
        };
        Ok(Self { kind })
    }

    /// Check that a run can cover `length` metres of road (`length_name` names the keyword
    /// that decides it, for the error).
    pub fn check_length(&self, length: f64, length_name: &str) -> Result<()> {
        match &self.kind {
            GeneratorKind::Iso(road) => road.samples_for(length, length_name).map(|_| ()),
            _ => Ok(()),
        }
    }

    /// Realise the first `length` metres (m) of the road named `key` into `profile`, reusing
    /// its memory (see [`RoadGenerator::check_length`] for the longest road). Random profiles
    /// are scaled by `amplitude_scale` (sqrt of the ratio of the wanted Gd(n0) to the
    /// generator's).
    pub fn realise_into(
        &self,
        key: u64,
        length: f64,
        scratch: &mut SynthScratch,
        amplitude_scale: f64,
        profile: &mut RoadProfile,
    ) {
        match &self.kind {
            GeneratorKind::Flat => *profile = RoadProfile::Flat,
            GeneratorKind::Bump(b) => *profile = RoadProfile::Bump(*b),
            GeneratorKind::Iso(road) => {
                // Reuse the memory of the previous episode's profiles.
                let mut previous = match std::mem::replace(profile, RoadProfile::Flat) {
                    RoadProfile::Sampled(tracks) => tracks.into_iter().map(|p| p.heights).collect(),
                    _ => Vec::new(),
                };
                previous.resize_with(road.track_count(), Vec::new);
                let samples = road.samples_covering(length);
                if let [left, right] = &mut previous[..] {
                    road.generate_tracks(key, samples, scratch, left, right);
                } else {
                    road.generate(key, samples, scratch, &mut previous[0]);
                }
                let tracks = previous
                    .into_iter()
                    .map(|mut heights| {
                        if amplitude_scale != 1.0 {
                            for h in &mut heights {
                                *h *= amplitude_scale;
                            }
                        }
                        SampledProfile::from_heights(heights, road.dx())
                    })
                    .collect();
                *profile = RoadProfile::Sampled(tracks);
            }
        }
    }

    /// The first `length` metres of the road of `seed`.
    pub fn realise(&self, seed: u64, length: f64) -> RoadProfile {
        let mut profile = RoadProfile::Flat;
        let key = super::iso8608::road_key(seed);
        self.realise_into(key, length, &mut SynthScratch::default(), 1.0, &mut profile);
        profile
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampled_profile_interpolates_and_wraps() {
        let p = SampledProfile::from_heights(vec![0.0, 1.0, 0.0, -1.0], 0.5);
        assert_eq!(p.period(), 2.0);
        assert_eq!(p.height_at(0.25), 0.5);
        assert_eq!(p.height_at(1.75), -0.5);
        assert_eq!(p.height_at(2.25), 0.5);
        assert_eq!(p.height_at(-0.25), -0.5);
    }

    #[test]
    fn rear_wheel_sees_the_front_profile_delayed() {
        let generator = RoadGenerator::new(&RoadSpec::Iso8608 {
            psd: Iso8608::class("C").unwrap(),
            dx: 0.05,
            tracks: Tracks::One,
        })
        .unwrap();
        let half = WheelTracks::<2>::of(&VehicleParams::thesis_half());
        let road = generator.realise(1, 100.0);
        let wheelbase = 2.814;
        let speed = 60.0 / 3.6;
        let delay = wheelbase / speed;
        let start = road.front_start(wheelbase);
        for t in [0.3, 1.0, 2.7] {
            let now = road.under_wheels(start + speed * t, &half);
            let earlier = road.under_wheels(start + speed * (t - delay), &half);
            assert!((now[1] - earlier[0]).abs() < 1e-12);
        }
    }

    #[test]
    fn windows_hold_every_position() {
        let p =
            SampledProfile::from_heights((0..400).map(|i| (i as f64 * 0.37).sin()).collect(), 0.05);
        let (x0, step, count) = (3.17, 0.0083, 21);
        let (window, u0, du) = p.window(x0, step, count).unwrap();
        for k in 0..count {
            let u = u0 + k as f64 * du;
            let j = u as usize;
            assert!(j + 1 < window.len());
            let h = window[j] + (u - j as f64) * (window[j + 1] - window[j]);
            assert!((h - p.height_at(x0 + k as f64 * step)).abs() < 1e-12);
        }
        // Near the end of the profile the positions wrap: no window.
        assert!(p.window(p.period() - 0.01, step, count).is_none());
    }

    #[test]
    fn walking_matches_locating() {
        let p =
            SampledProfile::from_heights((0..40).map(|i| (i as f64 * 0.37).sin()).collect(), 0.05);
        let road = RoadProfile::Sampled(vec![p.clone()]);
        let wheels = WheelTracks {
            track: [0, 0],
            behind: [0.0, 0.2],
        };
        let (x0, step) = (1.93, 0.0083);
        let mut out = vec![0.0; 300];
        road.walk_under_wheel(1, x0, step, &wheels, out.iter_mut());
        for (k, h) in out.iter().enumerate() {
            let direct = p.height_at(x0 - 0.2 + k as f64 * step);
            assert!((h - direct).abs() < 1e-12, "sample {k}: {h} vs {direct}");
        }
    }

    #[test]
    fn bump_road_reaches_the_rear_after_wheelbase_over_speed() {
        let road = RoadProfile::Bump(Bump::default());
        let speed = 60.0 / 3.6;
        let wheelbase = 2.814;
        let mid = 0.15 / speed;
        let half = WheelTracks::<2>::of(&VehicleParams::thesis_half());
        assert!((road.under_wheels(speed * mid, &half)[0] - 0.1).abs() < 1e-12);
        let rear = road.under_wheels(speed * (mid + wheelbase / speed), &half)[1];
        assert!((rear - 0.1).abs() < 1e-12);
    }
}
