//! The per-damper laws of thesis chapter 4 and the beyond-thesis laws ADD and mixed SH-ADD.

use super::{DamperConstants, DamperSignals, STROKE_VELOCITY_EPSILON};
use crate::error::{Error, Result};
use crate::real::Real;

/// The kind of a per-damper semi-active control law, with its parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LawKind {
    /// Constant damping `c_passive` (default: each axle's c_sky, 1290 / 1620 N*s/m).
    Passive {
        /// Damping of every damper (N*s/m); `None` for each axle's c_sky.
        c_passive: Option<f64>,
    },
    /// On-off skyhook, eq 4.9 (quarter), 4.14-4.15 (half).
    SkyhookOnOff,
    /// Continuous skyhook, eq 4.7 (quarter), 4.20-4.21 (half).
    SkyhookContinuous,
    /// On-off groundhook, eq 4.48 (quarter), 4.49-4.50 (half).
    GroundhookOnOff,
    /// Continuous groundhook, eq 4.46 (quarter), 4.55-4.56 (half), sign-corrected unless
    /// `printed_sign` (see [`Law::damping`]).
    GroundhookContinuous {
        /// Use the ratio exactly as printed, `+c_gnd x2_dot / V_rel`, which is never positive
        /// where its condition holds, so the law degenerates to constant c_min (this is what
        /// the thesis' continuous-groundhook figures show).
        printed_sign: bool,
    },
    /// On-off balance, eq 4.28 (quarter), 4.34-4.35 (half).
    BalanceOnOff,
    /// Continuous balance, eq 4.31 (quarter), 4.38-4.39 (half).
    BalanceContinuous,
    /// HY-SH-GH, eq 4.57: alpha * on-off skyhook + (1 - alpha) * on-off groundhook.
    HybridShGh {
        /// Skyhook weight (Table 6.1: 0.85).
        alpha: f64,
    },
    /// HY-SH-B, eq 4.58: beta * on-off skyhook + (1 - beta) * on-off balance.
    HybridShB {
        /// Skyhook weight (Table 6.1: 0.4).
        beta: f64,
    },
    /// HY-GH-B, eq 4.59: gamma * on-off groundhook + (1 - gamma) * on-off balance.
    HybridGhB {
        /// Groundhook weight (Table 6.1: 0.45).
        gamma: f64,
    },
    /// HY-SH-GH-B, eq 4.60 as printed:
    /// delta * skyhook - mu * groundhook + (1 - delta - mu) * balance (on-off forms).
    HybridShGhB {
        /// Skyhook weight (Table 6.1: 0.65).
        delta: f64,
        /// Groundhook weight, entering with the printed minus sign (Table 6.1: 0.15).
        mu: f64,
    },
    /// Acceleration-driven damper (Savaresi et al., ASME JDSMC 2005): c_max when the body
    /// acceleration and the stroke velocity have the same sign, else c_min.
    Add,
    /// Mixed skyhook / ADD (Savaresi & Spelta, ASME JDSMC 2007).
    MixedShAdd {
        /// Switching constant alpha (s); the crossover between skyhook-like (low frequency) and
        /// ADD-like (high frequency) behaviour is near 1/alpha rad/s.
        alpha: f64,
    },
}

/// What a law reads from the observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LawNeeds {
    /// The signals measured at each damper (the sensor observation).
    Sensors,
    /// The full physical state and the tyre deflections (`observation_mode="full"`).
    FullState,
    /// The full state and the road preview (`observation_mode="full"`, `preview_distance > 0`).
    Preview,
}

/// Where a law comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LawFamily {
    /// The thesis' chapter 4 (and the passive car).
    Thesis,
    /// The literature beyond the thesis.
    BeyondThesis,
}

/// One parameter of a law: its name, default and the closed range allowed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawParameter {
    /// Its name in `controller_params`.
    pub name: &'static str,
    /// Its default; NaN where the default is a vehicle parameter (see `doc`).
    pub default: f64,
    /// Lowest value allowed.
    pub low: f64,
    /// Highest value allowed.
    pub high: f64,
    /// Whether it must be a whole number (a flag).
    pub integer: bool,
    /// What it is, with its unit.
    pub doc: &'static str,
}

