//! Keyword arguments: the values the Python API passes, the tables of every entry point's
//! keywords (with their defaults and meaning, from which the documentation and the errors are
//! made), and the parsers of the keyword groups several entry points share.
//!
//! The bindings turn Python objects into [`Value`]s and hand the whole keyword list to an entry
//! point's builder ([`crate::env::EnvConfig::from_keywords`],
//! [`crate::simulate::SimulationConfig::from_keywords`],
//! [`RoadProfileRequest::from_keywords`]), so that parsing, defaults and
//! validation live in one place, in Rust, and every error names the keyword it is about.
//! Unknown keywords are rejected before any value is looked at.

use crate::control::{Controller, Law};
use crate::error::{Error, Result};
use crate::road::{
    Bump, BumpSide, Iso8608, IsoRoad, RoadSpec, SpectralWeighting, TrackCoherence, Tracks,
};
use crate::vehicle::{
    DamperModel, ModelKind, ModelOptions, MrDamper, SPENCER_DRIVER_TAU, VehicleParams,
};

/// A keyword argument's value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// Python `None`.
    None,
    /// A boolean.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A float.
    Float(f64),
    /// A string.
    Str(String),
    /// A sequence of numbers.
    Floats(Vec<f64>),
    /// A sequence of strings.
    Strs(Vec<String>),
    /// A mapping from names to numbers.
    Map(Vec<(String, f64)>),
    /// A mapping from names to numbers or to sequences of numbers (a number is a sequence of
    /// one).
    MapOfFloats(Vec<(String, Vec<f64>)>),
}

impl Value {
    fn kind(&self) -> &'static str {
        match self {
            Self::None => "None",
            Self::Bool(_) => "bool",
            Self::Int(_) => "int",
            Self::Float(_) => "float",
            Self::Str(_) => "str",
            Self::Floats(_) => "sequence of numbers",
            Self::Strs(_) => "sequence of strings",
            Self::Map(_) | Self::MapOfFloats(_) => "dict",
        }
    }
}

/// A keyword argument of a public entry point, with its documentation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Keyword {
    /// The keyword.
    pub name: &'static str,
    /// Its default, as the documentation states it.
    pub default: &'static str,
    /// What it means, with its unit.
    pub doc: &'static str,
    /// Who takes it.
    pub scope: Scope,
}

/// Which environments take a keyword.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// Single and vector environments (and `simulate()` where it lists the keyword).
    All,
    /// The vector environment only.
    Vector,
}

/// An environment kind, for the keywords it takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvKind {
    /// `gym.make(...)`: one environment.
    Single,
    /// `gym.make_vec(..., vectorization_mode="vector_entry_point")`: the native vector env.
    Vector,
}

impl EnvKind {
    /// Whether this kind takes `keyword`.
    pub fn takes(self, keyword: &Keyword) -> bool {
        self == Self::Vector || keyword.scope == Scope::All
    }

    /// How the errors name the callee.
    pub fn callee(self) -> &'static str {
        match self {
            Self::Single => "the environment",
            Self::Vector => "the vector environment",
        }
    }
}

const fn keyword(name: &'static str, default: &'static str, doc: &'static str) -> Keyword {
    Keyword {
        name,
        default,
        doc,
        scope: Scope::All,
    }
}

const fn vector_keyword(name: &'static str, default: &'static str, doc: &'static str) -> Keyword {
    Keyword {
        name,
        default,
        doc,
        scope: Scope::Vector,
    }
}

