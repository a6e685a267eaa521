//! Recovery of a displacement field U from its infinitesimal shape difference Δ_U (thesis 8.6,
//! spec part 2 §4.5), rigid-motion handling, and deformation transfer without pointwise
//! correspondence by conjugation with a functional map (§4.6).
//!
//! The operators themselves are built by `opsurf_shape_diff::Deformable` (Δ_U, its linear map
//! L and the basis operators `B_ic`); this module takes them as plain matrices.
//!
//! * **Reduced basis** ([`recover_reduced`]): `U = Ψ_q α`, `Φ_kᵀ Δ_U Φ_k = Σ α_ic B_ic`, so
//!   `min_α ‖Σ α_ic B_ic − D*‖_F² + s μ_1 ‖α‖² + s μ_2 Σ_i λ_i |α_i|²` (s = mean diagonal of
//!   the Gram matrix, so μ are dimensionless). With A-orthonormal Ψ, `‖α‖² = ‖U‖²_A` and
//!   `Σ λ_i |α_i|² = tr(UᵀWU)`. Solved by the eigendecomposition of the 3q × 3q Gram matrix,
//!   with a minimum-norm pseudo-inverse on its numerical null space (the translations, since
//!   `ψ_1` is constant).
//! * **Full basis** ([`recover_full`]): `min_u ‖L u − δ‖² + μ_2 uᵀ(W ⊗ I₃)u`, solved by
//!   conjugate gradients preconditioned by a sparse Cholesky factor of `LᵀL + μ_2 W ⊗ I₃ + εI`:
//!   starting from 0 the iterates converge to the minimum-norm solution, orthogonal to the
//!   kernel (rigid motions), without ever forming a dense matrix.
//! * **Rigid motions** ([`remove_rigid`]): the weighted least-squares fit `ω × x + b` is
//!   subtracted.

use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, SparseColMatRef, Triplet};
use faer::{Mat, MatRef, Par, Side};

/// Options of [`recover_reduced`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReducedOptions {
    /// Tikhonov weight μ_1 on `‖α‖²` (relative to the Gram scale; default 0).
    pub mu_l2: f64,
    /// Smoothness weight μ_2 on `Σ λ_i |α_i|²` (relative; default 0). Removes flexes of open
    /// surfaces and the high-frequency part of an inexact target operator.
    pub mu_smooth: f64,
    /// Gram eigenvalues below `rank_tol · max` are treated as null (default 1e-10).
    pub rank_tol: f64,
}

impl Default for ReducedOptions {
    fn default() -> Self {
        ReducedOptions { mu_l2: 0.0, mu_smooth: 0.0, rank_tol: 1e-10 }
    }
}

/// Result of [`recover_reduced`].
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct ReducedRecovery {
    /// Coefficients α (q × 3): `U = Ψ α`.
    pub alpha: Mat<f64>,
    /// `‖Σ α B − D*‖_F / ‖D*‖_F`.
    pub relative_residual: f64,
    /// Number of Gram eigenvalues treated as null (3 for translations with a constant ψ_1 and
    /// no regularisation).
    pub null_dim: usize,
}

fn check_mat(what: &'static str, M: MatRef<'_, f64>) -> Result<()> {
    for j in 0..M.ncols() {
        for i in 0..M.nrows() {
            if !M[(i, j)].is_finite() {
                return Err(Error::NonFinite { what, index: i * M.ncols() + j, value: M[(i, j)] });
            }
        }
    }
    Ok(())
}

fn check_option(name: &'static str, value: f64) -> Result<()> {
    if !(value.is_finite() && value >= 0.0) {
        return Err(Error::InvalidParameter { name, value, reason: "must be finite and non-negative" });
    }
    Ok(())
}

fn frob_dot(A: MatRef<'_, f64>, B: MatRef<'_, f64>) -> f64 {
    let mut s = 0.0;
    for j in 0..A.ncols() {
        for i in 0..A.nrows() {
            s += A[(i, j)] * B[(i, j)];
        }
    }
    s
}