const fn weight(name: &'static str, default: f64, doc: &'static str) -> LawParameter {
    LawParameter {
        name,
        default,
        low: 0.0,
        high: 1.0,
        integer: false,
        doc,
    }
}

/// The clipped LQR's cost of the actuator force, and the same parameter of the laws built on it.
const FORCE_WEIGHT: LawParameter = LawParameter {
    name: "force_weight",
    default: 1e-8,
    low: 0.0,
    high: f64::INFINITY,
    integer: false,
    doc: "cost of the actuator force (per N^2)",
};
const FORCE_WEIGHT_AS_LQR: LawParameter = LawParameter {
    doc: "cost of the actuator force (per N^2), as for clipped_lqr",
    ..FORCE_WEIGHT
};

/// One entry of the law registry: what `describe()` shows, what the law needs, how it is built.
#[derive(Clone, Copy, Debug)]
pub struct LawSpec {
    /// Canonical name.
    pub name: &'static str,
    /// Thesis equations (or the literature reference).
    pub equations: &'static str,
    /// One-sentence definition.
    pub summary: &'static str,
    /// Parameters, with their defaults.
    pub parameters: &'static [LawParameter],
    /// Signals the law reads, in words.
    pub signals: &'static str,
    /// What the law needs from the observation.
    pub needs: LawNeeds,
    /// Where it comes from.
    pub family: LawFamily,
    /// Build the law from its parameters (in `parameters` order, resolved and validated);
    /// `None` for a law designed outside the hot path (the clipped LQR, whose gain is solved
    /// with scipy and given as `lqr_gain`).
    pub build: Option<fn(&[f64]) -> LawKind>,
}

/// Default switching constant of mixed SH-ADD (s): crossover at 1/alpha = 20 rad/s (3.2 Hz).
///
/// Chosen near the geometric mean of the body (about 7.4 rad/s) and wheel-hop (about 70 rad/s)
/// frequencies of the thesis vehicles, sqrt(7.4 * 70) = 23 rad/s, where skyhook (good below)
/// and ADD (good above) trade places; a sweep of alpha from 0.01 to 0.3 s over ISO classes A-D
/// at 40-100 km/h (4 seeds each, outside the benchmark's seeds) gave the best mean reward at
/// 0.05 s (-1614 per episode, against -1664 at 0.01 s and -1669 at 0.3 s), while comfort alone
/// keeps improving towards larger alpha.
pub const MIXED_SH_ADD_DEFAULT_ALPHA: f64 = 0.05;

