//! Configuration from named values (the keyword arguments of the Python API).
//!
//! The bindings turn Python objects into [`Value`]s and hand the whole keyword list to the
//! builders here, so that parsing, defaults and validation live in one place, in Rust, and
//! every error names the keyword it is about. Unknown keywords are rejected.

use crate::control::{Controller, Law};
use crate::error::{Error, Result};
use crate::model::ModelOptions;
use crate::params::{ModelKind, VehicleParams};
use crate::road::{Bump, Iso8608, RoadSpec, SpectralWeighting};
use crate::simulate::SimulationConfig;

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
            Self::Map(_) => "dict",
        }
    }
}

/// Keyword arguments being consumed; whatever is left at [`Kwargs::finish`] is an error.
#[derive(Debug)]
pub struct Kwargs {
    entries: Vec<(String, Value)>,
    known: Vec<&'static str>,
}

impl Kwargs {
    /// Wrap a keyword list.
    pub fn new(entries: Vec<(String, Value)>) -> Self {
        Self {
            entries,
            known: Vec::new(),
        }
    }

    fn take(&mut self, name: &'static str) -> Option<Value> {
        self.known.push(name);
        let index = self.entries.iter().position(|(k, _)| k == name)?;
        match self.entries.remove(index).1 {
            Value::None => None,
            v => Some(v),
        }
    }

    fn type_error(name: &str, expected: &str, got: &Value) -> Error {
        Error::invalid(name, format!("must be {expected}, got a {}", got.kind()))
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
            Some(v) => Err(Self::type_error(name, "a dict of names to numbers", &v)),
        }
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

    /// Fail on any keyword nobody consumed.
    pub fn finish(self, what: &str) -> Result<()> {
        if let Some((name, _)) = self.entries.first() {
            let mut known = self.known.clone();
            known.sort_unstable();
            known.dedup();
            return Err(Error::invalid(
                name.clone(),
                format!(
                    "is not a keyword argument of {what}; accepted: {}",
                    known.join(", ")
                ),
            ));
        }
        Ok(())
    }
}

fn require_speed(name: &str, kmh: f64) -> Result<()> {
    if kmh.is_finite() && kmh > 0.0 && kmh <= MAX_SPEED_KMH {
        Ok(())
    } else {
        Err(Error::invalid(
            name,
            format!("must be a speed in (0, {MAX_SPEED_KMH}] km/h, got {kmh}"),
        ))
    }
}

/// Parse `model`, `preset` and `params` into validated vehicle parameters.
pub fn vehicle_params(kw: &mut Kwargs, model: ModelKind) -> Result<VehicleParams> {
    let preset = kw.str_or("preset", model.default_preset())?;
    let overrides = kw.map("params")?;
    VehicleParams::preset(&preset, model)?.with_overrides(&overrides)
}

/// Parse the model options (`tire_liftoff`, `travel_limit`, `bump_stop_stiffness`).
pub fn model_options(kw: &mut Kwargs, tire_liftoff_default: bool) -> Result<ModelOptions> {
    let defaults = ModelOptions::default();
    let options = ModelOptions {
        tire_liftoff: kw.bool_or("tire_liftoff", tire_liftoff_default)?,
        travel_limit: kw.f64_or("travel_limit", defaults.travel_limit)?,
        bump_stop_stiffness: kw.f64_or("bump_stop_stiffness", defaults.bump_stop_stiffness)?,
    };
    options.validate()?;
    Ok(options)
}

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

/// Parse the bump geometry keywords.
pub fn bump(kw: &mut Kwargs) -> Result<Bump> {
    let d = Bump::default();
    let b = Bump {
        height: kw.f64_or("bump_height", d.height)?,
        length: kw.f64_or("bump_length", d.length)?,
        start: kw.f64_or("bump_start", d.start)?,
    };
    b.validate()?;
    Ok(b)
}

/// Keywords of the ISO 8608 road.
pub const ISO_KEYWORDS: [&str; 9] = [
    "road_class",
    "gd_n0",
    "thesis_k",
    "waviness",
    "n_min",
    "n_max",
    "spectral_weighting",
    "road_dx",
    "road_length",
];
/// Keywords of the bump road.
pub const BUMP_KEYWORDS: [&str; 3] = ["bump_height", "bump_length", "bump_start"];

