//! Functional-map inference from deformations (thesis 8.7.2, spec part 2 §4.7), re-exported by
//! [`crate::deform`].
//!
//! Two shapes 1 and 2 undergo "the same" deformations (the same motions performed by two
//! characters); their operators in the bases of the rest shapes, `Y_p = Φ_1ᵀ D_1^{(p)} Φ_1`
//! (k1 × k1) and `X_p = Φ_2ᵀ D_2^{(p)} Φ_2` (k2 × k2), must commute with the functional map
//! `C = C_12` (k2 × k1). For pose sequences, [`displacement_operators`] gives them as the
//! infinitesimal shape differences `Δ_U` of the rigidly aligned displacement fields; any
//! symmetric operators in the rest bases will do (the finite unified differences
//! `S(X_pose) − W` of `opsurf_shape_diff::Deformable` too, but see that function for why they
//! fail on real poses). This adds to the energy of `opsurf_fmap::fit`
//! (descriptor preservation and Laplacian commutativity, the same weights and conventions) the
//! deformation term
//!
//! ```text
//! E(C) = ½ w_d ‖C P1 − P2‖²_F + ½ w_l Σ_ij M_ij C_ij² + ½ ε Σ_{j ≥ 2} C_ij²
//!      + ½ β Σ_p ‖C Y_p − X_p C‖²_F,          M_ij = (λ2_i − λ1_j)² / Σ_ab (λ2_a − λ1_b)²,
//! ```
//!
//! with the first column fixed, `C e_1 = c_0 e_1` (`c_0 = s √(area2/area1)`, as in fmap), and
//! minimises it exactly. With `vec` column-major (index `j k2 + i` for `C_ij`) the deformation
//! term is `½ β Σ_p ‖(Y_pᵀ ⊗ I − I ⊗ X_p) vec C‖²`, so the Hessian is
//!
//! ```text
//! H = w_d (P1 P1ᵀ ⊗ I) + diag(w_l M + ε) + β Σ_p [(Y_p Y_pᵀ) ⊗ I + I ⊗ (X_pᵀ X_p) − Y_p ⊗ X_p − Y_pᵀ ⊗ X_pᵀ],
//! ```
//!
//! assembled densely on the k2(k1 − 1) free entries in `O(k⁴ p)` and factored (Cholesky). The
//! system is dense, which limits k to about 60 (3540 unknowns).
//!
//! The weight β is relative: the absolute weight is `β · w_d tr(P1' P1'ᵀ) / Σ_p (‖Y_p‖²_F +
//! ‖X_p‖²_F)` (P1' the rows 2..k1 of P1), so β = 1 makes all deformation terms together about as
//! stiff as the descriptor term. With β = 0 the minimiser is that of `opsurf_fmap::fit` with
//! the same descriptors, weights and ridge.

use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::sparse::SparseColMatRef;
use faer::{Mat, MatRef, Side};
use opsurf_shape_diff::DeformableSurface;
use opsurf_shape_diff::deform::project;

/// Weights of [`fit_with_deformations`] (defaults: fmap's `w_d = 0.1`, `w_l = 1e-3`, ridge
/// `1e-10`, and β = 10: on the Sumner cat → lion with the nine poses'
/// [`displacement_operators`] at k = 30, β = 3, 10 and 30 give mean geodesic errors 0.088,
/// 0.056 and 0.060, against 0.42 without the term and 0.22 at β = 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeformationFitConfig {
    /// `w_d`, the descriptor-preservation weight.
    pub descriptor_weight: f64,
    /// `w_l`, the Laplacian-commutativity weight (squared-difference mask, divided by its sum).
    pub laplacian_weight: f64,
    /// β, the relative weight of the deformation commutativity terms (module docs); 0 turns
    /// them off.
    pub deformation_weight: f64,
    /// The ridge ε relative to `w_d tr(P1' P1'ᵀ)/(k1 − 1)`, as `opsurf_fmap::FitConfig::ridge`.
    pub ridge: f64,
}

impl Default for DeformationFitConfig {
    fn default() -> Self {
        DeformationFitConfig {
            descriptor_weight: 1e-1,
            laplacian_weight: 1e-3,
            deformation_weight: 10.0,
            ridge: 1e-10,
        }
    }
}

