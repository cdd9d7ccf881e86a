//! The clairvoyant episode: one episode whose road is known in advance, its return as a function
//! of the whole damping sequence, and the exact gradient of that return by the discrete adjoint
//! (reverse mode) of the engine's step.
//!
//! [`ClairvoyantEpisode::new`] builds the episode of a configuration and a seed with the engine
//! itself (a one-environment [`Engine`] reset with the seed), and reads from it what the episode
//! sees whatever the actions: the road heights under the wheels at every stage time of every
//! control step (the engine's own sampling, [`Chunk::sample_road`]) and the initial state and
//! damping (and the MR damper's hysteretic state). The forward pass then repeats the engine's
//! step arithmetic with `T = f64`, calling the very functions the engine calls
//! ([`Damper::clip`], [`Damper::respond`], [`Vehicle::eval`], [`Vehicle::derivative`], for the
//! MR damper [`Vehicle::eval_into_hysteretic`], [`Vehicle::derivative_hysteretic`],
//! [`MrDamper::force_terms`] and [`MrDamper::advance`], [`rk4_step`], [`Accumulator::push`]),
//! so that its return equals the environment's for the same (f32) actions; the tests check it
//! bit for bit.
//!
//! The reverse pass is written by hand over a tape of the forward pass (per physics step: the
//! state at each of the four RK4 stages, the damping held, the MR damper's state at the step's
//! start and the strokes at its end, and the Wk-weighted heave acceleration):
//! - the reward: r_k = -sum_t w_t mean_substeps(square_t) (the travel term over
//!   travel_limit^2), so each square of a substep has the constant adjoint
//!   -w_t / substeps;
//! - the reward squares at the start of each physics step (Wk-weighted heave acceleration, pitch
//!   acceleration, tyre load ratios, strokes): 2 x value x its adjoint;
//! - the Wk filter ([`crate::metrics::WkFilter`], a causal linear time-invariant biquad cascade started at
//!   rest): its adjoint (the transposed operator) is the same filter run over the reversed
//!   sequence of output adjoints, reversed back — exact, and it needs no access to the
//!   coefficients;
//! - RK4 (see [`rk4_step`]): the stage combination transposed, stage by stage;
//! - the equations of motion ([`Vehicle::eval`], thesis eqs 2.4-2.6 and 2.17-2.22): the VJP
//!   of [`eval_vjp`], generic over the body motions (heave, pitch, ...: see [`BodyMotions`]);
//! - the damper lag (the exact exponential of [`Damper::respond`]): linear in the command and
//!   the previous coefficient, its two weights read off the damper itself;
//! - the MR damper ([`crate::vehicle::MrDamper`]): its hysteretic states (z, y) are two more
//!   states per damper, carried from step to step. Its force terms at the step's start
//!   ([`MrDamper::force_terms_vjp`]) and their advance over the step, which reads the strokes
//!   at its start and its end ([`MrDamper::advance_vjp`]), are transposed by hand; the
//!   voltage's adjoint comes through the field ([`MrDamper::field_vjp`]);
//! - the clip of the command and, with `normalize_actions`, the linear map of [-1, 1].
//!
//! Kinks. The model is piecewise linear (but for the MR damper, smooth between its kinks): the
//! tyre force is max(k_t (road - x2), -static load) with lift-off, the bump stop
//! k_b ((D - U)^+ + (D - L)^-) (U, L the stroke's limits from the car's static position), the
//! MR damper's hysteresis (loading or unloading, the sign of its step, the straight part's end,
//! the Pade approximant's clamp: [`MrDamper::advance_vjp`]), the command clipped to
//! [c_min, c_max]. The adjoint differentiates the branch the forward pass evaluated (the one
//! [`crate::real::Real::max`] / `min` select: the floor when the raw tyre force is not above it,
//! the bump stop when the stroke is strictly beyond the limit): a subgradient at a kink, the
//! gradient everywhere else. The clip's derivative is taken as 1 on the closed interval
//! [c_min, c_max] (the one-sided derivative into the box at its faces, which is what a
//! box-constrained optimiser needs there) and 0 outside it.

use super::buffers::EngineBuffers;
use super::engine::{EnvEngine, Seeds};
use super::spec::{ActionMode, EnvConfig, NON_FINITE_PENALTY, RewardWeights};
use super::{Engine, L};
use crate::error::{Error, Result};
use crate::integrate::{StageTime, rk4_step};
use crate::metrics::{Accumulator, MetricConstants, WkState};
use crate::real::Real;
use crate::vehicle::{
    Damper, LaneConstants, ModelVisitor, MrDamper, MrField, MrState, Outputs, Vehicle,
};

/// Body motions the adjoint knows (heave, pitch, roll).
pub const MAX_BODY_MOTIONS: usize = 3;

/// Number of reward terms ([`RewardWeights::NAMES`]).
const TERMS: usize = RewardWeights::NAMES.len();
/// Index of the tyre term (checked by a test).
const TYRE: usize = 3;

/// Longest episode the tape is kept for (physics steps).
pub const MAX_TAPE_PHYSICS_STEPS: usize = 1 << 24;

/// The body's rigid motions as [`Vehicle::eval`] writes them. Motion m (0 = heave, 1 = pitch,
/// 2 = roll) has the state pair (q_m, q_m_dot) at indices 2m, 2m + 1; it moves the mount of
/// wheel w by `lever[m][w] * q_m` (heave: 1; pitch: the signed longitudinal lever arm, thesis
/// eqs 4.10-4.13; roll: the signed half track), is driven by the generalised force
/// Q_m = -sum_w lever[m][w] F_w of the suspension forces F_w (eqs 2.4, 2.17, 2.18, and the
/// full car's roll balance), and accelerates at Q_m * inv_inertia[m] (1/M_s, 1/I_yy, 1/I_xx).
/// Its acceleration squared is the reward term of the same index (pitch 1, roll 2; heave's
/// term is Wk-weighted).
///
/// A further motion is one more row here, read from its `Vehicle` fields in
/// [`BodyMotions::of`]; nothing else in the adjoint changes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyMotions<const W: usize> {
    /// Number of motions (the state's body pairs).
    pub count: usize,
    /// Lever of each motion at each mount.
    pub lever: [[f64; W]; MAX_BODY_MOTIONS],
    /// Inverse inertia of each motion.
    pub inv_inertia: [f64; MAX_BODY_MOTIONS],
}

