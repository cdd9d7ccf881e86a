//! What the sensors make of the true observation: Gaussian measurement noise and a delay
//! (`observation_noise`, `observation_delay`). Both are off by default, and then cost nothing:
//! the observation is the engine's exact one.
//!
//! Each control step's measurement is the true observation plus independent zero-mean Gaussian
//! noise of the entry's standard deviation (drawn from a generator of the sub-environment's
//! own, seeded per episode from the episode's road key, so the road, speed and class draws are
//! unchanged); the agent then sees the measurement taken `observation_delay` control steps
//! earlier (the first ones of an episode repeat the measurement at the reset). The damping
//! entries are the damper's own state, known to the controller: never noisy, never delayed.

use super::layout::{EntryKind, ObservationLayout, SENSOR_SIGNALS};
use crate::error::{Error, Result};
use crate::random::{next_u64, rng_from_seed};
use crate::serial::{Reader, Writer};
use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::{Rng, SeedableRng};

/// Longest delay accepted (control steps).
pub const MAX_OBSERVATION_DELAY: usize = 1000;
/// Largest noise standard deviation accepted (in the entry's unit): far beyond any signal, and
/// far below what would overflow the float32 observation.
pub const MAX_OBSERVATION_NOISE: f64 = 1e6;

/// The sensor options of an environment, as given.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SensorOptions {
    /// Standard deviation (the entry's unit) per signal or entry name: a signal of
    /// [`SENSOR_SIGNALS`], `"state"` and `"tire_deflection"` (observation_mode "full") apply to
    /// every such entry, an entry's own name to it alone (and decides over its signal's).
    pub noise: Vec<(String, f64)>,
    /// Delay of the measured entries (control steps).
    pub delay: usize,
}

/// The signal group an entry belongs to, as `observation_noise` names it (a sensor entry is its
/// signal's name plus the corner's suffix; `stroke_velocity` is tried before `stroke`, the
/// order of [`SENSOR_SIGNALS`]).
fn group_of(layout: &ObservationLayout, index: usize) -> &'static str {
    let entry = &layout.entries[index];
    match entry.kind {
        EntryKind::Sensor => SENSOR_SIGNALS
            .iter()
            .map(|(signal, _, _)| *signal)
            .find(|signal| entry.name.starts_with(signal))
            .unwrap_or("sensor"),
        EntryKind::Damping => "damping",
        EntryKind::State => "state",
        EntryKind::TyreDeflection => "tire_deflection",
        // The memory is what the preview saw: the same sensor's noise.
        EntryKind::Preview | EntryKind::Memory => "preview",
    }
}

/// The share of its group's noise standard deviation entry `index` takes: a remembered road
/// height is the mean of the preview's looks at that point, one per preview sample that passed
/// over it (independent deviates, so 1 / sqrt(samples)); a memory without preview is the front
/// wheel's one look; every other entry takes its group's.
fn group_share(layout: &ObservationLayout, index: usize) -> f64 {
    if layout.entries[index].kind == EntryKind::Memory && layout.preview_samples > 0 {
        1.0 / (layout.preview_samples as f64).sqrt()
    } else {
        1.0
    }
}

impl SensorOptions {
    /// Check the options against the observation `layout` and resolve them: the noise standard
    /// deviation of every entry.
    pub fn noise_per_entry(&self, layout: &ObservationLayout) -> Result<Vec<f64>> {
        if self.delay > MAX_OBSERVATION_DELAY {
            return Err(Error::invalid(
                "observation_delay",
                format!(
                    "must be between 0 and {MAX_OBSERVATION_DELAY} control steps, got {}",
                    self.delay
                ),
            ));
        }
        let groups: Vec<&str> = (0..layout.len()).map(|i| group_of(layout, i)).collect();
        let mut std = vec![0.0; layout.len()];
        let mut by_entry = vec![false; layout.len()];
        for (name, value) in &self.noise {
            if !(value.is_finite() && (0.0..=MAX_OBSERVATION_NOISE).contains(value)) {
                return Err(Error::invalid(
                    "observation_noise",
                    format!(
                        "the standard deviation of '{name}' must be a finite number between 0 and {MAX_OBSERVATION_NOISE:e}, got {value}"
                    ),
                ));
            }
            let index = layout.index_of(name);
            if name == "damping" || index.is_some_and(|i| groups[i] == "damping") {
                return Err(Error::invalid(
                    "observation_noise",
                    "the damping entries are the damper's own state, known to the controller: they take no noise",
                ));
            }
            if let Some(i) = index {
                std[i] = *value;
                by_entry[i] = true;
                continue;
            }
            let matching: Vec<usize> = (0..layout.len()).filter(|i| groups[*i] == name).collect();
            if matching.is_empty() {
                let mut known: Vec<&str> = Vec::new();
                for g in &groups {
                    if *g != "damping" && !known.contains(g) {
                        known.push(g);
                    }
                }
                let known: Vec<String> = known.iter().map(|g| format!("'{g}'")).collect();
                return Err(Error::invalid(
                    "observation_noise",
                    format!(
                        "unknown signal '{name}': give one of {} (every corner) or an entry of observation_names",
                        known.join(", ")
                    ),
                ));
            }
            for i in matching {
                if !by_entry[i] {
                    std[i] = *value * group_share(layout, i);
                }
            }
        }
        Ok(std)
    }
}