/// Energies at the solution of [`fit_with_deformations`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct DeformationFitInfo {
    /// `½ w_d ‖C P1 − P2‖²_F`.
    pub descriptor_energy: f64,
    /// `½ w_l Σ M_ij C_ij²`.
    pub laplacian_energy: f64,
    /// `½ β Σ_p ‖C Y_p − X_p C‖²_F` (with the absolute β).
    pub deformation_energy: f64,
    /// `Σ_p ‖C Y_p − X_p C‖²_F / Σ_p ‖X_p C‖²_F`: how far the map is from commuting with the
    /// deformations (0 when it does exactly).
    pub relative_commutativity: f64,
    /// The absolute weight β used.
    pub deformation_weight_used: f64,
    /// The absolute ridge ε used.
    pub ridge_used: f64,
}

/// The coefficients `P = Φᵀ A F` (k × p) of descriptors F (n × p), each column first divided by
/// its A-norm `√(fᵀ A f)` (the normalisation of `opsurf_fmap::fit`).
///
/// # Errors
/// [`Error::DimensionMismatch`] for inconsistent sizes, [`Error::NonFinite`] for NaN,
/// [`Error::NotPositive`] for a column of zero A-norm.
pub fn descriptor_coefficients(
    Phi: MatRef<'_, f64>,
    A: SparseColMatRef<'_, usize, f64>,
    F: MatRef<'_, f64>,
) -> Result<Mat<f64>> {
    let n = Phi.nrows();
    if A.nrows() != n || A.ncols() != n || F.nrows() != n {
        return Err(Error::DimensionMismatch { what: "descriptor rows (n)", expected: n, got: F.nrows() });
    }
    check("descriptors", F)?;
    let AF = A * F;
    let mut P = Phi.transpose() * &AF;
    for c in 0..F.ncols() {
        let norm2: f64 = (0..n).map(|i| F[(i, c)] * AF[(i, c)]).sum();
        if !(norm2 > 0.0) {
            return Err(Error::NotPositive { what: "A-norm of a descriptor column", index: c, value: norm2 });
        }
        let s = 1.0 / norm2.sqrt();
        for r in 0..P.nrows() {
            P[(r, c)] *= s;
        }
    }
    Ok(P)
}

/// The deformation operators of a pose sequence of one shape, ready for
/// [`fit_with_deformations`]: for each pose `X_p` (the rest shape's vertices moved), the rigid
/// Procrustes alignment `R X_p + b` onto the rest positions X, the displacement field
/// `U_p = R X_p + b − X` and the matrix `Φᵀ Δ_{U_p} Φ` (k × k, symmetric) of its infinitesimal
/// shape difference (spec §4.2, the thesis' representation of a deformation field as an
/// operator) in the rest shape's basis Φ (n × k).
///
/// The alignment makes the operator independent of where each pose was placed: a pose that is
/// a rigid motion of the rest shape gives `U = 0`. Δ_U is linear in the displacement gradient,
/// so a few badly compressed triangles cannot dominate it. The finite unified difference
/// `S(X_p) − W` (§4.1), which uses the inverse of each deformed face metric, is dominated by
/// them on real pose sequences: on the Sumner cat, 1 % of the faces are compressed by a factor
/// of 4 or more (down to 0.004) and the ten worst carry 33–69 % of Σ_T a_T/σ_min²; the ground-
/// truth cat → lion map then leaves a relative commutativity residual of 7.4 with the unified
/// operators, against 0.21 with these (`cargo xtask deform-checks`).
///
/// # Errors
/// [`Error::DimensionMismatch`] when Φ or a pose does not have the rest shape's n rows;
/// [`Error::NonFinite`] for NaN coordinates; [`Error::Deformation`] from the operator.
pub fn displacement_operators(
    rest: &DeformableSurface,
    Phi: MatRef<'_, f64>,
    poses: &[&[[f64; 3]]],
) -> Result<Vec<Mat<f64>>> {
    let X = rest.positions();
    if Phi.nrows() != X.len() {
        return Err(Error::DimensionMismatch { what: "basis rows (n)", expected: X.len(), got: Phi.nrows() });
    }
    poses
        .iter()
        .map(|pose| {
            if pose.len() != X.len() {
                return Err(Error::DimensionMismatch {
                    what: "pose vertices (n)",
                    expected: X.len(),
                    got: pose.len(),
                });
            }
            let aligned = crate::procrustes(pose, X)?.aligned;
            let U: Vec<[f64; 3]> =
                aligned.iter().zip(X).map(|(p, x)| [p[0] - x[0], p[1] - x[1], p[2] - x[2]]).collect();
            Ok(project(&rest.infinitesimal(&U)?, Phi)?)
        })
        .collect()
}