/// The vehicle.
pub const VEHICLE_KEYWORDS: &[Keyword] = &[
    keyword(
        "preset",
        "the model's thesis preset",
        "vehicle parameters: \"thesis_quarter\" (Table 5.1) or \"thesis_half\" (Table 5.2)",
    ),
    keyword(
        "params",
        "{}",
        "dict of parameter overrides (SI units); suspension_gym.vehicle_params lists the names",
    ),
];
/// The physical model's options.
pub const MODEL_KEYWORDS: &[Keyword] = &[
    keyword(
        "tire_liftoff",
        "True",
        "the tyre cannot pull (False: the thesis' linear tyre)",
    ),
    keyword(
        "travel_limit",
        "0.1",
        "suspension travel each side of equilibrium (m)",
    ),
    keyword(
        "bump_stop_stiffness",
        "0",
        "stiffness of the bump stops beyond travel_limit (N/m); 0: none",
    ),
    keyword(
        "damper_tau",
        "0",
        "time constant of the damper's first-order lag (s); 0: ideal (default 0, and for \
         damper_model=\"mr\" Spencer et al.'s current driver, 1/190 s)",
    ),
    keyword(
        "damper_model",
        "\"linear\"",
        "\"linear\" (F = c V_rel), \"asymmetric\" (c in rebound, compression_ratio * c in \
         compression; the action is the rebound coefficient) or \"mr\" (the magnetorheological \
         damper of Spencer et al. 1997, modified Bouc-Wen; the action is its voltage, 0-2.25 V)",
    ),
    keyword(
        "compression_ratio",
        "0.5",
        "damper_model=\"asymmetric\": the compression coefficient over the rebound one",
    ),
    keyword(
        "mr_force_scale",
        "1",
        "damper_model=\"mr\": factor on every force parameter of the published MR damper",
    ),
];
/// The road kind.
pub const ROAD_KIND_KEYWORDS: &[Keyword] = &[keyword(
    "road",
    "\"iso8608\"",
    "\"iso8608\" (random road), \"bump\" (half-sine bump, eq 5.1) or \"flat\"",
)];
/// The ISO 8608 displacement PSD.
pub const ISO_PSD_KEYWORDS: &[Keyword] = &[
    keyword(
        "road_class",
        "\"C\"",
        "ISO 8608 class A-H (the class' geometric-mean Gd(n0))",
    ),
    keyword(
        "gd_n0",
        "-",
        "Gd(n0) at n0 = 0.1 cycles/m (m^3), instead of road_class",
    ),
    keyword(
        "thesis_k",
        "-",
        "the k of eq 5.13 (3-9), instead of road_class",
    ),
    keyword("waviness", "2", "PSD slope w of eq 5.5"),
    keyword(
        "n_min",
        "0.011",
        "lowest spatial frequency synthesised (cycles/m)",
    ),
    keyword(
        "n_max",
        "2.83",
        "highest spatial frequency synthesised (cycles/m)",
    ),
    keyword(
        "spectral_weighting",
        "\"bin_integral\"",
        "term amplitudes: \"bin_integral\" or \"point_sample\" (eq 5.12 literally)",
    ),
];
/// ISO 8608 road sampling (environments and `simulate()`).
pub const ROAD_DX_KEYWORDS: &[Keyword] = &[keyword("road_dx", "0.05", "road sample spacing (m)")];
/// The two tracks of a full car's road.
pub const TRACK_KEYWORDS: &[Keyword] = &[
    keyword(
        "track_coherence",
        "\"isotropic\"",
        "full car, ISO road: how the left and right tracks relate: \"isotropic\" (an isotropic \
         surface, tracks a front track width apart), \"identical\" or \"independent\"",
    ),
    keyword(
        "bump_side",
        "\"both\"",
        "full car, bump road: the bump across the road (\"both\") or on the \"left\" or \"right\" track",
    ),
];
/// The bump road.
pub const BUMP_KEYWORDS: &[Keyword] = &[
    keyword("bump_height", "0.1", "bump height (m)"),
    keyword("bump_length", "0.3", "bump length along the road (m)"),
    keyword(
        "bump_start",
        "0",
        "distance of the bump from the front wheel's start (m)",
    ),
];
/// Per-episode randomisation and the episode of an environment.
pub const EPISODE_KEYWORDS: &[Keyword] = &[
    keyword(
        "road_class_choices",
        "-",
        "ISO classes, one drawn uniformly at each reset (instead of road_class)",
    ),
    keyword("speed_kmh", "60", "forward speed (km/h)"),
    keyword(
        "speed_kmh_range",
        "-",
        "(low, high): a speed drawn uniformly at each reset (km/h)",
    ),
    keyword(
        "param_ranges",
        "{}",
        "dict of vehicle parameters drawn uniformly at each reset, name -> (low, high): \
         payload (kg added to the body), payload_position (m behind the CG; its shift follows), \
         spring_stiffness, tire_stiffness, unsprung_mass (factors on every axle's value); the \
         draws are in the reset info and the episode's values as param_<name>",
    ),
    keyword("control_dt", "0.01", "control period (s)"),
    keyword(
        "physics_dt",
        "0.001",
        "RK4 step (s); control_dt must be a whole multiple of it",
    ),
    keyword("episode_duration", "10", "episode length (s)"),
    keyword(
        "max_episode_steps",
        "-",
        "episode length in control steps; overrides episode_duration",
    ),
];
/// The reward, the action and the observation of an environment.
pub const INTERFACE_KEYWORDS: &[Keyword] = &[
    keyword(
        "reward_weights",
        "calibrated",
        "dict of the weights of the reward terms heave, pitch (half car), tyre, travel",
    ),
    keyword(
        "normalize_actions",
        "False",
        "actions in [-1, 1]: mapped linearly onto the command's range (else its unit), or with \
         action_mode=\"force\" onto forces through force_scale",
    ),
    keyword(
        "action_mode",
        "\"damping\"",
        "\"damping\" (the command: N*s/m, or the MR damper's V) or \"force\" (the damper force \
         demanded beyond the passive damper's c_sky V_rel, N, positive in extension: the damper \
         acts with (c_sky V_rel + F) / V_rel within [c_min, c_max] where that dissipates, else \
         c_min, V_rel the stroke velocity the observation showed; 0 acts with c_sky, the linear \
         damper's passive law, and every command stays reachable, so the best policy is the same \
         task's; needs normalize_actions=True, see force_scale)",
    ),
    keyword(
        "force_scale",
        "1000",
        "action_mode=\"force\": the action a in [-1, 1] demands F = force_scale * atanh(a) (N); \
         +-1: as hard as the damper goes",
    ),
    keyword(
        "observation_mode",
        "\"sensors\"",
        "\"sensors\" or \"full\" (the sensors, the state and the tyre deflections)",
    ),
    keyword(
        "observation_noise",
        "{}",
        "dict of Gaussian measurement-noise standard deviations (the entry's unit) per signal \
         (body_velocity, stroke_velocity, stroke, wheel_velocity, body_acc, state, \
         tire_deflection: every corner) or per entry of observation_names; seeded per episode",
    ),
    keyword(
        "observation_delay",
        "0",
        "control steps between a measurement and the observation that shows it (the damping \
         entries are never delayed)",
    ),
    keyword(
        "preview_distance",
        "0",
        "road preview (m ahead of the front axle; 0: none): the observation ends with the road \
         heights at preview_spacing, 2 preview_spacing, ... ahead, relative to the road under the \
         front wheel, per track (preview_<k>; the full car preview_left_<k>, preview_right_<k>)",
    ),
    keyword(
        "preview_spacing",
        "0.25",
        "distance between the preview samples (m)",
    ),
    keyword(
        "preview_memory",
        "0",
        "road remembered behind the front axle (m; 0: none), as the preview (or the front wheel) \
         saw it: what the rear wheels will meet. The observation ends with the heights at \
         preview_spacing, 2 preview_spacing, ... behind the front axle, relative to the road \
         under the front wheel, per track (memory_<k>; the full car memory_left_<k>, \
         memory_right_<k>); a wheelbase or more covers the rear wheels' road",
    ),
    keyword(
        "preview_noise",
        "0",
        "standard deviation of the preview's Gaussian noise (m, per sample and step, seeded per \
         episode as the sensor noise; the preview entries are delayed with observation_delay). \
         A remembered height is the mean of the preview's looks at it, one per sample: its noise \
         is preview_noise / sqrt(preview_distance / preview_spacing)",
    ),
];
/// Keywords the Python layer handles (listed here so that errors name every keyword).
pub const PYTHON_ENV_KEYWORDS: &[Keyword] = &[
    keyword("render_mode", "None", "gymnasium's render mode"),
    vector_keyword("num_envs", "1", "number of sub-environments"),
    vector_keyword(
        "copy",
        "True",
        "return copies of the internal buffers from reset() and step()",
    ),
];
/// The vector environment's own keywords.
pub const VECTOR_KEYWORDS: &[Keyword] = &[
    vector_keyword("num_threads", "all cores", "engine worker threads"),
    vector_keyword(
        "autoreset_mode",
        "NEXT_STEP",
        "gymnasium's AutoresetMode: NEXT_STEP, SAME_STEP or DISABLED",
    ),
];

