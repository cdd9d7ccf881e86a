//! What defines an environment: [`EnvConfig`] (the vehicle, the road of every episode, the
//! timing, the reward, the action and observation conventions) and its construction from the
//! environment keywords ([`EnvConfig::from_keywords`], the tables in [`crate::keywords`]).

use super::layout::{ObservationLayout, ObservationMode, Preview};
use crate::error::{Error, Result};
use crate::keywords::{
    EnvKind, Kwargs, MIN_STEP, PYTHON_ENV_KEYWORDS, TrackLayout, Value, env_keywords,
    model_options, require_speed, road_length_needed, road_spec, vehicle_params,
};
use crate::metrics::metric_names;
use crate::road::{Bump, Iso8608, RoadGenerator, RoadSpec, Tracks};
use crate::vehicle::{BodyMotion, Damper, ModelKind, ModelOptions, ParamRanges, VehicleParams};

/// What a step does for a sub-environment whose episode has ended (gymnasium's autoreset).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AutoresetMode {
    /// The next step resets it (ignoring its action) and returns the first observation.
    NextStep,
    /// The step that ends the episode resets it at once and returns the new first
    /// observation; the final one is reported separately.
    SameStep,
    /// No autoreset: stepping an ended episode is an error (single environments).
    Disabled,
}

impl AutoresetMode {
    /// Parse "next_step" / "same_step" / "disabled" (case and underscores ignored, so
    /// gymnasium's "NextStep" and "SameStep" work too).
    pub fn parse(name: &str) -> Result<Self> {
        match name.to_ascii_lowercase().replace('_', "").as_str() {
            "nextstep" => Ok(Self::NextStep),
            "samestep" => Ok(Self::SameStep),
            "disabled" => Ok(Self::Disabled),
            other => Err(Error::invalid(
                "autoreset_mode",
                format!("must be \"next_step\" or \"same_step\" (or \"disabled\"), got {other:?}"),
            )),
        }
    }
}

/// Weights of the reward terms. The reward of a control step is
/// `-(heave * mean(a_w^2) + pitch * mean(theta_ddot^2) + tyre * mean(sum (F_t/F_static)^2) +
/// travel * mean(sum (stroke/travel_limit)^2))` over its substeps, where a_w is the ISO 2631-1
/// Wk-weighted heave acceleration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RewardWeights {
    /// Weight of the squared Wk-weighted heave acceleration (per (m/s^2)^2).
    pub heave: f64,
    /// Weight of the squared pitch acceleration (per (rad/s^2)^2); unused without pitch.
    pub pitch: f64,
    /// Weight of the squared roll acceleration (per (rad/s^2)^2); unused without roll.
    pub roll: f64,
    /// Weight of the squared dynamic tyre load ratio, summed over the wheels.
    pub tyre: f64,
    /// Weight of the squared stroke over the travel limit, summed over the wheels.
    pub travel: f64,
}

impl RewardWeights {
    /// Names of the terms, in order.
    pub const NAMES: [&'static str; 5] = ["heave", "pitch", "roll", "tyre", "travel"];
    /// Index of the travel term (the one scaled by 1 / travel_limit^2).
    pub const TRAVEL: usize = 4;

    /// The model's defaults (its shape's `default_reward_weights`), calibrated on the passive
    /// car over the default road (class C, 60 km/h, 64 seeds;
    /// `cargo run --release --example calibrate_reward`) so that its terms per step are about
    /// heave -0.4, pitch -0.2, tyre -0.3, travel -0.1 for the half car (-0.98 in all) and heave
    /// -0.43, tyre -0.28, travel -0.1 for the quarter car: comfort and road holding weigh about
    /// equally, and a policy's return reads as a fraction of the passive car's (the full car's
    /// are in `vehicle::full_car::DEFAULT_REWARD_WEIGHTS`).
    pub fn defaults(model: ModelKind) -> Self {
        let [heave, pitch, roll, tyre, travel] = model.shape().default_reward_weights;
        Self {
            heave,
            pitch,
            roll,
            tyre,
            travel,
        }
    }

    /// The terms a model's reward has: pitch and roll only with a body that has them.
    pub fn terms(model: ModelKind) -> impl Iterator<Item = &'static str> {
        let shape = model.shape();
        let (pitch, roll) = (shape.has(BodyMotion::Pitch), shape.has(BodyMotion::Roll));
        Self::NAMES.into_iter().filter(move |term| match *term {
            "pitch" => pitch,
            "roll" => roll,
            _ => true,
        })
    }

