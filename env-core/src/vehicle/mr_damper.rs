//! The magnetorheological (MR) damper: the modified Bouc-Wen model of Spencer et al. (1997).
//!
//! B. F. Spencer Jr., S. J. Dyke, M. K. Sain and J. D. Carlson, "Phenomenological model for
//! magnetorheological dampers", Journal of Engineering Mechanics 123(3), 230-238, 1997 (a
//! modified Bouc-Wen model is what Zhang et al., cited in the thesis, use on a 7-DOF car). With `x` the damper's extension (here
//! the stroke, positive in extension) and `F` the force it exerts against it (positive in
//! extension, the sign of `F_d = c V_rel`):
//!
//! ```text
//! F  = c1 y' + k1 (x - x0)                                       (force)
//! z' = -gamma |x' - y'| z |z|^(n-1) - beta (x' - y') |z|^n + A (x' - y')   (Bouc-Wen hysteresis)
//! y' = (alpha z + c0 x' + k0 (x - y)) / (c0 + c1)                (internal displacement)
//! alpha = alpha_a + alpha_b u,  c1 = c1a + c1b u,  c0 = c0a + c0b u   (the fluid's field)
//! u' = -eta (u - v)                                              (the coil's current driver)
//! ```
//!
//! with `v` the command voltage (0 to 2.25 V in their tests) and the parameters they identified
//! on their prototype damper ([`MrDamper::spencer_1997`]). Deliberate differences:
//! - The accumulator's preload `k1 x0` is left out (x0 = 0): in the car the static load is
//!   carried by the spring, and displacements are measured from static equilibrium.
//! - The driver's lag `u' = -eta (u - v)` is the environment's `damper_tau` (the first-order lag
//!   every damper model has), by default `1 / eta` for this model.
//! - `force_scale` scales every force parameter (c0, c1, k0, k1, alpha), to size the damper to a
//!   vehicle; 1 is the published damper.
//!
//! Numerical scheme, per physics step of length `h` under the step's mean voltage `u`:
//! - During the RK4 stages the hysteretic states `y`, `z` are held at their values at the start
//!   of the step, so the force is affine in the stroke velocity: `F = c_eff V_rel + F_h`, with
//!   `c_eff = c0 c1 / (c0 + c1)` and `F_h = c1 / (c0 + c1) (alpha z + k0 (x - y)) + k1 x` (the
//!   force equation with y' substituted), `x` the stroke at the start of the step.
//! - After the step, `y` and `z` advance over it with the stroke moving linearly between its
//!   values at the start and the end ([`MrDamper::advance`]): the fluid's relative
//!   displacement over the step by one linearised trapezoidal step of the internal
//!   displacement's equation (the coupling through `alpha z` is stiff, about 1600 1/s before
//!   yield at 2.25 V), then `z` by the exact solution of the Bouc-Wen equation (n = 2,
//!   gamma = beta) over that displacement. The Bouc-Wen equation is stiffer still (its rate
//!   reaches 5e4 1/s at 1 m/s), far beyond what an explicit step of 1 ms can follow; its exact
//!   solution is unconditionally stable and keeps |z| within its saturation. (The scheme
//!   replaced four explicit sub-steps, which were as accurate on Spencer et al.'s test and
//!   cost about half the throughput.)
//! - Before yield the hysteresis is a stiff spring and the damper acts with about c0 + c1,
//!   which the integrator sees one step late: `Vehicle::max_stable_dt` counts that coefficient,
//!   so a damper too strong for the physics step is refused (from `force_scale` 3 on the
//!   default half car at 1 ms).

use crate::error::{Error, Result};
use crate::real::Real;

/// The constants of the modified Bouc-Wen MR damper (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MrDamper {
    /// Viscous coefficient above yield at 0 V (N*s/m), and its growth per volt (N*s/(m*V)).
    pub c0a: f64,
    pub c0b: f64,
    /// Viscous coefficient of the low-velocity roll-off at 0 V (N*s/m), and per volt.
    pub c1a: f64,
    pub c1b: f64,
    /// Stiffness in series with the hysteresis (N/m).
    pub k0: f64,
    /// Accumulator stiffness (N/m).
    pub k1: f64,
    /// Hysteretic force per unit z at 0 V (N/m), and its growth per volt (N/(m*V)).
    pub alpha_a: f64,
    pub alpha_b: f64,
    /// Bouc-Wen shape: gamma = beta (1/m^2) and A (dimensionless), n = 2.
    pub gamma: f64,
    pub a: f64,
    /// The highest command voltage (V).
    pub voltage_max: f64,
    /// The factor every force parameter was scaled by (1: the published damper).
    pub force_scale: f64,
}