/// Recovers α (U = Ψ α) from a target operator `D* ≈ Φᵀ Δ_U Φ` (k × k) and the 3q basis
/// operators `B[c * q + i] = B_ic` (k × k each). `lambda` holds the q eigenvalues of Ψ for the
/// smoothness term (may be empty when `mu_smooth = 0`).
///
/// # Errors
/// [`Error::DimensionMismatch`] if B is empty, not a multiple of 3, or sizes disagree,
/// [`Error::NonFinite`] for NaN in D*, [`Error::InvalidParameter`] for bad options.
pub fn recover_reduced(
    B: &[Mat<f64>],
    D_target: MatRef<'_, f64>,
    lambda: &[f64],
    options: &ReducedOptions,
) -> Result<ReducedRecovery> {
    if B.is_empty() || B.len() % 3 != 0 {
        return Err(Error::DimensionMismatch { what: "basis operators (3q)", expected: 3, got: B.len() });
    }
    let q = B.len() / 3;
    let k = D_target.nrows();
    if D_target.ncols() != k {
        return Err(Error::DimensionMismatch {
            what: "target operator columns",
            expected: k,
            got: D_target.ncols(),
        });
    }
    if let Some(b) = B.iter().find(|b| b.nrows() != k || b.ncols() != k) {
        return Err(Error::DimensionMismatch { what: "basis operator size", expected: k, got: b.nrows() });
    }
    check_mat("target operator", D_target)?;
    check_option("mu_l2", options.mu_l2)?;
    check_option("mu_smooth", options.mu_smooth)?;
    check_option("rank_tol", options.rank_tol)?;
    if options.mu_smooth > 0.0 && lambda.len() != q {
        return Err(Error::DimensionMismatch {
            what: "eigenvalues for the smoothness term",
            expected: q,
            got: lambda.len(),
        });
    }
    let p = 3 * q;
    let mut G = Mat::zeros(p, p);
    let mut r = Mat::zeros(p, 1);
    for a in 0..p {
        r[(a, 0)] = frob_dot(B[a].as_ref(), D_target);
        for b in 0..=a {
            let v = frob_dot(B[a].as_ref(), B[b].as_ref());
            G[(a, b)] = v;
            G[(b, a)] = v;
        }
    }
    let scale = (0..p).map(|a| G[(a, a)]).sum::<f64>() / p as f64;
    for c in 0..3 {
        for i in 0..q {
            let a = c * q + i;
            let smooth = if options.mu_smooth > 0.0 { options.mu_smooth * lambda[i] } else { 0.0 };
            G[(a, a)] += scale * (options.mu_l2 + smooth);
        }
    }
    let eig = G.self_adjoint_eigen(Side::Lower).map_err(|_| Error::RankDeficient {
        system: "deformation Gram",
        null_dim: p,
        unknowns: p,
        ratio: 0.0,
    })?;
    let (Q, s) = (eig.U(), eig.S());
    let smax = (0..p).map(|i| s[i].abs()).fold(0.0, f64::max);
    let mut null_dim = 0;
    let Qt_r = Q.transpose() * &r;
    let mut y = Mat::zeros(p, 1);
    for i in 0..p {
        if s[i] > options.rank_tol * smax {
            y[(i, 0)] = Qt_r[(i, 0)] / s[i];
        } else {
            null_dim += 1;
        }
    }
    let x = Q * &y;
    let alpha = Mat::from_fn(q, 3, |i, c| x[(c * q + i, 0)]);
    let mut R = D_target.to_owned();
    for a in 0..p {
        R -= faer::Scale(x[(a, 0)]) * &B[a];
    }
    let nd = D_target.norm_l2();
    let relative_residual = if nd > 0.0 { R.norm_l2() / nd } else { R.norm_l2() };
    Ok(ReducedRecovery { alpha, relative_residual, null_dim })
}