    /// The weights in [`RewardWeights::NAMES`] order.
    pub fn as_array(&self) -> [f64; 5] {
        [self.heave, self.pitch, self.roll, self.tyre, self.travel]
    }

    /// Check every weight is finite and >= 0.
    pub fn validate(&self) -> Result<()> {
        for (name, w) in Self::NAMES.iter().zip(self.as_array()) {
            if !(w.is_finite() && w >= 0.0) {
                return Err(Error::invalid(
                    format!("reward_weights[{name:?}]"),
                    format!("must be a finite number >= 0, got {w}"),
                ));
            }
        }
        Ok(())
    }
}

/// What an action asks of each damper (`action_mode`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ActionMode {
    /// The damping command: the coefficient (N*s/m), or the MR damper's voltage (V).
    Damping,
    /// The damper force demanded beyond the passive damper's, F (N, as F_d = c V_rel: positive
    /// in extension): the damper is commanded to act with
    /// [`crate::control::dissipative_coefficient`] of `c_sky V_rel + F` (c_sky within
    /// [c_min, c_max], the passive law's coefficient), V_rel being the stroke velocity the
    /// observation showed (its noise and delay included), through the damper's own command
    /// ([`crate::vehicle::Vehicle::command_for`]); c_sky where |V_rel| is below
    /// [`crate::control::STROKE_VELOCITY_EPSILON`]. The zero action acts with c_sky (the
    /// linear damper's passive law), and the clipped LQR is a clipped linear function of the
    /// full observation.
    /// Its actions are normalised (`normalize_actions`): a in [-1, 1] demands
    /// F = scale atanh(a).
    Force {
        /// The force scale (N): F is about `scale a` for small a (a = 0.1 demands 0.1003
        /// scale), and a = +-1 demands as hard as the damper goes.
        scale: f64,
    },
}

/// The default `force_scale` (N): between the median (576 N) and the 90th percentile (1378 N)
/// of the passive half car's damper forces on a class D road at 100 km/h, 14 times a class A
/// road's median (72 N), so that most forces of every road class lie where atanh is nearly
/// linear.
pub const DEFAULT_FORCE_SCALE: f64 = 1000.0;

impl ActionMode {
    /// Parse `action_mode` and `force_scale` (None where not given).
    pub fn parse(name: &str, force_scale: Option<f64>) -> Result<Self> {
        match name {
            "damping" => match force_scale {
                Some(_) => Err(Error::invalid(
                    "force_scale",
                    "applies to action_mode=\"force\" only",
                )),
                None => Ok(Self::Damping),
            },
            "force" => {
                let scale = force_scale.unwrap_or(DEFAULT_FORCE_SCALE);
                crate::error::require_positive("force_scale", scale)?;
                Ok(Self::Force { scale })
            }
            other => Err(Error::invalid(
                "action_mode",
                format!("must be \"damping\" or \"force\", got {other:?}"),
            )),
        }
    }

    /// The name `action_mode` takes.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Damping => "damping",
            Self::Force { .. } => "force",
        }
    }

    /// The force (N) that the normalised action `action` demands at force scale `scale` (N):
    /// `scale atanh(a)` of the action clipped to [-1, 1].
    pub fn demanded_force(scale: f64, action: f64) -> f64 {
        scale * action.clamp(-1.0, 1.0).atanh()
    }
}

/// The road of every episode.
#[derive(Clone, Debug, PartialEq)]
pub enum RoadChoice {
    /// Flat road.
    Flat,
    /// The half-sine bump at the start of every episode.
    Bump(Bump),
    /// A fresh ISO 8608 profile every episode.
    Iso {
        /// PSD (its `gd_n0` is used unless `gd_n0_choices` is non-empty).
        psd: Iso8608,
        /// Sample spacing (m).
        dx: f64,
        /// One track or two.
        tracks: Tracks,
        /// Gd(n0) values to draw from uniformly at each reset; empty for `psd.gd_n0` always.
        gd_n0_choices: Vec<f64>,
    },
}

