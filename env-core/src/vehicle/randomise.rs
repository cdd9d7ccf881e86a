//! Per-episode vehicle randomisation (`param_ranges`): each sub-environment drives a vehicle
//! drawn at its reset, the payload with the shift of the centre of gravity it implies, and
//! factors on the stiffnesses and the unsprung masses.
//!
//! The draws come from streams of their own, one per parameter, derived from the episode's road
//! key (as the sensors' noise is), so that a seed names the same road with and without
//! randomisation, a reset with a seed always draws the same vehicle, and a parameter's draw
//! does not depend on which others are drawn (common random numbers across configurations).

use super::{ModelKind, Vehicle, VehicleParams};
use crate::error::{Error, Result};
use crate::random::{EnvRng, rng_from_seed, uniform_range};

/// Salt of the randomised vehicle's stream (XORed into the road key).
const VEHICLE_STREAM: u64 = 0x5645_4849_434c_4521;

/// A parameter `param_ranges` can draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum RandomParameter {
    /// Mass added to the body (kg, absolute), a point mass at `payload_position`.
    Payload,
    /// Where the payload sits (m behind the unladen CG, absolute; half and full car).
    PayloadPosition,
    /// Factor on every axle's spring stiffness (relative).
    SpringStiffness,
    /// Factor on every axle's tyre stiffness (relative).
    TireStiffness,
    /// Factor on every axle's unsprung mass (relative).
    UnsprungMass,
}

impl RandomParameter {
    /// Every parameter, in the order they are drawn.
    pub const ALL: [Self; 5] = [
        Self::Payload,
        Self::PayloadPosition,
        Self::SpringStiffness,
        Self::TireStiffness,
        Self::UnsprungMass,
    ];

    /// The key in `param_ranges`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Payload => "payload",
            Self::PayloadPosition => "payload_position",
            Self::SpringStiffness => "spring_stiffness",
            Self::TireStiffness => "tire_stiffness",
            Self::UnsprungMass => "unsprung_mass",
        }
    }

    /// Whether the range is a factor on the configuration's value (else an absolute value).
    pub fn is_relative(self) -> bool {
        matches!(
            self,
            Self::SpringStiffness | Self::TireStiffness | Self::UnsprungMass
        )
    }

    /// The name of the drawn value among the per-episode values (`info` and the episode
    /// metrics).
    pub fn info_name(self) -> String {
        format!("param_{}", self.name())
    }

    fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| {
                Error::invalid(
                    format!("param_ranges[{name:?}]"),
                    format!(
                        "unknown parameter; allowed: {} (the damper bounds are not drawn: the \
                         action space and the laws use the configuration's)",
                        Self::ALL.map(|p| p.name()).join(", ")
                    ),
                )
            })
    }
}

/// The ranges of the randomised parameters (empty: the configuration's vehicle every episode).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamRanges {
    /// (parameter, low, high), in [`RandomParameter::ALL`] order, each parameter at most once.
    ranges: Vec<(RandomParameter, f64, f64)>,
}

impl ParamRanges {
    /// Parse `param_ranges` entries (name, low, high) for `model`; a fixed value is low = high.
    pub fn parse(model: ModelKind, entries: &[(String, f64, f64)]) -> Result<Self> {
        let mut ranges = Vec::with_capacity(entries.len());
        for (name, low, high) in entries {
            let parameter = RandomParameter::parse(name)?;
            let key = format!("param_ranges[{name:?}]");
            if !(low.is_finite() && high.is_finite() && low <= high) {
                return Err(Error::invalid(
                    key,
                    format!("must be (low, high) with finite low <= high, got ({low}, {high})"),
                ));
            }
            if parameter.is_relative() && *low <= 0.0 {
                return Err(Error::invalid(
                    key,
                    format!("is a factor on the configuration's value: must be > 0, got {low}"),
                ));
            }
            if parameter == RandomParameter::PayloadPosition && model.shape().wheels == 1 {
                return Err(Error::invalid(
                    key,
                    "the quarter car has no pitch: its payload acts at its one corner",
                ));
            }
            ranges.push((parameter, *low, *high));
        }
        ranges.sort_by_key(|r| r.0);
        if let Some(pair) = ranges.windows(2).find(|p| p[0].0 == p[1].0) {
            return Err(Error::invalid(
                format!("param_ranges[{:?}]", pair[0].0.name()),
                "given twice",
            ));
        }
        Ok(Self { ranges })
    }

    /// Whether nothing is randomised.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }

