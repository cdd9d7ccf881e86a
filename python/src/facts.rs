//! The public facts of the core as Python objects: an environment's facts ([`EnvFacts`], with
//! its [`ObservationLayout`]), the model shapes, the law registry, the keyword tables, the
//! vehicle parameters.

use pyo3::prelude::*;
use pyo3::types::PyDict;

use env_core::vehicle::MODELS;
use env_core::{
    ActionMode, AutoresetMode, EnvConfig, EnvKind, LAWS, LawFamily, LawNeeds, ModelKind,
    ObservationMode, RewardWeights, VehicleParams,
};

use crate::convert::{model_kind, params_from, value_error};

/// The parameters as a dict (SI units), in the core's stable order.
pub fn params_dict<'py>(py: Python<'py>, p: &VehicleParams) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for name in p.names() {
        d.set_item(&name, p.get(&name).map_err(value_error)?)?;
    }
    Ok(d)
}

/// A model's reward weights as a dict of its terms.
pub fn weights_dict<'py>(
    py: Python<'py>,
    model: ModelKind,
    w: &RewardWeights,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (term, value) in RewardWeights::NAMES.iter().zip(w.as_array()) {
        if RewardWeights::terms(model).any(|t| t == *term) {
            d.set_item(term, value)?;
        }
    }
    Ok(d)
}

/// The observation vector's entries: names, units, bounds, kinds, corners and meanings, in
/// order (`env.observation_layout`).
#[pyclass(module = "suspension_gym._core", frozen, get_all)]
#[derive(Clone)]
pub struct ObservationLayout {
    /// Entry names.
    pub names: Vec<String>,
    /// Their units.
    pub units: Vec<&'static str>,
    /// Lowest values (-inf if unbounded).
    pub low: Vec<f64>,
    /// Highest values (inf if unbounded).
    pub high: Vec<f64>,
    /// "sensor", "damping", "state", "tyre_deflection", "preview" or "memory".
    pub kinds: Vec<&'static str>,
    /// The wheel each entry belongs to (front first), None for body states.
    pub corners: Vec<Option<usize>>,
    /// What each entry means.
    pub descriptions: Vec<String>,
}

#[pymethods]
impl ObservationLayout {
    fn __len__(&self) -> usize {
        self.names.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "ObservationLayout({} entries: {})",
            self.names.len(),
            self.names.join(", ")
        )
    }
}

impl ObservationLayout {
    fn of(config: &EnvConfig) -> Self {
        let layout = config.observation_layout();
        let e = &layout.entries;
        Self {
            names: e.iter().map(|x| x.name.clone()).collect(),
            units: e.iter().map(|x| x.unit).collect(),
            low: e.iter().map(|x| x.low).collect(),
            high: e.iter().map(|x| x.high).collect(),
            kinds: e.iter().map(|x| x.kind.name()).collect(),
            corners: e.iter().map(|x| x.corner).collect(),
            descriptions: e.iter().map(|x| x.description.clone()).collect(),
        }
    }
}

