//! A closed-loop run entirely in Rust: the chosen law evaluated at every integration step (as
//! in the thesis' bond-graph expressions), the states, forces and metrics recorded.

use crate::control::{Controller, DamperConstants, DamperSignals};
use crate::env::layout::Preview;
use crate::error::{Error, Result, require_positive};
use crate::integrate::{StageTime, rk4_step};
use crate::keywords::{
    Kwargs, MIN_STEP, SIMULATE_KEYWORD_GROUPS, TrackLayout, Value, controller, keyword_names,
    model_options, require_speed, road_length_needed, road_spec, seed, vehicle_params,
};
use crate::metrics::{Accumulator, MetricConstants, WkFilter, settling_time, transmissibility};
use crate::road::{RoadGenerator, RoadSpec, WheelTracks};
use crate::vehicle::{
    Damper, ModelKind, ModelOptions, ModelVisitor, MrState, Outputs, Vehicle, VehicleParams,
};

/// Everything that defines a simulation.
#[derive(Clone, Debug)]
pub struct SimulationConfig {
    /// Vehicle parameters (their `model` selects quarter or half car).
    pub params: VehicleParams,
    /// Tyre lift-off, travel limit, bump stop.
    pub options: ModelOptions,
    /// Road.
    pub road: RoadSpec,
    /// Seed of the random road.
    pub seed: u64,
    /// Forward speed (m/s).
    pub speed: f64,
    /// Simulated time (s).
    pub duration: f64,
    /// Integration step (s).
    pub dt: f64,
    /// Damper lag time constant (s); 0 for an ideal damper.
    pub damper_tau: f64,
    /// The control law.
    pub controller: Controller,
    /// The road ahead the preview law sees (none by default).
    pub preview: Preview,
}

impl SimulationConfig {
    /// Build a configuration from the keywords of `suspension_gym.simulate` (see
    /// [`SIMULATE_KEYWORD_GROUPS`]).
    pub fn from_keywords(entries: Vec<(String, Value)>) -> Result<SimulationConfig> {
        let accepted = keyword_names(SIMULATE_KEYWORD_GROUPS, |_| true);
        let mut kw = Kwargs::new(entries, "simulate()", &accepted)?;
        let model = ModelKind::parse(&kw.str_or("model", "half")?)?;
        let params = vehicle_params(&mut kw, model)?;
        let options = model_options(&mut kw, true)?;
        let speed_kmh = kw.f64_or("speed_kmh", 60.0)?;
        require_speed("speed_kmh", speed_kmh)?;
        let duration = kw.f64_or("duration", 10.0)?;
        crate::error::require_positive("duration", duration)?;
        let speed = speed_kmh / 3.6;
        let road = road_spec(&mut kw, TrackLayout::of(&params))?;
        let preview = Preview {
            distance: kw.f64_or("preview_distance", Preview::default().distance)?,
            spacing: kw.f64_or("preview_spacing", Preview::default().spacing)?,
            ..Preview::default()
        };
        preview.validate()?;
        RoadGenerator::new(&road)?.check_length(
            road_length_needed(&params, speed, duration) + preview.distance,
            "duration",
        )?;
        let seed = seed(&mut kw)?;
        let dt = kw.f64_or("dt", 1e-4)?;
        if dt.is_finite() && dt > 0.0 && dt < MIN_STEP {
            return Err(Error::invalid(
                "dt",
                format!("must be at least {MIN_STEP} s, got {dt}"),
            ));
        }
        let damper_tau = crate::keywords::damper_tau(&mut kw, &options)?;
        let controller = controller(&mut kw, "passive", model)?;
        check_preview(&controller, &preview, &params)?;
        kw.finish()?;
        Ok(SimulationConfig {
            params,
            options,
            road,
            seed,
            speed,
            duration,
            dt,
            damper_tau,
            controller,
            preview,
        })
    }
}

