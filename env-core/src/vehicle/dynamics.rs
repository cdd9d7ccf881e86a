//! Equations of motion of the quarter car and the half car, written once for both.
//!
//! The quarter car (thesis eqs 2.4-2.6) is the one-wheel case of the half car (eqs 2.17-2.22)
//! without the pitch degree of freedom. [`Vehicle<W, S>`] holds the precomputed constants of a
//! model with `W` wheels and a state of length `S`; see [`super::quarter_car`] and
//! [`super::half_car`] for the two instantiations and their state layouts. The state holds the
//! body motions first (heave, then pitch: value and rate each), then each wheel's displacement
//! and velocity.
//!
//! Conventions: displacements are measured from static equilibrium, positive upward. The body
//! mount of wheel `w` is at `x1 + lever[w] * theta`, with `lever = [-d_a, +d_b]` for the half
//! car (front mount at `x1 - d_a*theta`, rear at `x1 + d_b*theta`, thesis eqs 4.10-4.13) and no
//! pitch term for the quarter car. The stroke (suspension deflection) is
//! `mount - x2`, positive in extension.

use super::{DamperModel, ModelKind, MrDamper, VehicleParams};
use crate::error::{Error, Result};
use crate::real::Real;

/// The stroke velocity (m/s) at which a constant command matches the constant coefficient a
/// passive law wants ([`Vehicle::constant_command_for`]): about what a damper sees on rough
/// roads.
pub const PASSIVE_REFERENCE_STROKE_VELOCITY: f64 = 0.5;

/// Options of the physical model beyond the thesis' linear one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelOptions {
    /// If true the tyre cannot pull: the total contact force (static load + k_t*(road - x2)) is
    /// floored at zero. If false the tyre is the thesis' linear spring.
    pub tire_liftoff: bool,
    /// Suspension travel limit (rattle space) each side of static equilibrium (m). Used by the
    /// metrics and, if `bump_stop_stiffness > 0`, by the bump stops. `f64::INFINITY` for none.
    pub travel_limit: f64,
    /// Stiffness of the bump stop engaged beyond `travel_limit` (N/m); 0 disables it.
    pub bump_stop_stiffness: f64,
    /// The damper.
    pub damper: DamperModel,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            tire_liftoff: true,
            travel_limit: 0.1,
            bump_stop_stiffness: 0.0,
            damper: DamperModel::Linear,
        }
    }
}

impl ModelOptions {
    /// The damper's compression coefficient over its rebound one (1 but for the asymmetric
    /// damper; see [`DamperModel::Asymmetric`]).
    #[inline(always)]
    pub fn compression_ratio(&self) -> f64 {
        self.damper.compression_ratio()
    }

    /// The MR damper, if the damper is one.
    #[inline(always)]
    pub fn mr(&self) -> Option<&MrDamper> {
        self.damper.mr()
    }

    /// The range of damper `w`'s command on a vehicle with `params`: [c_min, c_max] (N*s/m),
    /// or [0, voltage_max] (V) for the MR damper.
    pub fn command_range(&self, params: &VehicleParams, w: usize) -> (f64, f64) {
        match self.mr() {
            Some(mr) => (0.0, mr.voltage_max),
            None => {
                let axle = params.axle_of_wheel(w);
                (axle.c_min, axle.c_max)
            }
        }
    }

    /// The thesis' linear model: no tyre lift-off, no bump stop.
    pub fn linear() -> Self {
        Self {
            tire_liftoff: false,
            ..Self::default()
        }
    }

    /// Check the options.
    pub fn validate(&self) -> Result<()> {
        if !(self.travel_limit > 0.0) {
            return Err(Error::invalid(
                "travel_limit",
                format!("must be > 0 (m), got {}", self.travel_limit),
            ));
        }
        if !(self.bump_stop_stiffness.is_finite() && self.bump_stop_stiffness >= 0.0) {
            return Err(Error::invalid(
                "bump_stop_stiffness",
                format!(
                    "must be a finite number >= 0 (N/m), got {}",
                    self.bump_stop_stiffness
                ),
            ));
        }
        self.damper.validate()?;
        if self.bump_stop_stiffness > 0.0 && !self.travel_limit.is_finite() {
            return Err(Error::invalid(
                "travel_limit",
                "must be finite when a bump stop is enabled",
            ));
        }
        Ok(())
    }
}

/// Kinematic signals at one suspension, from the state alone (no forces needed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics<T, const W: usize> {
    /// Absolute vertical velocity of the body at each mount, V_abs (m/s), eqs 4.10-4.11.
    pub body_velocity: [T; W],
    /// Stroke velocity, V_rel = mount velocity - wheel velocity (m/s), eqs 4.12-4.13.
    pub stroke_velocity: [T; W],
    /// Stroke (suspension deflection), D_rel = mount - x2 (m), eqs 4.32-4.33.
    pub stroke: [T; W],
    /// Absolute vertical wheel velocity x2_dot (m/s).
    pub wheel_velocity: [T; W],
    /// Wheel displacement x2 (m).
    pub wheel_displacement: [T; W],
}

/// The kinematic signals at one suspension (the entries of [`Kinematics`] for one wheel).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WheelKinematics<T> {
    /// Absolute vertical velocity of the body at the mount, V_abs (m/s).
    pub body_velocity: T,
    /// Stroke velocity V_rel (m/s).
    pub stroke_velocity: T,
    /// Stroke D_rel (m).
    pub stroke: T,
    /// Absolute vertical wheel velocity x2_dot (m/s).
    pub wheel_velocity: T,
    /// Wheel displacement x2 (m).
    pub wheel_displacement: T,
}

/// Everything one evaluation of the equations of motion yields besides the state derivative.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outputs<T, const W: usize> {
    /// Kinematic signals at the evaluation point.
    pub kinematics: Kinematics<T, W>,
    /// Body heave acceleration x1_ddot (m/s^2).
    pub heave_acc: T,
    /// Body pitch acceleration theta_ddot (rad/s^2); zero without pitch.
    pub pitch_acc: T,
    /// Body roll acceleration phi_ddot (rad/s^2); zero without roll.
    pub roll_acc: T,
    /// Vertical body acceleration at each mount (m/s^2).
    pub body_acc: [T; W],
    /// Wheel acceleration x2_ddot (m/s^2).
    pub wheel_acc: [T; W],
    /// Damper force F_d = c * V_rel (N), eqs 2.6, 2.21, 2.22; positive in extension.
    pub damper_force: [T; W],
    /// Dynamic tyre force: contact force minus static load (N), positive pushing the wheel up.
    pub tire_force: [T; W],
    /// Bump-stop force (N), positive in extension like the spring force.
    pub bump_stop_force: [T; W],
}

