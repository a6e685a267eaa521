//! The matrix exponential by scaling and squaring with Padé approximants (Higham 2005,
//! "The scaling and squaring method for the matrix exponential revisited"), and its Fréchet
//! derivative `L(X, E) = d/dt exp(X + tE)|_{t=0}` from the block-triangular identity
//!
//! ```text
//! exp([[X, E], [0, X]]) = [[exp X, L(X, E)], [0, exp X]].
//! ```
//!
//! Degree selection: with `‖X‖₁ ≤ θ_m` for m ∈ {3, 5, 7, 9, 13} the diagonal Padé approximant
//! `r_m = q_m⁻¹ p_m` of degree m has a backward error below the unit roundoff (Higham's θ_m);
//! beyond θ_13 the matrix is scaled by `2⁻ˢ`, `s = ⌈log₂(‖X‖₁/θ_13)⌉`, and the result squared
//! s times.

use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

const THETA: [(usize, f64); 4] = [
    (3, 1.495585217958292e-2),
    (5, 2.539_398_330_063_23e-1),
    (7, 9.504178996162932e-1),
    (9, 2.097847961257068e0),
];
const THETA_13: f64 = 5.371920351148152;

const B3: [f64; 4] = [120.0, 60.0, 12.0, 1.0];
const B5: [f64; 6] = [30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0];
const B7: [f64; 8] = [17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0];
const B9: [f64; 10] = [
    17643225600.0,
    8821612800.0,
    2075673600.0,
    302702400.0,
    30270240.0,
    2162160.0,
    110880.0,
    3960.0,
    90.0,
    1.0,
];
const B13: [f64; 14] = [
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

/// What [`expm_with_info`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ExpmInfo {
    /// The Padé degree used (3, 5, 7, 9 or 13).
    pub degree: usize,
    /// The number of squarings s.
    pub squarings: u32,
}

/// `exp(X)` for a square matrix X.
///
/// # Errors
/// [`Error::SizeMismatch`] for a non-square X, [`Error::NonFinite`] for a non-finite entry,
/// [`Error::Exponential`] when the norm is too large (`‖X‖₁ > 1e300`) or the Padé denominator
/// is singular.
pub fn expm(X: MatRef<'_, f64>) -> Result<Mat<f64>> {
    expm_with_info(X).map(|(E, _)| E)
}

/// `exp(X)` and the degree / number of squarings used.
///
/// # Errors
/// As [`expm`].
pub fn expm_with_info(X: MatRef<'_, f64>) -> Result<(Mat<f64>, ExpmInfo)> {
    check_square(X, "expm")?;
    let n = X.nrows();
    if n == 0 {
        return Ok((Mat::zeros(0, 0), ExpmInfo { degree: 3, squarings: 0 }));
    }
    let norm = norm1(X);
    if norm > 1e300 {
        return Err(Error::Exponential { reason: "the 1-norm exceeds 1e300" });
    }
    for &(m, theta) in &THETA {
        if norm <= theta {
            let R = pade(X, m)?;
            return Ok((R, ExpmInfo { degree: m, squarings: 0 }));
        }
    }
    let s = (norm / THETA_13).log2().ceil().max(0.0) as u32;
    let scaled = X * faer::Scale(0.5f64.powi(s as i32));
    let mut R = pade(scaled.as_ref(), 13)?;
    for _ in 0..s {
        R = mul(R.as_ref(), R.as_ref());
    }
    Ok((R, ExpmInfo { degree: 13, squarings: s }))
}

/// `(exp X, L(X, E))`: the exponential and its Fréchet derivative in the direction E, from
/// the exponential of the 2n × 2n block matrix `[[X, E], [0, X]]`.
///
/// # Errors
/// As [`expm`]; [`Error::SizeMismatch`] when E is not the size of X.
pub fn expm_frechet(X: MatRef<'_, f64>, E: MatRef<'_, f64>) -> Result<(Mat<f64>, Mat<f64>)> {
    check_square(X, "expm_frechet")?;
    if E.shape() != X.shape() {
        return Err(Error::SizeMismatch {
            operation: "expm_frechet",
            left: "X",
            left_size: crate::error::size2(X.nrows(), X.ncols()),
            right: "E",
            right_size: crate::error::size2(E.nrows(), E.ncols()),
        });
    }
    check_finite(E, "expm_frechet direction")?;
    let n = X.nrows();
    let B = Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => X[(i, j)],
        (true, false) => E[(i, j - n)],
        (false, false) => X[(i - n, j - n)],
        (false, true) => 0.0,
    });
    let R = expm(B.as_ref())?;
    Ok((R.as_ref().submatrix(0, 0, n, n).to_owned(), R.as_ref().submatrix(0, n, n, n).to_owned()))
}