fn check(what: &'static str, M: MatRef<'_, f64>) -> Result<()> {
    for j in 0..M.ncols() {
        for i in 0..M.nrows() {
            if !M[(i, j)].is_finite() {
                return Err(Error::NonFinite { what, index: j * M.nrows() + i, value: M[(i, j)] });
            }
        }
    }
    Ok(())
}

/// The functional map `C_12` (k2 × k1) minimising descriptor preservation, Laplacian
/// commutativity and the deformation commutativity terms (module docs), with `C e_1 =
/// first_entry · e_1`.
///
/// `P1` (k1 × p) and `P2` (k2 × p) are descriptor coefficients ([`descriptor_coefficients`]),
/// `lambda1`, `lambda2` the first k1 and k2 eigenvalues, `ops` the pairs `(Y_p, X_p)` of
/// corresponding deformation operators (k1 × k1 on shape 1, k2 × k2 on shape 2).
///
/// # Errors
/// [`Error::DimensionMismatch`] for inconsistent sizes (k1 < 2 included), [`Error::NonFinite`],
/// [`Error::InvalidParameter`] for a negative or non-finite weight, [`Error::Factorization`]
/// when the system is not positive definite (ridge 0 and an underdetermined problem).
pub fn fit_with_deformations(
    P1: MatRef<'_, f64>,
    P2: MatRef<'_, f64>,
    lambda1: &[f64],
    lambda2: &[f64],
    first_entry: f64,
    ops: &[(MatRef<'_, f64>, MatRef<'_, f64>)],
    config: &DeformationFitConfig,
) -> Result<(Mat<f64>, DeformationFitInfo)> {
    let (k1, k2) = (P1.nrows(), P2.nrows());
    if k1 < 2 || k2 == 0 {
        return Err(Error::DimensionMismatch {
            what: "basis sizes (k1 ≥ 2, k2 ≥ 1)", expected: 2, got: k1
        });
    }
    if P1.ncols() != P2.ncols() {
        return Err(Error::DimensionMismatch {
            what: "descriptor columns of P2",
            expected: P1.ncols(),
            got: P2.ncols(),
        });
    }
    if lambda1.len() != k1 || lambda2.len() != k2 {
        return Err(Error::DimensionMismatch {
            what: "eigenvalues (k1, then k2)",
            expected: if lambda1.len() != k1 { k1 } else { k2 },
            got: if lambda1.len() != k1 { lambda1.len() } else { lambda2.len() },
        });
    }
    check("P1", P1)?;
    check("P2", P2)?;
    crate::error::check_finite("eigenvalues", lambda1)?;
    crate::error::check_finite("eigenvalues", lambda2)?;
    for (Y, X) in ops {
        if Y.nrows() != k1 || Y.ncols() != k1 {
            return Err(Error::DimensionMismatch {
                what: "deformation operator Y (k1)",
                expected: k1,
                got: Y.nrows(),
            });
        }
        if X.nrows() != k2 || X.ncols() != k2 {
            return Err(Error::DimensionMismatch {
                what: "deformation operator X (k2)",
                expected: k2,
                got: X.nrows(),
            });
        }
        check("deformation operator Y", *Y)?;
        check("deformation operator X", *X)?;
    }
    for (name, value) in [
        ("descriptor_weight", config.descriptor_weight),
        ("laplacian_weight", config.laplacian_weight),
        ("deformation_weight", config.deformation_weight),
        ("ridge", config.ridge),
        ("first_entry", first_entry.abs()),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(Error::InvalidParameter { name, value, reason: "must be finite and non-negative" });
        }
    }
    let (w_d, w_l) = (config.descriptor_weight, config.laplacian_weight);
    let G1 = P1 * P1.transpose();
    let trace_free: f64 = (1..k1).map(|j| G1[(j, j)]).sum();
    let eps = config.ridge * (w_d * trace_free / (k1 - 1) as f64).max(f64::MIN_POSITIVE);
    let mut mask = Mat::from_fn(k2, k1, |i, j| (lambda2[i] - lambda1[j]).powi(2));
    let msum: f64 = (0..k1).map(|j| (0..k2).map(|i| mask[(i, j)]).sum::<f64>()).sum();
    if msum > 0.0 {
        mask = Mat::from_fn(k2, k1, |i, j| mask[(i, j)] / msum);
    }
    let op_norm: f64 = ops.iter().map(|(Y, X)| Y.squared_norm_l2() + X.squared_norm_l2()).sum();
    let beta = if config.deformation_weight > 0.0 && op_norm > 0.0 {
        config.deformation_weight * w_d * trace_free.max(f64::MIN_POSITIVE) / op_norm
    } else {
        0.0
    };
    let mut SY = Mat::<f64>::zeros(k1, k1);
    let mut SX = Mat::<f64>::zeros(k2, k2);
    if beta > 0.0 {
        for (Y, X) in ops {
            SY += *Y * Y.transpose();
            SX += X.transpose() * *X;
        }
    }
    // H[(j, i), (l, m)] for columns j, l of C (any) and rows i, m.
    let entry = |j: usize, i: usize, l: usize, m: usize| -> f64 {
        let mut h = 0.0;
        if i == m {
            h += w_d * G1[(j, l)] + beta * SY[(j, l)];
            if j == l {
                h += w_l * mask[(i, j)] + eps;
            }
        }
        if beta > 0.0 {
            if j == l {
                h += beta * SX[(i, m)];
            }
            let cross: f64 = ops.iter().map(|(Y, X)| Y[(j, l)] * X[(i, m)] + Y[(l, j)] * X[(m, i)]).sum();
            h -= beta * cross;
        }
        h
    };
    let nf = k2 * (k1 - 1);
    let H = Mat::from_fn(nf, nf, |r, c| entry(r / k2 + 1, r % k2, c / k2 + 1, c % k2));
    let P2P1 = P2 * P1.transpose();
    let b = Mat::from_fn(nf, 1, |r, _| {
        let (j, i) = (r / k2 + 1, r % k2);
        w_d * P2P1[(i, j)] - first_entry * entry(j, i, 0, 0)
    });
    let llt = H.llt(Side::Lower).map_err(|_| Error::Factorization {
        system: "functional map with deformation terms",
        reason: "the normal matrix is not positive definite (raise the ridge)".into(),
    })?;
    let x = llt.solve(b.as_ref());
    let mut C = Mat::<f64>::zeros(k2, k1);
    C[(0, 0)] = first_entry;
    for r in 0..nf {
        C[(r % k2, r / k2 + 1)] = x[(r, 0)];
    }
    let R = &C * P1 - P2;
    let descriptor_energy = 0.5 * w_d * R.squared_norm_l2();
    let mut laplacian_energy = 0.0;
    for j in 0..k1 {
        for i in 0..k2 {
            laplacian_energy += 0.5 * w_l * mask[(i, j)] * C[(i, j)] * C[(i, j)];
        }
    }
    let (mut num, mut den) = (0.0, 0.0);
    for (Y, X) in ops {
        let XC = *X * &C;
        num += (&C * *Y - &XC).squared_norm_l2();
        den += XC.squared_norm_l2();
    }
    let info = DeformationFitInfo {
        descriptor_energy,
        laplacian_energy,
        deformation_energy: 0.5 * beta * num,
        relative_commutativity: if den > 0.0 { num / den } else { num },
        deformation_weight_used: beta,
        ridge_used: eps,
    };
    Ok((C, info))
}
