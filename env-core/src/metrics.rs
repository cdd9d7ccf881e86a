//! Ride and road-holding metrics: RMS and peak accelerations, the ISO 2631-1 Wk-weighted RMS
//! heave acceleration, RMS jerk, dynamic tyre load, lift-off and over-travel fractions, stroke,
//! body displacement, energy dissipated by the dampers, settling time and the thesis'
//! transmissibility of acceleration.
//!
//! [`Accumulator`] is fed one sample per integration step, by `simulate()` and by the batched
//! environments alike, so both report the same numbers for the same motion.

use realfft::RealFftPlanner;

use crate::real::Real;
use crate::vehicle::{BodyMotion, LaneConstants, ModelKind, ModelShape, ModelVisitor, Outputs};

/// One second-order section y = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Biquad {
    /// Numerator coefficients.
    pub b: [f64; 3],
    /// Denominator coefficients a1, a2 (a0 normalised to 1).
    pub a: [f64; 2],
}

impl Biquad {
    const IDENTITY: Self = Self {
        b: [1.0, 0.0, 0.0],
        a: [0.0, 0.0],
    };

    /// Bilinear transform of the analog section (n0 + n1 s + n2 s^2) / (d0 + d1 s + d2 s^2),
    /// prewarped to be exact at `prewarp` rad/s, for sample rate `fs` (Hz).
    pub fn bilinear(numerator: [f64; 3], denominator: [f64; 3], prewarp: f64, fs: f64) -> Self {
        let k = prewarp / (prewarp / (2.0 * fs)).tan();
        let map = |c: [f64; 3]| {
            [
                c[0] + c[1] * k + c[2] * k * k,
                2.0 * c[0] - 2.0 * c[2] * k * k,
                c[0] - c[1] * k + c[2] * k * k,
            ]
        };
        let b = map(numerator);
        let a = map(denominator);
        Self {
            b: [b[0] / a[0], b[1] / a[0], b[2] / a[0]],
            a: [a[1] / a[0], a[2] / a[0]],
        }
    }
}

/// The ISO 2631-1 Wk frequency weighting (vertical, seated) discretised at a sample rate.
///
/// Wk = band limiting (2nd-order Butterworth high-pass at 0.4 Hz and low-pass at 100 Hz) x
/// acceleration-velocity transition (f3 = f4 = 12.5 Hz, Q4 = 0.63) x upward step
/// (f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91), each section mapped by the bilinear
/// transform prewarped at its own corner frequency. If the sample rate is too low to hold the
/// 100 Hz low-pass (fs < 250 Hz) that section is left out: the sampled signal holds no content
/// above fs/2 anyway.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WkFilter {
    sections: [Biquad; 4],
}

/// Filter state of a [`WkFilter`] (transposed direct form II, two values per section).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WkState<T> {
    z: [[T; 2]; 4],
}

impl<T: Real> WkState<T> {
    /// At rest.
    pub fn new() -> Self {
        Self {
            z: [[T::splat(0.0); 2]; 4],
        }
    }
}

impl<T: Real> Default for WkState<T> {
    fn default() -> Self {
        Self::new()
    }
}

const TWO_PI: f64 = 2.0 * std::f64::consts::PI;
const WK_F1: f64 = 0.4;
const WK_F2: f64 = 100.0;
const WK_F3: f64 = 12.5;
const WK_F4: f64 = 12.5;
const WK_Q4: f64 = 0.63;
const WK_F5: f64 = 2.37;
const WK_Q5: f64 = 0.91;
const WK_F6: f64 = 3.35;
const WK_Q6: f64 = 0.91;
const BUTTERWORTH_Q: f64 = std::f64::consts::FRAC_1_SQRT_2;