/// Every keyword of the environments, in documentation order.
pub const ENV_KEYWORD_GROUPS: &[&[Keyword]] = &[
    VEHICLE_KEYWORDS,
    ROAD_KIND_KEYWORDS,
    ISO_PSD_KEYWORDS,
    ROAD_DX_KEYWORDS,
    BUMP_KEYWORDS,
    TRACK_KEYWORDS,
    EPISODE_KEYWORDS,
    MODEL_KEYWORDS,
    INTERFACE_KEYWORDS,
    VECTOR_KEYWORDS,
    PYTHON_ENV_KEYWORDS,
];

/// The keywords of `simulate()` beyond the vehicle, model and road ones.
pub const SIMULATE_KEYWORDS: &[Keyword] = &[
    keyword("model", "\"half\"", "\"quarter\" or \"half\""),
    keyword("seed", "0", "the seed that names the random road"),
    keyword("speed_kmh", "60", "forward speed (km/h)"),
    keyword("duration", "10", "simulated time (s)"),
    keyword("dt", "1e-4", "integration step (s)"),
    keyword(
        "controller",
        "\"passive\"",
        "a law of suspension_gym.baselines.NAMES",
    ),
    keyword(
        "controller_params",
        "{}",
        "dict of the law's parameters (suspension_gym.baselines.describe lists them)",
    ),
    keyword(
        "lqr_gain",
        "designed",
        "clipped_lqr's and clipped_preview_lqr's gain K (n_dampers x state length)",
    ),
    keyword(
        "preview_distance",
        "0",
        "road preview of clipped_preview_lqr, ahead of the front axle (m)",
    ),
    keyword(
        "preview_spacing",
        "0.25",
        "distance between clipped_preview_lqr's preview samples (m)",
    ),
    keyword(
        "preview_gain",
        "designed",
        "clipped_preview_lqr's gain G (n_dampers x preview samples of every track)",
    ),
];
/// Every keyword of `simulate()`.
pub const SIMULATE_KEYWORD_GROUPS: &[&[Keyword]] = &[
    SIMULATE_KEYWORDS,
    VEHICLE_KEYWORDS,
    ROAD_KIND_KEYWORDS,
    ISO_PSD_KEYWORDS,
    ROAD_DX_KEYWORDS,
    BUMP_KEYWORDS,
    TRACK_KEYWORDS,
    MODEL_KEYWORDS,
];