impl<const W: usize> BodyMotions<W> {
    /// The motions of `car`: reads `Vehicle::BODY_MOTIONS`, `inv_sprung_mass`, with pitch
    /// `pitch_lever` and `inv_pitch_inertia`, with roll `roll_lever` and `inv_roll_inertia`.
    pub fn of<const S: usize>(car: &Vehicle<W, S>) -> Result<Self> {
        let count = Vehicle::<W, S>::BODY_MOTIONS;
        if count == 0 || count > MAX_BODY_MOTIONS {
            return Err(Error::invalid(
                "model",
                format!(
                    "the clairvoyant adjoint knows the body motions heave, pitch and roll, not a body with {count} motions"
                ),
            ));
        }
        let mut lever = [[0.0; W]; MAX_BODY_MOTIONS];
        let mut inv_inertia = [0.0; MAX_BODY_MOTIONS];
        lever[0] = [1.0; W];
        inv_inertia[0] = car.inv_sprung_mass;
        if count >= 2 {
            lever[1] = car.pitch_lever;
            inv_inertia[1] = car.inv_pitch_inertia;
        }
        if count >= 3 {
            lever[2] = car.roll_lever;
            inv_inertia[2] = car.inv_roll_inertia;
        }
        Ok(Self {
            count,
            lever,
            inv_inertia,
        })
    }
}

/// Adjoints of the evaluation's outputs that the reward reads besides the state derivative
/// (the body accelerations are entries of the derivative: heave ds[1], pitch ds[3]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputAdjoint<const W: usize> {
    /// Of the dynamic tyre force per wheel.
    pub tire_force: [f64; W],
    /// Of the stroke per wheel.
    pub stroke: [f64; W],
}

impl<const W: usize> OutputAdjoint<W> {
    /// None.
    pub const ZERO: Self = Self {
        tire_force: [0.0; W],
        stroke: [0.0; W],
    };
}

/// The vector-Jacobian product of [`Vehicle::eval`] at state `s`, damping `c`, road `road`:
/// adds to `s_bar` and `c_bar` the adjoints of the state and of the damping given the adjoint
/// `ds_bar` of the state derivative and `out_bar` of the tyre forces and strokes. Reads of the
/// vehicle: `spring_stiffness`, `tire_stiffness`, `tire_force_floor`, `inv_unsprung_mass`,
/// `options.travel_limit` and `static_sag` (the bump stops), `options.bump_stop_stiffness`,
/// `options.damper`, `has_anti_roll`, `anti_roll_stiffness`, `anti_roll_partner`,
/// `WHEEL_OFFSET`, `HAS_ROLL`, and through `body`
/// the levers and inertias ([`BodyMotions::of`]). Returns the adjoint of each suspension force
/// F_w (the MR damper's held force, a term of F_w, has that adjoint).
///
/// Forward (per wheel w, thesis eqs 2.4-2.6, 2.17-2.22, 4.10-4.13):
/// ```text
/// D_w = sum_m lever[m][w] q_m - x2_w          V_w = sum_m lever[m][w] q_m_dot - x2_w_dot
/// F_w = k_s D_w + c_w V_w + k_b ((D_w - U_w)^+ + (D_w - L_w)^-) + k_arb,w (D_w - D_partner(w))
///       (asymmetric damper: c_w (V_w^+ + r V_w^-) in place of c_w V_w, r the compression ratio;
///       MR damper: c_w its viscous coefficient, plus its held force;
///       U_w, L_w = static sag +/- travel limit, [`Vehicle::bump_stop_strokes`])
/// T_w = max(k_t (road_w - x2_w), floor_w)
/// x2_w_ddot = (F_w + T_w) / M_u,w             q_m_ddot = -sum_w lever[m][w] F_w * inv_inertia_m
/// ```
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn eval_vjp<const W: usize, const S: usize>(
    car: &Vehicle<W, S>,
    body: &BodyMotions<W>,
    s: &[f64; S],
    c: &[f64; W],
    road: &[f64; W],
    ds_bar: &[f64; S],
    out_bar: &OutputAdjoint<W>,
    s_bar: &mut [f64; S],
    c_bar: &mut [f64; W],
) -> [f64; W] {
    let offset = Vehicle::<W, S>::WHEEL_OFFSET;
    let kin = car.kinematics(s);
    // Body motions: d q_m / dt = q_m_dot, d q_m_dot / dt = Q_m * inv_inertia_m.
    let mut q_bar = [0.0; MAX_BODY_MOTIONS];
    for m in 0..body.count {
        s_bar[2 * m + 1] += ds_bar[2 * m];
        q_bar[m] = ds_bar[2 * m + 1] * body.inv_inertia[m];
    }
    // Wheels: d x2 / dt = x2_dot, d x2_dot / dt = (F + T) / M_u; the forces' adjoints.
    let mut force_bar = [0.0; W];
    for w in 0..W {
        s_bar[offset + 2 * w + 1] += ds_bar[offset + 2 * w];
        let wheel_acc_bar = ds_bar[offset + 2 * w + 1] * car.inv_unsprung_mass[w];
        let mut f = wheel_acc_bar;
        for m in 0..body.count {
            f -= body.lever[m][w] * q_bar[m];
        }
        force_bar[w] = f;
        // The tyre, on the branch evaluated: the spring unless floored (lift-off).
        let tire_bar = wheel_acc_bar + out_bar.tire_force[w];
        let raw = (road[w] - kin.wheel_displacement[w]) * car.tire_stiffness[w];
        if raw > car.tire_force_floor[w] {
            s_bar[offset + 2 * w] -= car.tire_stiffness[w] * tire_bar;
        }
    }
    // Suspension forces: F_w = k_s D_w + c_w V_w + bump stop + anti-roll bar. (A further force
    // term adds its transposed term here.)
    let bump_stop_stiffness = car.options.bump_stop_stiffness;
    let mut stroke_bar = [0.0; W];
    let mut velocity_bar = [0.0; W];
    for w in 0..W {
        let stroke = kin.stroke[w];
        let (lower, upper) = car.bump_stop_strokes(w);
        let mut d = force_bar[w] * car.spring_stiffness[w] + out_bar.stroke[w];
        if bump_stop_stiffness > 0.0 && (stroke - upper > 0.0 || stroke - lower < 0.0) {
            d += force_bar[w] * bump_stop_stiffness;
        }
        stroke_bar[w] += d;
        // F_d = c V, or for the asymmetric damper c (max(V, 0) + ratio min(V, 0)): piecewise
        // linear in c and V, dF/dc = F / c and dF/dV = c times the side's factor.
        let velocity = kin.stroke_velocity[w];
        if car.is_asymmetric() {
            let ratio = car.options.compression_ratio();
            velocity_bar[w] = force_bar[w] * (c[w] * car.damping_in_effect(1.0, velocity));
            c_bar[w] += force_bar[w] * (velocity.max(0.0) + velocity.min(0.0) * ratio);
        } else {
            velocity_bar[w] = force_bar[w] * c[w];
            c_bar[w] += force_bar[w] * velocity;
        }
        if Vehicle::<W, S>::HAS_ROLL && car.has_anti_roll {
            // The bar's torsion k (D_w - D_partner) in F_w.
            let bar = force_bar[w] * car.anti_roll_stiffness[w];
            stroke_bar[w] += bar;
            stroke_bar[car.anti_roll_partner[w]] -= bar;
        }
    }
    // Kinematics: D_w and V_w from the body motions and the wheel.
    for w in 0..W {
        for m in 0..body.count {
            s_bar[2 * m] += body.lever[m][w] * stroke_bar[w];
            s_bar[2 * m + 1] += body.lever[m][w] * velocity_bar[w];
        }
        s_bar[offset + 2 * w] -= stroke_bar[w];
        s_bar[offset + 2 * w + 1] -= velocity_bar[w];
    }
    force_bar
}