/// The Fréchet derivatives `L(X, E_m)` for many directions, in parallel (deterministic).
///
/// # Errors
/// As [`expm_frechet`], for the first failing direction.
pub fn expm_frechet_many(X: MatRef<'_, f64>, directions: &[MatRef<'_, f64>]) -> Result<Vec<Mat<f64>>> {
    directions.par_iter().map(|E| expm_frechet(X, *E).map(|(_, L)| L)).collect()
}

/// `r_m(X) = q_m(X)⁻¹ p_m(X)`.
fn pade(X: MatRef<'_, f64>, m: usize) -> Result<Mat<f64>> {
    let n = X.nrows();
    let I = Mat::<f64>::identity(n, n);
    let X2 = mul(X, X);
    let (U, V) = if m == 13 {
        let b = &B13;
        let X4 = mul(X2.as_ref(), X2.as_ref());
        let X6 = mul(X4.as_ref(), X2.as_ref());
        let inner_u = &X6 * faer::Scale(b[13]) + &X4 * faer::Scale(b[11]) + &X2 * faer::Scale(b[9]);
        let u = mul(X6.as_ref(), inner_u.as_ref())
            + &X6 * faer::Scale(b[7])
            + &X4 * faer::Scale(b[5])
            + &X2 * faer::Scale(b[3])
            + &I * faer::Scale(b[1]);
        let U = mul(X, u.as_ref());
        let inner_v = &X6 * faer::Scale(b[12]) + &X4 * faer::Scale(b[10]) + &X2 * faer::Scale(b[8]);
        let V = mul(X6.as_ref(), inner_v.as_ref())
            + &X6 * faer::Scale(b[6])
            + &X4 * faer::Scale(b[4])
            + &X2 * faer::Scale(b[2])
            + &I * faer::Scale(b[0]);
        (U, V)
    } else {
        let b: &[f64] = match m {
            3 => &B3,
            5 => &B5,
            7 => &B7,
            _ => &B9,
        };
        // Even powers X^0, X^2, ..., X^{m-1}.
        let mut powers = vec![I.clone(), X2.clone()];
        while powers.len() < m.div_ceil(2) {
            let last = powers.last().map_or_else(|| I.clone(), |p| mul(p.as_ref(), X2.as_ref()));
            powers.push(last);
        }
        let mut u = Mat::<f64>::zeros(n, n);
        let mut V = Mat::<f64>::zeros(n, n);
        for (j, P) in powers.iter().enumerate() {
            u += P * faer::Scale(b[2 * j + 1]);
            V += P * faer::Scale(b[2 * j]);
        }
        (mul(X, u.as_ref()), V)
    };
    let lu = (&V - &U).partial_piv_lu();
    let R = lu.solve(&V + &U);
    if !R.as_ref().col_iter().all(|c| c.iter().all(|x| x.is_finite())) {
        return Err(Error::Exponential { reason: "the Padé denominator is singular" });
    }
    Ok(R)
}

fn mul(A: MatRef<'_, f64>, B: MatRef<'_, f64>) -> Mat<f64> {
    let mut C = Mat::<f64>::zeros(A.nrows(), B.ncols());
    faer::linalg::matmul::matmul(C.as_mut(), Accum::Replace, A, B, 1.0, Par::Seq);
    C
}

/// The 1-norm (largest absolute column sum).
pub(crate) fn norm1(X: MatRef<'_, f64>) -> f64 {
    X.col_iter().map(|c| c.iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max)
}

fn check_square(X: MatRef<'_, f64>, operation: &'static str) -> Result<()> {
    if X.nrows() != X.ncols() {
        return Err(Error::SizeMismatch {
            operation,
            left: "X",
            left_size: crate::error::size2(X.nrows(), X.ncols()),
            right: "a square matrix",
            right_size: crate::error::size2(X.nrows(), X.nrows()),
        });
    }
    check_finite(X, "matrix exponential argument")
}

