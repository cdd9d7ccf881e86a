//! Control laws applied to environment observations: the baseline policies.
//!
//! An [`ObservationPolicy`] reads the signals each law needs out of observation rows (by the
//! environment's observation names) and evaluates the very same [`Controller`] that
//! `simulate()` evaluates, for a whole batch of rows in one call; or the clipped LQG
//! ([`super::lqg`]), whose filter keeps one estimate per batch row across calls.
//!
//! A policy's *law gains* ([`law_constants`]) are parameters of the law, not of the vehicle:
//! the skyhook and groundhook gains and the on-state coefficient each law sees per damper. The
//! actions are always clamped to, and normalised over, the damper's own bounds
//! [c_min, c_max] (the hardware), whatever the gains.

use super::lqg::{ClippedLqg, Estimator, SIGNALS_PER_CORNER};
use super::lqr::ClippedPreviewLqr;
use super::{Controller, DamperConstants, DamperSignals};
use crate::env::SENSOR_SIGNALS;
use crate::error::{Error, Result};
use crate::vehicle::{DamperModel, ModelOptions, ModelVisitor, MrDamper, Vehicle, VehicleParams};

/// What a baseline policy evaluates.
#[derive(Clone, Debug, PartialEq)]
pub enum PolicyLaw {
    /// A controller of the registry (no memory between calls).
    Controller(Controller),
    /// The clipped LQG: a filter with one estimate per batch row, and the clipped LQR on it.
    Lqg(ClippedLqg),
    /// The clipped preview LQR: the full state and the observation's road preview.
    PreviewLqr(ClippedPreviewLqr),
}

/// Everything besides its law a baseline policy is built from.
#[derive(Clone, Copy, Debug)]
pub struct PolicySetup<'a> {
    /// The vehicle.
    pub params: &'a VehicleParams,
    /// The environment's observation entries, in order.
    pub observation_names: &'a [String],
    /// Produce actions in [-1, 1] (else N*s/m).
    pub normalize_actions: bool,
    /// Law gains, see [`law_constants`].
    pub gains: &'a [(String, f64)],
    /// The environment's control period (s): the LQG's filter predicts over it.
    pub control_dt: f64,
    /// The environment's RK4 step (s): the LQG's filter integrates with it.
    pub physics_dt: f64,
    /// The environment's damper. The laws decide the coefficient the damper should act with;
    /// the policy commands what makes the damper act with it: on an asymmetric damper in
    /// compression (the observed stroke velocity < 0) that coefficient over the ratio, on the
    /// MR damper the voltage of [`crate::vehicle::MrDamper::voltage_for`] (then clipped).
    pub damper: DamperModel,
    /// Control steps between a measurement and the observation that shows it (the
    /// environment's `observation_delay`): the clipped LQG predicts over them.
    pub observation_delay: usize,
}

impl<'a> PolicySetup<'a> {
    /// The setup of the environments' defaults: the vehicle's own gains, a control period of
    /// 0.01 s over RK4 steps of 0.001 s, the linear damper, no delay.
    pub fn new(
        params: &'a VehicleParams,
        observation_names: &'a [String],
        normalize_actions: bool,
    ) -> Self {
        Self {
            params,
            observation_names,
            normalize_actions,
            gains: &[],
            control_dt: 0.01,
            physics_dt: 0.001,
            damper: DamperModel::Linear,
            observation_delay: 0,
        }
    }
}

/// The names of the law gains of a vehicle: per damper (with its corner's suffix, e.g.
/// `c_on_front`) `c_sky` (skyhook gain, N*s/m; the passive damping), `c_gnd` (groundhook gain,
/// N*s/m) and `c_on` (on-state coefficient, N*s/m: the damping an on-off law commands when on,
/// the ceiling of the continuous laws and the LQR's clip; within the damper's [c_min, c_max]).
pub fn gain_names(params: &VehicleParams) -> Vec<String> {
    let shape = params.model.shape();
    (0..shape.wheels)
        .flat_map(|w| ["c_sky", "c_gnd", "c_on"].map(|g| shape.at_corner(g, w)))
        .collect()
}

/// The constants each damper's law sees: the vehicle's, with the law gains `gains` (names of
/// [`gain_names`]) in place of its c_sky, c_gnd and c_max. Unknown names, non-finite or
/// negative gains and on-state coefficients outside the damper's [c_min, c_max] are refused,
/// naming the gain.
pub fn law_constants(
    params: &VehicleParams,
    gains: &[(String, f64)],
) -> Result<Vec<DamperConstants>> {
    let shape = params.model.shape();
    let mut constants = DamperConstants::of_vehicle(params);
    for (name, value) in gains {
        let label = format!("gains[{name:?}]");
        let slot = (0..shape.wheels).find_map(|w| {
            ["c_sky", "c_gnd", "c_on"]
                .into_iter()
                .find(|g| shape.at_corner(g, w) == *name)
                .map(|g| (w, g))
        });
        let Some((w, gain)) = slot else {
            return Err(Error::invalid(
                label,
                format!("unknown law gain; known: {}", gain_names(params).join(", ")),
            ));
        };
        let k = &mut constants[w];
        match gain {
            "c_on" => {
                k.c_max = crate::error::require_in_range(&label, *value, k.c_min, k.c_max)?;
            }
            "c_sky" => k.c_sky = crate::error::require_non_negative(&label, *value)?,
            _ => k.c_gnd = crate::error::require_non_negative(&label, *value)?,
        }
    }
    Ok(constants)
}