/// The voltage-dependent parameters at one voltage: the fluid's field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MrField<T> {
    /// c0 (N*s/m).
    pub c0: T,
    /// c1 (N*s/m).
    pub c1: T,
    /// alpha (N/m).
    pub alpha: T,
    /// 1 / (c0 + c1) (m/(N*s)).
    pub inv_total: T,
}

impl<T: Real> MrField<T> {
    /// Every parameter zero (a placeholder where there is no MR damper).
    pub fn zero() -> Self {
        let zero = T::splat(0.0);
        Self {
            c0: zero,
            c1: zero,
            alpha: zero,
            inv_total: zero,
        }
    }
}

/// The hysteretic state of a model's `W` MR dampers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MrState<T, const W: usize> {
    /// Bouc-Wen hysteresis variable z per damper (m).
    pub hysteresis: [T; W],
    /// Internal displacement y per damper (m), from static equilibrium.
    pub internal_displacement: [T; W],
}

impl<T: Real, const W: usize> MrState<T, W> {
    /// At rest with the strokes `stroke` (m): no hysteresis, the internal spring k0 relaxed.
    pub fn at_rest(stroke: &[T; W]) -> Self {
        Self {
            hysteresis: [T::splat(0.0); W],
            internal_displacement: *stroke,
        }
    }
}

/// Where tanh's [7/6] Pade approximant reaches 1 (and beyond which it exceeds it).
const PADE_ONE: f64 = 4.971_786_858_527_728;

/// The time constant of Spencer et al.'s current driver, 1/eta with eta = 190 1/s (s): the
/// default `damper_tau` of the MR damper.
pub const SPENCER_DRIVER_TAU: f64 = 1.0 / 190.0;

impl MrDamper {
    /// The parameters Spencer et al. (1997) identified on their prototype damper (given there
    /// in N, cm, s and V, here in SI), every force parameter times `force_scale`:
    /// c0a = 21.0 N s/cm, c0b = 3.50 N s/(cm V), k0 = 46.9 N/cm, c1a = 283 N s/cm,
    /// c1b = 2.95 N s/(cm V), k1 = 5.00 N/cm, alpha_a = 140 N/cm, alpha_b = 695 N/(cm V),
    /// gamma = beta = 363 1/cm^2, A = 301, n = 2, eta = 190 1/s, over 0 to 2.25 V.
    pub fn spencer_1997(force_scale: f64) -> Result<Self> {
        if !(force_scale.is_finite() && force_scale > 0.0) {
            return Err(Error::invalid(
                "mr_force_scale",
                format!("must be a finite number > 0, got {force_scale}"),
            ));
        }
        let s = force_scale;
        Ok(Self {
            c0a: 2_100.0 * s,
            c0b: 350.0 * s,
            c1a: 28_300.0 * s,
            c1b: 295.0 * s,
            k0: 4_690.0 * s,
            k1: 500.0 * s,
            alpha_a: 14_000.0 * s,
            alpha_b: 69_500.0 * s,
            gamma: 3.63e6,
            a: 301.0,
            voltage_max: 2.25,
            force_scale,
        })
    }

    /// The saturation of z, sqrt(A / (gamma + beta)) (m).
    #[inline(always)]
    pub fn saturation(&self) -> f64 {
        (self.a / (2.0 * self.gamma)).sqrt()
    }

    /// The voltage-dependent parameters at voltage `u` (V).
    #[inline(always)]
    pub fn field<T: Real>(&self, u: T) -> MrField<T> {
        let c0 = u * self.c0b + self.c0a;
        let c1 = u * self.c1b + self.c1a;
        MrField {
            c0,
            c1,
            alpha: u * self.alpha_b + self.alpha_a,
            inv_total: T::splat(1.0) / (c0 + c1),
        }
    }

    /// The force's terms over a physics step in the field `field` from the state at its
    /// start, with the stroke `stroke` (m) there: the viscous coefficient `c_eff` (N*s/m) and
    /// the held force `F_h` (N), so that `F = c_eff V_rel + F_h` (the force equation with y'
    /// substituted, see the module's documentation).
    #[inline(always)]
    pub fn force_terms<T: Real>(
        &self,
        field: &MrField<T>,
        hysteresis: T,
        internal: T,
        stroke: T,
    ) -> (T, T) {
        let share = field.c1 * field.inv_total;
        let viscous = field.c0 * share;
        let held =
            share * (field.alpha * hysteresis + (stroke - internal) * self.k0) + stroke * self.k1;
        (viscous, held)
    }

    /// The force (N) at voltage `u` (V), stroke `stroke` (m) and stroke velocity `velocity`
    /// (m/s) in the state (`hysteresis`, `internal`).
    #[inline(always)]
    pub fn force<T: Real>(&self, u: T, hysteresis: T, internal: T, stroke: T, velocity: T) -> T {
        let (viscous, held) = self.force_terms(&self.field(u), hysteresis, internal, stroke);
        viscous * velocity + held
    }