/// What an environment is, fixed at its construction: what the Python layer reads instead of
/// private state (`env.unwrapped.facts`).
#[pyclass(module = "suspension_gym._core", frozen, get_all)]
pub struct EnvFacts {
    /// "quarter" or "half".
    pub model: &'static str,
    /// Number of controllable dampers (the action length).
    pub n_dampers: usize,
    /// The observation's layout.
    pub observation_layout: Py<ObservationLayout>,
    /// "sensors" or "full".
    pub observation_mode: &'static str,
    /// Names of the physical state's entries.
    pub state_names: Vec<&'static str>,
    /// Names of the per-episode values reported at episode end.
    pub info_names: Vec<String>,
    /// Whether each per-episode value is a count (reported as an integer).
    pub info_is_count: Vec<bool>,
    /// Names of the vehicle parameters drawn at each reset (`param_ranges`), as they appear in
    /// the reset info and the per-episode values.
    pub parameter_names: Vec<String>,
    /// c_min per damper (N*s/m), front first.
    pub c_min: Vec<f64>,
    /// c_max per damper (N*s/m), front first.
    pub c_max: Vec<f64>,
    /// The lowest command per damper, the action's bound: c_min (N*s/m), or 0 V for the MR
    /// damper.
    pub command_min: Vec<f64>,
    /// The highest command per damper: c_max (N*s/m), or the MR damper's highest voltage (V).
    pub command_max: Vec<f64>,
    /// Whether actions are in [-1, 1] (else the command's unit; always in the force mode).
    pub normalize_actions: bool,
    /// "damping" (the action is the command) or "force" (the damper force demanded).
    pub action_mode: &'static str,
    /// The force mode's `force_scale` (N); None in the damping mode.
    pub force_scale: Option<f64>,
    /// "next_step", "same_step" or "disabled".
    pub autoreset_mode: &'static str,
    /// Control steps per episode.
    pub episode_steps: usize,
    /// Control period (s).
    pub control_dt: f64,
    /// RK4 step (s).
    pub physics_dt: f64,
    /// Suspension travel each side of equilibrium (m).
    pub travel_limit: f64,
    /// The damper's compression coefficient over its rebound one (1: the linear damper).
    pub compression_ratio: f64,
    /// "linear", "asymmetric" or "mr".
    pub damper_model: &'static str,
    /// The MR damper's force scale (None for the other dampers).
    pub mr_force_scale: Option<f64>,
    /// The damper's lag time constant (s).
    pub damper_tau: f64,
    /// Control steps between a measurement and the observation that shows it.
    pub observation_delay: usize,
    /// Forward speed range (m/s), drawn uniformly per episode: (low, high), equal for a fixed
    /// speed.
    pub speed_range: (f64, f64),
    /// How far ahead of the front wheel the road is previewed (m); 0: no preview.
    pub preview_distance: f64,
    /// Distance between preview samples (m).
    pub preview_spacing: f64,
    /// How far behind the front wheel the previewed road is remembered (m); 0: no memory.
    pub preview_memory: f64,
    /// The vehicle parameters (SI units).
    pub params: Py<PyDict>,
    /// The reward weights.
    pub reward_weights: Py<PyDict>,
}

impl EnvFacts {
    /// The facts of `config`.
    pub fn of(py: Python<'_>, config: &EnvConfig) -> PyResult<Self> {
        let p = &config.params;
        let model = p.model;
        let axles: Vec<_> = (0..model.n_wheels()).map(|w| p.axle_of_wheel(w)).collect();
        Ok(Self {
            model: model.name(),
            n_dampers: model.n_wheels(),
            observation_layout: Py::new(py, ObservationLayout::of(config))?,
            observation_mode: match config.observation_mode {
                ObservationMode::Sensors => "sensors",
                ObservationMode::Full => "full",
            },
            state_names: model.shape().state_names.to_vec(),
            info_names: config.info_names(),
            info_is_count: config.info_is_count(),
            parameter_names: config.param_ranges.info_names(),
            c_min: axles.iter().map(|a| a.c_min).collect(),
            c_max: axles.iter().map(|a| a.c_max).collect(),
            command_min: (0..model.n_wheels())
                .map(|w| config.options.command_range(p, w).0)
                .collect(),
            command_max: (0..model.n_wheels())
                .map(|w| config.options.command_range(p, w).1)
                .collect(),
            normalize_actions: config.normalize_actions,
            action_mode: config.action_mode.name(),
            force_scale: match config.action_mode {
                ActionMode::Force { scale } => Some(scale),
                ActionMode::Damping => None,
            },
            autoreset_mode: match config.autoreset {
                AutoresetMode::NextStep => "next_step",
                AutoresetMode::SameStep => "same_step",
                AutoresetMode::Disabled => "disabled",
            },
            episode_steps: config.episode_steps,
            control_dt: config.control_dt,
            physics_dt: config.physics_dt(),
            travel_limit: config.options.travel_limit,
            compression_ratio: config.options.compression_ratio(),
            damper_model: config.options.damper.name(),
            mr_force_scale: config.options.damper.mr_force_scale(),
            damper_tau: config.damper_tau,
            observation_delay: config.sensors.delay,
            speed_range: config.speed_range,
            preview_distance: config.preview.distance,
            preview_spacing: config.preview.spacing,
            preview_memory: config.preview.memory,
            params: params_dict(py, p)?.unbind(),
            reward_weights: weights_dict(py, model, &config.reward_weights)?.unbind(),
        })
    }
}

