//! A chunk of [`LANES`] sub-environments in structure-of-arrays form, and its control step:
//! the SIMD kernel (the equations of motion, the damper, the reward and the metrics of the
//! whole chunk in one vectorisable pass, compiled for AVX-512, AVX2 and the baseline).

mod road_sampling;

use road_sampling::{put_road_buffer, take_road_buffer};

use super::buffers::StepBuffers;
use super::layout::ObservationMode;
use super::sensors;
use super::shared::Shared;
use super::slot::Slot;
use super::spec::{AutoresetMode, NON_FINITE_PENALTY, RewardWeights};
use super::{L, LANES};
use crate::integrate::{StageTime, rk4_advance};
use crate::metrics::Accumulator;
use crate::real::Real;
use crate::road::SynthScratch;
use crate::vehicle::{LaneConstants, MrField, MrState, Outputs, Vehicle};
use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::SeedableRng;

#[derive(Clone, Debug)]
pub(super) struct Chunk<const W: usize, const S: usize> {
    pub(super) state: [L; S],
    /// The damping command in effect after the lag, per damper: the coefficient (N*s/m), or
    /// the MR damper's voltage (V).
    pub(super) coefficient: [L; W],
    /// Each damper's stroke velocity (m/s) in the lane's last observation, as the agent saw it
    /// (what `action_mode="force"` divides by; unused in the damping mode).
    pub(super) observed_stroke_velocity: [L; W],
    /// The MR damper's hysteretic state (unused by the other dampers).
    pub(super) mr: MrState<L, W>,
    /// Each lane's vehicle: the configuration's, or with `param_ranges` the one drawn for the
    /// lane's episode.
    pub(super) vehicle: LaneConstants<L, W>,
    pub(super) accumulator: Accumulator<L, W>,
    pub(super) slots: Vec<Slot>,
    /// A lane whose every substep is recorded, and its record.
    pub(super) trace: Option<Trace>,
    /// The sensors' noise of the control step, the j-th noisy entry's of lane `lane` at
    /// `j * LANES + lane` (see [`sensors::draw_noise`]).
    pub(super) noise: Vec<f64>,
}

/// The record of one sub-environment at every physics step (see [`Engine::set_trace`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// The lane recorded.
    pub(super) lane: usize,
    /// One row per physics step, [`TRACE_FIELDS`] columns (per-wheel columns front first).
    pub rows: Vec<f64>,
}

/// Columns of a trace row: time (s), then, at the start of each physics step, heave (m), pitch
/// (rad), heave acceleration (m/s^2), pitch acceleration (rad/s^2), and per wheel the wheel
/// acceleration (m/s^2), body acceleration at the mount (m/s^2), stroke (m), stroke velocity
/// (m/s), damping coefficient held (N*s/m; the MR damper's viscous coefficient c0 c1 / (c0 + c1)),
/// dynamic tyre force (N) and road height (m).
pub const TRACE_FIELDS: [&str; 5] = ["t", "heave", "pitch", "heave_acc", "pitch_acc"];
/// Per-wheel columns of a trace row.
pub const TRACE_WHEEL_FIELDS: [&str; 7] = [
    "wheel_acc",
    "body_acc",
    "deflection",
    "stroke_velocity",
    "damping",
    "tire_force",
    "road",
];

/// A chunk's slice of the step's actions and its view of the step's buffers.
pub(super) struct ChunkIo<'a> {
    /// Actions, `LANES` x W (fewer rows for a partial chunk).
    pub(super) actions: &'a [f32],
    /// Where the results go.
    pub(super) out: StepBuffers<'a>,
}

impl<const W: usize, const S: usize> Chunk<W, S> {
    /// Start a new episode in `lane`.
    pub(super) fn reset_lane(
        &mut self,
        shared: &Shared<W, S>,
        lane: usize,
        seed: Option<u64>,
        scratch: &mut SynthScratch,
    ) {
        let slot = &mut self.slots[lane];
        slot.begin_episode(shared, seed, scratch);
        let road: [f64; W] = slot.road.under_wheels(slot.front_start, &shared.wheels);
        let drawn = shared.drawn_vehicle(&slot.parameter_draws);
        let car = drawn.as_ref().unwrap_or(&shared.car);
        self.vehicle.set_lane(lane, car);
        let rest = car.equilibrium_on(&road);
        for k in 0..S {
            self.state[k].set_lane(lane, rest[k]);
        }
        let at_rest = car.kinematics(&rest);
        for w in 0..W {
            self.coefficient[w].set_lane(lane, shared.damper.c_min[w]);
            self.mr.hysteresis[w].set_lane(lane, 0.0);
            self.mr.internal_displacement[w].set_lane(lane, at_rest.stroke[w]);
        }
        self.accumulator.clear_lane(lane);
    }

