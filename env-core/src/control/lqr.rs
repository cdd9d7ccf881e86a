//! The clipped LQR: a linear-quadratic regulator designed on the linear *active* suspension of
//! the same vehicle (the dampers replaced by force actuators), whose desired force is turned
//! into a damping coefficient and clipped to what the semi-active damper can do.
//!
//! The design (the Riccati solve) happens once, outside the hot path (the Python baseline uses
//! scipy); this module provides the linear model it is designed on and applies the gain.

use nalgebra::DMatrix;

use super::{DamperConstants, dissipative_coefficient};
use crate::error::{Error, Result};
use crate::vehicle::{
    BodyMotion, DamperModel, ModelKind, ModelOptions, ModelVisitor, Vehicle, VehicleParams,
};

/// Names of the outputs of [`linear_model`]'s C and D for `model`: heave (pitch, roll)
/// acceleration, then per wheel the dynamic tyre load ratio and the stroke over travel.
pub fn output_names(model: ModelKind) -> Vec<String> {
    let shape = model.shape();
    let mut names = vec!["heave_acc".to_string()];
    if shape.has(BodyMotion::Pitch) {
        names.push("pitch_acc".into());
    }
    if shape.has(BodyMotion::Roll) {
        names.push("roll_acc".into());
    }
    names.extend((0..shape.wheels).map(|w| shape.at_corner("tyre_load_ratio", w)));
    names.extend((0..shape.wheels).map(|w| shape.at_corner("stroke_over_travel", w)));
    names
}

/// The matrices (A, B, C, D) of a linear state-space model.
pub type StateSpace = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

/// The design model of a vehicle: `(A, B, C, D)` of [`linear_model`] for `params` with the
/// thesis' linear tyre and no bump stop, the stroke scaled by `travel_limit` (m).
pub fn linear_model_of(params: &VehicleParams, travel_limit: f64) -> Result<StateSpace> {
    struct Design<'a>(&'a VehicleParams, ModelOptions);
    impl ModelVisitor for Design<'_> {
        type Output = Result<StateSpace>;
        fn visit<const W: usize, const S: usize>(self) -> Self::Output {
            Ok(linear_model(&Vehicle::<W, S>::new(self.0, self.1)?))
        }
    }
    let options = ModelOptions {
        tire_liftoff: false,
        travel_limit,
        bump_stop_stiffness: 0.0,
        damper: DamperModel::Linear,
    };
    params.model.dispatch(Design(params, options))
}

/// The linear active-suspension model of `car`, with the road held at zero:
/// `dx/dt = A x + B u`, `y = C x + D u`, where x is the physical state, u the actuator force
/// of each suspension (N, pushing body and wheel apart like a damper force), and y the cost
/// outputs of [`output_names`]: heave (and pitch, and roll) acceleration, dynamic tyre load over static
/// load, stroke over travel limit. Everything is read off the model's own equations by exact
/// differences (the model is linear in x and in the damper force), so it cannot disagree
/// with them.
pub fn linear_model<const W: usize, const S: usize>(car: &Vehicle<W, S>) -> StateSpace {
    let road = [0.0; W];
    let no_damping = [0.0; W];
    let travel = car.options.travel_limit;
    let outputs = |s: &[f64; S], c: &[f64; W]| -> (Vec<f64>, [f64; S]) {
        let (ds, out) = car.eval(s, c, &road);
        let mut y = vec![out.heave_acc];
        if Vehicle::<W, S>::HAS_PITCH {
            y.push(out.pitch_acc);
        }
        if Vehicle::<W, S>::HAS_ROLL {
            y.push(out.roll_acc);
        }
        y.extend((0..W).map(|w| out.tire_force[w] * car.inv_static_load[w]));
        y.extend((0..W).map(|w| out.kinematics.stroke[w] / travel));
        (y, ds)
    };
    let zero = [0.0; S];
    let (y0, d0) = outputs(&zero, &no_damping);
    let ny = y0.len();
    let mut a = DMatrix::zeros(S, S);
    let mut c = DMatrix::zeros(ny, S);
    for j in 0..S {
        let mut s = zero;
        s[j] = 1.0;
        let (y, d) = outputs(&s, &no_damping);
        for i in 0..S {
            a[(i, j)] = d[i] - d0[i];
        }
        for i in 0..ny {
            c[(i, j)] = y[i] - y0[i];
        }
    }
    // A unit force at suspension w: a unit stroke velocity there with damping 1 N*s/m.
    let mut b = DMatrix::zeros(S, W);
    let mut dmat = DMatrix::zeros(ny, W);
    for w in 0..W {
        let mut s = zero;
        s[Vehicle::<W, S>::WHEEL_OFFSET + 2 * w + 1] = -1.0;
        let mut unit = no_damping;
        unit[w] = 1.0;
        let (y_free, d_free) = outputs(&s, &no_damping);
        let (y_forced, d_forced) = outputs(&s, &unit);
        for i in 0..S {
            b[(i, w)] = d_forced[i] - d_free[i];
        }
        for i in 0..ny {
            dmat[(i, w)] = y_forced[i] - y_free[i];
        }
    }
    (a, b, c, dmat)
}