/// Everything that defines an environment (single or batched).
#[derive(Clone, Debug)]
pub struct EnvConfig {
    /// Vehicle parameters (their `model` selects quarter or half car).
    pub params: VehicleParams,
    /// Tyre lift-off, travel limit, bump stop.
    pub options: ModelOptions,
    /// Road of every episode.
    pub road: RoadChoice,
    /// Forward speed range (m/s), drawn uniformly at each reset; equal ends for a fixed speed.
    pub speed_range: (f64, f64),
    /// Control period (s).
    pub control_dt: f64,
    /// RK4 substeps per control step.
    pub substeps: usize,
    /// Control steps per episode (truncation).
    pub episode_steps: usize,
    /// Damper lag time constant (s).
    pub damper_tau: f64,
    /// Reward weights.
    pub reward_weights: RewardWeights,
    /// Observation layout.
    pub observation_mode: ObservationMode,
    /// Actions in [-1, 1]: mapped linearly onto the command's range (else its unit), or in the
    /// force mode onto forces through `force_scale`.
    pub normalize_actions: bool,
    /// What an action asks of the dampers.
    pub action_mode: ActionMode,
    /// Autoreset behaviour.
    pub autoreset: AutoresetMode,
    /// Measurement noise and delay of the observation (ideal by default).
    pub sensors: super::sensors::SensorOptions,
    /// The road heights ahead in the observation (none by default).
    pub preview: Preview,
    /// The vehicle parameters drawn at each reset (none by default: `params` every episode).
    pub param_ranges: ParamRanges,
}

/// The per-episode values that are counts (reported as integers).
pub const COUNT_INFO: &[&str] = &["episode_length"];

/// Reward of a control step whose state became non-finite (it is then terminated).
pub const NON_FINITE_PENALTY: f64 = -1000.0;

impl EnvConfig {
    /// Physics step (s).
    pub fn physics_dt(&self) -> f64 {
        self.control_dt / self.substeps as f64
    }

    /// Number of dampers (= wheels).
    pub fn n_dampers(&self) -> usize {
        self.params.n_wheels()
    }

    /// The layout of the observation vector.
    pub fn observation_layout(&self) -> ObservationLayout {
        ObservationLayout::of(self.params.model, self.observation_mode, &self.preview)
    }

    /// Names of the observation entries, in order.
    pub fn observation_names(&self) -> Vec<String> {
        self.observation_layout().names()
    }

    /// Length of the observation vector.
    pub fn obs_dim(&self) -> usize {
        self.observation_layout().len()
    }

    /// Whether each per-episode value of [`EnvConfig::info_names`] is a count (an integer).
    pub fn info_is_count(&self) -> Vec<bool> {
        self.info_names()
            .iter()
            .map(|name| COUNT_INFO.contains(&name.as_str()))
            .collect()
    }

    /// Names of the per-episode values reported when an episode ends.
    pub fn info_names(&self) -> Vec<String> {
        let model = self.params.model;
        let mut names = metric_names(model);
        names.extend(RewardWeights::terms(model).map(|term| format!("reward_{term}")));
        names.extend(
            [
                "episode_return",
                "episode_length",
                "speed_kmh",
                "road_gd_n0",
            ]
            .map(String::from),
        );
        names.extend(self.param_ranges.info_names());
        names
    }

