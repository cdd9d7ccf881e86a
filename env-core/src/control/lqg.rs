//! The clipped LQG: a steady-state Kalman filter on the sensor observation whose estimate feeds
//! the clipped LQR ([`super::lqr::ClippedLqr::damping`]), for a controller that sees only what
//! a sensor agent sees.
//!
//! **Coordinates.** The filter estimates the deviation from the static equilibrium on the road
//! under the tyres, `e = x - E r` (`E = d x_eq / d r`, [`Vehicle::equilibrium_on`] per unit
//! road height), not the state `x` itself: the sensors (body velocity, stroke velocity,
//! stroke, wheel velocity at each corner, body acceleration at each mount) do not see absolute
//! heights, so `x` and `r` are not separately observable (a common offset of both is invisible),
//! while `e` is. Because the equilibrium is static (`A E r + G r = 0`) and the sensors read
//! zero there (`C E = 0`), the deviation obeys the model's own equations with the road at zero,
//! driven by the road *velocity*: `de/dt = f(e, c, road = 0) - E dr/dt`. The clipped LQR's law
//! `u = -K (x - x_eq(r))` is `u = -K e`: the LQR is applied to the estimate with the road
//! (implicitly, the estimated equilibrium) at zero.
//!
//! **Filter.** Per control step, with `c` the damping in effect over the step (the observation's
//! `damping` entries): predict `e` by integrating the thesis' linear model (tyre that can pull,
//! no bump stop) over `control_dt` with RK4 steps of `physics_dt` and the road held at zero,
//! exactly as the engine integrates the plant (the damper force is the filter's known input);
//! then correct with the fixed gain `L` (designed in Python with scipy as the steady-state
//! Kalman gain of the model with that known input, `suspension_gym.baselines.lqg_filter_gain`):
//! `e += L (y - h(e, c))`, `h` the sensor outputs of [`sensor_outputs`]. At an episode's first
//! observation the prior is `e = 0` (the engine starts every episode at rest on the road).
//! The per-environment estimates live in [`super::policy::ObservationPolicy`].

use nalgebra::DMatrix;

use super::lqr::ClippedLqr;
use crate::env::SENSOR_SIGNALS;
use crate::error::{Error, Result};
use crate::integrate::rk4_step;
use crate::vehicle::{DamperModel, ModelKind, ModelOptions, ModelVisitor, Vehicle, VehicleParams};

/// Number of sensor signals per corner ([`SENSOR_SIGNALS`]).
pub const SIGNALS_PER_CORNER: usize = SENSOR_SIGNALS.len();

/// Names of the sensor outputs of [`sensor_model`] for `model`, in the filter's measurement
/// order: per corner, front first, the [`SENSOR_SIGNALS`] (the names of the observation
/// entries they are read from).
pub fn sensor_names(model: ModelKind) -> Vec<String> {
    let shape = model.shape();
    (0..shape.wheels)
        .flat_map(|w| {
            SENSOR_SIGNALS
                .iter()
                .map(move |(s, _, _)| shape.at_corner(s, w))
        })
        .collect()
}

/// The linear model with the road as an input and the sensors as outputs:
/// `dx/dt = A x + B u + G r`, sensors `y = C x + D u + H r`, static equilibrium `x_eq = E r`,
/// with `x` the physical state, `u` the actuator force per suspension (N, like a damper force),
/// `r` the road height under each tyre (m).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorModel {
    /// State matrix A (1/s, 1/s^2), S x S.
    pub a: DMatrix<f64>,
    /// Force input B (per kg or kg m^2), S x W.
    pub b: DMatrix<f64>,
    /// Road-height input G (1/s^2), S x W: the tyres (eqs 2.5, 2.19, 2.20).
    pub g: DMatrix<f64>,
    /// Sensor outputs C, 5W x S, rows in [`sensor_names`] order.
    pub c: DMatrix<f64>,
    /// Force feedthrough D to the sensors (the body accelerations), 5W x W.
    pub d: DMatrix<f64>,
    /// Road feedthrough H to the sensors, 5W x W (zero: no sensor sees the road directly).
    pub h: DMatrix<f64>,
    /// Static equilibrium per unit road height E, S x W ([`Vehicle::equilibrium_on`]).
    pub e: DMatrix<f64>,
}