    /// The MR damper's force terms at the chunk's current state under the voltages `voltage`
    /// (V): its viscous coefficient (N*s/m) and held force (N) per damper.
    #[inline(always)]
    fn mr_terms(&self, shared: &Shared<W, S>, voltage: &[L; W]) -> ([L; W], [L; W]) {
        let mr = shared.car.options.mr().expect("an MR damper");
        let mut viscous = [L::splat(0.0); W];
        let mut held = [L::splat(0.0); W];
        for w in 0..W {
            let stroke = Vehicle::wheel_kinematics_of(&self.vehicle, &self.state, w).stroke;
            (viscous[w], held[w]) = mr.force_terms(
                &mr.field(voltage[w]),
                self.mr.hysteresis[w],
                self.mr.internal_displacement[w],
                stroke,
            );
        }
        (viscous, held)
    }

    /// Evaluate the equations of motion at the chunk's current state with the damping command
    /// `damping` in effect (coefficients, or the MR damper's voltages) over the road heights
    /// `road` (m).
    #[inline(always)]
    fn evaluate_now<const ASYMMETRIC: bool, const MR: bool>(
        &self,
        shared: &Shared<W, S>,
        damping: &[L; W],
        road: &[L; W],
        out: &mut Outputs<L, W>,
    ) {
        if MR {
            let (viscous, held) = self.mr_terms(shared, damping);
            shared
                .car
                .eval_into_hysteretic(&self.vehicle, &self.state, &viscous, &held, road, out);
        } else {
            shared.car.eval_into_with::<L, ASYMMETRIC>(
                &self.vehicle,
                &self.state,
                damping,
                road,
                out,
            );
        }
    }

    /// Write the observation of `lane` from the evaluation `out` of the chunk's current state
    /// (with the coefficients in effect) over the road heights `road` under the tyres.
    #[inline(always)]
    fn write_observation(
        &self,
        shared: &Shared<W, S>,
        lane: usize,
        out: &Outputs<L, W>,
        road: &[L; W],
        row: &mut [f32],
    ) {
        let kin = &out.kinematics;
        let mut k = 0;
        let mut put = |value: f64| {
            row[k] = value as f32;
            k += 1;
        };
        for w in 0..W {
            put(kin.body_velocity[w].0[lane]);
            put(kin.stroke_velocity[w].0[lane]);
            put(kin.stroke[w].0[lane]);
            put(kin.wheel_velocity[w].0[lane]);
            put(out.body_acc[w].0[lane]);
        }
        for w in 0..W {
            put(shared.damper.normalised(w, self.coefficient[w].0[lane]));
        }
        if shared.config.observation_mode == ObservationMode::Full {
            for value in &self.state {
                put(value.0[lane]);
            }
            for w in 0..W {
                put(kin.wheel_displacement[w].0[lane] - road[w].0[lane]);
            }
        }
        let preview = &shared.config.preview;
        let samples = preview.samples();
        let remembered = preview.memory_samples();
        if samples > 0 || remembered > 0 {
            // The road ahead of the front axle, relative to the road under the front wheel, on
            // each track: what a camera with an inertial reference estimates.
            let slot = &self.slots[lane];
            let front = slot.front_start + slot.travelled(shared.physics_dt);
            let tracks = if Vehicle::<W, S>::HAS_ROLL { 2 } else { 1 };
            // In blocks, walking along the profile instead of locating each sample afresh,
            // written straight into the row (the entries end it).
            let mut block = [0.0f64; 64];
            let mut at = k;
            for track in 0..tracks {
                let under = slot.road.height_at(track, front);
                for first in (1..=samples).step_by(block.len()) {
                    let heights = &mut block[..(samples + 1 - first).min(64)];
                    let x0 = front + first as f64 * preview.spacing;
                    slot.road
                        .walk_track_into(track, x0, preview.spacing, heights);
                    let entries = &mut row[at..at + heights.len()];
                    for (entry, height) in entries.iter_mut().zip(heights.iter()) {
                        *entry = (height - under) as f32;
                    }
                    at += heights.len();
                }
            }
            // The road behind the front axle, as the preview saw it: walked forward from the
            // farthest sample and written nearest first.
            for track in 0..tracks {
                let under = slot.road.height_at(track, front);
                for last in (1..=remembered).step_by(block.len()) {
                    let heights = &mut block[..(remembered + 1 - last).min(64)];
                    let farthest = last + heights.len() - 1;
                    let x0 = front - farthest as f64 * preview.spacing;
                    slot.road
                        .walk_track_into(track, x0, preview.spacing, heights);
                    let entries = &mut row[at..at + heights.len()];
                    for (entry, height) in entries.iter_mut().zip(heights.iter().rev()) {
                        *entry = (height - under) as f32;
                    }
                    at += heights.len();
                }
            }
        }
        if !row.iter().all(|v| v.is_finite()) {
            row.fill(0.0);
        }
    }

