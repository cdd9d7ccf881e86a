//! The preview MPC's plant and window problems: one episode driven step by step, and at every
//! control step the clairvoyant machinery ([`super::adjoint`]) on a window that starts from the
//! plant's exact state and sees the road as a preview sensor would.
//!
//! The road the window sees, per wheel at each stage time: where the wheel has not yet reached
//! the front wheel's current position, the true road (it was seen on the way; the half car's
//! rear between the axles; without `wheelbase_memory` the straight line from the road under the
//! rear wheel now to the road under the front one); up to the last preview sample ahead of the
//! front wheel, the true road plus the preview's noise (one deviate per sample and control step,
//! linear between the samples, zero under the front wheel); beyond, the height at the last
//! sample held (the conditional mean of a road whose height is integrated white noise, ISO 8608
//! with waviness 2). Between the samples the window has the true road, not the line between
//! them: the samples of earlier steps, taken at other offsets as the car moves (v dt is not a
//! multiple of the spacing), give a controller that keeps them the road far finer than one
//! step's samples do; the noise is the current step's alone.
//! The optimiser (SciPy's L-BFGS-B, in Python) sees only the window's return and gradient; the
//! plant advances by the first action.

use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::{Rng, SeedableRng};

use super::adjoint::{Episode, ForwardResult};
use super::sensors::normal_pair;
use super::spec::EnvConfig;
use crate::error::{Error, Result};
use crate::random::{next_u64, rng_from_seed};
use crate::vehicle::ModelVisitor;

/// The preview noise's stream, apart from the sensors' and the road's.
const PREVIEW_MPC_STREAM: u64 = 0x7072_6576_5f6d_7063;

/// What the preview MPC sees ahead, and how far it plans.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreviewSight {
    /// How far ahead of the front wheel the road is seen (m); 0: only what the wheels passed.
    pub distance: f64,
    /// Distance between the preview samples (m).
    pub spacing: f64,
    /// Standard deviation of each sample's noise (m), drawn anew at every control step.
    pub noise: f64,
    /// Control steps of the window (fewer near the episode's end).
    pub horizon: usize,
    /// Whether the rear wheels' road between the axles is known (the front wheels drove over
    /// it: a controller with memory knows it); else it is the conditional mean between what is
    /// known, linear from the road under the rear wheel now to the road under the front one.
    pub wheelbase_memory: bool,
}

impl PreviewSight {
    /// The preview of `config` (`preview_distance`, `preview_spacing`, the `preview` noise),
    /// with a window of `horizon` control steps, and the road between the axles remembered.
    pub fn of(config: &EnvConfig, horizon: usize) -> Self {
        Self {
            distance: config.preview.distance,
            spacing: config.preview.spacing,
            noise: config
                .sensors
                .noise
                .iter()
                .find(|(name, _)| name == "preview")
                .map_or(0.0, |(_, std)| *std),
            horizon,
            wheelbase_memory: true,
        }
    }

    fn validate(&self) -> Result<()> {
        crate::error::require_non_negative("preview_distance", self.distance)?;
        crate::error::require_positive("preview_spacing", self.spacing)?;
        crate::error::require_non_negative("preview_noise", self.noise)?;
        if self.horizon == 0 {
            return Err(Error::invalid("horizon", "must be at least 1 control step"));
        }
        Ok(())
    }

    /// The last sample's distance ahead (m): the multiples of the spacing up to the distance.
    fn seen(&self) -> f64 {
        (self.distance / self.spacing + 1e-9).floor() * self.spacing
    }
}

#[derive(Debug)]
struct Receding<const W: usize, const S: usize> {
    /// The true road under the wheels at every stage time of the episode.
    truth: Vec<[f64; W]>,
    /// Advances the plant by one control step on the true road.
    plant: Episode<W, S>,
    /// The window problem from the plant's state on the road as seen.
    window: Episode<W, S>,
    steps: usize,
    step: usize,
    sight: PreviewSight,
    /// Distance (m) of each wheel behind the front axle on its track.
    lag: [f64; W],
    /// Each wheel's track (0: the only or the left one, 1: the right one).
    track: [usize; W],
    rng: SplitMix64,
    result: ForwardResult,
}