/// The keywords of `roads.iso8608()` beyond the PSD ones.
pub const ROAD_PROFILE_KEYWORDS: &[Keyword] = &[
    keyword("length", "250", "length of the profile (m)"),
    keyword("dx", "0.05", "sample spacing (m)"),
    keyword("seed", "0", "the seed that names the road"),
];
/// Every keyword of `roads.iso8608()`.
pub const ROAD_PROFILE_KEYWORD_GROUPS: &[&[Keyword]] = &[ROAD_PROFILE_KEYWORDS, ISO_PSD_KEYWORDS];

/// The names of the keywords of `groups` that `keep` selects, in order.
pub fn keyword_names(groups: &[&[Keyword]], keep: impl Fn(&Keyword) -> bool) -> Vec<&'static str> {
    groups
        .iter()
        .flat_map(|g| g.iter())
        .filter(|k| keep(k))
        .map(|k| k.name)
        .collect()
}

/// Keyword arguments being consumed; whatever is left at [`Kwargs::finish`] is an error.
#[derive(Debug)]
pub struct Kwargs {
    entries: Vec<(String, Value)>,
}

impl Kwargs {
    /// Wrap the keyword list of `callee`, which accepts exactly `accepted`: any other keyword is
    /// an [`crate::ErrorKind::UnexpectedKeyword`] error, raised before any value is looked at.
    pub fn new(entries: Vec<(String, Value)>, callee: &str, accepted: &[&str]) -> Result<Self> {
        if let Some((name, _)) = entries
            .iter()
            .find(|(k, _)| !accepted.contains(&k.as_str()))
        {
            return Err(Error::unexpected_keyword(callee, name, accepted));
        }
        Ok(Self { entries })
    }

    fn take(&mut self, name: &'static str) -> Option<Value> {
        let index = self.entries.iter().position(|(k, _)| k == name)?;
        match self.entries.remove(index).1 {
            Value::None => None,
            v => Some(v),
        }
    }

    fn type_error(name: &str, expected: &str, got: &Value) -> Error {
        Error::invalid(name, format!("must be {expected}, got a {}", got.kind()))
    }

    /// Whether `name` was given at all (even as None); does not consume it.
    pub fn contains(&self, name: &str) -> bool {
        self.entries.iter().any(|(k, _)| k == name)
    }

    /// Whether `name` was given (and not None); does not consume it.
    pub fn has(&self, name: &str) -> bool {
        self.entries
            .iter()
            .any(|(k, v)| k == name && *v != Value::None)
    }

    /// A real number (ints accepted, bools not).
    pub fn f64(&mut self, name: &'static str) -> Result<Option<f64>> {
        match self.take(name) {
            None => Ok(None),
            Some(Value::Float(x)) => Ok(Some(x)),
            Some(Value::Int(i)) => Ok(Some(i as f64)),
            Some(v) => Err(Self::type_error(name, "a number", &v)),
        }
    }

    /// A real number with a default.
    pub fn f64_or(&mut self, name: &'static str, default: f64) -> Result<f64> {
        Ok(self.f64(name)?.unwrap_or(default))
    }

    /// An integer (integral floats are not accepted: a seed of 1.5 is a mistake).
    pub fn i64(&mut self, name: &'static str) -> Result<Option<i64>> {
        match self.take(name) {
            None => Ok(None),
            Some(Value::Int(i)) => Ok(Some(i)),
            Some(v) => Err(Self::type_error(name, "an integer", &v)),
        }
    }