/// Every law, in the benchmark's order: the thesis' (passive and chapter 4, with the weights
/// of Table 6.1), then ADD, mixed SH-ADD, the clipped LQR and the clipped LQG (the LQR on a
/// Kalman filter's estimate from the sensors, [`super::lqg`]). The one registry that Rust
/// (`simulate()`, the baseline policies) and Python (`suspension_gym.baselines`) read.
pub const LAWS: &[LawSpec] = &[
    LawSpec {
        name: "passive",
        equations: "thesis eqs 2.8-2.11 (passive model); damping c_passive",
        summary: "Constant damping; the thesis does not state it, we use each axle's c_sky (1290 / 1620 N*s/m) unless c_passive is given.",
        parameters: &[LawParameter {
            name: "c_passive",
            default: f64::NAN,
            low: 0.0,
            high: f64::INFINITY,
            integer: false,
            doc: "damping of every damper (N*s/m); default: each axle's c_sky",
        }],
        signals: "none",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|p| LawKind::Passive {
            c_passive: (!p[0].is_nan()).then_some(p[0]),
        }),
    },
    LawSpec {
        name: "skyhook_on_off",
        equations: "eq 4.9; half car 4.14-4.15",
        summary: "c_max if V_abs * V_rel >= 0, else c_min.",
        parameters: &[],
        signals: "body velocity, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|_| LawKind::SkyhookOnOff),
    },
    LawSpec {
        name: "skyhook_continuous",
        equations: "eq 4.7; half car 4.20-4.21",
        summary: "clip(c_sky * V_abs / V_rel) if V_abs * V_rel >= 0, else c_min (c_min when |V_rel| < 1e-6 m/s).",
        parameters: &[],
        signals: "body velocity, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|_| LawKind::SkyhookContinuous),
    },
    LawSpec {
        name: "groundhook_on_off",
        equations: "eq 4.48; half car 4.49-4.50",
        summary: "c_max if -x2_dot * V_rel >= 0, else c_min.",
        parameters: &[],
        signals: "wheel velocity, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|_| LawKind::GroundhookOnOff),
    },
    LawSpec {
        name: "groundhook_continuous",
        equations: "eq 4.46; half car 4.55-4.56 (sign-corrected)",
        summary: "clip(-c_gnd * x2_dot / V_rel) if -x2_dot * V_rel >= 0, else c_min. The printed ratio c_gnd*x2_dot/V_rel is <= 0 wherever its condition holds, which always gives c_min; the minus sign makes the damper imitate a groundhook force on the wheel. printed_sign=1 restores the printed form.",
        parameters: &[LawParameter {
            name: "printed_sign",
            default: 0.0,
            low: 0.0,
            high: 1.0,
            integer: true,
            doc: "1: eq 4.46 exactly as printed (always c_min); 0: sign-corrected",
        }],
        signals: "wheel velocity, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|p| LawKind::GroundhookContinuous {
            printed_sign: p[0] == 1.0,
        }),
    },
    LawSpec {
        name: "balance_on_off",
        equations: "eq 4.28; half car 4.34-4.35",
        summary: "c_max if D_rel * V_rel <= 0, else c_min.",
        parameters: &[],
        signals: "stroke, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|_| LawKind::BalanceOnOff),
    },
    LawSpec {
        name: "balance_continuous",
        equations: "eq 4.31; half car 4.38-4.39",
        summary: "clip(-k_s * D_rel / V_rel) if D_rel * V_rel <= 0, else c_min (c_min when |V_rel| < 1e-6 m/s).",
        parameters: &[],
        signals: "stroke, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|_| LawKind::BalanceContinuous),
    },
    LawSpec {
        name: "hybrid_sh_gh",
        equations: "eq 4.57, Table 6.1",
        summary: "clip(alpha * c_SH + (1 - alpha) * c_GH) with the on-off skyhook and groundhook coefficients.",
        parameters: &[weight("alpha", 0.85, "skyhook weight (Table 6.1)")],
        signals: "body, wheel and stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|p| LawKind::HybridShGh { alpha: p[0] }),
    },
    LawSpec {
        name: "hybrid_sh_b",
        equations: "eq 4.58, Table 6.1",
        summary: "clip(beta * c_SH + (1 - beta) * c_B) with the on-off skyhook and balance coefficients.",
        parameters: &[weight("beta", 0.4, "skyhook weight (Table 6.1)")],
        signals: "body velocity, stroke, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|p| LawKind::HybridShB { beta: p[0] }),
    },
    LawSpec {
        name: "hybrid_gh_b",
        equations: "eq 4.59, Table 6.1",
        summary: "clip(gamma * c_GH + (1 - gamma) * c_B) with the on-off groundhook and balance coefficients.",
        parameters: &[weight("gamma", 0.45, "groundhook weight (Table 6.1)")],
        signals: "wheel velocity, stroke, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|p| LawKind::HybridGhB { gamma: p[0] }),
    },
    LawSpec {
        name: "hybrid_sh_gh_b",
        equations: "eq 4.60 (as printed, with its minus sign), Table 6.1",
        summary: "clip(delta * c_SH - mu * c_GH + (1 - delta - mu) * c_B) with the on-off coefficients.",
        parameters: &[
            weight("delta", 0.65, "skyhook weight (Table 6.1)"),
            weight(
                "mu",
                0.15,
                "groundhook weight, with the printed minus sign (Table 6.1)",
            ),
        ],
        signals: "body, wheel and stroke velocity, stroke",
        needs: LawNeeds::Sensors,
        family: LawFamily::Thesis,
        build: Some(|p| LawKind::HybridShGhB {
            delta: p[0],
            mu: p[1],
        }),
    },
    LawSpec {
        name: "add",
        equations: "Savaresi, Silani, Bittanti, ASME JDSMC 127 (2005)",
        summary: "c_max if body acceleration * V_rel > 0, else c_min.",
        parameters: &[],
        signals: "body acceleration, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::BeyondThesis,
        build: Some(|_| LawKind::Add),
    },
    LawSpec {
        name: "mixed_sh_add",
        equations: "Savaresi, Spelta, ASME JDSMC 129 (2007)",
        summary: "c_max if [v^2 - alpha^2 a^2 <= 0 and a * V_rel > 0] or [v^2 - alpha^2 a^2 > 0 and v * V_rel > 0], else c_min (v, a: body velocity and acceleration at the mount).",
        parameters: &[LawParameter {
            name: "alpha",
            default: MIXED_SH_ADD_DEFAULT_ALPHA,
            low: 0.0,
            high: f64::INFINITY,
            integer: false,
            doc: "switching constant (s): crossover near 1/alpha rad/s",
        }],
        signals: "body velocity, body acceleration, stroke velocity",
        needs: LawNeeds::Sensors,
        family: LawFamily::BeyondThesis,
        build: Some(|p| LawKind::MixedShAdd { alpha: p[0] }),
    },
    LawSpec {
        name: "clipped_lqr",
        equations: "LQR on the linear active suspension (thesis eqs 2.17-2.20 with u in place of F_d)",
        summary: "u = -K (x - x_eq(road)) from the continuous-time Riccati equation of the cost weights * (heave acc^2, pitch acc^2, tyre load ratio^2, (stroke/travel)^2) + force_weight * u^2, with the cross terms acceleration weighting brings; c = clip(u / V_rel) where u * V_rel > 0, else c_min.",
        parameters: &[FORCE_WEIGHT],
        signals: "full state and tyre deflections (observation_mode='full')",
        needs: LawNeeds::FullState,
        family: LawFamily::BeyondThesis,
        build: None,
    },
    LawSpec {
        name: "clipped_preview_lqr",
        equations: "Tomizuka, ASME JDSMC 98 (1976); Hac, Vehicle System Dynamics 21 (1992): LQR with the previewed road velocity as a known disturbance",
        summary: "u = -K (x - x_eq(road)) - sum_k G_k p_k: clipped_lqr's K and cost, plus a gain per previewed road sample p_k (the observation's preview entries), from the same Riccati solution: the road between the samples linear, its velocity beyond the preview zero in expectation; clipped as clipped_lqr. With no preview it is clipped_lqr.",
        parameters: &[FORCE_WEIGHT_AS_LQR],
        signals: "full state, tyre deflections and the road preview (observation_mode='full', preview_distance > 0)",
        needs: LawNeeds::Preview,
        family: LawFamily::BeyondThesis,
        build: None,
    },
    LawSpec {
        name: "clipped_lqg",
        equations: "clipped_lqr on a steady-state Kalman filter's estimate; road velocity as white noise of intensity 2 pi^2 Gd(n0) n0^2 V (thesis eq 5.5 with w = 2, ISO 8608)",
        summary: "The clipped LQR applied to the deviation from equilibrium estimated from the sensor observation: each control step the filter predicts with the model's equations under the damping in effect and corrects with the steady-state Kalman gain (designed with scipy for the road class and speed); the estimate is kept per environment and reset at each episode start.",
        parameters: &[
            FORCE_WEIGHT_AS_LQR,
            LawParameter {
                name: "process_noise_scale",
                default: 1.0,
                low: 0.0,
                high: f64::INFINITY,
                integer: false,
                doc: "factor on the road-velocity noise intensity the filter is designed for",
            },
            LawParameter {
                name: "measurement_noise_scale",
                default: 1.0,
                low: 0.0,
                high: f64::INFINITY,
                integer: false,
                doc: "factor on the sensor noise standard deviations the filter is designed for",
            },
        ],
        signals: "the sensor observation: body, stroke and wheel velocity, stroke, body acceleration, damping in effect",
        needs: LawNeeds::Sensors,
        family: LawFamily::BeyondThesis,
        build: None,
    },
];

