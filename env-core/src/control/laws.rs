//! The per-damper laws of thesis chapter 4 and the beyond-thesis laws ADD and mixed SH-ADD.

use super::{DamperConstants, DamperSignals, STROKE_VELOCITY_EPSILON};
use crate::error::{Error, Result};
use crate::real::Real;

/// A per-damper semi-active control law with its parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Law {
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

/// Documentation of one law: what `describe()` shows.
#[derive(Clone, Debug, PartialEq)]
pub struct LawInfo {
    /// Canonical name.
    pub name: &'static str,
    /// Thesis equations (or the literature reference).
    pub equations: &'static str,
    /// One-sentence definition.
    pub summary: &'static str,
    /// Parameters with their defaults.
    pub parameters: Vec<(&'static str, f64)>,
    /// Signals the law reads.
    pub signals: &'static str,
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

impl Law {
    /// Every law name, in the benchmark's order.
    pub const NAMES: [&'static str; 13] = [
        "passive",
        "skyhook_on_off",
        "skyhook_continuous",
        "groundhook_on_off",
        "groundhook_continuous",
        "balance_on_off",
        "balance_continuous",
        "hybrid_sh_gh",
        "hybrid_sh_b",
        "hybrid_gh_b",
        "hybrid_sh_gh_b",
        "add",
        "mixed_sh_add",
    ];

    /// The documentation of the law called `name`.
    pub fn info(name: &str) -> Result<LawInfo> {
        let (equations, summary, parameters, signals): (
            &str,
            &str,
            Vec<(&'static str, f64)>,
            &str,
        ) = match name {
            "passive" => (
                "thesis eqs 2.8-2.11 (passive model); damping c_passive",
                "Constant damping; the thesis does not state it, we use each axle's c_sky (1290 / 1620 N*s/m) unless c_passive is given.",
                vec![],
                "none",
            ),
            "skyhook_on_off" => (
                "eq 4.9; half car 4.14-4.15",
                "c_max if V_abs * V_rel >= 0, else c_min.",
                vec![],
                "body velocity, stroke velocity",
            ),
            "skyhook_continuous" => (
                "eq 4.7; half car 4.20-4.21",
                "clip(c_sky * V_abs / V_rel) if V_abs * V_rel >= 0, else c_min (c_min when |V_rel| < 1e-6 m/s).",
                vec![],
                "body velocity, stroke velocity",
            ),
            "groundhook_on_off" => (
                "eq 4.48; half car 4.49-4.50",
                "c_max if -x2_dot * V_rel >= 0, else c_min.",
                vec![],
                "wheel velocity, stroke velocity",
            ),
            "groundhook_continuous" => (
                "eq 4.46; half car 4.55-4.56 (sign-corrected)",
                "clip(-c_gnd * x2_dot / V_rel) if -x2_dot * V_rel >= 0, else c_min. The printed ratio c_gnd*x2_dot/V_rel is <= 0 wherever its condition holds, which always gives c_min; the minus sign makes the damper imitate a groundhook force on the wheel. printed_sign=1 restores the printed form.",
                vec![("printed_sign", 0.0)],
                "wheel velocity, stroke velocity",
            ),
            "balance_on_off" => (
                "eq 4.28; half car 4.34-4.35",
                "c_max if D_rel * V_rel <= 0, else c_min.",
                vec![],
                "stroke, stroke velocity",
            ),
            "balance_continuous" => (
                "eq 4.31; half car 4.38-4.39",
                "clip(-k_s * D_rel / V_rel) if D_rel * V_rel <= 0, else c_min (c_min when |V_rel| < 1e-6 m/s).",
                vec![],
                "stroke, stroke velocity",
            ),
            "hybrid_sh_gh" => (
                "eq 4.57, Table 6.1",
                "clip(alpha * c_SH + (1 - alpha) * c_GH) with the on-off skyhook and groundhook coefficients.",
                vec![("alpha", 0.85)],
                "body, wheel and stroke velocity",
            ),
            "hybrid_sh_b" => (
                "eq 4.58, Table 6.1",
                "clip(beta * c_SH + (1 - beta) * c_B) with the on-off skyhook and balance coefficients.",
                vec![("beta", 0.4)],
                "body velocity, stroke, stroke velocity",
            ),
            "hybrid_gh_b" => (
                "eq 4.59, Table 6.1",
                "clip(gamma * c_GH + (1 - gamma) * c_B) with the on-off groundhook and balance coefficients.",
                vec![("gamma", 0.45)],
                "wheel velocity, stroke, stroke velocity",
            ),
            "hybrid_sh_gh_b" => (
                "eq 4.60 (as printed, with its minus sign), Table 6.1",
                "clip(delta * c_SH - mu * c_GH + (1 - delta - mu) * c_B) with the on-off coefficients.",
                vec![("delta", 0.65), ("mu", 0.15)],
                "body, wheel and stroke velocity, stroke",
            ),
            "add" => (
                "Savaresi, Silani, Bittanti, ASME JDSMC 127 (2005)",
                "c_max if body acceleration * V_rel > 0, else c_min.",
                vec![],
                "body acceleration, stroke velocity",
            ),
            "mixed_sh_add" => (
                "Savaresi, Spelta, ASME JDSMC 129 (2007)",
                "c_max if [v^2 - alpha^2 a^2 <= 0 and a * V_rel > 0] or [v^2 - alpha^2 a^2 > 0 and v * V_rel > 0], else c_min (v, a: body velocity and acceleration at the mount).",
                vec![("alpha", MIXED_SH_ADD_DEFAULT_ALPHA)],
                "body velocity, body acceleration, stroke velocity",
            ),
            _ => return Err(unknown_law(name)),
        };
        let name = Self::NAMES
            .iter()
            .find(|n| **n == name)
            .copied()
            .unwrap_or("passive");
        Ok(LawInfo {
            name,
            equations,
            summary,
            parameters,
            signals,
        })
    }

    /// Build the law called `name` with parameter overrides (unknown parameters are rejected).
    pub fn from_name(name: &str, overrides: &[(String, f64)]) -> Result<Self> {
        let info = Self::info(name)?;
        let allowed: Vec<&str> = if name == "passive" {
            vec!["c_passive"]
        } else {
            info.parameters.iter().map(|p| p.0).collect()
        };
        for (key, value) in overrides {
            if !allowed.contains(&key.as_str()) {
                return Err(Error::invalid(
                    format!("controller_params[{key:?}]"),
                    format!(
                        "law {name:?} has {}",
                        if allowed.is_empty() {
                            "no parameters".to_string()
                        } else {
                            format!("parameters {allowed:?}")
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
        let get = |key: &str| -> f64 {
            overrides
                .iter()
                .rev()
                .find(|(k, _)| k == key)
                .map(|(_, v)| *v)
                .or_else(|| info.parameters.iter().find(|p| p.0 == key).map(|p| p.1))
                .unwrap_or(f64::NAN)
        };
        let weight = |key: &str| -> Result<f64> {
            let v = get(key);
            if (0.0..=1.0).contains(&v) {
                Ok(v)
            } else {
                Err(Error::invalid(
                    format!("controller_params[{key:?}]"),
                    format!("must be in [0, 1], got {v}"),
                ))
            }
        };
        let law = match name {
            "passive" => {
                let c_passive = overrides
                    .iter()
                    .rev()
                    .find(|(k, _)| k == "c_passive")
                    .map(|(_, v)| *v);
                if let Some(c) = c_passive {
                    if c < 0.0 {
                        return Err(Error::invalid(
                            "controller_params[\"c_passive\"]",
                            format!("must be >= 0, got {c}"),
                        ));
                    }
                }
                Self::Passive { c_passive }
            }
            "skyhook_on_off" => Self::SkyhookOnOff,
            "skyhook_continuous" => Self::SkyhookContinuous,
            "groundhook_on_off" => Self::GroundhookOnOff,
            "groundhook_continuous" => {
                let flag = get("printed_sign");
                if flag != 0.0 && flag != 1.0 {
                    return Err(Error::invalid(
                        "controller_params[\"printed_sign\"]",
                        format!("must be 0 or 1, got {flag}"),
                    ));
                }
                Self::GroundhookContinuous {
                    printed_sign: flag == 1.0,
                }
            }
            "balance_on_off" => Self::BalanceOnOff,
            "balance_continuous" => Self::BalanceContinuous,
            "hybrid_sh_gh" => Self::HybridShGh {
                alpha: weight("alpha")?,
            },
            "hybrid_sh_b" => Self::HybridShB {
                beta: weight("beta")?,
            },
            "hybrid_gh_b" => Self::HybridGhB {
                gamma: weight("gamma")?,
            },
            "hybrid_sh_gh_b" => Self::HybridShGhB {
                delta: weight("delta")?,
                mu: weight("mu")?,
            },
            "add" => Self::Add,
            "mixed_sh_add" => {
                let alpha = get("alpha");
                if !(alpha >= 0.0) {
                    return Err(Error::invalid(
                        "controller_params[\"alpha\"]",
                        format!("must be >= 0 (s), got {alpha}"),
                    ));
                }
                Self::MixedShAdd { alpha }
            }
            _ => return Err(unknown_law(name)),
        };
        Ok(law)
    }

    /// Canonical name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Passive { .. } => "passive",
            Self::SkyhookOnOff => "skyhook_on_off",
            Self::SkyhookContinuous => "skyhook_continuous",
            Self::GroundhookOnOff => "groundhook_on_off",
            Self::GroundhookContinuous { .. } => "groundhook_continuous",
            Self::BalanceOnOff => "balance_on_off",
            Self::BalanceContinuous => "balance_continuous",
            Self::HybridShGh { .. } => "hybrid_sh_gh",
            Self::HybridShB { .. } => "hybrid_sh_b",
            Self::HybridGhB { .. } => "hybrid_gh_b",
            Self::HybridShGhB { .. } => "hybrid_sh_gh_b",
            Self::Add => "add",
            Self::MixedShAdd { .. } => "mixed_sh_add",
        }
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
        match *self {
            Self::Passive { c_passive } => clip(T::splat(c_passive.unwrap_or(k.c_sky))),
            Self::SkyhookOnOff => skyhook(),
            // eq 4.7: max[c_min, min(c_sky V_abs / V_rel, c_max)] if V_abs V_rel >= 0.
            Self::SkyhookContinuous => continuous(
                (s.body_velocity * s.stroke_velocity).ge(zero),
                s.body_velocity * k.c_sky,
            ),
            Self::GroundhookOnOff => groundhook(),
            // eq 4.46 with the sign that makes F_d = -c_gnd x2_dot (the groundhook force on the
            // wheel); as printed (+c_gnd x2_dot / V_rel) the ratio is never positive where the
            // condition holds.
            Self::GroundhookContinuous { printed_sign } => {
                let sign = if printed_sign { 1.0 } else { -1.0 };
                continuous(
                    (-s.wheel_velocity * s.stroke_velocity).ge(zero),
                    s.wheel_velocity * (sign * k.c_gnd),
                )
            }
            Self::BalanceOnOff => balance(),
            // eq 4.31: max[c_min, min(-k_s D_rel / V_rel, c_max)] if D_rel V_rel <= 0.
            Self::BalanceContinuous => continuous(
                (s.stroke * s.stroke_velocity).le(zero),
                -s.stroke * k.spring_stiffness,
            ),
            // eqs 4.57-4.60: F = sum(weight * c_onoff * V_rel), i.e. the weighted coefficients.
            Self::HybridShGh { alpha } => clip(skyhook() * alpha + groundhook() * (1.0 - alpha)),
            Self::HybridShB { beta } => clip(skyhook() * beta + balance() * (1.0 - beta)),
            Self::HybridGhB { gamma } => clip(groundhook() * gamma + balance() * (1.0 - gamma)),
            Self::HybridShGhB { delta, mu } => {
                clip(skyhook() * delta - groundhook() * mu + balance() * (1.0 - delta - mu))
            }
            Self::Add => T::select(
                (s.body_acceleration * s.stroke_velocity).gt(zero),
                c_max,
                c_min,
            ),
            Self::MixedShAdd { alpha } => {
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

fn unknown_law(name: &str) -> Error {
    Error::invalid(
        "controller",
        format!(
            "unknown control law {name:?}; known: {}, clipped_lqr",
            Law::NAMES.join(", ")
        ),
    )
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
        let mut laws: Vec<Law> = Law::NAMES
            .iter()
            .map(|n| Law::from_name(n, &[]).unwrap())
            .collect();
        laws.push(
            Law::from_name("groundhook_continuous", &[("printed_sign".into(), 1.0)]).unwrap(),
        );
        laws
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
        match *law {
            Law::Passive { .. } => 1290.0,
            Law::SkyhookOnOff => sh,
            Law::GroundhookOnOff => gh,
            Law::BalanceOnOff => b,
            Law::SkyhookContinuous => {
                if s.body_velocity * s.stroke_velocity >= 0.0 && !tiny {
                    clip(K.c_sky * s.body_velocity / s.stroke_velocity)
                } else {
                    lo
                }
            }
            Law::GroundhookContinuous { printed_sign: true } => lo,
            Law::GroundhookContinuous {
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
            Law::BalanceContinuous => {
                if s.stroke * s.stroke_velocity <= 0.0 && !tiny {
                    clip(-K.spring_stiffness * s.stroke / s.stroke_velocity)
                } else {
                    lo
                }
            }
            Law::HybridShGh { alpha } => clip(alpha * sh + (1.0 - alpha) * gh),
            Law::HybridShB { beta } => clip(beta * sh + (1.0 - beta) * b),
            Law::HybridGhB { gamma } => clip(gamma * gh + (1.0 - gamma) * b),
            Law::HybridShGhB { delta, mu } => clip(delta * sh - mu * gh + (1.0 - delta - mu) * b),
            Law::Add => {
                if s.body_acceleration * s.stroke_velocity > 0.0 {
                    hi
                } else {
                    lo
                }
            }
            Law::MixedShAdd { alpha } => {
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
                prop_assert!(c >= K.c_min && c <= K.c_max, "{} gave {c}", law.name());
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
        assert_eq!(Law::SkyhookOnOff.damping(&K, &zero), K.c_max);
        assert_eq!(Law::GroundhookOnOff.damping(&K, &zero), K.c_max);
        assert_eq!(Law::BalanceOnOff.damping(&K, &zero), K.c_max);
        // ADD needs a strictly positive product.
        assert_eq!(Law::Add.damping(&K, &zero), K.c_min);
        // Continuous laws do not divide by a vanishing stroke velocity.
        let tiny = sig(1.0, 1e-9, -0.01, 0.0, 0.0);
        assert_eq!(Law::SkyhookContinuous.damping(&K, &tiny), K.c_min);
        assert_eq!(Law::BalanceContinuous.damping(&K, &tiny), K.c_min);
        // Continuous skyhook in its linear range reproduces the skyhook force.
        let s = sig(0.2, 0.25, 0.0, 0.0, 0.0);
        let c = Law::SkyhookContinuous.damping(&K, &s);
        assert!((c * 0.25 - K.c_sky * 0.2).abs() < 1e-9);
        // Continuous groundhook imitates -c_gnd x2_dot on the wheel: wheel moving up, body
        // still, stroke compressing at the wheel speed gives c = c_gnd.
        let g = sig(0.0, -0.5, 0.0, 0.5, 0.0);
        let corrected = Law::GroundhookContinuous {
            printed_sign: false,
        };
        assert!((corrected.damping(&K, &g) - K.c_gnd).abs() < 1e-9);
        // As printed, the law never leaves c_min.
        assert_eq!(
            Law::GroundhookContinuous { printed_sign: true }.damping(&K, &g),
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
            Law::from_name("hybrid_sh_gh", &[("alpha".into(), 0.3)]).unwrap(),
            Law::HybridShGh { alpha: 0.3 }
        );
        assert_eq!(
            Law::from_name("passive", &[("c_passive".into(), 1000.0)]).unwrap(),
            Law::Passive {
                c_passive: Some(1000.0)
            }
        );
        for name in Law::NAMES {
            assert_eq!(Law::from_name(name, &[]).unwrap().name(), name);
        }
    }
}