/// The field `U = Ψ α` (n rows of 3-vectors) of coefficients α (q × 3).
///
/// # Errors
/// [`Error::DimensionMismatch`] if Ψ has not q columns or α not 3 columns.
pub fn synthesize_field(Psi: MatRef<'_, f64>, alpha: MatRef<'_, f64>) -> Result<Vec<[f64; 3]>> {
    if Psi.ncols() != alpha.nrows() || alpha.ncols() != 3 {
        return Err(Error::DimensionMismatch {
            what: "field coefficients (q × 3)",
            expected: Psi.ncols(),
            got: alpha.nrows(),
        });
    }
    let U = Psi * alpha;
    Ok((0..U.nrows()).map(|v| [U[(v, 0)], U[(v, 1)], U[(v, 2)]]).collect())
}

/// Options of [`recover_full`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FullOptions {
    /// Smoothness weight μ_2 on `uᵀ (W ⊗ I₃) u` relative to `mean diag(LᵀL) / mean diag(W)`
    /// (default 0; use > 0 on open surfaces).
    pub mu_smooth: f64,
    /// Relative diagonal shift ε of the preconditioning factor (default 1e-8).
    pub shift: f64,
    /// Maximum number of conjugate-gradient steps (default 60).
    pub max_iterations: usize,
    /// Stop after three consecutive steps that change u by less than this, relative (default 1e-14).
    pub tol: f64,
}

impl Default for FullOptions {
    fn default() -> Self {
        FullOptions { mu_smooth: 0.0, shift: 1e-8, max_iterations: 60, tol: 1e-14 }
    }
}

/// Facts about a full-basis recovery.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct FullInfo {
    /// Conjugate-gradient steps performed.
    pub iterations: usize,
    /// `‖L u − δ‖ / ‖δ‖` at the end.
    pub relative_residual: f64,
}