/// The coefficient (N*s/m) the MR damper `mr` acts with when commanded to act with `c` at
/// stroke velocity `stroke_velocity` (m/s), as its documented inverse models it: its
/// post-yield force at the voltage of [`MrDamper::voltage_for`] (clamped to its range) over the
/// speed, kept within the hardware's [c_min, c_max] (the MR damper of the environments is
/// scaled to about that range); `c` itself where the damper barely moves (below 1 mm/s the
/// post-yield model does not apply, and the modelled force c V_rel is below 3.6 N whichever
/// coefficient in the range is taken).
fn mr_coefficient(mr: &MrDamper, c: f64, stroke_velocity: f64, hardware: &DamperConstants) -> f64 {
    let speed = stroke_velocity.abs();
    let achieved = if speed < 1e-3 {
        c
    } else {
        mr.post_yield_force(mr.voltage_for(c, stroke_velocity), speed) / speed
    };
    achieved.clamp(hardware.c_min, hardware.c_max)
}

#[derive(Clone, Debug)]
enum TypedLaw<const W: usize, const S: usize> {
    Controller(Controller),
    Lqg {
        estimator: Box<Estimator<W, S>>,
        /// The filter's estimate per batch row.
        estimates: Vec<[f64; S]>,
        /// Whether a row's estimate belongs to the episode running (false: the next
        /// observation is an episode's first).
        started: Vec<bool>,
        /// Control steps the measurements are late (`observation_delay`).
        delay: usize,
        /// Per batch row, the damping the filter models in effect over each of the last
        /// `delay + 1` control periods, oldest first (N*s/m).
        history: Vec<Vec<[f64; W]>>,
        /// On the MR damper the filter's known input is the coefficient the law commanded
        /// (the damping entries hold voltages); else the observation's damping entries.
        commanded: Option<Vec<[f64; W]>>,
    },
    PreviewLqr {
        law: ClippedPreviewLqr,
        /// Where the state and the tyre deflections are.
        state_index: ([usize; S], [usize; W]),
        /// Where the preview entries are, in the observation's order.
        preview_index: Vec<usize>,
    },
}

#[derive(Clone, Debug)]
struct Typed<const W: usize, const S: usize> {
    car: Vehicle<W, S>,
    /// The damper's bounds (the hardware): clamp, normalisation, damping in effect.
    hardware: [DamperConstants; W],
    /// What the law sees (the gains applied).
    constants: [DamperConstants; W],
    law: TypedLaw<W, S>,
    signal_index: [[usize; SIGNALS_PER_CORNER]; W],
    /// Where the damping in effect is (normalised to [0, 1]).
    damping_index: Option<[usize; W]>,
    /// Where the physical state and the tyre deflections are (full observations).
    state_index: Option<([usize; S], [usize; W])>,
    normalize: bool,
    obs_dim: usize,
}

/// What a policy of any model does (implemented for each model's [`Typed`]).
trait RowPolicy: Send + Sync + std::fmt::Debug {
    fn obs_dim(&self) -> usize;
    fn n_dampers(&self) -> usize;
    fn state_len(&self) -> usize;
    fn act(&mut self, obs: &[f32], episode_start: Option<&[bool]>, out: &mut [f32]);
    fn estimates(&self) -> Option<Vec<f64>>;
    fn set_estimates(&mut self, estimates: &[f64]) -> Result<()>;
    fn reset(&mut self);
}

/// A controller that maps observation rows to actions.
#[derive(Debug)]
pub struct ObservationPolicy {
    inner: Box<dyn RowPolicy>,
    /// The observation entries it reads, in order, and whether it acts in [-1, 1].
    observation_names: Vec<String>,
    normalize_actions: bool,
}

fn find(names: &[String], name: &str) -> Result<usize> {
    names.iter().position(|n| n == name).ok_or_else(|| {
        Error::invalid(
            "observation_names",
            format!("the observation has no {name:?} entry, which this policy needs"),
        )
    })
}