    /// A boolean.
    pub fn bool_or(&mut self, name: &'static str, default: bool) -> Result<bool> {
        match self.take(name) {
            None => Ok(default),
            Some(Value::Bool(b)) => Ok(b),
            Some(v) => Err(Self::type_error(name, "True or False", &v)),
        }
    }

    /// A string.
    pub fn str(&mut self, name: &'static str) -> Result<Option<String>> {
        match self.take(name) {
            None => Ok(None),
            Some(Value::Str(s)) => Ok(Some(s)),
            Some(v) => Err(Self::type_error(name, "a string", &v)),
        }
    }

    /// A string with a default.
    pub fn str_or(&mut self, name: &'static str, default: &str) -> Result<String> {
        Ok(self.str(name)?.unwrap_or_else(|| default.to_string()))
    }

    /// A mapping of names to numbers.
    pub fn map(&mut self, name: &'static str) -> Result<Vec<(String, f64)>> {
        match self.take(name) {
            None => Ok(Vec::new()),
            Some(Value::Map(m)) => Ok(m),
            Some(Value::MapOfFloats(m)) => {
                let (key, _) = m.iter().find(|(_, v)| v.len() != 1).expect("a sequence");
                Err(Error::invalid(
                    format!("{name}[{key:?}]"),
                    "must be a number, got a sequence",
                ))
            }
            Some(v) => Err(Self::type_error(name, "a dict of names to numbers", &v)),
        }
    }

    /// A dict of names to (low, high) ranges; a number is the range of one value.
    pub fn ranges(&mut self, name: &'static str) -> Result<Vec<(String, f64, f64)>> {
        let entries: Vec<(String, Vec<f64>)> = match self.take(name) {
            None => return Ok(Vec::new()),
            Some(Value::Map(m)) => m.into_iter().map(|(k, v)| (k, vec![v])).collect(),
            Some(Value::MapOfFloats(m)) => m,
            Some(v) => return Err(Self::type_error(name, "a dict of names to (low, high)", &v)),
        };
        entries
            .into_iter()
            .map(|(key, values)| match values[..] {
                [value] => Ok((key, value, value)),
                [low, high] => Ok((key, low, high)),
                _ => Err(Error::invalid(
                    format!("{name}[{key:?}]"),
                    format!(
                        "must be (low, high) or one number, got {} numbers",
                        values.len()
                    ),
                )),
            })
            .collect()
    }

    /// A sequence of numbers.
    pub fn floats(&mut self, name: &'static str) -> Result<Option<Vec<f64>>> {
        match self.take(name) {
            None => Ok(None),
            Some(Value::Floats(v)) => Ok(Some(v)),
            Some(v) => Err(Self::type_error(name, "a sequence of numbers", &v)),
        }
    }

    /// A sequence of strings (a single string counts as one).
    pub fn strs(&mut self, name: &'static str) -> Result<Option<Vec<String>>> {
        match self.take(name) {
            None => Ok(None),
            Some(Value::Strs(v)) => Ok(Some(v)),
            Some(Value::Str(s)) => Ok(Some(vec![s])),
            Some(v) => Err(Self::type_error(name, "a sequence of strings", &v)),
        }
    }

    /// Fail on any keyword nobody consumed: an accepted keyword that does not apply to this
    /// configuration (e.g. `bump_height` on an ISO road).
    /// A keyword given as None means its default and is never an error.
    pub fn finish(self) -> Result<()> {
        match self.entries.iter().find(|(_, v)| *v != Value::None) {
            Some((name, _)) => Err(Error::invalid(
                name.clone(),
                "does not apply to this configuration",
            )),
            None => Ok(()),
        }
    }
}

/// Require a speed in (0, [`MAX_SPEED_KMH`]] km/h.
pub fn require_speed(name: &str, kmh: f64) -> Result<()> {
    if kmh.is_finite() && kmh > 0.0 && kmh <= MAX_SPEED_KMH {
        Ok(())
    } else {
        Err(Error::invalid(
            name,
            format!("must be a speed in (0, {MAX_SPEED_KMH}] km/h, got {kmh}"),
        ))
    }
}

/// Parse `preset` and `params` into validated vehicle parameters of `model`.
pub fn vehicle_params(kw: &mut Kwargs, model: ModelKind) -> Result<VehicleParams> {
    let preset = kw.str_or("preset", model.default_preset())?;
    let overrides = kw.map("params")?;
    VehicleParams::preset(&preset, model)?.with_overrides(&overrides)
}