fn check_finite(X: MatRef<'_, f64>, what: &'static str) -> Result<()> {
    for i in 0..X.nrows() {
        for j in 0..X.ncols() {
            let value = X[(i, j)];
            if !value.is_finite() {
                return Err(Error::NonFinite { what, index: i * X.ncols() + j, value });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// exp by a long Taylor series with scaling (reference for small matrices).
    fn series(X: MatRef<'_, f64>) -> Mat<f64> {
        let n = X.nrows();
        let s = 8;
        let Y = X * faer::Scale(0.5f64.powi(s));
        let mut term = Mat::<f64>::identity(n, n);
        let mut sum = term.clone();
        for j in 1..40 {
            term = mul(term.as_ref(), Y.as_ref()) * faer::Scale(1.0 / f64::from(j));
            sum += &term;
        }
        for _ in 0..s {
            sum = mul(sum.as_ref(), sum.as_ref());
        }
        sum
    }

    fn test_matrix(n: usize, scale: f64, seed: u64) -> Mat<f64> {
        let mut state = seed;
        Mat::from_fn(n, n, |_, _| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * scale
        })
    }

    fn max_diff(A: MatRef<'_, f64>, B: MatRef<'_, f64>) -> f64 {
        (A - B).norm_max()
    }

    #[test]
    fn matches_series_at_every_degree() {
        // Norms spanning every branch: degree 3, 5, 7, 9, 13 without and with squaring.
        for (i, scale) in [1e-3, 0.05, 0.2, 0.4, 0.9, 3.0, 20.0].into_iter().enumerate() {
            let X = test_matrix(8, scale, 7 + i as u64);
            let (E, info) = expm_with_info(X.as_ref()).unwrap();
            let R = series(X.as_ref());
            let rel = max_diff(E.as_ref(), R.as_ref()) / R.norm_max();
            assert!(
                rel < 1e-12,
                "scale {scale}: degree {} s {}: rel error {rel}",
                info.degree,
                info.squarings
            );
        }
    }

    #[test]
    fn diagonal_and_nilpotent_closed_forms() {
        let X = Mat::from_fn(3, 3, |i, j| if i == j { [0.5, -2.0, 7.0][i] } else { 0.0 });
        let E = expm(X.as_ref()).unwrap();
        for i in 0..3 {
            let want = [0.5f64, -2.0, 7.0][i].exp();
            assert!((E[(i, i)] - want).abs() <= 1e-13 * want);
        }
        // exp([[0, a], [0, 0]]) = [[1, a], [0, 1]].
        let N = Mat::from_fn(2, 2, |i, j| if i == 0 && j == 1 { 3.5 } else { 0.0 });
        let E = expm(N.as_ref()).unwrap();
        assert!((E[(0, 1)] - 3.5).abs() < 1e-14 && (E[(0, 0)] - 1.0).abs() < 1e-15);
        // A rotation generator gives the rotation by that angle.
        let t = 2.3f64;
        let J = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 1) => -t,
            (1, 0) => t,
            _ => 0.0,
        });
        let R = expm(J.as_ref()).unwrap();
        assert!((R[(0, 0)] - t.cos()).abs() < 1e-14 && (R[(1, 0)] - t.sin()).abs() < 1e-14);
    }

    #[test]
    fn frechet_matches_finite_differences() {
        for scale in [0.1, 1.0, 8.0] {
            let X = test_matrix(6, scale, 3);
            let E = test_matrix(6, 1.0, 11);
            let (_, L) = expm_frechet(X.as_ref(), E.as_ref()).unwrap();
            let h = 1e-5;
            let plus = expm((&X + &E * faer::Scale(h)).as_ref()).unwrap();
            let minus = expm((&X - &E * faer::Scale(h)).as_ref()).unwrap();
            let fd = (&plus - &minus) * faer::Scale(0.5 / h);
            let rel = max_diff(L.as_ref(), fd.as_ref()) / L.norm_max();
            assert!(rel < 1e-7, "scale {scale}: rel {rel}");
        }
    }

    #[test]
    fn frechet_of_commuting_direction() {
        // For E = X, L(X, X) = X exp(X).
        let X = test_matrix(5, 2.0, 5);
        let (eX, L) = expm_frechet(X.as_ref(), X.as_ref()).unwrap();
        let want = mul(X.as_ref(), eX.as_ref());
        assert!(max_diff(L.as_ref(), want.as_ref()) < 1e-11 * want.norm_max());
    }

    #[test]
    fn bad_input_is_an_error() {
        let X = Mat::<f64>::zeros(2, 3);
        assert!(matches!(expm(X.as_ref()), Err(Error::SizeMismatch { .. })));
        let mut Y = Mat::<f64>::zeros(2, 2);
        Y[(1, 0)] = f64::NAN;
        assert!(matches!(expm(Y.as_ref()), Err(Error::NonFinite { index: 2, .. })));
        let Z = Mat::from_fn(2, 2, |_, _| 1e305);
        assert!(matches!(expm(Z.as_ref()), Err(Error::Exponential { .. })));
        let (E0, info) = expm_with_info(Mat::<f64>::zeros(4, 4).as_ref()).unwrap();
        assert_eq!(E0, Mat::<f64>::identity(4, 4));
        assert_eq!(info.squarings, 0);
    }
}