    /// Write the observations of the lanes flagged in `lanes` (just reset), evaluating the
    /// chunk's state where the sub-environments now are. `obs` holds the chunk's rows.
    pub(super) fn write_fresh_observations(
        &mut self,
        shared: &Shared<W, S>,
        lanes: &[bool; LANES],
        obs: &mut [f32],
    ) {
        if !lanes.iter().any(|l| *l) {
            return;
        }
        let mut road = [L::splat(0.0); W];
        for (lane, slot) in self.slots.iter().enumerate() {
            let t = slot.physics_steps as f64 * shared.physics_dt;
            let heights: [f64; W] = slot
                .road
                .under_wheels(slot.front_start + slot.speed * t, &shared.wheels);
            for w in 0..W {
                road[w].set_lane(lane, heights[w]);
            }
        }
        let mut out = Outputs::zeroed();
        if shared.car.options.mr().is_some() {
            self.evaluate_now::<false, true>(shared, &self.coefficient, &road, &mut out);
        } else if shared.car.is_asymmetric() {
            self.evaluate_now::<true, false>(shared, &self.coefficient, &road, &mut out);
        } else {
            self.evaluate_now::<false, false>(shared, &self.coefficient, &road, &mut out);
        }
        let obs_dim = shared.obs_dim;
        for lane in 0..self.slots.len() {
            if lanes[lane] {
                let row = &mut obs[lane * obs_dim..(lane + 1) * obs_dim];
                self.write_observation(shared, lane, &out, &road, row);
                self.slots[lane]
                    .sensors
                    .measure_alone(&shared.sensing, row, true);
                self.note_stroke_velocities(shared, lane, row);
            }
        }
    }

    /// Keep the stroke velocities of `lane`'s observation `row` (the force mode divides by them).
    #[inline(always)]
    fn note_stroke_velocities(&mut self, shared: &Shared<W, S>, lane: usize, row: &[f32]) {
        if let Some(force) = &shared.force_action {
            for w in 0..W {
                let v = row[force.stroke_velocity_index[w]] as f64;
                self.observed_stroke_velocity[w].set_lane(lane, v);
            }
        }
    }

    /// Draw the sensors' noise of this control step for every lane that takes a measurement in
    /// it (all but those waiting for their reset), all lanes at once.
    #[inline(always)]
    fn draw_noise(&mut self, shared: &Shared<W, S>) {
        if shared.sensing.noise_words() == 0 {
            return;
        }
        let measured: [bool; LANES] =
            std::array::from_fn(|lane| lane < self.slots.len() && !self.slots[lane].pending_reset);
        let mut generators: [SplitMix64; LANES] = std::array::from_fn(|lane| {
            if measured[lane] {
                self.slots[lane].sensors.generator().clone()
            } else {
                SplitMix64::from_seed([0; 8])
            }
        });
        sensors::draw_noise(&shared.sensing, &mut generators, &mut self.noise);
        for (lane, generator) in generators.into_iter().enumerate() {
            if measured[lane] {
                *self.slots[lane].sensors.generator() = generator;
            }
        }
    }