/// Recovers `u = vec(U)` (3n) from the stored values δ of a target operator Δ* with the linear
/// map L (`rows × 3n`, from `Deformable::linear_map`) built at `positions` (n), minimum-norm
/// (so modulo rigid motions on closed generic surfaces: the result is orthogonal to the rigid
/// motions of `positions`, or to the translations when the smoothness term is on), optionally
/// with the smoothness term `μ_2 uᵀ(W⊗I₃)u`.
///
/// # Errors
/// [`Error::DimensionMismatch`], [`Error::NonFinite`], [`Error::InvalidParameter`],
/// [`Error::Factorization`] if the shifted normal matrix cannot be factorised.
pub fn recover_full(
    L: SparseColMatRef<'_, usize, f64>,
    positions: &[[f64; 3]],
    delta: &[f64],
    W: Option<SparseColMatRef<'_, usize, f64>>,
    options: &FullOptions,
) -> Result<(Vec<[f64; 3]>, FullInfo)> {
    if delta.len() != L.nrows() {
        return Err(Error::DimensionMismatch {
            what: "operator values",
            expected: L.nrows(),
            got: delta.len(),
        });
    }
    crate::error::check_finite("operator values", delta)?;
    if 3 * positions.len() != L.ncols() {
        return Err(Error::DimensionMismatch {
            what: "positions (the linear map has 3n columns)",
            expected: L.ncols() / 3,
            got: positions.len(),
        });
    }
    check_option("mu_smooth", options.mu_smooth)?;
    if !(options.shift.is_finite() && options.shift > 0.0) {
        return Err(Error::InvalidParameter {
            name: "shift",
            value: options.shift,
            reason: "must be positive and finite",
        });
    }
    let p = L.ncols();
    let Lt = L
        .transpose()
        .to_col_major()
        .map_err(|e| Error::Factorization { system: "deformation", reason: format!("{e:?}") })?;
    let N0 = faer::sparse::linalg::matmul::sparse_sparse_matmul(Lt.as_ref(), L, 1.0, Par::Seq)
        .map_err(|e| Error::Factorization { system: "deformation", reason: format!("{e:?}") })?;
    let diag_mean = |M: SparseColMatRef<'_, usize, f64>| {
        let mut s = 0.0;
        for j in 0..M.ncols() {
            for (i, v) in M.row_idx_of_col(j).zip(M.val_of_col(j)) {
                if i == j {
                    s += v;
                }
            }
        }
        s / M.ncols().max(1) as f64
    };
    let scale = diag_mean(N0.as_ref());
    let mut trip: Vec<Triplet<usize, usize, f64>> = Vec::new();
    for j in 0..p {
        for (i, v) in N0.as_ref().row_idx_of_col(j).zip(N0.as_ref().val_of_col(j)) {
            trip.push(Triplet::new(i, j, *v));
        }
        trip.push(Triplet::new(j, j, options.shift * scale));
    }
    if let (Some(W), true) = (W, options.mu_smooth > 0.0) {
        if 3 * W.ncols() != p {
            return Err(Error::DimensionMismatch {
                what: "smoothness matrix size (3n)",
                expected: p,
                got: 3 * W.ncols(),
            });
        }
        let w = options.mu_smooth * scale / diag_mean(W).max(f64::MIN_POSITIVE);
        for j in 0..W.ncols() {
            for (i, v) in W.row_idx_of_col(j).zip(W.val_of_col(j)) {
                for d in 0..3 {
                    trip.push(Triplet::new(3 * i + d, 3 * j + d, w * v));
                }
            }
        }
    }
    let N = SparseColMat::try_new_from_triplets(p, p, &trip)
        .map_err(|e| Error::Factorization { system: "deformation", reason: format!("{e:?}") })?;
    let llt = N
        .as_ref()
        .sp_cholesky(Side::Lower)
        .map_err(|e| Error::Factorization { system: "deformation", reason: format!("{e:?}") })?;
    let d = faer::ColRef::from_slice(delta);
    let rhs = Lt.as_ref() * d;
    // Conjugate gradients on (N − εI) u = Lᵀδ preconditioned by the factor of N, from 0. The
    // preconditioner commutes with N − εI (same eigenvectors), so the iterates stay in its
    // range and converge to the minimum-norm solution; unlike the plain iterated Tikhonov
    // sweep u ← u + N⁻¹(Lᵀδ − (N − εI)u), whose error factor ε/(μ + ε) stalls on the
    // eigenvalues μ ≪ ε of the normal equations (10,242-vertex icosphere: 1.3e-5 relative
    // residual after 60 sweeps), CG resolves those few directions in a few steps.
    let eps = options.shift * scale;
    let apply = |x: &faer::Col<f64>| -> faer::Col<f64> {
        let mut y = N.as_ref() * x;
        for i in 0..p {
            y[i] -= eps * x[i];
        }
        y
    };
    // The kernel of the normal equations — the rigid motions ω × x + b (L vanishes on them),
    // or the translations only when the smoothness term is on — is deflated from every
    // preconditioned residual: the factor multiplies kernel components of the rounding by
    // 1/ε, and CG, seeing no curvature there, would take huge steps along them once the
    // residual reaches round-off.
    let part = if W.is_some() && options.mu_smooth > 0.0 { RigidPart::Translations } else { RigidPart::Full };
    // The least-squares rigid part with unit weights is the Euclidean projection onto the
    // rigid motions, so `remove_rigid` is the deflation.
    let deflate = |v: &mut faer::Col<f64>| -> Result<()> {
        let field: Vec<[f64; 3]> = (0..p / 3).map(|i| [v[3 * i], v[3 * i + 1], v[3 * i + 2]]).collect();
        let (rest, _) = remove_rigid(positions, &field, None, part)?;
        for (i, r) in rest.iter().enumerate() {
            for d in 0..3 {
                v[3 * i + d] = r[d];
            }
        }
        Ok(())
    };
    let precondition = |r: &faer::Col<f64>| -> Result<faer::Col<f64>> {
        let mut z = Mat::from_fn(p, 1, |i, _| r[i]);
        llt.solve_in_place(z.as_mut());
        let mut z = faer::Col::from_fn(p, |i| z[(i, 0)]);
        deflate(&mut z)?;
        Ok(z)
    };
    let mut u = faer::Col::<f64>::zeros(p);
    let mut r = rhs.clone();
    deflate(&mut r)?;
    let mut z = precondition(&r)?;
    let mut dir = z.clone();
    let mut rz = r.transpose() * &z;
    let mut iterations = 0;
    let mut small_steps = 0;
    while iterations < options.max_iterations && rz > 0.0 {
        iterations += 1;
        let Nd = apply(&dir);
        let dNd = dir.transpose() * &Nd;
        if !(dNd > 0.0) {
            break;
        }
        let alpha = rz / dNd;
        u += faer::Scale(alpha) * &dir;
        r -= faer::Scale(alpha) * &Nd;
        // Stop after three consecutive steps below `tol` relative to u (CG steps are not
        // monotone, one small step alone is no proof of convergence).
        let step = alpha.abs() * dir.norm_l2();
        small_steps =
            if step <= options.tol * u.norm_l2().max(f64::MIN_POSITIVE) { small_steps + 1 } else { 0 };
        if small_steps >= 3 {
            break;
        }
        z = precondition(&r)?;
        let rz_new = r.transpose() * &z;
        dir = &z + faer::Scale(rz_new / rz) * &dir;
        rz = rz_new;
    }
    let Lu = L * &u;
    let dn: f64 = delta.iter().map(|v| v * v).sum::<f64>().sqrt();
    let res: f64 = (0..delta.len()).map(|i| (Lu[i] - delta[i]).powi(2)).sum::<f64>().sqrt();
    let U = (0..p / 3).map(|v| [u[3 * v], u[3 * v + 1], u[3 * v + 2]]).collect();
    Ok((U, FullInfo { iterations, relative_residual: if dn > 0.0 { res / dn } else { res } }))
}