/// Adds `stroke_bar`, the adjoint of suspension `w`'s stroke D_w = sum_m lever[m][w] q_m - x2_w,
/// to the state adjoint `s_bar`.
#[inline(always)]
fn add_stroke_adjoint<const W: usize, const S: usize>(
    body: &BodyMotions<W>,
    w: usize,
    stroke_bar: f64,
    s_bar: &mut [f64; S],
) {
    for m in 0..body.count {
        s_bar[2 * m] += body.lever[m][w] * stroke_bar;
    }
    s_bar[Vehicle::<W, S>::WHEEL_OFFSET + 2 * w] -= stroke_bar;
}

/// The forward pass's record of one physics step.
#[derive(Clone, Copy, Debug)]
struct TapeEntry<const W: usize, const S: usize> {
    /// The state at the four RK4 stages: the step's start, then the three stage states.
    stages: [[f64; S]; 4],
    /// The damping held over the step (the MR damper's voltage).
    held: [f64; W],
    /// The MR damper's hysteretic state at the step's start, and the strokes at its end.
    mr: MrState<f64, W>,
    stroke_end: [f64; W],
}

/// Where a forward pass starts, and where it ends: the state, the damper's coefficient, the MR
/// damper's hysteretic state and the metric accumulator (its Wk filter's state).
#[derive(Clone, Copy, Debug)]
pub(super) struct Start<const W: usize, const S: usize> {
    pub(super) state: [f64; S],
    pub(super) coefficient: [f64; W],
    pub(super) mr: MrState<f64, W>,
    pub(super) accumulator: Accumulator<f64, W>,
}

/// One episode of one model (W wheels, state length S).
#[derive(Clone, Debug)]
pub(super) struct Episode<const W: usize, const S: usize> {
    pub(super) car: Vehicle<W, S>,
    body: BodyMotions<W>,
    pub(super) damper: Damper<W>,
    /// The MR damper, if the damper is one.
    mr: Option<MrDamper>,
    metrics: MetricConstants<W>,
    /// The damper's lag over a physics step: weight of the old coefficient in the held one and
    /// in the next one (both 0 for an ideal damper).
    mean_retention: f64,
    retention: f64,
    pub(super) normalize_actions: bool,
    pub(super) steps: usize,
    pub(super) substeps: usize,
    pub(super) dt: f64,
    /// Reward weights ([`RewardWeights::NAMES`] order) and 1 / travel_limit^2.
    weights: [f64; TERMS],
    inv_travel_sq: f64,
    /// Road heights under the wheels, `2 * substeps + 1` stage times per control step.
    pub(super) road: Vec<[f64; W]>,
    /// The episode's forward speed (m/s).
    pub(super) speed: f64,
    /// Where the forward pass starts, and where the last one ended.
    pub(super) initial: Start<W, S>,
    pub(super) end: Start<W, S>,
    tape: Vec<TapeEntry<W, S>>,
    /// Wk-weighted heave acceleration per physics step (forward), then its adjoint's image
    /// through the transposed filter (reverse).
    weighted: Vec<f64>,
    wk_bar: Vec<f64>,
}

/// What a forward pass yields.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ForwardResult {
    /// The episode's return (the sum of the rewards).
    pub episode_return: f64,
    /// The reward of every control step (fewer if the state became non-finite, which ends the
    /// episode with [`NON_FINITE_PENALTY`]).
    pub rewards: Vec<f64>,
    /// Whether the episode ended on a non-finite state.
    pub terminated: bool,
}

impl<const W: usize, const S: usize> Episode<W, S> {
    pub(super) fn new(config: EnvConfig, seed: u64) -> Result<Self> {
        if config.action_mode != ActionMode::Damping {
            return Err(Error::invalid(
                "action_mode",
                "the clairvoyant episode and the preview MPC plan the damping commands: give action_mode=\"damping\" \
                 (the force mode is the same task, with the same bound)",
            ));
        }
        let steps = config.episode_steps;
        let substeps = config.substeps;
        if steps.saturating_mul(substeps) > MAX_TAPE_PHYSICS_STEPS {
            return Err(Error::invalid(
                "max_episode_steps",
                format!(
                    "the clairvoyant episode keeps a tape of every physics step: at most {MAX_TAPE_PHYSICS_STEPS}, \
                     got {steps} control steps of {substeps} substeps"
                ),
            ));
        }
        let mut engine = Engine::<W, S>::new(config, 1, 1, 0)?;
        let mut buffers = EngineBuffers::new(&engine.shared.config, 1);
        engine.reset(Seeds::Base(seed), None, &mut buffers.obs)?;
        let shared = &engine.shared;
        let chunk = &mut engine.chunks[0];
        // The episode's vehicle: with `param_ranges` the one drawn for its seed (as the
        // environment drives it), else the configuration's.
        let car = shared
            .drawn_vehicle(&chunk.slots[0].parameter_draws)
            .unwrap_or_else(|| shared.car.clone());
        let body = BodyMotions::of(&car)?;
        let speed = chunk.slots[0].speed;
        let initial = Start {
            state: std::array::from_fn(|k| chunk.state[k].lane(0)),
            coefficient: std::array::from_fn(|w| chunk.coefficient[w].lane(0)),
            mr: MrState {
                hysteresis: std::array::from_fn(|w| chunk.mr.hysteresis[w].lane(0)),
                internal_displacement: std::array::from_fn(|w| {
                    chunk.mr.internal_displacement[w].lane(0)
                }),
            },
            accumulator: Accumulator::<f64, W>::new(),
        };
        // The road under the wheels at every stage time, sampled as the engine samples it.
        let per_step = 2 * substeps + 1;
        let mut buffer = vec![L::splat(0.0); per_step * W];
        let mut road = Vec::with_capacity(steps * per_step);
        for k in 0..steps {
            chunk.slots[0].physics_steps = (k * substeps) as u64;
            chunk.sample_road(shared, &mut buffer);
            for stage in 0..per_step {
                road.push(std::array::from_fn(|w| buffer[stage * W + w].lane(0)));
            }
        }
        // The damper's lag weights, read off its response to a unit gap.
        let mut unit = [1.0; W];
        let held = shared.damper.respond(&mut unit, &[0.0; W]);
        let config = &shared.config;
        let travel = config.options.travel_limit;
        let mr = car.options.mr().copied();
        Ok(Self {
            car,
            body,
            damper: shared.damper,
            mr,
            metrics: shared.metrics,
            mean_retention: held[0],
            retention: unit[0],
            normalize_actions: config.normalize_actions,
            steps,
            substeps,
            dt: shared.physics_dt,
            weights: config.reward_weights.as_array(),
            inv_travel_sq: if travel.is_finite() {
                1.0 / (travel * travel)
            } else {
                0.0
            },
            road,
            speed,
            initial,
            end: initial,
            tape: Vec::new(),
            weighted: Vec::new(),
            wk_bar: Vec::new(),
        })
    }