/// The preview law's gain against the preview: one entry per sample of every track (the full
/// car's left and right).
fn check_preview(controller: &Controller, preview: &Preview, params: &VehicleParams) -> Result<()> {
    let tracks = match TrackLayout::of(params) {
        TrackLayout::One => 1,
        TrackLayout::Two { .. } => 2,
    };
    match controller {
        Controller::PreviewLqr(law) => {
            let wheels = params.model.n_wheels();
            let expected = tracks * preview.samples();
            if law.samples(wheels) != expected {
                return Err(Error::invalid(
                    "preview_gain",
                    format!(
                        "must have {wheels} rows of {expected} entries ({tracks} track(s) x preview_distance / preview_spacing), got {} entries",
                        law.preview_gain.len()
                    ),
                ));
            }
            Ok(())
        }
        _ if preview.distance > 0.0 => Err(Error::invalid(
            "preview_distance",
            "applies to controller=\"clipped_preview_lqr\" only",
        )),
        _ => Ok(()),
    }
}

/// Recorded time series (one sample per integration step, t = 0 .. duration) and metrics.
/// Per-wheel series are stored row-major, `n_wheels` values per sample, front first.
#[derive(Clone, Debug, Default)]
pub struct SimulationResult {
    /// Number of wheels.
    pub n_wheels: usize,
    /// Time (s).
    pub t: Vec<f64>,
    /// Body heave x1 (m).
    pub heave: Vec<f64>,
    /// Body heave acceleration (m/s^2).
    pub heave_acc: Vec<f64>,
    /// Pitch angle (rad); zeros for the quarter car.
    pub pitch: Vec<f64>,
    /// Pitch acceleration (rad/s^2); zeros for the quarter car.
    pub pitch_acc: Vec<f64>,
    /// Roll angle (rad), right side down positive; zeros unless the model rolls (full car).
    pub roll: Vec<f64>,
    /// Roll acceleration (rad/s^2); zeros unless the model rolls.
    pub roll_acc: Vec<f64>,
    /// Wheel acceleration (m/s^2).
    pub wheel_acc: Vec<f64>,
    /// Body acceleration at each mount (m/s^2).
    pub body_acc: Vec<f64>,
    /// Suspension deflection (stroke), positive in extension (m).
    pub deflection: Vec<f64>,
    /// Stroke velocity (m/s).
    pub stroke_velocity: Vec<f64>,
    /// Damping coefficient in effect (N*s/m); for the MR damper its viscous coefficient.
    pub damping: Vec<f64>,
    /// Damper force (N).
    pub damper_force: Vec<f64>,
    /// Dynamic tyre force (contact force minus static load) (N).
    pub tire_force: Vec<f64>,
    /// Road height under each tyre (m).
    pub road: Vec<f64>,
    /// Frequencies of the transmissibility (Hz).
    pub transmissibility_freq: Vec<f64>,
    /// Transmissibility of acceleration, body at the mount over wheel, per wheel.
    pub transmissibility: Vec<f64>,
    /// Scalar metrics.
    pub metrics: Vec<(String, f64)>,
}

/// Settling band of the settling-time metrics: 5 % of the peak.
pub const SETTLING_FRACTION: f64 = 0.05;
/// Highest frequency reported in the transmissibility (Hz).
pub const TRANSMISSIBILITY_F_MAX: f64 = 30.0;
/// Band over which the peak transmissibility is taken (Hz).
pub const TRANSMISSIBILITY_PEAK_BAND: (f64, f64) = (0.5, 25.0);

/// Run a simulation.
pub fn simulate(config: &SimulationConfig) -> Result<SimulationResult> {
    struct Run<'a>(&'a SimulationConfig);
    impl ModelVisitor for Run<'_> {
        type Output = Result<SimulationResult>;
        fn visit<const W: usize, const S: usize>(self) -> Self::Output {
            run::<W, S>(self.0, Vehicle::new(&self.0.params, self.0.options)?)
        }
    }
    config.params.model.dispatch(Run(config))
}