/// The registry entry of the law called `name`.
pub fn law_spec(name: &str) -> Result<&'static LawSpec> {
    LAWS.iter().find(|spec| spec.name == name).ok_or_else(|| {
        Error::invalid(
            "controller",
            format!(
                "unknown control law {name:?}; known: {}",
                LAWS.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
            ),
        )
    })
}

/// A per-damper semi-active control law with its parameters.
#[derive(Clone, Copy, Debug)]
pub struct Law {
    /// The law and its parameters.
    pub kind: LawKind,
    spec: &'static LawSpec,
}

impl PartialEq for Law {
    fn eq(&self, other: &Self) -> bool {
        self.kind == other.kind && self.spec.name == other.spec.name
    }
}

impl Law {
    /// Build the law called `name` with parameter overrides: unknown parameters, non-finite
    /// values and values outside the registry's ranges are rejected, naming the parameter.
    pub fn from_name(name: &str, overrides: &[(String, f64)]) -> Result<Self> {
        let spec = law_spec(name)?;
        let build = spec.build.ok_or_else(|| {
            Error::invalid(
                "controller",
                format!("{name} is designed, not a per-damper law: give its gain as lqr_gain"),
            )
        })?;
        let known: Vec<&str> = spec.parameters.iter().map(|p| p.name).collect();
        for (key, value) in overrides {
            if !known.contains(&key.as_str()) {
                return Err(Error::invalid(
                    format!("controller_params[{key:?}]"),
                    format!(
                        "law {name:?} has {}",
                        if known.is_empty() {
                            "no parameters".to_string()
                        } else {
                            format!("parameters {known:?}")
                        }
                    ),
                ));
            }
            if !value.is_finite() {
                return Err(Error::invalid(
                    format!("controller_params[{key:?}]"),
                    format!("must be finite, got {value}"),
                ));
            }
        }
        let mut values = Vec::with_capacity(spec.parameters.len());
        for parameter in spec.parameters {
            let given = overrides
                .iter()
                .rev()
                .find(|(k, _)| k == parameter.name)
                .map(|(_, v)| *v);
            if let Some(v) = given {
                let in_range = v >= parameter.low && v <= parameter.high;
                if !in_range || (parameter.integer && v.fract() != 0.0) {
                    let allowed = if parameter.integer {
                        format!(
                            "a whole number from {} to {}",
                            parameter.low, parameter.high
                        )
                    } else {
                        format!("in [{}, {}]", parameter.low, parameter.high)
                    };
                    return Err(Error::invalid(
                        format!("controller_params[{:?}]", parameter.name),
                        format!("must be {allowed}, got {v}"),
                    ));
                }
            }
            values.push(given.unwrap_or(parameter.default));
        }
        Ok(Self {
            kind: build(&values),
            spec,
        })
    }

