//! ISO 8608 random road profiles by random-phase spectral synthesis (thesis section 5.5.2).
//!
//! The displacement PSD is `Gd(n) = Gd(n0) (n/n0)^-w` (eq 5.5) with n0 = 0.1 cycles/m. A profile
//! of N samples spaced dx is the sum of eq 5.12,
//! `h(x) = sum_i A_i cos(2 pi n_i x + phi_i)`, `n_i = i/(N dx)`, with uniform random phases; the
//! sum over all i is one inverse real FFT (realfft over rustfft), not N^2 work. The profile is
//! periodic with period N dx.
//!
//! A road is named by a 64-bit key ([`road_key`] of a seed) and is unbounded: [`IsoRoad`] builds
//! it from consecutive blocks, each one such periodic sum drawn from its own random stream of the
//! key, joined by overlap-add with power-complementary windows. So the profile is the same
//! function of distance however much of it is synthesised: a longer run extends the road and
//! never changes what a shorter one saw, whatever the speed or duration.
//!
//! Road classes A..H use the geometric mean of each ISO class, Gd(n0) = 16e-6 * 4^k m^3
//! (A = 16e-6, B = 64e-6, ..., H = 262144e-6). The thesis' eq 5.13, with its integer k = 3..9,
//! is the same sum with Gd(n0) = 2^(2k-1) * 1e-6 (the class upper limits), see
//! [`Iso8608::thesis_k`].

use std::sync::{Arc, Mutex};

use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner};

use rand_chacha::rand_core::SeedableRng;

use crate::error::{Error, Result, require_positive};
use crate::random::{EnvRng, next_u64, rng_from_seed};

/// Reference spatial frequency n0 (cycles/m).
pub const N0: f64 = 0.1;
/// Road class letters, smoothest first.
pub const CLASSES: [char; 8] = ['A', 'B', 'C', 'D', 'E', 'F', 'G', 'H'];

/// How each term's amplitude A_i is obtained from the PSD.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpectralWeighting {
    /// A_i^2 = 2 * (integral of Gd over the bin [n_i - dn/2, n_i + dn/2] cut to the band).
    /// For narrow bins this is eq 5.12; it also gives the exact band variance for short roads,
    /// where Gd varies strongly across the lowest bins. The default.
    BinIntegral,
    /// A_i^2 = 2 dn Gd(n_i) for n_i in the band: eq 5.12 (and eq 5.13) literally.
    PointSample,
}

impl SpectralWeighting {
    /// Parse "bin_integral" / "point_sample".
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "bin_integral" => Ok(Self::BinIntegral),
            "point_sample" => Ok(Self::PointSample),
            other => Err(Error::invalid(
                "spectral_weighting",
                format!("must be \"bin_integral\" or \"point_sample\", got {other:?}"),
            )),
        }
    }
}

/// The displacement PSD of an ISO 8608 road and the band that is synthesised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iso8608 {
    /// Gd(n0), the PSD at n0 = 0.1 cycles/m (m^3).
    pub gd_n0: f64,
    /// Waviness w (the PSD slope); 2 in ISO 8608 and the thesis.
    pub waviness: f64,
    /// Lowest spatial frequency synthesised (cycles/m).
    pub n_min: f64,
    /// Highest spatial frequency synthesised (cycles/m).
    pub n_max: f64,
    /// Amplitude of each term.
    pub weighting: SpectralWeighting,
}

impl Iso8608 {
    /// Default band lower limit (cycles/m).
    pub const DEFAULT_N_MIN: f64 = 0.011;
    /// Default band upper limit (cycles/m).
    pub const DEFAULT_N_MAX: f64 = 2.83;

    /// PSD with the default waviness, band and weighting.
    pub fn with_gd_n0(gd_n0: f64) -> Result<Self> {
        let spec = Self {
            gd_n0,
            waviness: 2.0,
            n_min: Self::DEFAULT_N_MIN,
            n_max: Self::DEFAULT_N_MAX,
            weighting: SpectralWeighting::BinIntegral,
        };
        spec.validate()?;
        Ok(spec)
    }

    /// Geometric-mean Gd(n0) of a road class "A".."H" (m^3).
    pub fn class_gd_n0(class: &str) -> Result<f64> {
        let index = match class.trim() {
            c if c.len() == 1 => CLASSES
                .iter()
                .position(|&k| k.eq_ignore_ascii_case(&c.chars().next().unwrap())),
            _ => None,
        };
        match index {
            Some(i) => Ok(16e-6 * 4f64.powi(i as i32)),
            None => Err(Error::invalid(
                "road_class",
                format!("must be one of A, B, C, D, E, F, G, H, got {class:?}"),
            )),
        }
    }

    /// PSD of road class "A".."H".
    pub fn class(class: &str) -> Result<Self> {
        Self::with_gd_n0(Self::class_gd_n0(class)?)
    }

    /// The thesis' parametrisation, eq 5.13 with integer k = 3..9: Gd(n0) = 2^(2k-1) * 1e-6.
    pub fn thesis_k(k: i64) -> Result<Self> {
        if !(3..=9).contains(&k) {
            return Err(Error::invalid(
                "thesis_k",
                format!("must be an integer from 3 to 9 (eq 5.13), got {k}"),
            ));
        }
        Self::with_gd_n0(2f64.powi(2 * k as i32 - 1) * 1e-6)
    }

    /// Check the PSD parameters.
    pub fn validate(&self) -> Result<()> {
        require_positive("gd_n0", self.gd_n0)?;
        require_positive("waviness", self.waviness)?;
        require_positive("n_min", self.n_min)?;
        require_positive("n_max", self.n_max)?;
        if self.n_min >= self.n_max {
            return Err(Error::invalid(
                "n_min",
                format!("must be < n_max ({}), got {}", self.n_max, self.n_min),
            ));
        }
        Ok(())
    }