/// A state-feedback gain applied semi-actively.
#[derive(Clone, Debug, PartialEq)]
pub struct ClippedLqr {
    /// Gain K, `W` rows of `S` entries: the desired actuator force is `u = -K (x - x_eq)`,
    /// where `x_eq` is the static equilibrium on the road heights under the tyres.
    pub gain: Vec<f64>,
}

impl ClippedLqr {
    /// Wrap a gain for a model with `wheels` wheels and `state_len` states.
    pub fn new(gain: Vec<f64>, wheels: usize, state_len: usize) -> Result<Self> {
        if gain.len() != wheels * state_len {
            return Err(Error::invalid(
                "gain",
                format!(
                    "must have {wheels} x {state_len} entries, got {}",
                    gain.len()
                ),
            ));
        }
        if gain.iter().any(|g| !g.is_finite()) {
            return Err(Error::invalid("gain", "must be finite"));
        }
        Ok(Self { gain })
    }

    /// Damping coefficients (N*s/m) for state `state` over road heights `road`: the desired
    /// force divided by the stroke velocity where that is dissipative, clipped to
    /// [c_min, c_max]; c_min where the desired force would need energy (or the stroke velocity
    /// is ~0).
    pub fn damping<const W: usize, const S: usize>(
        &self,
        car: &Vehicle<W, S>,
        constants: &[DamperConstants; W],
        state: &[f64; S],
        road: &[f64; W],
    ) -> [f64; W] {
        self.damping_with(car, constants, state, road, &[0.0; W])
    }

    /// [`Self::damping`] for the desired force `-K (x - x_eq) - feedforward` (N per damper):
    /// the preview LQR's.
    pub fn damping_with<const W: usize, const S: usize>(
        &self,
        car: &Vehicle<W, S>,
        constants: &[DamperConstants; W],
        state: &[f64; S],
        road: &[f64; W],
        feedforward: &[f64; W],
    ) -> [f64; W] {
        let equilibrium = car.equilibrium_on(road);
        let kin = car.kinematics(state);
        std::array::from_fn(|w| {
            let row = &self.gain[w * S..(w + 1) * S];
            let force: f64 = -(0..S)
                .map(|j| row[j] * (state[j] - equilibrium[j]))
                .sum::<f64>()
                - feedforward[w];
            let k = &constants[w];
            dissipative_coefficient(force, kin.stroke_velocity[w], k.c_min, k.c_max)
        })
    }
}

/// The clipped preview LQR (Tomizuka 1976; Hac 1992, "Optimal linear preview control of active
/// vehicle suspension", Vehicle System Dynamics 21): the clipped LQR's state feedback plus a gain
/// per previewed road sample, `u = -K (x - x_eq) - G p` with `p` the observation's preview
/// entries (m, relative to the road under the front wheel of each track), clipped as
/// [`ClippedLqr`] clips. Both gains are designed outside the hot path (`baselines.preview_gain`).
#[derive(Clone, Debug, PartialEq)]
pub struct ClippedPreviewLqr {
    /// The state feedback.
    pub lqr: ClippedLqr,
    /// Gain G, `W` rows of one entry per preview sample (N/m), in the observation's order.
    pub preview_gain: Vec<f64>,
}

impl ClippedPreviewLqr {
    /// Wrap the gains for a model with `wheels` wheels and `state_len` states; the preview
    /// gain must have `wheels` rows of equal length.
    pub fn new(
        gain: Vec<f64>,
        preview_gain: Vec<f64>,
        wheels: usize,
        state_len: usize,
    ) -> Result<Self> {
        let lqr = ClippedLqr::new(gain, wheels, state_len)?;
        if !preview_gain.len().is_multiple_of(wheels) {
            return Err(Error::invalid(
                "preview_gain",
                format!(
                    "must have {wheels} rows of one entry per preview sample, got {} entries",
                    preview_gain.len()
                ),
            ));
        }
        if preview_gain.iter().any(|g| !g.is_finite()) {
            return Err(Error::invalid("preview_gain", "must be finite"));
        }
        Ok(Self { lqr, preview_gain })
    }

    /// Preview samples per row of the gain.
    pub fn samples(&self, wheels: usize) -> usize {
        self.preview_gain.len() / wheels
    }