impl<T: Real, const W: usize> Outputs<T, W> {
    /// All zeros.
    pub fn zeroed() -> Self {
        let zero = [T::splat(0.0); W];
        Outputs {
            kinematics: Kinematics {
                body_velocity: zero,
                stroke_velocity: zero,
                stroke: zero,
                wheel_velocity: zero,
                wheel_displacement: zero,
            },
            heave_acc: T::splat(0.0),
            pitch_acc: T::splat(0.0),
            roll_acc: T::splat(0.0),
            body_acc: zero,
            wheel_acc: zero,
            damper_force: zero,
            tire_force: zero,
            bump_stop_force: zero,
        }
    }
}

/// The constants the equations of motion read, as the lane type `T`: one vehicle's splatted
/// over the lanes ([`Vehicle::lane_constants`]), or each lane's own (the engine keeps one set per
/// chunk, so that every sub-environment can drive its own randomised vehicle, see
/// [`super::ParamRanges`]). Units as in [`Vehicle`]'s fields of the same names.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaneConstants<T, const W: usize> {
    /// Signed longitudinal lever arm of each mount from the CG (m).
    pub pitch_lever: [T; W],
    /// Signed lateral lever arm of each mount (m).
    pub roll_lever: [T; W],
    /// Anti-roll bar stiffness felt at each wheel (N/m).
    pub anti_roll_stiffness: [T; W],
    /// Spring stiffness per wheel (N/m).
    pub spring_stiffness: [T; W],
    /// Tyre stiffness per wheel (N/m).
    pub tire_stiffness: [T; W],
    /// Lowest tyre force per wheel (N).
    pub tire_force_floor: [T; W],
    /// 1 / M_u per wheel (1/kg).
    pub inv_unsprung_mass: [T; W],
    /// 1 / M_s (1/kg).
    pub inv_sprung_mass: T,
    /// 1 / I_yy (1/(kg m^2)).
    pub inv_pitch_inertia: T,
    /// 1 / I_xx (1/(kg m^2)).
    pub inv_roll_inertia: T,
    /// Stroke (m, from the static equilibrium) beyond which the bump stop acts in extension:
    /// `travel_limit + static_sag`.
    pub bump_stop_upper: [T; W],
    /// Stroke (m) below which the bump stop acts in compression: `-travel_limit + static_sag`.
    pub bump_stop_lower: [T; W],
    /// Static tyre load per wheel (N), for the metrics.
    pub static_load: [T; W],
    /// 1 / static tyre load per wheel (1/N), for the metrics.
    pub inv_static_load: [T; W],
}

impl<T: Real, const W: usize> LaneConstants<T, W> {
    /// Lane `lane` of every constant set to `vehicle`'s (its [`Vehicle::lane_constants`]).
    pub fn set_lane<const S: usize>(&mut self, lane: usize, vehicle: &Vehicle<W, S>) {
        let v = vehicle.lane_constants::<f64>();
        let per_wheel = [
            (&mut self.pitch_lever, &v.pitch_lever),
            (&mut self.roll_lever, &v.roll_lever),
            (&mut self.anti_roll_stiffness, &v.anti_roll_stiffness),
            (&mut self.spring_stiffness, &v.spring_stiffness),
            (&mut self.tire_stiffness, &v.tire_stiffness),
            (&mut self.tire_force_floor, &v.tire_force_floor),
            (&mut self.inv_unsprung_mass, &v.inv_unsprung_mass),
            (&mut self.bump_stop_upper, &v.bump_stop_upper),
            (&mut self.bump_stop_lower, &v.bump_stop_lower),
            (&mut self.static_load, &v.static_load),
            (&mut self.inv_static_load, &v.inv_static_load),
        ];
        for (lanes, values) in per_wheel {
            for w in 0..W {
                lanes[w].set_lane(lane, values[w]);
            }
        }
        self.inv_sprung_mass.set_lane(lane, v.inv_sprung_mass);
        self.inv_pitch_inertia.set_lane(lane, v.inv_pitch_inertia);
        self.inv_roll_inertia.set_lane(lane, v.inv_roll_inertia);
    }
}

/// Precomputed constants of a model with `W` wheels and state length `S`.
#[derive(Clone, Debug, PartialEq)]
pub struct Vehicle<const W: usize, const S: usize> {
    /// The parameters this was built from.
    pub params: VehicleParams,
    /// Model options.
    pub options: ModelOptions,
    /// Signed longitudinal lever arm of each mount from the CG (m): -d_a front, +d_b rear (the
    /// mount moves by `pitch_lever * theta`); zero without pitch.
    pub pitch_lever: [f64; W],
    /// Signed lateral lever arm of each mount (m): +t/2 left, -t/2 right (the mount moves by
    /// `roll_lever * phi`); zero without roll.
    pub roll_lever: [f64; W],
    /// Anti-roll bar stiffness felt at each wheel (N/m): the wheel's suspension force gains
    /// `k * (stroke - stroke of anti_roll_partner)`; zero without a bar.
    pub anti_roll_stiffness: [f64; W],
    /// The other wheel of each wheel's axle (itself with one wheel per axle).
    pub anti_roll_partner: [usize; W],
    /// Whether any anti-roll bar is fitted.
    pub has_anti_roll: bool,
    /// Spring stiffness k_s per wheel (N/m).
    pub spring_stiffness: [f64; W],
    /// Tyre stiffness k_t per wheel (N/m).
    pub tire_stiffness: [f64; W],
    /// Static tyre load per wheel (N).
    pub static_load: [f64; W],
    /// 1 / static tyre load (1/N).
    pub inv_static_load: [f64; W],
    /// 1 / M_s (1/kg).
    pub inv_sprung_mass: f64,
    /// 1 / I_yy (1/(kg m^2)); zero without pitch.
    pub inv_pitch_inertia: f64,
    /// 1 / I_xx (1/(kg m^2)); zero without roll.
    pub inv_roll_inertia: f64,
    /// 1 / M_u per wheel (1/kg).
    pub inv_unsprung_mass: [f64; W],
    /// Lowest tyre force the road can exert on the wheel (N): -static load with lift-off,
    /// -infinity without.
    pub tire_force_floor: [f64; W],
    /// How much further each suspension is compressed at static equilibrium than the
    /// configuration's car's (m; zero but for a vehicle drawn by `param_ranges`, see
    /// [`super::ParamRanges::vehicle`]): the travel limit and the bump stops stay where the
    /// configuration's car has them, so a laden car has that much less travel in compression.
    pub static_sag: [f64; W],
}