fn wk_analog_sections() -> [([f64; 3], [f64; 3], f64); 4] {
    let (w1, w2, w3, w4, w5, w6) = (
        TWO_PI * WK_F1,
        TWO_PI * WK_F2,
        TWO_PI * WK_F3,
        TWO_PI * WK_F4,
        TWO_PI * WK_F5,
        TWO_PI * WK_F6,
    );
    let gain = (w5 / w6) * (w5 / w6);
    [
        // High-pass s^2 / (s^2 + w1/Q s + w1^2).
        ([0.0, 0.0, 1.0], [w1 * w1, w1 / BUTTERWORTH_Q, 1.0], w1),
        // Low-pass w2^2 / (s^2 + w2/Q s + w2^2).
        ([w2 * w2, 0.0, 0.0], [w2 * w2, w2 / BUTTERWORTH_Q, 1.0], w2),
        // Transition (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2).
        (
            [1.0, 1.0 / w3, 0.0],
            [1.0, 1.0 / (WK_Q4 * w4), 1.0 / (w4 * w4)],
            w4,
        ),
        // Upward step (w5/w6)^2 (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2).
        (
            [gain, gain / (WK_Q5 * w5), gain / (w5 * w5)],
            [1.0, 1.0 / (WK_Q6 * w6), 1.0 / (w6 * w6)],
            (w5 * w6).sqrt(),
        ),
    ]
}

/// |Wk(f)| of the continuous-time weighting (the reference of the tests).
#[cfg(test)]
pub fn wk_magnitude(f: f64) -> f64 {
    let s = realfft::num_complex::Complex::new(0.0, TWO_PI * f);
    wk_analog_sections()
        .iter()
        .map(|(n, d, _)| {
            ((n[0] + n[1] * s + n[2] * s * s) / (d[0] + d[1] * s + d[2] * s * s)).norm()
        })
        .product()
}

impl WkFilter {
    /// Discretise Wk for samples `dt` seconds apart.
    pub fn new(dt: f64) -> Self {
        let fs = 1.0 / dt;
        let mut sections = [Biquad::IDENTITY; 4];
        for (i, (n, d, warp)) in wk_analog_sections().into_iter().enumerate() {
            let is_low_pass = i == 1;
            if !(is_low_pass && fs < 2.5 * WK_F2) {
                sections[i] = Biquad::bilinear(n, d, warp, fs);
            }
        }
        Self { sections }
    }

    /// Filter one sample.
    #[inline(always)]
    pub fn filter<T: Real>(&self, state: &mut WkState<T>, x: T) -> T {
        let mut v = x;
        for (section, z) in self.sections.iter().zip(state.z.iter_mut()) {
            let y = v * section.b[0] + z[0];
            z[0] = v * section.b[1] - y * section.a[0] + z[1];
            z[1] = v * section.b[2] - y * section.a[1];
            v = y;
        }
        v
    }
}

/// Constants the accumulator needs besides the samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetricConstants<const W: usize> {
    /// Sample interval (s).
    pub dt: f64,
    /// The discretised Wk weighting for `dt`.
    pub wk: WkFilter,
}

/// Running sums and peaks over a run or an episode, generic over lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accumulator<T, const W: usize> {
    samples: T,
    has_previous: T,
    previous_heave_acc: T,
    sum_heave_acc_sq: T,
    peak_heave_acc: T,
    sum_pitch_acc_sq: T,
    peak_pitch_acc: T,
    sum_roll_acc_sq: T,
    peak_roll_acc: T,
    sum_weighted_heave_sq: T,
    sum_jerk_sq: T,
    peak_heave: T,
    peak_pitch: T,
    peak_roll: T,
    sum_wheel_acc_sq: [T; W],
    peak_wheel_acc: [T; W],
    sum_tire_ratio_sq: [T; W],
    liftoff_samples: [T; W],
    sum_stroke_sq: [T; W],
    peak_stroke: [T; W],
    overtravel_samples: [T; W],
    dissipated_energy: T,
    wk: WkState<T>,
}