fn run<const W: usize, const S: usize>(
    config: &SimulationConfig,
    car: Vehicle<W, S>,
) -> Result<SimulationResult> {
    require_positive("speed_kmh", config.speed)?;
    require_positive("duration", config.duration)?;
    car.check_step("dt", config.dt)?;
    let dt = config.dt;
    let steps = (config.duration / dt).round();
    if !(1.0..=5e7).contains(&steps) {
        return Err(Error::invalid(
            "duration",
            format!("must hold between 1 and 5e7 steps of dt, got {steps}"),
        ));
    }
    let steps = steps as usize;
    let constants = DamperConstants::of_vehicle(&config.params);
    let constants: [DamperConstants; W] = std::array::from_fn(|w| constants[w]);
    // The commands' range: the coefficients, or the MR damper's voltage.
    let damper = Damper::<W>::new(
        std::array::from_fn(|w| car.command_range(w).0),
        std::array::from_fn(|w| car.command_range(w).1),
        config.damper_tau,
        dt,
    )?;
    config.controller.check_model(config.params.model)?;
    let generator = RoadGenerator::new(&config.road)?;
    let road_length =
        road_length_needed(&config.params, config.speed, config.duration) + config.preview.distance;
    generator.check_length(road_length, "duration")?;
    check_preview(&config.controller, &config.preview, &config.params)?;
    let profile = generator.realise(config.seed, road_length);
    let wheelbase = config.params.wheelbase();
    let start = profile.front_start(wheelbase);
    let speed = config.speed;
    let wheels = WheelTracks::<W>::of(&config.params);
    let road_at = |t: f64| profile.under_wheels(start + speed * t, &wheels);

    let vehicle_constants = car.lane_constants::<f64>();
    let metric_constants = MetricConstants {
        dt,
        wk: WkFilter::new(dt),
    };
    let mut accumulator = Accumulator::<f64, W>::new();
    let samples = steps + 1;
    let mut r = SimulationResult {
        n_wheels: W,
        ..Default::default()
    };
    for series in [
        &mut r.t,
        &mut r.heave,
        &mut r.heave_acc,
        &mut r.pitch,
        &mut r.pitch_acc,
        &mut r.roll,
        &mut r.roll_acc,
    ] {
        series.reserve_exact(samples);
    }
    for series in [
        &mut r.wheel_acc,
        &mut r.body_acc,
        &mut r.deflection,
        &mut r.stroke_velocity,
        &mut r.damping,
        &mut r.damper_force,
        &mut r.tire_force,
        &mut r.road,
    ] {
        series.reserve_exact(samples * W);
    }

    let mut state = car.equilibrium_on(&road_at(0.0));
    let mut body_acc_sensor = [0.0; W];
    let mut coefficient = [0.0; W];
    let mut mr_state = MrState::at_rest(&car.kinematics(&state).stroke);
    for k in 0..samples {
        let t = k as f64 * dt;
        let kin = car.kinematics(&state);
        let signals: [DamperSignals<f64>; W] = std::array::from_fn(|w| DamperSignals {
            body_velocity: kin.body_velocity[w],
            stroke_velocity: kin.stroke_velocity[w],
            stroke: kin.stroke[w],
            wheel_velocity: kin.wheel_velocity[w],
            body_acceleration: body_acc_sensor[w],
        });
        let road0 = road_at(t);
        let wanted = match &config.controller {
            // Each track's road ahead of its front wheel (wheel 0, and the full car's wheel 1,
            // front right), relative to the road under it: the env's preview entries.
            Controller::PreviewLqr(law) => {
                let samples = config.preview.samples();
                let feedforward = law.feedforward::<W>(|j| {
                    let (track, k) = (j / samples, j % samples + 1);
                    let ahead = road_at(t + k as f64 * config.preview.spacing / speed);
                    ahead[track] - road0[track]
                });
                law.lqr
                    .damping_with(&car, &constants, &state, &road0, &feedforward)
            }
            controller => controller.damping(&car, &constants, &signals, &state, &road0),
        };
        // The command that makes the damper act with the coefficient the law wants.
        let passive = config.controller.is_passive();
        let command = damper.clip(&std::array::from_fn(|w| {
            if passive {
                car.constant_command_for(wanted[w])
            } else {
                car.command_for(wanted[w], kin.stroke_velocity[w])
            }
        }));
        if k == 0 {
            // The damper starts settled on the first command.
            coefficient = command;
        }
        let held = damper.respond(&mut coefficient, &command);
        // The MR damper's force over the step: its viscous coefficient and held force, from
        // the voltage held; the other dampers' coefficient as it is.
        let fields = car.options.mr().map(|mr| held.map(|u| mr.field(u)));
        let (viscous, mr_held) = match (car.options.mr(), &fields) {
            (Some(mr), Some(fields)) => {
                let terms: [(f64, f64); W] = std::array::from_fn(|w| {
                    mr.force_terms(
                        &fields[w],
                        mr_state.hysteresis[w],
                        mr_state.internal_displacement[w],
                        kin.stroke[w],
                    )
                });
                (terms.map(|t| t.0), Some(terms.map(|t| t.1)))
            }
            _ => (held, None),
        };
        let mut out = Outputs::zeroed();
        let k1 = match &mr_held {
            Some(h) => {
                car.eval_into_hysteretic(&vehicle_constants, &state, &viscous, h, &road0, &mut out)
            }
            None => car.eval_into(&state, &held, &road0, &mut out),
        };
        accumulator.push(
            &metric_constants,
            &vehicle_constants,
            &out,
            state[0],
            Vehicle::<W, S>::pitch_of(&state),
            Vehicle::<W, S>::roll_of(&state),
        );

        r.t.push(t);
        r.heave.push(state[0]);
        r.heave_acc.push(out.heave_acc);
        r.pitch.push(Vehicle::<W, S>::pitch_of(&state));
        r.pitch_acc.push(out.pitch_acc);
        r.roll.push(Vehicle::<W, S>::roll_of(&state));
        r.roll_acc.push(out.roll_acc);
        for w in 0..W {
            r.wheel_acc.push(out.wheel_acc[w]);
            r.body_acc.push(out.body_acc[w]);
            r.deflection.push(out.kinematics.stroke[w]);
            r.stroke_velocity.push(out.kinematics.stroke_velocity[w]);
            r.damping.push(viscous[w]);
            r.damper_force.push(out.damper_force[w]);
            r.tire_force.push(out.tire_force[w]);
            r.road.push(road0[w]);
        }
        body_acc_sensor = out.body_acc;
        if k + 1 < samples {
            state = rk4_step(
                &state,
                &k1,
                dt,
                #[inline(always)]
                |s, stage| {
                    let tt = match stage {
                        StageTime::Mid => t + 0.5 * dt,
                        StageTime::End => t + dt,
                    };
                    match &mr_held {
                        Some(h) => car.derivative_hysteretic(
                            &vehicle_constants,
                            s,
                            &viscous,
                            h,
                            &road_at(tt),
                        ),
                        None => car.derivative(s, &held, &road_at(tt)),
                    }
                },
            );
            if let (Some(mr), Some(fields)) = (car.options.mr(), &fields) {
                let end = car.kinematics(&state).stroke;
                for w in 0..W {
                    mr.advance(
                        &fields[w],
                        &mut mr_state.hysteresis[w],
                        &mut mr_state.internal_displacement[w],
                        kin.stroke[w],
                        end[w],
                        dt,
                    );
                }
            }
            if !state.iter().all(|x| x.is_finite()) {
                return Err(Error::invalid(
                    "dt",
                    format!("the state became non-finite at t = {t} s; use a smaller step"),
                ));
            }
        }
    }

    let mut metrics = accumulator
        .summary(0, &metric_constants)
        .to_pairs(config.params.model.shape());
    metrics.push((
        "heave_settling_time".into(),
        settling_time(&r.heave, dt, SETTLING_FRACTION),
    ));
    metrics.push((
        "heave_acc_settling_time".into(),
        settling_time(&r.heave_acc, dt, SETTLING_FRACTION),
    ));
    let suffixes = config.params.model.shape().corner_suffixes;
    for w in 0..W {
        let body: Vec<f64> = r.body_acc.iter().skip(w).step_by(W).copied().collect();
        let wheel: Vec<f64> = r.wheel_acc.iter().skip(w).step_by(W).copied().collect();
        let (freq, ratio) = transmissibility(&body, &wheel, dt, TRANSMISSIBILITY_F_MAX);
        let (lo, hi) = TRANSMISSIBILITY_PEAK_BAND;
        let peak = freq
            .iter()
            .zip(&ratio)
            .filter(|(f, _)| **f >= lo && **f <= hi)
            .fold(0.0f64, |m, (_, v)| m.max(*v));
        metrics.push((format!("transmissibility_peak{}", suffixes[w]), peak));
        if w == 0 {
            r.transmissibility_freq = freq;
            r.transmissibility = vec![0.0; r.transmissibility_freq.len() * W];
        }
        for (i, v) in ratio.iter().enumerate() {
            r.transmissibility[i * W + w] = *v;
        }
    }
    r.metrics = metrics;
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Law;
    use crate::road::{Bump, Iso8608};

    fn config(model: ModelKind, road: RoadSpec, law: &str) -> SimulationConfig {
        SimulationConfig {
            params: VehicleParams::preset(model.default_preset(), model).unwrap(),
            options: ModelOptions::linear(),
            road,
            seed: 0,
            speed: 60.0 / 3.6,
            duration: 3.0,
            dt: 1e-3,
            damper_tau: 0.0,
            controller: Controller::Law(Law::from_name(law, &[]).unwrap()),
            preview: Preview::default(),
        }
    }

    fn metric(r: &SimulationResult, name: &str) -> f64 {
        r.metrics
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no metric {name}"))
            .1
    }

    #[test]
    fn dampers_never_inject_energy_for_any_law() {
        let iso = RoadSpec::Iso8608 {
            psd: Iso8608::class("D").unwrap(),
            dx: 0.05,
            tracks: crate::road::Tracks::One,
        };
        for model in [ModelKind::Quarter, ModelKind::Half] {
            for road in [RoadSpec::Bump(Bump::default()), iso] {
                for law in crate::control::LAWS
                    .iter()
                    .filter(|s| s.build.is_some())
                    .map(|s| s.name)
                {
                    let r = simulate(&config(model, road, law)).unwrap();
                    let n = r.t.len();
                    assert_eq!(r.damping.len(), n * r.n_wheels);
                    for i in 0..r.damping.len() {
                        let power = r.damper_force[i] * r.stroke_velocity[i];
                        assert!(power >= 0.0, "{law}: F*v = {power} at sample {i}");
                    }
                    assert!(metric(&r, "dissipated_energy") >= 0.0);
                }
            }
        }
    }

    #[test]
    fn flat_road_passive_stays_at_rest() {
        let r = simulate(&config(ModelKind::Half, RoadSpec::Flat, "passive")).unwrap();
        assert!(r.heave.iter().all(|x| *x == 0.0));
        assert_eq!(metric(&r, "heave_settling_time"), 0.0);
    }

    #[test]
    fn bad_configurations_name_the_parameter() {
        let mut c = config(ModelKind::Half, RoadSpec::Flat, "passive");
        c.speed = -1.0;
        assert_eq!(simulate(&c).unwrap_err().name, "speed_kmh");
        let mut c = config(ModelKind::Half, RoadSpec::Flat, "passive");
        c.dt = 0.5;
        assert_eq!(simulate(&c).unwrap_err().name, "dt");
        let mut c = config(ModelKind::Half, RoadSpec::Flat, "passive");
        c.duration = 0.0;
        assert_eq!(simulate(&c).unwrap_err().name, "duration");
        let mut c = config(ModelKind::Half, RoadSpec::Flat, "passive");
        c.damper_tau = -0.1;
        assert_eq!(simulate(&c).unwrap_err().name, "damper_tau");
    }
}

#[cfg(test)]
mod keyword_tests {
    use super::*;
    use crate::keywords::Value;
    use crate::road::RoadSpec;
    use crate::vehicle::ModelKind;

    pub(crate) fn kw(pairs: &[(&str, Value)]) -> Vec<(String, Value)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect()
    }

    #[test]
    fn defaults_and_overrides() {
        let c = SimulationConfig::from_keywords(kw(&[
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
            (kw(&[("model", Value::Str("truck".into()))]), "model"),
            (
                kw(&[("params", Value::Map(vec![("sprung_mass".into(), -3.0)]))]),
                "params[\"sprung_mass\"]",
            ),
            (kw(&[("bogus", Value::Int(1))]), "bogus"),
            (kw(&[("seed", Value::Int(-1))]), "seed"),
            (kw(&[("road_length", Value::Float(100.0))]), "road_length"),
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
            let err = SimulationConfig::from_keywords(args.clone())
                .and_then(|c| simulate(&c))
                .unwrap_err();
            assert_eq!(err.name, name, "{args:?}: {err}");
        }
    }
}