    pub(super) fn check_actions(&self, actions: &[f64]) -> Result<()> {
        if actions.len() != self.steps * W {
            return Err(Error::invalid(
                "actions",
                format!(
                    "must hold steps x dampers = {} x {W} values, got {}",
                    self.steps,
                    actions.len()
                ),
            ));
        }
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return Err(Error::invalid(
                "actions",
                format!(
                    "must be finite, got {} at step {} damper {}",
                    actions[k],
                    k / W,
                    k % W
                ),
            ));
        }
        Ok(())
    }

    /// The command of control step `k` as the engine forms it (mapped from [-1, 1] with
    /// `normalize_actions`, then clipped), and the derivative of the command by the action.
    #[inline(always)]
    fn command(&self, actions: &[f64], k: usize) -> ([f64; W], [f64; W]) {
        let mut command = [0.0; W];
        let mut slope = [1.0; W];
        for w in 0..W {
            let a = actions[k * W + w];
            let (lo, hi) = (self.damper.c_min[w], self.damper.c_max[w]);
            command[w] = if self.normalize_actions {
                slope[w] = 0.5 * (hi - lo);
                lo + (a + 1.0) * 0.5 * (hi - lo)
            } else {
                a
            };
            if !(command[w] >= lo && command[w] <= hi) {
                slope[w] = 0.0;
            }
        }
        (self.damper.clip(&command), slope)
    }

    /// Whether the reward has term `term` (roll only with a rolling body, as the engine has it).
    fn has_term(term: usize) -> bool {
        RewardWeights::NAMES[term] != "roll" || Vehicle::<W, S>::HAS_ROLL
    }

    /// The reward-term weights per square of one physics step (the adjoint of each square).
    fn square_weights(&self) -> [f64; TERMS] {
        let inv_substeps = 1.0 / self.substeps as f64;
        std::array::from_fn(|term| {
            let scale = if term == RewardWeights::TRAVEL {
                self.inv_travel_sq
            } else {
                1.0
            };
            if Self::has_term(term) {
                -self.weights[term] * scale * inv_substeps
            } else {
                0.0
            }
        })
    }

    /// The strokes (m) of the state `state`, as the engine reads them.
    #[inline(always)]
    fn strokes(constants: &LaneConstants<f64, W>, state: &[f64; S]) -> [f64; W] {
        std::array::from_fn(|w| Vehicle::<W, S>::wheel_kinematics_of(constants, state, w).stroke)
    }

    /// The damping a physics step acts with under the held command `held`: `held` itself and no
    /// held force, or for the MR damper in the state `mr` with the strokes `stroke_start` at
    /// the step's start, its viscous coefficient and held force ([`MrDamper::force_terms`]) and
    /// the field they came from.
    #[inline(always)]
    fn acting(
        &self,
        held: &[f64; W],
        mr: &MrState<f64, W>,
        stroke_start: &[f64; W],
    ) -> ([f64; W], [f64; W], [MrField<f64>; W]) {
        let (mut acting, mut held_force) = (*held, [0.0; W]);
        let mut fields = [MrField::zero(); W];
        if let Some(damper) = &self.mr {
            for w in 0..W {
                fields[w] = damper.field(held[w]);
                (acting[w], held_force[w]) = damper.force_terms(
                    &fields[w],
                    mr.hysteresis[w],
                    mr.internal_displacement[w],
                    stroke_start[w],
                );
            }
        }
        (acting, held_force, fields)
    }

    /// The equations of motion as the engine evaluates them for this damper (see
    /// [`Self::acting`]).
    #[inline(always)]
    fn eval(
        &self,
        constants: &LaneConstants<f64, W>,
        state: &[f64; S],
        acting: &[f64; W],
        held_force: &[f64; W],
        road: &[f64; W],
    ) -> ([f64; S], Outputs<f64, W>) {
        if self.mr.is_some() {
            let mut out = Outputs::zeroed();
            let ds = self
                .car
                .eval_into_hysteretic(constants, state, acting, held_force, road, &mut out);
            (ds, out)
        } else {
            self.car.eval(state, acting, road)
        }
    }

    /// The forward pass: the engine's step arithmetic with `T = f64`. With `record` the tape
    /// the reverse pass reads is kept.
    pub(super) fn forward(&mut self, actions: &[f64], record: bool) -> ForwardResult {
        let substeps = self.substeps;
        let per_step = 2 * substeps + 1;
        let dt = self.dt;
        let inv_substeps = 1.0 / substeps as f64;
        let mut tape = std::mem::take(&mut self.tape);
        let mut weighted = std::mem::take(&mut self.weighted);
        tape.clear();
        weighted.clear();
        if record {
            tape.reserve(self.steps * substeps);
            weighted.reserve(self.steps * substeps);
        }
        let Start {
            mut state,
            mut coefficient,
            mut mr,
            mut accumulator,
        } = self.initial;
        let vehicle_constants = self.car.lane_constants::<f64>();
        let mut wk_state = accumulator.wk();
        let mut result = ForwardResult {
            rewards: Vec::with_capacity(self.steps),
            ..ForwardResult::default()
        };
        for k in 0..self.steps {
            let (command, _) = self.command(actions, k);
            let road = &self.road[k * per_step..(k + 1) * per_step];
            let mut terms = [0.0; TERMS];
            for sub in 0..substeps {
                let held = self.damper.respond(&mut coefficient, &command);
                let road0 = road[2 * sub];
                let stroke_start = Self::strokes(&vehicle_constants, &state);
                let (acting, held_force, fields) = self.acting(&held, &mr, &stroke_start);
                let (k1, out) = self.eval(&vehicle_constants, &state, &acting, &held_force, &road0);
                let squares = accumulator.push(
                    &self.metrics,
                    &vehicle_constants,
                    &out,
                    state[0],
                    Vehicle::<W, S>::pitch_of(&state),
                    Vehicle::<W, S>::roll_of(&state),
                );
                for (term, square) in terms.iter_mut().zip(squares) {
                    *term += square;
                }
                let mut stages = [state; 4];
                let mut stage = 1;
                let car = &self.car;
                let hysteretic = self.mr.is_some();
                let next = rk4_step(&state, &k1, dt, |s, time| {
                    if record {
                        stages[stage] = *s;
                        stage += 1;
                    }
                    let r = match time {
                        StageTime::Mid => &road[2 * sub + 1],
                        StageTime::End => &road[2 * sub + 2],
                    };
                    if hysteretic {
                        car.derivative_hysteretic(&vehicle_constants, s, &acting, &held_force, r)
                    } else {
                        car.derivative(s, &held, r)
                    }
                });
                let mr_start = mr;
                let stroke_end = Self::strokes(&vehicle_constants, &next);
                if let Some(damper) = &self.mr {
                    for w in 0..W {
                        damper.advance(
                            &fields[w],
                            &mut mr.hysteresis[w],
                            &mut mr.internal_displacement[w],
                            stroke_start[w],
                            stroke_end[w],
                            dt,
                        );
                    }
                }
                if record {
                    tape.push(TapeEntry {
                        stages,
                        held,
                        mr: mr_start,
                        stroke_end,
                    });
                    weighted.push(self.metrics.wk.filter(&mut wk_state, out.heave_acc));
                }
                state = next;
            }
            terms[RewardWeights::TRAVEL] *= self.inv_travel_sq;
            let finite = state.iter().sum::<f64>().is_finite();
            let mut r = 0.0;
            for (term, weight) in self.weights.iter().enumerate() {
                if Self::has_term(term) {
                    r += -weight * terms[term] * inv_substeps;
                }
            }
            if !(finite && r.is_finite()) {
                r = NON_FINITE_PENALTY;
                result.terminated = true;
            }
            result.episode_return += r;
            result.rewards.push(r);
            if result.terminated {
                break;
            }
        }
        self.tape = tape;
        self.weighted = weighted;
        self.end = Start {
            state,
            coefficient,
            mr,
            accumulator,
        };
        result
    }

    /// The return and its gradient by the actions (written into `gradient`).
    pub(super) fn return_and_gradient(
        &mut self,
        actions: &[f64],
        gradient: &mut [f64],
    ) -> ForwardResult {
        let result = self.forward(actions, true);
        gradient.fill(0.0);
        if result.terminated {
            // A non-finite state: no gradient (the optimiser's line search backs off).
            return result;
        }
        let substeps = self.substeps;
        let per_step = 2 * substeps + 1;
        let dt = self.dt;
        let half = dt * 0.5;
        let sixth = dt / 6.0;
        let g = self.square_weights();
        // The Wk filter's adjoint: the same filter over the reversed output adjoints.
        let n = self.weighted.len();
        self.wk_bar.resize(n, 0.0);
        let mut wk_state = WkState::<f64>::new();
        for i in (0..n).rev() {
            let y_bar = 2.0 * g[0] * self.weighted[i];
            self.wk_bar[i] = self.metrics.wk.filter(&mut wk_state, y_bar);
        }
        let mut lambda = [0.0; S];
        let mut coefficient_bar = [0.0; W];
        // The MR damper's hysteretic state's adjoint (after the physics step being reversed).
        let mut hysteresis_bar = [0.0; W];
        let mut internal_bar = [0.0; W];
        let vehicle_constants = self.car.lane_constants::<f64>();
        let (one_minus_mean, one_minus_retention) =
            (1.0 - self.mean_retention, 1.0 - self.retention);
        for k in (0..self.steps).rev() {
            let (_, slope) = self.command(actions, k);
            let road = &self.road[k * per_step..(k + 1) * per_step];
            let mut command_bar = [0.0; W];
            for sub in (0..substeps).rev() {
                let i = k * substeps + sub;
                let entry = &self.tape[i];
                let held = &entry.held;
                let [s0, s1, s2, s3] = &entry.stages;
                let stroke_start = Self::strokes(&vehicle_constants, s0);
                let (acting, held_force, fields) = self.acting(held, &entry.mr, &stroke_start);
                // The MR damper's step (MrDamper::advance) read the strokes at the start and
                // at the end of the step: its adjoint first, the end's into the next state's.
                let mut field_bar = [MrField::zero(); W];
                let mut stroke_start_bar = [0.0; W];
                if let Some(damper) = &self.mr {
                    for w in 0..W {
                        let (z_bar, y_bar, start_bar, end_bar) = damper.advance_vjp(
                            &fields[w],
                            entry.mr.hysteresis[w],
                            entry.mr.internal_displacement[w],
                            stroke_start[w],
                            entry.stroke_end[w],
                            dt,
                            hysteresis_bar[w],
                            internal_bar[w],
                            &mut field_bar[w],
                        );
                        (hysteresis_bar[w], internal_bar[w]) = (z_bar, y_bar);
                        stroke_start_bar[w] = start_bar;
                        add_stroke_adjoint(&self.body, w, end_bar, &mut lambda);
                    }
                }
                // The adjoints of the coefficient the step acts with and of the MR damper's
                // held force (a term of the suspension force).
                let mut acting_bar = [0.0; W];
                let mut held_force_bar = [0.0; W];
                // next = s0 + (k1 + 2 k2 + 2 k3 + k4) dt/6, k2 = f(s0 + k1 dt/2),
                // k3 = f(s0 + k2 dt/2), k4 = f(s0 + k3 dt).
                let mut s0_bar = lambda;
                let mut k_bar = [0.0; S];
                for j in 0..S {
                    k_bar[j] = lambda[j] * sixth;
                }
                // Stages 4, 3, 2 in reverse: each stage's state adjoint flows to s0 and, through
                // the stage's offset (dt, dt/2, dt/2 times the previous slope), into the previous
                // slope's adjoint, which also has its own weight in the combination (2, 2, 1 of 6).
                let half_step = &road[2 * sub + 1];
                for (stage, stage_road, weight, offset) in [
                    (s3, &road[2 * sub + 2], 2.0 * sixth, dt),
                    (s2, half_step, 2.0 * sixth, half),
                    (s1, half_step, sixth, half),
                ] {
                    let mut stage_bar = [0.0; S];
                    let force_bar = eval_vjp(
                        &self.car,
                        &self.body,
                        stage,
                        &acting,
                        stage_road,
                        &k_bar,
                        &OutputAdjoint::ZERO,
                        &mut stage_bar,
                        &mut acting_bar,
                    );
                    for w in 0..W {
                        held_force_bar[w] += force_bar[w];
                    }
                    for j in 0..S {
                        s0_bar[j] += stage_bar[j];
                        k_bar[j] = lambda[j] * weight + stage_bar[j] * offset;
                    }
                }
                // The first stage also yields the reward's squares (Accumulator::push).
                let road0 = &road[2 * sub];
                let (_, out) = self.eval(&vehicle_constants, s0, &acting, &held_force, road0);
                // Heave through the Wk filter; pitch and roll directly (ds[2m + 1]).
                k_bar[1] += self.wk_bar[i];
                let accelerations = [out.heave_acc, out.pitch_acc, out.roll_acc];
                for m in 1..self.body.count {
                    k_bar[2 * m + 1] += 2.0 * g[m] * accelerations[m];
                }
                let mut out_bar = OutputAdjoint::ZERO;
                for w in 0..W {
                    let inv_load = self.car.inv_static_load[w];
                    out_bar.tire_force[w] =
                        2.0 * g[TYRE] * (out.tire_force[w] * inv_load) * inv_load;
                    out_bar.stroke[w] = 2.0 * g[RewardWeights::TRAVEL] * out.kinematics.stroke[w];
                }
                let force_bar = eval_vjp(
                    &self.car,
                    &self.body,
                    s0,
                    &acting,
                    road0,
                    &k_bar,
                    &out_bar,
                    &mut s0_bar,
                    &mut acting_bar,
                );
                // The command held: the coefficient itself, or the MR damper's voltage through
                // its force terms (MrDamper::force_terms) and the field.
                let mut held_bar = acting_bar;
                if let Some(damper) = &self.mr {
                    for w in 0..W {
                        held_force_bar[w] += force_bar[w];
                        let (z_bar, y_bar, start_bar) = damper.force_terms_vjp(
                            &fields[w],
                            entry.mr.hysteresis[w],
                            entry.mr.internal_displacement[w],
                            stroke_start[w],
                            acting_bar[w],
                            held_force_bar[w],
                            &mut field_bar[w],
                        );
                        hysteresis_bar[w] += z_bar;
                        internal_bar[w] += y_bar;
                        add_stroke_adjoint(
                            &self.body,
                            w,
                            stroke_start_bar[w] + start_bar,
                            &mut s0_bar,
                        );
                        held_bar[w] = damper.field_vjp(&field_bar[w]);
                    }
                }
                lambda = s0_bar;
                // The damper: held = cmd + (c - cmd) m, next c = cmd + (c - cmd) r.
                for w in 0..W {
                    command_bar[w] +=
                        held_bar[w] * one_minus_mean + coefficient_bar[w] * one_minus_retention;
                    coefficient_bar[w] =
                        held_bar[w] * self.mean_retention + coefficient_bar[w] * self.retention;
                }
            }
            for w in 0..W {
                gradient[k * W + w] = command_bar[w] * slope[w];
            }
        }
        result
    }
}