impl<T: Real, const W: usize> Default for Accumulator<T, W> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real, const W: usize> Accumulator<T, W> {
    /// Empty.
    pub fn new() -> Self {
        let z = T::splat(0.0);
        Self {
            samples: z,
            has_previous: z,
            previous_heave_acc: z,
            sum_heave_acc_sq: z,
            peak_heave_acc: z,
            sum_pitch_acc_sq: z,
            peak_pitch_acc: z,
            sum_roll_acc_sq: z,
            peak_roll_acc: z,
            sum_weighted_heave_sq: z,
            sum_jerk_sq: z,
            peak_heave: z,
            peak_pitch: z,
            peak_roll: z,
            sum_wheel_acc_sq: [z; W],
            peak_wheel_acc: [z; W],
            sum_tire_ratio_sq: [z; W],
            liftoff_samples: [z; W],
            sum_stroke_sq: [z; W],
            peak_stroke: [z; W],
            overtravel_samples: [z; W],
            dissipated_energy: z,
            wk: WkState::new(),
        }
    }

    /// The state of its ISO 2631-1 Wk filter.
    pub fn wk(&self) -> WkState<T> {
        self.wk
    }

    /// Add one sample: the outputs of an evaluation at the start of a step and the body heave,
    /// pitch and roll there, with the vehicle's static tyre loads from `vehicle`. Returns the sample's squares the reward is made of (in
    /// `RewardWeights::NAMES` order): the Wk-weighted heave acceleration squared, the pitch and
    /// the roll acceleration squared, the sum over the wheels of the dynamic tyre load ratio
    /// squared, and the sum of the stroke squared (m^2).
    #[inline(always)]
    pub fn push(
        &mut self,
        k: &MetricConstants<W>,
        vehicle: &LaneConstants<T, W>,
        out: &Outputs<T, W>,
        heave: T,
        pitch: T,
        roll: T,
    ) -> [T; 5] {
        let one = T::splat(1.0);
        let zero = T::splat(0.0);
        self.samples += one;
        let a = out.heave_acc;
        self.sum_heave_acc_sq += a * a;
        self.peak_heave_acc = self.peak_heave_acc.max(a.abs());
        let pitch_sq = out.pitch_acc * out.pitch_acc;
        self.sum_pitch_acc_sq += pitch_sq;
        self.peak_pitch_acc = self.peak_pitch_acc.max(out.pitch_acc.abs());
        let roll_sq = out.roll_acc * out.roll_acc;
        self.sum_roll_acc_sq += roll_sq;
        self.peak_roll_acc = self.peak_roll_acc.max(out.roll_acc.abs());
        let weighted = k.wk.filter(&mut self.wk, a);
        let weighted_sq = weighted * weighted;
        self.sum_weighted_heave_sq += weighted_sq;
        let jerk = (a - self.previous_heave_acc) * (1.0 / k.dt);
        self.sum_jerk_sq += jerk * jerk * self.has_previous;
        self.previous_heave_acc = a;
        self.has_previous = one;
        self.peak_heave = self.peak_heave.max(heave.abs());
        self.peak_pitch = self.peak_pitch.max(pitch.abs());
        self.peak_roll = self.peak_roll.max(roll.abs());
        let mut power = zero;
        let mut tyre_sq = zero;
        let mut stroke_sq = zero;
        for w in 0..W {
            let wa = out.wheel_acc[w];
            self.sum_wheel_acc_sq[w] += wa * wa;
            self.peak_wheel_acc[w] = self.peak_wheel_acc[w].max(wa.abs());
            let ratio = out.tire_force[w] * vehicle.inv_static_load[w];
            let ratio_sq = ratio * ratio;
            self.sum_tire_ratio_sq[w] += ratio_sq;
            tyre_sq += ratio_sq;
            self.liftoff_samples[w] +=
                T::select(out.tire_force[w].le(-vehicle.static_load[w]), one, zero);
            let stroke = out.kinematics.stroke[w];
            let square = stroke * stroke;
            self.sum_stroke_sq[w] += square;
            stroke_sq += square;
            self.peak_stroke[w] = self.peak_stroke[w].max(stroke.abs());
            let beyond = T::or(
                stroke.gt(vehicle.bump_stop_upper[w]),
                stroke.lt(vehicle.bump_stop_lower[w]),
            );
            self.overtravel_samples[w] += T::select(beyond, one, zero);
            power += out.damper_force[w] * out.kinematics.stroke_velocity[w];
        }
        self.dissipated_energy += power * k.dt;
        [weighted_sq, pitch_sq, roll_sq, tyre_sq, stroke_sq]
    }

