//! Dense linear-algebra helpers for k × k (and small n × n) operators: SPD solves,
//! pseudo-inverses with an explicit relative cut-off, sparse × dense products.

use crate::error::{Error, Result, mismatch};
use faer::linalg::solvers::Solve;
use faer::sparse::SparseColMatRef;
use faer::{Accum, Mat, MatRef, Side};

/// Relative cut-off of pseudo-inverses: singular values (or |eigenvalues|) below
/// `PINV_RTOL · max` are treated as zero.
pub const PINV_RTOL: f64 = 1e-10;

/// Relative cut-off for eigenvalues in `Λ⁺`: `λ_i ≤ LAMBDA_RTOL · max|λ|` gives `1/λ_i := 0`
/// (spec §2.7: the first eigenvalue comes out as ±1e-12 and must never be divided by).
pub const LAMBDA_RTOL: f64 = 1e-9;

/// `Λ⁺`: `1/λ_i`, or 0 for `|λ_i| ≤ LAMBDA_RTOL · max|λ|`.
#[must_use]
pub fn lambda_pinv(lambda: &[f64]) -> Vec<f64> {
    let max = lambda.iter().fold(0.0f64, |m, l| m.max(l.abs()));
    lambda.iter().map(|&l| if l.abs() <= LAMBDA_RTOL * max || l == 0.0 { 0.0 } else { 1.0 / l }).collect()
}

/// `S X` for sparse S (n × n) and dense X (n × k).
pub(crate) fn sparse_times(S: SparseColMatRef<'_, usize, f64>, X: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(S.nrows(), X.ncols());
    faer::sparse::linalg::matmul::sparse_dense_matmul(
        out.as_mut(),
        Accum::Replace,
        S,
        X,
        1.0,
        faer::get_global_parallelism(),
    );
    out
}

/// `Xᵀ S Y` (k × l) for sparse S.
pub(crate) fn sandwich(
    X: MatRef<'_, f64>,
    S: SparseColMatRef<'_, usize, f64>,
    Y: MatRef<'_, f64>,
) -> Mat<f64> {
    let SY = sparse_times(S, Y);
    X.transpose() * SY
}

/// `A⁻¹ B` for symmetric positive-definite A.
pub(crate) fn spd_solve(A: MatRef<'_, f64>, B: MatRef<'_, f64>, what: &'static str) -> Result<Mat<f64>> {
    let sym = symmetrized(A);
    let llt = sym.llt(Side::Lower).map_err(|_| Error::NotPositiveDefinite { what })?;
    Ok(llt.solve(B))
}

/// `(A + Aᵀ)/2`.
pub(crate) fn symmetrized(A: MatRef<'_, f64>) -> Mat<f64> {
    Mat::from_fn(A.nrows(), A.ncols(), |i, j| 0.5 * (A[(i, j)] + A[(j, i)]))
}

/// The Moore–Penrose pseudo-inverse of a symmetric matrix (eigenvalues with
/// `|μ| ≤ PINV_RTOL · max|μ|` dropped).
pub(crate) fn pinv_symmetric(M: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let sym = symmetrized(M);
    let evd = sym
        .self_adjoint_eigen(Side::Lower)
        .map_err(|_| Error::Decomposition { what: "eigendecomposition" })?;
    let (U, S) = (evd.U(), evd.S());
    let s = S.column_vector();
    let max = (0..s.nrows()).fold(0.0f64, |m, i| m.max(s[i].abs()));
    let inv: Vec<f64> =
        (0..s.nrows()).map(|i| if s[i].abs() > PINV_RTOL * max { 1.0 / s[i] } else { 0.0 }).collect();
    let US = Mat::from_fn(U.nrows(), U.ncols(), |i, j| U[(i, j)] * inv[j]);
    Ok(&US * U.transpose())
}

/// The Moore–Penrose pseudo-inverse of any matrix (singular values `≤ PINV_RTOL · σ_max`
/// dropped).
///
/// # Errors
/// [`Error::Decomposition`] when the SVD fails (non-finite input).
pub fn pinv(M: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let svd = M.thin_svd().map_err(|_| Error::Decomposition { what: "singular value decomposition" })?;
    let (U, V) = (svd.U(), svd.V());
    let s = svd.S().column_vector();
    let max = (0..s.nrows()).fold(0.0f64, |m, i| m.max(s[i]));
    let inv: Vec<f64> =
        (0..s.nrows()).map(|i| if s[i] > PINV_RTOL * max { 1.0 / s[i] } else { 0.0 }).collect();
    let VS = Mat::from_fn(V.nrows(), V.ncols(), |i, j| V[(i, j)] * inv[j]);
    Ok(&VS * U.transpose())
}

/// Checks `A.ncols() == B.nrows()` for a product.
pub(crate) fn check_product(
    operation: &'static str,
    left: &'static str,
    A: MatRef<'_, f64>,
    right: &'static str,
    B: MatRef<'_, f64>,
) -> Result<()> {
    if A.ncols() != B.nrows() {
        return Err(mismatch(operation, left, A.shape(), right, B.shape()));
    }
    Ok(())
}

/// The first non-finite entry of M as an error.
pub(crate) fn check_finite(what: &'static str, M: MatRef<'_, f64>) -> Result<()> {
    for j in 0..M.ncols() {
        for i in 0..M.nrows() {
            let value = M[(i, j)];
            if !value.is_finite() {
                return Err(Error::NonFinite { what, index: j * M.nrows() + i, value });
            }
        }
    }
    Ok(())
}

/// Relative Frobenius distance `‖A − B‖_F / max(‖B‖_F, tiny)`.
#[must_use]
pub fn relative_frobenius(A: MatRef<'_, f64>, B: MatRef<'_, f64>) -> f64 {
    let d = A - B;
    d.norm_l2() / B.norm_l2().max(f64::MIN_POSITIVE)
}
