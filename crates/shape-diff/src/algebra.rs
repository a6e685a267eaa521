//! The algebra of shape differences (thesis 4.2.3, spec §2.4): composition, inverse, transport
//! through a map, and relative differences in a collection.
//!
//! All functions work on dense operators in any basis. A map `F_MN: L²(M) → L²(N)` is a
//! matrix sending coefficient vectors of M to those of N: `Π_NM` in the full vertex basis
//! ([`point_map_matrix`]), `C_MN` (k_N × k_M) in reduced bases. Its inverse `F_MN⁻¹` is
//! `Π_NMᵀ` for a vertex permutation, and the pseudo-inverse `C⁺` ([`map_inverse`]) in reduced
//! bases, where the identities hold only up to truncation.
//!
//! ```text
//! transport    F_MN⁻¹ D_NP F_MN                    (a difference on N read on M)
//! composition  D_MP = D_MN · (F_MN⁻¹ D_NP F_MN)
//! inverse      D_NM = F_MN D_MN⁻¹ F_MN⁻¹
//! relative     F_MN⁻¹ D_NP F_MN = D_MN⁻¹ D_MP      (only base-to-shape differences needed)
//! ```
//!
//! `D⁻¹` is the Moore–Penrose pseudo-inverse, which for Rustamov's D_C (kernel: constants,
//! range: mean-zero functions) is the inverse on mean-zero functions.

use crate::dense::{check_product, pinv};
use crate::error::{Result, mismatch};
use faer::{Mat, MatRef};
use opsurf_fmap::PointMap;

/// The dense 0/1 matrix `Π_NM` (n_N × n_M) of a vertex map `T_NM`: `F = Π_NM` sends vertex
/// values on M to vertex values on N (`(F f)_y = f_{T[y]}`).
#[must_use]
pub fn point_map_matrix(T_NM: &PointMap) -> Mat<f64> {
    let T = T_NM.T_21();
    Mat::from_fn(T.len(), T_NM.n1(), |y, x| f64::from(u8::from(T[y] as usize == x)))
}

/// The pseudo-inverse `F⁺` of a map (`Π_NMᵀ` for a permutation; `C⁺ = (CᵀC)⁻¹Cᵀ` for an
/// injective reduced map `C`, k_N ≥ k_M).
///
/// # Errors
/// [`crate::Error::Decomposition`] when the SVD fails.
pub fn map_inverse(F: MatRef<'_, f64>) -> Result<Mat<f64>> {
    pinv(F)
}

/// `F_MN⁻¹ D_NP F_MN` (k_M × k_M): the difference `D_NP` living on N, transported to M through
/// `F_MN` (k_N × k_M) and `F_MN_inv` (k_M × k_N).
///
/// # Errors
/// [`crate::Error::ShapeMismatch`] for inconsistent sizes.
pub fn transport(
    D_NP: MatRef<'_, f64>,
    F_MN: MatRef<'_, f64>,
    F_MN_inv: MatRef<'_, f64>,
) -> Result<Mat<f64>> {
    check_product("transport", "D_NP", D_NP, "F_MN", F_MN)?;
    check_product("transport", "F_MN_inv", F_MN_inv, "D_NP", D_NP)?;
    if D_NP.nrows() != D_NP.ncols() {
        return Err(mismatch("transport", "D_NP", D_NP.shape(), "F_MN", F_MN.shape()));
    }
    Ok(F_MN_inv * (D_NP * F_MN))
}

/// `D_MP = D_MN · (F_MN⁻¹ D_NP F_MN)`: the difference from M to P through N.
///
/// # Errors
/// [`crate::Error::ShapeMismatch`] for inconsistent sizes.
pub fn compose(
    D_MN: MatRef<'_, f64>,
    D_NP: MatRef<'_, f64>,
    F_MN: MatRef<'_, f64>,
    F_MN_inv: MatRef<'_, f64>,
) -> Result<Mat<f64>> {
    let T = transport(D_NP, F_MN, F_MN_inv)?;
    check_product("compose", "D_MN", D_MN, "transported D_NP", T.as_ref())?;
    Ok(D_MN * T)
}

/// `D_NM = F_MN D_MN⁻¹ F_MN⁻¹` (k_N × k_N): the difference of the reverse map.
///
/// # Errors
/// [`crate::Error::ShapeMismatch`], [`crate::Error::Decomposition`].
pub fn inverse(D_MN: MatRef<'_, f64>, F_MN: MatRef<'_, f64>, F_MN_inv: MatRef<'_, f64>) -> Result<Mat<f64>> {
    check_product("inverse", "F_MN", F_MN, "D_MN", D_MN)?;
    check_product("inverse", "D_MN", D_MN, "F_MN_inv", F_MN_inv)?;
    let Dinv = pinv(D_MN)?;
    Ok(F_MN * (Dinv * F_MN_inv))
}

/// The relative difference `D_MN⁻¹ D_MP` of two shapes N, P of a collection with base M, read on
/// M; equal to `F_MN⁻¹ D_NP F_MN` (so all pairwise differences follow from base-to-shape ones).
///
/// # Errors
/// [`crate::Error::ShapeMismatch`], [`crate::Error::Decomposition`].
pub fn relative(D_MN: MatRef<'_, f64>, D_MP: MatRef<'_, f64>) -> Result<Mat<f64>> {
    check_product("relative", "D_MN", D_MN, "D_MP", D_MP)?;
    Ok(pinv(D_MN)? * D_MP)
}