impl<const W: usize, const S: usize> Receding<W, S> {
    fn new(config: EnvConfig, seed: u64, sight: PreviewSight) -> Result<Self> {
        sight.validate()?;
        let wheelbase = config.params.wheelbase();
        let axle = config.params.model.shape().wheel_axle;
        let lag = std::array::from_fn(|w| wheelbase * axle[w] as f64);
        let shape = config.params.model.shape();
        let track =
            std::array::from_fn(|w| usize::from(shape.at_corner("", w).ends_with("_right")));
        let episode = Episode::<W, S>::new(config, seed)?;
        let mut this = Self {
            truth: episode.road.clone(),
            steps: episode.steps,
            plant: episode.clone(),
            window: episode,
            step: 0,
            sight,
            lag,
            track,
            rng: SplitMix64::seed_from_u64(next_u64(&mut rng_from_seed(seed ^ PREVIEW_MPC_STREAM))),
            result: ForwardResult::default(),
        };
        this.plant.steps = 1;
        this.see();
        Ok(this)
    }

    /// Stage times per control step (the last one is the next step's first).
    fn per_step(&self) -> usize {
        2 * self.plant.substeps + 1
    }

    /// The true road of wheel `w` at time `t` (s) since the episode began, linear between the
    /// stage times (held at the episode's end).
    fn truth_at(&self, w: usize, t: f64) -> f64 {
        let half = self.plant.dt * 0.5;
        let intervals = 2 * self.plant.substeps;
        let last = self.steps * intervals;
        let g = (t / half).max(0.0);
        let below = (g.floor() as usize).min(last);
        let frac = if below == last { 0.0 } else { g - below as f64 };
        let at = |g: usize| {
            let (k, q) = if g == last {
                (self.steps - 1, intervals)
            } else {
                (g / intervals, g % intervals)
            };
            self.truth[k * self.per_step() + q][w]
        };
        if frac == 0.0 {
            at(below)
        } else {
            at(below) * (1.0 - frac) + at(below + 1) * frac
        }
    }

    /// The window from the current step: its length, its road as seen, its start the plant's.
    fn see(&mut self) {
        let horizon = self.sight.horizon.min(self.steps - self.step);
        let per_step = self.per_step();
        let (substeps, dt) = (self.plant.substeps, self.plant.dt);
        let speed = self.plant.speed;
        let seen = self.sight.seen();
        let samples = (seen / self.sight.spacing).round() as usize;
        // One deviate per sample and track (a pair per draw: the right track's is unused on
        // one track); none under the front wheel.
        let mut noise = vec![[0.0; 2]; samples + 1];
        if self.sight.noise > 0.0 {
            for sample in noise.iter_mut().skip(1) {
                let (left, right) = normal_pair(self.rng.next_u64());
                *sample = [left * self.sight.noise, right * self.sight.noise];
            }
        }
        let now = self.step as f64 * substeps as f64 * dt;
        // The road under each wheel now, and under the front wheel of each wheel's track.
        let current = self.truth[self.step * per_step];
        let front_now: [f64; W] = std::array::from_fn(|w| {
            let front = (0..W).find(|&f| self.lag[f] == 0.0 && self.track[f] == self.track[w]);
            current[front.unwrap_or(w)]
        });
        let mut road = Vec::with_capacity(horizon * per_step);
        for k in 0..horizon {
            for q in 0..per_step {
                let t = now + ((k * 2 * substeps + q) as f64) * dt * 0.5;
                let truth = self.truth[(self.step + k) * per_step + q];
                road.push(std::array::from_fn(|w| {
                    // How far ahead of the front wheel's current position wheel w is at t.
                    let ahead = speed * (t - now) - self.lag[w];
                    if ahead <= 0.0 {
                        if self.sight.wheelbase_memory || self.lag[w] == 0.0 {
                            return truth[w];
                        }
                        // Not remembered: the conditional mean between what is known, the
                        // road under this wheel now and under its track's front wheel now.
                        let along = (ahead + self.lag[w]) / self.lag[w];
                        return current[w] + along * (front_now[w] - current[w]);
                    }
                    let track = self.track[w];
                    if ahead <= seen {
                        let x = ahead / self.sight.spacing;
                        let i = (x.floor() as usize).min(samples.saturating_sub(1));
                        let f = x - i as f64;
                        let n = if samples == 0 {
                            0.0
                        } else {
                            noise[i][track] * (1.0 - f) + noise[(i + 1).min(samples)][track] * f
                        };
                        truth[w] + n
                    } else {
                        // Held at the last sample: the wheel's road where it is `seen` ahead.
                        let when = now + (seen + self.lag[w]) / speed;
                        self.truth_at(w, when) + noise[samples][track]
                    }
                }));
            }
        }
        self.window.road = road;
        self.window.steps = horizon;
        self.window.initial = self.plant.initial;
    }