/// The default reward weights of a model.
#[pyfunction]
pub fn default_reward_weights<'py>(py: Python<'py>, model: &str) -> PyResult<Bound<'py, PyDict>> {
    let model = model_kind(model)?;
    weights_dict(py, model, &RewardWeights::defaults(model))
}

/// The parameters of a preset (or the model's default preset) as a dict, with overrides.
#[pyfunction]
#[pyo3(signature = (model, preset=None, params=None))]
pub fn vehicle_params<'py>(
    py: Python<'py>,
    model: &str,
    preset: Option<&str>,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let p = params_from(model_kind(model)?, preset, params)?;
    params_dict(py, &p)
}

/// Every model's shape: a list of dicts with name, wheels, state_names, state_units,
/// corner_suffixes, wheel_axle (each wheel's axle), axle_suffixes (of the axles' parameters),
/// body_motions ("heave", "pitch", "roll"), default_preset, description.
#[pyfunction]
pub fn model_shapes(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    MODELS
        .iter()
        .map(|m| {
            let d = PyDict::new(py);
            d.set_item("name", m.name)?;
            d.set_item("wheels", m.wheels)?;
            d.set_item("state_names", m.state_names.to_vec())?;
            d.set_item("state_units", m.state_units.to_vec())?;
            d.set_item("corner_suffixes", m.corner_suffixes.to_vec())?;
            d.set_item("wheel_axle", m.wheel_axle.to_vec())?;
            d.set_item("axle_suffixes", m.axle_suffixes.to_vec())?;
            let motions: Vec<&str> = m.body_motions.iter().map(|b| b.name()).collect();
            d.set_item("body_motions", motions)?;
            d.set_item("default_preset", m.default_preset)?;
            d.set_item("description", m.description)?;
            Ok(d)
        })
        .collect()
}

/// The law registry: one dict per law, in the benchmark's order, with name, equations,
/// summary, parameters ({name: default}), parameter_docs ({name: doc}), signals, needs
/// ("sensors" or "full_state"), family ("thesis" or "beyond_thesis"), designed (whether its
/// gain is designed outside the hot path and given as lqr_gain).
#[pyfunction]
pub fn law_registry(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    LAWS.iter()
        .map(|spec| {
            let d = PyDict::new(py);
            d.set_item("name", spec.name)?;
            d.set_item("equations", spec.equations)?;
            d.set_item("summary", spec.summary)?;
            let parameters = PyDict::new(py);
            let docs = PyDict::new(py);
            for p in spec.parameters {
                parameters.set_item(p.name, p.default)?;
                docs.set_item(p.name, p.doc)?;
            }
            d.set_item("parameters", parameters)?;
            d.set_item("parameter_docs", docs)?;
            d.set_item("signals", spec.signals)?;
            d.set_item(
                "needs",
                match spec.needs {
                    LawNeeds::Sensors => "sensors",
                    LawNeeds::FullState => "full_state",
                    LawNeeds::Preview => "preview",
                },
            )?;
            d.set_item(
                "family",
                match spec.family {
                    LawFamily::Thesis => "thesis",
                    LawFamily::BeyondThesis => "beyond_thesis",
                },
            )?;
            d.set_item("designed", spec.build.is_none())?;
            Ok(d)
        })
        .collect()
}

/// The environment keywords of a kind ("single" or "vector"): (name, default, doc) in
/// documentation order.
#[pyfunction]
pub fn env_keywords(kind: &str) -> PyResult<Vec<(&'static str, &'static str, &'static str)>> {
    let kind = env_kind(kind)?;
    Ok(env_core::ENV_KEYWORD_GROUPS
        .iter()
        .flat_map(|g| g.iter())
        .filter(|k| kind.takes(k))
        .map(|k| (k.name, k.default, k.doc))
        .collect())
}

/// "single" or "vector" as an [`EnvKind`].
pub fn env_kind(kind: &str) -> PyResult<EnvKind> {
    match kind {
        "single" => Ok(EnvKind::Single),
        "vector" => Ok(EnvKind::Vector),
        other => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "invalid `kind`: must be \"single\" or \"vector\", got {other:?}"
        ))),
    }
}