    /// Gd(n) (m^3), eq 5.5.
    #[inline]
    pub fn psd(&self, n: f64) -> f64 {
        self.gd_n0 * (n / N0).powf(-self.waviness)
    }

    /// Integral of Gd over [a, b] (m^2), in closed form.
    pub fn band_power(&self, a: f64, b: f64) -> f64 {
        if b <= a {
            return 0.0;
        }
        let scale = self.gd_n0 * N0.powf(self.waviness);
        if (self.waviness - 1.0).abs() < 1e-12 {
            scale * (b / a).ln()
        } else {
            let e = 1.0 - self.waviness;
            scale * (b.powf(e) - a.powf(e)) / e
        }
    }

    /// RMS height of the band-limited profile (m): sqrt(integral of Gd over the band); for
    /// w = 2 this is sqrt(Gd(n0) n0^2 (1/n_min - 1/n_max)).
    pub fn rms(&self) -> f64 {
        self.band_power(self.n_min, self.n_max).sqrt()
    }
}

/// A reusable synthesiser of profiles with a fixed PSD, sample count and spacing.
///
/// Holds the FFT plan and the term amplitudes, so generating a profile costs one inverse real
/// FFT plus one random phase per term. Safe to share between threads; each caller brings its
/// own [`SynthScratch`].
#[derive(Clone)]
pub struct Synthesizer {
    spec: Iso8608,
    n_samples: usize,
    dx: f64,
    /// A_i / 2 for i = 0..=N/2 (the factor 1/2 because the inverse real FFT adds the conjugate).
    half_amplitudes: Vec<f64>,
    first_bin: usize,
    last_bin: usize,
    plan: Arc<dyn ComplexToReal<f64>>,
}

impl std::fmt::Debug for Synthesizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Synthesizer")
            .field("spec", &self.spec)
            .field("n_samples", &self.n_samples)
            .field("dx", &self.dx)
            .finish()
    }
}

/// Per-caller working memory of a [`Synthesizer`] and an [`IsoRoad`].
#[derive(Default)]
pub struct SynthScratch {
    spectrum: Vec<Complex<f64>>,
    second_spectrum: Vec<Complex<f64>>,
    fft: Vec<Complex<f64>>,
    block: Vec<f64>,
    second_block: Vec<f64>,
}

impl Synthesizer {
    /// Prepare the synthesis of `n_samples` heights spaced `dx` metres.
    pub fn new(spec: Iso8608, n_samples: usize, dx: f64) -> Result<Self> {
        spec.validate()?;
        require_positive("road_dx", dx)?;
        if n_samples < 4 {
            return Err(Error::invalid(
                "length",
                format!("must cover at least 4 samples of road_dx, got {n_samples}"),
            ));
        }
        if n_samples > 1 << 28 {
            return Err(Error::invalid(
                "length",
                format!("too long: {n_samples} samples (at most 2^28)"),
            ));
        }
        let nyquist = 0.5 / dx;
        if spec.n_max >= nyquist {
            return Err(Error::invalid(
                "road_dx",
                format!(
                    "must be < 1/(2 n_max) = {} m to resolve n_max = {} cycles/m, got {dx}",
                    0.5 / spec.n_max,
                    spec.n_max
                ),
            ));
        }
        let dn = 1.0 / (n_samples as f64 * dx);
        let half = n_samples / 2;
        let mut half_amplitudes = vec![0.0; half + 1];
        let (mut first_bin, mut last_bin) = (usize::MAX, 0);
        // Bins 1..N/2-1 (never DC, never the Nyquist bin, which has no phase).
        for i in 1..half {
            let centre = i as f64 * dn;
            let power = match spec.weighting {
                SpectralWeighting::BinIntegral => {
                    let lo = (centre - 0.5 * dn).max(spec.n_min);
                    let hi = (centre + 0.5 * dn).min(spec.n_max);
                    spec.band_power(lo, hi)
                }
                SpectralWeighting::PointSample => {
                    if centre >= spec.n_min && centre <= spec.n_max {
                        dn * spec.psd(centre)
                    } else {
                        0.0
                    }
                }
            };
            if power > 0.0 {
                // A_i = sqrt(2 * power) (eqs 5.11-5.12), halved for the Hermitian inverse FFT.
                half_amplitudes[i] = 0.5 * (2.0 * power).sqrt();
                first_bin = first_bin.min(i);
                last_bin = i;
            }
        }
        if first_bin == usize::MAX {
            return Err(Error::invalid(
                "length",
                format!(
                    "the road (N*dx = {} m) is too short to hold any wavelength of the band",
                    n_samples as f64 * dx
                ),
            ));
        }
        let plan = RealFftPlanner::<f64>::new().plan_fft_inverse(n_samples);
        Ok(Self {
            spec,
            n_samples,
            dx,
            half_amplitudes,
            first_bin,
            last_bin,
            plan,
        })
    }

    /// Number of samples per profile.
    pub fn n_samples(&self) -> usize {
        self.n_samples
    }
    /// Sample spacing (m).
    pub fn dx(&self) -> f64 {
        self.dx
    }

    /// Variance of every profile this synthesiser makes (m^2): sum of A_i^2 / 2.
    pub fn variance(&self) -> f64 {
        self.half_amplitudes.iter().map(|h| 2.0 * h * h).sum()
    }

    /// A new profile drawn from a generator seeded with `seed`.
    #[cfg(test)]
    pub fn generate_seeded(&self, seed: u64) -> Vec<f64> {
        let mut out = Vec::new();
        self.generate(
            &mut rng_from_seed(seed),
            &mut SynthScratch::default(),
            &mut out,
        );
        out
    }

    /// Write a new profile (heights in m, `n_samples` of them) into `out`, drawing one uniform
    /// phase per term from `rng` (see [`Phasors`]), lowest spatial frequency first.
    pub fn generate(&self, rng: &mut EnvRng, scratch: &mut SynthScratch, out: &mut Vec<f64>) {
        let mut spectrum = std::mem::take(&mut scratch.spectrum);
        self.random_phase_spectrum(rng, &mut spectrum);
        self.transform(&mut spectrum, scratch, out);
        scratch.spectrum = spectrum;
    }