    /// Advance the plant by `action` (one per damper), and see the next window.
    fn advance(&mut self, action: &[f64]) -> Result<f64> {
        if self.step >= self.steps || self.result.terminated {
            return Err(Error::invalid("action", "the episode has ended"));
        }
        let per_step = self.per_step();
        self.plant.road = self.truth[self.step * per_step..(self.step + 1) * per_step].to_vec();
        self.plant.check_actions(action)?;
        let r = self.plant.forward(action, false);
        self.plant.initial = self.plant.end;
        let reward = r.episode_return;
        self.result.episode_return += reward;
        self.result.rewards.push(reward);
        self.result.terminated |= r.terminated;
        self.step += 1;
        if self.step < self.steps {
            self.see();
        }
        Ok(reward)
    }
}

/// The per-model operations of a [`PreviewMpc`].
trait RecedingModel: Send + Sync + std::fmt::Debug {
    fn steps(&self) -> usize;
    fn step(&self) -> usize;
    fn n_dampers(&self) -> usize;
    fn window_steps(&self) -> usize;
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>);
    fn window_return_and_gradient(&mut self, actions: &[f64], gradient: &mut [f64]) -> Result<f64>;
    fn advance(&mut self, action: &[f64]) -> Result<f64>;
    fn result(&self) -> &ForwardResult;
}

impl<const W: usize, const S: usize> RecedingModel for Receding<W, S> {
    fn steps(&self) -> usize {
        self.steps
    }
    fn step(&self) -> usize {
        self.step
    }
    fn n_dampers(&self) -> usize {
        W
    }
    fn window_steps(&self) -> usize {
        self.window.steps
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        if self.window.normalize_actions {
            (vec![-1.0; W], vec![1.0; W])
        } else {
            (
                self.window.damper.c_min.to_vec(),
                self.window.damper.c_max.to_vec(),
            )
        }
    }
    fn window_return_and_gradient(&mut self, actions: &[f64], gradient: &mut [f64]) -> Result<f64> {
        if self.step >= self.steps {
            return Err(Error::invalid("actions", "the episode has ended"));
        }
        self.window.check_actions(actions)?;
        if gradient.len() != actions.len() {
            return Err(Error::invalid(
                "gradient",
                "must hold as many values as the actions",
            ));
        }
        Ok(self
            .window
            .return_and_gradient(actions, gradient)
            .episode_return)
    }
    fn advance(&mut self, action: &[f64]) -> Result<f64> {
        Receding::advance(self, action)
    }
    fn result(&self) -> &ForwardResult {
        &self.result
    }
}

/// One episode under a receding-horizon controller with road preview (the benchmark's
/// `preview_mpc`): the plant is the episode itself (the engine's arithmetic in f64, as
/// [`super::ClairvoyantEpisode`]); at each control step the caller optimises the window's
/// damping ([`Self::window_return_and_gradient`]) and applies its first action
/// ([`Self::advance`]). See the module documentation for what the window sees.
#[derive(Debug)]
pub struct PreviewMpc {
    model: Box<dyn RecedingModel>,
}

impl PreviewMpc {
    /// The episode `config` drives on after `reset(seed)`, seen with the configuration's preview
    /// ([`PreviewSight::of`]) over windows of `horizon` control steps; `wheelbase_memory`: see
    /// [`PreviewSight`].
    pub fn new(
        config: EnvConfig,
        seed: u64,
        horizon: usize,
        wheelbase_memory: bool,
    ) -> Result<Self> {
        let sight = PreviewSight {
            wheelbase_memory,
            ..PreviewSight::of(&config, horizon)
        };
        struct Build {
            config: EnvConfig,
            seed: u64,
            sight: PreviewSight,
        }
        impl ModelVisitor for Build {
            type Output = Result<Box<dyn RecedingModel>>;
            fn visit<const W: usize, const S: usize>(self) -> Self::Output {
                Ok(Box::new(Receding::<W, S>::new(
                    self.config,
                    self.seed,
                    self.sight,
                )?))
            }
        }
        if config.options.mr().is_some() {
            return Err(Error::invalid(
                "damper_model",
                "the preview MPC differentiates the linear and asymmetric dampers only, not the MR damper's hysteresis",
            ));
        }
        let model = config.params.model;
        Ok(Self {
            model: model.dispatch(Build {
                config,
                seed,
                sight,
            })?,
        })
    }

