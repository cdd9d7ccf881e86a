//! The semi-active damper: its force model ([`DamperModel`]), bounds on the damping coefficient
//! and an optional first-order lag.
//!
//! A real damper saturates: commands outside [c_min, c_max] are clipped. With a time constant
//! `tau` > 0 the coefficient follows the command as dc/dt = (c_cmd - c)/tau (the thesis cites MR
//! damper response times of 1.5, 8 and 20 ms, ref. [17]). Over one integration step of length
//! dt the command is held; the lag is integrated exactly, and the force uses the mean
//! coefficient over the step, so the coefficient is still one constant per step.

use super::MrDamper;
use crate::error::{Error, Result};
use crate::real::Real;

/// The damper (`damper_model`): what was asked for, read back as asked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DamperModel {
    /// The thesis' linear damper: F = c V_rel (eqs 2.4-2.6, 2.17-2.22).
    Linear,
    /// The commanded coefficient `c` acts in rebound (extension, V_rel > 0) and
    /// `compression_ratio * c` in compression, as real dampers are built.
    Asymmetric {
        /// The compression coefficient over the rebound one, in (0, 10].
        compression_ratio: f64,
    },
    /// The magnetorheological damper (see [`MrDamper`]): the command is its voltage (V), and
    /// the force is the model's.
    Mr(MrDamper),
}

impl DamperModel {
    /// The model's name in the API: "linear", "asymmetric" or "mr".
    pub fn name(&self) -> &'static str {
        match self {
            Self::Linear => "linear",
            Self::Asymmetric { .. } => "asymmetric",
            Self::Mr(_) => "mr",
        }
    }

    /// The compression coefficient over the rebound one: 1 except for the asymmetric damper.
    #[inline(always)]
    pub fn compression_ratio(&self) -> f64 {
        match self {
            Self::Asymmetric { compression_ratio } => *compression_ratio,
            _ => 1.0,
        }
    }

    /// The MR damper, if it is one.
    #[inline(always)]
    pub fn mr(&self) -> Option<&MrDamper> {
        match self {
            Self::Mr(mr) => Some(mr),
            _ => None,
        }
    }

    /// The MR damper's force scale (None for the other dampers).
    pub fn mr_force_scale(&self) -> Option<f64> {
        self.mr().map(|mr| mr.force_scale)
    }

    /// Check the model's constants.
    pub fn validate(&self) -> Result<()> {
        if let Self::Asymmetric { compression_ratio } = *self
            && !(compression_ratio.is_finite()
                && compression_ratio > 0.0
                && compression_ratio <= 10.0)
        {
            return Err(Error::invalid(
                "compression_ratio",
                format!(
                    "must be in (0, 10] (compression over rebound coefficient), got {compression_ratio}"
                ),
            ));
        }
        Ok(())
    }
}

/// Per-damper bounds and the discretised lag of a model with `W` dampers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Damper<const W: usize> {
    /// Lowest damping coefficient per damper (N*s/m).
    pub c_min: [f64; W],
    /// Highest damping coefficient per damper (N*s/m).
    pub c_max: [f64; W],
    /// Lag time constant (s); 0 for an ideal damper.
    pub tau: f64,
    /// exp(-dt/tau): fraction of the old coefficient left after one step.
    retention: f64,
    /// tau/dt * (1 - exp(-dt/tau)): weight of the old coefficient in the mean over a step.
    mean_retention: f64,
}

impl<const W: usize> Damper<W> {
    /// Build for integration steps of `dt` seconds.
    pub fn new(c_min: [f64; W], c_max: [f64; W], tau: f64, dt: f64) -> Result<Self> {
        if !(tau.is_finite() && tau >= 0.0) {
            return Err(Error::invalid(
                "damper_tau",
                format!("must be a finite number >= 0 (s), got {tau}"),
            ));
        }
        let (retention, mean_retention) = if tau == 0.0 {
            (0.0, 0.0)
        } else {
            let r = (-dt / tau).exp();
            (r, tau / dt * (1.0 - r))
        };
        Ok(Self {
            c_min,
            c_max,
            tau,
            retention,
            mean_retention,
        })
    }

