//! The designs of the clipped LQR, the clipped preview LQR and the clipped LQG's Kalman filter:
//! the Riccati equations, the matrix exponentials and the solves they need, computed here with
//! plain loops in a fixed order of operations (no BLAS, no fused multiply-add), so that a design
//! is the same number on every CPU. The Python baselines still solve them with scipy, whose
//! BLAS picks its kernels by CPU: the filter's ill-conditioned Riccati solution moves by 1.7e-6
//! relative between two of them (OpenBLAS' Haswell and SkylakeX kernels, the full car), so the
//! recorded reports reproduce only on one kernel. These designs are to replace scipy's there,
//! with the reports regenerated.
//!
//! The algorithms: Higham (2005), "The scaling and squaring method for the matrix exponential
//! revisited", SIAM J. Matrix Anal. Appl. 26(4) (Padé 13); the continuous algebraic Riccati
//! equation by the matrix sign function of its Hamiltonian (Roberts 1971; Byers 1987, with
//! determinant scaling); the discrete one by the structure-preserving doubling algorithm (Chu,
//! Fan, Lin and Wang 2004, J. Phys. A 37). The designs' formulas are those of the Python
//! baselines' docstrings (`suspension_gym.policies.baselines`: `lqr_gain`, `preview_lqr_design`,
//! `lqg_filter_gain`).

use nalgebra::DMatrix;

use crate::error::{Error, Result};

/// Rows x columns matrix of f64.
pub type Matrix = DMatrix<f64>;

/// `a * b`, each entry summed over k in increasing order.
pub fn product(a: &Matrix, b: &Matrix) -> Matrix {
    assert_eq!(a.ncols(), b.nrows(), "product of incompatible shapes");
    let mut out = Matrix::zeros(a.nrows(), b.ncols());
    for j in 0..b.ncols() {
        for i in 0..a.nrows() {
            let mut sum = 0.0;
            for k in 0..a.ncols() {
                sum += a[(i, k)] * b[(k, j)];
            }
            out[(i, j)] = sum;
        }
    }
    out
}

/// The LU factors of a square matrix with partial pivoting (row swaps in `pivots`).
struct Lu {
    factors: Matrix,
    pivots: Vec<usize>,
}

impl Lu {
    fn new(name: &str, a: &Matrix) -> Result<Self> {
        let n = a.nrows();
        assert_eq!(n, a.ncols(), "LU of a non-square matrix");
        let mut f = a.clone();
        let mut pivots = Vec::with_capacity(n);
        for k in 0..n {
            let mut p = k;
            for i in k + 1..n {
                if f[(i, k)].abs() > f[(p, k)].abs() {
                    p = i;
                }
            }
            let pivot = f[(p, k)];
            if !(pivot.abs() > 0.0 && pivot.is_finite()) {
                return Err(Error::invalid(
                    name,
                    "the design's matrix is singular or not finite",
                ));
            }
            f.swap_rows(k, p);
            pivots.push(p);
            for i in k + 1..n {
                let factor = f[(i, k)] / pivot;
                f[(i, k)] = factor;
                for j in k + 1..n {
                    f[(i, j)] -= factor * f[(k, j)];
                }
            }
        }
        Ok(Self { factors: f, pivots })
    }

    /// The solution X of A X = B.
    fn solve(&self, b: &Matrix) -> Matrix {
        let n = self.factors.nrows();
        let mut x = b.clone();
        for (k, &p) in self.pivots.iter().enumerate() {
            x.swap_rows(k, p);
        }
        for j in 0..x.ncols() {
            for i in 0..n {
                let mut sum = x[(i, j)];
                for k in 0..i {
                    sum -= self.factors[(i, k)] * x[(k, j)];
                }
                x[(i, j)] = sum;
            }
            for i in (0..n).rev() {
                let mut sum = x[(i, j)];
                for k in i + 1..n {
                    sum -= self.factors[(i, k)] * x[(k, j)];
                }
                x[(i, j)] = sum / self.factors[(i, i)];
            }
        }
        x
    }

    /// ln |det A|.
    fn log_abs_determinant(&self) -> f64 {
        (0..self.factors.nrows())
            .map(|i| self.factors[(i, i)].abs().ln())
            .sum()
    }
}

/// The solution X of A X = B (`name`: the design it belongs to, for the error).
pub fn solve(name: &str, a: &Matrix, b: &Matrix) -> Result<Matrix> {
    Ok(Lu::new(name, a)?.solve(b))
}

