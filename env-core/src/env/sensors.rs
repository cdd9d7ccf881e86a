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

use rand_distr::{Distribution, StandardNormal};

use super::layout::{EntryKind, ObservationLayout, SENSOR_SIGNALS};
use crate::error::{Error, Result};
use crate::random::{next_u64, rng_from_seed};
use crate::serial::{Reader, Writer};
use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::SeedableRng;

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
                    std[i] = *value;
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

/// One sub-environment's sensors: the noise generator and the last `delay + 1` measurements.
///
/// The noise comes from SplitMix64 (Steele, Lea and Flood 2014; rand_xoshiro's), seeded per
/// episode from the ChaCha8 stream of the episode's road key: it draws a 64-bit word in about
/// 0.5 ns where ChaCha8 takes 3 ns, and ten draws per control step were a third of the cost of
/// the sensors' noise at N = 1024. Its one word of state is saved with the snapshot.
#[derive(Clone, Debug)]
pub(super) struct SensorState {
    rng: SplitMix64,
    /// `delay + 1` rows of measurements, the newest at `newest`.
    history: Vec<f32>,
    newest: usize,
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
            newest: 0,
        }
    }
}

impl SensorState {
    /// Start an episode whose road key is `road_key`.
    pub(super) fn begin_episode(&mut self, road_key: u64) {
        self.rng = noise_rng(road_key);
    }

    /// Turn the true observation in `row` into what the agent sees: add the measurement noise,
    /// record the measurement, and put the one `delay` steps old in the measured entries.
    /// `fresh`: the first observation of an episode (it fills the history).
    #[inline]
    pub(super) fn measure(&mut self, sensing: &Sensing, row: &mut [f32], fresh: bool) {
        if sensing.is_ideal() {
            return;
        }
        for &i in &sensing.noisy {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            row[i] = (row[i] as f64 + sensing.noise_std[i] * z) as f32;
        }
        if sensing.delay == 0 {
            return;
        }
        let dim = row.len();
        let rows = sensing.delay + 1;
        if fresh || self.history.len() != rows * dim {
            self.history.clear();
            for _ in 0..rows {
                self.history.extend_from_slice(row);
            }
            self.newest = 0;
        } else {
            self.newest = (self.newest + 1) % rows;
            self.history[self.newest * dim..(self.newest + 1) * dim].copy_from_slice(row);
        }
        let oldest = (self.newest + 1) % rows;
        let old = &self.history[oldest * dim..(oldest + 1) * dim];
        for run in &sensing.measured {
            row[run.clone()].copy_from_slice(&old[run.clone()]);
        }
    }

    /// Save the generator's position and the history (nothing with ideal sensors).
    pub(super) fn save(&self, sensing: &Sensing, w: &mut Writer) {
        if sensing.is_ideal() {
            return;
        }
        w.u64(u64::from_le_bytes(self.rng.state()));
        w.u64(self.newest as u64);
        w.f64s(&self.history.iter().map(|v| *v as f64).collect::<Vec<_>>());
    }

    /// Restore [`SensorState::save`].
    pub(super) fn load(&mut self, sensing: &Sensing, r: &mut Reader<'_>) -> Result<()> {
        if sensing.is_ideal() {
            return Ok(());
        }
        self.rng = SplitMix64::from_seed(r.u64()?.to_le_bytes());
        self.newest = r.u64()? as usize;
        self.history = r.f64s()?.into_iter().map(|v| v as f32).collect();
        let rows = sensing.delay + 1;
        let full = rows * sensing.noise_std.len();
        let fits = self.history.is_empty() || self.history.len() == full;
        if sensing.delay > 0 && (self.newest >= rows || !fits) {
            return Err(Error::invalid(
                "state",
                "saved sensor history is inconsistent",
            ));
        }
        Ok(())
    }
}