    /// The metrics of lane `lane`.
    pub fn summary(&self, lane: usize, k: &MetricConstants<W>) -> Metrics<W> {
        let n = self.samples.lane(lane).max(1.0);
        let rms = |sum: T| (sum.lane(lane) / n).sqrt();
        let jerk_n = (self.samples.lane(lane) - 1.0).max(1.0);
        let tyre_total: f64 = (0..W).map(|w| self.sum_tire_ratio_sq[w].lane(lane)).sum();
        Metrics {
            samples: self.samples.lane(lane) as u64,
            duration: self.samples.lane(lane) * k.dt,
            heave_acc_rms: rms(self.sum_heave_acc_sq),
            heave_acc_peak: self.peak_heave_acc.lane(lane),
            pitch_acc_rms: rms(self.sum_pitch_acc_sq),
            pitch_acc_peak: self.peak_pitch_acc.lane(lane),
            roll_acc_rms: rms(self.sum_roll_acc_sq),
            roll_acc_peak: self.peak_roll_acc.lane(lane),
            iso_weighted_heave_rms: rms(self.sum_weighted_heave_sq),
            heave_jerk_rms: (self.sum_jerk_sq.lane(lane) / jerk_n).sqrt(),
            heave_peak: self.peak_heave.lane(lane),
            pitch_peak: self.peak_pitch.lane(lane),
            roll_peak: self.peak_roll.lane(lane),
            wheel_acc_rms: std::array::from_fn(|w| rms(self.sum_wheel_acc_sq[w])),
            wheel_acc_peak: std::array::from_fn(|w| self.peak_wheel_acc[w].lane(lane)),
            tyre_load_ratio_rms: (tyre_total / (n * W as f64)).sqrt(),
            tyre_load_ratio_rms_per_wheel: std::array::from_fn(|w| rms(self.sum_tire_ratio_sq[w])),
            liftoff_fraction: std::array::from_fn(|w| self.liftoff_samples[w].lane(lane) / n),
            stroke_rms: std::array::from_fn(|w| rms(self.sum_stroke_sq[w])),
            stroke_peak: std::array::from_fn(|w| self.peak_stroke[w].lane(lane)),
            overtravel_fraction: std::array::from_fn(|w| self.overtravel_samples[w].lane(lane) / n),
            dissipated_energy: self.dissipated_energy.lane(lane),
        }
    }

    /// Visit every running value, in a fixed order.
    fn for_each_value(&mut self, mut f: impl FnMut(&mut T)) {
        for v in [
            &mut self.samples,
            &mut self.has_previous,
            &mut self.previous_heave_acc,
            &mut self.sum_heave_acc_sq,
            &mut self.peak_heave_acc,
            &mut self.sum_pitch_acc_sq,
            &mut self.peak_pitch_acc,
            &mut self.sum_weighted_heave_sq,
            &mut self.sum_jerk_sq,
            &mut self.peak_heave,
            &mut self.peak_pitch,
            &mut self.dissipated_energy,
            &mut self.sum_roll_acc_sq,
            &mut self.peak_roll_acc,
            &mut self.peak_roll,
        ] {
            f(v);
        }
        for array in [
            &mut self.sum_wheel_acc_sq,
            &mut self.peak_wheel_acc,
            &mut self.sum_tire_ratio_sq,
            &mut self.liftoff_samples,
            &mut self.sum_stroke_sq,
            &mut self.peak_stroke,
            &mut self.overtravel_samples,
        ] {
            array.iter_mut().for_each(&mut f);
        }
        self.wk.z.iter_mut().flatten().for_each(f);
    }

    /// Reset lane `lane` to empty (every running value starts at zero).
    pub fn clear_lane(&mut self, lane: usize) {
        self.for_each_value(|v| v.set_lane(lane, 0.0));
    }

    /// The running values of lane `lane` (for saving an environment).
    pub fn lane_values(&mut self, lane: usize) -> Vec<f64> {
        let mut out = Vec::new();
        self.for_each_value(|v| out.push(v.lane(lane)));
        out
    }