    /// Advance the hysteretic state of one damper over a physics step of `dt` seconds in the
    /// field `field`, the stroke moving linearly from `stroke_start` to `stroke_end` (m).
    ///
    /// With the stroke velocity v constant over the step, the fluid's relative displacement s
    /// (the growth of x - y over the step) obeys one autonomous equation, from the internal
    /// displacement's: s' = p(s) = (c1 v - alpha z(s) - k0 (r0 + s)) / (c0 + c1), with r0 the
    /// x - y at the start and z(s) the Bouc-Wen solution along s. It is stiff:
    /// p'(s) = -(k0 + alpha dz/ds) / (c0 + c1), about -1600 1/s before yield at 2.25 V. One
    /// linearised trapezoidal step (the linearly implicit midpoint rule: second order and
    /// A-stable) gives the step's relative displacement, ds = p h / (1 - p'(s) h / 2) with p
    /// and dz/ds at the start; z then follows the exact solution over ds
    /// ([`Self::hysteresis_after`]), and y moves by v h - ds.
    #[inline(always)]
    pub fn advance<T: Real>(
        &self,
        field: &MrField<T>,
        hysteresis: &mut T,
        internal: &mut T,
        stroke_start: T,
        stroke_end: T,
        dt: f64,
    ) {
        let MrField { c0, c1, alpha, .. } = *field;
        let zero = T::splat(0.0);
        let travel = stroke_end - stroke_start;
        let velocity = travel * (1.0 / dt);
        let z = *hysteresis;
        let y = *internal;
        // p = x' - y' = pull / (c0 + c1), pull = c1 x' - alpha z - k0 (x - y).
        let pull = c1 * velocity - alpha * z - (stroke_start - y) * self.k0;
        // dz/ds: A - 2 gamma z^2 towards saturation (z ds >= 0), A away from it.
        let towards = (z * pull).ge(zero);
        let slope = T::select(
            towards,
            z * z * (-2.0 * self.gamma) + self.a,
            T::splat(self.a),
        );
        // ds = p h / (1 - p'(s) h / 2), both terms times c0 + c1.
        let ds = pull * dt / ((slope * alpha + self.k0) * (0.5 * dt) + c1 + c0);
        *hysteresis = self.hysteresis_after(z, ds);
        *internal = y + travel - ds;
    }

    /// z after a relative displacement `ds` (m) from `z`: the exact solution of the Bouc-Wen
    /// equation with n = 2 and gamma = beta, dz/ds = A - gamma z|z| sgn(ds) - beta z^2. Moving
    /// away from saturation (z ds < 0) it is dz/ds = A, a straight line, until z crosses zero;
    /// towards it (z ds >= 0), dz/ds = A - 2 gamma z^2, whose solution is
    /// z = z_s tanh(artanh(z0 / z_s) + sqrt(2 gamma A) s), here by tanh's addition theorem,
    /// tanh(a + b) = (tanh a + tanh b) / (1 + tanh a tanh b), with tanh b = P(b) / Q(b) its
    /// [7/6] Pade approximant for b up to where that reaches 1 (b = 4.9718), and 1 beyond:
    /// within 1e-4 of tanh everywhere, and one division in all.
    #[inline(always)]
    fn hysteresis_after<T: Real>(&self, z: T, ds: T) -> T {
        let zero = T::splat(0.0);
        let saturation = self.saturation();
        // Mirror so that the motion is in +s: w = sgn(ds) z, distance d = |ds|.
        let negative = ds.lt(zero);
        let w = T::select(negative, -z, z);
        let d = ds.abs();
        // The straight part, while w < 0.
        let to_zero = (-w).max(zero) * (1.0 / self.a);
        let straight = d.min(to_zero);
        let w = w + straight * self.a;
        let rest = d - straight;
        // The saturating part, over the rest.
        let x = (rest * (2.0 * self.gamma * self.a).sqrt()).min(T::splat(PADE_ONE));
        let x2 = x * x;
        let p = x * (((x2 + 378.0) * x2 + 17_325.0) * x2 + 135_135.0);
        let q = ((x2 * 28.0 + 3_150.0) * x2 + 62_370.0) * x2 + 135_135.0;
        // r = (r0 + p/q) / (1 + r0 p/q) = (r0 q + p) / (q + r0 p).
        let r0 = w * (1.0 / saturation);
        let r = (r0 * q + p) / (r0 * p + q);
        let w = r * saturation;
        T::select(negative, -w, w)
    }

