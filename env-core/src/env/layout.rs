//! The layout of an observation: every entry's name, unit, bounds and kind, read by the
//! observation spaces, the baseline policies, the documentation and the Python layer alike.

use crate::error::{Error, Result};
use crate::vehicle::{BodyMotion, ModelKind};

/// Longest preview accepted (m ahead of the front axle).
pub const MAX_PREVIEW_DISTANCE: f64 = 100.0;
/// Most preview samples accepted per track.
pub const MAX_PREVIEW_SAMPLES: usize = 1000;

/// Road preview: the road heights ahead of the front axle, as a camera with an inertial
/// reference estimates them (`preview_distance`, `preview_spacing`; off at distance 0), and
/// the road behind it that the preview saw (`preview_memory`): what the rear wheels will meet
/// (the wheelbase preview of Hać and Youn, J. Vib. Acoust. 114 (1992) 84-92).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Preview {
    /// How far ahead of the front axle the last sample is (m); 0: no preview.
    pub distance: f64,
    /// Distance between the samples (m): they are at `spacing`, `2 spacing`, ... ahead (and
    /// behind, for the memory).
    pub spacing: f64,
    /// How far behind the front axle the last remembered sample is (m); 0: no memory.
    pub memory: f64,
}

impl Default for Preview {
    fn default() -> Self {
        Self {
            distance: 0.0,
            spacing: 0.25,
            memory: 0.0,
        }
    }
}

/// Samples at the multiples of `spacing` up to `distance` (0 at distance 0).
fn samples_within(distance: f64, spacing: f64) -> usize {
    if distance <= 0.0 {
        0
    } else {
        (distance / spacing + 1e-9).floor() as usize
    }
}

impl Preview {
    /// Samples per track ahead: the multiples of the spacing up to the distance.
    pub fn samples(&self) -> usize {
        samples_within(self.distance, self.spacing)
    }

    /// Remembered samples per track behind the front axle: the multiples of the spacing up to
    /// the memory.
    pub fn memory_samples(&self) -> usize {
        samples_within(self.memory, self.spacing)
    }

    /// Check the values, naming the keyword.
    pub fn validate(&self) -> Result<()> {
        if !(self.distance.is_finite() && (0.0..=MAX_PREVIEW_DISTANCE).contains(&self.distance)) {
            return Err(Error::invalid(
                "preview_distance",
                format!(
                    "must be between 0 (no preview) and {MAX_PREVIEW_DISTANCE} m ahead of the front axle, got {}",
                    self.distance
                ),
            ));
        }
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return Err(Error::invalid(
                "preview_spacing",
                format!("must be a distance > 0 (m), got {}", self.spacing),
            ));
        }
        if self.distance > 0.0 && !(1..=MAX_PREVIEW_SAMPLES).contains(&self.samples()) {
            return Err(Error::invalid(
                "preview_spacing",
                format!(
                    "gives {} samples over preview_distance={} m: must give 1 to {MAX_PREVIEW_SAMPLES}",
                    self.samples(),
                    self.distance
                ),
            ));
        }
        if !(self.memory.is_finite() && (0.0..=MAX_PREVIEW_DISTANCE).contains(&self.memory)) {
            return Err(Error::invalid(
                "preview_memory",
                format!(
                    "must be between 0 (no memory) and {MAX_PREVIEW_DISTANCE} m behind the front axle, got {}",
                    self.memory
                ),
            ));
        }
        if self.memory > 0.0 && !(1..=MAX_PREVIEW_SAMPLES).contains(&self.memory_samples()) {
            return Err(Error::invalid(
                "preview_spacing",
                format!(
                    "gives {} samples over preview_memory={} m: must give 1 to {MAX_PREVIEW_SAMPLES}",
                    self.memory_samples(),
                    self.memory
                ),
            ));
        }
        Ok(())
    }
}

/// What the observation holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObservationMode {
    /// Per damper: body velocity at the mount, stroke velocity, stroke, wheel velocity, body
    /// acceleration at the mount; then each damper's coefficient normalised to [0, 1].
    Sensors,
    /// The sensors followed by the physical state vector and the tyre deflections.
    Full,
}

impl ObservationMode {
    /// Parse "sensors" / "full".
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "sensors" => Ok(Self::Sensors),
            "full" => Ok(Self::Full),
            other => Err(Error::invalid(
                "observation_mode",
                format!("must be \"sensors\" or \"full\", got {other:?}"),
            )),
        }
    }
}

/// The signals measured at each damper, in observation order: (name, unit, meaning).
pub const SENSOR_SIGNALS: [(&str, &str, &str); 5] = [
    (
        "body_velocity",
        "m/s",
        "absolute vertical velocity of the body at the mount, V_abs (eqs 4.10-4.11)",
    ),
    (
        "stroke_velocity",
        "m/s",
        "stroke velocity V_rel = mount velocity - wheel velocity, positive in extension (eqs 4.12-4.13)",
    ),
    (
        "stroke",
        "m",
        "suspension deflection D_rel = mount - wheel displacement, positive in extension (eqs 4.32-4.33)",
    ),
    (
        "wheel_velocity",
        "m/s",
        "absolute vertical wheel velocity x2_dot",
    ),
    (
        "body_acc",
        "m/s^2",
        "vertical body acceleration at the mount, as an accelerometer reads it",
    ),
];