    /// Write the per-episode values of `lane` into `row`.
    fn write_info(&self, shared: &Shared<W, S>, lane: usize, row: &mut [f64]) {
        let slot = &self.slots[lane];
        let mut values: Vec<f64> = self
            .accumulator
            .summary(lane, &shared.metrics)
            .to_pairs(shared.config.params.model.shape())
            .into_iter()
            .map(|p| p.1)
            .collect();
        for (term, value) in RewardWeights::NAMES.iter().zip(slot.reward_terms) {
            if (*term == "pitch" && !Vehicle::<W, S>::HAS_PITCH)
                || (*term == "roll" && !Vehicle::<W, S>::HAS_ROLL)
            {
                continue;
            }
            values.push(value);
        }
        values.extend([
            slot.episode_return,
            slot.steps as f64,
            slot.speed * 3.6,
            slot.gd_n0,
        ]);
        values.extend(&slot.parameter_draws);
        for (r, v) in row.iter_mut().zip(values) {
            *r = if v.is_finite() { v } else { f64::NAN };
        }
    }

    /// One control step of the whole chunk, compiled for the widest vector unit the processor
    /// has (AVX-512, AVX2, or the baseline). Every variant performs the same IEEE operations in
    /// the same order (no fused multiply-add is ever formed), so they agree bit for bit.
    pub(super) fn step(
        &mut self,
        shared: &Shared<W, S>,
        io: ChunkIo<'_>,
        scratch: &mut SynthScratch,
    ) {
        // The damper model is decided here, once: each variant is its own kernel, with no
        // branch on it inside (see `Vehicle::eval_into_with`).
        if shared.car.options.mr().is_some() {
            self.step_dispatch::<false, true>(shared, io, scratch)
        } else if shared.car.is_asymmetric() {
            self.step_dispatch::<true, false>(shared, io, scratch)
        } else {
            self.step_dispatch::<false, false>(shared, io, scratch)
        }
    }