/// The per-model operations of a [`ClairvoyantEpisode`].
trait EpisodeModel: Send + Sync + std::fmt::Debug {
    fn steps(&self) -> usize;
    fn n_dampers(&self) -> usize;
    fn bounds(&self) -> (Vec<f64>, Vec<f64>);
    fn forward(&mut self, actions: &[f64]) -> Result<ForwardResult>;
    fn return_and_gradient(
        &mut self,
        actions: &[f64],
        gradient: &mut [f64],
    ) -> Result<ForwardResult>;
}

impl<const W: usize, const S: usize> EpisodeModel for Episode<W, S> {
    fn steps(&self) -> usize {
        self.steps
    }
    fn n_dampers(&self) -> usize {
        W
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        if self.normalize_actions {
            (vec![-1.0; self.steps * W], vec![1.0; self.steps * W])
        } else {
            let per = |b: &[f64; W]| (0..self.steps).flat_map(|_| b.iter().copied()).collect();
            (per(&self.damper.c_min), per(&self.damper.c_max))
        }
    }
    fn forward(&mut self, actions: &[f64]) -> Result<ForwardResult> {
        self.check_actions(actions)?;
        Ok(Episode::forward(self, actions, false))
    }
    fn return_and_gradient(
        &mut self,
        actions: &[f64],
        gradient: &mut [f64],
    ) -> Result<ForwardResult> {
        self.check_actions(actions)?;
        if gradient.len() != actions.len() {
            return Err(Error::invalid(
                "gradient",
                format!(
                    "must hold as many values as the actions ({}), got {}",
                    actions.len(),
                    gradient.len()
                ),
            ));
        }
        Ok(Episode::return_and_gradient(self, actions, gradient))
    }
}