    /// Canonical name.
    pub fn name(&self) -> &'static str {
        self.spec.name
    }

    /// The registry entry.
    pub fn spec(&self) -> &'static LawSpec {
        self.spec
    }

    /// Damping coefficient (N*s/m) to command for one damper, always in [c_min, c_max].
    #[inline(always)]
    pub fn damping<T: Real>(&self, k: &DamperConstants, s: &DamperSignals<T>) -> T {
        let zero = T::splat(0.0);
        let c_min = T::splat(k.c_min);
        let c_max = T::splat(k.c_max);
        let clip = |c: T| c.clamp_to(c_min, c_max);
        // On-off forms.
        let skyhook = || T::select((s.body_velocity * s.stroke_velocity).ge(zero), c_max, c_min); // eq 4.9
        let groundhook = || {
            T::select(
                (-s.wheel_velocity * s.stroke_velocity).ge(zero),
                c_max,
                c_min,
            )
        }; // eq 4.48
        let balance = || T::select((s.stroke * s.stroke_velocity).le(zero), c_max, c_min); // eq 4.28
        // A continuous law: clip(numerator / V_rel) where `condition` holds and V_rel is not ~0.
        let continuous = |condition: T::Mask, numerator: T| {
            let usable = T::and(
                condition,
                s.stroke_velocity
                    .abs()
                    .gt(T::splat(STROKE_VELOCITY_EPSILON)),
            );
            let denominator = T::select(usable, s.stroke_velocity, T::splat(1.0));
            T::select(usable, clip(numerator / denominator), c_min)
        };
        match self.kind {
            LawKind::Passive { c_passive } => clip(T::splat(c_passive.unwrap_or(k.c_sky))),
            LawKind::SkyhookOnOff => skyhook(),
            // eq 4.7: max[c_min, min(c_sky V_abs / V_rel, c_max)] if V_abs V_rel >= 0.
            LawKind::SkyhookContinuous => continuous(
                (s.body_velocity * s.stroke_velocity).ge(zero),
                s.body_velocity * k.c_sky,
            ),
            LawKind::GroundhookOnOff => groundhook(),
            // eq 4.46 with the sign that makes F_d = -c_gnd x2_dot (the groundhook force on the
            // wheel); as printed (+c_gnd x2_dot / V_rel) the ratio is never positive where the
            // condition holds.
            LawKind::GroundhookContinuous { printed_sign } => {
                let sign = if printed_sign { 1.0 } else { -1.0 };
                continuous(
                    (-s.wheel_velocity * s.stroke_velocity).ge(zero),
                    s.wheel_velocity * (sign * k.c_gnd),
                )
            }
            LawKind::BalanceOnOff => balance(),
            // eq 4.31: max[c_min, min(-k_s D_rel / V_rel, c_max)] if D_rel V_rel <= 0.
            LawKind::BalanceContinuous => continuous(
                (s.stroke * s.stroke_velocity).le(zero),
                -s.stroke * k.spring_stiffness,
            ),
            // eqs 4.57-4.60: F = sum(weight * c_onoff * V_rel), i.e. the weighted coefficients.
            LawKind::HybridShGh { alpha } => clip(skyhook() * alpha + groundhook() * (1.0 - alpha)),
            LawKind::HybridShB { beta } => clip(skyhook() * beta + balance() * (1.0 - beta)),
            LawKind::HybridGhB { gamma } => clip(groundhook() * gamma + balance() * (1.0 - gamma)),
            LawKind::HybridShGhB { delta, mu } => {
                clip(skyhook() * delta - groundhook() * mu + balance() * (1.0 - delta - mu))
            }
            LawKind::Add => T::select(
                (s.body_acceleration * s.stroke_velocity).gt(zero),
                c_max,
                c_min,
            ),
            LawKind::MixedShAdd { alpha } => {
                let v = s.body_velocity;
                let a = s.body_acceleration;
                let add_region = (v * v - a * a * (alpha * alpha)).le(zero);
                let add_on = T::and(add_region, (a * s.stroke_velocity).gt(zero));
                let sky_on = T::and(
                    (v * v - a * a * (alpha * alpha)).gt(zero),
                    (v * s.stroke_velocity).gt(zero),
                );
                T::select(T::or(add_on, sky_on), c_max, c_min)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::real::Lanes;
    use proptest::prelude::*;

    const K: DamperConstants = DamperConstants {
        c_min: 258.0,
        c_max: 2838.0,
        c_sky: 1290.0,
        c_gnd: 1290.0,
        spring_stiffness: 19960.0,
    };

    fn all_laws() -> Vec<Law> {
        let mut laws: Vec<Law> = per_damper_names()
            .map(|n| Law::from_name(n, &[]).unwrap())
            .collect();
        laws.push(
            Law::from_name("groundhook_continuous", &[("printed_sign".into(), 1.0)]).unwrap(),
        );
        laws
    }

    fn per_damper_names() -> impl Iterator<Item = &'static str> {
        LAWS.iter().filter(|s| s.build.is_some()).map(|s| s.name)
    }

    fn law(name: &str) -> Law {
        Law::from_name(name, &[]).unwrap()
    }

    fn sig(v: f64, vr: f64, d: f64, v2: f64, a: f64) -> DamperSignals<f64> {
        DamperSignals {
            body_velocity: v,
            stroke_velocity: vr,
            stroke: d,
            wheel_velocity: v2,
            body_acceleration: a,
        }
    }

    /// Plain scalar restatements of the definitions, written independently of `damping`.
    fn reference(law: &Law, s: &DamperSignals<f64>) -> f64 {
        let (lo, hi) = (K.c_min, K.c_max);
        let sh = if s.body_velocity * s.stroke_velocity >= 0.0 {
            hi
        } else {
            lo
        };
        let gh = if -s.wheel_velocity * s.stroke_velocity >= 0.0 {
            hi
        } else {
            lo
        };
        let b = if s.stroke * s.stroke_velocity <= 0.0 {
            hi
        } else {
            lo
        };
        let tiny = s.stroke_velocity.abs() <= STROKE_VELOCITY_EPSILON;
        let clip = |c: f64| c.max(lo).min(hi);
        match law.kind {
            LawKind::Passive { .. } => 1290.0,
            LawKind::SkyhookOnOff => sh,
            LawKind::GroundhookOnOff => gh,
            LawKind::BalanceOnOff => b,
            LawKind::SkyhookContinuous => {
                if s.body_velocity * s.stroke_velocity >= 0.0 && !tiny {
                    clip(K.c_sky * s.body_velocity / s.stroke_velocity)
                } else {
                    lo
                }
            }
            LawKind::GroundhookContinuous { printed_sign: true } => lo,
            LawKind::GroundhookContinuous {
                printed_sign: false,
            } => {
                if -s.wheel_velocity * s.stroke_velocity >= 0.0 && !tiny {
                    clip(
                        K.c_gnd * s.wheel_velocity
                            / (s.wheel_velocity - (s.wheel_velocity + s.stroke_velocity)),
                    )
                } else {
                    lo
                }
            }
            LawKind::BalanceContinuous => {
                if s.stroke * s.stroke_velocity <= 0.0 && !tiny {
                    clip(-K.spring_stiffness * s.stroke / s.stroke_velocity)
                } else {
                    lo
                }
            }
            LawKind::HybridShGh { alpha } => clip(alpha * sh + (1.0 - alpha) * gh),
            LawKind::HybridShB { beta } => clip(beta * sh + (1.0 - beta) * b),
            LawKind::HybridGhB { gamma } => clip(gamma * gh + (1.0 - gamma) * b),
            LawKind::HybridShGhB { delta, mu } => {
                clip(delta * sh - mu * gh + (1.0 - delta - mu) * b)
            }
            LawKind::Add => {
                if s.body_acceleration * s.stroke_velocity > 0.0 {
                    hi
                } else {
                    lo
                }
            }
            LawKind::MixedShAdd { alpha } => {
                let (v, a) = (s.body_velocity, s.body_acceleration);
                let region = v * v - alpha * alpha * a * a;
                if (region <= 0.0 && a * s.stroke_velocity > 0.0)
                    || (region > 0.0 && v * s.stroke_velocity > 0.0)
                {
                    hi
                } else {
                    lo
                }
            }
        }
    }

    fn signal_component() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(0.0),
            Just(-0.0),
            Just(1e-7),
            Just(-1e-7),
            -2.0..2.0f64,
            -0.1..0.1f64,
            -50.0..50.0f64,
        ]
    }

    proptest! {
        #[test]
        fn every_law_matches_its_definition_and_stays_in_bounds(
            v in signal_component(), vr in signal_component(), d in signal_component(),
            v2 in signal_component(), a in signal_component(),
        ) {
            let s = sig(v, vr, d, v2, a);
            for law in all_laws() {
                let c = law.damping(&K, &s);
                prop_assert!((K.c_min..=K.c_max).contains(&c), "{} gave {c}", law.name());
                let expected = reference(&law, &s);
                prop_assert!((c - expected).abs() <= 1e-9 * expected, "{}: {c} vs {expected} for {s:?}", law.name());
            }
        }

        #[test]
        fn lanes_equal_scalar_bit_for_bit(
            v in prop::array::uniform4(signal_component()), vr in prop::array::uniform4(signal_component()),
            d in prop::array::uniform4(signal_component()), v2 in prop::array::uniform4(signal_component()),
            a in prop::array::uniform4(signal_component()),
        ) {
            let lanes = DamperSignals {
                body_velocity: Lanes(v), stroke_velocity: Lanes(vr), stroke: Lanes(d),
                wheel_velocity: Lanes(v2), body_acceleration: Lanes(a),
            };
            for law in all_laws() {
                let c = law.damping(&K, &lanes);
                for i in 0..4 {
                    let scalar = law.damping(&K, &sig(v[i], vr[i], d[i], v2[i], a[i]));
                    prop_assert_eq!(c.0[i].to_bits(), scalar.to_bits());
                }
            }
        }
    }

    #[test]
    fn boundary_cases_follow_the_printed_inequalities() {
        // Skyhook and groundhook switch on at >= 0, balance at <= 0: all "on" at zero signals.
        let zero = sig(0.0, 0.0, 0.0, 0.0, 0.0);
        assert_eq!(law("skyhook_on_off").damping(&K, &zero), K.c_max);
        assert_eq!(law("groundhook_on_off").damping(&K, &zero), K.c_max);
        assert_eq!(law("balance_on_off").damping(&K, &zero), K.c_max);
        // ADD needs a strictly positive product.
        assert_eq!(law("add").damping(&K, &zero), K.c_min);
        // Continuous laws do not divide by a vanishing stroke velocity.
        let tiny = sig(1.0, 1e-9, -0.01, 0.0, 0.0);
        assert_eq!(law("skyhook_continuous").damping(&K, &tiny), K.c_min);
        assert_eq!(law("balance_continuous").damping(&K, &tiny), K.c_min);
        // Continuous skyhook in its linear range reproduces the skyhook force.
        let s = sig(0.2, 0.25, 0.0, 0.0, 0.0);
        let c = law("skyhook_continuous").damping(&K, &s);
        assert!((c * 0.25 - K.c_sky * 0.2).abs() < 1e-9);
        // Continuous groundhook imitates -c_gnd x2_dot on the wheel: wheel moving up, body
        // still, stroke compressing at the wheel speed gives c = c_gnd.
        let g = sig(0.0, -0.5, 0.0, 0.5, 0.0);
        let corrected = law("groundhook_continuous");
        assert!((corrected.damping(&K, &g) - K.c_gnd).abs() < 1e-9);
        // As printed, the law never leaves c_min.
        assert_eq!(
            Law::from_name("groundhook_continuous", &[("printed_sign".into(), 1.0)])
                .unwrap()
                .damping(&K, &g),
            K.c_min
        );
    }

    #[test]
    fn eq_4_60_keeps_its_minus_sign() {
        // Skyhook on, groundhook on, balance off: 0.65 c_max - 0.15 c_max + 0.2 c_min.
        let law = Law::from_name("hybrid_sh_gh_b", &[]).unwrap();
        let s = sig(1.0, 0.5, 0.1, -1.0, 0.0);
        let expected = 0.65 * K.c_max - 0.15 * K.c_max + 0.2 * K.c_min;
        assert!((law.damping(&K, &s) - expected).abs() < 1e-9);
    }

    #[test]
    fn parameters_are_validated_by_name() {
        assert_eq!(
            Law::from_name("hybrid_sh_gh", &[("alpha".into(), 1.5)])
                .unwrap_err()
                .name,
            "controller_params[\"alpha\"]"
        );
        assert!(
            Law::from_name("skyhook_on_off", &[("alpha".into(), 0.5)])
                .unwrap_err()
                .message
                .contains("no parameters")
        );
        assert_eq!(Law::from_name("nope", &[]).unwrap_err().name, "controller");
        assert_eq!(
            Law::from_name("hybrid_sh_gh", &[("alpha".into(), 0.3)])
                .unwrap()
                .kind,
            LawKind::HybridShGh { alpha: 0.3 }
        );
        assert_eq!(
            Law::from_name("passive", &[("c_passive".into(), 1000.0)])
                .unwrap()
                .kind,
            LawKind::Passive {
                c_passive: Some(1000.0)
            }
        );
        assert_eq!(
            Law::from_name("passive", &[]).unwrap().kind,
            LawKind::Passive { c_passive: None }
        );
        assert_eq!(
            Law::from_name("groundhook_continuous", &[("printed_sign".into(), 0.5)])
                .unwrap_err()
                .name,
            "controller_params[\"printed_sign\"]"
        );
        assert_eq!(
            Law::from_name("mixed_sh_add", &[("alpha".into(), -1.0)])
                .unwrap_err()
                .name,
            "controller_params[\"alpha\"]"
        );
        assert!(Law::from_name("clipped_lqr", &[]).is_err());
        for name in per_damper_names() {
            assert_eq!(Law::from_name(name, &[]).unwrap().name(), name);
        }
        // The registry's names are unique, and its defaults within their ranges.
        for (i, spec) in LAWS.iter().enumerate() {
            assert!(LAWS[..i].iter().all(|other| other.name != spec.name));
            for p in spec.parameters {
                assert!(
                    p.default.is_nan() || (p.low..=p.high).contains(&p.default),
                    "{}",
                    p.name
                );
            }
        }
    }
}