    /// Check the configuration as a whole.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        self.options.validate()?;
        crate::error::require_positive("control_dt", self.control_dt)?;
        if self.substeps == 0 || self.substeps > 100_000 {
            return Err(Error::invalid(
                "physics_dt",
                "control_dt must be a whole multiple (1 to 100000) of physics_dt",
            ));
        }
        if self.episode_steps == 0 {
            return Err(Error::invalid(
                "episode_duration",
                "must last at least one control step",
            ));
        }
        let (lo, hi) = self.speed_range;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return Err(Error::invalid(
                "speed_kmh_range",
                format!(
                    "must be two speeds 0 < low <= high, got ({}, {}) km/h",
                    lo * 3.6,
                    hi * 3.6
                ),
            ));
        }
        Damper::<1>::new([0.0], [1.0], self.damper_tau, self.physics_dt())?;
        self.reward_weights.validate()?;
        if let RoadChoice::Iso { gd_n0_choices, .. } = &self.road {
            for g in gd_n0_choices {
                crate::error::require_positive("road_class_choices", *g)?;
            }
        }
        self.preview.validate()?;
        self.sensors.noise_per_entry(&self.observation_layout())?;
        Ok(())
    }

    /// The road (m) an episode at `speed` (m/s) reads: the wheelbase, the distance travelled
    /// and the preview beyond it.
    pub fn road_length(&self, speed: f64) -> f64 {
        let episode_time = self.episode_steps as f64 * self.control_dt;
        road_length_needed(&self.params, speed, episode_time) + self.preview.distance
    }

    /// The road the episodes are drawn from.
    pub fn road_spec(&self) -> RoadSpec {
        road_spec_of(&self.road)
    }
}

/// The environment configuration and the number of worker threads requested.
#[derive(Clone, Debug)]
pub struct EnvSettings {
    /// The configuration.
    pub config: EnvConfig,
    /// `num_threads`, if given.
    pub num_threads: Option<usize>,
}

/// Longest episode accepted (control steps).
pub const MAX_EPISODE_STEPS: usize = 1 << 31;
/// Default control period (s).
pub const DEFAULT_CONTROL_DT: f64 = 0.01;
/// Default physics step (s).
pub const DEFAULT_PHYSICS_DT: f64 = 0.001;
/// Default episode duration (s).
pub const DEFAULT_EPISODE_DURATION: f64 = 10.0;

/// `numerator / denominator` if it is a whole number >= 1 (to 1e-9 relative).
fn whole_ratio(numerator: f64, denominator: f64) -> Option<usize> {
    let ratio = numerator / denominator;
    let rounded = ratio.round();
    (rounded >= 1.0 && (ratio - rounded).abs() <= 1e-9 * rounded.max(1.0))
        .then_some(rounded as usize)
}

/// The timing keywords: control period, RK4 substeps per control step, control steps per
/// episode, and the keyword that decided the episode length.
struct Timing {
    control_dt: f64,
    substeps: usize,
    episode_steps: usize,
    length_keyword: &'static str,
}