    /// The adjoint of the voltage `u` (V) given the adjoints `bar` of the field's c0, c1 and
    /// alpha at it (each affine in `u`; `bar.inv_total` is not read: [`Self::force_terms_vjp`]
    /// carries 1 / (c0 + c1) into c0's and c1's adjoints, and [`Self::advance_vjp`] reads
    /// c0 + c1 itself).
    pub fn field_vjp(&self, bar: &MrField<f64>) -> f64 {
        bar.c0 * self.c0b + bar.c1 * self.c1b + bar.alpha * self.alpha_b
    }

    /// The vector-Jacobian product of [`Self::force_terms`] (for `T = f64`): given the adjoints
    /// of the viscous coefficient and of the held force, adds to `field_bar` the adjoints of c0,
    /// c1 and alpha, and returns those of the hysteresis, the internal displacement and the
    /// stroke.
    #[allow(clippy::too_many_arguments)]
    pub fn force_terms_vjp(
        &self,
        field: &MrField<f64>,
        hysteresis: f64,
        internal: f64,
        stroke: f64,
        viscous_bar: f64,
        held_bar: f64,
        field_bar: &mut MrField<f64>,
    ) -> (f64, f64, f64) {
        // share = c1 / (c0 + c1); viscous = c0 share;
        // held = share (alpha z + k0 (x - y)) + k1 x.
        let share = field.c1 * field.inv_total;
        let inner = field.alpha * hysteresis + (stroke - internal) * self.k0;
        let share_bar = held_bar * inner + viscous_bar * field.c0;
        field_bar.alpha += held_bar * share * hysteresis;
        field_bar.c0 += viscous_bar * share;
        // d share / d c1 = c0 / (c0 + c1)^2, d share / d c0 = -c1 / (c0 + c1)^2.
        let inv_sq = field.inv_total * field.inv_total;
        field_bar.c1 += share_bar * field.c0 * inv_sq;
        field_bar.c0 -= share_bar * field.c1 * inv_sq;
        (
            held_bar * share * field.alpha,
            -held_bar * share * self.k0,
            held_bar * (share * self.k0 + self.k1),
        )
    }

    /// The vector-Jacobian product of [`Self::advance`] (for `T = f64`, on the branches the
    /// forward step took): given the adjoints of the hysteresis and the internal displacement
    /// after the step, adds to `field_bar` the adjoints of c0, c1 and alpha, and returns those
    /// of the hysteresis, the internal displacement, the stroke at the start and the stroke at
    /// the end of the step.
    #[allow(clippy::too_many_arguments)]
    pub fn advance_vjp(
        &self,
        field: &MrField<f64>,
        hysteresis: f64,
        internal: f64,
        stroke_start: f64,
        stroke_end: f64,
        dt: f64,
        hysteresis_after_bar: f64,
        internal_after_bar: f64,
        field_bar: &mut MrField<f64>,
    ) -> (f64, f64, f64, f64) {
        let MrField { c0, c1, alpha, .. } = *field;
        let (z, y) = (hysteresis, internal);
        // The forward step, as in `advance`.
        let travel = stroke_end - stroke_start;
        let velocity = travel * (1.0 / dt);
        let pull = c1 * velocity - alpha * z - (stroke_start - y) * self.k0;
        let towards = z * pull >= 0.0;
        let slope = if towards {
            z * z * (-2.0 * self.gamma) + self.a
        } else {
            self.a
        };
        let denominator = (slope * alpha + self.k0) * (0.5 * dt) + c1 + c0;
        let ds = pull * dt / denominator;
        // y' = y + travel - ds, z' = H(z, ds).
        let (mut z_bar, ds_from_z) = self.hysteresis_after_vjp(z, ds, hysteresis_after_bar);
        let y_bar = internal_after_bar;
        let mut travel_bar = internal_after_bar;
        let ds_bar = ds_from_z - internal_after_bar;
        // ds = pull dt / denominator.
        let pull_bar = ds_bar * dt / denominator;
        let denominator_bar = -ds_bar * ds / denominator;
        // denominator = (slope alpha + k0) dt / 2 + c1 + c0.
        let slope_bar = denominator_bar * alpha * (0.5 * dt);
        field_bar.alpha += denominator_bar * slope * (0.5 * dt);
        field_bar.c1 += denominator_bar;
        field_bar.c0 += denominator_bar;
        if towards {
            z_bar += slope_bar * z * (-4.0 * self.gamma);
        }
        // pull = c1 v - alpha z - k0 (x0 - y), v = travel / dt.
        field_bar.c1 += pull_bar * velocity;
        field_bar.alpha -= pull_bar * z;
        z_bar -= pull_bar * alpha;
        travel_bar += pull_bar * c1 * (1.0 / dt);
        let y_bar = y_bar + pull_bar * self.k0;
        let start_bar = -pull_bar * self.k0 - travel_bar;
        (z_bar, y_bar, start_bar, travel_bar)
    }