/// Default road sample spacing (m).
pub const DEFAULT_ROAD_DX: f64 = 0.05;

/// Parse `road` and its keywords; `min_length` (m) is how much road the run needs.
pub fn road_spec(kw: &mut Kwargs, min_length: f64) -> Result<RoadSpec> {
    let road = kw.str_or("road", "iso8608")?;
    let keywords_of = |kind: &str| -> &'static [&'static str] {
        match kind {
            "iso8608" => &ISO_KEYWORDS,
            "bump" => &BUMP_KEYWORDS,
            _ => &[],
        }
    };
    for other in ["iso8608", "bump"] {
        if other != road {
            if let Some(name) = keywords_of(other).iter().find(|k| kw.has(k)) {
                return Err(Error::invalid(
                    *name,
                    format!("applies to road=\"{other}\" only, but road=\"{road}\""),
                ));
            }
        }
    }
    match road.as_str() {
        "iso8608" => {
            let psd = iso_psd(kw, "C")?;
            let dx = kw.f64_or("road_dx", DEFAULT_ROAD_DX)?;
            let length = kw.f64_or("road_length", min_length)?;
            Ok(RoadSpec::Iso8608 { psd, dx, length })
        }
        "bump" => Ok(RoadSpec::Bump(bump(kw)?)),
        "flat" => Ok(RoadSpec::Flat),
        other => Err(Error::invalid(
            "road",
            format!("must be \"iso8608\", \"bump\" or \"flat\", got {other:?}"),
        )),
    }
}

/// Parse `controller` and `controller_params` (and, for `clipped_lqr`, `lqr_gain`).
pub fn controller(kw: &mut Kwargs, default: &str, model: ModelKind) -> Result<Controller> {
    let name = kw.str_or("controller", default)?;
    let params = kw.map("controller_params")?;
    let gain = kw.floats("lqr_gain")?;
    if name == "clipped_lqr" {
        if !params.is_empty() {
            return Err(Error::invalid(
                "controller_params",
                "clipped_lqr takes its design through lqr_gain",
            ));
        }
        let gain = gain.ok_or_else(|| {
            Error::invalid(
                "lqr_gain",
                "clipped_lqr needs its gain (suspension_gym.baselines.lqr_gain designs one)",
            )
        })?;
        return Ok(Controller::Lqr(crate::control::lqr::ClippedLqr::new(
            gain,
            model.n_wheels(),
            model.state_len(),
        )?));
    }
    if gain.is_some() {
        return Err(Error::invalid(
            "lqr_gain",
            "applies to controller=\"clipped_lqr\" only",
        ));
    }
    Ok(Controller::Law(Law::from_name(&name, &params)?))
}