/// One episode of a configuration and a seed, its road known in advance: its return as a
/// function of the damping commanded at every control step, and the exact gradient of the
/// return by the discrete adjoint of the engine's step (see the module documentation).
///
/// Actions are in the environment's action units (N*s/m, or [-1, 1] with
/// `normalize_actions`), `steps x dampers` row-major; finite values beyond the bounds saturate
/// as in the environment. For f32 actions the return is the environment's for the same seed
/// and actions.
#[derive(Debug)]
pub struct ClairvoyantEpisode {
    model: Box<dyn EpisodeModel>,
}

impl ClairvoyantEpisode {
    /// The episode `config` drives on after `reset(seed)`.
    pub fn new(config: EnvConfig, seed: u64) -> Result<Self> {
        struct Build {
            config: EnvConfig,
            seed: u64,
        }
        impl ModelVisitor for Build {
            type Output = Result<Box<dyn EpisodeModel>>;
            fn visit<const W: usize, const S: usize>(self) -> Self::Output {
                Ok(Box::new(Episode::<W, S>::new(self.config, self.seed)?))
            }
        }
        let model = config.params.model;
        Ok(Self {
            model: model.dispatch(Build { config, seed })?,
        })
    }

    /// Control steps of the episode.
    pub fn steps(&self) -> usize {
        self.model.steps()
    }

    /// Dampers (actions per control step).
    pub fn n_dampers(&self) -> usize {
        self.model.n_dampers()
    }