    /// Restore lane `lane` from [`Accumulator::lane_values`]; false if the length is wrong.
    pub fn set_lane_values(&mut self, lane: usize, values: &[f64]) -> bool {
        let mut count = 0;
        self.for_each_value(|_| count += 1);
        if count != values.len() {
            return false;
        }
        let mut k = 0;
        self.for_each_value(|v| {
            v.set_lane(lane, values[k]);
            k += 1;
        });
        true
    }
}

/// Metrics of one run or episode. Per-wheel arrays are front first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics<const W: usize> {
    /// Number of samples.
    pub samples: u64,
    /// Time covered (s).
    pub duration: f64,
    /// RMS body heave acceleration (m/s^2).
    pub heave_acc_rms: f64,
    /// Peak |heave acceleration| (m/s^2).
    pub heave_acc_peak: f64,
    /// RMS pitch acceleration (rad/s^2).
    pub pitch_acc_rms: f64,
    /// Peak |pitch acceleration| (rad/s^2).
    pub pitch_acc_peak: f64,
    /// RMS roll acceleration (rad/s^2).
    pub roll_acc_rms: f64,
    /// Peak |roll acceleration| (rad/s^2).
    pub roll_acc_peak: f64,
    /// ISO 2631-1 Wk-weighted RMS heave acceleration (m/s^2).
    pub iso_weighted_heave_rms: f64,
    /// RMS heave jerk (m/s^3).
    pub heave_jerk_rms: f64,
    /// Peak |body heave displacement| (m).
    pub heave_peak: f64,
    /// Peak |pitch angle| (rad).
    pub pitch_peak: f64,
    /// Peak |roll angle| (rad).
    pub roll_peak: f64,
    /// RMS wheel (unsprung) acceleration (m/s^2).
    pub wheel_acc_rms: [f64; W],
    /// Peak |wheel acceleration| (m/s^2).
    pub wheel_acc_peak: [f64; W],
    /// RMS of dynamic tyre load over static load, pooled over the wheels (-).
    pub tyre_load_ratio_rms: f64,
    /// The same per wheel (-).
    pub tyre_load_ratio_rms_per_wheel: [f64; W],
    /// Fraction of the time the tyre is off the ground (-).
    pub liftoff_fraction: [f64; W],
    /// RMS stroke (m).
    pub stroke_rms: [f64; W],
    /// Peak |stroke| (m).
    pub stroke_peak: [f64; W],
    /// Fraction of the time |stroke| exceeds the travel limit (bump-stop contact) (-).
    pub overtravel_fraction: [f64; W],
    /// Energy dissipated by all dampers (J); never negative.
    pub dissipated_energy: f64,
}

impl<const W: usize> Metrics<W> {
    /// The names [`Metrics::to_pairs`] produces for `shape` (whose `wheels` is `W`), in order.
    pub fn names_of(shape: &ModelShape) -> Vec<String> {
        let z = [0.0; W];
        let zero = Self {
            samples: 0,
            duration: 0.0,
            heave_acc_rms: 0.0,
            heave_acc_peak: 0.0,
            pitch_acc_rms: 0.0,
            pitch_acc_peak: 0.0,
            roll_acc_rms: 0.0,
            roll_acc_peak: 0.0,
            iso_weighted_heave_rms: 0.0,
            heave_jerk_rms: 0.0,
            heave_peak: 0.0,
            pitch_peak: 0.0,
            roll_peak: 0.0,
            wheel_acc_rms: z,
            wheel_acc_peak: z,
            tyre_load_ratio_rms: 0.0,
            tyre_load_ratio_rms_per_wheel: z,
            liftoff_fraction: z,
            stroke_rms: z,
            stroke_peak: z,
            overtravel_fraction: z,
            dissipated_energy: 0.0,
        };
        zero.to_pairs(shape).into_iter().map(|p| p.0).collect()
    }

