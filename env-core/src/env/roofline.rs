//! The arithmetic of a control step, counted: how many floating-point operations one
//! sub-environment's physics substep costs, phase by phase, for the compute bound of the
//! throughput report (`python -m benches.throughput`, `throughput --ops`).
//!
//! The generic code (equations of motion, RK4, damper, metrics) is counted by running it once
//! on [`Counted`], a [`Real`] that counts every operation it performs; the two loops written on
//! plain lanes (the road interpolation and the reward's sums) are counted by hand below. One
//! operation is one lane of one vector instruction: an add, subtract, multiply, divide,
//! negation, absolute value, comparison, select, or a max/min (which compiles to one `vmaxpd`).
//! An add or subtract taking a product as an operand is also counted as *fusable*: with fused
//! multiply-adds (which the engine never forms, for bit-identity) the pair would be one
//! instruction, so `ops - fusable` is the count with FMA (an upper bound of what fusion saves:
//! a product used by two adds is counted twice).

use std::cell::Cell;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use super::shared::Shared;
use crate::integrate::{StageTime, rk4_advance};
use crate::metrics::{Accumulator, WkState};
use crate::real::Real;
use crate::vehicle::{Outputs, Vehicle};

thread_local! {
    /// (operations, fusable adds) counted on this thread.
    static COUNT: Cell<(u64, u64)> = const { Cell::new((0, 0)) };
}

fn tally(fusable: bool) {
    COUNT.with(|c| {
        let (ops, fused) = c.get();
        c.set((ops + 1, fused + u64::from(fusable)));
    });
}

/// The operations counted on this thread since the last call, and the fusable ones among them.
fn take_count() -> (u64, u64) {
    COUNT.with(|c| c.replace((0, 0)))
}

/// A scalar that counts the operations done on it. `product` marks the result of a multiply,
/// so that an add consuming it is counted as fusable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Counted {
    value: f64,
    product: bool,
}

impl Counted {
    fn of(value: f64) -> Self {
        Self {
            value,
            product: false,
        }
    }
}

macro_rules! counted_additive {
    ($trait:ident, $method:ident, $op:tt, $assign_trait:ident, $assign_method:ident) => {
        impl $trait for Counted {
            type Output = Self;
            fn $method(self, rhs: Self) -> Self {
                tally(self.product || rhs.product);
                Self::of(self.value $op rhs.value)
            }
        }
        impl $trait<f64> for Counted {
            type Output = Self;
            fn $method(self, rhs: f64) -> Self {
                tally(self.product);
                Self::of(self.value $op rhs)
            }
        }
        impl $assign_trait for Counted {
            fn $assign_method(&mut self, rhs: Self) {
                *self = *self $op rhs;
            }
        }
    };
}
counted_additive!(Add, add, +, AddAssign, add_assign);
counted_additive!(Sub, sub, -, SubAssign, sub_assign);

impl Mul for Counted {
    type Output = Self;
    fn mul(self, rhs: Self) -> Self {
        tally(false);
        Self {
            value: self.value * rhs.value,
            product: true,
        }
    }
}
impl Mul<f64> for Counted {
    type Output = Self;
    fn mul(self, rhs: f64) -> Self {
        self * Self::of(rhs)
    }
}
impl MulAssign for Counted {
    fn mul_assign(&mut self, rhs: Self) {
        *self = *self * rhs;
    }
}
impl Div for Counted {
    type Output = Self;
    fn div(self, rhs: Self) -> Self {
        tally(false);
        Self::of(self.value / rhs.value)
    }
}
impl Neg for Counted {
    type Output = Self;
    fn neg(self) -> Self {
        tally(false);
        Self::of(-self.value)
    }
}