fn one_norm(a: &Matrix) -> f64 {
    (0..a.ncols())
        .map(|j| (0..a.nrows()).map(|i| a[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

fn symmetric_part(a: &Matrix) -> Matrix {
    (a + a.transpose()) * 0.5
}

/// The matrix exponential exp(A): Higham's (2005) Padé 13 approximant with scaling and squaring.
pub fn expm(a: &Matrix) -> Result<Matrix> {
    const B: [f64; 14] = [
        64764752532480000.0,
        32382376266240000.0,
        7771770303897600.0,
        1187353796428800.0,
        129060195264000.0,
        10559470521600.0,
        670442572800.0,
        33522128640.0,
        1323241920.0,
        40840800.0,
        960960.0,
        16380.0,
        182.0,
        1.0,
    ];
    const THETA_13: f64 = 5.371920351148152;
    let n = a.nrows();
    let norm = one_norm(a);
    if !norm.is_finite() {
        return Err(Error::invalid("expm", "the matrix is not finite"));
    }
    let squarings = if norm > THETA_13 {
        (norm / THETA_13).log2().ceil() as i32
    } else {
        0
    };
    let a = a * 2f64.powi(-squarings);
    let identity = Matrix::identity(n, n);
    let a2 = product(&a, &a);
    let a4 = product(&a2, &a2);
    let a6 = product(&a4, &a2);
    let inner_u = &a6 * B[13] + &a4 * B[11] + &a2 * B[9];
    let u = product(
        &a,
        &(product(&a6, &inner_u) + &a6 * B[7] + &a4 * B[5] + &a2 * B[3] + &identity * B[1]),
    );
    let inner_v = &a6 * B[12] + &a4 * B[10] + &a2 * B[8];
    let v = product(&a6, &inner_v) + &a6 * B[6] + &a4 * B[4] + &a2 * B[2] + &identity * B[0];
    let mut r = solve("expm", &(&v - &u), &(&v + &u))?;
    for _ in 0..squarings {
        r = product(&r, &r);
    }
    Ok(r)
}

/// The stabilising solution P of the continuous algebraic Riccati equation with a cross term,
/// `A'P + PA - (PB + S) R^-1 (B'P + S') + Q = 0` (scipy's `solve_continuous_are(a, b, q, r, s)`).
pub fn care(a: &Matrix, b: &Matrix, q: &Matrix, r: &Matrix, s: &Matrix) -> Result<Matrix> {
    let n = a.nrows();
    // Without the cross term: A - B R^-1 S', Q - S R^-1 S', G = B R^-1 B'.
    let r_lu = Lu::new("force_weight", r)?;
    let r_inverse_s = r_lu.solve(&s.transpose());
    let a_bar = a - product(b, &r_inverse_s);
    let q_bar = symmetric_part(&(q - product(s, &r_inverse_s)));
    let g = symmetric_part(&product(b, &r_lu.solve(&b.transpose())));
    // The Hamiltonian [[A, -G], [-Q, -A']]; its sign function W has (W + I) [I; P] = 0.
    let mut z = Matrix::zeros(2 * n, 2 * n);
    z.view_mut((0, 0), (n, n)).copy_from(&a_bar);
    z.view_mut((0, n), (n, n)).copy_from(&(-&g));
    z.view_mut((n, 0), (n, n)).copy_from(&(-&q_bar));
    z.view_mut((n, n), (n, n)).copy_from(&(-a_bar.transpose()));
    let identity = Matrix::identity(2 * n, 2 * n);
    let mut converged = false;
    for _ in 0..100 {
        let lu = Lu::new("the LQR's Riccati equation", &z)?;
        let inverse = lu.solve(&identity);
        // Determinant scaling (Byers 1987): |det(c Z)| = 1.
        let c = (-lu.log_abs_determinant() / (2 * n) as f64).exp();
        let next = (&z * c + inverse * (1.0 / c)) * 0.5;
        let change = one_norm(&(&next - &z));
        let size = one_norm(&next);
        z = next;
        if change <= 1e-13 * size {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(Error::invalid(
            "the LQR's Riccati equation",
            "the sign-function iteration did not converge (is the pair (A, B) stabilisable?)",
        ));
    }
    // Least squares of [W12; W22 + I] P = -[W11 + I; W21].
    let mut m = Matrix::zeros(2 * n, n);
    let mut rhs = Matrix::zeros(2 * n, n);
    for i in 0..2 * n {
        for j in 0..n {
            m[(i, j)] = z[(i, n + j)] + if i == n + j { 1.0 } else { 0.0 };
            rhs[(i, j)] = -(z[(i, j)] + if i == j { 1.0 } else { 0.0 });
        }
    }
    let p = least_squares(&m, &rhs)?;
    Ok(symmetric_part(&p))
}

/// The least-squares solution X of M X = R (M tall, full column rank): Householder QR.
fn least_squares(m: &Matrix, rhs: &Matrix) -> Result<Matrix> {
    let (rows, columns) = m.shape();
    let mut a = m.clone();
    let mut b = rhs.clone();
    for k in 0..columns {
        let norm = (k..rows).map(|i| a[(i, k)] * a[(i, k)]).sum::<f64>().sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            return Err(Error::invalid(
                "the LQR's Riccati equation",
                "its invariant subspace is rank-deficient",
            ));
        }
        let alpha = if a[(k, k)] > 0.0 { -norm } else { norm };
        let mut v: Vec<f64> = (k..rows).map(|i| a[(i, k)]).collect();
        v[0] -= alpha;
        let vv: f64 = v.iter().map(|x| x * x).sum();
        for target in [&mut a, &mut b] {
            for j in 0..target.ncols() {
                let dot: f64 = (k..rows).map(|i| v[i - k] * target[(i, j)]).sum();
                let f = 2.0 * dot / vv;
                for i in k..rows {
                    target[(i, j)] -= f * v[i - k];
                }
            }
        }
    }
    let mut x = Matrix::zeros(columns, rhs.ncols());
    for j in 0..rhs.ncols() {
        for i in (0..columns).rev() {
            let mut sum = b[(i, j)];
            for k in i + 1..columns {
                sum -= a[(i, k)] * x[(k, j)];
            }
            x[(i, j)] = sum / a[(i, i)];
        }
    }
    Ok(x)
}

/// The stabilising solution X of the discrete algebraic Riccati equation
/// `X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q` (scipy's `solve_discrete_are(a, b, q, r)`).
pub fn dare(a: &Matrix, b: &Matrix, q: &Matrix, r: &Matrix) -> Result<Matrix> {
    let n = a.nrows();
    let identity = Matrix::identity(n, n);
    // The doubling iteration on X = A' X (I + G X)^-1 A + H with G = B R^-1 B', H = Q.
    let mut a_k = a.clone();
    let mut g = symmetric_part(&product(
        b,
        &solve("the filter's noise", r, &b.transpose())?,
    ));
    let mut h = symmetric_part(q);
    for _ in 0..100 {
        let w = Lu::new(
            "the filter's Riccati equation",
            &(&identity + product(&g, &h)),
        )?;
        let w_a = w.solve(&a_k);
        let w_g = w.solve(&g);
        let next_h = symmetric_part(&(&h + product(&product(&a_k.transpose(), &h), &w_a)));
        let next_g = symmetric_part(&(&g + product(&product(&a_k, &w_g), &a_k.transpose())));
        a_k = product(&a_k, &w_a);
        let change = one_norm(&(&next_h - &h));
        let size = one_norm(&next_h);
        h = next_h;
        g = next_g;
        if !size.is_finite() {
            break;
        }
        if change <= 1e-14 * size {
            return Ok(h);
        }
    }
    Err(Error::invalid(
        "the filter's Riccati equation",
        "the doubling iteration did not converge (is the pair (A, C) detectable?)",
    ))
}

/// A clipped LQR's design on the linear active suspension `(A, B, C, D)`.
#[derive(Clone, Debug)]
pub struct LqrDesign {
    /// The gain K (dampers x states): the force `u = -K x`.
    pub gain: Matrix,
    /// The Riccati solution P (states x states).
    pub riccati: Matrix,
    /// The force's cost R = D' Qy D + force_weight I (dampers x dampers).
    pub force_cost: Matrix,
}

/// The LQR of the cost `integral of y' Qy y + force_weight u'u` with `y = C x + D u` and
/// `Qy = diag(output_weights)`: `Q = C'QyC`, `R = D'QyD + force_weight I`, `S = C'QyD`,
/// K = R^-1 (B'P + S').
pub fn lqr_design(
    a: &Matrix,
    b: &Matrix,
    c: &Matrix,
    d: &Matrix,
    output_weights: &[f64],
    force_weight: f64,
) -> Result<LqrDesign> {
    crate::error::require_positive("force_weight", force_weight)?;
    if output_weights.len() != c.nrows() {
        return Err(Error::invalid(
            "weights",
            format!(
                "must give {} output weights, got {}",
                c.nrows(),
                output_weights.len()
            ),
        ));
    }
    if output_weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
        return Err(Error::invalid(
            "weights",
            format!("must be finite numbers >= 0, got {output_weights:?}"),
        ));
    }
    let qy = Matrix::from_diagonal(&nalgebra::DVector::from_column_slice(output_weights));
    let c_qy = product(&c.transpose(), &qy);
    let q = product(&c_qy, c);
    let force_cost = product(&product(&d.transpose(), &qy), d)
        + Matrix::identity(b.ncols(), b.ncols()) * force_weight;
    let cross = product(&c_qy, d);
    let riccati = care(a, b, &q, &force_cost, &cross)?;
    let gain = solve(
        "force_weight",
        &force_cost,
        &(product(&b.transpose(), &riccati) + cross.transpose()),
    )?;
    Ok(LqrDesign {
        gain,
        riccati,
        force_cost,
    })
}

/// The clipped preview LQR's preview gain G (dampers x tracks * samples), Hac (1992): see
/// `suspension_gym.policies.baselines.preview_lqr_design`. `road_input` is E_j per wheel
/// (states x wheels: how the deviation from equilibrium moves with the road velocity), `lags`
/// each wheel's distance behind the front axle (m), `tracks` its track, `speed` (m/s),
/// `spacing` (m) between the samples.
#[allow(clippy::too_many_arguments)]
pub fn preview_gain(
    a: &Matrix,
    b: &Matrix,
    design: &LqrDesign,
    road_input: &Matrix,
    lags: &[f64],
    tracks: &[usize],
    speed: f64,
    spacing: f64,
    samples: usize,
) -> Result<Matrix> {
    crate::error::require_positive("speed", speed)?;
    crate::error::require_positive("preview_spacing", spacing)?;
    let wheels = b.ncols();
    if lags.len() != wheels || tracks.len() != wheels {
        return Err(Error::invalid(
            "lags",
            format!("`lags` and `tracks` need one entry per wheel ({wheels})"),
        ));
    }
    let n_tracks = tracks.iter().max().map_or(1, |t| t + 1);
    let mut gain = Matrix::zeros(wheels, n_tracks * samples);
    if samples == 0 {
        return Ok(gain);
    }
    let closed_t = (a - product(b, &design.gain)).transpose();
    let n = a.nrows();
    // R^-1 B' (A_c')^-1.
    let closed_inverse = solve("the closed loop", &closed_t, &Matrix::identity(n, n))?;
    let front = product(
        &solve("force_weight", &design.force_cost, &b.transpose())?,
        &closed_inverse,
    );
    let step = expm(&(&closed_t * (spacing / speed)))?;
    for j in 0..wheels {
        let mut at = vec![product(
            &product(&expm(&(&closed_t * (lags[j] / speed)))?, &design.riccati),
            &road_input.columns(j, 1).into_owned(),
        )];
        for k in 0..samples {
            let next = product(&step, &at[k]);
            at.push(next);
        }
        let segment: Vec<Matrix> = (0..samples)
            .map(|k| product(&front, &(&at[k + 1] - &at[k])) * (speed / spacing))
            .collect();
        for k in 1..=samples {
            for wheel in 0..wheels {
                let after = if k < samples {
                    segment[k][(wheel, 0)]
                } else {
                    0.0
                };
                gain[(wheel, tracks[j] * samples + k - 1)] += segment[k - 1][(wheel, 0)] - after;
            }
        }
    }
    Ok(gain)
}

/// The steady-state Kalman gain L (states x sensors) of the filter on `de/dt = A e + N w`,
/// `y = C e + v`: `w` white noise of intensity `intensity` per column of `noise_input` N, `v`
/// of standard deviations `sensor_sigma`, sampled every `control_dt` s. The model is
/// discretised exactly (Van Loan's matrix exponential for the process noise's covariance),
/// P solves the discrete Riccati equation and L = P C' (C P C' + R)^-1.
pub fn kalman_gain(
    a: &Matrix,
    c: &Matrix,
    noise_input: &Matrix,
    intensity: f64,
    sensor_sigma: &[f64],
    control_dt: f64,
) -> Result<Matrix> {
    crate::error::require_positive("control_dt", control_dt)?;
    crate::error::require_non_negative("gd_n0", intensity)?;
    if sensor_sigma.len() != c.nrows() || sensor_sigma.iter().any(|s| !(s.is_finite() && *s > 0.0))
    {
        return Err(Error::invalid(
            "measurement_noise_scale",
            format!(
                "the {} sensors need standard deviations > 0, got {sensor_sigma:?}",
                c.nrows()
            ),
        ));
    }
    let n = a.nrows();
    let mut van_loan = Matrix::zeros(2 * n, 2 * n);
    van_loan.view_mut((0, 0), (n, n)).copy_from(&(-a));
    van_loan
        .view_mut((0, n), (n, n))
        .copy_from(&(product(noise_input, &noise_input.transpose()) * intensity));
    van_loan.view_mut((n, n), (n, n)).copy_from(&a.transpose());
    let exponential = expm(&(van_loan * control_dt))?;
    let phi = exponential.view((n, n), (n, n)).transpose();
    let q_d = symmetric_part(&product(
        &phi,
        &exponential.view((0, n), (n, n)).into_owned(),
    ));
    let squares: Vec<f64> = sensor_sigma.iter().map(|s| s * s).collect();
    let r = Matrix::from_diagonal(&nalgebra::DVector::from_vec(squares));
    let p = dare(&phi.transpose(), &c.transpose(), &q_d, &r)?;
    let innovation = product(&product(c, &p), &c.transpose()) + &r;
    Ok(solve("the filter's innovation", &innovation, &product(c, &p))?.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Matrix, b: &Matrix, tolerance: f64) -> bool {
        one_norm(&(a - b)) <= tolerance * one_norm(b).max(1e-300)
    }

    #[test]
    fn the_exponential_of_a_rotation_generator_is_the_rotation() {
        for t in [0.1, 1.0, 7.0, 40.0] {
            let m = Matrix::from_row_slice(2, 2, &[0.0, t, -t, 0.0]);
            let want = Matrix::from_row_slice(2, 2, &[t.cos(), t.sin(), -t.sin(), t.cos()]);
            assert!(close(&expm(&m).unwrap(), &want, 1e-12), "t = {t}");
        }
        let nilpotent = Matrix::from_row_slice(2, 2, &[0.0, 3.0, 0.0, 0.0]);
        let want = Matrix::from_row_slice(2, 2, &[1.0, 3.0, 0.0, 1.0]);
        assert_eq!(expm(&nilpotent).unwrap(), want);
    }

    fn example() -> (Matrix, Matrix, Matrix, Matrix) {
        // A damped two-mass chain: stabilisable and detectable.
        let a = Matrix::from_row_slice(
            4,
            4,
            &[
                0.0, 1.0, 0.0, 0.0, -20.0, -1.0, 20.0, 1.0, 0.0, 0.0, 0.0, 1.0, 100.0, 5.0, -300.0,
                -5.0,
            ],
        );
        let b = Matrix::from_row_slice(4, 2, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -4.0, 1.0]);
        let q = Matrix::from_diagonal(&nalgebra::DVector::from_vec(vec![10.0, 1.0, 3.0, 0.5]));
        let r = Matrix::from_row_slice(2, 2, &[2.0, 0.1, 0.1, 0.5]);
        (a, b, q, r)
    }

    #[test]
    fn the_continuous_riccati_solution_solves_its_equation_and_stabilises() {
        let (a, b, q, r) = example();
        let s = Matrix::from_row_slice(4, 2, &[0.1, 0.0, 0.0, 0.2, 0.3, 0.0, 0.0, 0.1]);
        let p = care(&a, &b, &q, &r, &s).unwrap();
        let pb_s = product(&p, &b) + &s;
        let residual = a.transpose() * &p + &p * &a
            - &pb_s * r.clone().try_inverse().unwrap() * pb_s.transpose()
            + &q;
        assert!(one_norm(&residual) < 1e-10 * one_norm(&p), "{residual}");
        let gain = solve("r", &r, &pb_s.transpose()).unwrap();
        let closed = &a - &b * gain;
        assert!(closed.complex_eigenvalues().iter().all(|l| l.re < 0.0));
    }

    #[test]
    fn the_discrete_riccati_solution_solves_its_equation() {
        let (a, b, q, r) = example();
        let phi = expm(&(a * 0.01)).unwrap();
        let x = dare(&phi, &b, &q, &r).unwrap();
        let gain =
            (&r + b.transpose() * &x * &b).try_inverse().unwrap() * b.transpose() * &x * &phi;
        let residual = phi.transpose() * &x * &phi - phi.transpose() * &x * &b * &gain + &q - &x;
        assert!(one_norm(&residual) < 1e-9 * one_norm(&x), "{residual}");
        let closed = &phi - &b * gain;
        assert!(closed.complex_eigenvalues().iter().all(|l| l.norm() < 1.0));
    }

    #[test]
    fn a_singular_system_is_an_error_naming_the_design() {
        let zero = Matrix::zeros(2, 2);
        let error = solve("force_weight", &zero, &Matrix::identity(2, 2)).unwrap_err();
        assert_eq!(error.name, "force_weight");
        let (a, b, _, _) = example();
        let bad = lqr_design(
            &a,
            &b,
            &Matrix::identity(4, 4),
            &Matrix::zeros(4, 2),
            &[1.0; 4],
            0.0,
        );
        assert_eq!(bad.unwrap_err().name, "force_weight");
    }
}