impl<const W: usize, const S: usize> Vehicle<W, S> {
    /// Number of body motions (heave, pitch, roll): the states before the wheels' come in
    /// pairs.
    pub const BODY_MOTIONS: usize = (S - 2 * W) / 2;
    /// Whether this instantiation has the pitch degree of freedom.
    pub const HAS_PITCH: bool = Self::BODY_MOTIONS >= 2;
    /// Whether this instantiation has the roll degree of freedom.
    pub const HAS_ROLL: bool = Self::BODY_MOTIONS >= 3;
    /// Index of the first wheel's displacement in the state vector.
    pub const WHEEL_OFFSET: usize = S - 2 * W;

    /// Build from validated parameters and options.
    pub fn new(params: &VehicleParams, options: ModelOptions) -> Result<Self> {
        let expected = ModelKind::of_shape::<W, S>();
        if params.model != expected {
            return Err(Error::invalid(
                "model",
                format!("parameters describe the {} car", params.model.name()),
            ));
        }
        params.validate()?;
        options.validate()?;
        let loads = params.static_tire_loads();
        let shape = expected.shape();
        let axle = |w: usize| shape.wheel_axle[w];
        let pitch_lever: [f64; W] = std::array::from_fn(|w| match (Self::HAS_PITCH, axle(w)) {
            (false, _) => 0.0,
            (true, 0) => -params.cg_to_front_axle,
            _ => params.cg_to_rear_axle,
        });
        // The other wheel of the axle: wheels come in (left, right) pairs with roll.
        let anti_roll_partner: [usize; W] =
            std::array::from_fn(|w| if Self::HAS_ROLL { w ^ 1 } else { w });
        let roll_lever: [f64; W] = std::array::from_fn(|w| {
            if Self::HAS_ROLL {
                let half_track = 0.5 * params.track_width[axle(w)];
                if w % 2 == 0 { half_track } else { -half_track }
            } else {
                0.0
            }
        });
        let anti_roll_stiffness: [f64; W] = std::array::from_fn(|w| {
            if Self::HAS_ROLL {
                params.anti_roll_stiffness[axle(w)]
            } else {
                0.0
            }
        });
        Ok(Self {
            params: params.clone(),
            options,
            pitch_lever,
            roll_lever,
            has_anti_roll: anti_roll_stiffness.iter().any(|k| *k > 0.0),
            anti_roll_stiffness,
            anti_roll_partner,
            spring_stiffness: std::array::from_fn(|w| params.axle_of_wheel(w).spring_stiffness),
            tire_stiffness: std::array::from_fn(|w| params.axle_of_wheel(w).tire_stiffness),
            static_load: std::array::from_fn(|w| loads[w]),
            inv_static_load: std::array::from_fn(|w| 1.0 / loads[w]),
            inv_sprung_mass: 1.0 / params.sprung_mass,
            inv_pitch_inertia: if Self::HAS_PITCH {
                1.0 / params.pitch_inertia
            } else {
                0.0
            },
            inv_roll_inertia: if Self::HAS_ROLL {
                1.0 / params.roll_inertia
            } else {
                0.0
            },
            inv_unsprung_mass: std::array::from_fn(|w| 1.0 / params.axle_of_wheel(w).unsprung_mass),
            tire_force_floor: std::array::from_fn(|w| {
                if options.tire_liftoff {
                    -loads[w]
                } else {
                    f64::NEG_INFINITY
                }
            }),
            static_sag: [0.0; W],
        })
    }

    /// The pitch angle (rad) of the state `s`; zero without a pitch degree of freedom.
    #[inline(always)]
    pub fn pitch_of<T: Real>(s: &[T; S]) -> T {
        if Self::HAS_PITCH { s[2] } else { T::splat(0.0) }
    }

    /// The roll angle (rad) of the state `s`; zero without a roll degree of freedom.
    #[inline(always)]
    pub fn roll_of<T: Real>(s: &[T; S]) -> T {
        if Self::HAS_ROLL { s[4] } else { T::splat(0.0) }
    }

    /// Kinematic signals of the state `s`.
    #[inline(always)]
    pub fn kinematics<T: Real>(&self, s: &[T; S]) -> Kinematics<T, W> {
        let at: [WheelKinematics<T>; W] = std::array::from_fn(|w| self.wheel_kinematics(s, w));
        Kinematics {
            body_velocity: std::array::from_fn(|w| at[w].body_velocity),
            stroke_velocity: std::array::from_fn(|w| at[w].stroke_velocity),
            stroke: std::array::from_fn(|w| at[w].stroke),
            wheel_velocity: std::array::from_fn(|w| at[w].wheel_velocity),
            wheel_displacement: std::array::from_fn(|w| at[w].wheel_displacement),
        }
    }

    /// This vehicle's constants splatted over the lanes of `T` (for `T = f64` the constants
    /// themselves; after inlining, each is a broadcast where it is used, as before).
    #[inline(always)]
    pub fn lane_constants<T: Real>(&self) -> LaneConstants<T, W> {
        let splat = |values: &[f64; W]| -> [T; W] { std::array::from_fn(|w| T::splat(values[w])) };
        let limit = self.options.travel_limit;
        LaneConstants {
            pitch_lever: splat(&self.pitch_lever),
            roll_lever: splat(&self.roll_lever),
            anti_roll_stiffness: splat(&self.anti_roll_stiffness),
            spring_stiffness: splat(&self.spring_stiffness),
            tire_stiffness: splat(&self.tire_stiffness),
            tire_force_floor: splat(&self.tire_force_floor),
            inv_unsprung_mass: splat(&self.inv_unsprung_mass),
            inv_sprung_mass: T::splat(self.inv_sprung_mass),
            inv_pitch_inertia: T::splat(self.inv_pitch_inertia),
            inv_roll_inertia: T::splat(self.inv_roll_inertia),
            static_load: splat(&self.static_load),
            inv_static_load: splat(&self.inv_static_load),
            bump_stop_upper: std::array::from_fn(|w| T::splat(self.static_sag[w] + limit)),
            bump_stop_lower: std::array::from_fn(|w| T::splat(self.static_sag[w] - limit)),
        }
    }

    /// The strokes (m, from this vehicle's static equilibrium) beyond which suspension `w`'s
    /// bump stops act: (-travel_limit + static_sag, travel_limit + static_sag).
    pub fn bump_stop_strokes(&self, w: usize) -> (f64, f64) {
        let limit = self.options.travel_limit;
        (self.static_sag[w] - limit, self.static_sag[w] + limit)
    }

    /// Kinematic signals at suspension `w` of the state `s` (the per-wheel values of
    /// [`Self::kinematics`]; the equations of motion take them one wheel at a time, so that
    /// they stay in registers).
    #[inline(always)]
    pub fn wheel_kinematics<T: Real>(&self, s: &[T; S], w: usize) -> WheelKinematics<T> {
        Self::wheel_kinematics_of(&self.lane_constants(), s, w)
    }