    /// Control steps of the episode.
    pub fn steps(&self) -> usize {
        self.model.steps()
    }

    /// Control steps applied so far.
    pub fn step(&self) -> usize {
        self.model.step()
    }

    /// Dampers (actions per control step).
    pub fn n_dampers(&self) -> usize {
        self.model.n_dampers()
    }

    /// Control steps of the current window.
    pub fn window_steps(&self) -> usize {
        self.model.window_steps()
    }

    /// Lowest and highest action per damper.
    pub fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.model.action_bounds()
    }

    /// The window's return under `actions` (`window_steps x dampers`) and its gradient, written
    /// into `gradient`.
    pub fn window_return_and_gradient(
        &mut self,
        actions: &[f64],
        gradient: &mut [f64],
    ) -> Result<f64> {
        self.model.window_return_and_gradient(actions, gradient)
    }

    /// Apply `action` (one per damper) to the plant for one control step; its reward.
    pub fn advance(&mut self, action: &[f64]) -> Result<f64> {
        self.model.advance(action)
    }

    /// The return and the rewards of the steps applied so far.
    pub fn result(&self) -> &ForwardResult {
        self.model.result()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::ClairvoyantEpisode;
    use crate::env::spec::AutoresetMode;
    use crate::keywords::{EnvKind, Value};
    use crate::vehicle::ModelKind;

    fn config(model: ModelKind, extra: &[(&str, Value)]) -> EnvConfig {
        let mut kw: Vec<(String, Value)> = vec![
            ("road_class".into(), Value::Str("D".into())),
            ("episode_duration".into(), Value::Float(0.3)),
        ];
        kw.extend(extra.iter().map(|(k, v)| (k.to_string(), v.clone())));
        EnvConfig::from_keywords(model, EnvKind::Single, kw, AutoresetMode::Disabled)
            .unwrap()
            .config
    }

    /// The plant stepped action by action scores the clairvoyant episode's return bit for bit,
    /// and a window that sees the whole rest of the road sees the true road.
    #[test]
    fn the_plant_is_the_episode_and_a_long_preview_sees_the_truth() {
        for model in [ModelKind::Quarter, ModelKind::Half, ModelKind::Full] {
            let config = config(model, &[("preview_distance", Value::Float(20.0))]);
            let mut episode = ClairvoyantEpisode::new(config.clone(), 5).unwrap();
            let mut receding = PreviewMpc::new(config, 5, 1000, true).unwrap();
            let (lo, hi) = episode.bounds();
            let actions: Vec<f64> = (0..lo.len())
                .map(|i| {
                    (lo[i] + (hi[i] - lo[i]) * (0.5 + 0.4 * (i as f64 * 0.7).sin())) as f32 as f64
                })
                .collect();
            let w = receding.n_dampers();
            for step in actions.chunks(w) {
                receding.advance(step).unwrap();
            }
            let truth = episode.forward(&actions).unwrap();
            assert_eq!(
                receding.result().episode_return,
                truth.episode_return,
                "{model:?}"
            );
            assert_eq!(receding.result().rewards, truth.rewards);
            assert!(receding.advance(&actions[..w]).is_err());
        }
    }

    /// The half car's window: the true road with a preview beyond the window's end; with a short
    /// one, the true road behind the front wheel and up to the preview, the last sample held
    /// beyond; noise only ahead of the front wheel, of the requested size.
    #[test]
    fn the_window_sees_the_road_as_a_preview_sensor_does() {
        let long = config(ModelKind::Half, &[("preview_distance", Value::Float(20.0))]);
        let sight = PreviewSight::of(&long, 20);
        let mut mpc = Receding::<2, 8>::new(long, 9, sight).unwrap();
        mpc.advance(&[1000.0, 1000.0]).unwrap();
        let per = mpc.per_step();
        assert_eq!(mpc.window.road, mpc.truth[per..21 * per].to_vec());
        let short = config(ModelKind::Half, &[("preview_distance", Value::Float(1.0))]);
        let sight = PreviewSight::of(&short, 30);
        let mut mpc = Receding::<2, 8>::new(short, 9, sight).unwrap();
        mpc.advance(&[1000.0, 1000.0]).unwrap();
        let (dt, speed) = (mpc.plant.dt * 0.5, mpc.plant.speed);
        let lag = mpc.lag[1];
        let held_front = mpc.truth_at(0, dt * 2.0 * mpc.plant.substeps as f64 + 1.0 / speed);
        for (i, (seen, truth)) in mpc.window.road.iter().zip(&mpc.truth[per..]).enumerate() {
            let k = i / per;
            let t = (k * 2 * mpc.plant.substeps + i % per) as f64 * dt;
            let front = if speed * t <= 1.0 {
                truth[0]
            } else {
                held_front
            };
            assert!((seen[0] - front).abs() < 1e-12, "front at {i}");
            // The rear's road over the wheelbase behind the front wheel is the true one.
            if speed * t <= lag {
                assert_eq!(seen[1], truth[1], "rear at {i}");
            }
        }
        let noisy = config(
            ModelKind::Half,
            &[
                ("preview_distance", Value::Float(2.0)),
                ("preview_noise", Value::Float(0.005)),
            ],
        );
        let sight = PreviewSight::of(&noisy, 1);
        assert_eq!(sight.noise, 0.005);
        let mut mpc = Receding::<2, 8>::new(noisy, 9, sight).unwrap();
        // The front wheel's road at the window's start is exact; the noise is in the samples.
        let mut squares = (0.0, 0usize);
        for _ in 0..20 {
            assert_eq!(
                mpc.window.road[0][0],
                mpc.truth[mpc.step * mpc.per_step()][0]
            );
            mpc.advance(&[1000.0, 1000.0]).unwrap();
        }
        let sight = PreviewSight {
            horizon: 25,
            ..sight
        };
        mpc.sight = sight;
        mpc.see();
        let per = mpc.per_step();
        for (i, (seen, truth)) in mpc
            .window
            .road
            .iter()
            .zip(&mpc.truth[mpc.step * per..])
            .enumerate()
        {
            let t = ((i / per) * 2 * mpc.plant.substeps + i % per) as f64 * mpc.plant.dt * 0.5;
            // At the sample points exactly one deviate each.
            let x = speed * t / 0.25;
            if (x - x.round()).abs() < 1e-9 && x.round() >= 1.0 && speed * t <= 2.0 {
                squares.0 += (seen[0] - truth[0]).powi(2);
                squares.1 += 1;
            }
        }
        assert!(squares.1 >= 3, "{squares:?}");
        let std = (squares.0 / squares.1 as f64).sqrt();
        assert!(std > 0.001 && std < 0.012, "{std}");
    }

    /// Without the wheelbase's memory and without preview the window knows the roads under
    /// the wheels now and nothing else: the rear's the straight line to the front's, reached
    /// when the rear gets there, then held with the front's; no future height enters.
    #[test]
    fn without_memory_the_rear_sees_the_line_to_the_front_wheel_and_nothing_ahead() {
        let plain = config(ModelKind::Half, &[]);
        let sight = PreviewSight {
            wheelbase_memory: false,
            ..PreviewSight::of(&plain, 40)
        };
        let mut mpc = Receding::<2, 8>::new(plain, 9, sight).unwrap();
        for _ in 0..3 {
            mpc.advance(&[1000.0, 1000.0]).unwrap();
        }
        let per = mpc.per_step();
        let now = mpc.truth[mpc.step * per];
        let (half, speed, lag) = (mpc.plant.dt * 0.5, mpc.plant.speed, mpc.lag[1]);
        for (i, seen) in mpc.window.road.iter().enumerate() {
            let t = ((i / per) * 2 * mpc.plant.substeps + i % per) as f64 * half;
            assert_eq!(seen[0], now[0], "the front is held at {i}");
            let expected = if speed * t <= lag {
                now[1] + speed * t / lag * (now[0] - now[1])
            } else {
                now[0]
            };
            assert!(
                (seen[1] - expected).abs() < 1e-15,
                "rear at {i}: {} vs {expected}",
                seen[1]
            );
        }
        assert!(mpc.window.road.len() > 20 * per && lag / speed < 0.2);
    }
}
