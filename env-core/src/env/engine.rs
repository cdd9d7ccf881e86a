//! The engine API: a batch of N sub-environments of one model, stepped in chunks of [`LANES`]
//! over the worker threads, and [`new_engine`], the engine of a configuration's model.

use super::buffers::{RowWidths, StepBuffers};
use super::chunk::{Chunk, ChunkIo, Trace};
use super::parallel::{SpinPool, run_parts, with_scratch};
use super::shared::{ForceAction, Shared};
use super::slot::Slot;
use super::spec::{ActionMode, AutoresetMode, EnvConfig, RoadChoice};
use super::{L, LANES};
use crate::error::{Error, Result};
use crate::metrics::{Accumulator, MetricConstants, WkFilter};
use crate::random::rng_from_seed;
use crate::real::Real;
use crate::road::{RoadGenerator, WheelTracks};
use crate::vehicle::{Damper, ModelVisitor, MrState, Vehicle};

/// Seeds for a reset.
#[derive(Clone, Copy, Debug)]
pub enum Seeds<'a> {
    /// Continue every generator's stream.
    Continue,
    /// Sub-environment i is seeded `base + i`.
    Base(u64),
    /// One seed per sub-environment.
    PerEnv(&'a [u64]),
}

/// The engine of one model (W wheels, state length S).
#[derive(Debug)]
pub struct Engine<const W: usize, const S: usize> {
    pub(super) shared: Shared<W, S>,
    pub(super) chunks: Vec<Chunk<W, S>>,
    pub(super) n_envs: usize,
    pub(super) pool: Option<SpinPool>,
    pub(super) num_threads: usize,
}

impl<const W: usize, const S: usize> Engine<W, S> {
    /// Build `n_envs` sub-environments stepped over `num_threads` threads; generators that are
    /// never seeded start from `entropy` + i.
    pub fn new(config: EnvConfig, n_envs: usize, num_threads: usize, entropy: u64) -> Result<Self> {
        config.validate()?;
        if n_envs == 0 || n_envs > 1 << 24 {
            return Err(Error::invalid(
                "num_envs",
                format!("must be between 1 and 16777216, got {n_envs}"),
            ));
        }
        if num_threads == 0 || num_threads > 1024 {
            return Err(Error::invalid(
                "num_threads",
                format!("must be between 1 and 1024, got {num_threads}"),
            ));
        }
        let car = Vehicle::<W, S>::new(&config.params, config.options)?;
        let physics_dt = config.physics_dt();
        car.check_step("physics_dt", physics_dt)?;
        config.param_ranges.check(&car, physics_dt)?;
        // The commands' range: the coefficients, or the MR damper's voltage.
        let damper = Damper::<W>::new(
            std::array::from_fn(|w| car.command_range(w).0),
            std::array::from_fn(|w| car.command_range(w).1),
            config.damper_tau,
            physics_dt,
        )?;
        let generator = RoadGenerator::new(&config.road_spec())?;
        generator.check_length(config.road_length(config.speed_range.1), "episode_duration")?;
        let reference_gd_n0 = match &config.road {
            RoadChoice::Iso { psd, .. } => psd.gd_n0,
            _ => 0.0,
        };
        let metrics = MetricConstants {
            dt: physics_dt,
            wk: WkFilter::new(physics_dt),
        };
        let travel = config.options.travel_limit;
        let sensing = super::sensors::Sensing::new(&config.sensors, &config.observation_layout())?;
        let force_action = match config.action_mode {
            ActionMode::Damping => None,
            ActionMode::Force { scale } => {
                let layout = config.observation_layout();
                let shape = config.params.model.shape();
                Some(ForceAction {
                    scale,
                    c_min: std::array::from_fn(|w| config.params.axle_of_wheel(w).c_min),
                    c_max: std::array::from_fn(|w| config.params.axle_of_wheel(w).c_max),
                    reference: std::array::from_fn(|w| {
                        let axle = config.params.axle_of_wheel(w);
                        axle.c_sky.clamp(axle.c_min, axle.c_max)
                    }),
                    stroke_velocity_index: std::array::from_fn(|w| {
                        layout
                            .index_of(&shape.at_corner("stroke_velocity", w))
                            .expect("every observation holds the stroke velocities")
                    }),
                })
            }
        };
        let shared = Shared {
            sensing,
            force_action,
            wheelbase: config.params.wheelbase(),
            wheels: WheelTracks::of(&config.params),
            physics_dt,
            obs_dim: config.obs_dim(),
            n_info: config.info_names().len(),
            weights: config.reward_weights.as_array(),
            inv_travel_sq: if travel.is_finite() {
                1.0 / (travel * travel)
            } else {
                0.0
            },
            car,
            damper,
            generator,
            reference_gd_n0,
            metrics,
            config,
        };
        let n_chunks = n_envs.div_ceil(LANES);
        let chunks = (0..n_chunks)
            .map(|c| {
                let active = (n_envs - c * LANES).min(LANES);
                let slots = (0..active)
                    .map(|lane| {
                        let rng = rng_from_seed(entropy.wrapping_add((c * LANES + lane) as u64));
                        Slot::new(rng, shared.config.speed_range.0, shared.reference_gd_n0)
                    })
                    .collect();
                Chunk {
                    trace: None,
                    noise: Vec::new(),
                    state: [L::splat(0.0); S],
                    coefficient: std::array::from_fn(|w| L::splat(shared.damper.c_min[w])),
                    observed_stroke_velocity: [L::splat(0.0); W],
                    mr: MrState::at_rest(&[L::splat(0.0); W]),
                    vehicle: shared.car.lane_constants(),
                    accumulator: Accumulator::new(),
                    slots,
                }
            })
            .collect();
        // The calling thread works too, so the pool holds the other num_threads - 1.
        let pool = if num_threads > 1 {
            Some(SpinPool::new(num_threads - 1).map_err(|e| {
                Error::invalid(
                    "num_threads",
                    format!("cannot start the worker threads: {e}"),
                )
            })?)
        } else {
            None
        };
        Ok(Self {
            shared,
            chunks,
            n_envs,
            pool,
            num_threads,
        })
    }