impl<const W: usize, const S: usize> Typed<W, S> {
    fn new(law: PolicyLaw, setup: &PolicySetup<'_>) -> Result<Self> {
        let (params, names) = (setup.params, setup.observation_names);
        let options = ModelOptions {
            damper: setup.damper,
            ..ModelOptions::default()
        };
        let car = Vehicle::<W, S>::new(params, options)?;
        let hardware = DamperConstants::of_vehicle(params);
        let hardware: [DamperConstants; W] = std::array::from_fn(|w| hardware[w]);
        let constants = law_constants(params, setup.gains)?;
        let constants: [DamperConstants; W] = std::array::from_fn(|w| constants[w]);
        let shape = params.model.shape();
        let mut signal_index = [[0usize; SIGNALS_PER_CORNER]; W];
        for w in 0..W {
            for (k, (signal, _, _)) in SENSOR_SIGNALS.iter().enumerate() {
                signal_index[w][k] = find(names, &shape.at_corner(signal, w))?;
            }
        }
        let damping_names: Vec<String> = (0..W).map(|w| shape.at_corner("damping", w)).collect();
        let damping_index = if damping_names.iter().all(|n| names.contains(n)) {
            let mut d = [0usize; W];
            for w in 0..W {
                d[w] = find(names, &damping_names[w])?;
            }
            Some(d)
        } else {
            None
        };
        let state_names = shape.state_names;
        let state_index = if state_names.iter().all(|n| names.iter().any(|m| m == n)) {
            let mut s = [0usize; S];
            for (k, name) in state_names.iter().enumerate() {
                s[k] = find(names, name)?;
            }
            let mut t = [0usize; W];
            for w in 0..W {
                t[w] = find(names, &shape.at_corner("tire_deflection", w))?;
            }
            Some((s, t))
        } else {
            None
        };
        let law = match law {
            PolicyLaw::Controller(controller) => {
                if matches!(controller, Controller::PreviewLqr(_)) {
                    return Err(Error::invalid(
                        "controller",
                        "clipped_preview_lqr reads the observation's preview: build it as PolicyLaw::PreviewLqr",
                    ));
                }
                if matches!(controller, Controller::Lqr(_)) && state_index.is_none() {
                    return Err(Error::invalid(
                        "observation_mode",
                        "clipped_lqr needs the full state: make the environment with observation_mode=\"full\"",
                    ));
                }
                controller.check_model(params.model)?;
                TypedLaw::Controller(controller)
            }
            PolicyLaw::PreviewLqr(law) => {
                let Some(state_index) = state_index else {
                    return Err(Error::invalid(
                        "observation_mode",
                        "clipped_preview_lqr needs the full state: make the environment with observation_mode=\"full\"",
                    ));
                };
                let preview_index: Vec<usize> = names
                    .iter()
                    .enumerate()
                    .filter(|(_, n)| n.starts_with("preview_"))
                    .map(|(k, _)| k)
                    .collect();
                if law.lqr.gain.len() != W * S {
                    return Err(Error::invalid(
                        "lqr_gain",
                        format!("must have {W} x {S} entries, got {}", law.lqr.gain.len()),
                    ));
                }
                if law.preview_gain.len() != W * preview_index.len() {
                    return Err(Error::invalid(
                        "preview_gain",
                        format!(
                            "must have {W} rows of one entry per preview entry of the observation ({}: preview_distance / preview_spacing per track), got {} entries",
                            preview_index.len(),
                            law.preview_gain.len()
                        ),
                    ));
                }
                TypedLaw::PreviewLqr {
                    law,
                    state_index,
                    preview_index,
                }
            }
            PolicyLaw::Lqg(lqg) => {
                if damping_index.is_none() {
                    // Say which entry is missing.
                    find(names, &damping_names[0])?;
                }
                if setup.observation_delay > crate::env::sensors::MAX_OBSERVATION_DELAY {
                    return Err(Error::invalid(
                        "observation_delay",
                        format!(
                            "must be at most {} control steps, got {}",
                            crate::env::sensors::MAX_OBSERVATION_DELAY,
                            setup.observation_delay
                        ),
                    ));
                }
                // The MR damper's force is modelled as the coefficient its inverse aims at
                // (F = c V_rel): the filter's car has a linear damper.
                let mr = options.mr().is_some();
                let damper = if mr {
                    DamperModel::Linear
                } else {
                    setup.damper
                };
                let estimator =
                    Estimator::new(lqg, params, damper, setup.control_dt, setup.physics_dt)?;
                TypedLaw::Lqg {
                    estimator: Box::new(estimator),
                    estimates: Vec::new(),
                    started: Vec::new(),
                    delay: setup.observation_delay,
                    history: Vec::new(),
                    commanded: mr.then(Vec::new),
                }
            }
        };
        Ok(Self {
            car,
            hardware,
            constants,
            law,
            signal_index,
            damping_index,
            state_index,
            normalize: setup.normalize_actions,
            obs_dim: names.len(),
        })
    }

    /// The action (the command, N*s/m or V, or normalised) for command `command` at damper `w`.
    fn action(&self, w: usize, command: f64) -> f32 {
        let (lo, hi) = self.car.command_range(w);
        let command = command.clamp(lo, hi);
        if self.normalize {
            let span = hi - lo;
            (if span > 0.0 {
                2.0 * (command - lo) / span - 1.0
            } else {
                0.0
            }) as f32
        } else {
            command as f32
        }
    }
}

impl<const W: usize, const S: usize> RowPolicy for Typed<W, S> {
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    fn n_dampers(&self) -> usize {
        W
    }

    fn state_len(&self) -> usize {
        S
    }