    /// [`Self::wheel_kinematics`] with the lever arms of `k`.
    #[inline(always)]
    pub fn wheel_kinematics_of<T: Real>(
        k: &LaneConstants<T, W>,
        s: &[T; S],
        w: usize,
    ) -> WheelKinematics<T> {
        let (heave, heave_velocity) = (s[0], s[1]);
        let (mut mount, mut mount_velocity) = if Self::HAS_PITCH {
            // Mount displacement and velocity x1 -/+ d*theta (eqs 4.10-4.11).
            (
                heave + s[2] * k.pitch_lever[w],
                heave_velocity + s[3] * k.pitch_lever[w],
            )
        } else {
            (heave, heave_velocity)
        };
        if Self::HAS_ROLL {
            // ... +/- (t/2) phi (full_car.rs).
            mount += s[4] * k.roll_lever[w];
            mount_velocity += s[5] * k.roll_lever[w];
        }
        let x2 = s[Self::WHEEL_OFFSET + 2 * w];
        let v2 = s[Self::WHEEL_OFFSET + 2 * w + 1];
        WheelKinematics {
            body_velocity: mount_velocity,
            stroke: mount - x2,                   // D_rel, eqs 4.32-4.33
            stroke_velocity: mount_velocity - v2, // V_rel, eqs 4.12-4.13
            wheel_velocity: v2,
            wheel_displacement: x2,
        }
    }

    /// The coefficient (N*s/m) a damper commanded to `c` acts with at stroke velocity
    /// `stroke_velocity` (m/s): `c` in rebound and, for an asymmetric damper, `compression_ratio
    /// * c` in compression (V_rel < 0; at V_rel = 0 the force is zero either way).
    #[inline(always)]
    pub fn damping_in_effect<T: Real>(&self, c: T, stroke_velocity: T) -> T {
        let ratio = self.options.compression_ratio();
        if ratio == 1.0 {
            c
        } else {
            T::select(stroke_velocity.lt(T::splat(0.0)), c * ratio, c)
        }
    }

    /// The asymmetric damper's force (N) at stroke velocity `v` (m/s) when commanded to `c`
    /// (N*s/m): `c * (max(v, 0) + compression_ratio * min(v, 0))`, i.e. `c v` in rebound and
    /// `compression_ratio c v` in compression, written with max/min so that it compiles to two
    /// vector instructions and no blend.
    #[inline(always)]
    pub fn asymmetric_damper_force<T: Real>(&self, c: T, v: T) -> T {
        let zero = T::splat(0.0);
        c * (v.max(zero) + v.min(zero) * self.options.compression_ratio())
    }

    /// The command that makes a damper act with coefficient `c` (N*s/m) at stroke velocity
    /// `stroke_velocity` (m/s): the inverse of [`Self::damping_in_effect`] (`c` itself for the
    /// linear damper and in rebound, `c / compression_ratio` in compression), or for the MR
    /// damper the voltage (V) of [`MrDamper::voltage_for`].
    #[inline(always)]
    pub fn command_for(&self, c: f64, stroke_velocity: f64) -> f64 {
        if let Some(mr) = self.options.mr() {
            return mr.voltage_for(c, stroke_velocity);
        }
        let ratio = self.options.compression_ratio();
        if ratio != 1.0 && stroke_velocity < 0.0 {
            c / ratio
        } else {
            c
        }
    }

    /// The one constant command for a law that wants the constant coefficient `c` (N*s/m),
    /// the passive damper: `c` itself (on the asymmetric damper the rebound coefficient, so it
    /// acts with `compression_ratio * c` in compression, a passive asymmetric damper), and for
    /// the MR damper the voltage of [`MrDamper::voltage_for`] at a stroke velocity of
    /// [`PASSIVE_REFERENCE_STROKE_VELOCITY`] (a passive MR damper is one held at a constant
    /// voltage; commanding the inverse at each measured velocity would be a semi-active law).
    pub fn constant_command_for(&self, c: f64) -> f64 {
        self.command_for(c, PASSIVE_REFERENCE_STROKE_VELOCITY)
    }

    /// The range of damper `w`'s command: [c_min, c_max] (N*s/m), or [0, voltage_max] (V)
    /// for the MR damper.
    pub fn command_range(&self, w: usize) -> (f64, f64) {
        self.options.command_range(&self.params, w)
    }

    /// Whether the damper is asymmetric (`compression_ratio` != 1).
    #[inline(always)]
    pub fn is_asymmetric(&self) -> bool {
        self.options.compression_ratio() != 1.0
    }

    /// Evaluate the equations of motion at state `s` with damping coefficients `c` (N*s/m) and
    /// road heights `road` (m) under each tyre. Returns the state derivative and the outputs.
    #[inline(always)]
    pub fn eval<T: Real>(&self, s: &[T; S], c: &[T; W], road: &[T; W]) -> ([T; S], Outputs<T, W>) {
        let mut out = Outputs::zeroed();
        let ds = self.eval_into(s, c, road, &mut out);
        (ds, out)
    }

    /// [`Self::eval`] writing the outputs into `out` (the engine keeps one and reuses it: a
    /// full car's outputs span kilobytes across the lanes, too much to move by value).
    #[inline(always)]
    pub fn eval_into<T: Real>(
        &self,
        s: &[T; S],
        c: &[T; W],
        road: &[T; W],
        out: &mut Outputs<T, W>,
    ) -> [T; S] {
        self.evaluate_either(s, c, road, Some(out))
    }

    /// [`Self::eval_into`] for the MR damper: its force is `c V_rel + held` (see
    /// [`MrDamper::force_terms`]), with `c` its viscous coefficient and `held` its held force
    /// (N) per damper.
    #[inline(always)]
    pub fn eval_into_hysteretic<T: Real>(
        &self,
        k: &LaneConstants<T, W>,
        s: &[T; S],
        c: &[T; W],
        held: &[T; W],
        road: &[T; W],
        out: &mut Outputs<T, W>,
    ) -> [T; S] {
        self.evaluate::<T, false>(k, s, c, Some(held), road, Some(out))
    }

    /// [`Self::derivative`] for the MR damper (see [`Self::eval_into_hysteretic`]).
    #[inline(always)]
    pub fn derivative_hysteretic<T: Real>(
        &self,
        k: &LaneConstants<T, W>,
        s: &[T; S],
        c: &[T; W],
        held: &[T; W],
        road: &[T; W],
    ) -> [T; S] {
        self.evaluate::<T, false>(k, s, c, Some(held), road, None)
    }