impl EnvConfig {
    /// Build the configuration of `model` for an environment of `kind` from the environment
    /// keywords (see [`crate::keywords::ENV_KEYWORD_GROUPS`]); `autoreset` is the default
    /// autoreset mode. Unknown keywords are an error before any value is looked at, every
    /// invalid value an error naming its keyword.
    pub fn from_keywords(
        model: ModelKind,
        kind: EnvKind,
        entries: Vec<(String, Value)>,
        autoreset: AutoresetMode,
    ) -> Result<EnvSettings> {
        let accepted = env_keywords(kind);
        let mut kw = Kwargs::new(entries, kind.callee(), &accepted)?;
        if let Some(name) = PYTHON_ENV_KEYWORDS.iter().find(|k| kw.contains(k.name)) {
            return Err(Error::invalid(
                name.name,
                "is handled by the Python environment classes, not the engine",
            ));
        }
        let params = vehicle_params(&mut kw, model)?;
        let options = model_options(&mut kw, true)?;
        let speed_range = speed_range(&mut kw)?;
        let param_ranges = ParamRanges::parse(model, &kw.ranges("param_ranges")?)?;
        let timing = timing(&mut kw)?;
        let episode_time = timing.episode_steps as f64 * timing.control_dt;
        let road = road_choice(&mut kw, TrackLayout::of(&params))?;
        let preview = Preview {
            distance: kw.f64_or("preview_distance", Preview::default().distance)?,
            spacing: kw.f64_or("preview_spacing", Preview::default().spacing)?,
            memory: kw.f64_or("preview_memory", Preview::default().memory)?,
        };
        preview.validate()?;
        // The preview reads the road that far beyond the front wheel's last position.
        RoadGenerator::new(&road_spec_of(&road))?.check_length(
            road_length_needed(&params, speed_range.1, episode_time) + preview.distance,
            timing.length_keyword,
        )?;
        let reward_weights = reward_weights(&mut kw, model)?;
        let observation_mode = ObservationMode::parse(&kw.str_or("observation_mode", "sensors")?)?;
        let normalize_actions = kw.bool_or("normalize_actions", false)?;
        let action_mode = ActionMode::parse(
            &kw.str_or("action_mode", "damping")?,
            kw.f64("force_scale")?,
        )?;
        if action_mode != ActionMode::Damping && !normalize_actions {
            // (A force has no bound a Box could state: the mode's actions are its tanh.)
            return Err(Error::invalid(
                "action_mode",
                "\"force\" takes normalised actions, tanh(F / force_scale) in [-1, 1]: give \
                 normalize_actions=True too",
            ));
        }
        let mut noise = kw.map("observation_noise")?;
        if let Some(std) = kw.f64("preview_noise")? {
            if preview.distance == 0.0 && preview.memory == 0.0 {
                return Err(Error::invalid(
                    "preview_noise",
                    "applies to a preview: give preview_distance > 0 or preview_memory > 0 too",
                ));
            }
            if noise.iter().any(|(name, _)| name == "preview") {
                return Err(Error::invalid(
                    "preview_noise",
                    "give preview_noise or observation_noise['preview'], not both",
                ));
            }
            noise.push(("preview".to_string(), std));
        }
        let sensors = super::sensors::SensorOptions {
            noise,
            delay: match kw.i64("observation_delay")? {
                None => 0,
                Some(d) if d >= 0 => d as usize,
                Some(d) => {
                    return Err(Error::invalid(
                        "observation_delay",
                        format!("must be a whole number of control steps >= 0, got {d}"),
                    ));
                }
            },
        };
        let autoreset = match kw.str("autoreset_mode")? {
            Some(mode) => AutoresetMode::parse(&mode)?,
            None => autoreset,
        };
        let damper_tau = crate::keywords::damper_tau(&mut kw, &options)?;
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
        kw.finish()?;
        let config = EnvConfig {
            params,
            options,
            road,
            speed_range,
            control_dt: timing.control_dt,
            substeps: timing.substeps,
            episode_steps: timing.episode_steps,
            damper_tau,
            reward_weights,
            observation_mode,
            normalize_actions,
            action_mode,
            autoreset,
            sensors,
            preview,
            param_ranges,
        };
        config.validate()?;
        Ok(EnvSettings {
            config,
            num_threads,
        })
    }
}

/// `speed_kmh` or `speed_kmh_range` as a range of speeds (m/s).
fn speed_range(kw: &mut Kwargs) -> Result<(f64, f64)> {
    let speed = kw.f64("speed_kmh")?;
    let range = kw.floats("speed_kmh_range")?;
    match (speed, range) {
        (Some(_), Some(_)) => Err(Error::invalid(
            "speed_kmh_range",
            "give speed_kmh or speed_kmh_range, not both",
        )),
        (_, Some(r)) => {
            if r.len() != 2 {
                return Err(Error::invalid(
                    "speed_kmh_range",
                    format!("must be (low, high) in km/h, got {} values", r.len()),
                ));
            }
            require_speed("speed_kmh_range", r[0])?;
            require_speed("speed_kmh_range", r[1])?;
            Ok((r[0] / 3.6, r[1] / 3.6))
        }
        (s, None) => {
            let s = s.unwrap_or(60.0);
            require_speed("speed_kmh", s)?;
            Ok((s / 3.6, s / 3.6))
        }
    }
}

