//! What every chunk of an engine reads and nothing writes: the configuration, the vehicle, the
//! damper, the road generator and the constants of the metrics and the reward.

use super::spec::{ActionMode, EnvConfig};
use crate::control::{STROKE_VELOCITY_EPSILON, dissipative_coefficient};
use crate::metrics::MetricConstants;
use crate::road::{RoadGenerator, WheelTracks};
use crate::vehicle::{Damper, Vehicle};

/// Immutable data shared by all chunks.
#[derive(Clone, Debug)]
pub(super) struct Shared<const W: usize, const S: usize> {
    pub(super) config: EnvConfig,
    pub(super) car: Vehicle<W, S>,
    pub(super) damper: Damper<W>,
    pub(super) generator: RoadGenerator,
    pub(super) reference_gd_n0: f64,
    pub(super) metrics: MetricConstants<W>,
    pub(super) wheelbase: f64,
    pub(super) wheels: WheelTracks<W>,
    pub(super) physics_dt: f64,
    pub(super) obs_dim: usize,
    pub(super) n_info: usize,
    pub(super) weights: [f64; 5],
    pub(super) inv_travel_sq: f64,
    pub(super) sensing: super::sensors::Sensing,
    /// What `action_mode="force"` needs (None in the damping mode).
    pub(super) force_action: Option<ForceAction<W>>,
}

/// What [`super::ActionMode::Force`] needs per damper.
#[derive(Clone, Copy, Debug)]
pub(super) struct ForceAction<const W: usize> {
    /// `force_scale` (N).
    pub(super) scale: f64,
    /// Each damper's coefficient range (N*s/m): the hardware's, whatever its command.
    pub(super) c_min: [f64; W],
    pub(super) c_max: [f64; W],
    /// The passive damper's coefficient (N*s/m), each axle's c_sky within the range: an action
    /// demands the force beyond this damper's.
    pub(super) reference: [f64; W],
    /// Where the observation holds each damper's stroke velocity.
    pub(super) stroke_velocity_index: [usize; W],
}

impl<const W: usize> ForceAction<W> {
    /// The coefficient (N*s/m) damper `w` is to act with under the normalised action `action`
    /// at the observed stroke velocity `v` (m/s): the dissipative coefficient of the passive
    /// damper's force plus the demand. Where the damper barely moves (the first step from rest)
    /// no force tells a coefficient: the passive one is held, so that the zero action is the
    /// passive damper throughout.
    #[inline(always)]
    pub(super) fn coefficient(&self, w: usize, action: f64, v: f64) -> f64 {
        if v.abs() <= STROKE_VELOCITY_EPSILON {
            return self.reference[w];
        }
        let demanded = self.reference[w] * v + ActionMode::demanded_force(self.scale, action);
        dissipative_coefficient(demanded, v, self.c_min[w], self.c_max[w])
    }
}

impl<const W: usize, const S: usize> Shared<W, S> {
    /// The vehicle of the draws `draws` of `param_ranges`; None without randomisation (the
    /// configuration's vehicle). The ranges' corners were checked when the engine was built;
    /// should a draw inside them still be refused, the lane keeps the configuration's vehicle.
    pub(super) fn drawn_vehicle(&self, draws: &[f64]) -> Option<Vehicle<W, S>> {
        let ranges = &self.config.param_ranges;
        if ranges.is_empty() {
            return None;
        }
        ranges.vehicle(&self.car, draws).ok()
    }
}
