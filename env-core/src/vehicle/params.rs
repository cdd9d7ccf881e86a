//! Vehicle parameter sets (thesis Tables 5.1 and 5.2, and the full car they come from), named
//! access and validation.
//!
//! All values are SI: kg, kg*m^2, N/m, N*s/m, m. A model's parameters are its body parameters
//! (its shape's `body_parameters`) and, per axle, the [`AxleParams`] fields with the axle's
//! suffix (`spring_stiffness_front`, ...; no suffix for the quarter car's one axle). The wheels
//! of an axle share its parameters (the full car's left and right corners).

use super::ModelKind;
use crate::error::{Error, Result};

/// Standard gravity used for static loads (m/s^2).
pub const GRAVITY: f64 = 9.81;

/// Parameters of one axle: its wheels, suspension springs, tyres and controllable dampers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxleParams {
    /// Unsprung (wheel) mass M_u of each of its wheels (kg).
    pub unsprung_mass: f64,
    /// Suspension spring stiffness k_s (N/m).
    pub spring_stiffness: f64,
    /// Tyre vertical stiffness k_t (N/m).
    pub tire_stiffness: f64,
    /// Lowest damping coefficient the damper can produce, c_min (N*s/m).
    pub c_min: f64,
    /// Highest damping coefficient, c_max (N*s/m).
    pub c_max: f64,
    /// Skyhook gain c_sky (N*s/m); also the passive baseline's damping.
    pub c_sky: f64,
    /// Groundhook gain c_gnd (N*s/m).
    pub c_gnd: f64,
}

/// A complete, validated parameter set of one model. Fields a model does not have are zero.
#[derive(Clone, Debug, PartialEq)]
pub struct VehicleParams {
    /// Which model these parameters describe.
    pub model: ModelKind,
    /// Sprung (body) mass M_s (kg).
    pub sprung_mass: f64,
    /// Pitch moment of inertia I_yy about the transverse axis through the CG (kg*m^2).
    pub pitch_inertia: f64,
    /// Roll moment of inertia I_xx about the longitudinal axis through the CG (kg*m^2).
    pub roll_inertia: f64,
    /// Distance from the CG to the front axle, d_a (m).
    pub cg_to_front_axle: f64,
    /// Distance from the CG to the rear axle, d_b (m).
    pub cg_to_rear_axle: f64,
    /// Track width of the front and of the rear axle, t_f and t_r (m); the CG is on the
    /// centre line.
    pub track_width: [f64; 2],
    /// Stiffness of the front and rear anti-roll bars (N/m): each wheel of the axle feels
    /// `k_arb * (own stroke - other stroke)`, the bar's torsion seen at the wheel; 0 for none.
    pub anti_roll_stiffness: [f64; 2],
    /// Front axle (the only axle of the quarter car), then rear axle.
    pub axles: [AxleParams; 2],
}

/// The per-axle parameter names.
const AXLE_FIELDS: [&str; 7] = [
    "unsprung_mass",
    "spring_stiffness",
    "tire_stiffness",
    "c_min",
    "c_max",
    "c_sky",
    "c_gnd",
];

impl AxleParams {
    fn field_mut(&mut self, field: &str) -> Option<&mut f64> {
        Some(match field {
            "unsprung_mass" => &mut self.unsprung_mass,
            "spring_stiffness" => &mut self.spring_stiffness,
            "tire_stiffness" => &mut self.tire_stiffness,
            "c_min" => &mut self.c_min,
            "c_max" => &mut self.c_max,
            "c_sky" => &mut self.c_sky,
            "c_gnd" => &mut self.c_gnd,
            _ => return None,
        })
    }
}

/// The axles of Blanchard's full car that the thesis' Table 5.2 lists (front, rear).
const BLANCHARD_AXLES: [AxleParams; 2] = [
    AxleParams {
        unsprung_mass: 40.0,
        spring_stiffness: 19_960.0,
        tire_stiffness: 175_500.0,
        c_min: 258.0,
        c_max: 2_838.0,
        c_sky: 1_290.0,
        c_gnd: 1_290.0,
    },
    AxleParams {
        unsprung_mass: 35.5,
        spring_stiffness: 17_500.0,
        tire_stiffness: 175_500.0,
        c_min: 324.0,
        c_max: 3_564.0,
        c_sky: 1_620.0,
        c_gnd: 1_620.0,
    },
];

