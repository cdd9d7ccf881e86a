//! The layout of an observation: every entry's name, unit, bounds and kind, read by the
//! observation spaces, the baseline policies, the documentation and the Python layer alike.

use crate::error::{Error, Result};
use crate::vehicle::ModelKind;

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
}

impl EntryKind {
    /// Its name in the API.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sensor => "sensor",
            Self::Damping => "damping",
            Self::State => "state",
            Self::TyreDeflection => "tyre_deflection",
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
}

impl ObservationLayout {
    /// The layout of `model`'s observations in `mode`: per damper the [`SENSOR_SIGNALS`], then
    /// each damper's normalised damping, then (full) the state and the tyre deflections.
    pub fn of(model: ModelKind, mode: ObservationMode) -> Self {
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
        Self { entries }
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