    fn act(&mut self, obs: &[f32], episode_start: Option<&[bool]>, out: &mut [f32]) {
        let rows = obs.len() / self.obs_dim;
        if let TypedLaw::Lqg {
            estimates,
            started,
            history,
            commanded,
            ..
        } = &mut self.law
        {
            if estimates.len() != rows {
                // Another batch: every row starts afresh.
                *estimates = vec![[0.0; S]; rows];
                *started = vec![false; rows];
                *history = vec![Vec::new(); rows];
                if let Some(c) = commanded {
                    *c = vec![[0.0; W]; rows];
                }
            }
            if let Some(flags) = episode_start {
                for (s, &f) in started.iter_mut().zip(flags) {
                    *s &= !f;
                }
            }
        }
        for (r, (row, action)) in obs
            .chunks_exact(self.obs_dim)
            .zip(out.chunks_exact_mut(W))
            .enumerate()
        {
            let value = |k: usize| row[k] as f64;
            // The stroke velocities the delay-aware LQG predicts (None: the measured ones).
            let mut lqg_stroke_velocity: Option<[f64; W]> = None;
            let c: [f64; W] = match &mut self.law {
                TypedLaw::Controller(controller) => {
                    let signals: [DamperSignals<f64>; W] = std::array::from_fn(|w| {
                        let i = &self.signal_index[w];
                        DamperSignals {
                            body_velocity: value(i[0]),
                            stroke_velocity: value(i[1]),
                            stroke: value(i[2]),
                            wheel_velocity: value(i[3]),
                            body_acceleration: value(i[4]),
                        }
                    });
                    let (state, road) = match &self.state_index {
                        Some((s, t)) => {
                            let state: [f64; S] = std::array::from_fn(|k| value(s[k]));
                            let kin = self.car.kinematics(&state);
                            // The tyre deflection is x2 - road.
                            let road: [f64; W] =
                                std::array::from_fn(|w| kin.wheel_displacement[w] - value(t[w]));
                            (state, road)
                        }
                        None => ([0.0; S], [0.0; W]),
                    };
                    controller.damping(&self.car, &self.constants, &signals, &state, &road)
                }
                TypedLaw::Lqg {
                    estimator,
                    estimates,
                    started,
                    delay,
                    history,
                    commanded,
                } => {
                    let y: [[f64; SIGNALS_PER_CORNER]; W] =
                        std::array::from_fn(|w| self.signal_index[w].map(value));
                    // The damping in effect since the previous observation, decoded from [0, 1].
                    let damping = self.damping_index.unwrap_or([0; W]);
                    // Velocities exactly zero and the dampers at c_min: what the engine
                    // observes at every episode start (at rest on the road; the strokes and
                    // accelerations there are zero to rounding). Restart. Harmless anywhere
                    // else: only a car at rest reads exactly zero velocities, whose deviation
                    // from equilibrium is zero.
                    let at_rest = y.iter().all(|s| s[0] == 0.0 && s[1] == 0.0 && s[3] == 0.0);
                    if at_rest && damping.iter().all(|&k| row[k] == 0.0) {
                        started[r] = false;
                    }
                    let in_effect: [f64; W] = match commanded {
                        Some(c) if started[r] => c[r],
                        _ => std::array::from_fn(|w| {
                            let k = &self.hardware[w];
                            let fraction = if commanded.is_some() {
                                0.0
                            } else {
                                value(damping[w])
                            };
                            (k.c_min + fraction * (k.c_max - k.c_min)).clamp(k.c_min, k.c_max)
                        }),
                    };
                    // The history holds the damping over the last `delay + 1` periods, the
                    // last one ending now; before an episode's start, the car stood at rest
                    // with this damping.
                    let past = &mut history[r];
                    if !started[r] || past.len() != *delay + 1 {
                        // (Or estimates handed over without their history: the damping of
                        // the periods before is taken as today's.)
                        past.clear();
                        past.resize(*delay + 1, in_effect);
                    } else {
                        past.remove(0);
                        past.push(in_effect);
                    }
                    // The measurement is `delay` periods old: the filter runs that far behind
                    // (its damping then, `past[0]`), and the law acts on the estimate
                    // predicted over the periods since, under the damping of each (a Kalman
                    // predictor: the road's velocity is white, its expected change zero).
                    let e = estimator.update(started[r].then_some(&estimates[r]), &past[0], &y);
                    estimates[r] = e;
                    started[r] = true;
                    let predicted = past[1..].iter().fold(e, |x, c| estimator.predict(&x, c));
                    // (A prediction that is no longer finite falls back to the estimate.)
                    let now = if predicted.iter().all(|v| v.is_finite()) {
                        predicted
                    } else {
                        e
                    };
                    let c =
                        estimator
                            .lqg
                            .lqr
                            .damping(&estimator.car, &self.constants, &now, &[0.0; W]);
                    if *delay > 0 {
                        // The measured stroke velocities are as late as the rest: the
                        // damper's command follows the predicted ones.
                        let kin = estimator.car.kinematics(&now);
                        lqg_stroke_velocity = Some(kin.stroke_velocity);
                    }
                    if let Some(cmd) = commanded {
                        let v = lqg_stroke_velocity
                            .unwrap_or(std::array::from_fn(|w| value(self.signal_index[w][1])));
                        let mr = self.car.options.mr();
                        cmd[r] = std::array::from_fn(|w| {
                            mr.map_or(c[w], |mr| mr_coefficient(mr, c[w], v[w], &self.hardware[w]))
                        });
                    }
                    c
                }
                TypedLaw::PreviewLqr {
                    law,
                    state_index: (s, t),
                    preview_index,
                } => {
                    let state: [f64; S] = std::array::from_fn(|k| value(s[k]));
                    let kin = self.car.kinematics(&state);
                    let road: [f64; W] =
                        std::array::from_fn(|w| kin.wheel_displacement[w] - value(t[w]));
                    let feedforward = law.feedforward::<W>(|j| value(preview_index[j]));
                    law.lqr
                        .damping_with(&self.car, &self.constants, &state, &road, &feedforward)
                }
            };
            let passive = matches!(&self.law, TypedLaw::Controller(law) if law.is_passive());
            for w in 0..W {
                let command = if passive {
                    self.car.constant_command_for(c[w])
                } else {
                    let v = lqg_stroke_velocity
                        .map_or_else(|| value(self.signal_index[w][1]), |v| v[w]);
                    self.car.command_for(c[w], v)
                };
                action[w] = self.action(w, command);
            }
        }
    }