/// A rigid (infinitesimal) motion `x ↦ ω × x + b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidMotion {
    /// Angular velocity ω.
    pub omega: [f64; 3],
    /// Translation b.
    pub b: [f64; 3],
}

impl RigidMotion {
    /// `ω × x + b`.
    #[must_use]
    pub fn at(&self, x: [f64; 3]) -> [f64; 3] {
        let w = self.omega;
        [
            w[1] * x[2] - w[2] * x[1] + self.b[0],
            w[2] * x[0] - w[0] * x[2] + self.b[1],
            w[0] * x[1] - w[1] * x[0] + self.b[2],
        ]
    }
}

/// Which rigid components [`remove_rigid`] removes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RigidPart {
    /// Rotations and translations (6 dimensions).
    #[default]
    Full,
    /// Translations only (3 dimensions).
    Translations,
}

/// Subtracts from U its weighted least-squares rigid part (`min Σ w_i |u_i − ω × x_i − b|²`,
/// weights default to 1; pass the lumped vertex areas for the A-weighted fit of spec §4.5 (b)).
///
/// # Errors
/// [`Error::DimensionMismatch`] for inconsistent lengths, [`Error::NonFinite`] for NaN.
pub fn remove_rigid(
    X: &[[f64; 3]],
    U: &[[f64; 3]],
    weights: Option<&[f64]>,
    part: RigidPart,
) -> Result<(Vec<[f64; 3]>, RigidMotion)> {
    if X.len() != U.len() {
        return Err(Error::DimensionMismatch { what: "field rows", expected: X.len(), got: U.len() });
    }
    if let Some(w) = weights
        && w.len() != X.len()
    {
        return Err(Error::DimensionMismatch { what: "weights", expected: X.len(), got: w.len() });
    }
    for (what, P) in [("positions", X), ("field", U)] {
        if let Some(i) = P.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(Error::NonFinite { what, index: 3 * i, value: P[i][0] + P[i][1] + P[i][2] });
        }
    }
    // Columns of the 3 × 6 block: ω ↦ ω × x = −[x]× ω, then b.
    let block = |x: [f64; 3]| -> [[f64; 6]; 3] {
        [
            [0.0, x[2], -x[1], 1.0, 0.0, 0.0],
            [-x[2], 0.0, x[0], 0.0, 1.0, 0.0],
            [x[1], -x[0], 0.0, 0.0, 0.0, 1.0],
        ]
    };
    let mut N = Mat::<f64>::zeros(6, 6);
    let mut r = Mat::<f64>::zeros(6, 1);
    for (v, (x, u)) in X.iter().zip(U).enumerate() {
        let w = weights.map_or(1.0, |w| w[v]);
        let Bm = block(*x);
        for d in 0..3 {
            for a in 0..6 {
                r[(a, 0)] += w * Bm[d][a] * u[d];
                for b in 0..6 {
                    N[(a, b)] += w * Bm[d][a] * Bm[d][b];
                }
            }
        }
    }
    let range = match part {
        RigidPart::Full => 0..6,
        RigidPart::Translations => 3..6,
    };
    let m = range.len();
    let Ns = Mat::from_fn(m, m, |a, b| N[(range.start + a, range.start + b)]);
    let rs = Mat::from_fn(m, 1, |a, _| r[(range.start + a, 0)]);
    let eig = Ns.self_adjoint_eigen(Side::Lower).map_err(|_| Error::RankDeficient {
        system: "rigid fit",
        null_dim: m,
        unknowns: m,
        ratio: 0.0,
    })?;
    let (Q, s) = (eig.U(), eig.S());
    let smax = (0..m).map(|i| s[i].abs()).fold(0.0, f64::max);
    let qr = Q.transpose() * &rs;
    let y = Mat::from_fn(m, 1, |i, _| if s[i] > 1e-12 * smax { qr[(i, 0)] / s[i] } else { 0.0 });
    let z = Q * &y;
    let mut p = [0.0; 6];
    for a in 0..m {
        p[range.start + a] = z[(a, 0)];
    }
    let motion = RigidMotion { omega: [p[0], p[1], p[2]], b: [p[3], p[4], p[5]] };
    let out = X.iter().zip(U).map(|(x, u)| {
        let g = motion.at(*x);
        [u[0] - g[0], u[1] - g[1], u[2] - g[2]]
    });
    Ok((out.collect(), motion))
}