    /// Write two profiles of the same PSD whose cross-spectrum is `coherence[i]` times their
    /// spectrum at bin i: `first` from `first_rng` exactly as [`Synthesizer::generate`] would,
    /// `second` with the terms `coherence[i] * (first's term) + sqrt(1 - coherence[i]^2) *
    /// (a term of the same amplitude with a phase from `second_rng`)`. `independence[i]` is
    /// `sqrt(1 - coherence[i]^2)`.
    #[allow(clippy::too_many_arguments)]
    pub fn generate_pair(
        &self,
        first_rng: &mut EnvRng,
        second_rng: &mut EnvRng,
        coherence: &[f64],
        independence: &[f64],
        scratch: &mut SynthScratch,
        first: &mut Vec<f64>,
        second: &mut Vec<f64>,
    ) {
        let mut spectrum = std::mem::take(&mut scratch.spectrum);
        let mut second_spectrum = std::mem::take(&mut scratch.second_spectrum);
        self.random_phase_spectrum(first_rng, &mut spectrum);
        self.random_phase_spectrum(second_rng, &mut second_spectrum);
        for i in self.first_bin..=self.last_bin {
            second_spectrum[i] = spectrum[i] * coherence[i] + second_spectrum[i] * independence[i];
        }
        self.transform(&mut spectrum, scratch, first);
        self.transform(&mut second_spectrum, scratch, second);
        scratch.spectrum = spectrum;
        scratch.second_spectrum = second_spectrum;
    }

    /// The spectrum of a profile: amplitude A_i/2 and a uniform random phase from `rng` at each
    /// bin of the band, lowest spatial frequency first; zero elsewhere.
    fn random_phase_spectrum(&self, rng: &mut EnvRng, spectrum: &mut Vec<Complex<f64>>) {
        let half = self.n_samples / 2;
        spectrum.resize(half + 1, Complex::new(0.0, 0.0));
        // The inverse transform uses its input as working memory: zero the bins outside the band
        // every time (those inside are all written below).
        let (below, rest) = spectrum.split_at_mut(self.first_bin);
        for bin in below
            .iter_mut()
            .chain(&mut rest[self.last_bin + 1 - self.first_bin..])
        {
            bin.re = 0.0;
            bin.im = 0.0;
        }
        let phasors = Phasors::get();
        for i in self.first_bin..=self.last_bin {
            let (cos, sin) = phasors.of(next_u64(rng));
            let a = self.half_amplitudes[i];
            spectrum[i] = Complex::new(a * cos, a * sin);
        }
    }

    /// The inverse real FFT of `spectrum` (consumed as working memory) into `out`.
    fn transform(
        &self,
        spectrum: &mut [Complex<f64>],
        scratch: &mut SynthScratch,
        out: &mut Vec<f64>,
    ) {
        // Every output sample is written by the transform.
        out.resize(self.n_samples, 0.0);
        scratch
            .fft
            .resize(self.plan.get_scratch_len(), Complex::new(0.0, 0.0));
        // The DC and Nyquist terms are exactly zero, so the transform cannot fail.
        self.plan
            .process_with_scratch(spectrum, out, &mut scratch.fft)
            .expect("spectrum and output lengths match the plan");
    }

    /// Spatial frequency of bin `i` (cycles/m).
    pub fn bin_frequency(&self, i: usize) -> f64 {
        i as f64 / (self.n_samples as f64 * self.dx)
    }

    /// Number of bins (the half spectrum, DC to Nyquist).
    pub fn bins(&self) -> usize {
        self.n_samples / 2 + 1
    }
}

/// Unit phasors (cos, sin) of uniform random phases, from two tables of 2^12 entries: the phase
/// of a 64-bit draw is 2 pi times its top 24 bits over 2^24 (a grid of 3.7e-7 rad), its phasor
/// the product of the coarse table's entry for the top 12 bits and the fine table's for the
/// next 12 (cos(a + b), sin(a + b) by the angle-sum identities). Four multiplications instead
/// of a sin_cos per term: this was a third of the cost of a road.
struct Phasors {
    coarse: Vec<(f64, f64)>,
    fine: Vec<(f64, f64)>,
}

impl Phasors {
    const BITS: u32 = 12;

    fn get() -> &'static Self {
        static TABLES: std::sync::OnceLock<Phasors> = std::sync::OnceLock::new();
        TABLES.get_or_init(|| {
            let n = 1usize << Self::BITS;
            let table = |step: f64| -> Vec<(f64, f64)> {
                (0..n)
                    .map(|k| {
                        let (sin, cos) = (k as f64 * step).sin_cos();
                        (cos, sin)
                    })
                    .collect()
            };
            let coarse_step = 2.0 * std::f64::consts::PI / n as f64;
            Self {
                coarse: table(coarse_step),
                fine: table(coarse_step / n as f64),
            }
        })
    }

    /// (cos, sin) of the phase of the draw `bits`.
    #[inline]
    fn of(&self, bits: u64) -> (f64, f64) {
        let mask = (1usize << Self::BITS) - 1;
        let (c1, s1) = self.coarse[(bits >> (64 - Self::BITS)) as usize];
        let (c2, s2) = self.fine[(bits >> (64 - 2 * Self::BITS)) as usize & mask];
        (c1 * c2 - s1 * s2, s1 * c2 + c1 * s2)
    }
}