/// The sensor signals of state `s` under damping `c` (N*s/m) over road heights `road`, per
/// corner in [`SENSOR_SIGNALS`] order, read off [`Vehicle::eval`]: what the observation's sensor
/// entries hold.
pub fn sensor_outputs<const W: usize, const S: usize>(
    car: &Vehicle<W, S>,
    s: &[f64; S],
    c: &[f64; W],
    road: &[f64; W],
) -> [[f64; SIGNALS_PER_CORNER]; W] {
    let (_, out) = car.eval(s, c, road);
    let k = &out.kinematics;
    std::array::from_fn(|w| {
        [
            k.body_velocity[w],
            k.stroke_velocity[w],
            k.stroke[w],
            k.wheel_velocity[w],
            out.body_acc[w],
        ]
    })
}

/// The [`SensorModel`] of `car`, read off its equations ([`Vehicle::eval`]) by exact differences
/// (the model is linear in the state, the damper force and the road when the tyre cannot lift
/// off and there is no bump-stop contact, which is what `car`'s options should say).
pub fn sensor_model<const W: usize, const S: usize>(car: &Vehicle<W, S>) -> SensorModel {
    let (a, b, _, _) = super::lqr::linear_model(car);
    let n = W * SIGNALS_PER_CORNER;
    let flat = |y: [[f64; SIGNALS_PER_CORNER]; W]| -> Vec<f64> { y.concat() };
    let zero_state = [0.0; S];
    let zero_road = [0.0; W];
    let no_damping = [0.0; W];
    let y0 = flat(sensor_outputs(car, &zero_state, &no_damping, &zero_road));
    let d0 = car.derivative(&zero_state, &no_damping, &zero_road);
    let mut c = DMatrix::zeros(n, S);
    for j in 0..S {
        let mut s = zero_state;
        s[j] = 1.0;
        let y = flat(sensor_outputs(car, &s, &no_damping, &zero_road));
        for i in 0..n {
            c[(i, j)] = y[i] - y0[i];
        }
    }
    // A unit force at suspension w: a unit stroke velocity there with damping 1 N*s/m, against
    // the same stroke velocity without damping.
    let mut d = DMatrix::zeros(n, W);
    let mut g = DMatrix::zeros(S, W);
    let mut h = DMatrix::zeros(n, W);
    let mut e = DMatrix::zeros(S, W);
    for w in 0..W {
        let mut s = zero_state;
        s[Vehicle::<W, S>::WHEEL_OFFSET + 2 * w + 1] = -1.0;
        let mut unit = no_damping;
        unit[w] = 1.0;
        let free = flat(sensor_outputs(car, &s, &no_damping, &zero_road));
        let forced = flat(sensor_outputs(car, &s, &unit, &zero_road));
        for i in 0..n {
            d[(i, w)] = forced[i] - free[i];
        }
        let mut road = zero_road;
        road[w] = 1.0;
        let dr = car.derivative(&zero_state, &no_damping, &road);
        let yr = flat(sensor_outputs(car, &zero_state, &no_damping, &road));
        let eq = car.equilibrium_on(&road);
        for i in 0..S {
            g[(i, w)] = dr[i] - d0[i];
            e[(i, w)] = eq[i];
        }
        for i in 0..n {
            h[(i, w)] = yr[i] - y0[i];
        }
    }
    SensorModel {
        a,
        b,
        g,
        c,
        d,
        h,
        e,
    }
}

/// The [`SensorModel`] of a vehicle with `params` (the thesis' linear tyre, no bump stop).
pub fn sensor_model_of(params: &VehicleParams) -> Result<SensorModel> {
    struct Design<'a>(&'a VehicleParams);
    impl ModelVisitor for Design<'_> {
        type Output = Result<SensorModel>;
        fn visit<const W: usize, const S: usize>(self) -> Self::Output {
            Ok(sensor_model(&Vehicle::<W, S>::new(
                self.0,
                ModelOptions::linear(),
            )?))
        }
    }
    params.model.dispatch(Design(params))
}

/// The clipped LQG's design: the LQR gain and the filter gain.
#[derive(Clone, Debug, PartialEq)]
pub struct ClippedLqg {
    /// The clipped LQR applied to the estimate.
    pub lqr: ClippedLqr,
    /// Filter gain L, S rows of 5W entries (row-major; columns in [`sensor_names`] order,
    /// units of state per unit of each signal).
    pub filter_gain: Vec<f64>,
}

impl ClippedLqg {
    /// Wrap an LQR gain (`wheels` x `state_len`) and a filter gain (`state_len` x 5 `wheels`),
    /// both row-major.
    pub fn new(
        gain: Vec<f64>,
        filter_gain: Vec<f64>,
        wheels: usize,
        state_len: usize,
    ) -> Result<Self> {
        let lqr = ClippedLqr::new(gain, wheels, state_len)?;
        let sensors = wheels * SIGNALS_PER_CORNER;
        if filter_gain.len() != state_len * sensors {
            return Err(Error::invalid(
                "filter_gain",
                format!(
                    "must have {state_len} x {sensors} entries (state x sensor signals), got {}",
                    filter_gain.len()
                ),
            ));
        }
        if filter_gain.iter().any(|g| !g.is_finite()) {
            return Err(Error::invalid("filter_gain", "must be finite"));
        }
        Ok(Self { lqr, filter_gain })
    }
}

