//! The batched stepping engine behind every environment.
//!
//! A batch of N independent sub-environments is stored in chunks of [`LANES`] environments in
//! structure-of-arrays form ([`crate::real::Lanes`] per state entry), so that the equations of
//! motion, the damper, the reward and the metrics of a whole chunk are one vectorisable pass.
//! Chunks are stepped in parallel, one contiguous share per thread (see [`parallel`]). A single
//! environment is a batch of one, so it runs the very same arithmetic: sub-environment i of a
//! batch seeded s is bit for bit the single environment seeded s + i, whatever the thread
//! count or the chunking.
//!
//! One control step holds the commanded damping and integrates `substeps` RK4 steps of
//! `physics_dt`; the road under each tyre is sampled at every stage time. The reward is the
//! negative weighted sum of the mean squared comfort, road-holding and travel terms over the
//! substeps.
//!
//! The files: [`spec`] (what defines an environment, from its keywords), [`layout`] (the
//! observation's entries), [`engine`] (the API and the one dispatch to a model), [`chunk`] (the
//! SIMD kernel), `chunk::road_sampling`, [`slot`] (per-sub-environment state), [`buffers`],
//! [`sensors`] (measurement noise and delay), [`snapshot`] (pickling), [`parallel`] (the fork-join pool), [`adjoint`] (the clairvoyant
//! episode: the return of a whole action sequence and its gradient by the discrete adjoint).

pub mod adjoint;
pub mod buffers;
mod chunk;
pub mod engine;
pub mod layout;
pub mod parallel;
mod receding;
pub mod roofline;
pub mod sensors;
mod shared;
mod slot;
mod snapshot;
pub mod spec;

pub use adjoint::{ClairvoyantEpisode, ForwardResult};
pub use buffers::{EngineBuffers, RowWidths, StepBuffers};
pub use chunk::{TRACE_FIELDS, TRACE_WHEEL_FIELDS};
pub use engine::{AnyEngine, Engine, EnvEngine, Seeds, new_engine};
pub use layout::{EntryKind, ObservationEntry, ObservationLayout, ObservationMode, SENSOR_SIGNALS};
pub use receding::{PreviewMpc, PreviewSight};
pub use spec::{
    ActionMode, AutoresetMode, COUNT_INFO, DEFAULT_FORCE_SCALE, EnvConfig, EnvSettings,
    NON_FINITE_PENALTY, RewardWeights, RoadChoice,
};

use crate::real::Lanes;

/// Environments per chunk.
pub const LANES: usize = 8;
/// A chunk's lanes of one quantity.
pub(crate) type L = Lanes<LANES>;

#[cfg(test)]
mod tests;