/// How the operator of the source is carried to the target by a functional map C
/// (k_N × k_M, pulling coefficient vectors of M to N).
///
/// With the singular value decomposition `C = U Σ Vᵀ`:
///
/// * `C D C⁺ = U Σ (Vᵀ D V) Σ⁻¹ Uᵀ` rescales the entries of the operator by `σ_a / σ_b`: the
///   transported operator is as large as `(σ_max / σ_min) ‖D‖`, and a perturbation `E` of C
///   changes it by up to `O(‖E‖ ‖D‖ / σ_min²)`. Maps between non-isometric shapes have small
///   singular values (the cat → lion map induced by the ground truth: σ_min = 0.024 at k = 60,
///   6·10⁻⁴ at k = 120), so this is the hypersensitive choice.
/// * `Q D Qᵀ` with the orthogonal polar factor `Q = U Vᵀ` (the orthogonal matrix nearest to C)
///   keeps the spectrum of D (`‖Q D Qᵀ‖ = ‖D‖`), is invariant to a rescaling of C, and depends
///   on C through Q only, whose perturbation is bounded by `2 ‖E‖ / (σ_{k−1} + σ_k)` — first
///   order instead of the `1/σ²` of the inverse.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Conjugation {
    /// `D_N = Q D_M Qᵀ`, Q the orthogonal polar factor of C (stable; the default).
    #[default]
    Polar,
    /// `D_N = C D_M C⁺` with `C⁺ = (CᵀC)⁻¹Cᵀ` (operator transport, spec §2.4 / §4.6).
    PseudoInverse,
    /// `D_N = C D_M Cᵀ` (for near-orthogonal C, near-isometries).
    Transpose,
}

