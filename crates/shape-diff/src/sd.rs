//! Shape difference operators (Rustamov et al. 2013; thesis ch. 4.2; spec part 2 §2.2, §3.1)
//! in the four settings: full vertex basis, reduced A-orthonormal bases, source-truncated, and
//! reduced non-orthonormal bases.
//!
//! Direction: M is the source (base) shape, N the target; the functional map
//! `F: L²(M) → L²(N)` is the pull-back by a vertex map `T_NM` (every vertex of N to a vertex
//! of M), `F = Π_NM` (n_N × n_M), or in reduced bases `C = Φ_Nᵀ A_N Π_NM Φ_M` (k_N × k_M).
//! In the crates' naming, M is "shape 1" and N "shape 2": `T_NM` is a [`PointMap`] `T_21` and
//! `C` a [`FunctionalMap`] `C_12`.

use crate::dense::{check_finite, lambda_pinv, pinv_symmetric, sandwich, spd_solve};
use crate::error::{Error, Result, mismatch};
use crate::topology::SurfaceOperators;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, MatRef};
use opsurf_fmap::{FunctionalMap, PointMap};

/// Largest n for which [`FullShapeDifference::to_dense`] builds an n × n matrix.
pub const MAX_DENSE: usize = 6000;

/// Which shape difference operator.
///
/// With the target inner product `o_N` and the source reference product `r_M`, the operator D
/// is defined by `r_M(f, D g) = o_N(F f, F g)` for all f, g:
///
/// | kind | `r_M` | `o_N` | full basis | identity map gives |
/// |---|---|---|---|---|
/// | `Area` (`D_A`, V) | `A_M` (L²) | `A_N` | `A_M⁻¹ Fᵀ A_N F` | `I` |
/// | `ConformalRustamov` (`D_C`) | `W_M` (Dirichlet) | `W_N` | `W_M⁺ Fᵀ W_N F` | `P_0 = I − 11ᵀ/n` |
/// | `ConformalL2` (R, ch. 7) | `A_M` (L²) | `W_N` | `A_M⁻¹ Fᵀ W_N F` | `A_M⁻¹ W_M` |
///
/// `ConformalL2` is our reconstruction of the "slightly modified" definition of thesis ch. 7
/// (spec §3.1): both operators are referred to the source L² product, which makes the target
/// metric recoverable by linear systems. It carries the same information as `D_C` apart from the
/// constant: `R = A_M⁻¹ W_M D_C` (full basis), `R = Λ_M D_C` (reduced).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum SdKind {
    /// Area-based shape difference `D_A = A_M⁻¹ Fᵀ A_N F` (thesis 4.2.1).
    #[default]
    Area,
    /// Rustamov's conformal shape difference `D_C = W_M⁺ Fᵀ W_N F`, on mean-zero functions.
    ConformalRustamov,
    /// The L²-referenced conformal operator `R = A_M⁻¹ Fᵀ W_N F` (spec §3.1).
    ConformalL2,
}

impl SdKind {
    /// All kinds, in declaration order.
    pub const ALL: [SdKind; 3] = [SdKind::Area, SdKind::ConformalRustamov, SdKind::ConformalL2];

    /// A short lower-case name (`"area"`, `"conformal"`, `"conformal_l2"`), used in file names.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            SdKind::Area => "area",
            SdKind::ConformalRustamov => "conformal",
            SdKind::ConformalL2 => "conformal_l2",
        }
    }

    /// The source reference product `r_M`: `A_M`, or `W_M` for Rustamov's D_C.
    #[must_use]
    pub fn reference(self, source: &SurfaceOperators) -> &SparseColMat<usize, f64> {
        match self {
            SdKind::ConformalRustamov => &source.W,
            _ => &source.A,
        }
    }

    /// The target product `o_N`: `A_N` for `Area`, `W_N` for both conformal kinds.
    #[must_use]
    pub fn target(self, target: &SurfaceOperators) -> &SparseColMat<usize, f64> {
        match self {
            SdKind::Area => &target.A,
            _ => &target.W,
        }
    }

    /// Whether the reduced form uses the eigenvalues (`Λ`) of the bases.
    fn uses_dirichlet_target(self) -> bool {
        self != SdKind::Area
    }
}