    /// The vector-Jacobian product of [`Self::hysteresis_after`] on the branches it takes:
    /// given the adjoint of the z it returns, the adjoints of `z` and of `ds`.
    fn hysteresis_after_vjp(&self, z: f64, ds: f64, after_bar: f64) -> (f64, f64) {
        let saturation = self.saturation();
        let rate = (2.0 * self.gamma * self.a).sqrt();
        // The forward pass, as in `hysteresis_after`.
        let negative = ds < 0.0;
        let sign = if negative { -1.0 } else { 1.0 };
        let w = sign * z;
        let d = ds.abs();
        let to_zero = (-w).max(0.0) * (1.0 / self.a);
        let straight_is_d = d < to_zero;
        let straight = if straight_is_d { d } else { to_zero };
        let w1 = w + straight * self.a;
        let rest = d - straight;
        let unclamped = rest * rate < PADE_ONE;
        let x = if unclamped { rest * rate } else { PADE_ONE };
        let x2 = x * x;
        let p = x * (((x2 + 378.0) * x2 + 17_325.0) * x2 + 135_135.0);
        let q = ((x2 * 28.0 + 3_150.0) * x2 + 62_370.0) * x2 + 135_135.0;
        let dp = ((7.0 * x2 + 1_890.0) * x2 + 51_975.0) * x2 + 135_135.0;
        let dq = ((168.0 * x2 + 12_600.0) * x2 + 124_740.0) * x;
        let r0 = w1 * (1.0 / saturation);
        let numerator = r0 * q + p;
        let denominator = r0 * p + q;
        // Reverse: result = sign w2, w2 = r z_s, r = numerator / denominator.
        let r_bar = sign * after_bar * saturation;
        let inv_sq = 1.0 / (denominator * denominator);
        let r0_bar = r_bar * (q * q - p * p) * inv_sq;
        let x_bar = r_bar * ((r0 * dq + dp) * denominator - numerator * (r0 * dp + dq)) * inv_sq;
        let rest_bar = if unclamped { x_bar * rate } else { 0.0 };
        let w1_bar = r0_bar * (1.0 / saturation);
        // rest = d - straight, w1 = w + straight A.
        let mut d_bar = rest_bar;
        let straight_bar = w1_bar * self.a - rest_bar;
        let mut w_bar = w1_bar;
        if straight_is_d {
            d_bar += straight_bar;
        } else if -w > 0.0 {
            w_bar -= straight_bar * (1.0 / self.a);
        }
        // w = sign z, d = |ds|.
        (sign * w_bar, sign * d_bar)
    }

    /// The post-yield force (N) at voltage `u` (V) and stroke speed `speed` (m/s): with z
    /// saturated and the springs k0, k1 neglected, the force equation with y' substituted gives
    /// |F| = c1 / (c0 + c1) (alpha z_s + c0 |V_rel|).
    pub fn post_yield_force(&self, u: f64, speed: f64) -> f64 {
        let field = self.field(u);
        field.c1 * field.inv_total * (field.alpha * self.saturation() + field.c0 * speed)
    }