    /// Lowest and highest action of every entry of the action sequence (`steps x dampers`).
    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.model.bounds()
    }

    /// The return and the rewards under `actions` (`steps x dampers`).
    pub fn forward(&mut self, actions: &[f64]) -> Result<ForwardResult> {
        self.model.forward(actions)
    }

    /// The return under `actions` and its gradient by them, written into `gradient` (as long as
    /// `actions`).
    pub fn return_and_gradient(
        &mut self,
        actions: &[f64],
        gradient: &mut [f64],
    ) -> Result<ForwardResult> {
        self.model.return_and_gradient(actions, gradient)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::spec::AutoresetMode;
    use crate::env::{EngineBuffers, new_engine};
    use crate::keywords::{EnvKind, Value};
    use crate::vehicle::ModelKind;

    fn config(model: ModelKind, extra: &[(&str, Value)]) -> EnvConfig {
        let kw = extra
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        EnvConfig::from_keywords(model, EnvKind::Single, kw, AutoresetMode::Disabled)
            .unwrap()
            .config
    }

    /// Anti-roll bars on both axles of the full car.
    fn anti_roll_bars() -> Value {
        Value::Map(vec![
            ("anti_roll_stiffness_front".into(), 2e4),
            ("anti_roll_stiffness_rear".into(), 1e4),
        ])
    }

    /// The MR damper at force scale `scale` (its default lag, the current driver's).
    fn mr(scale: f64) -> Vec<(&'static str, Value)> {
        vec![
            ("damper_model", Value::Str("mr".into())),
            ("mr_force_scale", Value::Float(scale)),
        ]
    }

    /// A payload drawn per episode (the car's static sag moves).
    fn payloads() -> Vec<(&'static str, Value)> {
        vec![(
            "param_ranges",
            Value::MapOfFloats(vec![
                ("payload".into(), vec![50.0, 150.0]),
                ("payload_position".into(), vec![0.5, 1.2]),
            ]),
        )]
    }

    /// A wandering damping sequence inside the bounds, f32-representable.
    fn actions(episode: &ClairvoyantEpisode, phase: f64) -> Vec<f64> {
        let (lo, hi) = episode.bounds();
        (0..lo.len())
            .map(|i| {
                let u = 0.5 + 0.4 * ((i as f64) * 0.37 + phase).sin();
                (lo[i] + u * (hi[i] - lo[i])) as f32 as f64
            })
            .collect()
    }

    /// The environment's return under the same actions.
    fn env_return(config: &EnvConfig, seed: u64, actions: &[f64]) -> f64 {
        let mut engine = new_engine(config.clone(), 1, 1, 7).unwrap();
        let mut b = EngineBuffers::new(config, 1);
        engine.reset(Seeds::Base(seed), None, &mut b.obs).unwrap();
        let w = config.n_dampers();
        let mut total = 0.0;
        for step in actions.chunks(w) {
            let a: Vec<f32> = step.iter().map(|x| *x as f32).collect();
            engine.step(&a, b.step_buffers()).unwrap();
            total += b.reward[0];
        }
        total
    }

    fn gradient_error(config: EnvConfig, seed: u64) -> f64 {
        gradient_error_at(config, seed, 1e-3)
    }

    fn gradient_error_at(config: EnvConfig, seed: u64, h: f64) -> f64 {
        let mut episode = ClairvoyantEpisode::new(config, seed).unwrap();
        let x = actions(&episode, 0.3);
        let mut grad = vec![0.0; x.len()];
        episode.return_and_gradient(&x, &mut grad).unwrap();
        // A random direction: directional derivative against central differences.
        let direction: Vec<f64> = (0..x.len())
            .map(|i| ((i * 7919 % 101) as f64 / 50.0 - 1.0) * 10.0)
            .collect();
        let at = |episode: &mut ClairvoyantEpisode, t: f64| {
            let y: Vec<f64> = x.iter().zip(&direction).map(|(a, d)| a + t * d).collect();
            episode.forward(&y).unwrap().episode_return
        };
        let fd = (at(&mut episode, h) - at(&mut episode, -h)) / (2.0 * h);
        let exact: f64 = grad.iter().zip(&direction).map(|(g, d)| g * d).sum();
        (fd - exact).abs() / exact.abs()
    }

    #[test]
    fn the_forward_return_is_the_environments() {
        for (model, extra) in [
            (ModelKind::Half, vec![]),
            (
                ModelKind::Quarter,
                vec![("damper_tau", Value::Float(0.008))],
            ),
            (ModelKind::Full, vec![("damper_tau", Value::Float(0.004))]),
            (ModelKind::Full, vec![("params", anti_roll_bars())]),
            (
                ModelKind::Half,
                vec![("damper_model", Value::Str("asymmetric".into()))],
            ),
            (
                ModelKind::Full,
                vec![
                    ("road_class", Value::Str("E".into())),
                    ("speed_kmh", Value::Float(100.0)),
                ],
            ),
            (
                ModelKind::Half,
                vec![
                    ("normalize_actions", Value::Bool(true)),
                    ("road_class", Value::Str("E".into())),
                    ("bump_stop_stiffness", Value::Float(2e5)),
                    ("travel_limit", Value::Float(0.03)),
                ],
            ),
            (ModelKind::Half, mr(0.5)),
            (ModelKind::Quarter, mr(1.0)),
            (ModelKind::Full, mr(0.5)),
            (
                ModelKind::Half,
                [
                    mr(0.5),
                    payloads(),
                    vec![
                        ("normalize_actions", Value::Bool(true)),
                        ("road_class", Value::Str("D".into())),
                        ("bump_stop_stiffness", Value::Float(2e5)),
                        ("travel_limit", Value::Float(0.1)),
                    ],
                ]
                .concat(),
            ),
        ] {
            let mut extra = extra;
            extra.push(("episode_duration", Value::Float(1.0)));
            let config = config(model, &extra);
            let mut episode = ClairvoyantEpisode::new(config.clone(), 11).unwrap();
            let x = actions(&episode, 0.0);
            let ours = episode.forward(&x).unwrap().episode_return;
            assert_eq!(ours, env_return(&config, 11, &x), "{model:?} {extra:?}");
        }
    }

    #[test]
    fn the_gradient_matches_central_differences_on_smooth_episodes() {
        // Class A at 40 km/h: no lift-off, no bump stop.
        for (model, tau, damper) in [
            (ModelKind::Half, 0.0, "linear"),
            (ModelKind::Half, 0.01, "linear"),
            (ModelKind::Half, 0.0, "asymmetric"),
            (ModelKind::Quarter, 0.0, "linear"),
            (ModelKind::Quarter, 0.01, "asymmetric"),
            (ModelKind::Full, 0.0, "linear"),
            (ModelKind::Full, 0.01, "linear"),
        ] {
            let mut extra = vec![
                ("episode_duration", Value::Float(0.5)),
                ("road_class", Value::Str("A".into())),
                ("speed_kmh", Value::Float(40.0)),
                ("damper_tau", Value::Float(tau)),
                ("damper_model", Value::Str(damper.into())),
            ];
            if model == ModelKind::Full {
                extra.push(("params", anti_roll_bars()));
            }
            let config = config(model, &extra);
            let error = gradient_error(config, 3);
            assert!(
                error < 1e-6,
                "{model:?} tau {tau} {damper}: relative error {error:e}"
            );
        }
    }

    /// The MR damper: its adjoint runs through the hysteretic states (MrDamper::advance_vjp,
    /// force_terms_vjp), against central differences on smooth episodes, with and without the
    /// driver's lag, on every model, and on a laden car drawn per episode.
    #[test]
    fn the_gradient_matches_central_differences_through_the_mr_damper() {
        for (model, scale, extra) in [
            (ModelKind::Half, 0.5, vec![]),
            (
                ModelKind::Half,
                0.5,
                vec![("damper_tau", Value::Float(0.0))],
            ),
            (ModelKind::Quarter, 1.0, vec![]),
            (ModelKind::Full, 0.5, vec![]),
            (ModelKind::Half, 0.5, payloads()),
        ] {
            let config = config(
                model,
                &[
                    mr(scale),
                    extra.clone(),
                    vec![
                        ("episode_duration", Value::Float(0.5)),
                        ("road_class", Value::Str("A".into())),
                        ("speed_kmh", Value::Float(40.0)),
                    ],
                ]
                .concat(),
            );
            // Steps of 1e-4 V: the hysteresis switches branch (loading, unloading) within
            // larger ones, where the return is continuous but its derivative is not (at 1e-2 V
            // central differences are 1 % off, at 1e-4 V within 1e-9).
            let error = gradient_error_at(config, 3, 1e-5);
            assert!(
                error < 1e-6,
                "{model:?} MR x {scale} {extra:?}: relative error {error:e}"
            );
        }
    }

    /// The bump stops act beyond the travel limit from the car's static position
    /// ([`Vehicle::bump_stop_strokes`]: a laden car drawn per episode sags): the VJP of the
    /// equations of motion takes the branch they take, against central differences, at
    /// strokes where the nominal car's stops and the sagged car's differ (front: past the
    /// nominal limit, within the sagged one; rear: the other way).
    #[test]
    fn the_vjp_takes_the_bump_stops_of_the_sagged_car() {
        let options = crate::vehicle::ModelOptions {
            bump_stop_stiffness: 2e5,
            travel_limit: 0.03,
            ..Default::default()
        };
        let mut car = crate::vehicle::half_car::HalfCar::new(
            &crate::vehicle::VehicleParams::thesis_half(),
            options,
        )
        .unwrap();
        car.static_sag = [-0.02, -0.01];
        let body = BodyMotions::of(&car).unwrap();
        // Heave and pitch at zero displacement; strokes -0.04 m (front) and 0.025 m (rear).
        let s = [0.0, 0.1, 0.0, -0.05, 0.04, 0.3, -0.025, -0.2];
        let c = [1500.0, 2500.0];
        let road = [0.041, -0.026];
        let kin = car.kinematics(&s);
        assert!((kin.stroke[0] + 0.04).abs() < 1e-12 && (kin.stroke[1] - 0.025).abs() < 1e-12);
        let ds_bar: [f64; 8] = std::array::from_fn(|j| ((j * 37 % 11) as f64 - 5.0) * 0.1);
        let (mut s_bar, mut c_bar) = ([0.0; 8], [0.0; 2]);
        eval_vjp(
            &car,
            &body,
            &s,
            &c,
            &road,
            &ds_bar,
            &OutputAdjoint::ZERO,
            &mut s_bar,
            &mut c_bar,
        );
        let dot = |s: &[f64; 8], c: &[f64; 2]| -> f64 {
            let ds = car.derivative(s, c, &road);
            ds.iter().zip(&ds_bar).map(|(a, b)| a * b).sum()
        };
        let h = 1e-7;
        for j in 0..8 {
            let (mut plus, mut minus) = (s, s);
            plus[j] += h;
            minus[j] -= h;
            let fd = (dot(&plus, &c) - dot(&minus, &c)) / (2.0 * h);
            assert!(
                (fd - s_bar[j]).abs() <= 1e-6 * fd.abs().max(1.0),
                "state {j}: central differences {fd}, VJP {}",
                s_bar[j]
            );
        }
        for w in 0..2 {
            let (mut plus, mut minus) = (c, c);
            plus[w] += 1e-3;
            minus[w] -= 1e-3;
            let fd = (dot(&s, &plus) - dot(&s, &minus)) / 2e-3;
            assert!(
                (fd - c_bar[w]).abs() <= 1e-9 * fd.abs().max(1.0),
                "damper {w}"
            );
        }
    }

    #[test]
    fn the_body_motions_are_the_vehicles() {
        assert_eq!(RewardWeights::NAMES[TYRE], "tyre");
        assert_eq!(RewardWeights::NAMES[RewardWeights::TRAVEL], "travel");
        let car = crate::vehicle::half_car::HalfCar::new(
            &crate::vehicle::VehicleParams::thesis_half(),
            crate::vehicle::ModelOptions::default(),
        )
        .unwrap();
        let body = BodyMotions::of(&car).unwrap();
        assert_eq!(body.count, 2);
        assert_eq!(body.lever[0], [1.0; 2]);
        assert_eq!(body.lever[1], car.pitch_lever);
        assert_eq!(
            body.inv_inertia[..2],
            [car.inv_sprung_mass, car.inv_pitch_inertia]
        );
        let params = crate::vehicle::VehicleParams::thesis_full()
            .with_overrides(&[("anti_roll_stiffness_front".into(), 2e4)])
            .unwrap();
        let car = crate::vehicle::full_car::FullCar::new(
            &params,
            crate::vehicle::ModelOptions::default(),
        )
        .unwrap();
        let body = BodyMotions::of(&car).unwrap();
        assert_eq!(body.count, 3);
        assert_eq!(body.lever[1], car.pitch_lever);
        assert_eq!(body.lever[2], car.roll_lever);
        assert_eq!(body.inv_inertia[2], car.inv_roll_inertia);
        assert!(car.has_anti_roll);
    }

    #[test]
    fn wrong_actions_are_errors_naming_the_parameter() {
        let config = config(ModelKind::Half, &[("episode_duration", Value::Float(0.1))]);
        let mut episode = ClairvoyantEpisode::new(config, 0).unwrap();
        assert_eq!(episode.forward(&[1.0; 3]).unwrap_err().name, "actions");
        let mut x = vec![1000.0; 20];
        x[5] = f64::NAN;
        assert_eq!(episode.forward(&x).unwrap_err().name, "actions");
        let mut g = vec![0.0; 3];
        assert_eq!(
            episode
                .return_and_gradient(&[1000.0; 20], &mut g)
                .unwrap_err()
                .name,
            "gradient"
        );
    }
}