    /// Whether every sub-environment has been reset at least once.
    pub fn all_started(&self) -> bool {
        self.chunks
            .iter()
            .all(|c| c.slots.iter().all(|s| s.started))
    }
}

/// A batch of sub-environments of any model: what the bindings, the benchmarks and the tests
/// drive. [`new_engine`] builds the one of a configuration's model.
pub trait EnvEngine: Send + Sync + std::fmt::Debug {
    /// The configuration.
    fn config(&self) -> &EnvConfig;
    /// Number of sub-environments.
    fn n_envs(&self) -> usize;
    /// Worker threads.
    fn num_threads(&self) -> usize;
    /// Record sub-environment `index` at every physics step from now on (`None` to stop);
    /// read the record with [`EnvEngine::take_trace`]. Recording costs a little per step.
    fn set_trace(&mut self, index: Option<usize>) -> Result<()>;
    /// The rows recorded since the last call (see [`EnvEngine::set_trace`]), row-major with
    /// `TRACE_FIELDS.len() + W * TRACE_WHEEL_FIELDS.len()` columns.
    fn take_trace(&mut self) -> Vec<f64>;
    /// Road heights (m) of sub-environment `i`'s current episode at `offsets` (m) from its
    /// front wheel's position now (positive ahead of it, negative behind), and the distance (m)
    /// the front wheel has travelled since the episode began.
    fn road_around(&self, i: usize, offsets: &[f64]) -> (Vec<f64>, f64);
    /// Time (s) since sub-environment `i`'s episode began, and its speed (m/s).
    fn motion(&self, i: usize) -> (f64, f64);
    /// Physical state of sub-environment `i`.
    fn state(&self, i: usize) -> Vec<f64>;
    /// The vehicle parameters drawn for sub-environment `i`'s current episode, in the order of
    /// `config().param_ranges.info_names()` (empty without `param_ranges`, or before its first
    /// reset).
    fn parameter_draws(&self, i: usize) -> &[f64];
    /// Reset the sub-environments selected by `mask` (all if `None`) and write their first
    /// observations into the matching rows of `obs` (N x obs_dim).
    fn reset(&mut self, seeds: Seeds<'_>, mask: Option<&[bool]>, obs: &mut [f32]) -> Result<()>;
    /// Check actions without changing anything: N x n_dampers finite values.
    fn check_actions(&self, actions: &[f32]) -> Result<()>;
    /// Advance every sub-environment by one control step under `actions` (N x n_dampers).
    /// Invalid actions are rejected before anything changes.
    fn step(&mut self, actions: &[f32], out: StepBuffers<'_>) -> Result<()>;
    /// Everything that evolves (generators, states, dampers, episode accumulators), as bytes.
    fn save_state(&mut self) -> Vec<u8>;
    /// Restore [`EnvEngine::save_state`] output of an engine with the same configuration and
    /// size. On error nothing changes.
    fn load_state(&mut self, bytes: &[u8]) -> Result<()>;
    /// Floating-point operations per sub-environment and physics substep, phase by phase (the
    /// compute bound of the throughput report; see [`super::roofline`]).
    fn operation_counts(&self) -> Vec<super::roofline::PhaseCount>;
}

/// An engine of any model.
pub type AnyEngine = Box<dyn EnvEngine>;

/// The engine of `config`'s model: `n_envs` sub-environments stepped over `num_threads`
/// threads; generators that are never seeded start from `entropy` + i.
pub fn new_engine(
    config: EnvConfig,
    n_envs: usize,
    num_threads: usize,
    entropy: u64,
) -> Result<AnyEngine> {
    struct Build {
        config: EnvConfig,
        n_envs: usize,
        num_threads: usize,
        entropy: u64,
    }
    impl ModelVisitor for Build {
        type Output = Result<AnyEngine>;
        fn visit<const W: usize, const S: usize>(self) -> Self::Output {
            let engine =
                Engine::<W, S>::new(self.config, self.n_envs, self.num_threads, self.entropy)?;
            Ok(Box::new(engine))
        }
    }
    let model = config.params.model;
    model.dispatch(Build {
        config,
        n_envs,
        num_threads,
        entropy,
    })
}

impl<const W: usize, const S: usize> EnvEngine for Engine<W, S> {
    fn n_envs(&self) -> usize {
        self.n_envs
    }
    fn operation_counts(&self) -> Vec<super::roofline::PhaseCount> {
        self.shared.operation_counts()
    }
    fn config(&self) -> &EnvConfig {
        &self.shared.config
    }
    fn num_threads(&self) -> usize {
        self.num_threads
    }

    fn set_trace(&mut self, index: Option<usize>) -> Result<()> {
        if let Some(i) = index
            && i >= self.n_envs
        {
            return Err(Error::invalid(
                "index",
                format!("must be < num_envs ({}), got {i}", self.n_envs),
            ));
        }
        for chunk in &mut self.chunks {
            chunk.trace = None;
        }
        if let Some(i) = index {
            self.chunks[i / LANES].trace = Some(Trace {
                lane: i % LANES,
                rows: Vec::new(),
            });
        }
        Ok(())
    }

    fn take_trace(&mut self) -> Vec<f64> {
        self.chunks
            .iter_mut()
            .filter_map(|c| c.trace.as_mut())
            .map(|t| std::mem::take(&mut t.rows))
            .next()
            .unwrap_or_default()
    }

    fn road_around(&self, i: usize, offsets: &[f64]) -> (Vec<f64>, f64) {
        let slot = &self.chunks[i / LANES].slots[i % LANES];
        let travelled = slot.travelled(self.shared.physics_dt);
        let front = slot.front_start + travelled;
        // The first (left, or only) track.
        let heights = offsets
            .iter()
            .map(|d| slot.road.height_at(0, front + d))
            .collect();
        (heights, travelled)
    }

    fn motion(&self, i: usize) -> (f64, f64) {
        let slot = &self.chunks[i / LANES].slots[i % LANES];
        (
            slot.physics_steps as f64 * self.shared.physics_dt,
            slot.speed,
        )
    }

    fn state(&self, i: usize) -> Vec<f64> {
        let chunk = &self.chunks[i / LANES];
        (0..S).map(|k| chunk.state[k].lane(i % LANES)).collect()
    }

    fn parameter_draws(&self, i: usize) -> &[f64] {
        &self.chunks[i / LANES].slots[i % LANES].parameter_draws
    }

    fn reset(&mut self, seeds: Seeds<'_>, mask: Option<&[bool]>, obs: &mut [f32]) -> Result<()> {
        let n = self.n_envs;
        if let Seeds::PerEnv(s) = seeds
            && s.len() != n
        {
            return Err(Error::invalid(
                "seed",
                format!("needs one seed per sub-environment ({n}), got {}", s.len()),
            ));
        }
        if let Some(m) = mask
            && m.len() != n
        {
            return Err(Error::invalid(
                "reset_mask",
                format!("must have {n} entries, got {}", m.len()),
            ));
        }
        if obs.len() != n * self.shared.obs_dim {
            return Err(Error::invalid("obs", "buffer has the wrong size"));
        }
        let Self {
            shared,
            chunks,
            pool,
            num_threads,
            ..
        } = self;
        let shared = &*shared;
        let obs_dim = shared.obs_dim;
        let per = chunks.len().div_ceil(*num_threads);
        let parts = chunks
            .chunks_mut(per)
            .zip(obs.chunks_mut(per * LANES * obs_dim))
            .enumerate();
        run_parts(pool.as_ref(), parts, |(part, (chunks, obs))| {
            with_scratch(|scratch| {
                for (c, (chunk, obs)) in chunks
                    .iter_mut()
                    .zip(obs.chunks_mut(LANES * obs_dim))
                    .enumerate()
                {
                    let first = (part * per + c) * LANES;
                    let mut reset = [false; LANES];
                    for lane in 0..chunk.slots.len() {
                        let i = first + lane;
                        if mask.is_some_and(|m| !m[i]) {
                            continue;
                        }
                        let seed = match seeds {
                            Seeds::Continue => None,
                            Seeds::Base(b) => Some(b.wrapping_add(i as u64)),
                            Seeds::PerEnv(s) => Some(s[i]),
                        };
                        chunk.reset_lane(shared, lane, seed, scratch);
                        reset[lane] = true;
                    }
                    chunk.write_fresh_observations(shared, &reset, obs);
                }
            })
        });
        Ok(())
    }

    fn check_actions(&self, actions: &[f32]) -> Result<()> {
        let expected = self.n_envs * W;
        if actions.len() != expected {
            return Err(Error::invalid(
                "action",
                format!(
                    "must hold {} x {W} values, got {}",
                    self.n_envs,
                    actions.len()
                ),
            ));
        }
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return Err(Error::invalid(
                "action",
                format!(
                    "must be finite, got {} for sub-environment {} damper {}",
                    actions[k],
                    k / W,
                    k % W
                ),
            ));
        }
        if !self.all_started() {
            return Err(Error::invalid("action", "step() called before reset()"));
        }
        if self.shared.config.autoreset == AutoresetMode::Disabled
            && self.chunks.iter().any(|c| c.slots.iter().any(|s| s.ended))
        {
            return Err(Error::invalid(
                "action",
                "the episode has ended; call reset() before step()",
            ));
        }
        Ok(())
    }

    fn step(&mut self, actions: &[f32], out: StepBuffers<'_>) -> Result<()> {
        self.check_actions(actions)?;
        let widths = RowWidths {
            obs: self.shared.obs_dim,
            info: self.shared.n_info,
        };
        if out.envs(widths) != Some(self.n_envs) {
            return Err(Error::invalid(
                "buffers",
                "step buffers have the wrong sizes",
            ));
        }
        let Self {
            shared,
            chunks,
            pool,
            num_threads,
            ..
        } = self;
        let shared = &*shared;
        // One part of consecutive chunks per thread, each with its actions and its view of the
        // buffers; within a part, one view per chunk.
        let per = chunks.len().div_ceil(*num_threads);
        let parts = chunks
            .chunks_mut(per)
            .zip(actions.chunks(per * LANES * W))
            .zip(out.views(per * LANES, widths));
        run_parts(pool.as_ref(), parts, |((chunks, actions), out)| {
            with_scratch(|scratch| {
                let views = actions.chunks(LANES * W).zip(out.views(LANES, widths));
                for (chunk, (actions, out)) in chunks.iter_mut().zip(views) {
                    chunk.step(shared, ChunkIo { actions, out }, scratch);
                }
            })
        });
        Ok(())
    }

    fn save_state(&mut self) -> Vec<u8> {
        self.snapshot()
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<()> {
        self.restore(bytes)
    }
}