    /// The feedforward force `G p` (N) per damper for preview entries `preview`.
    pub fn feedforward<const W: usize>(&self, preview: impl Fn(usize) -> f64) -> [f64; W] {
        let n = self.samples(W);
        std::array::from_fn(|w| {
            let row = &self.preview_gain[w * n..(w + 1) * n];
            (0..n).map(|j| row[j] * preview(j)).sum()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::half_car::HalfCar;

    /// At state `x` with damping `coefficient`, A x + B u equals the model's derivative with the
    /// damper forces u = c * stroke velocity, and C x + D u its outputs (heave, pitch, roll
    /// accelerations first); returns the model's outputs there.
    fn check_linear_model<const W: usize, const S: usize>(
        car: &Vehicle<W, S>,
        x: [f64; S],
        coefficient: [f64; W],
    ) -> crate::vehicle::Outputs<f64, W> {
        let (a, b, c, d) = linear_model(car);
        assert_eq!(output_names(car.params.model).len(), c.nrows());
        let kin = car.kinematics(&x);
        let u: Vec<f64> = (0..W)
            .map(|w| coefficient[w] * kin.stroke_velocity[w])
            .collect();
        let (ds, out) = car.eval(&x, &coefficient, &[0.0; W]);
        let xv = nalgebra::DVector::from_column_slice(&x);
        let uv = nalgebra::DVector::from_vec(u);
        let predicted = &a * &xv + &b * &uv;
        for i in 0..S {
            assert!(
                (predicted[i] - ds[i]).abs() < 1e-6 * (1.0 + ds[i].abs()),
                "row {i}"
            );
        }
        let y = &c * &xv + &d * &uv;
        let motions = [out.heave_acc, out.pitch_acc, out.roll_acc];
        for (m, expected) in motions
            .iter()
            .enumerate()
            .take(1 + Vehicle::<W, S>::HAS_PITCH as usize + Vehicle::<W, S>::HAS_ROLL as usize)
        {
            assert!((y[m] - expected).abs() < 1e-6, "output {m}");
        }
        out
    }

    #[test]
    fn linear_model_reproduces_the_equations() {
        let car = HalfCar::new(&VehicleParams::thesis_half(), ModelOptions::linear()).unwrap();
        let x = [0.01, -0.2, 0.003, 0.1, -0.004, 0.5, 0.002, -0.3];
        check_linear_model(&car, x, [800.0, 1200.0]);
    }

    #[test]
    fn the_full_car_linear_model_has_roll_and_reproduces_the_equations() {
        use crate::vehicle::full_car::FullCar;
        let mut params = VehicleParams::thesis_full();
        params.set("anti_roll_stiffness_front", 20_000.0).unwrap();
        let car = FullCar::new(&params, ModelOptions::linear()).unwrap();
        assert_eq!(
            &output_names(ModelKind::Full)[..3],
            ["heave_acc", "pitch_acc", "roll_acc"]
        );
        let x: [f64; 14] = std::array::from_fn(|i| 0.01 * ((i as f64) * 1.7).sin());
        let out = check_linear_model(&car, x, [800.0, 900.0, 1200.0, 1100.0]);
        assert!(out.roll_acc.abs() > 1e-3, "the state rolls the body");
    }

    #[test]
    fn damping_is_dissipative_and_bounded() {
        let car = HalfCar::new(&VehicleParams::thesis_half(), ModelOptions::linear()).unwrap();
        let constants = DamperConstants::of_vehicle(&car.params);
        let constants = [constants[0], constants[1]];
        let lqr = ClippedLqr::new(vec![500.0; 16], 2, 8).unwrap();
        for k in 0..200 {
            let t = k as f64 * 0.37;
            let x = [
                0.01 * t.sin(),
                t.cos(),
                0.002 * t.cos(),
                0.3 * t.sin(),
                0.005 * (2.0 * t).sin(),
                (3.0 * t).cos(),
                0.0,
                -t.sin(),
            ];
            let c = lqr.damping(&car, &constants, &x, &[0.0, 0.001]);
            for w in 0..2 {
                assert!(c[w] >= constants[w].c_min && c[w] <= constants[w].c_max);
            }
        }
        assert!(ClippedLqr::new(vec![1.0; 3], 2, 8).is_err());
    }

    #[test]
    fn preview_lqr_validates_its_gains() {
        assert!(ClippedPreviewLqr::new(vec![1.0; 16], vec![1.0; 3], 2, 8).is_err());
        assert!(ClippedPreviewLqr::new(vec![1.0; 16], vec![f64::NAN; 2], 2, 8).is_err());
        let law = ClippedPreviewLqr::new(vec![1.0; 16], vec![1.0, 2.0, 3.0, 4.0], 2, 8).unwrap();
        assert_eq!(law.samples(2), 2);
        assert_eq!(law.feedforward::<2>(|j| [10.0, 100.0][j]), [210.0, 430.0]);
    }
}