    fn estimates(&self) -> Option<Vec<f64>> {
        match &self.law {
            TypedLaw::Lqg { estimates, .. } => Some(estimates.concat()),
            TypedLaw::Controller(_) | TypedLaw::PreviewLqr { .. } => None,
        }
    }

    fn set_estimates(&mut self, values: &[f64]) -> Result<()> {
        let hardware = self.hardware;
        let TypedLaw::Lqg {
            estimates,
            started,
            history,
            commanded,
            ..
        } = &mut self.law
        else {
            return Err(Error::invalid(
                "state",
                "this policy keeps no state between calls; pass state=None",
            ));
        };
        if !values.len().is_multiple_of(S) || values.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "state",
                format!("must be finite estimates, rows of {S} entries"),
            ));
        }
        *estimates = values
            .chunks_exact(S)
            .map(|row| std::array::from_fn(|k| row[k]))
            .collect();
        *started = vec![true; estimates.len()];
        history.resize(estimates.len(), Vec::new());
        if let Some(c) = commanded {
            c.resize(estimates.len(), hardware.map(|k| k.c_min));
        }
        Ok(())
    }

    fn reset(&mut self) {
        if let TypedLaw::Lqg {
            estimates,
            started,
            history,
            ..
        } = &mut self.law
        {
            estimates.clear();
            started.clear();
            history.clear();
        }
    }
}

impl ObservationPolicy {
    /// A policy for observations named `observation_names` of a vehicle with `params`,
    /// producing actions normalised to [-1, 1] if `normalize_actions` (the vehicle's own
    /// gains; no LQG).
    pub fn new(
        controller: Controller,
        params: &VehicleParams,
        observation_names: &[String],
        normalize_actions: bool,
    ) -> Result<Self> {
        Self::with_setup(
            PolicyLaw::Controller(controller),
            &PolicySetup::new(params, observation_names, normalize_actions),
        )
    }

