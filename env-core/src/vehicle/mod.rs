//! The vehicle models: what each one is made of (one table, [`MODELS`]), their equations of
//! motion (written once, generic over the number of wheels `W` and the state length `S`), their
//! parameters (thesis Tables 5.1 / 5.2) and the dampers.
//!
//! Adding a model is adding its row to [`MODELS`], its variant to [`ModelKind`] with its arm in
//! [`ModelKind::dispatch`] (the one place that maps a model to its compile-time shape), and its
//! parameter preset.

mod damper;
mod dynamics;
pub mod full_car;
pub mod half_car;
mod mr_damper;
mod params;
pub mod quarter_car;
mod randomise;

pub use damper::{Damper, DamperModel};
#[cfg(test)]
pub(crate) use dynamics::testing;
pub use dynamics::{
    Kinematics, LaneConstants, ModelOptions, Outputs, PASSIVE_REFERENCE_STROKE_VELOCITY, Vehicle,
};
pub use mr_damper::{MrDamper, MrField, MrState, SPENCER_DRIVER_TAU};
pub use params::{AxleParams, GRAVITY, VehicleParams};
pub use randomise::{ParamRanges, RandomParameter};

use crate::error::{Error, Result};

/// A motion of the body as a rigid whole.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyMotion {
    /// Vertical translation of the centre of gravity (state x1, m).
    Heave,
    /// Rotation about the transverse axis, nose down positive with the front mount at
    /// x1 - d_a theta (state theta, rad).
    Pitch,
    /// Rotation about the longitudinal axis, right side down positive: the left mounts at
    /// ... + (t/2) phi, the right ones at ... - (t/2) phi (state phi, rad).
    Roll,
}

impl BodyMotion {
    /// Its name in the API and in metric names ("heave", "pitch", "roll").
    pub fn name(self) -> &'static str {
        match self {
            BodyMotion::Heave => "heave",
            BodyMotion::Pitch => "pitch",
            BodyMotion::Roll => "roll",
        }
    }
}

/// What a model is made of: the facts every layer (engine, laws, metrics, observation layout,
/// Python) reads instead of spelling them out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelShape {
    /// The model.
    pub kind: ModelKind,
    /// Its name in the API ("quarter", "half").
    pub name: &'static str,
    /// Wheels, each with its suspension and controllable damper.
    pub wheels: usize,
    /// Names of the physical state's entries, in order.
    pub state_names: &'static [&'static str],
    /// Their units (m, m/s, rad, rad/s).
    pub state_units: &'static [&'static str],
    /// Suffix of each wheel's (corner's) signals, front first: "_front", ...; "" for a model
    /// with one wheel.
    pub corner_suffixes: &'static [&'static str],
    /// The axle each wheel is on (index into `axle_suffixes`, front first).
    pub wheel_axle: &'static [usize],
    /// Suffix of each axle's parameters ("_front", "_rear"; "" for one axle).
    pub axle_suffixes: &'static [&'static str],
    /// The body parameters the model has (see [`VehicleParams`]).
    pub body_parameters: &'static [&'static str],
    /// The body motions the model has.
    pub body_motions: &'static [BodyMotion],
    /// The preset of its parameters in the thesis.
    pub default_preset: &'static str,
    /// Default reward weights (heave, pitch, roll, tyre, travel), see
    /// [`crate::env::RewardWeights::defaults`].
    pub default_reward_weights: [f64; 5],
    /// One line on what it is.
    pub description: &'static str,
}

impl ModelShape {
    /// Length of the physical state vector.
    pub fn state_len(&self) -> usize {
        self.state_names.len()
    }

    /// Whether the body has `motion`.
    pub fn has(&self, motion: BodyMotion) -> bool {
        self.body_motions.contains(&motion)
    }

    /// `name` of wheel `wheel`: `name` plus the corner's suffix (e.g. "stroke_front").
    pub fn at_corner(&self, name: &str, wheel: usize) -> String {
        format!("{name}{}", self.corner_suffixes[wheel])
    }
}

/// Every model, in [`ModelKind`] order.
pub const MODELS: [ModelShape; 3] = [
    ModelShape {
        kind: ModelKind::Quarter,
        name: "quarter",
        wheels: quarter_car::WHEELS,
        state_names: &quarter_car::STATE_NAMES,
        state_units: &["m", "m/s", "m", "m/s"],
        corner_suffixes: &[""],
        wheel_axle: &[0],
        axle_suffixes: &[""],
        body_parameters: &["sprung_mass"],
        body_motions: &[BodyMotion::Heave],
        default_preset: "thesis_quarter",
        default_reward_weights: [0.6, 0.0, 0.0, 10.0, 8.0],
        description: "the 2-DOF quarter car (thesis section 2.3, Table 5.1): one damper",
    },
    ModelShape {
        kind: ModelKind::Half,
        name: "half",
        wheels: half_car::WHEELS,
        state_names: &half_car::STATE_NAMES,
        state_units: &["m", "m/s", "rad", "rad/s", "m", "m/s", "m", "m/s"],
        corner_suffixes: &["_front", "_rear"],
        wheel_axle: &[0, 1],
        axle_suffixes: &["_front", "_rear"],
        body_parameters: &[
            "sprung_mass",
            "pitch_inertia",
            "cg_to_front_axle",
            "cg_to_rear_axle",
        ],
        body_motions: &[BodyMotion::Heave, BodyMotion::Pitch],
        default_preset: "thesis_half",
        default_reward_weights: [1.0, 0.5, 0.0, 5.0, 4.0],
        description: "the 4-DOF half car in the pitch plane (thesis section 2.5, Table 5.2): front and rear dampers",
    },
    ModelShape {
        kind: ModelKind::Full,
        name: "full",
        wheels: full_car::WHEELS,
        state_names: &full_car::STATE_NAMES,
        state_units: &[
            "m", "m/s", "rad", "rad/s", "rad", "rad/s", "m", "m/s", "m", "m/s", "m", "m/s", "m",
            "m/s",
        ],
        corner_suffixes: &["_front_left", "_front_right", "_rear_left", "_rear_right"],
        wheel_axle: &[0, 0, 1, 1],
        axle_suffixes: &["_front", "_rear"],
        body_parameters: &[
            "sprung_mass",
            "pitch_inertia",
            "roll_inertia",
            "cg_to_front_axle",
            "cg_to_rear_axle",
            "track_width_front",
            "track_width_rear",
            "anti_roll_stiffness_front",
            "anti_roll_stiffness_rear",
        ],
        body_motions: &[BodyMotion::Heave, BodyMotion::Pitch, BodyMotion::Roll],
        default_preset: "thesis_full",
        default_reward_weights: full_car::DEFAULT_REWARD_WEIGHTS,
        description: "the 7-DOF full car (heave, pitch, roll and four wheels; the car the thesis' half car is half of): four dampers, FL, FR, RL, RR",
    },
];