/// The filter of a [`ClippedLqg`] for one model shape: prediction model and timing.
#[derive(Clone, Debug)]
pub struct Estimator<const W: usize, const S: usize> {
    /// The prediction model: the thesis' linear model of the vehicle.
    pub car: Vehicle<W, S>,
    /// The design.
    pub lqg: ClippedLqg,
    /// RK4 steps per control period.
    pub substeps: usize,
    /// RK4 step (s).
    pub physics_dt: f64,
}

impl<const W: usize, const S: usize> Estimator<W, S> {
    /// The filter of `lqg` for a vehicle with `params` and `damper` (linear or asymmetric: the
    /// filter models a damper of known coefficient) observed every `control_dt` s and
    /// integrated with RK4 steps of `physics_dt` s (the environment's; `control_dt` a whole
    /// multiple of `physics_dt`).
    pub fn new(
        lqg: ClippedLqg,
        params: &VehicleParams,
        damper: DamperModel,
        control_dt: f64,
        physics_dt: f64,
    ) -> Result<Self> {
        let options = ModelOptions {
            damper,
            ..ModelOptions::linear()
        };
        let car = Vehicle::<W, S>::new(params, options)?;
        if lqg.lqr.gain.len() != W * S || lqg.filter_gain.len() != S * W * SIGNALS_PER_CORNER {
            return Err(Error::invalid(
                "filter_gain",
                format!(
                    "the design is not of the {} car's shape",
                    params.model.name()
                ),
            ));
        }
        crate::error::require_positive("control_dt", control_dt)?;
        crate::error::require_positive("physics_dt", physics_dt)?;
        let ratio = control_dt / physics_dt;
        let substeps = ratio.round();
        if !(substeps >= 1.0 && (ratio - substeps).abs() <= 1e-9 * ratio) {
            return Err(Error::invalid(
                "control_dt",
                format!(
                    "must be a whole multiple of physics_dt ({physics_dt} s), got {control_dt} s"
                ),
            ));
        }
        Ok(Self {
            car,
            lqg,
            substeps: substeps as usize,
            physics_dt,
        })
    }

    /// The deviation `e` one control period after `e`, with damping `c` (N*s/m) held over it
    /// and no road motion: the model's own equations integrated as the engine integrates them.
    pub fn predict(&self, e: &[f64; S], c: &[f64; W]) -> [f64; S] {
        let road = [0.0; W];
        let mut s = *e;
        for _ in 0..self.substeps {
            let k1 = self.car.derivative(&s, c, &road);
            s = rk4_step(&s, &k1, self.physics_dt, |x, _| {
                self.car.derivative(x, c, &road)
            });
        }
        s
    }

    /// The prior `e` corrected by the measurement `y` (per corner, [`SENSOR_SIGNALS`] order)
    /// taken with damping `c` in effect: `e + L (y - h(e, c))`.
    pub fn correct(
        &self,
        e: &[f64; S],
        c: &[f64; W],
        y: &[[f64; SIGNALS_PER_CORNER]; W],
    ) -> [f64; S] {
        let predicted = sensor_outputs(&self.car, e, c, &[0.0; W]);
        let mut innovation = [[0.0; SIGNALS_PER_CORNER]; W];
        for w in 0..W {
            for k in 0..SIGNALS_PER_CORNER {
                innovation[w][k] = y[w][k] - predicted[w][k];
            }
        }
        let n = W * SIGNALS_PER_CORNER;
        let gain = &self.lqg.filter_gain;
        std::array::from_fn(|i| {
            let row = &gain[i * n..(i + 1) * n];
            e[i] + innovation
                .iter()
                .flatten()
                .zip(row)
                .map(|(v, l)| v * l)
                .sum::<f64>()
        })
    }