/// How the left and right tracks of a two-track road relate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TrackCoherence {
    /// The standard isotropic-surface model: the road is a homogeneous, isotropic random
    /// surface whose every longitudinal section has the PSD Gd(n), so the cross-spectrum of two
    /// tracks `separation` metres apart is `rho(n) Gd(n)` with
    /// `rho(n) = 2^(1 - v) / Gamma(v) * x^v * K_v(x)`, `x = 2 pi n separation`, `v = w/2`
    /// (for w = 2: `rho = x K_1(x)`), K the modified Bessel function of the second kind (the
    /// cross-spectrum of parallel sections of an isotropic surface whose 2-D PSD goes as
    /// |k|^-(w+1); e.g. Kamash & Robson 1978, Bogsjo 2007).
    Isotropic {
        /// Lateral distance between the tracks (m).
        separation: f64,
    },
    /// Both tracks the same profile.
    Identical,
    /// Two independent profiles.
    Independent,
}

impl TrackCoherence {
    /// Parse "isotropic" (with the tracks `separation` metres apart) / "identical" /
    /// "independent".
    pub fn parse(name: &str, separation: f64) -> Result<Self> {
        match name {
            "isotropic" => Ok(Self::Isotropic { separation }),
            "identical" => Ok(Self::Identical),
            "independent" => Ok(Self::Independent),
            other => Err(Error::invalid(
                "track_coherence",
                format!("must be \"isotropic\", \"identical\" or \"independent\", got {other:?}"),
            )),
        }
    }

    /// The coherence (the cross-spectrum over the spectrum, in [0, 1]) at spatial frequency
    /// `n` (cycles/m) of a road of waviness `waviness`.
    pub fn at(&self, n: f64, waviness: f64) -> f64 {
        match *self {
            Self::Identical => 1.0,
            Self::Independent => 0.0,
            Self::Isotropic { separation } => {
                let order = 0.5 * waviness;
                let x = 2.0 * std::f64::consts::PI * n * separation;
                if x <= 0.0 {
                    return 1.0;
                }
                let rho = 2f64.powf(1.0 - order) / libm::tgamma(order)
                    * x.powf(order)
                    * bessel_k(order, x);
                rho.clamp(0.0, 1.0)
            }
        }
    }
}

/// Per bin of `block`, the coherence of the tracks and sqrt(1 - coherence^2). The isotropic
/// coherence costs hundreds of transcendental calls per bin (`bessel_k`; about 30 ms per block
/// of 8192 samples), and every full-car environment built asks for the same few tables, so the
/// last [`COHERENCE_TABLES_KEPT`] tables are kept for the process: the same values, computed once.
fn coherence_table(coherence: TrackCoherence, block: &Synthesizer) -> (Arc<[f64]>, Arc<[f64]>) {
    type Key = (u8, u64, u64, u64, usize);
    type Table = (Key, Arc<[f64]>, Arc<[f64]>);
    static KEPT: Mutex<Vec<Table>> = Mutex::new(Vec::new());
    let waviness = block.spec.waviness;
    let (kind, separation) = match coherence {
        TrackCoherence::Isotropic { separation } => (0, separation),
        TrackCoherence::Identical => (1, 0.0),
        TrackCoherence::Independent => (2, 0.0),
    };
    let key: Key = (
        kind,
        separation.to_bits(),
        waviness.to_bits(),
        block.dx().to_bits(),
        block.n_samples(),
    );
    // A poisoned lock only means another thread panicked while holding it: the tables it holds
    // are whole (each is pushed complete), so use them.
    let lookup = |kept: &Vec<Table>| {
        kept.iter()
            .find(|(k, _, _)| *k == key)
            .map(|(_, rho, independence)| (rho.clone(), independence.clone()))
    };
    if let Some(found) = lookup(&KEPT.lock().unwrap_or_else(|e| e.into_inner())) {
        return found;
    }
    let rho: Arc<[f64]> = (0..block.bins())
        .map(|i| coherence.at(block.bin_frequency(i), waviness))
        .collect();
    let independence: Arc<[f64]> = rho.iter().map(|r| (1.0 - r * r).max(0.0).sqrt()).collect();
    let mut kept = KEPT.lock().unwrap_or_else(|e| e.into_inner());
    // Another thread may have computed the same table meanwhile: keep one copy.
    if lookup(&kept).is_none() {
        if kept.len() >= COHERENCE_TABLES_KEPT {
            kept.remove(0);
        }
        kept.push((key, rho.clone(), independence.clone()));
    }
    (rho, independence)
}

/// How many coherence tables [`coherence_table`] keeps.
const COHERENCE_TABLES_KEPT: usize = 8;

/// The modified Bessel function of the second kind K_v(x), x > 0, by the trapezoidal rule on
/// its integral representation `K_v(x) = int_0^inf exp(-x cosh t) cosh(v t) dt` (DLMF 10.32.9),
/// whose integrand decays double-exponentially, so the rule converges exponentially fast; a
/// step of 0.02 gives the value to about 1e-14 relative over the range the coherence needs.
pub fn bessel_k(order: f64, x: f64) -> f64 {
    let step: f64 = 0.02;
    let mut sum = 0.5 * (-x).exp();
    let mut t: f64 = step;
    loop {
        let term = (-x * t.cosh()).exp() * (order * t).cosh();
        sum += term;
        if term < 1e-18 * sum || t > 60.0 {
            break;
        }
        t += step;
    }
    sum * step
}

/// The key that names the road of a seed: the first draw of the generator seeded with it. An
/// environment reset with seed `s` draws its first episode's road key first, so that episode
/// drives on the road `suspension_gym.roads.iso8608(seed=s)` returns.
pub fn road_key(seed: u64) -> u64 {
    next_u64(&mut rng_from_seed(seed))
}

/// The generator of block `k` of the road named `key`: stream k (track 0, the left and the
/// one-track road) or stream k + 2^32 (track 1's independent terms).
fn block_rng(key: u64, k: usize, track: u64) -> EnvRng {
    let mut rng = EnvRng::seed_from_u64(key);
    rng.set_stream(k as u64 | (track << 32));
    rng
}

/// Longest block accepted (samples).
const MAX_BLOCK_SAMPLES: usize = 1 << 24;
/// Longest road accepted (samples).
pub const MAX_ROAD_SAMPLES: usize = 1 << 28;