    /// The randomised parameters, in the order of their drawn values.
    pub fn parameters(&self) -> impl Iterator<Item = RandomParameter> + '_ {
        self.ranges.iter().map(|r| r.0)
    }

    /// The names of the drawn values ([`RandomParameter::info_name`]), in order.
    pub fn info_names(&self) -> Vec<String> {
        self.parameters().map(RandomParameter::info_name).collect()
    }

    /// The episode's draws, one per range in order, each from its parameter's stream of
    /// `road_key`.
    pub fn draw(&self, road_key: u64) -> Vec<f64> {
        self.ranges
            .iter()
            .map(|&(parameter, low, high)| {
                let stream = VEHICLE_STREAM.wrapping_add(parameter as u64);
                let mut rng: EnvRng = rng_from_seed(road_key ^ stream);
                uniform_range(&mut rng, low, high)
            })
            .collect()
    }

    /// The vehicle of the draws `values` of `car`'s configuration: [`Self::apply`]'d
    /// parameters, with its static sag against `car` (each suspension's static compression
    /// minus `car`'s: the weight it carries over its spring stiffness), so that its bump stops
    /// stay where `car` has them.
    pub fn vehicle<const W: usize, const S: usize>(
        &self,
        car: &Vehicle<W, S>,
        values: &[f64],
    ) -> Result<Vehicle<W, S>> {
        let params = self.apply(&car.params, values);
        let mut drawn = Vehicle::<W, S>::new(&params, car.options)?;
        let compression = |v: &Vehicle<W, S>, w: usize| {
            let unsprung_weight = v.params.axle_of_wheel(w).unsprung_mass * super::GRAVITY;
            (v.static_load[w] - unsprung_weight) / v.spring_stiffness[w]
        };
        drawn.static_sag = std::array::from_fn(|w| compression(&drawn, w) - compression(car, w));
        Ok(drawn)
    }

    /// `nominal` with the drawn `values` (of [`Self::draw`]) applied.
    ///
    /// The payload P at x_p behind the unladen CG (a point mass on the centre line, at the
    /// CG's height) makes the body M_s + P, moves the CG back by e = P x_p / (M_s + P) (so
    /// d_a + e and d_b - e), and adds M_s e^2 + P (x_p - e)^2 to I_yy (parallel axes); I_xx is
    /// unchanged (the payload is on the roll axis). The static tyre loads follow from the new
    /// mass and levers, and the states stay measured from the laden static equilibrium (the
    /// travel limit and the bump stops too: a car whose ride height is set for its load).
    pub fn apply(&self, nominal: &VehicleParams, values: &[f64]) -> VehicleParams {
        let mut params = nominal.clone();
        let value_of = |p: RandomParameter| {
            self.ranges
                .iter()
                .zip(values)
                .find(|(r, _)| r.0 == p)
                .map(|(_, v)| *v)
        };
        let payload = value_of(RandomParameter::Payload).unwrap_or(0.0);
        let position = value_of(RandomParameter::PayloadPosition).unwrap_or(0.0);
        if payload != 0.0 {
            let body = nominal.sprung_mass;
            let laden = body + payload;
            params.sprung_mass = laden;
            if nominal.model.shape().wheels > 1 {
                let shift = payload * position / laden;
                params.cg_to_front_axle = nominal.cg_to_front_axle + shift;
                params.cg_to_rear_axle = nominal.cg_to_rear_axle - shift;
                params.pitch_inertia = nominal.pitch_inertia
                    + body * shift * shift
                    + payload * (position - shift) * (position - shift);
            }
        }
        for axle in &mut params.axles {
            if let Some(f) = value_of(RandomParameter::SpringStiffness) {
                axle.spring_stiffness *= f;
            }
            if let Some(f) = value_of(RandomParameter::TireStiffness) {
                axle.tire_stiffness *= f;
            }
            if let Some(f) = value_of(RandomParameter::UnsprungMass) {
                axle.unsprung_mass *= f;
            }
        }
        params
    }

    /// Check that every vehicle the ranges can draw is valid, stable at `physics_dt` and off its
    /// bump stops at rest (its static sag within the travel limit): the vehicles at the corners
    /// of the ranges (the extremes of every parameter; the stiffest, the lightest and the most
    /// laden are among them).
    pub fn check<const W: usize, const S: usize>(
        &self,
        car: &Vehicle<W, S>,
        physics_dt: f64,
    ) -> Result<()> {
        let n = self.ranges.len();
        for corner in 0..(1usize << n) {
            let values: Vec<f64> = (0..n)
                .map(|i| {
                    let (_, low, high) = self.ranges[i];
                    if corner >> i & 1 == 0 { low } else { high }
                })
                .collect();
            let describe = || {
                self.ranges
                    .iter()
                    .zip(&values)
                    .map(|(r, v)| format!("{}={v}", r.0.name()))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            self.vehicle(car, &values)
                .and_then(|v| {
                    v.check_step("physics_dt", physics_dt)?;
                    let limit = v.options.travel_limit;
                    match v.static_sag.iter().enumerate().find(|(_, s)| s.abs() >= limit) {
                        Some((w, sag)) => Err(Error::invalid(
                            "travel_limit",
                            format!(
                                "the static sag of suspension {w} ({sag:.4} m) reaches the travel limit ({limit} m): the car would rest on its bump stops"
                            ),
                        )),
                        None => Ok(()),
                    }
                })
                .map_err(|e| {
                    Error::invalid(
                        "param_ranges",
                        format!("the vehicle drawn at {} is not allowed: {e}", describe()),
                    )
                })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::ModelOptions;

    fn ranges(model: ModelKind, entries: &[(&str, f64, f64)]) -> Result<ParamRanges> {
        let entries: Vec<(String, f64, f64)> = entries
            .iter()
            .map(|(n, l, h)| (n.to_string(), *l, *h))
            .collect();
        ParamRanges::parse(model, &entries)
    }

    #[test]
    fn payload_moves_the_centre_of_gravity_and_keeps_the_moments_balanced() {
        let nominal = VehicleParams::thesis_half();
        let r = ranges(
            ModelKind::Half,
            &[("payload", 200.0, 200.0), ("payload_position", 0.8, 0.8)],
        )
        .unwrap();
        let laden = r.apply(&nominal, &r.draw(1));
        let (m, p, x) = (nominal.sprung_mass, 200.0, 0.8);
        assert_eq!(laden.sprung_mass, m + p);
        // The laden CG is the mass-weighted mean of the body's and the payload's positions.
        let shift = laden.cg_to_front_axle - nominal.cg_to_front_axle;
        assert!(((m + p) * shift - p * x).abs() < 1e-9);
        assert!((laden.wheelbase() - nominal.wheelbase()).abs() < 1e-12);
        // Parallel axes: the inertia about the new CG.
        let expected = nominal.pitch_inertia + m * shift * shift + p * (x - shift).powi(2);
        assert!((laden.pitch_inertia - expected).abs() < 1e-9);
        // The static loads carry the whole laden weight, the rear more.
        let (before, after) = (nominal.static_tire_loads(), laden.static_tire_loads());
        let total = |l: &[f64]| l.iter().sum::<f64>();
        assert!((total(&after) - total(&before) - p * crate::vehicle::GRAVITY).abs() < 1e-6);
        assert!(after[1] - before[1] > after[0] - before[0]);
    }

    /// A laden car sits lower on its springs, and its bump stops stay where the unladen car has
    /// them: that much less travel in compression.
    #[test]
    fn the_static_sag_takes_travel_from_the_bump_stops() {
        let options = ModelOptions {
            bump_stop_stiffness: 1e5,
            ..ModelOptions::default()
        };
        let car = Vehicle::<2, 8>::new(&VehicleParams::thesis_half(), options).unwrap();
        let r = ranges(
            ModelKind::Half,
            &[
                ("payload", 100.0, 100.0),
                ("payload_position", 0.8, 0.8),
                ("spring_stiffness", 1.2, 1.2),
            ],
        )
        .unwrap();
        let laden = r.vehicle(&car, &r.draw(0)).unwrap();
        for w in 0..2 {
            let unsprung = car.params.axles[w].unsprung_mass * crate::vehicle::GRAVITY;
            let before = (car.static_load[w] - unsprung) / car.spring_stiffness[w];
            let after = (laden.static_load[w] - unsprung) / (1.2 * car.spring_stiffness[w]);
            assert!((laden.static_sag[w] - (after - before)).abs() < 1e-12);
        }
        // Stiffer springs carry 100 kg, mostly on the rear: the front rises, the rear sags.
        assert!(
            laden.static_sag[0] < 0.0 && laden.static_sag[1] > 0.0,
            "{:?}",
            laden.static_sag
        );
        // The bump stop engages at travel_limit - sag of compression, not before.
        let limit = options.travel_limit;
        let k = laden.lane_constants::<f64>();
        assert_eq!(
            laden.bump_stop_strokes(1),
            (laden.static_sag[1] - limit, laden.static_sag[1] + limit)
        );
        let force_at = |stroke: f64| {
            // The rear wheel pushed up by -stroke, the body at rest.
            let mut s = [0.0; 8];
            s[6] = -stroke;
            let mut out = crate::vehicle::Outputs::zeroed();
            laden.eval_into_with::<f64, false>(&k, &s, &[0.0; 2], &[0.0, -stroke], &mut out);
            out.bump_stop_force[1]
        };
        let engaged = laden.static_sag[1] - limit;
        assert_eq!(force_at(engaged + 1e-4), 0.0);
        assert!(force_at(engaged - 1e-3) < 0.0);
        assert_eq!(car.bump_stop_strokes(1), (-limit, limit));
        // A sag beyond the travel limit would rest the car on its bump stops: refused.
        let heavy = ranges(
            ModelKind::Half,
            &[("payload", 0.0, 600.0), ("payload_position", 1.5, 1.5)],
        )
        .unwrap();
        let e = heavy.check(&car, 1e-3).unwrap_err().to_string();
        assert!(e.contains("bump stops") && e.contains("payload=600"), "{e}");
    }

    #[test]
    fn a_parameter_s_draw_does_not_depend_on_the_others() {
        let alone = ranges(ModelKind::Half, &[("tire_stiffness", 0.8, 1.2)]).unwrap();
        let with = ranges(
            ModelKind::Half,
            &[("payload", 0.0, 300.0), ("tire_stiffness", 0.8, 1.2)],
        )
        .unwrap();
        for key in 0..20 {
            assert_eq!(alone.draw(key)[0], with.draw(key)[1]);
        }
    }

    #[test]
    fn draws_are_within_the_ranges_deterministic_and_their_own_stream() {
        let r = ranges(
            ModelKind::Half,
            &[("tire_stiffness", 0.8, 1.2), ("payload", 0.0, 300.0)],
        )
        .unwrap();
        // Drawn in the canonical order: payload first.
        assert_eq!(
            r.info_names(),
            vec!["param_payload".to_string(), "param_tire_stiffness".into()]
        );
        let mut seen = Vec::new();
        for key in 0..200u64 {
            let values = r.draw(key);
            assert_eq!(values, r.draw(key));
            assert!((0.0..=300.0).contains(&values[0]));
            assert!((0.8..=1.2).contains(&values[1]));
            seen.push(values[0]);
        }
        let mean = seen.iter().sum::<f64>() / seen.len() as f64;
        assert!((mean - 150.0).abs() < 20.0, "{mean}");
    }

    #[test]
    fn invalid_ranges_are_refused_by_name() {
        let message =
            |entries: &[(&str, f64, f64)], model| ranges(model, entries).unwrap_err().to_string();
        assert!(message(&[("c_max", 0.9, 1.1)], ModelKind::Half).contains("unknown parameter"));
        assert!(
            message(&[("payload", 10.0, 0.0)], ModelKind::Half)
                .contains("param_ranges[\"payload\"]")
        );
        assert!(message(&[("tire_stiffness", 0.0, 1.0)], ModelKind::Half).contains("factor"));
        assert!(
            message(&[("payload_position", 0.0, 0.5)], ModelKind::Quarter).contains("quarter car")
        );
        assert!(
            message(
                &[("payload", 0.0, 1.0), ("payload", 0.0, 2.0)],
                ModelKind::Half
            )
            .contains("twice")
        );
        // A payload far behind the rear axle puts the CG off the wheelbase.
        let car =
            Vehicle::<2, 8>::new(&VehicleParams::thesis_half(), ModelOptions::linear()).unwrap();
        let r = ranges(
            ModelKind::Half,
            &[("payload", 0.0, 5000.0), ("payload_position", 0.0, 10.0)],
        )
        .unwrap();
        let e = r.check(&car, 1e-3).unwrap_err().to_string();
        assert!(
            e.contains("param_ranges") && e.contains("payload=5000"),
            "{e}"
        );
        // Stiff tyres on light wheels: beyond the RK4 step's stability.
        let r = ranges(
            ModelKind::Half,
            &[("tire_stiffness", 1.0, 1000.0), ("unsprung_mass", 0.1, 1.0)],
        )
        .unwrap();
        assert!(
            r.check(&car, 1e-3)
                .unwrap_err()
                .to_string()
                .contains("physics_dt")
        );
        let fine = ranges(ModelKind::Half, &[("tire_stiffness", 0.8, 1.2)]).unwrap();
        fine.check(&car, 1e-3).unwrap();
    }
}