/// Build a [`SimulationConfig`] from the keywords of `suspension_gym.simulate`.
pub fn simulation(entries: Vec<(String, Value)>) -> Result<SimulationConfig> {
    let mut kw = Kwargs::new(entries);
    let model = ModelKind::parse(&kw.str_or("model", "half")?)?;
    let params = vehicle_params(&mut kw, model)?;
    let options = model_options(&mut kw, true)?;
    let speed_kmh = kw.f64_or("speed_kmh", 60.0)?;
    require_speed("speed_kmh", speed_kmh)?;
    let duration = kw.f64_or("duration", 10.0)?;
    crate::error::require_positive("duration", duration)?;
    let speed = speed_kmh / 3.6;
    let road = road_spec(&mut kw, speed * duration + params.wheelbase() + 1.0)?;
    let seed = kw.i64("seed")?.unwrap_or(0);
    let dt = kw.f64_or("dt", 1e-4)?;
    if dt.is_finite() && dt > 0.0 && dt < MIN_STEP {
        return Err(Error::invalid(
            "dt",
            format!("must be at least {MIN_STEP} s, got {dt}"),
        ));
    }
    let damper_tau = kw.f64_or("damper_tau", 0.0)?;
    let controller = controller(&mut kw, "passive", model)?;
    kw.finish("simulate()")?;
    Ok(SimulationConfig {
        params,
        options,
        road,
        seed: seed as u64,
        speed,
        duration,
        dt,
        damper_tau,
        controller,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn kw(pairs: &[(&str, Value)]) -> Vec<(String, Value)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect()
    }

    #[test]
    fn defaults_and_overrides() {
        let c = simulation(kw(&[
            ("speed_kmh", Value::Int(80)),
            ("model", Value::Str("quarter".into())),
        ]))
        .unwrap();
        assert_eq!(c.params.model, ModelKind::Quarter);
        assert!((c.speed - 80.0 / 3.6).abs() < 1e-12);
        assert!(c.options.tire_liftoff);
        assert!(matches!(c.road, RoadSpec::Iso8608 { .. }));
    }

    #[test]
    fn every_error_names_its_keyword() {
        let cases: Vec<(Vec<(String, Value)>, &str)> = vec![
            (kw(&[("road_class", Value::Str("Q".into()))]), "road_class"),
            (
                kw(&[("controller", Value::Str("sky".into()))]),
                "controller",
            ),
            (kw(&[("speed_kmh", Value::Float(0.0))]), "speed_kmh"),
            (kw(&[("speed_kmh", Value::Str("fast".into()))]), "speed_kmh"),
            (kw(&[("dt", Value::Float(-1.0))]), "dt"),
            (kw(&[("duration", Value::Float(-1.0))]), "duration"),
            (kw(&[("road", Value::Str("gravel".into()))]), "road"),
            (kw(&[("model", Value::Str("full".into()))]), "model"),
            (
                kw(&[("params", Value::Map(vec![("sprung_mass".into(), -3.0)]))]),
                "params[\"sprung_mass\"]",
            ),
            (kw(&[("bogus", Value::Int(1))]), "bogus"),
            (kw(&[("tire_liftoff", Value::Int(1))]), "tire_liftoff"),
            (
                kw(&[
                    ("road_class", Value::Str("A".into())),
                    ("gd_n0", Value::Float(1e-5)),
                ]),
                "road_class",
            ),
            (
                kw(&[
                    ("road", Value::Str("bump".into())),
                    ("road_class", Value::Str("A".into())),
                ]),
                "road_class",
            ),
        ];
        for (args, name) in cases {
            let err = simulation(args.clone())
                .and_then(|c| crate::simulate::simulate(&c))
                .unwrap_err();
            assert_eq!(err.name, name, "{args:?}: {err}");
        }
    }
}

/// The environment configuration and the number of worker threads requested.
#[derive(Clone, Debug)]
pub struct EnvSettings {
    /// The configuration.
    pub config: crate::batch::EnvConfig,
    /// `num_threads`, if given.
    pub num_threads: Option<usize>,
}

/// Shortest integration or control step accepted (s): below it the ISO 2631 weighting filter
/// and the time base lose precision, and nothing physical needs it.
pub const MIN_STEP: f64 = 1e-6;
/// Highest speed accepted (km/h).
pub const MAX_SPEED_KMH: f64 = 500.0;

/// Default control period (s).
pub const DEFAULT_CONTROL_DT: f64 = 0.01;
/// Default physics step (s).
pub const DEFAULT_PHYSICS_DT: f64 = 0.001;
/// Default episode duration (s).
pub const DEFAULT_EPISODE_DURATION: f64 = 10.0;

fn whole_ratio(numerator: f64, denominator: f64) -> Option<usize> {
    let ratio = numerator / denominator;
    let rounded = ratio.round();
    (rounded >= 1.0 && (ratio - rounded).abs() <= 1e-9 * rounded.max(1.0))
        .then_some(rounded as usize)
}

/// Build an environment configuration of `model` from the environment keywords (see the
/// Python envs' documentation). `autoreset` is the default autoreset mode.
pub fn env(
    model: ModelKind,
    entries: Vec<(String, Value)>,
    autoreset: crate::batch::AutoresetMode,
) -> Result<EnvSettings> {
    use crate::batch::{AutoresetMode, EnvConfig, ObservationMode, RewardWeights, RoadChoice};
    let mut kw = Kwargs::new(entries);
    let params = vehicle_params(&mut kw, model)?;
    let options = model_options(&mut kw, true)?;

    let speed = kw.f64("speed_kmh")?;
    let range = kw.floats("speed_kmh_range")?;
    let speed_range = match (speed, range) {
        (Some(_), Some(_)) => {
            return Err(Error::invalid(
                "speed_kmh_range",
                "give speed_kmh or speed_kmh_range, not both",
            ));
        }
        (_, Some(r)) => {
            if r.len() != 2 {
                return Err(Error::invalid(
                    "speed_kmh_range",
                    format!("must be (low, high) in km/h, got {} values", r.len()),
                ));
            }
            require_speed("speed_kmh_range", r[0])?;
            require_speed("speed_kmh_range", r[1])?;
            (r[0] / 3.6, r[1] / 3.6)
        }
        (s, None) => {
            let s = s.unwrap_or(60.0);
            require_speed("speed_kmh", s)?;
            (s / 3.6, s / 3.6)
        }
    };

    let control_dt = kw.f64_or("control_dt", DEFAULT_CONTROL_DT)?;
    crate::error::require_in_range("control_dt", control_dt, MIN_STEP, 1.0)?;
    let physics_dt = kw.f64_or("physics_dt", DEFAULT_PHYSICS_DT)?;
    crate::error::require_in_range("physics_dt", physics_dt, MIN_STEP, 1.0)?;
    let substeps = whole_ratio(control_dt, physics_dt).ok_or_else(|| {
        Error::invalid("physics_dt", format!("control_dt ({control_dt} s) must be a whole multiple of physics_dt ({physics_dt} s)"))
    })?;
    let duration = kw.f64("episode_duration")?;
    let max_steps = kw.i64("max_episode_steps")?;
    let episode_steps = match (duration, max_steps) {
        (Some(_), Some(_)) => {
            return Err(Error::invalid(
                "max_episode_steps",
                "give episode_duration or max_episode_steps, not both",
            ));
        }
        (_, Some(n)) => {
            if n < 1 {
                return Err(Error::invalid(
                    "max_episode_steps",
                    format!("must be >= 1, got {n}"),
                ));
            }
            n as usize
        }
        (d, None) => {
            let d = d.unwrap_or(DEFAULT_EPISODE_DURATION);
            crate::error::require_positive("episode_duration", d)?;
            whole_ratio(d, control_dt).ok_or_else(|| {
                Error::invalid(
                    "episode_duration",
                    format!("must be a whole number of control steps of {control_dt} s, got {d}"),
                )
            })?
        }
    };
    let episode_time = episode_steps as f64 * control_dt;

    let choices = kw.strs("road_class_choices")?;
    let needed_length = speed_range.1 * episode_time + params.wheelbase() + 1.0;
    if choices.is_some() && kw.has("road_class") {
        return Err(Error::invalid(
            "road_class_choices",
            "give road_class or road_class_choices, not both",
        ));
    }
    let road = match road_spec(&mut kw, needed_length)? {
        RoadSpec::Flat | RoadSpec::Bump(_) if choices.is_some() => {
            return Err(Error::invalid(
                "road_class_choices",
                "applies to road=\"iso8608\" only",
            ));
        }
        RoadSpec::Flat => RoadChoice::Flat,
        RoadSpec::Bump(b) => RoadChoice::Bump(b),
        RoadSpec::Iso8608 { psd, dx, length } => {
            let gd_n0_choices = match choices {
                None => Vec::new(),
                Some(c) if c.is_empty() => {
                    return Err(Error::invalid(
                        "road_class_choices",
                        "must name at least one class",
                    ));
                }
                Some(c) => c
                    .iter()
                    .map(|name| {
                        Iso8608::class_gd_n0(name)
                            .map_err(|e| Error::invalid("road_class_choices", e.message))
                    })
                    .collect::<Result<_>>()?,
            };
            RoadChoice::Iso {
                psd,
                dx,
                length,
                gd_n0_choices,
            }
        }
    };

    let mut reward_weights = RewardWeights::defaults(model);
    for (name, value) in kw.map("reward_weights")? {
        let slot = match name.as_str() {
            "heave" => &mut reward_weights.heave,
            "pitch" if model == ModelKind::Half => &mut reward_weights.pitch,
            "tyre" => &mut reward_weights.tyre,
            "travel" => &mut reward_weights.travel,
            _ => {
                let known = if model == ModelKind::Half {
                    "heave, pitch, tyre, travel"
                } else {
                    "heave, tyre, travel"
                };
                return Err(Error::invalid(
                    format!("reward_weights[{name:?}]"),
                    format!("unknown term; known: {known}"),
                ));
            }
        };
        *slot = value;
    }
    let observation_mode = ObservationMode::parse(&kw.str_or("observation_mode", "sensors")?)?;
    let normalize_actions = kw.bool_or("normalize_actions", false)?;
    let autoreset = match kw.str("autoreset_mode")? {
        Some(mode) => AutoresetMode::parse(&mode)?,
        None => autoreset,
    };
    let damper_tau = kw.f64_or("damper_tau", 0.0)?;
    let num_threads = match kw.i64("num_threads")? {
        None => None,
        Some(n) if (1..=1024).contains(&n) => Some(n as usize),
        Some(n) => {
            return Err(Error::invalid(
                "num_threads",
                format!("must be between 1 and 1024, got {n}"),
            ));
        }
    };
    kw.finish("the environment")?;
    let config = EnvConfig {
        params,
        options,
        road,
        speed_range,
        control_dt,
        substeps,
        episode_steps,
        damper_tau,
        reward_weights,
        observation_mode,
        normalize_actions,
        autoreset,
    };
    config.validate()?;
    Ok(EnvSettings {
        config,
        num_threads,
    })
}

#[cfg(test)]
mod env_tests {
    use super::*;
    use crate::batch::AutoresetMode;

    use super::tests::kw;

    #[test]
    fn defaults() {
        let s = env(ModelKind::Half, vec![], AutoresetMode::NextStep).unwrap();
        let c = s.config;
        assert_eq!(c.substeps, 10);
        assert_eq!(c.episode_steps, 1000);
        assert!(c.options.tire_liftoff);
        assert_eq!(c.obs_dim(), 12);
        assert_eq!(c.observation_names().len(), 12);
    }

    #[test]
    fn errors_name_their_keyword() {
        let cases: Vec<(Vec<(String, Value)>, &str)> = vec![
            (kw(&[("physics_dt", Value::Float(0.003))]), "physics_dt"),
            (kw(&[("control_dt", Value::Float(-0.01))]), "control_dt"),
            (
                kw(&[("episode_duration", Value::Float(10.005))]),
                "episode_duration",
            ),
            (
                kw(&[("speed_kmh_range", Value::Floats(vec![80.0, 40.0]))]),
                "speed_kmh_range",
            ),
            (
                kw(&[("speed_kmh_range", Value::Floats(vec![40.0]))]),
                "speed_kmh_range",
            ),
            (
                kw(&[(
                    "road_class_choices",
                    Value::Strs(vec!["A".into(), "Q".into()]),
                )]),
                "road_class_choices",
            ),
            (
                kw(&[("reward_weights", Value::Map(vec![("comfort".into(), 1.0)]))]),
                "reward_weights[\"comfort\"]",
            ),
            (
                kw(&[("reward_weights", Value::Map(vec![("heave".into(), -1.0)]))]),
                "reward_weights[\"heave\"]",
            ),
            (
                kw(&[("observation_mode", Value::Str("pixels".into()))]),
                "observation_mode",
            ),
            (
                kw(&[("autoreset_mode", Value::Str("never".into()))]),
                "autoreset_mode",
            ),
            (kw(&[("num_threads", Value::Int(0))]), "num_threads"),
            (
                kw(&[("max_episode_steps", Value::Int(0))]),
                "max_episode_steps",
            ),
            (kw(&[("damper_tau", Value::Float(-1.0))]), "damper_tau"),
            (
                kw(&[("normalize_actions", Value::Str("yes".into()))]),
                "normalize_actions",
            ),
            (kw(&[("whatever", Value::Int(3))]), "whatever"),
            (
                kw(&[
                    ("road", Value::Str("bump".into())),
                    ("road_class_choices", Value::Strs(vec!["A".into()])),
                ]),
                "road_class_choices",
            ),
        ];
        for (args, name) in cases {
            let err = env(ModelKind::Half, args.clone(), AutoresetMode::NextStep).unwrap_err();
            assert_eq!(err.name, name, "{args:?}: {err}");
        }
    }
}