/// An unbounded ISO 8608 road: the road of a key is the overlap-add of blocks of `B` samples,
/// block `k` being a random-phase synthesis of `B` samples (eq 5.12) drawn from stream `k` of the
/// key's generator, starting at sample `k (B - C)`.
///
/// Consecutive blocks cross-fade over `C = B/8` samples: the outgoing block is weighted
/// `cos(pi/2 t/C)` and the incoming one `sin(pi/2 t/C)`, t = 0..C; elsewhere a block's weight
/// is 1 (block 0 starts at full weight, nothing precedes it). The squared weights sum to 1 at
/// every sample, so the height variance is the block variance everywhere, and the profile at a
/// sample depends only on the key and that sample. The joins decorrelate the road over
/// distances of the order of a block, which lowers the PSD of the lowest octave of the band by
/// a few percent; `B` is the smallest power of two >= 4 / (n_min dx), four of the longest
/// wavelengths (409.6 m at the defaults, so that one block covers a 10 s episode up to 125 km/h).
#[derive(Clone, Debug)]
pub struct IsoRoad {
    block: Synthesizer,
    /// Weights of the incoming block over the cross-fade, sin(pi/2 t/C) for t = 0..C (the
    /// outgoing block's are the same read backwards).
    fade_in: Vec<f64>,
    /// Of a two-track road: how the right track relates to the left, and per bin of a block
    /// the coherence and sqrt(1 - coherence^2).
    tracks: Option<(TrackCoherence, Vec<f64>, Vec<f64>)>,
}

impl IsoRoad {
    /// Prepare the synthesis of roads of PSD `spec` sampled every `dx` metres; `dx_name` is the
    /// keyword the caller spells `dx` with (for errors).
    pub fn new(spec: Iso8608, dx: f64, dx_name: &str) -> Result<Self> {
        spec.validate()?;
        require_positive(dx_name, dx)?;
        let wanted = (4.0 / (spec.n_min * dx)).ceil();
        if !(wanted <= MAX_BLOCK_SAMPLES as f64) {
            return Err(Error::invalid(
                "n_min",
                format!(
                    "too low for {dx_name} = {dx} m: the road would be built of blocks of \
                     {wanted} samples (at most {MAX_BLOCK_SAMPLES}); raise n_min or {dx_name}"
                ),
            ));
        }
        let samples = (wanted as usize).next_power_of_two().max(256);
        let block = Synthesizer::new(spec, samples, dx).map_err(|mut e| {
            if e.name == "road_dx" {
                e.name = dx_name.to_string();
            }
            e
        })?;
        let fade = samples / 8;
        let fade_in = (0..fade)
            .map(|t| (0.5 * std::f64::consts::PI * t as f64 / fade as f64).sin())
            .collect();
        Ok(Self {
            block,
            fade_in,
            tracks: None,
        })
    }

    /// The same road with a second (right) track related to the first (left) by `coherence`;
    /// the left track stays the one-track road of the same key.
    pub fn with_second_track(mut self, coherence: TrackCoherence) -> Result<Self> {
        if let TrackCoherence::Isotropic { separation } = coherence {
            require_positive("track_width_front", separation)?;
        }
        let (rho, independence) = coherence_table(coherence, &self.block);
        self.tracks = Some((coherence, rho.to_vec(), independence.to_vec()));
        Ok(self)
    }

    /// Number of tracks (1, or 2 with [`IsoRoad::with_second_track`]).
    pub fn track_count(&self) -> usize {
        if self.tracks.is_some() { 2 } else { 1 }
    }

    /// Samples from one block's start to the next's.
    pub fn hop(&self) -> usize {
        self.block_samples() - self.fade_in.len()
    }

    /// Sample spacing (m).
    pub fn dx(&self) -> f64 {
        self.block.dx()
    }

    /// Samples per block.
    pub fn block_samples(&self) -> usize {
        self.block.n_samples()
    }

    /// Variance of the heights (m^2), the same at every sample.
    pub fn variance(&self) -> f64 {
        self.block.variance()
    }

    /// The number of samples that cover `length` metres (and one more, for interpolation),
    /// at most [`MAX_ROAD_SAMPLES`] (see [`IsoRoad::samples_for`] for the checked count).
    pub fn samples_covering(&self, length: f64) -> usize {
        let samples = (length.max(0.0) / self.dx()).ceil() + 1.0;
        if samples < MAX_ROAD_SAMPLES as f64 {
            samples as usize
        } else {
            MAX_ROAD_SAMPLES
        }
    }

    /// The number of samples that cover `length` metres, or an error naming `length_name` if
    /// `length` is not positive or the road would be longer than [`MAX_ROAD_SAMPLES`].
    pub fn samples_for(&self, length: f64, length_name: &str) -> Result<usize> {
        require_positive(length_name, length)?;
        let samples = (length / self.dx()).ceil() + 1.0;
        if !(samples <= MAX_ROAD_SAMPLES as f64) {
            return Err(Error::invalid(
                length_name,
                format!(
                    "too long: {samples} samples of {} m (at most {MAX_ROAD_SAMPLES})",
                    self.dx()
                ),
            ));
        }
        Ok(samples as usize)
    }

    /// Write the first `n_samples` heights (m) of the road named `key` into `out` (of a
    /// two-track road, its left track).
    pub fn generate(
        &self,
        key: u64,
        n_samples: usize,
        scratch: &mut SynthScratch,
        out: &mut Vec<f64>,
    ) {
        // Every sample is written before it is added to, so `out` need not be cleared.
        out.resize(n_samples, 0.0);
        let mut block = std::mem::take(&mut scratch.block);
        // Every block that starts before the last sample: the heights written are complete.
        for k in 0..n_samples.div_ceil(self.hop()) {
            self.block
                .generate(&mut block_rng(key, k, 0), scratch, &mut block);
            self.add_block(k, &block, out);
        }
        scratch.block = block;
    }