    /// State derivative only.
    #[inline(always)]
    pub fn derivative<T: Real>(&self, s: &[T; S], c: &[T; W], road: &[T; W]) -> [T; S] {
        self.evaluate_either(s, c, road, None)
    }

    /// [`Self::evaluate`] with the damper model decided at run time.
    #[inline(always)]
    fn evaluate_either<T: Real>(
        &self,
        s: &[T; S],
        c: &[T; W],
        road: &[T; W],
        record: Option<&mut Outputs<T, W>>,
    ) -> [T; S] {
        let k = self.lane_constants();
        if self.is_asymmetric() {
            self.evaluate::<T, true>(&k, s, c, None, road, record)
        } else {
            self.evaluate::<T, false>(&k, s, c, None, road, record)
        }
    }

    /// [`Self::eval_into`] with the damper model fixed at compile time (`ASYMMETRIC` must be
    /// [`Self::is_asymmetric`]): the engine's kernel decides once per chunk step, so that its
    /// inner loop carries no branch on it (the linear damper then costs what it always did).
    #[inline(always)]
    pub fn eval_into_with<T: Real, const ASYMMETRIC: bool>(
        &self,
        k: &LaneConstants<T, W>,
        s: &[T; S],
        c: &[T; W],
        road: &[T; W],
        out: &mut Outputs<T, W>,
    ) -> [T; S] {
        debug_assert_eq!(ASYMMETRIC, self.is_asymmetric());
        self.evaluate::<T, ASYMMETRIC>(k, s, c, None, road, Some(out))
    }

    /// [`Self::derivative`] with the damper model fixed at compile time (see
    /// [`Self::eval_into_with`]).
    #[inline(always)]
    pub fn derivative_with<T: Real, const ASYMMETRIC: bool>(
        &self,
        k: &LaneConstants<T, W>,
        s: &[T; S],
        c: &[T; W],
        road: &[T; W],
    ) -> [T; S] {
        debug_assert_eq!(ASYMMETRIC, self.is_asymmetric());
        self.evaluate::<T, ASYMMETRIC>(k, s, c, None, road, None)
    }

    /// The equations of motion, written once: the state derivative, and the outputs into
    /// `record` when given (after inlining, the `None` case computes only the derivative).
    /// `held` is the MR damper's held force (N) per damper, added to `c V_rel`.
    #[inline(always)]
    fn evaluate<T: Real, const ASYMMETRIC: bool>(
        &self,
        k: &LaneConstants<T, W>,
        s: &[T; S],
        c: &[T; W],
        held: Option<&[T; W]>,
        road: &[T; W],
        mut record: Option<&mut Outputs<T, W>>,
    ) -> [T; S] {
        let zero = T::splat(0.0);
        let bump_stop_stiffness = self.options.bump_stop_stiffness;
        let has_bump_stop = bump_stop_stiffness > 0.0;
        let mut heave_force = zero;
        let mut pitch_moment = zero;
        let mut roll_moment = zero;
        let mut wheel_acc = [zero; W];
        for w in 0..W {
            let kin = Self::wheel_kinematics_of(k, s, w);
            let stroke = kin.stroke;
            // F_d = c_d * V_rel (eqs 2.6, 2.21, 2.22), with c_d the rebound or the compression
            // coefficient for an asymmetric damper; plus the held force of the MR damper.
            let damper = if ASYMMETRIC {
                self.asymmetric_damper_force(c[w], kin.stroke_velocity)
            } else if let Some(held) = held {
                c[w] * kin.stroke_velocity + held[w]
            } else {
                c[w] * kin.stroke_velocity
            };
            // Bump stop: a stiff spring acting on the stroke beyond +/- travel_limit (from the
            // configuration's car's static position).
            let bump_stop = if has_bump_stop {
                ((stroke - k.bump_stop_upper[w]).max(zero)
                    + (stroke - k.bump_stop_lower[w]).min(zero))
                    * bump_stop_stiffness
            } else {
                zero
            };
            // Total force the suspension exerts, pushing body and wheel apart when positive:
            // k_s*D_rel + F_d (+ bump stop), the suspension terms of eqs 2.4-2.5 and 2.17-2.20.
            let mut force = stroke * k.spring_stiffness[w] + damper + bump_stop;
            if Self::HAS_ROLL && self.has_anti_roll {
                // Anti-roll bar: its torsion, k_arb times the difference of the axle's strokes.
                let partner = Self::wheel_kinematics_of(k, s, self.anti_roll_partner[w]).stroke;
                force += (stroke - partner) * k.anti_roll_stiffness[w];
            }
            // Tyre: k_t*(x_in - x2) (eqs 2.5, 2.19, 2.20), floored at -static load with lift-off.
            let tire = ((road[w] - kin.wheel_displacement) * k.tire_stiffness[w])
                .max(k.tire_force_floor[w]);
            // M_u x2_ddot = suspension force + tyre force (eqs 2.5, 2.19, 2.20).
            wheel_acc[w] = (force + tire) * k.inv_unsprung_mass[w];
            if let Some(out) = record.as_deref_mut() {
                out.kinematics.body_velocity[w] = kin.body_velocity;
                out.kinematics.stroke_velocity[w] = kin.stroke_velocity;
                out.kinematics.stroke[w] = kin.stroke;
                out.kinematics.wheel_velocity[w] = kin.wheel_velocity;
                out.kinematics.wheel_displacement[w] = kin.wheel_displacement;
                out.damper_force[w] = damper;
                out.tire_force[w] = tire;
                out.bump_stop_force[w] = bump_stop;
            }
            heave_force -= force;
            if Self::HAS_PITCH {
                pitch_moment -= force * k.pitch_lever[w];
            }
            if Self::HAS_ROLL {
                roll_moment -= force * k.roll_lever[w];
            }
        }
        // M_s x1_ddot = -sum of suspension forces (eqs 2.4, 2.17).
        let heave_acc = heave_force * k.inv_sprung_mass;
        // I_yy theta_ddot = d_a*F_f - d_b*F_r (eq 2.18), i.e. -sum(lever * force).
        let pitch_acc = if Self::HAS_PITCH {
            pitch_moment * k.inv_pitch_inertia
        } else {
            zero
        };
        // I_xx phi_ddot = -sum(roll lever * force) (full_car.rs).
        let roll_acc = if Self::HAS_ROLL {
            roll_moment * k.inv_roll_inertia
        } else {
            zero
        };
        if let Some(out) = record {
            for w in 0..W {
                out.body_acc[w] = if Self::HAS_PITCH {
                    heave_acc + pitch_acc * k.pitch_lever[w]
                } else {
                    heave_acc
                };
                if Self::HAS_ROLL {
                    out.body_acc[w] += roll_acc * k.roll_lever[w];
                }
            }
            out.heave_acc = heave_acc;
            out.pitch_acc = pitch_acc;
            out.roll_acc = roll_acc;
            out.wheel_acc = wheel_acc;
        }

        let mut ds = [zero; S];
        ds[0] = s[1];
        ds[1] = heave_acc;
        if Self::HAS_PITCH {
            ds[2] = s[3];
            ds[3] = pitch_acc;
        }
        if Self::HAS_ROLL {
            ds[4] = s[5];
            ds[5] = roll_acc;
        }
        for w in 0..W {
            ds[Self::WHEEL_OFFSET + 2 * w] = s[Self::WHEEL_OFFSET + 2 * w + 1];
            ds[Self::WHEEL_OFFSET + 2 * w + 1] = wheel_acc[w];
        }
        ds
    }