impl VehicleParams {
    /// Thesis Table 5.1: 2-DOF quarter car (Blanchard's front corner, a quarter of the body).
    pub fn thesis_quarter() -> Self {
        let front = BLANCHARD_AXLES[0];
        Self {
            model: ModelKind::Quarter,
            sprung_mass: 365.0,
            pitch_inertia: 0.0,
            roll_inertia: 0.0,
            cg_to_front_axle: 0.0,
            cg_to_rear_axle: 0.0,
            track_width: [0.0; 2],
            anti_roll_stiffness: [0.0; 2],
            axles: [front, front],
        }
    }

    /// Thesis Table 5.2: 4-DOF half car (half of Blanchard's full car).
    pub fn thesis_half() -> Self {
        Self {
            model: ModelKind::Half,
            sprung_mass: 730.0,
            pitch_inertia: 1_230.0,
            roll_inertia: 0.0,
            cg_to_front_axle: 1.011,
            cg_to_rear_axle: 1.803,
            track_width: [0.0; 2],
            anti_roll_stiffness: [0.0; 2],
            axles: BLANCHARD_AXLES,
        }
    }

    /// The 7-DOF full car the thesis' half car is half of (thesis section 5.4.2: "the sprung
    /// mass and pitch moment of inertia of the full car model in [29] have been reduced to
    /// half and other parameters are kept same"): M_s = 2 x 730 kg, I_yy = 2 x 1230 kg m^2,
    /// the corner values of Table 5.2 at both corners of each axle, d_a, d_b of Table 5.2.
    /// The thesis does not give the roll inertia or the track widths; I_xx = 460 kg m^2 and
    /// t_f = t_r = 1.5 m are the values of the same full vehicle in Ikenaga, Lewis, Campos and
    /// Davis, "Active suspension control of ground vehicle based on a full-vehicle model",
    /// Proc. American Control Conference 2000, pp. 4019-4024 (whose masses, stiffnesses,
    /// damping and CG distances are those of Table 5.2 and its doubling). No anti-roll bars.
    pub fn thesis_full() -> Self {
        Self {
            model: ModelKind::Full,
            sprung_mass: 1_460.0,
            pitch_inertia: 2_460.0,
            roll_inertia: 460.0,
            cg_to_front_axle: 1.011,
            cg_to_rear_axle: 1.803,
            track_width: [1.5, 1.5],
            anti_roll_stiffness: [0.0; 2],
            axles: BLANCHARD_AXLES,
        }
    }

    /// Names of the presets.
    pub const PRESETS: [&'static str; 3] = ["thesis_quarter", "thesis_half", "thesis_full"];

    /// Look a preset up by name, checking it describes `model`.
    pub fn preset(name: &str, model: ModelKind) -> Result<Self> {
        let params = match name {
            "thesis_quarter" => Self::thesis_quarter(),
            "thesis_half" => Self::thesis_half(),
            "thesis_full" => Self::thesis_full(),
            other => {
                return Err(Error::invalid(
                    "preset",
                    format!(
                        "unknown preset {other:?}; known presets: {:?}",
                        Self::PRESETS
                    ),
                ));
            }
        };
        if params.model != model {
            return Err(Error::invalid(
                "preset",
                format!(
                    "preset {name:?} is a {} car preset, but the model is the {} car",
                    params.model.name(),
                    model.name()
                ),
            ));
        }
        Ok(params)
    }

    /// Number of wheels of this model.
    pub fn n_wheels(&self) -> usize {
        self.model.n_wheels()
    }

    /// The parameters of wheel `w`'s axle.
    pub fn axle_of_wheel(&self, w: usize) -> &AxleParams {
        &self.axles[self.model.shape().wheel_axle[w]]
    }

    /// Wheelbase d_a + d_b (m); zero for the quarter car.
    pub fn wheelbase(&self) -> f64 {
        if self.model.shape().axle_suffixes.len() > 1 {
            self.cg_to_front_axle + self.cg_to_rear_axle
        } else {
            0.0
        }
    }

    /// The parameter names accepted by [`VehicleParams::set`] for this model, in a stable order:
    /// the body parameters, then the axle fields of each axle.
    pub fn names(&self) -> Vec<String> {
        let shape = self.model.shape();
        let mut names: Vec<String> = shape
            .body_parameters
            .iter()
            .map(|s| s.to_string())
            .collect();
        for suffix in shape.axle_suffixes {
            names.extend(AXLE_FIELDS.iter().map(|f| format!("{f}{suffix}")));
        }
        names
    }

    /// The slot of the named parameter, if this model has it.
    fn slot(&mut self, name: &str) -> Option<&mut f64> {
        let shape = self.model.shape();
        for (axle, suffix) in shape.axle_suffixes.iter().enumerate() {
            if let Some(field) = name.strip_suffix(suffix)
                && AXLE_FIELDS.contains(&field)
            {
                return self.axles[axle].field_mut(field);
            }
        }
        if !shape.body_parameters.contains(&name) {
            return None;
        }
        Some(match name {
            "sprung_mass" => &mut self.sprung_mass,
            "pitch_inertia" => &mut self.pitch_inertia,
            "roll_inertia" => &mut self.roll_inertia,
            "cg_to_front_axle" => &mut self.cg_to_front_axle,
            "cg_to_rear_axle" => &mut self.cg_to_rear_axle,
            "track_width_front" => &mut self.track_width[0],
            "track_width_rear" => &mut self.track_width[1],
            "anti_roll_stiffness_front" => &mut self.anti_roll_stiffness[0],
            "anti_roll_stiffness_rear" => &mut self.anti_roll_stiffness[1],
            _ => return None,
        })
    }

    /// Value of the named parameter.
    pub fn get(&self, name: &str) -> Result<f64> {
        let mut copy = self.clone();
        copy.slot(name)
            .map(|v| *v)
            .ok_or_else(|| self.unknown(name))
    }

    /// Set the named parameter (not validated until [`VehicleParams::validate`]).
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        match self.slot(name) {
            Some(slot) => {
                *slot = value;
                Ok(())
            }
            None => Err(self.unknown(name)),
        }
    }