/// What an observation entry is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EntryKind {
    /// A signal measured at a damper ([`SENSOR_SIGNALS`]).
    Sensor,
    /// The damping coefficient in effect (the rebound one for an asymmetric damper), normalised
    /// to [0, 1] over [c_min, c_max].
    Damping,
    /// An entry of the physical state (`observation_mode="full"`).
    State,
    /// A tyre deflection, wheel displacement - road height (`observation_mode="full"`).
    TyreDeflection,
    /// A previewed road height ahead of the front axle ([`Preview`]).
    Preview,
    /// A remembered road height behind the front axle, as the preview saw it ([`Preview`]).
    Memory,
}

impl EntryKind {
    /// Its name in the API.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sensor => "sensor",
            Self::Damping => "damping",
            Self::State => "state",
            Self::TyreDeflection => "tyre_deflection",
            Self::Preview => "preview",
            Self::Memory => "memory",
        }
    }
}

/// One entry of the observation vector.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservationEntry {
    /// Its name (a signal plus its corner's suffix, or a state name).
    pub name: String,
    /// Its unit.
    pub unit: &'static str,
    /// Lowest value it takes (`-inf` if unbounded).
    pub low: f64,
    /// Highest value it takes (`inf` if unbounded).
    pub high: f64,
    /// What it is.
    pub kind: EntryKind,
    /// The wheel it belongs to, front first, if it belongs to one.
    pub corner: Option<usize>,
    /// What it means.
    pub description: String,
}

/// The observation vector's entries, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservationLayout {
    /// The entries.
    pub entries: Vec<ObservationEntry>,
    /// Preview samples per track ahead of the front axle (0: no preview).
    pub preview_samples: usize,
}

impl ObservationLayout {
    /// The layout of `model`'s observations in `mode`: per damper the [`SENSOR_SIGNALS`], then
    /// each damper's normalised damping, then (full) the state and the tyre deflections, then
    /// the `preview` samples of each track (the left one first), then the remembered ones.
    pub fn of(model: ModelKind, mode: ObservationMode, preview: &Preview) -> Self {
        let shape = model.shape();
        let mut entries = Vec::new();
        let unbounded = |name: String, unit, kind, corner, description: String| ObservationEntry {
            name,
            unit,
            low: f64::NEG_INFINITY,
            high: f64::INFINITY,
            kind,
            corner,
            description,
        };
        for w in 0..shape.wheels {
            for (signal, unit, meaning) in SENSOR_SIGNALS {
                entries.push(unbounded(
                    shape.at_corner(signal, w),
                    unit,
                    EntryKind::Sensor,
                    Some(w),
                    meaning.to_string(),
                ));
            }
        }
        for w in 0..shape.wheels {
            entries.push(ObservationEntry {
                low: 0.0,
                high: 1.0,
                ..unbounded(
                    shape.at_corner("damping", w),
                    "-",
                    EntryKind::Damping,
                    Some(w),
                    "damping coefficient in effect (an asymmetric damper's rebound one), (c - c_min) / (c_max - c_min)"
                        .to_string(),
                )
            });
        }
        if mode == ObservationMode::Full {
            for (name, unit) in shape.state_names.iter().zip(shape.state_units) {
                entries.push(unbounded(
                    name.to_string(),
                    unit,
                    EntryKind::State,
                    None,
                    "physical state entry, from static equilibrium".to_string(),
                ));
            }
            for w in 0..shape.wheels {
                entries.push(unbounded(
                    shape.at_corner("tire_deflection", w),
                    "m",
                    EntryKind::TyreDeflection,
                    Some(w),
                    "tyre deflection: wheel displacement - road height".to_string(),
                ));
            }
        }
        let tracks: &[&str] = if shape.has(BodyMotion::Roll) {
            &["_left", "_right"]
        } else {
            &[""]
        };
        for track in tracks {
            for k in 1..=preview.samples() {
                let ahead = k as f64 * preview.spacing;
                entries.push(unbounded(
                    format!("preview{track}_{k}"),
                    "m",
                    EntryKind::Preview,
                    None,
                    format!(
                        "road height {ahead} m ahead of the front axle{}, relative to the road under the front wheel",
                        if track.is_empty() { String::new() } else { format!(" on the {} track", &track[1..]) }
                    ),
                ));
            }
        }
        for track in tracks {
            for k in 1..=preview.memory_samples() {
                let behind = k as f64 * preview.spacing;
                entries.push(unbounded(
                    format!("memory{track}_{k}"),
                    "m",
                    EntryKind::Memory,
                    None,
                    format!(
                        "road height {behind} m behind the front axle{}, relative to the road under the front wheel, as the preview saw it",
                        if track.is_empty() { String::new() } else { format!(" on the {} track", &track[1..]) }
                    ),
                ));
            }
        }
        Self {
            entries,
            preview_samples: preview.samples(),
        }
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether there are none (never, for a model).
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The entries' names, in order.
    pub fn names(&self) -> Vec<String> {
        self.entries.iter().map(|e| e.name.clone()).collect()
    }

    /// Index of the entry called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.entries.iter().position(|e| e.name == name)
    }
}