    /// State at static equilibrium on a road whose heights under the tyres are `road` (m),
    /// everything at rest. With one or two wheels: wheels on the road, springs at their static
    /// length (the mounts at the road heights). The full car cannot put four mounts on a warped
    /// road: per axle, the mean of its wheels' roads sets heave and pitch as for the half car
    /// (springs at static length on average), and the half-difference sets the roll, balancing
    /// the roll moments of the axles' springs in series with their tyres (the anti-roll bar
    /// stiffening the suspension's share); each wheel then sits where its spring and tyre
    /// forces balance. On equal left and right roads this is the half car's equilibrium
    /// exactly, with zero roll.
    pub fn equilibrium_on<T: Real>(&self, road: &[T; W]) -> [T; S] {
        let zero = T::splat(0.0);
        let mut s = [zero; S];
        if Self::HAS_ROLL {
            let mean = |a: usize| (road[2 * a] + road[2 * a + 1]) * 0.5;
            let half_difference = |a: usize| (road[2 * a] - road[2 * a + 1]) * 0.5;
            // Heave and pitch: the half car's, on the axles' mean roads.
            let span = self.pitch_lever[2] - self.pitch_lever[0];
            let theta = (mean(1) - mean(0)) * (1.0 / span);
            s[2] = theta;
            s[0] = mean(0) - theta * self.pitch_lever[0];
            // Roll: sum over the axles of t_a k_a ((t_a/2) phi - d_a) = 0, where d_a is the
            // half-difference of the roads and k_a the series stiffness of the axle's
            // suspension (spring plus twice the bar) and tyre.
            let stiffness = |a: usize| {
                let w = 2 * a;
                let suspension = self.spring_stiffness[w] + 2.0 * self.anti_roll_stiffness[w];
                let tyre = self.tire_stiffness[w];
                (suspension, suspension * tyre / (suspension + tyre))
            };
            let lever = |a: usize| self.roll_lever[2 * a];
            let (mut numerator, mut denominator) = (zero, 0.0);
            for a in 0..2 {
                let (_, series) = stiffness(a);
                numerator += half_difference(a) * (lever(a) * series);
                denominator += lever(a) * lever(a) * series;
            }
            let phi = numerator * (1.0 / denominator);
            s[4] = phi;
            for a in 0..2 {
                let (suspension, _) = stiffness(a);
                let tyre = self.tire_stiffness[2 * a];
                // The wheels' half-difference, where the spring balances the tyre.
                let mount_half_difference = phi * lever(a);
                let wheel_half_difference = (mount_half_difference * suspension
                    + half_difference(a) * tyre)
                    * (1.0 / (suspension + tyre));
                s[Self::WHEEL_OFFSET + 4 * a] = mean(a) + wheel_half_difference;
                s[Self::WHEEL_OFFSET + 4 * a + 2] = mean(a) - wheel_half_difference;
            }
            return s;
        }
        if Self::HAS_PITCH {
            // Mounts at the road heights: x1 + lever*theta = road.
            let span = self.pitch_lever[1] - self.pitch_lever[0];
            let theta = (road[1] - road[0]) * (1.0 / span);
            s[2] = theta;
            s[0] = road[0] - theta * self.pitch_lever[0];
        } else {
            s[0] = road[0];
        }
        for w in 0..W {
            s[Self::WHEEL_OFFSET + 2 * w] = road[w];
        }
        s
    }

    /// Total mechanical energy (J) of state `s` over road heights `road`: kinetic energy plus
    /// the potential energy of springs, tyres (linear) and bump stops. Gravity cancels against
    /// the static preload because displacements are measured from equilibrium.
    pub fn energy(&self, s: &[f64; S], road: &[f64; W]) -> f64 {
        let kin = self.kinematics(s);
        let p = &self.params;
        let mut e = 0.5 * p.sprung_mass * s[1] * s[1];
        if Self::HAS_PITCH {
            e += 0.5 * p.pitch_inertia * s[3] * s[3];
        }
        if Self::HAS_ROLL {
            e += 0.5 * p.roll_inertia * s[5] * s[5];
            // Each bar once: (k/2) (stroke_left - stroke_right)^2.
            for w in (0..W).step_by(2) {
                let twist = kin.stroke[w] - kin.stroke[self.anti_roll_partner[w]];
                e += 0.5 * self.anti_roll_stiffness[w] * twist * twist;
            }
        }
        for w in 0..W {
            let limit = self.options.travel_limit;
            let stroke = kin.stroke[w];
            let excess = (stroke - limit).max(0.0) + (stroke + limit).min(0.0);
            let tire = kin.wheel_displacement[w] - road[w];
            e += 0.5
                * p.axle_of_wheel(w).unsprung_mass
                * kin.wheel_velocity[w]
                * kin.wheel_velocity[w]
                + 0.5 * self.spring_stiffness[w] * stroke * stroke
                + 0.5 * self.options.bump_stop_stiffness * excess * excess
                + 0.5 * self.tire_stiffness[w] * tire * tire;
        }
        e
    }
}

#[cfg(test)]
mod damper_model_tests {
    use super::*;
    use crate::vehicle::half_car::HalfCar;