/// Parse the model options (`tire_liftoff`, `travel_limit`, `bump_stop_stiffness`,
/// `damper_model` with `compression_ratio` or `mr_force_scale`).
pub fn model_options(kw: &mut Kwargs, tire_liftoff_default: bool) -> Result<ModelOptions> {
    let defaults = ModelOptions::default();
    let compression_ratio = kw.f64("compression_ratio")?;
    let mr_force_scale = kw.f64("mr_force_scale")?;
    let model = kw.str_or("damper_model", "linear")?;
    let options = ModelOptions {
        tire_liftoff: kw.bool_or("tire_liftoff", tire_liftoff_default)?,
        travel_limit: kw.f64_or("travel_limit", defaults.travel_limit)?,
        bump_stop_stiffness: kw.f64_or("bump_stop_stiffness", defaults.bump_stop_stiffness)?,
        damper: damper_model(&model, compression_ratio, mr_force_scale)?,
    };
    options.validate()?;
    Ok(options)
}

/// The damper of the keywords `damper_model` (`name`), `compression_ratio` and
/// `mr_force_scale` (None where not given): each of the last two applies to its model only.
pub fn damper_model(
    name: &str,
    compression_ratio: Option<f64>,
    mr_force_scale: Option<f64>,
) -> Result<DamperModel> {
    let only_for = |keyword: &str, model: &str| {
        Err(Error::invalid(
            keyword,
            format!("applies to damper_model=\"{model}\" only"),
        ))
    };
    if compression_ratio.is_some() && name != "asymmetric" {
        return only_for("compression_ratio", "asymmetric");
    }
    if mr_force_scale.is_some() && name != "mr" {
        return only_for("mr_force_scale", "mr");
    }
    let damper = match name {
        "linear" => DamperModel::Linear,
        "asymmetric" => DamperModel::Asymmetric {
            compression_ratio: compression_ratio.unwrap_or(DEFAULT_COMPRESSION_RATIO),
        },
        "mr" => DamperModel::Mr(MrDamper::spencer_1997(mr_force_scale.unwrap_or(1.0))?),
        other => {
            return Err(Error::invalid(
                "damper_model",
                format!("must be \"linear\", \"asymmetric\" or \"mr\", got {other:?}"),
            ));
        }
    };
    damper.validate()?;
    Ok(damper)
}

/// Parse `damper_tau` (s): 0 (an ideal damper) by default, and for the MR damper the time
/// constant of Spencer et al.'s current driver ([`SPENCER_DRIVER_TAU`]).
pub fn damper_tau(kw: &mut Kwargs, options: &ModelOptions) -> Result<f64> {
    let default = if options.mr().is_some() {
        SPENCER_DRIVER_TAU
    } else {
        0.0
    };
    kw.f64_or("damper_tau", default)
}

/// The asymmetric damper's compression-to-rebound ratio by default: passenger-car dampers are
/// built softer in compression than in rebound, typically by a factor 2 to 3 (Dixon, The
/// Shock Absorber Handbook, 2nd ed., 2007, ch. 1).
pub const DEFAULT_COMPRESSION_RATIO: f64 = 0.5;

/// Parse the ISO 8608 PSD keywords: `road_class` or `gd_n0` or `thesis_k` (at most one),
/// `waviness`, `n_min`, `n_max`, `spectral_weighting`.
pub fn iso_psd(kw: &mut Kwargs, default_class: &str) -> Result<Iso8608> {
    let class = kw.str("road_class")?;
    let gd = kw.f64("gd_n0")?;
    let k = kw.i64("thesis_k")?;
    let given = [class.is_some(), gd.is_some(), k.is_some()]
        .iter()
        .filter(|b| **b)
        .count();
    if given > 1 {
        return Err(Error::invalid(
            "road_class",
            "give only one of road_class, gd_n0 and thesis_k",
        ));
    }
    let base = match (class, gd, k) {
        (Some(c), _, _) => Iso8608::class(&c)?,
        (_, Some(g), _) => Iso8608::with_gd_n0(g)?,
        (_, _, Some(k)) => Iso8608::thesis_k(k)?,
        _ => Iso8608::class(default_class)?,
    };
    let weighting = match kw.str("spectral_weighting")? {
        Some(w) => SpectralWeighting::parse(&w)?,
        None => base.weighting,
    };
    let psd = Iso8608 {
        waviness: kw.f64_or("waviness", base.waviness)?,
        n_min: kw.f64_or("n_min", base.n_min)?,
        n_max: kw.f64_or("n_max", base.n_max)?,
        weighting,
        ..base
    };
    psd.validate()?;
    Ok(psd)
}