    /// Flat list of (name, value) for a model of `shape` (whose `wheels` is `W`): per-wheel
    /// entries carry the corner's suffix (`_front`, `_rear`; none with one wheel), pitch entries
    /// only with a pitching body; `stroke_peak`, `liftoff_fraction` and `overtravel_fraction`
    /// also appear as the maximum over the wheels.
    pub fn to_pairs(self, shape: &ModelShape) -> Vec<(String, f64)> {
        let pitch = shape.has(BodyMotion::Pitch);
        let roll = shape.has(BodyMotion::Roll);
        let several = W > 1;
        let mut out: Vec<(String, f64)> = vec![
            ("duration".into(), self.duration),
            ("heave_acc_rms".into(), self.heave_acc_rms),
            ("heave_acc_peak".into(), self.heave_acc_peak),
        ];
        if pitch {
            out.push(("pitch_acc_rms".into(), self.pitch_acc_rms));
            out.push(("pitch_acc_peak".into(), self.pitch_acc_peak));
        }
        if roll {
            out.push(("roll_acc_rms".into(), self.roll_acc_rms));
            out.push(("roll_acc_peak".into(), self.roll_acc_peak));
        }
        out.extend([
            ("iso_weighted_heave_rms".into(), self.iso_weighted_heave_rms),
            ("heave_jerk_rms".into(), self.heave_jerk_rms),
            ("heave_peak".into(), self.heave_peak),
        ]);
        if pitch {
            out.push(("pitch_peak".into(), self.pitch_peak));
        }
        if roll {
            out.push(("roll_peak".into(), self.roll_peak));
        }
        out.push(("tyre_load_ratio_rms".into(), self.tyre_load_ratio_rms));
        let max = |a: &[f64; W]| a.iter().cloned().fold(0.0, f64::max);
        out.push(("stroke_peak".into(), max(&self.stroke_peak)));
        out.push(("liftoff_fraction".into(), max(&self.liftoff_fraction)));
        out.push(("overtravel_fraction".into(), max(&self.overtravel_fraction)));
        out.push(("dissipated_energy".into(), self.dissipated_energy));
        for (w, suffix) in shape.corner_suffixes.iter().enumerate() {
            out.extend([
                (format!("wheel_acc_rms{suffix}"), self.wheel_acc_rms[w]),
                (format!("wheel_acc_peak{suffix}"), self.wheel_acc_peak[w]),
                (format!("stroke_rms{suffix}"), self.stroke_rms[w]),
            ]);
            if several {
                out.extend([
                    (
                        format!("tyre_load_ratio_rms{suffix}"),
                        self.tyre_load_ratio_rms_per_wheel[w],
                    ),
                    (format!("stroke_peak{suffix}"), self.stroke_peak[w]),
                    (
                        format!("liftoff_fraction{suffix}"),
                        self.liftoff_fraction[w],
                    ),
                    (
                        format!("overtravel_fraction{suffix}"),
                        self.overtravel_fraction[w],
                    ),
                ]);
            }
        }
        out
    }
}

/// The names of a model's metrics ([`Metrics::to_pairs`]), in order.
pub fn metric_names(model: ModelKind) -> Vec<String> {
    struct Names(ModelKind);
    impl ModelVisitor for Names {
        type Output = Vec<String>;
        fn visit<const W: usize, const S: usize>(self) -> Vec<String> {
            Metrics::<W>::names_of(self.0.shape())
        }
    }
    model.dispatch(Names(model))
}

/// Settling time (s) of a response that starts at t = 0: the earliest time after which
/// |signal| stays within `fraction` of its peak |signal| until the end of the record.
/// 0 for a signal that is identically zero; NaN if the last sample is still outside the band
/// (not settled within the record).
pub fn settling_time(signal: &[f64], dt: f64, fraction: f64) -> f64 {
    let peak = signal.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if peak == 0.0 {
        return 0.0;
    }
    let band = fraction * peak;
    match signal.iter().rposition(|x| x.abs() > band) {
        None => 0.0,
        Some(i) if i + 1 == signal.len() => f64::NAN,
        Some(i) => (i + 1) as f64 * dt,
    }
}