/// Which vehicle model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ModelKind {
    /// 2-DOF quarter car (thesis section 2.3).
    Quarter,
    /// 4-DOF half car in the pitch plane (thesis section 2.5).
    Half,
    /// 7-DOF full car: heave, pitch, roll and four wheels.
    Full,
}

/// Code generic over a model's compile-time shape (`W` wheels, state length `S`), run by
/// [`ModelKind::dispatch`].
pub trait ModelVisitor {
    /// What the visit returns.
    type Output;
    /// Run for the model with `W` wheels and a state of length `S`.
    fn visit<const W: usize, const S: usize>(self) -> Self::Output;
}

impl ModelKind {
    /// Every model.
    pub const ALL: [ModelKind; 3] = [ModelKind::Quarter, ModelKind::Half, ModelKind::Full];

    /// What the model is made of.
    pub fn shape(self) -> &'static ModelShape {
        &MODELS[self as usize]
    }

    /// Run `visitor` with this model's `W` and `S`: the one place that maps a model to them.
    pub fn dispatch<V: ModelVisitor>(self, visitor: V) -> V::Output {
        match self {
            Self::Quarter => visitor.visit::<{ quarter_car::WHEELS }, { quarter_car::STATE }>(),
            Self::Half => visitor.visit::<{ half_car::WHEELS }, { half_car::STATE }>(),
            Self::Full => visitor.visit::<{ full_car::WHEELS }, { full_car::STATE }>(),
        }
    }

    /// The model whose compile-time shape is `W` wheels and a state of length `S`.
    pub fn of_shape<const W: usize, const S: usize>() -> Self {
        struct Same<const W: usize, const S: usize>;
        impl<const W: usize, const S: usize> ModelVisitor for Same<W, S> {
            type Output = bool;
            fn visit<const W2: usize, const S2: usize>(self) -> bool {
                W == W2 && S == S2
            }
        }
        Self::ALL
            .into_iter()
            .find(|kind| kind.dispatch(Same::<W, S>))
            .expect("every instantiated shape is a model's")
    }

    /// Parse a model name ("quarter", "half").
    pub fn parse(name: &str) -> Result<Self> {
        match MODELS.iter().find(|m| m.name == name) {
            Some(shape) => Ok(shape.kind),
            None => Err(Error::invalid(
                "model",
                format!(
                    "must be one of {}, got {name:?}",
                    MODELS
                        .iter()
                        .map(|m| format!("{:?}", m.name))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )),
        }
    }

    /// Number of wheels (= controllable dampers).
    pub fn n_wheels(self) -> usize {
        self.shape().wheels
    }

    /// Length of the physical state vector.
    pub fn state_len(self) -> usize {
        self.shape().state_len()
    }

    /// Canonical name.
    pub fn name(self) -> &'static str {
        self.shape().name
    }

    /// Name of the thesis preset for this model.
    pub fn default_preset(self) -> &'static str {
        self.shape().default_preset
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_agrees_with_the_compile_time_shapes() {
        struct Check(ModelKind);
        impl ModelVisitor for Check {
            type Output = ();
            fn visit<const W: usize, const S: usize>(self) {
                let shape = self.0.shape();
                assert_eq!(shape.kind, self.0);
                assert_eq!((shape.wheels, shape.state_len()), (W, S), "{}", shape.name);
                assert_eq!(shape.corner_suffixes.len(), W);
                assert_eq!(shape.wheel_axle.len(), W);
                assert!(
                    shape
                        .wheel_axle
                        .iter()
                        .all(|a| *a < shape.axle_suffixes.len())
                );
                assert_eq!(shape.state_units.len(), S);
                // Two states per body motion and per wheel.
                assert_eq!(2 * (shape.body_motions.len() + W), S);
                assert_eq!(Vehicle::<W, S>::HAS_PITCH, shape.has(BodyMotion::Pitch));
                assert_eq!(Vehicle::<W, S>::HAS_ROLL, shape.has(BodyMotion::Roll));
                assert_eq!(ModelKind::of_shape::<W, S>(), self.0);
            }
        }
        for (index, kind) in ModelKind::ALL.into_iter().enumerate() {
            assert_eq!(kind as usize, index);
            kind.dispatch(Check(kind));
            assert_eq!(ModelKind::parse(kind.name()).unwrap(), kind);
        }
        assert_eq!(ModelKind::parse("truck").unwrap_err().name, "model");
    }
}