/// Parse the bump geometry keywords (and, on a two-track road, `bump_side`).
pub fn bump(kw: &mut Kwargs, two_tracks: bool) -> Result<Bump> {
    let d = Bump::default();
    let side = match kw.str("bump_side")? {
        Some(side) if two_tracks => BumpSide::parse(&side)?,
        Some(_) => return Err(one_track("bump_side")),
        None => d.side,
    };
    let b = Bump {
        height: kw.f64_or("bump_height", d.height)?,
        length: kw.f64_or("bump_length", d.length)?,
        start: kw.f64_or("bump_start", d.start)?,
        side,
    };
    b.validate()?;
    Ok(b)
}

fn one_track(name: &str) -> Error {
    Error::invalid(
        name,
        "applies to a road of two tracks (the full car) only; this model drives on one",
    )
}

/// The road a vehicle drives on: one track, or (a rolling body: the full car) two tracks a
/// front track width apart.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TrackLayout {
    /// Every wheel on one track.
    One,
    /// Left and right wheels on their own tracks, `separation` metres apart.
    Two {
        /// Lateral distance between the tracks (m).
        separation: f64,
    },
}

impl TrackLayout {
    /// The layout of `params`' model.
    pub fn of(params: &VehicleParams) -> Self {
        if params.model.shape().has(crate::vehicle::BodyMotion::Roll) {
            Self::Two {
                separation: params.track_width[0],
            }
        } else {
            Self::One
        }
    }
}

/// Default road sample spacing (m).
pub const DEFAULT_ROAD_DX: f64 = 0.05;

/// Parse a seed: a non-negative integer (default 0).
pub fn seed(kw: &mut Kwargs) -> Result<u64> {
    match kw.i64("seed")? {
        None => Ok(0),
        Some(s) if s >= 0 => Ok(s as u64),
        Some(s) => Err(Error::invalid(
            "seed",
            format!("must be a non-negative integer, got {s}"),
        )),
    }
}

/// Parse `road` and its keywords, for a road of `layout`.
pub fn road_spec(kw: &mut Kwargs, layout: TrackLayout) -> Result<RoadSpec> {
    let road = kw.str_or("road", "iso8608")?;
    let keywords_of = |kind: &str| -> Vec<&'static str> {
        match kind {
            "iso8608" => {
                let mut names = keyword_names(&[ISO_PSD_KEYWORDS, ROAD_DX_KEYWORDS], |_| true);
                names.push("track_coherence");
                names
            }
            "bump" => {
                let mut names = keyword_names(&[BUMP_KEYWORDS], |_| true);
                names.push("bump_side");
                names
            }
            _ => Vec::new(),
        }
    };
    for other in ["iso8608", "bump"] {
        if other != road
            && let Some(name) = keywords_of(other).into_iter().find(|k| kw.has(k))
        {
            return Err(Error::invalid(
                name,
                format!("applies to road=\"{other}\" only, but road=\"{road}\""),
            ));
        }
    }
    match road.as_str() {
        "iso8608" => {
            let psd = iso_psd(kw, "C")?;
            let dx = kw.f64_or("road_dx", DEFAULT_ROAD_DX)?;
            let coherence = kw.str("track_coherence")?;
            let tracks = match (layout, coherence) {
                (TrackLayout::One, None) => Tracks::One,
                (TrackLayout::One, Some(_)) => return Err(one_track("track_coherence")),
                (TrackLayout::Two { separation }, name) => Tracks::Two(TrackCoherence::parse(
                    name.as_deref().unwrap_or("isotropic"),
                    separation,
                )?),
            };
            Ok(RoadSpec::Iso8608 { psd, dx, tracks })
        }
        "bump" => Ok(RoadSpec::Bump(bump(kw, layout != TrackLayout::One)?)),
        "flat" => Ok(RoadSpec::Flat),
        other => Err(Error::invalid(
            "road",
            format!("must be \"iso8608\", \"bump\" or \"flat\", got {other:?}"),
        )),
    }
}

/// Parse `controller` and `controller_params` (and, for `clipped_lqr`, `lqr_gain`; for
/// `clipped_preview_lqr` also `preview_gain`).
pub fn controller(kw: &mut Kwargs, default: &str, model: ModelKind) -> Result<Controller> {
    let name = kw.str_or("controller", default)?;
    let params = kw.map("controller_params")?;
    let gain = kw.floats("lqr_gain")?;
    let preview_gain = kw.floats("preview_gain")?;
    if name != "clipped_preview_lqr" {
        if preview_gain.is_some() {
            return Err(Error::invalid(
                "preview_gain",
                format!("applies to controller=\"clipped_preview_lqr\" only, not {name:?}"),
            ));
        }
        return controller_of(&name, &params, gain, model);
    }
    if !params.is_empty() {
        return Err(Error::invalid(
            "controller_params",
            format!("{name} takes its design through lqr_gain and preview_gain"),
        ));
    }
    let (Some(gain), Some(preview_gain)) = (gain, preview_gain) else {
        return Err(Error::invalid(
            "preview_gain",
            format!(
                "{name} needs lqr_gain and preview_gain (suspension_gym.baselines.preview_lqr_design designs them)"
            ),
        ));
    };
    Ok(Controller::PreviewLqr(
        crate::control::lqr::ClippedPreviewLqr::new(
            gain,
            preview_gain,
            model.n_wheels(),
            model.state_len(),
        )?,
    ))
}