    /// The policy of `law` for `setup`.
    pub fn with_setup(law: PolicyLaw, setup: &PolicySetup<'_>) -> Result<Self> {
        struct Build<'a> {
            law: PolicyLaw,
            setup: &'a PolicySetup<'a>,
        }
        impl ModelVisitor for Build<'_> {
            type Output = Result<Box<dyn RowPolicy>>;
            fn visit<const W: usize, const S: usize>(self) -> Self::Output {
                Ok(Box::new(Typed::<W, S>::new(self.law, self.setup)?))
            }
        }
        let inner = setup.params.model.dispatch(Build { law, setup })?;
        Ok(Self {
            inner,
            observation_names: setup.observation_names.to_vec(),
            normalize_actions: setup.normalize_actions,
        })
    }

    /// The observation entries the policy reads, in order.
    pub fn observation_names(&self) -> &[String] {
        &self.observation_names
    }

    /// Whether its actions are normalised to [-1, 1] (else N*s/m).
    pub fn normalize_actions(&self) -> bool {
        self.normalize_actions
    }

    /// Length of an observation row.
    pub fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// Number of dampers (action length).
    pub fn n_dampers(&self) -> usize {
        self.inner.n_dampers()
    }

    /// Length of the vehicle's state (of each row's estimate, for the LQG).
    pub fn state_len(&self) -> usize {
        self.inner.state_len()
    }

    /// Whether the policy keeps a state between calls (the LQG's estimates).
    pub fn is_stateful(&self) -> bool {
        self.inner.estimates().is_some()
    }

    /// Actions for observation rows `obs` (rows x obs_dim) into `out` (rows x n_dampers), a
    /// stateful policy continuing each row's episode.
    pub fn act(&mut self, obs: &[f32], out: &mut [f32]) -> Result<()> {
        self.act_episodes(obs, None, out)
    }

    /// [`Self::act`], the rows flagged in `episode_start` (one flag per row) starting a new
    /// episode. A stateful policy also starts every row afresh when the number of rows differs
    /// from the previous call's, and a row whose velocities and damping entries are all
    /// exactly zero (the observation the engine returns at every episode start: at rest, the
    /// dampers at c_min), so that loops which do not flag their resets (autoreset, per-row
    /// resets) restart the filter too.
    pub fn act_episodes(
        &mut self,
        obs: &[f32],
        episode_start: Option<&[bool]>,
        out: &mut [f32],
    ) -> Result<()> {
        let dim = self.obs_dim();
        if !obs.len().is_multiple_of(dim) || out.len() != obs.len() / dim * self.n_dampers() {
            return Err(Error::invalid(
                "observation",
                format!("rows must have {dim} entries"),
            ));
        }
        if let Some(k) = obs.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "observation",
                format!(
                    "must be finite, got {} at row {} entry {}",
                    obs[k],
                    k / dim,
                    k % dim
                ),
            ));
        }
        if let Some(flags) = episode_start
            && flags.len() != obs.len() / dim
        {
            return Err(Error::invalid(
                "episode_start",
                format!(
                    "must have one flag per observation row ({}), got {}",
                    obs.len() / dim,
                    flags.len()
                ),
            ));
        }
        self.inner.act(obs, episode_start, out);
        Ok(())
    }

    /// The estimates of a stateful policy (rows x state length, row-major: the deviation from
    /// equilibrium on the road, see [`super::lqg`]); `None` for a policy without state.
    pub fn estimates(&self) -> Option<Vec<f64>> {
        self.inner.estimates()
    }

    /// Continue from `estimates` (rows x state length, e.g. from [`Self::estimates`]).
    pub fn set_estimates(&mut self, estimates: &[f64]) -> Result<()> {
        self.inner.set_estimates(estimates)
    }

    /// Forget every row's state: the next call starts every episode afresh.
    pub fn reset(&mut self) {
        self.inner.reset()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Law;

    fn names(model: crate::vehicle::ModelKind) -> Vec<String> {
        let shape = model.shape();
        let mut n: Vec<String> = (0..shape.wheels)
            .flat_map(|w| {
                SENSOR_SIGNALS
                    .iter()
                    .map(move |(s, _, _)| shape.at_corner(s, w))
            })
            .collect();
        n.extend((0..shape.wheels).map(|w| shape.at_corner("damping", w)));
        n
    }

    #[test]
    fn gains_change_what_the_law_sees_not_the_bounds() {
        let p = VehicleParams::thesis_half();
        let names = names(p.model);
        let gains = [("c_on_front".to_string(), 1000.0)];
        let setup = PolicySetup {
            gains: &gains,
            ..PolicySetup::new(&p, &names, false)
        };
        let law = Controller::Law(Law::from_name("skyhook_on_off", &[]).unwrap());
        let mut pi =
            ObservationPolicy::with_setup(PolicyLaw::Controller(law.clone()), &setup).unwrap();
        // Skyhook on at both dampers: the front commands its on-state, the rear its c_max.
        let mut obs = vec![0.0f32; names.len()];
        obs[0] = 0.1;
        obs[1] = 0.1;
        obs[5] = 0.1;
        obs[6] = 0.1;
        let mut out = [0.0f32; 2];
        pi.act(&obs, &mut out).unwrap();
        assert_eq!(out, [1000.0, 3564.0]);
        // Normalised over the hardware's range.
        let normalized = PolicySetup {
            normalize_actions: true,
            ..setup
        };
        let mut pi =
            ObservationPolicy::with_setup(PolicyLaw::Controller(law), &normalized).unwrap();
        pi.act(&obs, &mut out).unwrap();
        assert!((out[0] - (2.0 * (1000.0 - 258.0) / (2838.0 - 258.0) - 1.0) as f32).abs() < 1e-6);
        assert!(!pi.is_stateful() && pi.estimates().is_none());
        for (bad, value) in [("c_on_front", 3000.0), ("c_sky_rear", -1.0), ("c_up", 1.0)] {
            let e = law_constants(&p, &[(bad.to_string(), value)]).unwrap_err();
            assert_eq!(e.name, format!("gains[{bad:?}]"));
        }
        let k = law_constants(
            &p,
            &[("c_sky_rear".into(), 2000.0), ("c_gnd_front".into(), 10.0)],
        )
        .unwrap();
        assert_eq!((k[1].c_sky, k[0].c_gnd, k[0].c_max), (2000.0, 10.0, 2838.0));
        assert_eq!(gain_names(&p).len(), 6);
    }

    #[test]
    fn the_lqg_keeps_a_state_per_row_and_restarts_rows_on_request() {
        let p = VehicleParams::thesis_half();
        let names = names(p.model);
        let lqg = ClippedLqg::new(vec![400.0; 16], vec![0.05; 80], 2, 8).unwrap();
        let setup = PolicySetup::new(&p, &names, false);
        let make = || ObservationPolicy::with_setup(PolicyLaw::Lqg(lqg.clone()), &setup).unwrap();
        let rows: Vec<Vec<f32>> = (0..3)
            .map(|r| {
                (0..names.len())
                    .map(|k| ((k + 3 * r) as f32 * 0.37).sin() * 0.1)
                    .collect()
            })
            .collect();
        let batch: Vec<f32> = rows.concat();
        let mut pi = make();
        assert!(pi.is_stateful());
        let mut out = vec![0.0f32; 6];
        pi.act(&batch, &mut out).unwrap();
        pi.act(&batch, &mut out).unwrap();
        // Row by row, each in its own policy: the same.
        for (r, row) in rows.iter().enumerate() {
            let mut single = make();
            let mut a = [0.0f32; 2];
            single.act(row, &mut a).unwrap();
            single.act(row, &mut a).unwrap();
            assert_eq!(a, [out[2 * r], out[2 * r + 1]]);
        }
        // Restart row 1: it behaves as at its first call, the others continue.
        let mut first = make();
        let mut fresh = vec![0.0f32; 6];
        first.act(&batch, &mut fresh).unwrap();
        let before = pi.estimates().unwrap();
        let mut again = vec![0.0f32; 6];
        pi.act_episodes(&batch, Some(&[false, true, false]), &mut again)
            .unwrap();
        assert_eq!(&again[2..4], &fresh[2..4]);
        let after = pi.estimates().unwrap();
        assert_eq!(&after[8..16], &first.estimates().unwrap()[8..16]);
        assert_ne!(&after[..8], &before[..8]);
        // Another batch size restarts every row.
        let mut one = [0.0f32; 2];
        pi.act(&rows[0], &mut one).unwrap();
        assert_eq!(one, [fresh[0], fresh[1]]);
        // State handed back continues from it.
        let state = pi.estimates().unwrap();
        let mut other = make();
        other.set_estimates(&state).unwrap();
        let (mut x, mut y) = ([0.0f32; 2], [0.0f32; 2]);
        pi.act(&rows[0], &mut x).unwrap();
        other.act(&rows[0], &mut y).unwrap();
        assert_eq!(x, y);
        assert_eq!(other.set_estimates(&[0.0; 7]).unwrap_err().name, "state");
        assert_eq!(
            pi.act_episodes(&rows[0], Some(&[true, false]), &mut x)
                .unwrap_err()
                .name,
            "episode_start"
        );
        pi.reset();
        pi.act(&rows[0], &mut x).unwrap();
        assert_eq!(x, [fresh[0], fresh[1]]);
        // An episode's first observation (all zero) restarts the row by itself.
        let zero = vec![0.0f32; names.len()];
        let mut z = make();
        let (mut first_zero, mut again_zero) = ([0.0f32; 2], [0.0f32; 2]);
        z.act(&zero, &mut first_zero).unwrap();
        pi.act(&zero, &mut again_zero).unwrap();
        assert_eq!(first_zero, again_zero);
        assert_eq!(pi.estimates().unwrap(), z.estimates().unwrap());
        assert!(pi.estimates().unwrap().iter().all(|v| *v == 0.0));
    }

    #[test]
    fn the_lqg_needs_the_damping_in_effect() {
        let p = VehicleParams::thesis_quarter();
        let mut names = names(p.model);
        names.pop();
        let lqg = ClippedLqg::new(vec![0.0; 4], vec![0.0; 20], 1, 4).unwrap();
        let setup = PolicySetup::new(&p, &names, false);
        let e = ObservationPolicy::with_setup(PolicyLaw::Lqg(lqg), &setup).unwrap_err();
        assert!(e.message.contains("\"damping\""), "{e}");
    }

    /// With exact sensors and the true past state handed over, the LQG that sees every
    /// measurement `delay` steps late acts as the one that sees it at once: it predicts the
    /// state over the delay under the damping in effect.
    #[test]
    fn the_delay_aware_lqg_predicts_over_the_delay() {
        use crate::control::lqg::sensor_outputs;
        let p = VehicleParams::thesis_half();
        let names = names(p.model);
        let lqg = ClippedLqg::new(
            (0..16).map(|k| 300.0 * ((k as f64) * 0.7).sin()).collect(),
            vec![0.0; 80],
            2,
            8,
        )
        .unwrap();
        let truth =
            Estimator::<2, 8>::new(lqg.clone(), &p, DamperModel::Linear, 0.01, 0.001).unwrap();
        let hardware = DamperConstants::of_vehicle(&p);
        let fraction: Vec<f32> = [900.0, 1500.0]
            .iter()
            .zip(&hardware)
            .map(|(c, k)| ((c - k.c_min) / (k.c_max - k.c_min)) as f32)
            .collect();
        // The damping as the policy decodes it from the observation.
        let c: [f64; 2] = std::array::from_fn(|w| {
            let k = &hardware[w];
            k.c_min + fraction[w] as f64 * (k.c_max - k.c_min)
        });
        let mut x = vec![[0.02, -0.3, 0.005, 0.2, -0.01, 0.6, 0.004, -0.4]];
        for _ in 0..12 {
            let next = truth.predict(x.last().unwrap(), &c);
            x.push(next);
        }
        let row = |k: usize| -> Vec<f32> {
            let y = sensor_outputs(&truth.car, &x[k], &c, &[0.0; 2]);
            let mut r: Vec<f32> = y.concat().iter().map(|v| *v as f32).collect();
            r.extend(&fraction);
            r
        };
        let policy = |delay| {
            let setup = PolicySetup {
                observation_delay: delay,
                ..PolicySetup::new(&p, &names, false)
            };
            ObservationPolicy::with_setup(PolicyLaw::Lqg(lqg.clone()), &setup).unwrap()
        };
        // The estimates continue from the state before the (late) measurement: a row's
        // measurement is taken from the state then, exactly (the gain does not correct it).
        for delay in [1, 2, 3] {
            let k = 10;
            let (mut late, mut prompt) = (policy(delay), policy(0));
            let (mut a, mut b) = ([0.0f32; 2], [0.0f32; 2]);
            late.set_estimates(&x[k - delay - 1]).unwrap();
            late.act(&row(k - delay), &mut a).unwrap();
            prompt.set_estimates(&x[k - 1]).unwrap();
            prompt.act(&row(k), &mut b).unwrap();
            assert_eq!(a, b, "delay {delay}");
            // The estimate it keeps is the measurement's time's.
            assert_eq!(late.estimates().unwrap(), x[k - delay].to_vec());
        }
        assert_eq!(
            ObservationPolicy::with_setup(
                PolicyLaw::Lqg(lqg.clone()),
                &PolicySetup {
                    observation_delay: 1001,
                    ..PolicySetup::new(&p, &names, false)
                }
            )
            .unwrap_err()
            .name,
            "observation_delay"
        );
    }

    /// From an episode's start, with the damping varying every period and a filter gain that
    /// corrects: each action is the clipped LQR of the filter run at the measurement's time
    /// (under the damping of that period) and predicted over the periods since (under each
    /// one's damping), computed here step by step.
    #[test]
    fn the_delay_aware_lqg_filters_late_and_predicts_under_each_periods_damping() {
        use crate::control::lqg::sensor_outputs;
        let p = VehicleParams::thesis_half();
        let names = names(p.model);
        let lqg = ClippedLqg::new(
            (0..16).map(|k| 300.0 * ((k as f64) * 0.7).sin()).collect(),
            (0..80).map(|k| 0.01 * ((k as f64) * 0.3).cos()).collect(),
            2,
            8,
        )
        .unwrap();
        let est =
            Estimator::<2, 8>::new(lqg.clone(), &p, DamperModel::Linear, 0.01, 0.001).unwrap();
        let hardware = DamperConstants::of_vehicle(&p);
        let delay = 2;
        let steps = 10;
        // The damping over the period ending at step k (as the observation decodes it).
        let fractions: Vec<[f32; 2]> = (0..steps)
            .map(|k| [0.1 + 0.08 * k as f32, 0.9 - 0.07 * k as f32])
            .collect();
        let c: Vec<[f64; 2]> = fractions
            .iter()
            .map(|f| {
                std::array::from_fn(|w| {
                    hardware[w].c_min + f[w] as f64 * (hardware[w].c_max - hardware[w].c_min)
                })
            })
            .collect();
        let mut x = vec![[0.02, -0.3, 0.005, 0.2, -0.01, 0.6, 0.004, -0.4]];
        for k in 1..steps {
            let next = est.predict(&x[k - 1], &c[k]);
            x.push(next);
        }
        let y = |j: usize| sensor_outputs(&est.car, &x[j], &c[j], &[0.0; 2]);
        let setup = PolicySetup {
            observation_delay: delay,
            ..PolicySetup::new(&p, &names, false)
        };
        let mut pi = ObservationPolicy::with_setup(PolicyLaw::Lqg(lqg.clone()), &setup).unwrap();
        let constants = DamperConstants::of_vehicle(&p);
        let constants: [DamperConstants; 2] = [constants[0], constants[1]];
        let mut e: Option<[f64; 8]> = None;
        for k in 0..steps {
            // The sensors show the measurement `delay` steps old (the first one before that).
            let late = k.saturating_sub(delay);
            let mut row: Vec<f32> = y(late).concat().iter().map(|v| *v as f32).collect();
            row.extend(fractions[k]);
            let mut action = [0.0f32; 2];
            pi.act(&row, &mut action).unwrap();
            let damping_of = |j: isize| c[j.max(0) as usize];
            let k = k as isize;
            // The measurement as the policy reads it (f32).
            let seen: [[f64; SIGNALS_PER_CORNER]; 2] = std::array::from_fn(|w| {
                std::array::from_fn(|i| row[w * SIGNALS_PER_CORNER + i] as f64)
            });
            let filtered = est.update(e.as_ref(), &damping_of(k - delay as isize), &seen);
            e = Some(filtered);
            let now = (1..=delay as isize).fold(filtered, |s, i| {
                est.predict(&s, &damping_of(k - delay as isize + i))
            });
            let want = lqg.lqr.damping(&est.car, &constants, &now, &[0.0; 2]);
            assert_eq!(action, [want[0] as f32, want[1] as f32], "step {k}");
        }
    }

    /// On the MR damper the LQG commands voltages, and its filter's known input is the
    /// coefficient the damper's inverse aims at, within the hardware's range.
    #[test]
    fn the_lqg_commands_the_mr_damper_through_its_inverse() {
        let p = VehicleParams::thesis_half();
        let names = names(p.model);
        let lqg = ClippedLqg::new(vec![400.0; 16], vec![0.05; 80], 2, 8).unwrap();
        let mr = MrDamper::spencer_1997(0.5).unwrap();
        let setup = PolicySetup {
            damper: DamperModel::Mr(mr),
            observation_delay: 2,
            ..PolicySetup::new(&p, &names, false)
        };
        let mut pi = ObservationPolicy::with_setup(PolicyLaw::Lqg(lqg), &setup).unwrap();
        let row: Vec<f32> = (0..names.len())
            .map(|k| ((k as f32) * 0.37).sin() * 0.2)
            .collect();
        let mut a = [0.0f32; 2];
        for _ in 0..5 {
            pi.act(&row, &mut a).unwrap();
            assert!(
                a.iter().all(|v| (0.0..=mr.voltage_max as f32).contains(v)),
                "{a:?}"
            );
        }
        let hardware = DamperConstants::of_vehicle(&p);
        for (c, v) in [(300.0, 0.0), (300.0, 0.3), (2800.0, -0.3), (1200.0, 0.05)] {
            let k = mr_coefficient(&mr, c, v, &hardware[0]);
            assert!(
                (hardware[0].c_min..=hardware[0].c_max).contains(&k),
                "{c} {v}: {k}"
            );
        }
        // Where the inverse reaches the coefficient, it is the one modelled.
        let k = mr_coefficient(&mr, 1500.0, 0.3, &hardware[0]);
        assert!((k - 1500.0).abs() < 1e-6 * 1500.0, "{k}");
    }
}