    /// Write the first `n_samples` heights (m) of both tracks of the road named `key`: `left`
    /// is the one-track road of `key` ([`IsoRoad::generate`]), `right` is related to it by the
    /// road's [`TrackCoherence`], its second terms drawn from streams of the key the left
    /// track never uses. A one-track road gives `right` equal to `left`.
    pub fn generate_tracks(
        &self,
        key: u64,
        n_samples: usize,
        scratch: &mut SynthScratch,
        left: &mut Vec<f64>,
        right: &mut Vec<f64>,
    ) {
        let (coherence, rho, independence) = match &self.tracks {
            Some((TrackCoherence::Identical, ..)) | None => {
                self.generate(key, n_samples, scratch, left);
                right.clear();
                right.extend_from_slice(left);
                return;
            }
            Some(tracks) => tracks,
        };
        let _ = coherence;
        left.resize(n_samples, 0.0);
        right.resize(n_samples, 0.0);
        let mut block = std::mem::take(&mut scratch.block);
        let mut second = std::mem::take(&mut scratch.second_block);
        for k in 0..n_samples.div_ceil(self.hop()) {
            self.block.generate_pair(
                &mut block_rng(key, k, 0),
                &mut block_rng(key, k, 1),
                rho,
                independence,
                scratch,
                &mut block,
                &mut second,
            );
            self.add_block(k, &block, left);
            self.add_block(k, &second, right);
        }
        scratch.block = block;
        scratch.second_block = second;
    }

    /// Overlap-add block `k` into `out` (whose length is the road's).
    fn add_block(&self, k: usize, block: &[f64], out: &mut [f64]) {
        let block_len = self.block_samples();
        let fade = self.fade_in.len();
        let start = k * self.hop();
        let end = (start + block_len).min(out.len());
        let heights = &mut out[start..end];
        let block = &block[..end - start];
        // Fade in over the previous block's fade-out (block 0 starts at full weight).
        let fade_in = if k == 0 { 0 } else { fade.min(heights.len()) };
        for ((height, value), weight) in heights[..fade_in].iter_mut().zip(block).zip(&self.fade_in)
        {
            *height += weight * value;
        }
        // Full weight, then the fade-out the next block fades in over.
        let fade_out_start = (block_len - fade).min(heights.len());
        heights[fade_in..fade_out_start].copy_from_slice(&block[fade_in..fade_out_start]);
        for ((height, value), weight) in heights[fade_out_start..]
            .iter_mut()
            .zip(&block[fade_out_start..])
            .zip(self.fade_in.iter().rev())
        {
            *height = weight * value;
        }
    }

