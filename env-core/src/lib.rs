//! `env-core`: the whole semi-active suspension simulator, with no Python in it.
//!
//! The physics follows the master's thesis "Dynamic modeling and control of semi-active
//! suspension system for road vehicle" (N. Bharadwaj, DTU 2016); equation numbers in comments
//! refer to it.
//!
//! The modules: [`vehicle`] (what each model is made of, its equations of motion, parameters,
//! dampers), `road` (ISO 8608 roads and the bump), `integrate` (the one RK4), `control` (the
//! control laws, the clipped LQR, the baseline policies, trained agents' networks), `metrics`,
//! `simulate`, `env` (the batched stepping engine), `rollout` (episodes under a policy, stepped in Rust) and
//! `keywords` (the keyword arguments of every entry point). The public API is the curated list
//! below.

mod control;
mod env;
mod error;
mod integrate;
mod keywords;
mod metrics;
mod random;
mod real;
mod road;
mod rollout;
mod serial;
mod simulate;
pub mod vehicle;

pub use control::design;
pub use control::lqg::{ClippedLqg, SensorModel, sensor_model_of, sensor_names};
pub use control::lqr::{
    ClippedLqr, ClippedPreviewLqr, linear_model, linear_model_of, output_names,
};
pub use control::network::{Activation, DenseLayer, NetworkPolicy, NetworkShaping};
pub use control::policy::{ObservationPolicy, PolicyLaw, PolicySetup, gain_names, law_constants};
pub use control::{
    Controller, DamperConstants, DamperSignals, LAWS, Law, LawFamily, LawKind, LawNeeds,
    LawParameter, LawSpec, dissipative_coefficient, law_spec,
};
pub use env::roofline::PhaseCount;
pub use env::{
    ActionMode, AnyEngine, AutoresetMode, COUNT_INFO, ClairvoyantEpisode, DEFAULT_FORCE_SCALE,
    Engine, EngineBuffers, EntryKind, EnvConfig, EnvEngine, EnvSettings, ForwardResult, LANES,
    NON_FINITE_PENALTY, ObservationEntry, ObservationLayout, ObservationMode, PreviewMpc,
    PreviewSight, RewardWeights, RoadChoice, RowWidths, SENSOR_SIGNALS, Seeds, StepBuffers,
    TRACE_FIELDS, TRACE_WHEEL_FIELDS, new_engine,
};
pub use error::{Error, ErrorKind, Result};
pub use integrate::{StageTime, rk4_step};
pub use keywords::{
    ENV_KEYWORD_GROUPS, EnvKind, Keyword, ROAD_PROFILE_KEYWORD_GROUPS, RoadProfileRequest,
    SIMULATE_KEYWORD_GROUPS, Scope, Value, controller_of, damper_model, env_keywords,
    keyword_names,
};
pub use metrics::transmissibility;
/// The linear-algebra crate of the public API (LQR design matrices).
pub use nalgebra;
pub use real::{Lanes, Real};
pub use road::{Bump, Iso8608, IsoRoad, RoadSpec, SpectralWeighting, SynthScratch, road_key};
pub use rollout::{Actor, EpisodeRecord, run_episodes};
pub use simulate::{SimulationConfig, SimulationResult, simulate};
pub use vehicle::{DamperModel, ModelKind, ModelShape, VehicleParams};