    fn unknown(&self, name: &str) -> Error {
        Error::invalid(
            format!("params[{name:?}]"),
            format!(
                "unknown parameter for the {} car; known: {}",
                self.model.name(),
                self.names().join(", ")
            ),
        )
    }

    /// Apply named overrides, then validate.
    pub fn with_overrides(mut self, overrides: &[(String, f64)]) -> Result<Self> {
        for (name, value) in overrides {
            self.set(name, *value)?;
        }
        self.validate()?;
        Ok(self)
    }

    /// Check physical consistency: positive masses, inertias, stiffnesses, lever arms and
    /// track widths; non-negative anti-roll stiffness; 0 <= c_min <= c_max; non-negative
    /// skyhook and groundhook gains.
    pub fn validate(&self) -> Result<()> {
        let check = |name: &str, v: f64, zero_allowed: bool| -> Result<()> {
            if v.is_finite() && (v > 0.0 || (zero_allowed && v == 0.0)) {
                Ok(())
            } else {
                Err(Error::invalid(
                    format!("params[{name:?}]"),
                    format!(
                        "must be a finite number {} 0, got {v}",
                        if zero_allowed { ">=" } else { ">" }
                    ),
                ))
            }
        };
        let shape = self.model.shape();
        for name in shape.body_parameters {
            let value = self.get(name)?;
            check(name, value, name.starts_with("anti_roll"))?;
        }
        for (axle, suffix) in self.axles.iter().zip(shape.axle_suffixes) {
            check(&format!("unsprung_mass{suffix}"), axle.unsprung_mass, false)?;
            check(
                &format!("spring_stiffness{suffix}"),
                axle.spring_stiffness,
                false,
            )?;
            check(
                &format!("tire_stiffness{suffix}"),
                axle.tire_stiffness,
                false,
            )?;
            check(&format!("c_min{suffix}"), axle.c_min, true)?;
            check(&format!("c_max{suffix}"), axle.c_max, true)?;
            check(&format!("c_sky{suffix}"), axle.c_sky, true)?;
            check(&format!("c_gnd{suffix}"), axle.c_gnd, true)?;
            if axle.c_min > axle.c_max {
                return Err(Error::invalid(
                    format!("params[\"c_min{suffix}\"]"),
                    format!(
                        "must be <= c_max{suffix} ({}), got {}",
                        axle.c_max, axle.c_min
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Static tyre load of each wheel (N), front first: the weight the tyre carries at rest
    /// (the body's weight shared by the axles in proportion to the CG's position, equally
    /// between an axle's wheels, plus the wheel's own).
    pub fn static_tire_loads(&self) -> Vec<f64> {
        let shape = self.model.shape();
        if shape.wheels == 1 {
            return vec![(self.sprung_mass + self.axles[0].unsprung_mass) * GRAVITY];
        }
        let body = self.sprung_mass * GRAVITY;
        let axle_share = match shape.axle_suffixes.len() {
            1 => [body, 0.0],
            _ => {
                let wheelbase = self.wheelbase();
                [
                    body * self.cg_to_rear_axle / wheelbase,
                    body * self.cg_to_front_axle / wheelbase,
                ]
            }
        };
        (0..shape.wheels)
            .map(|w| {
                let axle = shape.wheel_axle[w];
                let wheels_on_axle = shape.wheel_axle.iter().filter(|a| **a == axle).count();
                axle_share[axle] / wheels_on_axle as f64 + self.axles[axle].unsprung_mass * GRAVITY
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_match_tables() {
        let q = VehicleParams::thesis_quarter();
        q.validate().unwrap();
        assert_eq!(q.get("c_max").unwrap(), 2838.0);
        let h = VehicleParams::thesis_half();
        h.validate().unwrap();
        assert_eq!(h.get("c_max_rear").unwrap(), 3564.0);
        assert_eq!(h.get("cg_to_rear_axle").unwrap(), 1.803);
        assert!((h.wheelbase() - 2.814).abs() < 1e-12);
        let f = VehicleParams::thesis_full();
        f.validate().unwrap();
        assert_eq!(f.get("sprung_mass").unwrap(), 2.0 * h.sprung_mass);
        assert_eq!(f.get("pitch_inertia").unwrap(), 2.0 * h.pitch_inertia);
        assert_eq!(f.get("track_width_rear").unwrap(), 1.5);
        assert_eq!(f.axles, h.axles);
    }

    #[test]
    fn every_name_roundtrips() {
        for p in [
            VehicleParams::thesis_quarter(),
            VehicleParams::thesis_half(),
            VehicleParams::thesis_full(),
        ] {
            for name in p.names() {
                let mut q = p.clone();
                let v = q.get(&name).unwrap();
                q.set(&name, v * 2.0 + 1.0).unwrap();
                assert_eq!(q.get(&name).unwrap(), v * 2.0 + 1.0, "{name}");
            }
        }
        assert!(VehicleParams::thesis_half().get("roll_inertia").is_err());
        assert_eq!(VehicleParams::thesis_full().names().len(), 9 + 2 * 7);
    }

    #[test]
    fn invalid_values_name_the_parameter() {
        let err = VehicleParams::thesis_half()
            .with_overrides(&[("c_min_front".into(), 5000.0)])
            .unwrap_err();
        assert!(err.name.contains("c_min_front"), "{err}");
        let err = VehicleParams::thesis_quarter()
            .with_overrides(&[("sprung_mass".into(), -1.0)])
            .unwrap_err();
        assert!(err.name.contains("sprung_mass"));
        let err = VehicleParams::thesis_quarter()
            .with_overrides(&[("pitch_inertia".into(), 1.0)])
            .unwrap_err();
        assert!(err.message.contains("unknown"));
        assert!(VehicleParams::preset("thesis_half", ModelKind::Quarter).is_err());
        let err = VehicleParams::thesis_full()
            .with_overrides(&[("anti_roll_stiffness_front".into(), -1.0)])
            .unwrap_err();
        assert!(err.name.contains("anti_roll_stiffness_front"));
        VehicleParams::thesis_full()
            .with_overrides(&[("anti_roll_stiffness_front".into(), 0.0)])
            .unwrap();
    }

    #[test]
    fn static_loads_sum_to_weight() {
        for p in [VehicleParams::thesis_half(), VehicleParams::thesis_full()] {
            let loads = p.static_tire_loads();
            let shape = p.model.shape();
            let wheels: f64 = (0..shape.wheels)
                .map(|w| p.axle_of_wheel(w).unsprung_mass)
                .sum();
            let total = (p.sprung_mass + wheels) * GRAVITY;
            assert!((loads.iter().sum::<f64>() - total).abs() < 1e-9);
        }
        let full = VehicleParams::thesis_full().static_tire_loads();
        assert_eq!(full[0], full[1]);
        assert_eq!(full[2], full[3]);
    }
}