/// A full-basis shape difference `D = r_M⁻¹ (Fᵀ o_N F)`, stored as the sparse pair
/// (reference `r_M`, pulled-back target `Fᵀ o_N F`), both n_M × n_M with the source edge
/// pattern when F is a bijection with shared connectivity.
///
/// Never densified unless asked ([`FullShapeDifference::to_dense`], n ≤ [`MAX_DENSE`]). The
/// pulled-back product is what full-basis recovery (spec §3.3) reads:
/// `Fᵀ A_N F = A_M V` and `Fᵀ W_N F = A_M R = W_M D_C`.
#[derive(Clone, Debug)]
pub struct FullShapeDifference {
    kind: SdKind,
    reference: SparseColMat<usize, f64>,
    pulled: SparseColMat<usize, f64>,
}

/// The full-basis shape difference of `kind` from the source M to the target N through the
/// vertex map `T_NM` (a [`PointMap`] from N, "shape 2", to M, "shape 1").
///
/// # Errors
/// [`Error::ShapeMismatch`] when `T_NM` does not go from N's vertices to M's.
pub fn full_basis(
    kind: SdKind,
    source: &SurfaceOperators,
    target: &SurfaceOperators,
    T_NM: &PointMap,
) -> Result<FullShapeDifference> {
    check_map("full_basis", source.n_vertices(), target.n_vertices(), T_NM)?;
    let pulled = pull_back(kind.target(target), T_NM);
    Ok(FullShapeDifference { kind, reference: kind.reference(source).clone(), pulled })
}

impl FullShapeDifference {
    /// The kind of operator.
    #[must_use]
    pub fn kind(&self) -> SdKind {
        self.kind
    }

    /// The source reference product `r_M` (`A_M`, or `W_M` for D_C), n_M × n_M.
    #[must_use]
    pub fn reference(&self) -> &SparseColMat<usize, f64> {
        &self.reference
    }

    /// The pulled-back target product `Fᵀ o_N F` (n_M × n_M, symmetric).
    #[must_use]
    pub fn pulled(&self) -> &SparseColMat<usize, f64> {
        &self.pulled
    }

    /// Number of source vertices n_M.
    #[must_use]
    pub fn n(&self) -> usize {
        self.reference.nrows()
    }

    /// The dense n_M × n_M operator `r_M⁻¹ Fᵀ o_N F` (`W_M⁺` by a symmetric eigendecomposition
    /// for D_C).
    ///
    /// # Errors
    /// [`Error::TooLargeForDense`] for n > [`MAX_DENSE`], [`Error::NotPositiveDefinite`] when
    /// `A_M` is singular.
    pub fn to_dense(&self) -> Result<Mat<f64>> {
        let n = self.n();
        if n > MAX_DENSE {
            return Err(Error::TooLargeForDense { n, limit: MAX_DENSE });
        }
        let R = self.reference.to_dense();
        let P = self.pulled.to_dense();
        match self.kind {
            SdKind::ConformalRustamov => Ok(pinv_symmetric(R.as_ref())? * P),
            _ => spd_solve(R.as_ref(), P.as_ref(), "mass A_M"),
        }
    }