/// Transmissibility of acceleration (thesis sections 6.2.1.4, 6.3.1.5): |A_s(f)| / |A_u(f)|,
/// the ratio of the amplitude spectra of the sprung (body at the mount) and unsprung (wheel)
/// accelerations, sampled every `dt` s, zero-padded to a power of two. Returns the frequencies
/// (Hz) from the first non-zero bin up to `f_max` and the ratio there (0 where the unsprung
/// spectrum vanishes).
pub fn transmissibility(
    sprung: &[f64],
    unsprung: &[f64],
    dt: f64,
    f_max: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = sprung.len().min(unsprung.len());
    if n < 2 {
        return (Vec::new(), Vec::new());
    }
    let size = n.next_power_of_two();
    let fft = RealFftPlanner::<f64>::new().plan_fft_forward(size);
    let spectrum = |x: &[f64]| {
        let mut buf = vec![0.0; size];
        buf[..n].copy_from_slice(&x[..n]);
        let mut out = fft.make_output_vec();
        fft.process(&mut buf, &mut out)
            .expect("buffer sizes match the plan");
        out
    };
    let s = spectrum(sprung);
    let u = spectrum(unsprung);
    let df = 1.0 / (size as f64 * dt);
    let mut freqs = Vec::new();
    let mut ratio = Vec::new();
    for i in 1..s.len() {
        let f = i as f64 * df;
        if f > f_max {
            break;
        }
        let denominator = u[i].norm();
        freqs.push(f);
        ratio.push(if denominator > 0.0 {
            s[i].norm() / denominator
        } else {
            0.0
        });
    }
    (freqs, ratio)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wk_matches_iso_2631_tabulated_weights() {
        // ISO 2631-1:1997 Table 3, Wk (factor).
        for (f, table) in [
            (0.5, 0.418),
            (1.0, 0.482),
            (2.0, 0.531),
            (4.0, 0.967),
            (8.0, 1.036),
            (16.0, 0.768),
            (31.5, 0.405),
        ] {
            let w = wk_magnitude(f);
            assert!(
                (w - table).abs() / table < 0.02,
                "Wk({f} Hz) = {w}, table {table}"
            );
        }
    }

    #[test]
    fn discrete_wk_reproduces_the_analog_gain() {
        let dt = 1e-3;
        let filter = WkFilter::new(dt);
        for f in [0.5, 1.0, 4.0, 8.0, 16.0, 63.0] {
            let mut state = WkState::<f64>::new();
            let n = (20.0 / dt) as usize;
            let omega = TWO_PI * f;
            let (mut a, mut b, mut count) = (0.0, 0.0, 0.0);
            for k in 0..n {
                let t = k as f64 * dt;
                let y = filter.filter(&mut state, (omega * t).sin());
                if t >= 10.0 {
                    a += y * (omega * t).sin();
                    b += y * (omega * t).cos();
                    count += 1.0;
                }
            }
            let gain = 2.0 * (a * a + b * b).sqrt() / count;
            let expected = wk_magnitude(f);
            assert!(
                (gain - expected).abs() / expected < 0.01,
                "{f} Hz: {gain} vs {expected}"
            );
        }
    }

    #[test]
    fn settling_time_definition() {
        let dt = 0.01;
        let signal: Vec<f64> = (0..1000)
            .map(|k| (-(k as f64) * dt).exp() * (10.0 * k as f64 * dt).cos())
            .collect();
        let ts = settling_time(&signal, dt, 0.05);
        // exp(-t) falls below 5 % at t = 3.0; the cosine's last excursion is a little before.
        assert!(ts > 2.5 && ts <= 3.01, "{ts}");
        assert_eq!(settling_time(&[0.0; 10], dt, 0.05), 0.0);
        assert!(settling_time(&[0.0, 1.0, 0.0, 1.0], dt, 0.05).is_nan());
    }

    #[test]
    fn transmissibility_of_a_scaled_signal_is_the_scale() {
        let dt = 1e-3;
        let u: Vec<f64> = (0..2048)
            .map(|k| ((k as f64) * 0.01).sin() + (k as f64 * 0.37).cos())
            .collect();
        let s: Vec<f64> = u.iter().map(|x| 0.25 * x).collect();
        let (f, t) = transmissibility(&s, &u, dt, 100.0);
        assert!(!f.is_empty() && f.last().unwrap() <= &100.0);
        assert!(t.iter().all(|r| (r - 0.25).abs() < 1e-9));
    }
}