impl Real for Counted {
    type Mask = bool;
    const LANES: usize = 1;
    fn splat(x: f64) -> Self {
        Self::of(x)
    }
    fn lane(self, _i: usize) -> f64 {
        self.value
    }
    fn set_lane(&mut self, _i: usize, x: f64) {
        *self = Self::of(x);
    }
    fn gt(self, other: Self) -> bool {
        tally(false);
        self.value > other.value
    }
    fn ge(self, other: Self) -> bool {
        tally(false);
        self.value >= other.value
    }
    fn lt(self, other: Self) -> bool {
        tally(false);
        self.value < other.value
    }
    fn le(self, other: Self) -> bool {
        tally(false);
        self.value <= other.value
    }
    fn and(a: bool, b: bool) -> bool {
        tally(false);
        a & b
    }
    fn or(a: bool, b: bool) -> bool {
        tally(false);
        a | b
    }
    fn select(mask: bool, a: Self, b: Self) -> Self {
        tally(false);
        if mask { a } else { b }
    }
    fn max(self, other: Self) -> Self {
        tally(false);
        if self.value > other.value {
            self
        } else {
            other
        }
    }
    fn min(self, other: Self) -> Self {
        tally(false);
        if self.value < other.value {
            self
        } else {
            other
        }
    }
    fn abs(self) -> Self {
        tally(false);
        Self::of(self.value.abs())
    }
}

/// The operations of one phase per sub-environment and physics substep.
#[derive(Clone, Debug, PartialEq)]
pub struct PhaseCount {
    /// What the phase is.
    pub phase: &'static str,
    /// Operations (one lane of one vector instruction each), without FMA.
    pub ops: f64,
    /// How many of them an FMA would fold into a multiply.
    pub fusable: f64,
}

/// Operations of the hand-written interpolation per road height (`road_sampling.rs`):
/// u = start + k * advance (2), floor (1), u - floor (1), h1 - h0 (1), the product and the sum
/// (2). (The index arithmetic and the loads are integer work.)
const OPS_PER_ROAD_HEIGHT: (f64, f64) = (7.0, 2.0);

/// The operations `run` performs, `per_substep` times per physics substep, as the count of
/// `phase`.
fn count(phase: &'static str, per_substep: f64, run: impl FnOnce()) -> PhaseCount {
    take_count();
    run();
    let (ops, fusable) = take_count();
    PhaseCount {
        phase,
        ops: ops as f64 * per_substep,
        fusable: fusable as f64 * per_substep,
    }
}

impl<const W: usize, const S: usize> Shared<W, S> {
    /// The operations of one sub-environment's physics substep, phase by phase, in this
    /// configuration (the per-control-step observation spread over the substeps; the commands'
    /// clipping, once per control step, is not counted).
    pub(super) fn operation_counts(&self) -> Vec<PhaseCount> {
        let substeps = self.config.substeps as f64;
        let car = &self.car;
        // A state off equilibrium (the counts do not depend on the values: the code has no
        // data-dependent branches, only selects).
        let state: [Counted; S] = std::array::from_fn(|k| Counted::of(1e-3 * (k as f64 + 1.0)));
        let coefficient: [Counted; W] = std::array::from_fn(|w| Counted::of(self.damper.c_max[w]));
        let road: [Counted; W] = std::array::from_fn(|w| Counted::of(2e-3 * w as f64));
        let mut out = Outputs::zeroed();
        let damper = count("damper (command lag)", 1.0, || {
            let mut held = coefficient;
            let _ = self.damper.respond(&mut held, &coefficient);
        });
        let stage_1 = count("equations of motion with outputs (stage 1)", 1.0, || {
            let _ = car.eval_into(&state, &coefficient, &road, &mut out);
        });
        let stages_2_to_4 = count("equations of motion (stages 2-4)", 3.0, || {
            let _ = car.derivative(&state, &coefficient, &road);
        });
        let k1 = car.derivative(&state, &coefficient, &road);
        // RK4: the stage states and the combination, with the derivatives not counted (the
        // stage closure returns k1 again without evaluating).
        let rk4 = count("RK4 stage states and combination", 1.0, || {
            let mut next = state;
            rk4_advance(&mut next, &k1, self.physics_dt, |_, _: StageTime| k1);
        });
        let wk = count("ISO 2631 Wk filter (heave)", 1.0, || {
            let _ = self.metrics.wk.filter(&mut WkState::new(), out.heave_acc);
        });
        let mut metrics = count("metrics: sums, peaks, counters", 1.0, || {
            let (pitch, roll) = (
                Vehicle::<W, S>::pitch_of(&state),
                Vehicle::<W, S>::roll_of(&state),
            );
            let _ = Accumulator::<Counted, W>::new().push(
                &self.metrics,
                &self.car.lane_constants(),
                &out,
                state[0],
                pitch,
                roll,
            );
        });
        // The push includes the Wk filter, counted on its own.
        metrics.ops -= wk.ops;
        metrics.fusable -= wk.fusable;
        // The reward: the five squares summed per substep (chunk.rs).
        let reward = PhaseCount {
            phase: "reward sums",
            ops: 5.0,
            fusable: 0.0,
        };
        // 2 * substeps + 1 heights per wheel and control step.
        let heights = W as f64 * (2.0 * substeps + 1.0) / substeps;
        let road_interpolation = PhaseCount {
            phase: "road interpolation",
            ops: OPS_PER_ROAD_HEIGHT.0 * heights,
            fusable: OPS_PER_ROAD_HEIGHT.1 * heights,
        };
        // Per control step: the observation's evaluation at the step's end.
        let observation = count("observation (per control step)", 1.0 / substeps, || {
            let _ = car.eval_into(&state, &coefficient, &road, &mut out);
        });
        vec![
            damper,
            stage_1,
            stages_2_to_4,
            rk4,
            wk,
            metrics,
            reward,
            road_interpolation,
            observation,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{AutoresetMode, EnvConfig, EnvKind, ModelKind, new_engine};

    fn counts(model: ModelKind) -> Vec<PhaseCount> {
        let config =
            EnvConfig::from_keywords(model, EnvKind::Vector, vec![], AutoresetMode::NextStep)
                .expect("defaults")
                .config;
        new_engine(config, 1, 1, 0)
            .expect("engine")
            .operation_counts()
    }

    fn phase<'a>(counts: &'a [PhaseCount], name: &str) -> &'a PhaseCount {
        counts
            .iter()
            .find(|c| c.phase.starts_with(name))
            .expect("phase")
    }