    /// The asymmetric damper: the commanded coefficient in rebound, the ratio of it in
    /// compression, never a force that feeds energy in; the linear one F = c V_rel; the
    /// policies' inverse gives back the coefficient wanted.
    #[test]
    fn the_damper_force_follows_the_model_and_only_dissipates() {
        let p = VehicleParams::thesis_half();
        for ratio in [1.0, 0.5, 0.3] {
            let options = ModelOptions {
                damper: DamperModel::Asymmetric {
                    compression_ratio: ratio,
                },
                ..ModelOptions::default()
            };
            let car = HalfCar::new(&p, options).unwrap();
            for k in 0..200 {
                let phase = k as f64 * 0.173;
                // Body and wheel velocities of either sign: strokes extending and compressing.
                let s = [
                    0.01,
                    phase.sin(),
                    0.0,
                    0.2 * phase.cos(),
                    0.0,
                    (1.3 * phase).cos(),
                    0.0,
                    -(0.7 * phase).sin(),
                ];
                let c = [1500.0, 900.0];
                let (_, out) = car.eval(&s, &c, &[0.0, 0.0]);
                for w in 0..2 {
                    let v = out.kinematics.stroke_velocity[w];
                    let f = out.damper_force[w];
                    let expected = if v < 0.0 { ratio * c[w] * v } else { c[w] * v };
                    assert!(
                        (f - expected).abs() <= 1e-12 * expected.abs(),
                        "ratio {ratio} v {v}"
                    );
                    assert!(f * v >= 0.0);
                    let command = car.command_for(c[w], v);
                    assert!((car.damping_in_effect(command, v) - c[w]).abs() <= 1e-12 * c[w]);
                }
            }
        }
        let bad = ModelOptions {
            damper: DamperModel::Asymmetric {
                compression_ratio: 0.0,
            },
            ..ModelOptions::default()
        };
        assert_eq!(bad.validate().unwrap_err().name, "compression_ratio");
    }
}

#[cfg(test)]
pub(crate) mod testing {
    //! Open-loop runs for the model tests.
    use super::Vehicle;
    use crate::integrate::{StageTime, rk4_step};

    /// Integrate from `initial` with constant damping `c` under the road `road(t)` (m).
    /// Returns the state at every step, including the initial one.
    pub fn run_from<const W: usize, const S: usize>(
        car: &Vehicle<W, S>,
        initial: [f64; S],
        c: [f64; W],
        dt: f64,
        duration: f64,
        road: impl Fn(f64) -> [f64; W],
    ) -> Vec<[f64; S]> {
        let n = (duration / dt).round() as usize;
        let mut s = initial;
        let mut states = vec![s];
        for k in 0..n {
            let t = k as f64 * dt;
            let k1 = car.derivative(&s, &c, &road(t));
            s = rk4_step(&s, &k1, dt, |x, stage| {
                let tt = match stage {
                    StageTime::Mid => t + 0.5 * dt,
                    StageTime::End => t + dt,
                };
                car.derivative(x, &c, &road(tt))
            });
            states.push(s);
        }
        states
    }

    /// Integrate from rest at equilibrium.
    pub fn run_constant_damping<const W: usize, const S: usize>(
        car: &Vehicle<W, S>,
        c: [f64; W],
        dt: f64,
        duration: f64,
        road: impl Fn(f64) -> [f64; W],
    ) -> Vec<[f64; S]> {
        run_from(car, [0.0; S], c, dt, duration, road)
    }

    /// Amplitude of the component at `omega` of state entry `index` over the last `window`
    /// seconds (a whole number of periods), by projection on sin and cos.
    pub fn fitted_amplitude<const S: usize>(
        states: &[[f64; S]],
        index: usize,
        dt: f64,
        omega: f64,
        window: f64,
    ) -> f64 {
        let n = (window / dt).round() as usize;
        let start = states.len() - 1 - n;
        let (mut a, mut b) = (0.0, 0.0);
        for k in start..start + n {
            let t = k as f64 * dt;
            a += states[k][index] * (omega * t).sin();
            b += states[k][index] * (omega * t).cos();
        }
        2.0 * (a * a + b * b).sqrt() / n as f64
    }
}

impl<const W: usize, const S: usize> Vehicle<W, S> {
    /// The state matrix A of the model linearised at `around` with damping `c` and the road
    /// held at zero: ds/dt = A (s - around) + ds/dt(around). Obtained from [`Vehicle::derivative`]
    /// itself (exactly, since the model is piecewise linear), so it never disagrees with it.
    pub fn state_matrix(&self, around: &[f64; S], c: &[f64; W]) -> nalgebra::DMatrix<f64> {
        let h = 1e-7;
        let road = [0.0; W];
        let base = self.derivative(around, c, &road);
        let mut a = nalgebra::DMatrix::zeros(S, S);
        for j in 0..S {
            let mut s = *around;
            s[j] += h;
            let d = self.derivative(&s, c, &road);
            for i in 0..S {
                a[(i, j)] = (d[i] - base[i]) / h;
            }
        }
        a
    }

    /// Largest RK4 step (s) that is stable for every mode of the model, with the dampers at
    /// either end of their range and, if enabled, the bump stops engaged. Beyond it the
    /// integration blows up; the stiffest mode is the wheel hop on the tyre.
    pub fn max_stable_dt(&self) -> f64 {
        let mut c_min: [f64; W] = std::array::from_fn(|w| self.params.axle_of_wheel(w).c_min);
        let mut c_max: [f64; W] = std::array::from_fn(|w| self.params.axle_of_wheel(w).c_max);
        if let Some(mr) = self.options.mr() {
            // The MR damper: after yield its viscous coefficient, before yield (where the
            // hysteresis is a stiff spring) about c0 + c1, which the integrator sees only a step
            // late (the hysteretic states are held over each step): its stiffest mode.
            let viscous = |u: f64| mr.force_terms(&mr.field(u), 0.0, 0.0, 0.0).0;
            let pre_yield = |u: f64| {
                let field = mr.field(u);
                field.c0 + field.c1
            };
            c_min = [viscous(0.0); W];
            c_max = [pre_yield(mr.voltage_max); W];
        }
        let mut points = vec![[0.0; S]];
        if self.options.bump_stop_stiffness > 0.0 {
            // Every stroke beyond the travel limit: the wheels pushed up into the bump stops.
            let mut s = [0.0; S];
            for w in 0..W {
                s[Self::WHEEL_OFFSET + 2 * w] = 2.0 * self.options.travel_limit;
            }
            points.push(s);
        }
        let mut limit = f64::INFINITY;
        for point in &points {
            for c in [&c_min, &c_max] {
                let a = self.state_matrix(point, c);
                // Absurd (if positive) parameters, e.g. a sprung mass of 1e-320 kg, overflow the
                // matrix; and the Schur iteration is bounded, lest it never converge.
                if !a.iter().all(|x| x.is_finite()) {
                    return 0.0;
                }
                let Some(eigenvalues) = eigenvalues(a) else {
                    return 0.0;
                };
                for lambda in eigenvalues.iter() {
                    limit = limit.min(rk4_stable_step(lambda.re, lambda.im));
                }
            }
        }
        limit
    }