/// The resolved sensor model shared by every sub-environment.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Sensing {
    /// Noise standard deviation per observation entry.
    noise_std: Vec<f64>,
    /// The entries with noise.
    noisy: Vec<usize>,
    /// Delay (control steps).
    delay: usize,
    /// The runs of consecutive measured entries (delayed; the damper's own state is not), as
    /// index ranges: the delay copies each run at once.
    measured: Vec<std::ops::Range<usize>>,
}

impl Sensing {
    pub(super) fn new(options: &SensorOptions, layout: &ObservationLayout) -> Result<Self> {
        let noise_std = options.noise_per_entry(layout)?;
        Ok(Self {
            noisy: (0..noise_std.len())
                .filter(|i| noise_std[*i] > 0.0)
                .collect(),
            noise_std,
            delay: options.delay,
            measured: measured_runs(layout),
        })
    }

    /// The generator's words a control step's noise takes (two deviates each).
    #[inline(always)]
    pub(super) fn noise_words(&self) -> usize {
        self.noisy.len().div_ceil(2)
    }

    /// Whether the sensors are ideal (nothing to do).
    #[inline(always)]
    pub(super) fn is_ideal(&self) -> bool {
        self.noisy.is_empty() && self.delay == 0
    }
}

/// The runs of consecutive entries of `layout` that are measurements (every kind but the
/// damping entries).
fn measured_runs(layout: &ObservationLayout) -> Vec<std::ops::Range<usize>> {
    let mut runs: Vec<std::ops::Range<usize>> = Vec::new();
    for (i, entry) in layout.entries.iter().enumerate() {
        if entry.kind == EntryKind::Damping {
            continue;
        }
        match runs.last_mut() {
            Some(run) if run.end == i => run.end = i + 1,
            _ => runs.push(i..i + 1),
        }
    }
    runs
}

/// One cache line of measurements (64 bytes). A sub-environment's history takes whole lines
/// of its own, so that no cache line holds histories that two threads write at every control
/// step (measured with the histories packed together: one thread spent five times as long
/// in the delay as the other; in lines of their own, 1.4 times).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(64))]
struct Line([f32; LINE]);

/// The measurements in a [`Line`].
const LINE: usize = 16;

/// Append one row of measurements `row` to `history`, in whole lines (the last one padded with
/// zeros).
fn push_row(history: &mut Vec<Line>, row: &[f32]) {
    for values in row.chunks(LINE) {
        let mut line = Line::default();
        line.0[..values.len()].copy_from_slice(values);
        history.push(line);
    }
}

/// One sub-environment's sensors: the noise generator and the last `delay` measurements.
///
/// The noise comes from SplitMix64 (Steele, Lea and Flood 2014; rand_xoshiro's), seeded per
/// episode from the ChaCha8 stream of the episode's road key: it draws a 64-bit word in about
/// 0.5 ns where ChaCha8 takes 3 ns. Each word makes two deviates ([`normal_pair`]), and a
/// chunk draws its lanes' at once ([`draw_noise`]). Its one word of state is saved with the
/// snapshot.
#[derive(Clone, Debug)]
pub(super) struct SensorState {
    rng: SplitMix64,
    /// `delay` rows of measurements, the oldest (taken `delay` control steps ago) at `oldest`;
    /// each row starts a line, and takes `dim.div_ceil(LINE)` lines for `dim` entries.
    history: Vec<Line>,
    oldest: usize,
}