    /// The counts agree with the equations counted by hand. Half car, per evaluation: per
    /// wheel the mount displacement and velocity (2 + 2), stroke and stroke velocity (1 + 1),
    /// damper force (1), suspension force (2, plus 1 adding the disabled bump stop's zero),
    /// tyre force (3: difference, product, lift-off floor), wheel acceleration (2), heave force
    /// and pitch moment (1 + 2): 18 per wheel, then heave and pitch accelerations (2): 38, of
    /// which 10 fusable (the mount terms, the suspension force, the pitch moment). RK4 over 8
    /// states: 3 stage states of 2 each and a combination of 6, 96. The quarter car: 13 (no
    /// mount terms, no pitch).
    #[test]
    fn the_counts_are_the_hand_counts() {
        let half = counts(ModelKind::Half);
        let eom = phase(&half, "equations of motion (stages");
        assert_eq!((eom.ops, eom.fusable), (3.0 * 38.0, 3.0 * 10.0));
        assert_eq!(phase(&half, "RK4").ops, 96.0);
        // With outputs: the body acceleration at each mount (2 per wheel).
        assert_eq!(phase(&half, "equations of motion with").ops, 42.0);
        let quarter = counts(ModelKind::Quarter);
        assert_eq!(
            phase(&quarter, "equations of motion (stages").ops,
            3.0 * 13.0
        );
        // The Wk filter: 4 biquad sections of 9 operations.
        assert_eq!(phase(&quarter, "ISO 2631").ops, 36.0);
        let full = counts(ModelKind::Full);
        let total = |c: &[PhaseCount]| c.iter().map(|p| p.ops).sum::<f64>();
        assert!(total(&full) > 1.9 * total(&half) && total(&half) > 1.8 * total(&quarter));
    }

    #[test]
    fn counted_counts_each_operation_and_fusable_adds() {
        take_count();
        let (a, b) = (Counted::of(2.0), Counted::of(3.0));
        let c = a * b + a; // a multiply and a fusable add
        let d = (c - b).max(a); // a subtract and a max
        assert_eq!(d.value, 5.0);
        assert_eq!(take_count(), (4, 1));
    }
}