    /// One filter step: from the previous estimate (`None` at an episode's first observation,
    /// whose prior is the equilibrium `e = 0`), the damping `c` in effect since then and the
    /// measurement `y`, the new estimate. An estimate that is no longer finite (a gain that
    /// does not stabilise the filter) restarts from the equilibrium prior.
    pub fn update(
        &self,
        previous: Option<&[f64; S]>,
        c: &[f64; W],
        y: &[[f64; SIGNALS_PER_CORNER]; W],
    ) -> [f64; S] {
        let prior = match previous {
            Some(e) => self.predict(e, c),
            None => [0.0; S],
        };
        let e = self.correct(&prior, c, y);
        if e.iter().all(|v| v.is_finite()) {
            e
        } else {
            self.correct(&[0.0; S], c, y)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::DamperConstants;
    use crate::vehicle::half_car::HalfCar;
    use crate::vehicle::quarter_car::QuarterCar;
    use nalgebra::DVector;

    fn gains<const W: usize, const S: usize>(filter: Vec<f64>) -> ClippedLqg {
        ClippedLqg::new(vec![300.0; W * S], filter, W, S).unwrap()
    }

    #[test]
    fn sensor_model_reproduces_the_equations_and_the_equilibrium() {
        let car = HalfCar::new(&VehicleParams::thesis_half(), ModelOptions::linear()).unwrap();
        let m = sensor_model(&car);
        let x = [0.01, -0.2, 0.003, 0.1, -0.004, 0.5, 0.002, -0.3];
        let road = [0.003, -0.002];
        let coefficient = [800.0, 1200.0];
        let kin = car.kinematics(&x);
        let u: Vec<f64> = (0..2)
            .map(|w| coefficient[w] * kin.stroke_velocity[w])
            .collect();
        let (xv, uv, rv) = (
            DVector::from_column_slice(&x),
            DVector::from_vec(u),
            DVector::from_column_slice(&road),
        );
        let dx = &m.a * &xv + &m.b * &uv + &m.g * &rv;
        let ds = car.derivative(&x, &coefficient, &road);
        let y = &m.c * &xv + &m.d * &uv + &m.h * &rv;
        let measured = sensor_outputs(&car, &x, &coefficient, &road).concat();
        for i in 0..8 {
            assert!(
                (dx[i] - ds[i]).abs() < 1e-6 * (1.0 + ds[i].abs()),
                "row {i}"
            );
        }
        for i in 0..10 {
            assert!((y[i] - measured[i]).abs() < 1e-6 * (1.0 + measured[i].abs()));
        }
        // The equilibrium is static and the sensors read zero there: A E + G = 0, C E = 0.
        let rest = &m.a * &m.e + &m.g;
        let seen = &m.c * &m.e;
        assert!(rest.amax() < 1e-6 && seen.amax() < 1e-9 && m.h.amax() == 0.0);
        assert_eq!(sensor_names(ModelKind::Half).len(), m.c.nrows());
        assert_eq!(sensor_names(ModelKind::Half)[4], "body_acc_front");
        assert_eq!(
            sensor_model_of(&VehicleParams::thesis_quarter())
                .unwrap()
                .c
                .shape(),
            (5, 4)
        );
    }

    /// Run the linear plant from `x0` (road at zero, damping `c` held) and the filter from
    /// `e0` side by side; return the largest estimation error over the last `tail` steps.
    fn track<const W: usize, const S: usize>(
        est: &Estimator<W, S>,
        x0: [f64; S],
        e0: [f64; S],
        c: [f64; W],
        steps: usize,
        tail: usize,
    ) -> f64 {
        let mut x = x0;
        let mut e = e0;
        let mut worst: f64 = 0.0;
        for k in 0..steps {
            x = est.predict(&x, &c);
            let y = sensor_outputs(&est.car, &x, &c, &[0.0; W]);
            e = est.update(Some(&e), &c, &y);
            if k + tail >= steps {
                worst = (0..S).fold(worst, |m, i| m.max((e[i] - x[i]).abs()));
            }
        }
        worst
    }

    #[test]
    fn from_the_true_state_the_filter_tracks_the_noise_free_linear_model_exactly() {
        // Whatever the gain (zero, or any other), the innovations stay zero.
        let car = HalfCar::new(&VehicleParams::thesis_half(), ModelOptions::linear()).unwrap();
        let x0 = [0.01, -0.2, 0.003, 0.1, -0.004, 0.5, 0.002, -0.3];
        for filter in [vec![0.0; 80], vec![0.01; 80]] {
            let est = Estimator::<2, 8>::new(
                gains::<2, 8>(filter),
                &car.params,
                DamperModel::Linear,
                0.01,
                0.001,
            )
            .unwrap();
            assert!(track(&est, x0, x0, [900.0, 1500.0], 300, 300) < 1e-12);
        }
    }

    /// A steady-state Kalman gain of the filter's own discrete model, by iterating the Riccati
    /// recursion (the baseline designs it with scipy; this is only for the test).
    fn kalman_gain<const W: usize, const S: usize>(est: &Estimator<W, S>, c: [f64; W]) -> Vec<f64> {
        let n = W * SIGNALS_PER_CORNER;
        let mut phi = DMatrix::zeros(S, S);
        let mut h = DMatrix::zeros(n, S);
        for j in 0..S {
            let mut s = [0.0; S];
            s[j] = 1.0;
            let p = est.predict(&s, &c);
            let y = sensor_outputs(&est.car, &s, &c, &[0.0; W]).concat();
            for i in 0..S {
                phi[(i, j)] = p[i];
            }
            for i in 0..n {
                h[(i, j)] = y[i];
            }
        }
        let q = DMatrix::<f64>::identity(S, S) * 1e-4;
        let r = DMatrix::<f64>::identity(n, n) * 1e-4;
        let mut p = DMatrix::<f64>::identity(S, S);
        let mut l = DMatrix::zeros(S, n);
        for _ in 0..2000 {
            let s = &h * &p * h.transpose() + &r;
            l = &p * h.transpose() * s.try_inverse().unwrap();
            let posterior = (DMatrix::identity(S, S) - &l * &h) * &p;
            p = &phi * posterior * phi.transpose() + &q;
        }
        (0..S)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| l[(i, j)])
            .collect()
    }

    #[test]
    fn a_kalman_gain_corrects_a_wrong_initial_estimate() {
        let p = VehicleParams::thesis_half();
        let c = [1290.0, 1620.0];
        let open = Estimator::<2, 8>::new(
            gains::<2, 8>(vec![0.0; 80]),
            &p,
            DamperModel::Linear,
            0.01,
            0.001,
        )
        .unwrap();
        let gain = kalman_gain(&open, c);
        let est = Estimator::<2, 8>::new(gains::<2, 8>(gain), &p, DamperModel::Linear, 0.01, 0.001)
            .unwrap();
        let x0 = [0.02, -0.3, 0.005, 0.2, -0.01, 0.6, 0.004, -0.4];
        // Start from the equilibrium while the car moves: the error dies out within a second.
        let error = track(&est, x0, [0.0; 8], c, 100, 10);
        assert!(error < 1e-4, "{error}");
        // Without correction the free response is slow to die (lightly damped), so the error
        // persists.
        assert!(track(&open, x0, [0.0; 8], c, 100, 10) > 1e-3);
    }

    #[test]
    fn the_lqr_on_the_deviation_is_the_lqr_on_the_state_and_road() {
        // u = -K (x - x_eq(r)) = -K e with e = x - E r: the LQG applies the clipped LQR to its
        // estimate of e with the road at zero.
        let car =
            QuarterCar::new(&VehicleParams::thesis_quarter(), ModelOptions::linear()).unwrap();
        let k = DamperConstants::of_vehicle(&car.params);
        let lqr = ClippedLqr::new(vec![2000.0, 900.0, -1500.0, 200.0], 1, 4).unwrap();
        let road = [0.013];
        let x = [0.02, 0.3, 0.011, -0.2];
        let eq = car.equilibrium_on(&road);
        let e: [f64; 4] = std::array::from_fn(|i| x[i] - eq[i]);
        assert_eq!(
            lqr.damping(&car, &[k[0]], &x, &road),
            lqr.damping(&car, &[k[0]], &e, &[0.0])
        );
    }

    #[test]
    fn designs_of_the_wrong_shape_and_bad_timing_are_refused() {
        assert_eq!(
            ClippedLqg::new(vec![0.0; 16], vec![0.0; 79], 2, 8)
                .unwrap_err()
                .name,
            "filter_gain"
        );
        assert_eq!(
            ClippedLqg::new(vec![0.0; 16], vec![f64::NAN; 80], 2, 8)
                .unwrap_err()
                .name,
            "filter_gain"
        );
        let p = VehicleParams::thesis_half();
        let lqg = gains::<2, 8>(vec![0.0; 80]);
        assert_eq!(
            Estimator::<2, 8>::new(lqg.clone(), &p, DamperModel::Linear, 0.0105, 0.001)
                .unwrap_err()
                .name,
            "control_dt"
        );
        assert_eq!(
            Estimator::<2, 8>::new(lqg.clone(), &p, DamperModel::Linear, 0.01, -1.0)
                .unwrap_err()
                .name,
            "physics_dt"
        );
        assert!(
            Estimator::<1, 4>::new(
                lqg,
                &VehicleParams::thesis_quarter(),
                DamperModel::Linear,
                0.01,
                0.001
            )
            .is_err()
        );
    }
}