    /// Check that `dt` (named `name`) is a stable RK4 step for this vehicle.
    pub fn check_step(&self, name: &str, dt: f64) -> Result<()> {
        crate::error::require_positive(name, dt)?;
        let limit = self.max_stable_dt();
        if limit == 0.0 {
            return Err(Error::invalid(
                name,
                "no step is stable: the parameters make the model numerically degenerate (check the masses and stiffnesses)",
            ));
        }
        if dt >= limit {
            return Err(Error::invalid(
                name,
                format!(
                    "{dt} s is too large for this vehicle: RK4 is unstable for its stiffest mode beyond {limit:.3e} s \
                     (the largest stable step); use a smaller step"
                ),
            ));
        }
        Ok(())
    }
}

/// The eigenvalues of `a` by its real Schur form (the iteration bounded, lest it never
/// converge). Where that does not converge (an undamped car has A = [[0, I], [-K, 0]], whose
/// zero diagonal the shifted QR iteration can cycle on), by the Schur form of `a + sigma I`,
/// whose eigenvalues are `a`'s plus sigma, with sigma a real shift of the matrix's scale that
/// breaks the symmetry. None if neither converges.
fn eigenvalues(a: nalgebra::DMatrix<f64>) -> Option<nalgebra::DVector<nalgebra::Complex<f64>>> {
    let schur = |m: nalgebra::DMatrix<f64>| {
        nalgebra::linalg::Schur::try_new(m, f64::EPSILON, 10_000).map(|s| s.complex_eigenvalues())
    };
    if let Some(values) = schur(a.clone()) {
        return Some(values);
    }
    let n = a.nrows();
    let sigma = 0.1 * a.norm() / (n as f64).sqrt();
    let shifted = a + nalgebra::DMatrix::identity(n, n) * sigma;
    schur(shifted).map(|values| values.map(|v| v - sigma))
}

/// Largest h with |R(lambda h)| <= 1 along the ray from 0 (RK4), for eigenvalue re + i im.
fn rk4_stable_step(re: f64, im: f64) -> f64 {
    let magnitude = (re * re + im * im).sqrt();
    if magnitude == 0.0 {
        return f64::INFINITY;
    }
    if re > 0.0 {
        // An unstable mode of the physics itself: no step makes it decay.
        return f64::INFINITY;
    }
    let stable = |h: f64| crate::integrate::rk4_amplification(re * h, im * h) <= 1.0 + 1e-12;
    // The stability region spans at most |z| < 3 along any ray; scan then bisect.
    let mut hi = 3.0 / magnitude;
    let mut lo = 0.0;
    let steps = 300;
    for k in 1..=steps {
        let h = hi * k as f64 / steps as f64;
        if !stable(h) {
            hi = h;
            lo = hi * (k - 1) as f64 / k as f64;
            break;
        }
        lo = h;
    }
    if lo == hi {
        return hi;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if stable(mid) { lo = mid } else { hi = mid }
    }
    lo
}

#[cfg(test)]
mod stiffness_tests {
    use super::ModelOptions;
    use crate::vehicle::VehicleParams;
    use crate::vehicle::half_car::HalfCar;
    use crate::vehicle::quarter_car::QuarterCar;

    #[test]
    fn default_vehicles_allow_millisecond_steps_and_reject_huge_ones() {
        let half = HalfCar::new(&VehicleParams::thesis_half(), ModelOptions::default()).unwrap();
        let limit = half.max_stable_dt();
        // Wheel hop about 70 rad/s with strong damping: the limit is a few tens of ms.
        assert!(limit > 5e-3 && limit < 5e-2, "{limit}");
        assert!(half.check_step("physics_dt", 1e-3).is_ok());
        let err = half.check_step("physics_dt", 0.1).unwrap_err();
        assert_eq!(err.name, "physics_dt");
        assert!(err.message.contains("largest stable step"));
        // A stiff bump stop lowers the limit.
        let stiff = ModelOptions {
            bump_stop_stiffness: 5e6,
            travel_limit: 0.08,
            ..ModelOptions::default()
        };
        let quarter = QuarterCar::new(&VehicleParams::thesis_quarter(), stiff).unwrap();
        let soft =
            QuarterCar::new(&VehicleParams::thesis_quarter(), ModelOptions::default()).unwrap();
        assert!(quarter.max_stable_dt() < 0.5 * soft.max_stable_dt());
    }

    /// Found by hypothesis: undamped (c_min = c_max = 0) with its bump stops engaged, the Schur
    /// iteration did not converge, and the nominal car was refused as "numerically degenerate".
    #[test]
    fn an_undamped_car_on_its_bump_stops_has_a_limit() {
        let mut p = VehicleParams::thesis_half();
        for axle in &mut p.axles {
            (axle.c_min, axle.c_max) = (0.0, 0.0);
        }
        let options = ModelOptions {
            bump_stop_stiffness: 1e5,
            travel_limit: 0.25,
            ..ModelOptions::default()
        };
        let car = HalfCar::new(&p, options).unwrap();
        let limit = car.max_stable_dt();
        // Undamped: the limit is RK4's on the imaginary axis, 2 sqrt(2) / the wheel hop's
        // frequency (about 70 rad/s on the tyre, a little more with the bump stop).
        assert!(limit > 1e-2 && limit < 4.1e-2, "{limit}");
        car.check_step("physics_dt", 1e-3).unwrap();
    }

    #[test]
    fn absurd_parameters_are_rejected_not_looped_on() {
        // Found by fuzzing: a subnormal sprung mass made the eigenvalue iteration spin forever.
        let mut p = VehicleParams::thesis_quarter();
        p.sprung_mass = 5e-320;
        let car = QuarterCar::new(&p, ModelOptions::default()).unwrap();
        assert_eq!(car.max_stable_dt(), 0.0);
        assert_eq!(
            car.check_step("physics_dt", 1e-3).unwrap_err().name,
            "physics_dt"
        );
    }

    #[test]
    fn the_limit_is_sharp() {
        // Stepping just below the limit stays bounded; just above it grows.
        use crate::integrate::rk4_step;
        let car =
            QuarterCar::new(&VehicleParams::thesis_quarter(), ModelOptions::linear()).unwrap();
        let limit = car.max_stable_dt();
        let grows = |dt: f64, c: [f64; 1]| {
            let mut s = [0.0, 0.0, 0.01, 0.0];
            for _ in 0..20_000 {
                let k1 = car.derivative(&s, &c, &[0.0]);
                s = rk4_step(&s, &k1, dt, |x, _| car.derivative(x, &c, &[0.0]));
            }
            // NaN (overflow) counts as growth.
            !(s[2].abs() <= 0.01)
        };
        let (c_min, c_max) = ([car.params.axles[0].c_min], [car.params.axles[0].c_max]);
        assert!(!grows(0.97 * limit, c_min) && !grows(0.97 * limit, c_max));
        assert!(grows(1.03 * limit, c_min) || grows(1.03 * limit, c_max));
    }
}