    /// The first `n_samples` heights (m) of the road of `seed` (see [`road_key`]).
    pub fn generate_seeded(&self, seed: u64, n_samples: usize) -> Vec<f64> {
        let mut out = Vec::new();
        self.generate(
            road_key(seed),
            n_samples,
            &mut SynthScratch::default(),
            &mut out,
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use realfft::RealFftPlanner;

    fn profile(spec: Iso8608, n: usize, dx: f64, seed: u64) -> Vec<f64> {
        Synthesizer::new(spec, n, dx).unwrap().generate_seeded(seed)
    }

    fn rms(x: &[f64]) -> f64 {
        (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
    }

    #[test]
    fn class_values_and_thesis_k_agree() {
        assert_eq!(Iso8608::class_gd_n0("A").unwrap(), 16e-6);
        assert!((Iso8608::class_gd_n0("h").unwrap() - 262_144e-6).abs() < 1e-12);
        // eq 5.13: k = 3 is Gd(n0) = 32e-6, the A/B class limit.
        assert!((Iso8608::thesis_k(3).unwrap().gd_n0 - 32e-6).abs() < 1e-18);
        assert!(Iso8608::thesis_k(10).is_err());
        assert_eq!(Iso8608::class("Z").unwrap_err().name, "road_class");
    }

    #[test]
    fn eq_5_13_is_eq_5_12_with_the_thesis_gd() {
        // sqrt(dn) 2^k 1e-3 (n0/n) == sqrt(2 dn Gd(n)) with Gd(n0) = 2^(2k-1) 1e-6.
        let k = 5;
        let spec = Iso8608::thesis_k(k).unwrap();
        let (dn, n): (f64, f64) = (1.0 / 250.0, 0.37);
        let eq_5_13 = dn.sqrt() * 2f64.powi(k as i32) * 1e-3 * (N0 / n);
        let eq_5_12 = (2.0 * dn * spec.psd(n)).sqrt();
        assert!((eq_5_13 - eq_5_12).abs() < 1e-15 * eq_5_12.max(1.0));
    }

    #[test]
    fn rms_matches_the_closed_form() {
        for (class, expected_mm) in [("A", 3.8), ("C", 15.2)] {
            let spec = Iso8608::class(class).unwrap();
            assert!(
                (spec.rms() * 1e3 - expected_mm).abs() < 0.05,
                "{class}: {}",
                spec.rms()
            );
            let z = profile(spec, 400_000, 0.05, 7);
            let rel = (rms(&z) - spec.rms()).abs() / spec.rms();
            assert!(
                rel < 0.05,
                "class {class}: rms {} vs {}",
                rms(&z),
                spec.rms()
            );
        }
        // Point sampling (eq 5.12 literally) also converges for a long road.
        let literal = Iso8608 {
            weighting: SpectralWeighting::PointSample,
            ..Iso8608::class("C").unwrap()
        };
        let z = profile(literal, 400_000, 0.05, 8);
        assert!((rms(&z) - literal.rms()).abs() / literal.rms() < 0.05);
    }

    /// The worst relative error, over the octaves of the band, of the Welch PSD estimate of `z`
    /// against Gd(n).
    fn worst_octave_error(spec: Iso8608, z: &[f64], dx: f64) -> f64 {
        octave_cross_spectra(spec, TrackCoherence::Identical, z, z, dx)
            .iter()
            .map(|band| (band.left - band.gd).abs() / band.gd)
            .fold(0.0, f64::max)
    }

    #[test]
    fn welch_psd_is_within_5_percent_of_gd_in_every_octave() {
        let spec = Iso8608::class("C").unwrap();
        let dx = 0.05;
        let one_period = profile(spec, 1_600_000, dx, 3);
        let worst = worst_octave_error(spec, &one_period, dx);
        assert!(worst < 0.05, "one periodic synthesis: {worst}");
        let joined = IsoRoad::new(spec, dx, "road_dx")
            .unwrap()
            .generate_seeded(3, 1_600_000);
        let worst = worst_octave_error(spec, &joined, dx);
        assert!(worst < 0.05, "the joined road: {worst}");
    }

    /// One octave of the band: its lower edge (cycles/m), the band means of the Welch
    /// auto-spectra of the two tracks, of the real part of their cross-spectrum and of Gd (m^3),
    /// and the model's coherence over the same bins, weighted as the estimate weighs them (by Gd).
    struct Octave {
        low: f64,
        left: f64,
        right: f64,
        cross: f64,
        gd: f64,
        model: f64,
    }

    /// The octaves of the band of `spec`, from Welch estimates (Hann windows of 2^15 samples,
    /// half overlapping) of `left` and `right`, tracks related by `coherence`.
    fn octave_cross_spectra(
        spec: Iso8608,
        coherence: TrackCoherence,
        left: &[f64],
        right: &[f64],
        dx: f64,
    ) -> Vec<Octave> {
        let seg = 1 << 15;
        let window: Vec<f64> = (0..seg)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / seg as f64).cos())
            .collect();
        let w2: f64 = window.iter().map(|w| w * w).sum();
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(seg);
        let bins = seg / 2 + 1;
        let (mut sll, mut srr, mut slr) = (vec![0.0; bins], vec![0.0; bins], vec![0.0; bins]);
        let mut buf = vec![0.0; seg];
        let mut xl = fft.make_output_vec();
        let mut xr = fft.make_output_vec();
        let mut segments = 0;
        let mut start = 0;
        while start + seg <= left.len() {
            for (track, out) in [(left, &mut xl), (right, &mut xr)] {
                for i in 0..seg {
                    buf[i] = track[start + i] * window[i];
                }
                fft.process(&mut buf, out).unwrap();
            }
            // One-sided spectra in m^3 (per cycle/m): 2 X Y* dx / sum(w^2).
            let scale = 2.0 * dx / w2;
            for i in 0..bins {
                sll[i] += scale * xl[i].norm_sqr();
                srr[i] += scale * xr[i].norm_sqr();
                slr[i] += scale * (xl[i] * xr[i].conj()).re;
            }
            segments += 1;
            start += seg / 2;
        }
        let dn = 1.0 / (seg as f64 * dx);
        let mut out = Vec::new();
        let mut low = spec.n_min;
        while low * 2.0 <= spec.n_max {
            let band: Vec<usize> = (1..bins)
                .filter(|&i| (i as f64 * dn) >= low && (i as f64 * dn) < 2.0 * low)
                .collect();
            let n = band.len() as f64;
            let mean = |x: &[f64]| band.iter().map(|&i| x[i]).sum::<f64>() / (n * segments as f64);
            let gd: f64 = band.iter().map(|&i| spec.psd(i as f64 * dn)).sum::<f64>() / n;
            let model = band
                .iter()
                .map(|&i| {
                    let f = i as f64 * dn;
                    coherence.at(f, spec.waviness) * spec.psd(f)
                })
                .sum::<f64>()
                / (gd * n);
            out.push(Octave {
                low,
                left: mean(&sll),
                right: mean(&srr),
                cross: mean(&slr),
                gd,
                model,
            });
            low *= 2.0;
        }
        out
    }

    #[test]
    fn the_kept_coherence_tables_are_the_computed_ones_for_each_road_shape() {
        let spec = Iso8608::class("C").unwrap();
        for (separation, dx) in [(1.5, 0.05), (1.6, 0.05), (1.5, 0.1), (1.5, 0.05)] {
            let coherence = TrackCoherence::Isotropic { separation };
            let road = IsoRoad::new(spec, dx, "road_dx")
                .unwrap()
                .with_second_track(coherence)
                .unwrap();
            let (_, rho, independence) = road.tracks.as_ref().unwrap();
            for (i, (r, q)) in rho.iter().zip(independence).enumerate() {
                let expected = coherence.at(road.block.bin_frequency(i), spec.waviness);
                assert_eq!(
                    (*r, *q),
                    (expected, (1.0 - expected * expected).max(0.0).sqrt())
                );
            }
            assert!(rho[1] > 0.99 && rho[rho.len() - 1] < 0.01);
        }
        for coherence in [TrackCoherence::Identical, TrackCoherence::Independent] {
            let road = IsoRoad::new(spec, 0.05, "road_dx")
                .unwrap()
                .with_second_track(coherence)
                .unwrap();
            let expected = if coherence == TrackCoherence::Identical {
                1.0
            } else {
                0.0
            };
            assert!(
                road.tracks
                    .as_ref()
                    .unwrap()
                    .1
                    .iter()
                    .all(|&r| r == expected)
            );
        }
    }

    #[test]
    fn two_tracks_have_the_model_coherence_and_each_the_iso_psd() {
        let spec = Iso8608::class("C").unwrap();
        let dx = 0.05;
        let n = 1_600_000;
        let separation = 1.5;
        let coherence = TrackCoherence::Isotropic { separation };
        let road = IsoRoad::new(spec, dx, "road_dx")
            .unwrap()
            .with_second_track(coherence)
            .unwrap();
        let (mut left, mut right) = (Vec::new(), Vec::new());
        road.generate_tracks(
            road_key(11),
            n,
            &mut SynthScratch::default(),
            &mut left,
            &mut right,
        );
        // The left track is the one-track road of the same seed.
        assert_eq!(
            left,
            IsoRoad::new(spec, dx, "road_dx")
                .unwrap()
                .generate_seeded(11, n)
        );
        for (name, track) in [("left", &left), ("right", &right)] {
            let worst = worst_octave_error(spec, track, dx);
            assert!(worst < 0.05, "{name} track PSD: {worst}");
        }
        let mut worst_relative: f64 = 0.0;
        for Octave {
            low: lo,
            left: sll,
            right: srr,
            cross: slr,
            model,
            ..
        } in octave_cross_spectra(spec, coherence, &left, &right, dx)
        {
            let measured = slr / (sll * srr).sqrt();
            if model >= 0.05 {
                let rel = (measured - model).abs() / model;
                worst_relative = worst_relative.max(rel);
                assert!(
                    rel < 0.10,
                    "octave from {lo} cycles/m: coherence {measured} vs {model}"
                );
            } else {
                // Where the tracks are (nearly) independent, a relative error means nothing:
                // the measured coherence is the estimator's noise around ~0.
                assert!(
                    (measured - model).abs() < 0.02,
                    "octave from {lo}: {measured} vs {model}"
                );
            }
            eprintln!(
                "octave from {lo:.4} cycles/m: coherence measured {measured:.4}, model {model:.4}"
            );
        }
        eprintln!(
            "two-track coherence: largest relative error {worst_relative:.3} where the model's is >= 0.05"
        );
        // The other two layouts.
        for (layout, expected) in [
            (TrackCoherence::Identical, 1.0),
            (TrackCoherence::Independent, 0.0),
        ] {
            let road = IsoRoad::new(spec, dx, "road_dx")
                .unwrap()
                .with_second_track(layout)
                .unwrap();
            road.generate_tracks(
                road_key(11),
                n / 4,
                &mut SynthScratch::default(),
                &mut left,
                &mut right,
            );
            for band in octave_cross_spectra(spec, layout, &left, &right, dx) {
                let (lo, measured) = (band.low, band.cross / (band.left * band.right).sqrt());
                assert!(
                    (measured - expected).abs() < 0.05,
                    "{layout:?} octave from {lo}: {measured}"
                );
            }
        }
    }

    #[test]
    fn same_seed_same_profile_different_seed_different_profile() {
        let spec = Iso8608::class("B").unwrap();
        let a = profile(spec, 5000, 0.05, 42);
        let b = profile(spec, 5000, 0.05, 42);
        let c = profile(spec, 5000, 0.05, 43);
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert!(a.iter().zip(&c).any(|(x, y)| x != y));
    }

    #[test]
    fn bad_inputs_are_rejected_with_names() {
        let spec = Iso8608::class("A").unwrap();
        assert_eq!(
            Synthesizer::new(spec, 1000, 0.5).unwrap_err().name,
            "road_dx"
        );
        assert_eq!(Synthesizer::new(spec, 2, 0.05).unwrap_err().name, "length");
        assert_eq!(Iso8608::with_gd_n0(-1.0).unwrap_err().name, "gd_n0");
        let bad_band = Iso8608 { n_min: 3.0, ..spec };
        assert_eq!(bad_band.validate().unwrap_err().name, "n_min");
    }

    #[test]
    fn a_longer_road_extends_a_shorter_one() {
        let road = IsoRoad::new(Iso8608::class("C").unwrap(), 0.05, "road_dx").unwrap();
        assert_eq!(road.block_samples(), 8192);
        let long = road.generate_seeded(11, 30_000);
        for n in [1, 100, 4096, 4097, 8191, 12_345] {
            let short = road.generate_seeded(11, n);
            assert!(
                short
                    .iter()
                    .zip(&long)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{n} samples"
            );
        }
        assert!(
            long.iter()
                .zip(road.generate_seeded(12, 30_000))
                .any(|(a, b)| *a != b)
        );
    }

    #[test]
    fn the_joined_road_is_continuous_and_has_the_band_variance() {
        let spec = Iso8608::class("D").unwrap();
        let road = IsoRoad::new(spec, 0.05, "road_dx").unwrap();
        let z = road.generate_seeded(5, 2_000_000);
        // Stationary variance across the block joins: RMS within 5 % of the closed form.
        let rel = (rms(&z) - spec.rms()).abs() / spec.rms();
        assert!(rel < 0.05, "rms {} vs {}", rms(&z), spec.rms());
        // No step at the joins: the largest sample-to-sample change over the cross-fades is of
        // the size of those elsewhere.
        let steps: Vec<f64> = z.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
        let fade = road.block_samples() - road.hop();
        let at_joins = (1..40)
            .flat_map(|k| k * road.hop() - 1..k * road.hop() + fade)
            .map(|i| steps[i])
            .fold(0.0, f64::max);
        let typical = rms(&steps);
        assert!(at_joins < 6.0 * typical, "{at_joins} vs rms step {typical}");
        // And the variance is the same within the cross-fades as elsewhere.
        let in_fades: Vec<f64> = (1..z.len() / road.hop())
            .flat_map(|k| k * road.hop()..k * road.hop() + fade)
            .map(|i| z[i])
            .collect();
        let rel = (rms(&in_fades) - spec.rms()).abs() / spec.rms();
        assert!(
            rel < 0.05,
            "rms over the cross-fades {} vs {}",
            rms(&in_fades),
            spec.rms()
        );
    }

    #[test]
    fn too_coarse_or_too_long_roads_name_the_callers_keyword() {
        let spec = Iso8608::class("A").unwrap();
        assert_eq!(IsoRoad::new(spec, 0.5, "dx").unwrap_err().name, "dx");
        assert_eq!(IsoRoad::new(spec, -1.0, "dx").unwrap_err().name, "dx");
        let road = IsoRoad::new(spec, 0.05, "dx").unwrap();
        assert_eq!(road.samples_for(1e9, "length").unwrap_err().name, "length");
        assert_eq!(road.samples_for(10.0, "length").unwrap(), 201);
    }
}