/// Conditioning of a functional map: its extreme singular values.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct MapConditioning {
    /// Largest singular value of C.
    pub sigma_max: f64,
    /// Smallest singular value of C (`min(k_N, k_M)`-th).
    pub sigma_min: f64,
}

/// The extreme singular values of C (reported by [`transfer_pose`]: the amplification of
/// [`Conjugation::PseudoInverse`] is `σ_max / σ_min`).
///
/// # Errors
/// [`Error::NonFinite`] for a NaN entry, [`Error::RankDeficient`] if the SVD fails.
pub fn map_conditioning(C: MatRef<'_, f64>) -> Result<MapConditioning> {
    check_mat("functional map", C)?;
    let s = C.singular_values().map_err(|_| Error::RankDeficient {
        system: "functional map SVD",
        null_dim: 0,
        unknowns: C.ncols(),
        ratio: 0.0,
    })?;
    Ok(MapConditioning {
        sigma_max: s.first().copied().unwrap_or(0.0),
        sigma_min: s.last().copied().unwrap_or(0.0),
    })
}

/// The orthogonal polar factor `U Vᵀ` of `C = U Σ Vᵀ` (k_N × k_M, orthonormal columns or rows).
fn polar_factor(C: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let svd = C.thin_svd().map_err(|_| Error::RankDeficient {
        system: "functional map SVD",
        null_dim: 0,
        unknowns: C.ncols(),
        ratio: 0.0,
    })?;
    Ok(svd.U() * svd.V().transpose())
}

/// Carries a source operator D_M (k_M × k_M) to the target: `Q D_M Qᵀ`, `C D_M C⁺` or
/// `C D_M Cᵀ` (see [`Conjugation`]), then re-symmetrised `(D + Dᵀ)/2`.
///
/// # Errors
/// [`Error::DimensionMismatch`] if C has not k_M columns, [`Error::NonFinite`],
/// [`Error::RankDeficient`] if CᵀC is singular (PseudoInverse) or the SVD fails (Polar).
pub fn conjugate(D_M: MatRef<'_, f64>, C: MatRef<'_, f64>, how: Conjugation) -> Result<Mat<f64>> {
    if C.ncols() != D_M.nrows() || D_M.nrows() != D_M.ncols() {
        return Err(Error::DimensionMismatch {
            what: "functional map columns (k_M)",
            expected: D_M.nrows(),
            got: C.ncols(),
        });
    }
    check_mat("source operator", D_M)?;
    check_mat("functional map", C)?;
    let D = match how {
        Conjugation::Transpose => C * D_M * C.transpose(),
        Conjugation::Polar => {
            let Q = polar_factor(C)?;
            &Q * D_M * Q.transpose()
        }
        Conjugation::PseudoInverse => {
            let CtC = C.transpose() * C;
            let llt = CtC.llt(Side::Lower).map_err(|_| Error::RankDeficient {
                system: "functional map CᵀC",
                null_dim: 1,
                unknowns: C.ncols(),
                ratio: 0.0,
            })?;
            C * D_M * llt.solve(C.transpose())
        }
    };
    Ok(Mat::from_fn(D.nrows(), D.ncols(), |i, j| 0.5 * (D[(i, j)] + D[(j, i)])))
}

pub use crate::deform_fmap::{
    DeformationFitConfig, DeformationFitInfo, descriptor_coefficients, displacement_operators,
    fit_with_deformations,
};
pub use crate::deform_transfer::{
    Integration, PoseTransfer, PoseTransferOptions, TargetRecovery, TransferOptions, TransferStep,
    TruncatedInfo, TruncatedOptions, recover_truncated, transfer, transfer_pose,
};