/// The controller `name` (a law of the registry [`crate::control::LAWS`]) with the law
/// parameters `params`, or, for a designed law (the clipped LQR), the gain `gain`,
/// n_dampers x state length, row-major.
pub fn controller_of(
    name: &str,
    params: &[(String, f64)],
    gain: Option<Vec<f64>>,
    model: ModelKind,
) -> Result<Controller> {
    let spec = crate::control::law_spec(name)?;
    if spec.build.is_some() {
        if gain.is_some() {
            return Err(Error::invalid(
                "lqr_gain",
                format!("applies to controller=\"clipped_lqr\" only, not {name:?}"),
            ));
        }
        return Ok(Controller::Law(Law::from_name(name, params)?));
    }
    if name != "clipped_lqr" {
        return Err(Error::invalid(
            "controller",
            format!(
                "{name} keeps a state or reads the environment's observations beyond the car's state; \
                 run it on an environment with suspension_gym.baselines.make({name:?}, env)"
            ),
        ));
    }
    if !params.is_empty() {
        return Err(Error::invalid(
            "controller_params",
            format!("{name} takes its design through lqr_gain"),
        ));
    }
    let gain = gain.ok_or_else(|| {
        Error::invalid(
            "lqr_gain",
            format!("{name} needs its gain (suspension_gym.baselines.lqr_gain designs one)"),
        )
    })?;
    Ok(Controller::Lqr(crate::control::lqr::ClippedLqr::new(
        gain,
        model.n_wheels(),
        model.state_len(),
    )?))
}

/// Road a run of `duration` s at `speed` m/s drives over, rear wheel start to front wheel end,
/// with a margin (m).
pub fn road_length_needed(params: &VehicleParams, speed: f64, duration: f64) -> f64 {
    params.wheelbase() + speed * duration + 1.0
}

/// Shortest integration or control step accepted (s): below it the ISO 2631 weighting filter
/// and the time base lose precision, and nothing physical needs it.
pub const MIN_STEP: f64 = 1e-6;
/// Highest speed accepted (km/h).
pub const MAX_SPEED_KMH: f64 = 500.0;

/// The keywords an environment of `kind` passes to [`crate::env::EnvConfig::from_keywords`]
/// (the Python layer handles [`PYTHON_ENV_KEYWORDS`] itself).
pub fn env_keywords(kind: EnvKind) -> Vec<&'static str> {
    keyword_names(ENV_KEYWORD_GROUPS, |k| kind.takes(k))
}

/// A request for the first `n_samples` heights of the ISO 8608 road of `seed`
/// (`suspension_gym.roads.iso8608`).
#[derive(Clone, Debug)]
pub struct RoadProfileRequest {
    /// The road's synthesis.
    pub road: IsoRoad,
    /// Samples wanted: `round(length / dx)`.
    pub n_samples: usize,
    /// The seed that names the road.
    pub seed: u64,
}

impl RoadProfileRequest {
    /// Parse the keywords of `roads.iso8608()` (see [`ROAD_PROFILE_KEYWORD_GROUPS`]): the PSD
    /// ones, `length` (m), `dx` (m), `seed`.
    pub fn from_keywords(entries: Vec<(String, Value)>) -> Result<RoadProfileRequest> {
        let accepted = keyword_names(ROAD_PROFILE_KEYWORD_GROUPS, |_| true);
        let mut kw = Kwargs::new(entries, "roads.iso8608()", &accepted)?;
        let psd = iso_psd(&mut kw, "C")?;
        let length = kw.f64_or("length", 250.0)?;
        let dx = kw.f64_or("dx", DEFAULT_ROAD_DX)?;
        let seed = seed(&mut kw)?;
        kw.finish()?;
        crate::error::require_positive("length", length)?;
        let road = IsoRoad::new(psd, dx, "dx")?;
        road.samples_for(length, "length")?;
        Ok(RoadProfileRequest {
            n_samples: ((length / dx).round() as usize).max(1),
            road,
            seed,
        })
    }
}
