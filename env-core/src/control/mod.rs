//! Semi-active control laws: each one a function of the signals measured at a damper,
//! returning the damping coefficient to command (N*s/m), always within [c_min, c_max].
//!
//! The same definitions serve `simulate()` (evaluated at every integration step), the baseline
//! policies of the environments (evaluated once per control step over a whole batch), and the
//! tests. Sign conventions: the stroke velocity `V_rel` is positive in extension, the damper
//! force `F_d = c * V_rel` pushes body and wheel apart, so the force on the body is `-F_d`.

pub mod design;
mod laws;
pub mod lqg;
pub mod lqr;
pub mod network;
pub mod policy;

pub use laws::{LAWS, Law, LawFamily, LawKind, LawNeeds, LawParameter, LawSpec, law_spec};

/// Signals measured at one damper (from the observation, or from the state in `simulate()`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DamperSignals<T> {
    /// Absolute body velocity at the mount, V_abs (m/s), eqs 4.10-4.11.
    pub body_velocity: T,
    /// Stroke velocity V_rel (m/s), eqs 4.12-4.13.
    pub stroke_velocity: T,
    /// Stroke (suspension deflection) D_rel (m), eqs 4.32-4.33.
    pub stroke: T,
    /// Absolute wheel velocity x2_dot (m/s).
    pub wheel_velocity: T,
    /// Vertical body acceleration at the mount (m/s^2), as an accelerometer reads it.
    pub body_acceleration: T,
}

/// Constants of one damper and its suspension that the laws need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DamperConstants {
    /// Lowest coefficient (N*s/m).
    pub c_min: f64,
    /// Highest coefficient (N*s/m).
    pub c_max: f64,
    /// Skyhook gain (N*s/m).
    pub c_sky: f64,
    /// Groundhook gain (N*s/m).
    pub c_gnd: f64,
    /// Suspension spring stiffness k_s (N/m), used by the balance laws.
    pub spring_stiffness: f64,
}

impl DamperConstants {
    /// The constants of every damper of a vehicle, front first.
    pub fn of_vehicle(params: &crate::vehicle::VehicleParams) -> Vec<DamperConstants> {
        (0..params.n_wheels())
            .map(|w| params.axle_of_wheel(w))
            .map(|a| DamperConstants {
                c_min: a.c_min,
                c_max: a.c_max,
                c_sky: a.c_sky,
                c_gnd: a.c_gnd,
                spring_stiffness: a.spring_stiffness,
            })
            .collect()
    }
}

/// |V_rel| below this (m/s) counts as zero in the continuous laws, which then command c_min
/// instead of dividing by it.
pub const STROKE_VELOCITY_EPSILON: f64 = 1e-6;

/// The coefficient (N*s/m) within [c_min, c_max] that makes the damper exert the force `force`
/// (N, as F_d = c V_rel) at stroke velocity `stroke_velocity` (m/s) where a damper can, the
/// clipping of every force-demanding semi-active law (Karnopp et al. 1974; the clipped LQR):
/// `force / V_rel` clipped where the force dissipates (`force * V_rel > 0`), else c_min (also
/// where |V_rel| <= [`STROKE_VELOCITY_EPSILON`]).
pub fn dissipative_coefficient(force: f64, stroke_velocity: f64, c_min: f64, c_max: f64) -> f64 {
    if force * stroke_velocity > 0.0 && stroke_velocity.abs() > STROKE_VELOCITY_EPSILON {
        (force / stroke_velocity).clamp(c_min, c_max)
    } else {
        c_min
    }
}

/// A controller of every damper of a vehicle.
#[derive(Clone, Debug, PartialEq)]
pub enum Controller {
    /// The same per-damper law at each damper.
    Law(Law),
    /// The clipped LQR (full-state feedback).
    Lqr(lqr::ClippedLqr),
    /// The clipped preview LQR: `simulate()` adds the feedforward of the road ahead
    /// ([`lqr::ClippedPreviewLqr::feedforward`]); [`Self::damping`] alone is its state feedback.
    PreviewLqr(lqr::ClippedPreviewLqr),
}

impl Controller {
    /// Canonical name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Law(law) => law.name(),
            Self::Lqr(_) => "clipped_lqr",
            Self::PreviewLqr(_) => "clipped_preview_lqr",
        }
    }

    /// Damping commands (N*s/m) for all `W` dampers of `car` from their measured signals;
    /// `state` and `road` (the physical state and the road under the tyres) serve full-state
    /// laws.
    #[inline]
    pub fn damping<const W: usize, const S: usize>(
        &self,
        car: &crate::vehicle::Vehicle<W, S>,
        constants: &[DamperConstants; W],
        signals: &[DamperSignals<f64>; W],
        state: &[f64; S],
        road: &[f64; W],
    ) -> [f64; W] {
        match self {
            Self::Law(law) => std::array::from_fn(|w| law.damping(&constants[w], &signals[w])),
            Self::Lqr(lqr) => lqr.damping(car, constants, state, road),
            Self::PreviewLqr(law) => law.lqr.damping(car, constants, state, road),
        }
    }

    /// Whether it is the passive law (one constant coefficient per damper, whatever the signals):
    /// its command is then constant too ([`crate::vehicle::Vehicle::constant_command_for`]).
    pub fn is_passive(&self) -> bool {
        matches!(self, Self::Law(law) if law.name() == "passive")
    }

    /// Check the controller fits `model`.
    pub fn check_model(&self, model: crate::vehicle::ModelKind) -> crate::Result<()> {
        match self {
            Self::Law(_) => Ok(()),
            Self::Lqr(lqr) => {
                lqr::ClippedLqr::new(lqr.gain.clone(), model.n_wheels(), model.state_len())
                    .map(|_| ())
            }
            Self::PreviewLqr(law) => lqr::ClippedPreviewLqr::new(
                law.lqr.gain.clone(),
                law.preview_gain.clone(),
                model.n_wheels(),
                model.state_len(),
            )
            .map(|_| ()),
        }
    }
}