    /// The command voltage (V) that makes the damper act with coefficient `c` (N*s/m) at stroke
    /// velocity `stroke_velocity` (m/s), i.e. exert c |V_rel|: the inverse of its post-yield
    /// force ([`Self::post_yield_force`]), clamped to [0, voltage_max]. At 0 V the damper
    /// already exerts the post-yield force at 0 V: a smaller wanted force gives 0 V. (An
    /// approximation: it neglects the springs k0 and k1, whose force grows over a long stroke,
    /// and the hysteresis before yield.)
    pub fn voltage_for(&self, c: f64, stroke_velocity: f64) -> f64 {
        let speed = stroke_velocity.abs();
        let wanted = c * speed;
        if !(wanted > self.post_yield_force(0.0, speed)) {
            return 0.0;
        }
        // (c0 + c1) F = c1 (alpha z_s + c0 |V_rel|), each parameter affine in u: a quadratic
        // a u^2 + b u + q = 0 with a > 0 and q < 0 here, whose positive root is the voltage.
        let zs = self.saturation();
        let (p, dp) = (
            self.alpha_a * zs + self.c0a * speed,
            self.alpha_b * zs + self.c0b * speed,
        );
        let (t0, t1) = (self.c0a + self.c1a, self.c0b + self.c1b);
        let a = self.c1b * dp;
        let b = self.c1a * dp + self.c1b * p - wanted * t1;
        let q = self.c1a * p - wanted * t0;
        let u = (-b + (b * b - 4.0 * a * q).sqrt()) / (2.0 * a);
        u.clamp(0.0, self.voltage_max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Spencer et al.'s equations as they are written, integrated by classical RK4 with a
    /// step of 1 us (independent of the scheme above).
    fn reference_force(
        damper: &MrDamper,
        u: f64,
        stroke: impl Fn(f64) -> (f64, f64),
        times: &[f64],
    ) -> Vec<f64> {
        let h = 1e-6;
        let (c0, c1, alpha) = (
            damper.c0a + damper.c0b * u,
            damper.c1a + damper.c1b * u,
            damper.alpha_a + damper.alpha_b * u,
        );
        let (gamma, beta, a, k0, k1) = (damper.gamma, damper.gamma, damper.a, damper.k0, damper.k1);
        let rate = |t: f64, y: f64, z: f64| -> (f64, f64) {
            let (x, v) = stroke(t);
            let dy = (alpha * z + c0 * v + k0 * (x - y)) / (c0 + c1);
            let rel = v - dy;
            let dz = -gamma * rel.abs() * z * z.abs() - beta * rel * z * z + a * rel;
            (dy, dz)
        };
        let (mut t, mut y, mut z) = (0.0, stroke(0.0).0, 0.0);
        let mut forces = Vec::new();
        for &target in times {
            while t < target - 0.5 * h {
                let (a1, b1) = rate(t, y, z);
                let (a2, b2) = rate(t + h / 2.0, y + h / 2.0 * a1, z + h / 2.0 * b1);
                let (a3, b3) = rate(t + h / 2.0, y + h / 2.0 * a2, z + h / 2.0 * b2);
                let (a4, b4) = rate(t + h, y + h * a3, z + h * b3);
                y += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
                z += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
                t += h;
            }
            let (x, _) = stroke(t);
            let (dy, _) = rate(t, y, z);
            forces.push(c1 * dy + k1 * x);
        }
        forces
    }

    /// Spencer et al.'s test stroke: 1.5 cm at 2.5 Hz.
    const SPENCER_AMPLITUDE: f64 = 0.015;
    const SPENCER_OMEGA: f64 = 2.0 * std::f64::consts::PI * 2.5;

    /// The stroke (m) and its velocity (m/s) of Spencer et al.'s test at time `t` (s).
    fn spencer_stroke(t: f64) -> (f64, f64) {
        let phase = SPENCER_OMEGA * t;
        (
            SPENCER_AMPLITUDE * phase.sin(),
            SPENCER_AMPLITUDE * SPENCER_OMEGA * phase.cos(),
        )
    }

    /// The scheme of the engine: the force at the start of each physics step of `dt` from the
    /// held states, then the states advanced over the step.
    fn scheme_force(
        damper: &MrDamper,
        u: f64,
        stroke: impl Fn(f64) -> (f64, f64),
        dt: f64,
        steps: usize,
    ) -> Vec<f64> {
        let mut state = MrState::<f64, 1>::at_rest(&[stroke(0.0).0]);
        let mut forces = Vec::new();
        for k in 0..steps {
            let t = k as f64 * dt;
            let (x, v) = stroke(t);
            let (z, y) = (
                &mut state.hysteresis[0],
                &mut state.internal_displacement[0],
            );
            forces.push(damper.force(u, *z, *y, x, v));
            damper.advance(&damper.field(u), z, y, x, stroke(t + dt).0, dt);
        }
        forces
    }

    /// Spencer et al.'s test: a 2.5 Hz sinusoid of 1.5 cm amplitude at constant voltages
    /// 0, 0.75, 1.5 and 2.25 V (their force-time, force-displacement and force-velocity
    /// figures). The engine's scheme at its physics step (1 ms) follows the fine reference
    /// solution of the published equations over the third cycle to 1 % of the peak force (it
    /// is within 0.28-0.58 %, the error of holding the force over the step; an explicit
    /// coupling needed 4 sub-steps for that, and with 2 it was 1.9 %).
    #[test]
    fn the_scheme_follows_the_published_equations_on_spencers_test() {
        let damper = MrDamper::spencer_1997(1.0).unwrap();
        let stroke = spencer_stroke;
        let dt = 1e-3;
        let steps = 1200;
        for u in [0.0, 0.75, 1.5, 2.25] {
            let times: Vec<f64> = (0..steps).map(|k| k as f64 * dt).collect();
            let reference = reference_force(&damper, u, stroke, &times);
            let ours = scheme_force(&damper, u, stroke, dt, steps);
            let cycle = 800..1200;
            let peak = reference[cycle.clone()]
                .iter()
                .fold(0.0f64, |m, f| m.max(f.abs()));
            let worst = cycle
                .map(|k| (ours[k] - reference[k]).abs())
                .fold(0.0f64, f64::max);
            assert!(
                worst < 0.01 * peak,
                "{u} V: error {worst} N of peak {peak} N"
            );
        }
    }

    /// The loops' shape on the same test: the peak force grows with the voltage (0.55 kN at
    /// 0 V to 1.62 kN at 2.25 V for the published damper), and the force is hysteretic: at the
    /// same velocity (half the peak, upward) it is lower while the stroke accelerates (x < 0)
    /// than while it decelerates (x > 0), by more than 5 % of the peak at every voltage.
    #[test]
    fn the_loops_have_the_published_shape() {
        let damper = MrDamper::spencer_1997(1.0).unwrap();
        let stroke = spencer_stroke;
        let dt = 1e-4;
        // A period is 4000 steps; the third starts at step 8000 (omega t = 0).
        let sixth = 4000 / 6;
        let mut peaks = Vec::new();
        for u in [0.0, 0.75, 1.5, 2.25] {
            let forces = scheme_force(&damper, u, stroke, dt, 12_000);
            let peak = forces[8_000..].iter().fold(0.0f64, |m, f| m.max(f.abs()));
            // omega t = -60 and +60 degrees: the same velocity, half the peak.
            let accelerating = forces[12_000 - sixth];
            let decelerating = forces[8_000 + sixth];
            assert!(
                decelerating - accelerating > 0.05 * peak,
                "{u} V: {accelerating} {decelerating}"
            );
            peaks.push(peak);
        }
        assert!(peaks.windows(2).all(|p| p[1] > p[0]), "{peaks:?}");
        assert!(
            (peaks[0] - 550.6).abs() < 5.0 && (peaks[3] - 1619.7).abs() < 15.0,
            "{peaks:?}"
        );
    }

    #[test]
    fn hysteresis_stays_within_saturation_and_matches_the_closed_form() {
        let damper = MrDamper::spencer_1997(1.0).unwrap();
        let zs = damper.saturation();
        // From rest, a long push saturates at z_s; a long pull at -z_s.
        assert!((damper.hysteresis_after(0.0f64, 1.0) - zs).abs() < 1e-12);
        assert!((damper.hysteresis_after(0.0f64, -1.0) + zs).abs() < 1e-12);
        // Unloading is linear with slope A until zero.
        let z = damper.hysteresis_after(zs, -1e-6);
        assert!((z - (zs - damper.a * 1e-6)).abs() < 1e-15);
        // Loading: z_s tanh(artanh(z0 / z_s) + sqrt(2 gamma A) s), within the approximant's
        // error, over arguments across the approximant's range and beyond.
        let rate = (2.0 * damper.gamma * damper.a).sqrt();
        for z0 in [0.0, 0.4 * zs, -0.3 * zs] {
            for x in [0.05, 0.5, 1.0, 2.0, 3.5, 4.9, 5.0, 8.0] {
                let s = x / rate;
                // Negative z first rises linearly with slope A to zero, then saturates.
                let start = if z0 < 0.0 { -z0 / damper.a } else { 0.0 };
                let exact = if s < start {
                    z0 + damper.a * s
                } else {
                    zs * ((z0.max(0.0) / zs).atanh() + rate * (s - start)).tanh()
                };
                let z = damper.hysteresis_after(z0, s);
                assert!((z - exact).abs() < 1e-4 * zs, "{z0} {x}: {z} vs {exact}");
            }
        }
        // Zero displacement leaves it unchanged.
        assert_eq!(damper.hysteresis_after(0.3 * zs, 0.0), 0.3 * zs);
    }

    #[test]
    fn the_inverse_hits_the_post_yield_force_and_saturates() {
        let damper = MrDamper::spencer_1997(1.0).unwrap();
        for (u, v) in [(0.3, 0.3), (1.0, 0.3), (2.0, 0.05), (1.5, -0.8)] {
            let force = damper.post_yield_force(u, f64::abs(v));
            assert!(
                (damper.voltage_for(force / f64::abs(v), v) - u).abs() < 1e-9,
                "{u} {v}"
            );
        }
        assert_eq!(damper.voltage_for(0.0, 0.3), 0.0);
        assert_eq!(damper.voltage_for(1e9, 0.3), damper.voltage_max);
        assert_eq!(damper.voltage_for(2000.0, 0.0), 0.0);
    }

    /// Driven as in Spencer et al.'s test (2.5 Hz, 1.5 cm: 0.236 m/s at the peak), at the
    /// voltage the inverse gives for a coefficient, the damper exerts that coefficient times
    /// the peak velocity there, to 5 % (the springs and the hysteresis the inverse neglects).
    #[test]
    fn the_damper_delivers_the_coefficient_it_was_commanded() {
        let damper = MrDamper::spencer_1997(1.0).unwrap();
        let peak = SPENCER_AMPLITUDE * SPENCER_OMEGA;
        let stroke = spencer_stroke;
        for c in [3_000.0, 4_500.0, 6_000.0] {
            let u = damper.voltage_for(c, peak);
            assert!(u > 0.0 && u < damper.voltage_max, "{c}: {u}");
            // Step 8000 of 0.1 ms: the third cycle's peak velocity (omega t = 4 pi).
            let forces = scheme_force(&damper, u, stroke, 1e-4, 8_001);
            let delivered = forces[8_000];
            assert!(
                (delivered - c * peak).abs() < 0.05 * c * peak,
                "{c}: {delivered} vs {}",
                c * peak
            );
        }
    }

    /// The damper's step as one function of (voltage, z, y, stroke at start, stroke at end):
    /// the force terms at the start and the state after.
    fn step_outputs(damper: &MrDamper, inputs: &[f64; 5], dt: f64) -> [f64; 4] {
        let [u, z, y, x0, x1] = *inputs;
        let field = damper.field(u);
        let (viscous, held) = damper.force_terms(&field, z, y, x0);
        let (mut z, mut y) = (z, y);
        damper.advance(&field, &mut z, &mut y, x0, x1, dt);
        [viscous, held, z, y]
    }

    /// The VJPs of the force terms and of the step ([`MrDamper::force_terms_vjp`],
    /// [`MrDamper::advance_vjp`], [`MrDamper::field_vjp`]) against central differences of
    /// [`step_outputs`], every output on its own (each entry of the Jacobian), on every branch
    /// of the step: loading towards saturation from near rest and from near saturation,
    /// unloading along the straight line (within it, in -s and in +s, and past zero), the
    /// Pade approximant clamped at 1 (a long step), and at zero voltage.
    #[test]
    fn the_vjps_match_central_differences_on_every_branch() {
        let damper = MrDamper::spencer_1997(0.5).unwrap();
        let zs = damper.saturation();
        let dt = 1e-3;
        // (u, z, y, x0, x1): strokes in m, a travel of 1e-4 m per ms is 0.1 m/s.
        let cases: [[f64; 5]; 10] = [
            [1.2, 1e-3 * zs, 0.0, 0.0, 1e-5],
            [1.2, 0.5 * zs, 0.002, 0.002, 0.00205],
            [0.7, 0.9 * zs, 0.010, 0.011, 0.0111],
            [2.0, 0.8 * zs, 0.003, 0.003, 0.00299],
            [2.0, 0.8 * zs, 0.003, 0.003, 0.0025],
            [0.3, -0.4 * zs, -0.001, -0.0012, -0.0014],
            [1.0, 0.2 * zs, 0.0, 0.0, 0.004],
            [0.0, -0.6 * zs, 0.004, 0.0042, 0.0043],
            [1.0, 0.8 * zs, 0.003, 0.003, 0.002995],
            [1.0, -0.5 * zs, 0.0, 0.0, 2e-6],
        ];
        let scales = [1.0, zs, 0.01, 0.01, 0.01];
        for (inputs, output) in cases.iter().flat_map(|c| (0..4).map(move |j| (*c, j))) {
            let weights: [f64; 4] = std::array::from_fn(|j| if j == output { 1.0 } else { 0.0 });
            let outputs = |x: &[f64; 5]| step_outputs(&damper, x, dt);
            let [u, z, y, x0, x1] = inputs;
            let field = damper.field(u);
            let (z_after, y_after) = (weights[2], weights[3]);
            let mut field_bar = MrField::zero();
            let (za, ya, sa, ea) =
                damper.advance_vjp(&field, z, y, x0, x1, dt, z_after, y_after, &mut field_bar);
            let (zf, yf, sf) =
                damper.force_terms_vjp(&field, z, y, x0, weights[0], weights[1], &mut field_bar);
            let exact = [damper.field_vjp(&field_bar), za + zf, ya + yf, sa + sf, ea];
            for (k, scale) in scales.iter().enumerate() {
                let h = 1e-7 * scale;
                let (mut plus, mut minus) = (inputs, inputs);
                plus[k] += h;
                minus[k] -= h;
                let (op, om) = (outputs(&plus), outputs(&minus));
                let fd: f64 = (0..4)
                    .map(|j| weights[j] * (op[j] - om[j]) / (2.0 * h))
                    .sum();
                let tolerance = 1e-5 * (fd.abs() + exact[k].abs()) + 1e-9;
                assert!(
                    (fd - exact[k]).abs() <= tolerance,
                    "{inputs:?} output {output} input {k}: central differences {fd}, VJP {}",
                    exact[k]
                );
            }
        }
    }

    #[test]
    fn a_bad_scale_is_refused_by_name() {
        assert_eq!(
            MrDamper::spencer_1997(0.0).unwrap_err().name,
            "mr_force_scale"
        );
    }
}