    #[inline(always)]
    fn step_dispatch<const ASYMMETRIC: bool, const MR: bool>(
        &mut self,
        shared: &Shared<W, S>,
        io: ChunkIo<'_>,
        scratch: &mut SynthScratch,
    ) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512dq")
            {
                // SAFETY: the features were just detected.
                return unsafe { self.step_avx512::<ASYMMETRIC, MR>(shared, io, scratch) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the feature was just detected.
                return unsafe { self.step_avx2::<ASYMMETRIC, MR>(shared, io, scratch) };
            }
        }
        self.step_portable::<ASYMMETRIC, MR>(shared, io, scratch)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2")]
    unsafe fn step_avx512<const ASYMMETRIC: bool, const MR: bool>(
        &mut self,
        shared: &Shared<W, S>,
        io: ChunkIo<'_>,
        scratch: &mut SynthScratch,
    ) {
        self.step_portable::<ASYMMETRIC, MR>(shared, io, scratch)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn step_avx2<const ASYMMETRIC: bool, const MR: bool>(
        &mut self,
        shared: &Shared<W, S>,
        io: ChunkIo<'_>,
        scratch: &mut SynthScratch,
    ) {
        self.step_portable::<ASYMMETRIC, MR>(shared, io, scratch)
    }

    #[inline(always)]
    fn step_portable<const ASYMMETRIC: bool, const MR: bool>(
        &mut self,
        shared: &Shared<W, S>,
        io: ChunkIo<'_>,
        scratch: &mut SynthScratch,
    ) {
        // The road under the wheels lives in this thread's scratch (it stays in cache; the
        // chunks do not carry it).
        // (Taken out and put back rather than borrowed in a closure, so that the step itself
        // stays inlined into the vector-unit-specific callers.)
        let mut road_buffer = take_road_buffer();
        road_buffer.resize((2 * shared.config.substeps + 1) * W, L::splat(0.0));
        self.step_with_road::<ASYMMETRIC, MR>(shared, io, scratch, &mut road_buffer);
        put_road_buffer(road_buffer);
    }

    #[inline(always)]
    fn step_with_road<const ASYMMETRIC: bool, const MR: bool>(
        &mut self,
        shared: &Shared<W, S>,
        io: ChunkIo<'_>,
        scratch: &mut SynthScratch,
        road_buffer: &mut [L],
    ) {
        let ChunkIo {
            actions,
            out:
                StepBuffers {
                    obs,
                    reward,
                    terminated,
                    truncated,
                    info,
                    info_mask,
                    final_obs,
                },
        } = io;
        let config = &shared.config;
        let active = self.slots.len();
        let (obs_dim, n_info) = (shared.obs_dim, shared.n_info);
        let dt = shared.physics_dt;
        let substeps = config.substeps;

        // Commands, clipped to what the damper can do.
        let mut command = [L::splat(0.0); W];
        for lane in 0..active {
            for w in 0..W {
                let a = actions[lane * W + w] as f64;
                let c = if let Some(force) = &shared.force_action {
                    let v = self.observed_stroke_velocity[w].0[lane];
                    shared.car.command_for(force.coefficient(w, a, v), v)
                } else if config.normalize_actions {
                    let (lo, hi) = (shared.damper.c_min[w], shared.damper.c_max[w]);
                    lo + (a + 1.0) * 0.5 * (hi - lo)
                } else {
                    a
                };
                command[w].set_lane(lane, c);
            }
        }
        let command = shared.damper.clip(&command);

        // Road heights under the tyres at every stage time of the control step.
        self.sample_road(shared, road_buffer);
        let road_at = |k: usize| -> &[L; W] {
            road_buffer[k * W..(k + 1) * W]
                .try_into()
                .expect("W lanes per stage")
        };

        // Integrate.
        let zero = L::splat(0.0);
        let mut terms = [zero; 5];
        let mut held = self.coefficient;
        let mut out = Outputs::zeroed();
        // The strokes at the start of the physics step (the MR damper's hysteresis follows
        // them), carried from the end of the one before.
        let mut stroke_start = [zero; W];
        if MR {
            for (w, stroke) in stroke_start.iter_mut().enumerate() {
                *stroke = Vehicle::wheel_kinematics_of(&self.vehicle, &self.state, w).stroke;
            }
        }
        for sub in 0..substeps {
            held = shared.damper.respond(&mut self.coefficient, &command);
            let road0 = *road_at(2 * sub);
            // The MR damper's force over the step: its viscous coefficient in place of the
            // coefficient, and its held force.
            let (mut coefficient, mut mr_held) = (held, [zero; W]);
            let mut fields = [MrField::zero(); W];
            if let (true, Some(mr)) = (MR, shared.car.options.mr()) {
                for w in 0..W {
                    fields[w] = mr.field(held[w]);
                    (coefficient[w], mr_held[w]) = mr.force_terms(
                        &fields[w],
                        self.mr.hysteresis[w],
                        self.mr.internal_displacement[w],
                        stroke_start[w],
                    );
                }
            }
            let k1 = if MR {
                shared.car.eval_into_hysteretic(
                    &self.vehicle,
                    &self.state,
                    &coefficient,
                    &mr_held,
                    &road0,
                    &mut out,
                )
            } else {
                shared.car.eval_into_with::<L, ASYMMETRIC>(
                    &self.vehicle,
                    &self.state,
                    &held,
                    &road0,
                    &mut out,
                )
            };
            let squares = self.accumulator.push(
                &shared.metrics,
                &self.vehicle,
                &out,
                self.state[0],
                Vehicle::<W, S>::pitch_of(&self.state),
                Vehicle::<W, S>::roll_of(&self.state),
            );
            if let Some(trace) = &mut self.trace {
                let lane = trace.lane;
                let t = (self.slots[lane].physics_steps + sub as u64) as f64 * dt;
                trace.rows.extend([
                    t,
                    self.state[0].0[lane],
                    Vehicle::<W, S>::pitch_of(&self.state).0[lane],
                    out.heave_acc.0[lane],
                    out.pitch_acc.0[lane],
                ]);
                for w in 0..W {
                    trace.rows.extend([
                        out.wheel_acc[w].0[lane],
                        out.body_acc[w].0[lane],
                        out.kinematics.stroke[w].0[lane],
                        out.kinematics.stroke_velocity[w].0[lane],
                        coefficient[w].0[lane],
                        out.tire_force[w].0[lane],
                        road0[w].0[lane],
                    ]);
                }
            }
            for (term, square) in terms.iter_mut().zip(squares) {
                *term += square;
            }
            let vehicle = &self.vehicle;
            rk4_advance(
                &mut self.state,
                &k1,
                dt,
                #[inline(always)]
                |s, stage| {
                    let road = match stage {
                        StageTime::Mid => road_at(2 * sub + 1),
                        StageTime::End => road_at(2 * sub + 2),
                    };
                    if MR {
                        shared
                            .car
                            .derivative_hysteretic(vehicle, s, &coefficient, &mr_held, road)
                    } else {
                        shared
                            .car
                            .derivative_with::<L, ASYMMETRIC>(vehicle, s, &held, road)
                    }
                },
            );
            if let (true, Some(mr)) = (MR, shared.car.options.mr()) {
                for w in 0..W {
                    let stroke_end =
                        Vehicle::wheel_kinematics_of(&self.vehicle, &self.state, w).stroke;
                    mr.advance(
                        &fields[w],
                        &mut self.mr.hysteresis[w],
                        &mut self.mr.internal_displacement[w],
                        stroke_start[w],
                        stroke_end,
                        dt,
                    );
                    stroke_start[w] = stroke_end;
                }
            }
        }
        self.evaluate_now::<ASYMMETRIC, MR>(shared, &held, road_at(2 * substeps), &mut out);
        let end = &out;

        let mut state_sum = L::splat(0.0);
        for value in &self.state {
            state_sum += *value;
        }
        let inv_substeps = 1.0 / substeps as f64;
        // The travel term is the stroke over the travel limit.
        terms[RewardWeights::TRAVEL] = terms[RewardWeights::TRAVEL] * shared.inv_travel_sq;
        self.draw_noise(shared);
        let mut lanes_to_reset = [false; LANES];
        for lane in 0..active {
            let slot = &mut self.slots[lane];
            if slot.pending_reset {
                lanes_to_reset[lane] = true;
                continue;
            }
            slot.physics_steps += substeps as u64;
            slot.steps += 1;
            // Any NaN or infinity in the state makes the sum non-finite (so would a sum beyond
            // 1e308, far past anything physical).
            let finite = state_sum.0[lane].is_finite();
            let mut r = 0.0;
            for (term, weight) in shared.weights.iter().enumerate() {
                // The roll term exists only with a rolling body.
                if term == 2 && !Vehicle::<W, S>::HAS_ROLL {
                    continue;
                }
                let value = -weight * terms[term].lane(lane) * inv_substeps;
                if value.is_finite() {
                    slot.reward_terms[term] += value;
                }
                r += value;
            }
            if !(finite && r.is_finite()) {
                r = NON_FINITE_PENALTY;
            }
            slot.episode_return += r;
            reward[lane] = r;
            terminated[lane] = !finite;
            truncated[lane] = finite && slot.steps >= config.episode_steps;
            info_mask[lane] = false;
            let done = terminated[lane] || truncated[lane];
            let row = &mut obs[lane * obs_dim..(lane + 1) * obs_dim];
            self.write_observation(shared, lane, end, road_at(2 * substeps), row);
            self.slots[lane]
                .sensors
                .measure(&shared.sensing, row, false, |j| {
                    self.noise[j * LANES + lane]
                });
            self.note_stroke_velocities(shared, lane, row);
            if done {
                self.write_info(shared, lane, &mut info[lane * n_info..(lane + 1) * n_info]);
                info_mask[lane] = true;
                let slot = &mut self.slots[lane];
                match config.autoreset {
                    AutoresetMode::NextStep => slot.pending_reset = true,
                    AutoresetMode::Disabled => slot.ended = true,
                    AutoresetMode::SameStep => {
                        final_obs[lane * obs_dim..(lane + 1) * obs_dim].copy_from_slice(row);
                        lanes_to_reset[lane] = true;
                    }
                }
            }
            if !finite {
                // Keep the lane's arithmetic finite until its reset.
                for k in 0..S {
                    self.state[k].set_lane(lane, 0.0);
                }
                for w in 0..W {
                    self.mr.hysteresis[w].set_lane(lane, 0.0);
                    self.mr.internal_displacement[w].set_lane(lane, 0.0);
                }
            }
        }
        for lane in 0..active {
            if !lanes_to_reset[lane] {
                continue;
            }
            let next_step = self.slots[lane].pending_reset;
            self.reset_lane(shared, lane, None, scratch);
            if next_step {
                // NEXT_STEP: this step only reset the sub-environment.
                reward[lane] = 0.0;
                terminated[lane] = false;
                truncated[lane] = false;
                info_mask[lane] = false;
            }
        }
        self.write_fresh_observations(shared, &lanes_to_reset, obs);
    }
}