/// `control_dt`, `physics_dt`, `episode_duration` and `max_episode_steps`.
fn timing(kw: &mut Kwargs) -> Result<Timing> {
    let control_dt = kw.f64_or("control_dt", DEFAULT_CONTROL_DT)?;
    crate::error::require_in_range("control_dt", control_dt, MIN_STEP, 1.0)?;
    let physics_dt = kw.f64_or("physics_dt", DEFAULT_PHYSICS_DT)?;
    crate::error::require_in_range("physics_dt", physics_dt, MIN_STEP, 1.0)?;
    let substeps = whole_ratio(control_dt, physics_dt).ok_or_else(|| {
        Error::invalid(
            "physics_dt",
            format!(
                "control_dt ({control_dt} s) must be a whole multiple of physics_dt ({physics_dt} s)"
            ),
        )
    })?;
    // max_episode_steps is gymnasium's name for the episode length; given, it decides (so that
    // gym.make(..., max_episode_steps=K) and every vectorization mode end episodes alike).
    let duration = kw.f64_or("episode_duration", DEFAULT_EPISODE_DURATION)?;
    crate::error::require_positive("episode_duration", duration)?;
    let duration_steps = whole_ratio(duration, control_dt).ok_or_else(|| {
        Error::invalid(
            "episode_duration",
            format!("must be a whole number of control steps of {control_dt} s, got {duration}"),
        )
    })?;
    let (episode_steps, length_keyword) = match kw.i64("max_episode_steps")? {
        None => (duration_steps, "episode_duration"),
        Some(n) if (1..=MAX_EPISODE_STEPS as i64).contains(&n) => (n as usize, "max_episode_steps"),
        Some(n) => {
            return Err(Error::invalid(
                "max_episode_steps",
                format!("must be between 1 and {MAX_EPISODE_STEPS}, got {n}"),
            ));
        }
    };
    Ok(Timing {
        control_dt,
        substeps,
        episode_steps,
        length_keyword,
    })
}

/// `road` and its keywords, with `road_class_choices`, for a road of `layout`.
fn road_choice(kw: &mut Kwargs, layout: TrackLayout) -> Result<RoadChoice> {
    let choices = kw.strs("road_class_choices")?;
    if choices.is_some() && kw.has("road_class") {
        return Err(Error::invalid(
            "road_class_choices",
            "give road_class or road_class_choices, not both",
        ));
    }
    Ok(match road_spec(kw, layout)? {
        RoadSpec::Flat | RoadSpec::Bump(_) if choices.is_some() => {
            return Err(Error::invalid(
                "road_class_choices",
                "applies to road=\"iso8608\" only",
            ));
        }
        RoadSpec::Flat => RoadChoice::Flat,
        RoadSpec::Bump(b) => RoadChoice::Bump(b),
        RoadSpec::Iso8608 { psd, dx, tracks } => {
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
                tracks,
                gd_n0_choices,
            }
        }
    })
}

/// `reward_weights`: the model's defaults with the given terms replaced.
fn reward_weights(kw: &mut Kwargs, model: ModelKind) -> Result<RewardWeights> {
    let mut weights = RewardWeights::defaults(model);
    for (name, value) in kw.map("reward_weights")? {
        let slot = match name.as_str() {
            _ if !RewardWeights::terms(model).any(|term| term == name) => None,
            "heave" => Some(&mut weights.heave),
            "pitch" => Some(&mut weights.pitch),
            "roll" => Some(&mut weights.roll),
            "tyre" => Some(&mut weights.tyre),
            "travel" => Some(&mut weights.travel),
            _ => None,
        };
        match slot {
            Some(slot) => *slot = value,
            None => {
                return Err(Error::invalid(
                    format!("reward_weights[{name:?}]"),
                    format!(
                        "unknown term; known: {}",
                        RewardWeights::terms(model).collect::<Vec<_>>().join(", ")
                    ),
                ));
            }
        }
    }
    Ok(weights)
}

/// The road a [`RoadChoice`] draws from.
fn road_spec_of(road: &RoadChoice) -> RoadSpec {
    match road {
        RoadChoice::Flat => RoadSpec::Flat,
        RoadChoice::Bump(b) => RoadSpec::Bump(*b),
        RoadChoice::Iso {
            psd, dx, tracks, ..
        } => RoadSpec::Iso8608 {
            psd: *psd,
            dx: *dx,
            tracks: *tracks,
        },
    }
}
