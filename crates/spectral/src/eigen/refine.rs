//! Refinement of converged Lanczos pairs whose measured residual is above the target.
//!
//! The Lanczos convergence test bounds the residual of the *shift-inverted* operator,
//! `‖OP x − θ x‖_A ≤ tol · θ`. For the original pencil this gives
//! `(W − λA) x = −θ⁻¹ (W − σA) r` with `r = OP x − θ x`, and `W − σA` amplifies whatever
//! high-frequency rounding noise `r` carries by up to `λ_max / λ`. On meshes with a wide
//! spectrum (tiny triangles next to large ones, e.g. igea at 134k vertices, where
//! `λ_max / λ_k ≈ 10³–10⁴`) a few pairs pass the test with scaled residuals of a few 1e-10.
//!
//! One step of shift-inverted subspace iteration on the pairs that miss the target removes
//! that noise, because `OP` damps the component of an error along the eigenvector of `λ_j`
//! by `(λ_i − σ)/(λ_j − σ)`: `y = OP x (λ − σ)` (scaled back to unit size, so y ≈ x),
//! A-orthogonalised against the other pairs and A-orthonormalised, then Rayleigh–Ritz on the
//! pencil itself. Cost: one solve per refined pair and products with the n × k basis; it runs
//! only when the measured residual misses the target.

// Index loops mirror the formulas.
#![allow(clippy::needless_range_loop)]

use faer::sparse::SparseColMatRef;
use faer::sparse::linalg::matmul::sparse_dense_matmul;
use faer::{Accum, Mat, Par, Side};

use super::MassOp;
use super::lanczos::{cholqr_pass, col, col_mut, compress, gemm_sub, gemm_tn};
use super::shift_invert::ShiftInvert;
use crate::{Error, Result};

/// One refinement step of the pairs `J` (indices into the ascending, A-orthonormal
/// `(Lambda, Phi)`, shift `sigma`), the others kept as they are.
///
/// `Y = OP Φ_J (Λ_J − σ)` is A-orthogonalised against the other columns (two block
/// Gram–Schmidt passes; Y ≈ Φ_J, so nothing cancels) and A-orthonormalised (Cholesky QR
/// twice), then Rayleigh–Ritz on `(W, A)` within span(Y) gives the new pairs `J`. The
/// components of Φ_J along the other wanted eigenvectors were already resolved by the Lanczos
/// Rayleigh–Ritz to far below the target; what the step removes is the noise along the
/// unwanted high-frequency ones. Returns `false`, leaving the pairs untouched, when Y is
/// numerically rank deficient (impossible in exact arithmetic).
#[allow(clippy::too_many_arguments)]
pub(crate) fn refine(
    op: &mut ShiftInvert,
    W: SparseColMatRef<'_, usize, f64>,
    mass: &MassOp<'_>,
    sigma: f64,
    Lambda: &mut [f64],
    Phi: &mut Mat<f64>,
    J: &[usize],
    par: Par,
) -> Result<bool> {
    let (n, k, r) = (Phi.nrows(), Phi.ncols(), J.len());
    let threads = par.degree().max(1);
    let mut Y = Mat::<f64>::zeros(n, r);
    for (c, &j) in J.iter().enumerate() {
        mass.apply_col(col(Phi.as_ref(), j), col_mut(Y.as_mut(), c));
    }
    op.solve_in_place(Y.as_mut());
    for (c, &j) in J.iter().enumerate() {
        let s = Lambda[j] - sigma;
        for x in col_mut(Y.as_mut(), c) {
            *x *= s;
        }
    }
    let mut AY = Mat::<f64>::zeros(n, r);
    let mut H = Mat::<f64>::zeros(k, r);
    for _ in 0..2 {
        mass.apply(Y.as_ref(), AY.as_mut(), par);
        gemm_tn(H.as_mut(), Phi.as_ref(), AY.as_ref(), threads);
        for &j in J {
            H.row_mut(j).fill(0.0);
        }
        gemm_sub(Y.as_mut(), Phi.as_ref(), H.as_ref(), threads);
    }
    let (mut R, mut G) = (Mat::<f64>::zeros(r, r), Mat::<f64>::zeros(r, r));
    for _ in 0..2 {
        if !cholqr_pass(Y.as_mut(), &mut AY, mass, &mut R, &mut G, &[], threads) {
            return Ok(false);
        }
    }
    // Rayleigh–Ritz on (W, A) in span(Y): G = Yᵀ W Y (Y A-orthonormal).
    sparse_dense_matmul(AY.as_mut(), Accum::Replace, W, Y.as_ref(), 1.0, par);
    gemm_tn(G.as_mut(), Y.as_ref(), AY.as_ref(), threads);
    for j in 0..r {
        for i in 0..j {
            let s = 0.5 * (G[(i, j)] + G[(j, i)]);
            G[(i, j)] = s;
            G[(j, i)] = s;
        }
    }
    let evd = G.self_adjoint_eigen(Side::Lower).map_err(|_| Error::DenseEigen { n: r })?;
    compress(Y.as_mut(), r, evd.U(), threads);
    // Ascending Ritz values go to the pairs J in index order (the caller re-sorts).
    for (c, &j) in J.iter().enumerate() {
        Lambda[j] = evd.S().column_vector()[c];
        col_mut(Phi.as_mut(), j).copy_from_slice(col(Y.as_ref(), c));
    }
    Ok(true)
}