/// ln 2, and sqrt 2.
const LN_2: f64 = std::f64::consts::LN_2;
const SQRT_2: f64 = std::f64::consts::SQRT_2;

/// The natural logarithm of `x`, a normal number in (0, 1] (within 1e-9): x = m 2^e with m in
/// [sqrt(1/2), sqrt(2)), ln m = 2 artanh(s) with s = (m - 1) / (m + 1), |s| < 0.172, by its
/// series to s^9 (fdlibm's reduction). Branch-free, so that a loop over lanes vectorises.
/// (The deviates' error stays far below the float32 observation's resolution, 6e-8 relative.)
#[inline(always)]
fn ln_unit(x: f64) -> f64 {
    const MANTISSA: u64 = (1 << 52) - 1;
    let bits = x.to_bits();
    let mantissa = f64::from_bits((bits & MANTISSA) | 1.0f64.to_bits());
    let exponent = ((bits >> 52) as i64 - 1023) as f64;
    let high = mantissa > SQRT_2;
    let m = if high { 0.5 * mantissa } else { mantissa };
    let exponent = exponent + if high { 1.0 } else { 0.0 };
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let series = 1.0 + s2 * (1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0))));
    exponent * LN_2 + 2.0 * s * series
}

/// cos and sin of `angle`, |angle| <= pi/4 (within 2e-9), by their Taylor series to the 10th
/// and 9th power. (The deviates' error stays far below the float32 observation's resolution.)
#[inline(always)]
fn cos_sin_octant(angle: f64) -> (f64, f64) {
    let a2 = angle * angle;
    let cos = 1.0
        - a2 * (1.0 / 2.0)
            * (1.0
                - a2 * (1.0 / 12.0)
                    * (1.0
                        - a2 * (1.0 / 30.0)
                            * (1.0 - a2 * (1.0 / 56.0) * (1.0 - a2 * (1.0 / 90.0)))));
    let sin = angle
        * (1.0
            - a2 * (1.0 / 6.0)
                * (1.0
                    - a2 * (1.0 / 20.0) * (1.0 - a2 * (1.0 / 42.0) * (1.0 - a2 * (1.0 / 72.0)))));
    (cos, sin)
}

/// Two independent standard normal deviates from 64 random bits, by the Box-Muller transform
/// (G. E. P. Box and M. E. Muller, "A note on the generation of random normal deviates", Annals
/// of Mathematical Statistics 29, 610-611, 1958): the radius sqrt(-2 ln u) from the high 32
/// bits (u in (0, 1] in steps of 2^-32, so |z| <= 6.66; a normal deviate lies beyond with
/// probability 3e-11), the angle, uniform on the circle, from the low 32 (a quadrant from two
/// bits, then an angle within +-pi/4 of its axis from the other 30).
///
/// Only IEEE additions, multiplications, divisions and square roots and bit operations, and no
/// branch: a loop over lanes vectorises, and every lane width gives the same numbers.
#[inline(always)]
pub fn normal_pair(bits: u64) -> (f64, f64) {
    let high = (bits >> 32) as f64;
    let radius = (-2.0 * ln_unit((high + 1.0) * (1.0 / 4_294_967_296.0))).sqrt();
    let quadrant = (bits >> 30) & 3;
    let within = ((bits & ((1 << 30) - 1)) as f64 + 0.5) * (1.0 / 1_073_741_824.0) - 0.5;
    let (cos, sin) = cos_sin_octant(within * std::f64::consts::FRAC_PI_2);
    // Turned by `quadrant` quarter turns: (cos, sin), (-sin, cos), (-cos, -sin), (sin, -cos).
    let odd = quadrant & 1 == 1;
    let (first, second) = if odd { (sin, cos) } else { (cos, sin) };
    let sign = 1u64 << 63;
    let first_sign = if (quadrant == 1) | (quadrant == 2) {
        sign
    } else {
        0
    };
    let second_sign = if quadrant >= 2 { sign } else { 0 };
    (
        f64::from_bits((radius * first).to_bits() ^ first_sign),
        f64::from_bits((radius * second).to_bits() ^ second_sign),
    )
}