    /// Clip a command to the damper's range (a real damper saturates).
    #[inline(always)]
    pub fn clip<T: Real>(&self, command: &[T; W]) -> [T; W] {
        // Plain loops rather than `array::from_fn`, so that this inlines into the
        // vector-unit-specific copies of the engine.
        let mut clipped = *command;
        for w in 0..W {
            clipped[w] = command[w].clamp_to(T::splat(self.c_min[w]), T::splat(self.c_max[w]));
        }
        clipped
    }

    /// Advance the damper by one step under the (already clipped) command.
    ///
    /// `coefficient` is the coefficient at the start of the step and becomes the coefficient at
    /// its end; the return value is the mean coefficient over the step, which the integrator holds.
    #[inline(always)]
    pub fn respond<T: Real>(&self, coefficient: &mut [T; W], command: &[T; W]) -> [T; W] {
        let mut held = *command;
        for w in 0..W {
            let gap = coefficient[w] - command[w];
            held[w] = command[w] + gap * self.mean_retention;
            coefficient[w] = command[w] + gap * self.retention;
        }
        held
    }

    /// Normalise a coefficient to [0, 1] over [c_min, c_max] (0 if the range is empty).
    #[inline(always)]
    pub fn normalised(&self, w: usize, c: f64) -> f64 {
        let span = self.c_max[w] - self.c_min[w];
        if span > 0.0 {
            (c - self.c_min[w]) / span
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keywords::damper_model;

    /// The damper reads back as it was asked for: an asymmetric damper of ratio 1 stays
    /// asymmetric, the MR damper keeps its scale, and a keyword of another model is refused
    /// by name.
    #[test]
    fn the_damper_model_reads_back_what_was_asked() {
        let asked = damper_model("asymmetric", Some(1.0), None).unwrap();
        assert_eq!(
            asked,
            DamperModel::Asymmetric {
                compression_ratio: 1.0
            }
        );
        assert_eq!(
            (asked.name(), asked.compression_ratio()),
            ("asymmetric", 1.0)
        );
        let default = damper_model("asymmetric", None, None).unwrap();
        assert_eq!(default.compression_ratio(), 0.5);
        let mr = damper_model("mr", None, Some(0.5)).unwrap();
        assert_eq!(
            (mr.name(), mr.mr_force_scale(), mr.compression_ratio()),
            ("mr", Some(0.5), 1.0)
        );
        let linear = damper_model("linear", None, None).unwrap();
        assert_eq!((linear.name(), linear.mr_force_scale()), ("linear", None));
        let refused = |name, ratio, scale| damper_model(name, ratio, scale).unwrap_err().name;
        assert_eq!(refused("linear", Some(0.5), None), "compression_ratio");
        assert_eq!(refused("mr", Some(0.5), None), "compression_ratio");
        assert_eq!(refused("asymmetric", None, Some(1.0)), "mr_force_scale");
        assert_eq!(refused("asymmetric", Some(0.0), None), "compression_ratio");
        assert_eq!(
            refused("asymmetric", Some(f64::NAN), None),
            "compression_ratio"
        );
        assert_eq!(refused("viscous", None, None), "damper_model");
    }

    #[test]
    fn ideal_damper_follows_clipped_command_at_once() {
        let d = Damper::<2>::new([100.0, 200.0], [1000.0, 2000.0], 0.0, 1e-3).unwrap();
        let cmd = d.clip(&[5000.0f64, -1.0]);
        assert_eq!(cmd, [1000.0, 200.0]);
        let mut c = [300.0, 300.0];
        let held = d.respond(&mut c, &cmd);
        assert_eq!(held, cmd);
        assert_eq!(c, cmd);
    }

    #[test]
    fn lag_reaches_63_percent_after_one_time_constant() {
        let tau = 0.008;
        let dt = 1e-4;
        let d = Damper::<1>::new([0.0], [1000.0], tau, dt).unwrap();
        let mut c = [0.0f64];
        let steps = (tau / dt).round() as usize;
        for _ in 0..steps {
            d.respond(&mut c, &[1000.0]);
        }
        let expected = 1000.0 * (1.0 - (-1.0f64).exp());
        assert!((c[0] - expected).abs() < 1e-6, "{} vs {expected}", c[0]);
    }

    #[test]
    fn negative_tau_is_rejected() {
        assert_eq!(
            Damper::<1>::new([0.0], [1.0], -1.0, 1e-3).unwrap_err().name,
            "damper_tau"
        );
    }
}