    /// The source-truncated operator in the A_M-orthonormal eigenbasis `Phi` (n_M × k) with
    /// eigenvalues `Lambda` (at least k entries; only read for D_C):
    /// `Φᵀ Fᵀ o_N F Φ` (k × k), row-scaled by `Λ⁺` for D_C (spec §2.2, pyFM's "semican").
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] when `Phi` has not n_M rows or `Lambda` fewer than k entries.
    pub fn project(&self, Phi: MatRef<'_, f64>, Lambda: &[f64]) -> Result<Mat<f64>> {
        project_pulled(self.kind, &self.pulled, Phi, Lambda)
    }

    /// The operator in a general (not A_M-orthonormal) basis Ψ (n_M × k):
    /// `(Ψᵀ r_M Ψ)⁻¹ Ψᵀ Fᵀ o_N F Ψ` (pseudo-inverse for D_C), the matrix of the projection of D
    /// onto span Ψ.
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`], [`Error::NotPositiveDefinite`] when `Ψᵀ A_M Ψ` is singular.
    pub fn project_general(&self, Psi: MatRef<'_, f64>) -> Result<Mat<f64>> {
        if Psi.nrows() != self.n() {
            return Err(mismatch("project_general", "Psi", Psi.shape(), "operator", (self.n(), self.n())));
        }
        check_finite("Psi", Psi)?;
        let G = sandwich(Psi, self.reference.as_ref(), Psi);
        let P = sandwich(Psi, self.pulled.as_ref(), Psi);
        gram_apply(self.kind, G.as_ref(), P.as_ref())
    }
}

/// `G⁻¹ P` (or `G⁺ P` for D_C).
fn gram_apply(kind: SdKind, G: MatRef<'_, f64>, P: MatRef<'_, f64>) -> Result<Mat<f64>> {
    match kind {
        SdKind::ConformalRustamov => Ok(pinv_symmetric(G)? * P),
        _ => spd_solve(G, P, "Gram matrix Psi^T A Psi"),
    }
}

/// `Fᵀ O F` for the 0/1 matrix F = Π_NM of `T_NM`: entry (T[y], T[z]) sums `O_yz`.
fn pull_back(O: &SparseColMat<usize, f64>, T_NM: &PointMap) -> SparseColMat<usize, f64> {
    let T = T_NM.T_21();
    let n_M = T_NM.n1();
    let is_identity = n_M == T.len() && T.iter().enumerate().all(|(i, &t)| t as usize == i);
    if is_identity {
        return O.clone();
    }
    let mut trip = Vec::with_capacity(O.compute_nnz());
    for z in 0..O.ncols() {
        for (&y, &v) in O.row_idx_of_col_raw(z).iter().zip(O.val_of_col(z)) {
            trip.push(Triplet::new(T[y] as usize, T[z] as usize, v));
        }
    }
    SparseColMat::try_new_from_triplets(n_M, n_M, &trip)
        .unwrap_or_else(|_| unreachable!("point-map indices are below n_M"))
}

fn check_map(operation: &'static str, n_M: usize, n_N: usize, T_NM: &PointMap) -> Result<()> {
    if T_NM.n1() != n_M || T_NM.n2() != n_N {
        return Err(mismatch(
            operation,
            "point map T_NM (n_N × n_M)",
            (T_NM.n2(), T_NM.n1()),
            "shapes (n_N × n_M)",
            (n_N, n_M),
        ));
    }
    Ok(())
}

fn project_pulled(
    kind: SdKind,
    pulled: &SparseColMat<usize, f64>,
    Phi: MatRef<'_, f64>,
    Lambda: &[f64],
) -> Result<Mat<f64>> {
    let (n, k) = Phi.shape();
    if n != pulled.nrows() {
        return Err(mismatch("project", "Phi", Phi.shape(), "operator", pulled.shape()));
    }
    check_finite("Phi", Phi)?;
    let mut P = sandwich(Phi, pulled.as_ref(), Phi);
    if kind == SdKind::ConformalRustamov {
        if Lambda.len() < k {
            return Err(mismatch("project", "Phi", Phi.shape(), "Lambda", (Lambda.len(), 1)));
        }
        let inv = lambda_pinv(&Lambda[..k]);
        P = Mat::from_fn(k, k, |i, j| inv[i] * P[(i, j)]);
    }
    Ok(P)
}

/// The source-truncated operator (reduced on M, full on N; pyFM's "semican"):
/// `Φ_Mᵀ Fᵀ o_N F Φ_M` (k × k), row-scaled by `Λ_M⁺` for D_C. `Phi_M` (n_M × k) must be
/// A_M-orthonormal with eigenvalues `Lambda_M` (read for D_C only).
///
/// For `Area` this is `V_k` of spec §3.4, for `ConformalL2` it is `R_k`.
///
/// # Errors
/// [`Error::ShapeMismatch`] for inconsistent sizes.
pub fn source_truncated(
    kind: SdKind,
    Phi_M: MatRef<'_, f64>,
    Lambda_M: &[f64],
    target: &SurfaceOperators,
    T_NM: &PointMap,
) -> Result<Mat<f64>> {
    check_map("source_truncated", Phi_M.nrows(), target.n_vertices(), T_NM)?;
    let pulled = pull_back(kind.target(target), T_NM);
    project_pulled(kind, &pulled, Phi_M, Lambda_M)
}

/// The reduced operator from a functional map `C = Φ_Nᵀ A_N Π_NM Φ_M` (k_N × k_M) between
/// A-orthonormal eigenbases: `D_A = Cᵀ C`, `D_C = Λ_M⁺ Cᵀ Λ_N C`, `R = Cᵀ Λ_N C` (k_M × k_M;
/// pyFM's `area_SD`/`conformal_SD`). `Lambda_M`, `Lambda_N` need at least k_M, k_N entries.
///
/// # Errors
/// [`Error::ShapeMismatch`] when an eigenvalue list is too short.
pub fn reduced(kind: SdKind, C: &FunctionalMap, Lambda_M: &[f64], Lambda_N: &[f64]) -> Result<Mat<f64>> {
    let C = C.C_12();
    let (k_N, k_M) = C.shape();
    if kind.uses_dirichlet_target() && Lambda_N.len() < k_N {
        return Err(mismatch("reduced", "C", C.shape(), "Lambda_N", (Lambda_N.len(), 1)));
    }
    if kind == SdKind::ConformalRustamov && Lambda_M.len() < k_M {
        return Err(mismatch("reduced", "C", C.shape(), "Lambda_M", (Lambda_M.len(), 1)));
    }
    let LC = match kind {
        SdKind::Area => C.to_owned(),
        _ => Mat::from_fn(k_N, k_M, |i, j| Lambda_N[i] * C[(i, j)]),
    };
    let mut D = C.transpose() * LC;
    if kind == SdKind::ConformalRustamov {
        let inv = lambda_pinv(&Lambda_M[..k_M]);
        D = Mat::from_fn(k_M, k_M, |i, j| inv[i] * D[(i, j)]);
    }
    Ok(D)
}

/// The reduced operator in general bases Ψ_M (n_M × k_M), Ψ_N (n_N × k_N), with the map
/// `C` (k_N × k_M, `F Ψ_M ≈ Ψ_N C`):
/// `(Ψ_Mᵀ r_M Ψ_M)⁻¹ Cᵀ (Ψ_Nᵀ o_N Ψ_N) C` (pseudo-inverse for D_C; spec §2.2, last row).
/// With A-orthonormal eigenbases it reduces to [`reduced`].
///
/// # Errors
/// [`Error::ShapeMismatch`], [`Error::NotPositiveDefinite`] for a singular Gram matrix.
pub fn reduced_general(
    kind: SdKind,
    C: &FunctionalMap,
    Psi_M: MatRef<'_, f64>,
    Psi_N: MatRef<'_, f64>,
    source: &SurfaceOperators,
    target: &SurfaceOperators,
) -> Result<Mat<f64>> {
    let C = C.C_12();
    if Psi_M.nrows() != source.n_vertices() || Psi_M.ncols() != C.ncols() {
        return Err(mismatch("reduced_general", "Psi_M", Psi_M.shape(), "C", C.shape()));
    }
    if Psi_N.nrows() != target.n_vertices() || Psi_N.ncols() != C.nrows() {
        return Err(mismatch("reduced_general", "Psi_N", Psi_N.shape(), "C", C.shape()));
    }
    check_finite("Psi_M", Psi_M)?;
    check_finite("Psi_N", Psi_N)?;
    let G_M = sandwich(Psi_M, kind.reference(source).as_ref(), Psi_M);
    let G_N = sandwich(Psi_N, kind.target(target).as_ref(), Psi_N);
    let P = C.transpose() * (G_N * C);
    gram_apply(kind, G_M.as_ref(), P.as_ref())
}

/// The expected operator for the identity map in the full basis, n × n dense: `I` (Area),
/// `P_0 = I − 11ᵀ/n` (Rustamov), `A⁻¹ W` (L²).
///
/// # Errors
/// As [`FullShapeDifference::to_dense`].
pub fn identity_expectation(kind: SdKind, ops: &SurfaceOperators) -> Result<Mat<f64>> {
    let n = ops.n_vertices();
    if n > MAX_DENSE {
        return Err(Error::TooLargeForDense { n, limit: MAX_DENSE });
    }
    Ok(match kind {
        SdKind::Area => Mat::identity(n, n),
        SdKind::ConformalRustamov => Mat::from_fn(n, n, |i, j| f64::from(u8::from(i == j)) - 1.0 / n as f64),
        SdKind::ConformalL2 => spd_solve(ops.A.to_dense().as_ref(), ops.W.to_dense().as_ref(), "mass A")?,
    })
}