/// Draw one control step's measurement noise of `N` sub-environments at once, from their
/// generators `generators`: for each, [`Sensing::noise_words`] words, each two standard normal
/// deviates ([`normal_pair`]), the j-th noisy entry's of lane `lane` into
/// `noise[j * N + lane]`. Every lane's numbers are the ones it would draw alone; the loop over
/// lanes vectorises.
#[inline(always)]
pub(super) fn draw_noise<const N: usize>(
    sensing: &Sensing,
    generators: &mut [SplitMix64; N],
    noise: &mut Vec<f64>,
) {
    let words = sensing.noise_words();
    noise.resize(2 * words * N, 0.0);
    for word in 0..words {
        let (first, second) = noise[2 * word * N..2 * (word + 1) * N].split_at_mut(N);
        for lane in 0..N {
            let (a, b) = normal_pair(generators[lane].next_u64());
            first[lane] = a;
            second[lane] = b;
        }
    }
}

/// The noise generator's seed from the episode's road key (a stream of its own).
const NOISE_STREAM: u64 = 0x6e6f_6973_655f_7331;

/// The noise generator of the episode whose road key is `road_key`.
fn noise_rng(road_key: u64) -> SplitMix64 {
    SplitMix64::seed_from_u64(next_u64(&mut rng_from_seed(road_key ^ NOISE_STREAM)))
}

impl Default for SensorState {
    fn default() -> Self {
        Self {
            rng: noise_rng(0),
            history: Vec::new(),
            oldest: 0,
        }
    }
}

impl SensorState {
    /// Start an episode whose road key is `road_key`.
    pub(super) fn begin_episode(&mut self, road_key: u64) {
        self.rng = noise_rng(road_key);
    }

    /// The noise generator (see [`draw_noise`]).
    pub(super) fn generator(&mut self) -> &mut SplitMix64 {
        &mut self.rng
    }

    /// Add one control step's noise to `row`, drawn from this sub-environment's generator
    /// alone, and take the measurement ([`Self::measure`]).
    pub(super) fn measure_alone(&mut self, sensing: &Sensing, row: &mut [f32], fresh: bool) {
        if sensing.is_ideal() {
            return;
        }
        let mut generator = [self.rng.clone()];
        let mut noise = Vec::new();
        draw_noise(sensing, &mut generator, &mut noise);
        [self.rng] = generator;
        self.measure(sensing, row, fresh, |j| noise[j]);
    }

    /// Turn the true observation in `row` into what the agent sees: add the measurement noise
    /// drawn by [`draw_noise`] (`deviate(j)`: the j-th noisy entry's standard normal deviate),
    /// record the measurement, and put the one `delay` steps old in
    /// the measured entries. `fresh`: the first observation of an episode (it fills the
    /// history).
    #[inline]
    pub(super) fn measure(
        &mut self,
        sensing: &Sensing,
        row: &mut [f32],
        fresh: bool,
        deviate: impl Fn(usize) -> f64,
    ) {
        if sensing.is_ideal() {
            return;
        }
        for (j, &i) in sensing.noisy.iter().enumerate() {
            row[i] = (row[i] as f64 + sensing.noise_std[i] * deviate(j)) as f32;
        }
        if sensing.delay == 0 {
            return;
        }
        let rows = sensing.delay;
        let row_lines = row.len().div_ceil(LINE);
        if fresh || self.history.len() != rows * row_lines {
            // The first measurement of the episode stands for the `delay` before it.
            self.history.clear();
            for _ in 0..rows {
                push_row(&mut self.history, row);
            }
            self.oldest = 0;
            return;
        }
        // The oldest measurement goes to the agent and the new one takes its place: one swap
        // of the measured entries.
        let oldest = &mut self.history[self.oldest * row_lines..(self.oldest + 1) * row_lines];
        for run in &sensing.measured {
            for i in run.clone() {
                std::mem::swap(&mut row[i], &mut oldest[i / LINE].0[i % LINE]);
            }
        }
        self.oldest = if self.oldest + 1 == rows {
            0
        } else {
            self.oldest + 1
        };
    }

