//! Stable subspaces (spec §4.4): the directions of the reference basis in which the learned
//! maps are reliable, their error spectrum, and a per-point confidence on the reference.
//!
//! With the training residuals `E_i = C_i(w*) − X_i` (k2 × k1, shape 1 = the reference R), the
//! subspace `Y` (k1 × d, `YᵀY = I`) minimising `Σ_i ‖E_i Y‖²_F` is spanned by the d eigenvectors
//! of `H = (1/m) Σ_i E_iᵀ E_i` with the smallest eigenvalues `σ_1² ≤ … ≤ σ_d²` (the error
//! spectrum: `σ_j²` is the mean squared error of the maps on the unit function `Φ_R y_j`).
//! The confidence of a point x of R is the fraction of its spectral delta inside the subspace,
//! `‖Φ_R(x) Y‖² / ‖Φ_R(x)‖² ∈ [0, 1]` (over the first k1 functions).

use faer::{Mat, MatRef, Side};

use crate::weighted::{PairProblem, WeightedConfig, weighted_fmap};
use crate::{Error, Result};

/// A stable subspace of the reference basis.
#[derive(Clone, Debug, PartialEq)]
pub struct StableSubspace {
    /// `Y` (k1 × d), orthonormal columns, most reliable first.
    pub Y: Mat<f64>,
    /// All k1 eigenvalues of `H` in ascending order (the first d belong to Y); each ≥ 0.
    pub error_spectrum: Vec<f64>,
}

impl StableSubspace {
    /// The dimension d.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.Y.ncols()
    }
}

/// The residuals `E_i = C_i(w) − X_i` of training pairs at weights `w`.
///
/// # Errors
/// As [`weighted_fmap`]; [`Error::Empty`] for a pair without ground truth.
pub fn training_residuals(
    pairs: &[PairProblem],
    w: &[f64],
    config: &WeightedConfig,
) -> Result<Vec<Mat<f64>>> {
    pairs
        .iter()
        .map(|pair| {
            let X = pair.X.as_ref().ok_or(Error::Empty { what: "ground truth of a training pair" })?;
            Ok(weighted_fmap(pair, w, config)? - X)
        })
        .collect()
}

/// The d-dimensional stable subspace of residuals `E_i` (each k2_i × k1, same k1).
///
/// # Errors
/// [`Error::Empty`] for no residual, [`Error::SizeMismatch`] for different k1,
/// [`Error::InvalidParameter`] for `d = 0` or `d > k1`.
pub fn stable_subspace(residuals: &[Mat<f64>], d: usize) -> Result<StableSubspace> {
    let Some(first) = residuals.first() else {
        return Err(Error::Empty { what: "residuals" });
    };
    let k1 = first.ncols();
    if d == 0 || d > k1 {
        return Err(Error::InvalidParameter {
            name: "subspace dimension d",
            value: d as f64,
            expected: "between 1 and k1",
        });
    }
    let mut H = Mat::<f64>::zeros(k1, k1);
    for E in residuals {
        if E.ncols() != k1 {
            return Err(Error::SizeMismatch {
                what: "columns of a residual (k1)",
                expected: k1,
                found: E.ncols(),
            });
        }
        H += E.transpose() * E;
    }
    H *= faer::Scale(1.0 / residuals.len() as f64);
    // Symmetrise exactly before the eigensolver.
    let H = Mat::from_fn(k1, k1, |i, j| 0.5 * (H[(i, j)] + H[(j, i)]));
    let evd = H.self_adjoint_eigen(Side::Lower).map_err(|_| Error::InvalidParameter {
        name: "H",
        value: f64::NAN,
        expected: "a finite matrix",
    })?;
    let S = evd.S();
    let mut order: Vec<usize> = (0..k1).collect();
    order.sort_by(|&a, &b| S[a].total_cmp(&S[b]).then(a.cmp(&b)));
    let U = evd.U();
    let Y = Mat::from_fn(k1, d, |i, j| {
        // Sign rule: the largest-magnitude entry of each column is positive.
        let col = order[j];
        let imax = (0..k1).fold(0, |m, r| if U[(r, col)].abs() > U[(m, col)].abs() { r } else { m });
        U[(i, col)] * U[(imax, col)].signum()
    });
    let error_spectrum = order.iter().map(|&j| S[j].max(0.0)).collect();
    Ok(StableSubspace { Y, error_spectrum })
}

/// The per-point confidence `‖Φ(x) Y‖² / ‖Φ(x)‖²` over the first k1 = `Y.nrows()` columns of
/// `Phi` (n × ≥ k1), one value in `[0, 1]` per vertex (0 where `Φ(x) = 0`).
///
/// # Errors
/// [`Error::SizeMismatch`] when `Phi` has fewer than k1 columns.
pub fn point_confidence(Phi: MatRef<'_, f64>, Y: MatRef<'_, f64>) -> Result<Vec<f64>> {
    let k1 = Y.nrows();
    if Phi.ncols() < k1 {
        return Err(Error::SizeMismatch {
            what: "basis functions for the confidence",
            expected: k1,
            found: Phi.ncols(),
        });
    }
    let P = Phi.subcols(0, k1);
    let PY = P * Y;
    Ok((0..P.nrows())
        .map(|x| {
            let all: f64 = (0..k1).map(|j| P[(x, j)].powi(2)).sum();
            let inside: f64 = (0..Y.ncols()).map(|j| PY[(x, j)].powi(2)).sum();
            if all > 0.0 { (inside / all).clamp(0.0, 1.0) } else { 0.0 }
        })
        .collect())
}