    /// Save the generator's position and the history (nothing with ideal sensors).
    pub(super) fn save(&self, sensing: &Sensing, w: &mut Writer) {
        if sensing.is_ideal() {
            return;
        }
        w.u64(u64::from_le_bytes(self.rng.state()));
        w.u64(self.oldest as u64);
        let dim = sensing.noise_std.len();
        let row_lines = dim.div_ceil(LINE);
        let values: Vec<f64> = self
            .history
            .chunks(row_lines.max(1))
            .flat_map(|lines| lines.iter().flat_map(|line| line.0).take(dim))
            .map(f64::from)
            .collect();
        w.f64s(&values);
    }

    /// Restore [`SensorState::save`].
    pub(super) fn load(&mut self, sensing: &Sensing, r: &mut Reader<'_>) -> Result<()> {
        if sensing.is_ideal() {
            return Ok(());
        }
        self.rng = SplitMix64::from_seed(r.u64()?.to_le_bytes());
        self.oldest = r.u64()? as usize;
        let values = r.f64s()?;
        let rows = sensing.delay;
        let dim = sensing.noise_std.len();
        // Without a delay there is no history; with one, it is empty only before the first
        // measurement.
        let consistent = if rows == 0 {
            self.oldest == 0 && values.is_empty()
        } else {
            self.oldest < rows && (values.is_empty() || values.len() == rows * dim)
        };
        if !consistent {
            return Err(Error::invalid(
                "state",
                "saved sensor history is inconsistent",
            ));
        }
        self.history.clear();
        for row in values.chunks(dim.max(1)) {
            let row: Vec<f32> = row.iter().map(|v| *v as f32).collect();
            push_row(&mut self.history, &row);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::LANES;
    use super::*;

    #[test]
    fn the_logarithm_sine_and_cosine_are_within_2e_9() {
        let mut worst: f64 = 0.0;
        let mut x = 2f64.powi(-32);
        while x <= 1.0 {
            worst = worst.max((ln_unit(x) - x.ln()).abs());
            x *= 1.000_013;
        }
        for x in [
            1.0,
            SQRT_2 / 2.0,
            0.5 * SQRT_2 - 1e-16,
            0.75,
            2f64.powi(-32),
        ] {
            worst = worst.max((ln_unit(x) - x.ln()).abs());
        }
        assert!(worst < 1e-9, "ln: {worst}");
        let mut worst: f64 = 0.0;
        for k in -100_000..=100_000 {
            let angle = k as f64 / 100_000.0 * std::f64::consts::FRAC_PI_4;
            let (cos, sin) = cos_sin_octant(angle);
            worst = worst.max((cos - angle.cos()).abs().max((sin - angle.sin()).abs()));
        }
        assert!(worst < 2e-9, "cos, sin: {worst}");
    }

    /// 2 million deviates: their moments, tail probabilities and the independence of a pair's
    /// two deviates are those of the standard normal distribution, within 5 standard errors.
    #[test]
    fn the_deviates_are_standard_normal() {
        let mut rng = SplitMix64::seed_from_u64(7);
        let pairs = 1_000_000;
        let mut values = Vec::with_capacity(2 * pairs);
        let mut product = 0.0;
        for _ in 0..pairs {
            let (a, b) = normal_pair(rng.next_u64());
            product += a * b;
            values.extend([a, b]);
        }
        let n = values.len() as f64;
        let moment = |p: i32| values.iter().map(|v| v.powi(p)).sum::<f64>() / n;
        let share = |f: &dyn Fn(f64) -> bool| values.iter().filter(|v| f(**v)).count() as f64 / n;
        let standard_error = 1.0 / n.sqrt();
        assert!(moment(1).abs() < 5.0 * standard_error, "mean {}", moment(1));
        assert!((moment(2) - 1.0).abs() < 5.0 * 2f64.sqrt() * standard_error);
        assert!(moment(3).abs() < 5.0 * 15f64.sqrt() * standard_error);
        assert!((moment(4) - 3.0).abs() < 5.0 * 96f64.sqrt() * standard_error);
        assert!((product / pairs as f64).abs() < 5.0 / (pairs as f64).sqrt());
        // P(z < -2), P(z < 1), P(|z| < 0.5), P(z > 3) of the standard normal distribution.
        for (probability, event) in [
            (
                0.022_750_131_948_179,
                &(|v: f64| v < -2.0) as &dyn Fn(f64) -> bool,
            ),
            (0.841_344_746_068_543, &|v: f64| v < 1.0),
            (0.382_924_922_548_026, &|v: f64| v.abs() < 0.5),
            (0.001_349_898_031_630, &|v: f64| v > 3.0),
        ] {
            let error = (probability * (1.0 - probability) / n).sqrt();
            let measured = share(event);
            assert!(
                (measured - probability).abs() < 5.0 * error,
                "{measured} against {probability}"
            );
        }
        assert!(values.iter().all(|v| v.is_finite() && v.abs() <= 6.67));
    }

    /// A saved history that does not fit the delay is refused: without a delay there is none,
    /// with one it holds `delay` rows and its oldest row is one of them.
    #[test]
    fn an_inconsistent_saved_history_is_refused() {
        let sensing = |delay| Sensing {
            noise_std: vec![1.0; 3],
            noisy: vec![0],
            delay,
            measured: Vec::new(),
        };
        let saved = |oldest: u64, history: &[f64]| {
            let mut w = Writer::default();
            w.u64(1);
            w.u64(oldest);
            w.f64s(history);
            w.bytes
        };
        let load = |delay, bytes: Vec<u8>| {
            SensorState::default().load(&sensing(delay), &mut Reader::new(&bytes))
        };
        assert!(load(0, saved(0, &[])).is_ok());
        assert!(load(0, saved(7, &[])).is_err());
        assert!(load(0, saved(0, &[1.0, 2.0])).is_err());
        assert!(load(2, saved(1, &[0.0; 6])).is_ok());
        assert!(load(2, saved(0, &[])).is_ok());
        assert!(load(2, saved(2, &[0.0; 6])).is_err());
        assert!(load(2, saved(0, &[0.0; 9])).is_err());
    }

    /// With rows longer than a cache line (the full car's 24 entries, the last four the damping
    /// ones), each measured entry comes back `delay` control steps later, the damping entries at
    /// once, and a history saved at any step loads back to the same bytes and goes on the same.
    #[test]
    fn rows_longer_than_a_line_are_delayed_and_saved_whole() {
        let dim = 24;
        let delay = 3;
        let sensing = Sensing {
            noise_std: vec![0.0; dim],
            noisy: Vec::new(),
            delay,
            measured: std::iter::once(0..20).collect(),
        };
        let truth =
            |step: usize| -> Vec<f32> { (0..dim).map(|i| (100 * step + i) as f32).collect() };
        let mut state = SensorState::default();
        for step in 0..10 {
            let mut row = truth(step);
            state.measure(&sensing, &mut row, step == 0, |_| 0.0);
            let taken = truth(step.saturating_sub(delay));
            for i in 0..dim {
                let want = if i < 20 { taken[i] } else { truth(step)[i] };
                assert_eq!(row[i], want, "step {step}, entry {i}");
            }
            let mut saved = Writer::default();
            state.save(&sensing, &mut saved);
            let mut loaded = SensorState::default();
            loaded
                .load(&sensing, &mut Reader::new(&saved.bytes))
                .unwrap();
            let mut again = Writer::default();
            loaded.save(&sensing, &mut again);
            assert_eq!(saved.bytes, again.bytes);
            state = loaded;
        }
    }

    #[test]
    fn the_lanes_draw_what_each_would_draw_alone() {
        let sensing = Sensing {
            noise_std: vec![1.0; 5],
            noisy: (0..5).collect(),
            delay: 0,
            measured: Vec::new(),
        };
        let seeds: [u64; LANES] = std::array::from_fn(|lane| 100 + lane as u64);
        let mut together = seeds.map(SplitMix64::seed_from_u64);
        let mut noise = Vec::new();
        for _ in 0..3 {
            draw_noise(&sensing, &mut together, &mut noise);
        }
        for lane in 0..LANES {
            let mut alone = [SplitMix64::seed_from_u64(seeds[lane])];
            let mut own = Vec::new();
            for _ in 0..3 {
                draw_noise(&sensing, &mut alone, &mut own);
            }
            assert_eq!(alone[0], together[lane]);
            for j in 0..5 {
                assert_eq!(own[j].to_bits(), noise[j * LANES + lane].to_bits());
            }
        }
    }
}
