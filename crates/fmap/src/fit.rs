//! Estimation of `C_12` from descriptors (spec §2.4, §2.5): descriptor preservation,
//! Laplacian commutativity (squared-difference or resolvent mask), descriptor commutativity
//! (Nogneng & Ovsjanikov 2017) and the orientation term (Ren et al. 2018). Every term is
//! quadratic in C, so the minimiser is computed exactly: by the per-row closed form when only
//! the first two terms are on, otherwise by one SPD system (dense Cholesky) or preconditioned
//! conjugate gradients (see "General quadratic" below).
//!
//! With descriptors `F1` (n1 × p) and `F2` (n2 × p), each column divided by its A-norm
//! `√(fᵀ A f)`, and their coefficients `P1 = Φ1ᵀ A1 F1` (k1 × p), `P2 = Φ2ᵀ A2 F2` (k2 × p),
//! the energy of `C = C_12` (k2 × k1) is
//!
//! ```text
//! E(C) = ½ w_d ‖C P1 − P2‖²_F + ½ w_l Σ_ij M_ij C_ij² + ½ ε Σ_{i, j ≥ 2} C_ij²,
//! M_ij = (λ2_i − λ1_j)² / Σ_ab (λ2_a − λ1_b)²,
//! ```
//!
//! minimised with the first column fixed: `C e_1 = s √(area2/area1) e_1`, `s = sign(Φ1[0,0]
//! Φ2[0,0])` (the constant function is mapped to the constant function). Row i of C appears only
//! in its own terms, so with `P1'` the rows 2..k1 of `P1` and `f_i = C_i1` fixed, its free part
//! `x_i = C[i, 2..]` solves the SPD system
//!
//! ```text
//! (w_d P1' P1'ᵀ + diag_j(w_l M_ij + ε)) x_i = w_d P1' (P2[i, :] − f_i P1[1, :])ᵀ,
//! ```
//!
//! k2 independent (k1 − 1) × (k1 − 1) Cholesky solves, run in parallel.
//!
//! # General quadratic
//!
//! With the operator terms, for operator pairs `(Y_p, X_p)` (k1 × k1, k2 × k2) of weight `w_p`
//!
//! ```text
//! E(C) += ½ Σ_p w_p ‖C Y_p − X_p C‖²_F,
//! ```
//!
//! with `(Y_p, X_p) = (D1_p, D2_p)` (multiplication operators, weight `w_dc`) and
//! `(O1_p, ±O2_p)` (orientation operators, weight `w_o`; + preserving, − reversing), see
//! [`crate::operators`]. The Hessian acts on C as
//!
//! ```text
//! H(C) = w_d C P1 P1ᵀ + w_l M ⊙ C + ε C + C S_Y + S_X C − Σ_p w_p (X_pᵀ C Y_p + X_p C Y_pᵀ),
//! S_Y = Σ_p w_p Y_p Y_pᵀ,  S_X = Σ_p w_p X_pᵀ X_p,
//! ```
//!
//! and the free entries (columns 2..k1) solve `H_ff x = w_d [P2 P1ᵀ]_f − [H(C_0)]_f`, C_0 the
//! fixed first column. In vec form (column-major) the operator part is
//! `Σ_p w_p (Y_pᵀ ⊗ I − I ⊗ X_p)ᵀ (Y_pᵀ ⊗ I − I ⊗ X_p)`, whose cross terms `Σ_p w_p Y_p ⊗ X_p`
//! are one GEMM of the stacked operators (k1² × p by p × k2²).
//!
//! * [`FitSolver::Dense`] assembles this k2(k1 − 1) square matrix (its lower block triangle:
//!   block `(j, l)` of C's columns j, l is `(w_d G1_jl + (S_Y)_jl) I + δ_jl (S_X + diag_i(w_l M_ij
//!   + ε)) − R_(j,l) − R_(l,j)ᵀ`, `R_(j,l) = Σ_p w_p (Y_p)_jl X_p`, one product of the stacked
//!   `vec X_p` per column block) and solves it exactly: the Cholesky factor of `H_ff` in single
//!   precision (half the work of `f64`) preconditions conjugate gradients with the exact `f64`
//!   products `H(C)`, started from its solution, until `‖b − H x‖ ≤ 10⁻¹⁴ ‖b‖` (two or three
//!   steps at k = 50; [`FitInfo::refinement_iterations`]). The result is the `f64` Cholesky
//!   solution up to round-off; when the single-precision factorization fails or the
//!   refinement has not converged after 40 steps, the `f64` factorization is used. Chosen by
//!   [`FitSolver::Auto`] when `k1 k2 ≤ dense_limit` (default 3600, k = 60).
//! * [`FitSolver::Cg`] applies `H` matrix-free (`O(p k³)` per product) inside conjugate
//!   gradients preconditioned by the row blocks of `H` (everything but the couplings between
//!   rows of C: `w_d P1P1ᵀ + S_Y + diag_j(w_l M_ij + ε + (S_X)_ii − 2 Σ_p w_p (Y_p)_jj (X_p)_ii)`,
//!   one Cholesky per row), started from the closed-form solution. It stops when
//!   `‖b − H x‖ ≤ cg_tolerance · ‖b‖` (default `1e-10`) or after `cg_max_iterations`
//!   (default 1000; the info then says it did not converge).

use faer::linalg::matmul::matmul;
use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, MatRef, Par, Side, get_global_parallelism};
use opsurf_mesh_io::TriMesh;
use rayon::prelude::*;

use crate::operators::{multiplication_operators, orientation_operators};
use crate::types::{check_finite, mismatch};
use crate::{Error, FunctionalMap, Result, ShapeBasis};

/// The Laplacian-commutativity mask `M` (k2 × k1), always divided by its sum.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[non_exhaustive]
pub enum LaplacianMask {
    /// `M_ij = (λ2_i − λ1_j)²` (Ovsjanikov et al. 2012; pyFM's `LB_commutation`).
    #[default]
    SquaredDifference,
    /// The resolvent mask of Ren et al. 2019 (spec §2.4): with both spectra divided by the
    /// same factor `max(max λ1, max λ2)` and `μ = λ^γ`,
    /// `M_ij = (μ2_i/(1+μ2_i²) − μ1_j/(1+μ1_j²))² + (1/(1+μ2_i²) − 1/(1+μ1_j²))²`.
    /// Bounded in k, unlike the squared difference. `gamma` in (0, 1], 0.5 in the paper.
    Resolvent {
        /// The exponent γ.
        gamma: f64,
    },
}

/// Which orientation the orientation term favours.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Orientation {
    /// `‖C O1 − O2 C‖²`: direct (orientation-preserving) maps.
    #[default]
    Preserving,
    /// `‖C O1 + O2 C‖²`: mirror (orientation-reversing) maps, e.g. for symmetry detection.
    Reversing,
}

/// How [`fit`] solves the quadratic problem.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum FitSolver {
    /// The per-row closed form when only descriptor and Laplacian terms are on; otherwise
    /// [`FitSolver::Dense`] when `k1 k2 ≤ dense_limit`, else [`FitSolver::Cg`].
    #[default]
    Auto,
    /// The per-row closed form (an error if an operator term is on).
    ClosedForm,
    /// Assemble the k2(k1 − 1) square normal equations and solve them exactly: Cholesky in
    /// single precision refined to `f64` accuracy by preconditioned CG, or the `f64` Cholesky
    /// when that fails (module docs).
    Dense,
    /// Matrix-free preconditioned conjugate gradients (module docs).
    Cg,
}

/// One conjugate-gradient iteration of [`fit`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CgIteration {
    /// `‖b − H x‖ / ‖b‖` after the iteration.
    pub relative_residual: f64,
    /// The total energy `E(C)` (with all weighted terms) after the iteration.
    pub energy: f64,
}

/// Weights and sizes of [`fit`]. The defaults are pyFM's `fit` weights for the descriptor and
/// Laplacian terms, with pyFM's mask normalisation (M divided by its sum); the operator terms
/// are off by default (pyFM uses `w_dcomm = 1`; see [`FitConfig::pyfm`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitConfig {
    /// Basis functions of shape 1 (columns of `C_12`); default 50.
    pub k1: usize,
    /// Basis functions of shape 2 (rows of `C_12`); default 50.
    pub k2: usize,
    /// `w_d`, the descriptor-preservation weight (default `1e-1`, pyFM's `w_descr`). Must be
    /// finite and non-negative.
    pub descriptor_weight: f64,
    /// `w_l`, the Laplacian-commutativity weight (default `1e-3`, pyFM's `w_lap`). Must be
    /// finite and non-negative.
    pub laplacian_weight: f64,
    /// The ridge `ε`, relative to the mean diagonal of `w_d P1' P1'ᵀ` (or to 1 when that is 0):
    /// `ε = ridge · max(w_d tr(P1' P1'ᵀ)/(k1 − 1), tiny)`. It makes the systems definite when the
    /// descriptors do not determine C (p < k1, redundant descriptors, `λ2_i = λ1_j`).
    /// Default `1e-10`, which changes a well-posed solution by a relative `~1e-10`.
    pub ridge: f64,
    /// Divide each descriptor column by its A-norm before projecting (default `true`, as pyFM).
    pub normalize_descriptors: bool,
    /// `w_dc`, the descriptor-commutativity weight (default 0; pyFM's `w_dcomm = 1`). Must be
    /// finite and non-negative.
    pub descriptor_commutativity_weight: f64,
    /// `w_o`, the orientation weight (default 0, off). Needs the meshes ([`fit_with_meshes`]).
    /// Must be finite and non-negative. Relative by default (see `orientation_relative`).
    pub orientation_weight: f64,
    /// When true (default), the orientation weight is relative, as in pyFM and BCICP: the
    /// weight used is `w_o · E_rest(I) / E_o(I)`, the sum of the other weighted terms over the
    /// unweighted orientation term, both at `C = I` (first entry fixed), so `w_o = 1` makes the
    /// orientation term as large as all others at the identity (BCICP uses 0.1). When false,
    /// `w_o` is used as is.
    pub orientation_relative: bool,
    /// Which maps the orientation term favours (default preserving).
    pub orientation: Orientation,
    /// The Laplacian mask (default squared difference).
    pub laplacian_mask: LaplacianMask,
    /// Use every `operator_stride`-th descriptor for the operator terms (default 1: all;
    /// pyFM's `subsample_step`). Must be ≥ 1.
    pub operator_stride: usize,
    /// The solver (default [`FitSolver::Auto`]).
    pub solver: FitSolver,
    /// Largest `k1 k2` for which [`FitSolver::Auto`] assembles the dense system (default 3600).
    pub dense_limit: usize,
    /// Relative residual at which CG stops (default `1e-10`). Must be in (0, 1).
    pub cg_tolerance: f64,
    /// CG iteration cap (default 1000).
    pub cg_max_iterations: usize,
}

impl FitConfig {
    /// pyFM 1.3's term weights without its internal weight normalisation: `w_d = 0.1`,
    /// `w_l = 1e-3`, `w_dc = 1`, resolvent mask with γ = 0.5 (its default), orientation off.
    #[must_use]
    pub fn pyfm(k1: usize, k2: usize) -> Self {
        Self {
            k1,
            k2,
            descriptor_commutativity_weight: 1.0,
            laplacian_mask: LaplacianMask::Resolvent { gamma: 0.5 },
            ..Self::default()
        }
    }
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            k1: 50,
            k2: 50,
            descriptor_weight: 1e-1,
            laplacian_weight: 1e-3,
            ridge: 1e-10,
            normalize_descriptors: true,
            descriptor_commutativity_weight: 0.0,
            orientation_weight: 0.0,
            orientation_relative: true,
            orientation: Orientation::Preserving,
            laplacian_mask: LaplacianMask::SquaredDifference,
            operator_stride: 1,
            solver: FitSolver::Auto,
            dense_limit: 3600,
            cg_tolerance: 1e-10,
            cg_max_iterations: 1000,
        }
    }
}

/// The report of [`fit`] (energies at the solution and the fixed first column).
#[derive(Clone, Debug, PartialEq)]
pub struct FitInfo {
    /// `½ w_d ‖C P1 − P2‖²_F` at the solution.
    pub descriptor_energy: f64,
    /// `½ w_l Σ M_ij C_ij²` at the solution.
    pub laplacian_energy: f64,
    /// `½ ε Σ_{j ≥ 2} C_ij²` at the solution.
    pub ridge_energy: f64,
    /// The absolute ridge `ε` used.
    pub ridge: f64,
    /// The fixed entry `C_11 = s √(area2/area1)`.
    pub first_entry: f64,
    /// `max_x |φ_1(x) √area − s|` over both shapes: how far the first basis functions are from
    /// the constants the fixed first column assumes (large for a disconnected shape, whose
    /// first eigenfunction need not be constant).
    pub constant_mode_deviation: f64,
    /// The number of descriptors p.
    pub n_descriptors: usize,
    /// `½ w_dc Σ_p ‖C D1_p − D2_p C‖²_F` at the solution (0 when off).
    pub descriptor_commutativity_energy: f64,
    /// `½ w_o Σ_p ‖C O1_p ∓ O2_p C‖²_F` at the solution (0 when off).
    pub orientation_energy: f64,
    /// The solver actually used ([`FitSolver::ClosedForm`], `Dense` or `Cg`).
    pub solver: FitSolver,
    /// CG only: one entry per iteration (empty for the direct solvers).
    pub cg_iterations: Vec<CgIteration>,
    /// CG only: whether the residual reached `cg_tolerance` (true for the direct solvers).
    pub converged: bool,
    /// The absolute orientation weight used (`orientation_weight`, rescaled when
    /// `orientation_relative`; 0 when off).
    pub orientation_weight_used: f64,
    /// Dense only: the `f64` conjugate-gradient steps that refined the single-precision
    /// factorization (module docs); 0 when the `f64` factorization was used instead.
    pub refinement_iterations: usize,
}

/// The functional map `C_12` (k2 × k1, shape 1 → shape 2 for functions) that minimises the
/// quadratic energy of the module docs exactly, with the first column fixed to
/// `s √(area2/area1) e_1`: descriptor preservation, Laplacian commutativity and (when their
/// weights are positive) descriptor commutativity. For the orientation term, which needs the
/// meshes, use [`fit_with_meshes`].
///
/// `F1` (n1 × p) and `F2` (n2 × p) hold corresponding descriptors (column c of `F1` on
/// shape 1 corresponds to column c of `F2` on shape 2), e.g. WKS from
/// [`opsurf_spectral::descriptors`].
///
/// # Errors
/// [`Error::ShapeMismatch`] for descriptors of the wrong shape, [`Error::BasisTooSmall`] for
/// `k1`/`k2` above the bases' sizes, [`Error::InvalidParameter`] for a negative or non-finite
/// weight or an option out of range (and for `orientation_weight > 0`, which needs
/// [`fit_with_meshes`]), [`Error::NonFinite`] in the descriptors, [`Error::Descriptor`] for a
/// descriptor column of zero A-norm, [`Error::NotPositiveDefinite`] when a system is singular
/// (ridge 0).
pub fn fit(
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    F1: MatRef<'_, f64>,
    F2: MatRef<'_, f64>,
    config: &FitConfig,
) -> Result<(FunctionalMap, FitInfo)> {
    fit_impl(basis1, basis2, None, F1, F2, config)
}

/// As [`fit`], with the meshes of both shapes so that the orientation term (Ren et al. 2018)
/// can be used: `mesh1` must be the mesh of `basis1`, `mesh2` that of `basis2`.
///
/// # Errors
/// As [`fit`]; [`Error::ShapeMismatch`] when a mesh does not have its basis's vertices.
pub fn fit_with_meshes(
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    mesh1: &TriMesh,
    mesh2: &TriMesh,
    F1: MatRef<'_, f64>,
    F2: MatRef<'_, f64>,
    config: &FitConfig,
) -> Result<(FunctionalMap, FitInfo)> {
    fit_impl(basis1, basis2, Some((mesh1, mesh2)), F1, F2, config)
}

fn validate(config: &FitConfig, has_meshes: bool) -> Result<()> {
    for (name, value) in [
        ("descriptor_weight", config.descriptor_weight),
        ("laplacian_weight", config.laplacian_weight),
        ("ridge", config.ridge),
        ("descriptor_commutativity_weight", config.descriptor_commutativity_weight),
        ("orientation_weight", config.orientation_weight),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(Error::InvalidParameter { name, value, expected: "a finite value ≥ 0" });
        }
    }
    if config.orientation_weight > 0.0 && !has_meshes {
        return Err(Error::InvalidParameter {
            name: "orientation_weight",
            value: config.orientation_weight,
            expected: "0 in fit (the orientation term needs the meshes: use fit_with_meshes)",
        });
    }
    if config.operator_stride == 0 {
        return Err(Error::InvalidParameter { name: "operator_stride", value: 0.0, expected: "at least 1" });
    }
    if !(config.cg_tolerance > 0.0 && config.cg_tolerance < 1.0) {
        return Err(Error::InvalidParameter {
            name: "cg_tolerance",
            value: config.cg_tolerance,
            expected: "a value in (0, 1)",
        });
    }
    if let LaplacianMask::Resolvent { gamma } = config.laplacian_mask {
        if !(gamma > 0.0 && gamma <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "resolvent gamma",
                value: gamma,
                expected: "a value in (0, 1]",
            });
        }
    }
    Ok(())
}

/// The element types the dense Hessian is stored in (`f32` for the factorization that
/// preconditions the refinement, `f64` for the fallback).
trait Stored: faer::traits::RealField + Copy + Send + Sync {
    fn from_f64(x: f64) -> Self;
}

impl Stored for f32 {
    #[allow(clippy::cast_possible_truncation)]
    fn from_f64(x: f64) -> Self {
        x as f32
    }
}

impl Stored for f64 {
    fn from_f64(x: f64) -> Self {
        x
    }
}

/// Which energy term an operator pair belongs to.
#[derive(Clone, Copy, PartialEq, Eq)]
enum OpKind {
    Commutativity,
    Orientation,
}

/// The quadratic form of the energy (module docs), on full k2 × k1 matrices.
struct Quadratic {
    w_d: f64,
    w_l: f64,
    eps: f64,
    /// `P1 P1ᵀ` (k1 × k1).
    G1: Mat<f64>,
    mask: Mat<f64>,
    /// `(Y_p, X_p, w_p, kind)`: residual `C Y_p − X_p C`.
    ops: Vec<(Mat<f64>, Mat<f64>, f64, OpKind)>,
    /// `Σ w Y Yᵀ` (k1 × k1) and `Σ w Xᵀ X` (k2 × k2).
    S_Y: Mat<f64>,
    S_X: Mat<f64>,
}

impl Quadratic {
    fn new(
        w_d: f64,
        w_l: f64,
        eps: f64,
        P1: MatRef<'_, f64>,
        mask: Mat<f64>,
        ops: Vec<(Mat<f64>, Mat<f64>, f64, OpKind)>,
    ) -> Self {
        let k1 = P1.nrows();
        let k2 = mask.nrows();
        let mut G1 = Mat::<f64>::zeros(k1, k1);
        matmul(G1.as_mut(), Accum::Replace, P1, P1.transpose(), 1.0, Par::Seq);
        let mut S_Y = Mat::<f64>::zeros(k1, k1);
        let mut S_X = Mat::<f64>::zeros(k2, k2);
        for (Y, X, w, _) in &ops {
            matmul(S_Y.as_mut(), Accum::Add, Y.as_ref(), Y.transpose(), *w, Par::Seq);
            matmul(S_X.as_mut(), Accum::Add, X.transpose(), X.as_ref(), *w, Par::Seq);
        }
        Self { w_d, w_l, eps, G1, mask, ops, S_Y, S_X }
    }

    /// `H(C)` (module docs) for a full k2 × k1 matrix.
    fn apply(&self, C: MatRef<'_, f64>) -> Mat<f64> {
        let (k2, k1) = C.shape();
        let mut out = Mat::from_fn(k2, k1, |i, j| (self.w_l * self.mask[(i, j)] + self.eps) * C[(i, j)]);
        matmul(out.as_mut(), Accum::Add, C, self.G1.as_ref(), self.w_d, Par::Seq);
        matmul(out.as_mut(), Accum::Add, C, self.S_Y.as_ref(), 1.0, Par::Seq);
        matmul(out.as_mut(), Accum::Add, self.S_X.as_ref(), C, 1.0, Par::Seq);
        let mut T = Mat::<f64>::zeros(k2, k1);
        for (Y, X, w, _) in &self.ops {
            // X C Yᵀ + Xᵀ C Y.
            matmul(T.as_mut(), Accum::Replace, C, Y.transpose(), 1.0, Par::Seq);
            matmul(out.as_mut(), Accum::Add, X.as_ref(), T.as_ref(), -w, Par::Seq);
            matmul(T.as_mut(), Accum::Replace, C, Y.as_ref(), 1.0, Par::Seq);
            matmul(out.as_mut(), Accum::Add, X.transpose(), T.as_ref(), -w, Par::Seq);
        }
        out
    }

    /// `(½ Σ w‖CY − XC‖²)` split by kind: (commutativity, orientation).
    fn operator_energies(&self, C: MatRef<'_, f64>) -> (f64, f64) {
        let (k2, k1) = C.shape();
        let mut R = Mat::<f64>::zeros(k2, k1);
        let (mut dc, mut or) = (0.0, 0.0);
        for (Y, X, w, kind) in &self.ops {
            matmul(R.as_mut(), Accum::Replace, C, Y.as_ref(), 1.0, Par::Seq);
            matmul(R.as_mut(), Accum::Add, X.as_ref(), C, -1.0, Par::Seq);
            let e = 0.5 * w * R.squared_norm_l2();
            match kind {
                OpKind::Commutativity => dc += e,
                OpKind::Orientation => or += e,
            }
        }
        (dc, or)
    }

    /// The lower triangle (row block ≥ column block, diagonal blocks whole) of the dense
    /// Hessian over the free entries (columns 1..k1 of C), index `(j − 1) k2 + i` for `C_ij`;
    /// the strict upper block triangle is left zero. Computed in `f64`, stored as `T`.
    ///
    /// Block `(j, l)` (rows of C's column j, columns of C's column l) is
    /// `(w_d G1_jl + (S_Y)_jl) I + δ_jl (S_X + diag_i(w_l M_ij + ε)) − R_(j,l) − R_(l,j)ᵀ`
    /// with `R_(j,l) = Σ_p w_p (Y_p)_jl X_p`: for each column block l, the `R`s of all its
    /// row blocks are one product of the stacked `vec X_p` (k2² × P) with the P weights
    /// `w_p (Y_p)_jl` (or `w_p (Y_p)_lj`) of each j. Column blocks in parallel.
    fn assemble_free_lower<T: Stored>(&self, k2: usize) -> Mat<T> {
        let k1 = self.G1.nrows();
        let m = k1 - 1;
        let n_free = m * k2;
        let n_ops = self.ops.len();
        // Xs: k2² × P, row i + mm k2 holds X_p[i, mm] (column p is vec X_p, column-major).
        let Xs = Mat::from_fn(k2 * k2, n_ops, |r, p| self.ops[p].1[(r % k2, r / k2)]);
        let mut H = Mat::<T>::zeros(n_free, n_free);
        H.as_mut().par_col_chunks_mut(k2).enumerate().for_each(|(lm, mut block)| {
            let l = lm + 1;
            // Row blocks j = l..k1 (jj = j − l).
            let nj = k1 - l;
            let mut K1 = Mat::<f64>::zeros(k2 * k2, nj);
            let mut K2 = Mat::<f64>::zeros(k2 * k2, nj);
            if n_ops > 0 {
                let Ya = Mat::from_fn(n_ops, nj, |p, jj| self.ops[p].2 * self.ops[p].0[(l + jj, l)]);
                let Yb = Mat::from_fn(n_ops, nj, |p, jj| self.ops[p].2 * self.ops[p].0[(l, l + jj)]);
                matmul(K1.as_mut(), Accum::Replace, Xs.as_ref(), Ya.as_ref(), 1.0, Par::Seq);
                matmul(K2.as_mut(), Accum::Replace, Xs.as_ref(), Yb.as_ref(), 1.0, Par::Seq);
            }
            for jj in 0..nj {
                let j = l + jj;
                let row0 = (j - 1) * k2;
                let g = self.w_d * self.G1[(j, l)] + self.S_Y[(j, l)];
                let (k1c, k2c) = (K1.col_as_slice(jj), K2.col_as_slice(jj));
                for mm in 0..k2 {
                    let col = block.as_mut().col_mut(mm);
                    let col = col.try_as_col_major_mut().expect("contiguous column").as_slice_mut();
                    let out = &mut col[row0..row0 + k2];
                    for (i, o) in out.iter_mut().enumerate() {
                        let mut v = -(k1c[i + mm * k2] + k2c[mm + i * k2]);
                        if i == mm {
                            v += g;
                        }
                        if j == l {
                            v += self.S_X[(i, mm)];
                            if i == mm {
                                v += self.w_l * self.mask[(i, j)] + self.eps;
                            }
                        }
                        *o = T::from_f64(v);
                    }
                }
            }
        });
        H
    }

    /// The exact diagonal blocks of H for each row i of C (free columns only), factored.
    fn row_blocks(&self, k2: usize) -> Result<Vec<faer::linalg::solvers::Llt<f64>>> {
        let k1 = self.G1.nrows();
        let m = k1 - 1;
        (0..k2)
            .into_par_iter()
            .map(|i| {
                let mut P =
                    Mat::from_fn(m, m, |a, b| self.w_d * self.G1[(a + 1, b + 1)] + self.S_Y[(a + 1, b + 1)]);
                for a in 0..m {
                    P[(a, a)] += self.w_l * self.mask[(i, a + 1)] + self.eps + self.S_X[(i, i)];
                }
                for (Y, X, w, _) in &self.ops {
                    let c = w * X[(i, i)];
                    if c != 0.0 {
                        for b in 0..m {
                            for a in 0..m {
                                P[(a, b)] -= c * (Y[(a + 1, b + 1)] + Y[(b + 1, a + 1)]);
                            }
                        }
                    }
                }
                P.llt(Side::Lower)
                    .map_err(|_| Error::NotPositiveDefinite { what: "CG preconditioner block", row: i })
            })
            .collect()
    }
}

#[allow(clippy::too_many_lines)]
fn fit_impl(
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    meshes: Option<(&TriMesh, &TriMesh)>,
    F1: MatRef<'_, f64>,
    F2: MatRef<'_, f64>,
    config: &FitConfig,
) -> Result<(FunctionalMap, FitInfo)> {
    let (k1, k2) = (config.k1, config.k2);
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    validate(config, meshes.is_some())?;
    if F1.nrows() != basis1.n_vertices() {
        return Err(mismatch("fit", "F1", F1.shape(), "Phi1", basis1.Phi().shape()));
    }
    if F2.nrows() != basis2.n_vertices() {
        return Err(mismatch("fit", "F2", F2.shape(), "Phi2", basis2.Phi().shape()));
    }
    if F1.ncols() != F2.ncols() {
        return Err(mismatch("fit", "F1", F1.shape(), "F2", F2.shape()));
    }
    if F1.ncols() == 0 {
        return Err(Error::Empty { what: "descriptor set" });
    }
    if let Some((mesh1, mesh2)) = meshes {
        if mesh1.n_vertices() != basis1.n_vertices() {
            return Err(mismatch(
                "fit_with_meshes",
                "mesh1",
                (mesh1.n_vertices(), 3),
                "Phi1",
                basis1.Phi().shape(),
            ));
        }
        if mesh2.n_vertices() != basis2.n_vertices() {
            return Err(mismatch(
                "fit_with_meshes",
                "mesh2",
                (mesh2.n_vertices(), 3),
                "Phi2",
                basis2.Phi().shape(),
            ));
        }
    }
    check_finite("F1", F1)?;
    check_finite("F2", F2)?;
    let F1n = normalized(basis1, F1, config.normalize_descriptors)?;
    let F2n = normalized(basis2, F2, config.normalize_descriptors)?;
    let P1 = project(basis1, Phi1, F1n.as_ref());
    let P2 = project(basis2, Phi2, F2n.as_ref());
    let (L1, L2) = (&basis1.Lambda()[..k1], &basis2.Lambda()[..k2]);
    let mask = match config.laplacian_mask {
        LaplacianMask::SquaredDifference => laplacian_mask(L1, L2),
        LaplacianMask::Resolvent { gamma } => resolvent_mask(L1, L2, gamma),
    };

    let s = (Phi1[(0, 0)] * Phi2[(0, 0)]).signum();
    let first_entry = s * (basis2.area() / basis1.area()).sqrt();
    let constant_mode_deviation = constant_deviation(basis1).max(constant_deviation(basis2));

    let (w_d, w_l) = (config.descriptor_weight, config.laplacian_weight);
    let m = k1 - 1; // free unknowns per row
    let p = P1.ncols();
    let P1f = P1.as_ref().subrows(1, m);
    let mut G = Mat::<f64>::zeros(m, m);
    matmul(G.as_mut(), Accum::Replace, P1f, P1f.transpose(), w_d, Par::Seq);
    let trace: f64 = (0..m).map(|j| G[(j, j)]).sum();
    let eps = config.ridge * if m > 0 && trace > 0.0 { trace / m as f64 } else { 1.0 };

    let use_ops = config.descriptor_commutativity_weight > 0.0 || config.orientation_weight > 0.0;
    let solver = match config.solver {
        FitSolver::Auto if !use_ops => FitSolver::ClosedForm,
        FitSolver::Auto if k1 * k2 <= config.dense_limit => FitSolver::Dense,
        FitSolver::Auto => FitSolver::Cg,
        FitSolver::ClosedForm if use_ops => {
            return Err(Error::InvalidParameter {
                name: "solver",
                value: f64::NAN,
                expected: "Auto, Dense or Cg when an operator term (commutativity, orientation) is on",
            });
        }
        other => other,
    };
    let closed = closed_form(&G, P1.as_ref(), P2.as_ref(), &mask, w_d, w_l, eps, first_entry)?;

    // Operator pairs (Y_p, X_p) on every operator_stride-th descriptor.
    let picked: Vec<usize> = (0..p).step_by(config.operator_stride).collect();
    let sub = |F: &Mat<f64>| Mat::from_fn(F.nrows(), picked.len(), |i, c| F[(i, picked[c])]);
    let mut ops: Vec<(Mat<f64>, Mat<f64>, f64, OpKind)> = Vec::new();
    if config.descriptor_commutativity_weight > 0.0 {
        let D1 = multiplication_operators(basis1, k1, sub(&F1n).as_ref())?;
        let D2 = multiplication_operators(basis2, k2, sub(&F2n).as_ref())?;
        let w = config.descriptor_commutativity_weight;
        ops.extend(D1.into_iter().zip(D2).map(|(Y, X)| (Y, X, w, OpKind::Commutativity)));
    }
    if config.orientation_weight > 0.0 {
        if let Some((mesh1, mesh2)) = meshes {
            let O1 = orientation_operators(mesh1, basis1, k1, sub(&F1n).as_ref())?;
            let O2 = orientation_operators(mesh2, basis2, k2, sub(&F2n).as_ref())?;
            let sign = match config.orientation {
                Orientation::Preserving => 1.0,
                Orientation::Reversing => -1.0,
            };
            ops.extend(O1.into_iter().zip(O2).map(|(Y, X)| (Y, X * sign, 1.0, OpKind::Orientation)));
        }
    }
    // The orientation weight, absolute or relative to the other terms at C = I.
    let mut orientation_weight_used = config.orientation_weight;
    if config.orientation_weight > 0.0 && config.orientation_relative {
        let mut I = Mat::<f64>::identity(k2, k1);
        I[(0, 0)] = first_entry;
        let (d, l, _) = energies(I.as_ref(), P1.as_ref(), P2.as_ref(), mask.as_ref(), w_d, w_l, 0.0);
        let (mut other, mut orient) = (d + l, 0.0);
        for (Y, X, w, kind) in &ops {
            let e = operator_energy(I.as_ref(), Y.as_ref(), X.as_ref());
            match kind {
                OpKind::Commutativity => other += w * e,
                OpKind::Orientation => orient += e,
            }
        }
        if orient > 0.0 && other > 0.0 {
            orientation_weight_used = config.orientation_weight * other / orient;
        }
    }
    for op in &mut ops {
        if op.3 == OpKind::Orientation {
            op.2 = orientation_weight_used;
        }
    }
    let q = Quadratic::new(w_d, w_l, eps, P1.as_ref(), mask.clone(), ops);
    let energy_of = |C: MatRef<'_, f64>| {
        let (d, l, r) = energies(C, P1.as_ref(), P2.as_ref(), mask.as_ref(), w_d, w_l, eps);
        let (dc, or) = q.operator_energies(C);
        (d, l, r, dc, or)
    };

    let mut cg_iterations = Vec::new();
    let mut converged = true;
    let mut refinement_iterations = 0;
    let C = match solver {
        FitSolver::ClosedForm => closed,
        _ => {
            // b = w_d [P2 P1ᵀ]_free − [H(C0)]_free.
            let mut C0 = Mat::<f64>::zeros(k2, k1);
            C0[(0, 0)] = first_entry;
            let mut Bfull = q.apply(C0.as_ref());
            matmul(Bfull.as_mut(), Accum::Add, P2.as_ref(), P1.transpose(), -w_d, Par::Seq);
            let n_free = k2 * m;
            let b = Mat::from_fn(n_free, 1, |r, _| -Bfull[(r % k2, r / k2 + 1)]);
            let x = if solver == FitSolver::Dense {
                let (x, its) = dense_solve(&q, k2, b.as_ref())?;
                refinement_iterations = its;
                x
            } else {
                let x0 = Mat::from_fn(n_free, 1, |r, _| closed[(r % k2, r / k2 + 1)]);
                let e0 = {
                    let e = energy_of(C0.as_ref());
                    e.0 + e.1 + e.2 + e.3 + e.4
                };
                let (x, its, ok) = pcg(&q, k2, k1, b.as_ref(), x0, e0, config)?;
                cg_iterations = its;
                converged = ok;
                x
            };
            let mut C = C0;
            for r in 0..n_free {
                C[(r % k2, r / k2 + 1)] = x[(r, 0)];
            }
            C
        }
    };
    let (d, l, r, dc, or) = energy_of(C.as_ref());
    let info = FitInfo {
        descriptor_energy: d,
        laplacian_energy: l,
        ridge_energy: r,
        ridge: eps,
        first_entry,
        constant_mode_deviation,
        n_descriptors: p,
        descriptor_commutativity_energy: dc,
        orientation_energy: or,
        solver,
        cg_iterations,
        converged,
        orientation_weight_used,
        refinement_iterations,
    };
    Ok((FunctionalMap::new(C)?, info))
}

/// `½ ‖C Y − X C‖²_F`.
fn operator_energy(C: MatRef<'_, f64>, Y: MatRef<'_, f64>, X: MatRef<'_, f64>) -> f64 {
    let mut R = Mat::<f64>::zeros(C.nrows(), C.ncols());
    matmul(R.as_mut(), Accum::Replace, C, Y, 1.0, Par::Seq);
    matmul(R.as_mut(), Accum::Add, X, C, -1.0, Par::Seq);
    0.5 * R.squared_norm_l2()
}

/// Relative residual `‖b − H x‖ / ‖b‖` at which the refinement of the single-precision
/// factorization stops.
const REFINE_TOLERANCE: f64 = 1e-14;
/// Refinement steps after which the `f64` factorization is used instead.
const REFINE_MAX_ITERATIONS: usize = 40;

/// `H_ff x = b` for the dense solver (module docs): the Cholesky factor of `H_ff` in single
/// precision preconditions conjugate gradients with the exact `f64` products `H(C)`, started
/// from its own solution; when that factorization fails or the refinement stalls, the `f64`
/// factorization solves the system. Returns x and the refinement steps (0 for `f64`).
fn dense_solve(q: &Quadratic, k2: usize, b: MatRef<'_, f64>) -> Result<(Mat<f64>, usize)> {
    let n_free = b.nrows();
    let k1 = q.G1.nrows();
    let par = get_global_parallelism();
    let b_norm = b.norm_l2();
    if b_norm == 0.0 {
        return Ok((Mat::zeros(n_free, 1), 0));
    }
    if let Some(L) = cholesky_lower::<f32>(q.assemble_free_lower(k2), par) {
        let precondition = |r: MatRef<'_, f64>| {
            let mut z = Mat::<f32>::from_fn(n_free, 1, |i, _| f32::from_f64(r[(i, 0)]));
            solve_llt_in_place(L.as_ref(), z.as_mut(), par);
            Mat::<f64>::from_fn(n_free, 1, |i, _| f64::from(z[(i, 0)]))
        };
        let h = |v: MatRef<'_, f64>| free_product(q, k2, k1, v);
        let dot =
            |a: MatRef<'_, f64>, c: MatRef<'_, f64>| (0..n_free).map(|i| a[(i, 0)] * c[(i, 0)]).sum::<f64>();
        let mut x = precondition(b);
        let mut r = b.to_owned() - h(x.as_ref());
        let mut z = precondition(r.as_ref());
        let mut d = z.clone();
        let mut rz = dot(r.as_ref(), z.as_ref());
        for it in 0..=REFINE_MAX_ITERATIONS {
            if r.norm_l2() <= REFINE_TOLERANCE * b_norm {
                return Ok((x, it));
            }
            if it == REFINE_MAX_ITERATIONS {
                break;
            }
            let Hd = h(d.as_ref());
            let dHd = dot(d.as_ref(), Hd.as_ref());
            if dHd.is_nan() || dHd <= 0.0 {
                break;
            }
            let alpha = rz / dHd;
            x += &d * alpha;
            r -= &Hd * alpha;
            z = precondition(r.as_ref());
            let rz_new = dot(r.as_ref(), z.as_ref());
            d = &z + &d * (rz_new / rz);
            rz = rz_new;
        }
    }
    Ok((dense_solve_f64(q, k2, b)?, 0))
}

/// `H_ff x = b` by the `f64` Cholesky factorization of `H_ff`.
fn dense_solve_f64(q: &Quadratic, k2: usize, b: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let par = get_global_parallelism();
    let L = cholesky_lower::<f64>(q.assemble_free_lower(k2), par)
        .ok_or(Error::NotPositiveDefinite { what: "dense normal-equation", row: 0 })?;
    let mut x = b.to_owned();
    solve_llt_in_place(L.as_ref(), x.as_mut(), par);
    Ok(x)
}

/// The Cholesky factor (in place, lower triangle) of a symmetric matrix given by its lower
/// triangle; `None` when it is not numerically positive definite.
fn cholesky_lower<T: Stored>(mut H: Mat<T>, par: Par) -> Option<Mat<T>> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt::factor;
    let n = H.nrows();
    let mut mem = MemBuffer::new(factor::cholesky_in_place_scratch::<T>(n, par, Default::default()));
    factor::cholesky_in_place(
        H.as_mut(),
        Default::default(),
        par,
        MemStack::new(&mut mem),
        Default::default(),
    )
    .ok()?;
    Some(H)
}

/// `x ← (L Lᵀ)⁻¹ x` for the lower factor L of [`cholesky_lower`].
fn solve_llt_in_place<T: Stored>(L: MatRef<'_, T>, x: faer::MatMut<'_, T>, par: Par) {
    use faer::linalg::triangular_solve::{solve_lower_triangular_in_place, solve_upper_triangular_in_place};
    let mut x = x;
    solve_lower_triangular_in_place(L, x.as_mut(), par);
    solve_upper_triangular_in_place(L.transpose(), x, par);
}

/// `[H(C)]_free` for the free entries v of C (first column 0).
fn free_product(q: &Quadratic, k2: usize, k1: usize, v: MatRef<'_, f64>) -> Mat<f64> {
    let n_free = v.nrows();
    let C = Mat::from_fn(k2, k1, |i, j| if j == 0 { 0.0 } else { v[((j - 1) * k2 + i, 0)] });
    let HC = q.apply(C.as_ref());
    Mat::from_fn(n_free, 1, |r, _| HC[(r % k2, r / k2 + 1)])
}

/// The per-row closed form (module docs): k2 SPD systems of size k1 − 1, in parallel.
#[allow(clippy::too_many_arguments)]
fn closed_form(
    G: &Mat<f64>,
    P1: MatRef<'_, f64>,
    P2: MatRef<'_, f64>,
    mask: &Mat<f64>,
    w_d: f64,
    w_l: f64,
    eps: f64,
    first_entry: f64,
) -> Result<Mat<f64>> {
    let (k1, k2) = (P1.nrows(), P2.nrows());
    let m = k1 - 1;
    let P1f = P1.subrows(1, m);
    let mut B = Mat::<f64>::zeros(m, k2);
    matmul(B.as_mut(), Accum::Replace, P1f, P2.transpose(), w_d, Par::Seq);
    // Fixed first column: f_0 = first_entry, f_i = 0 otherwise; rhs_i −= w_d f_i P1' P1[0,:]ᵀ.
    let mut g0 = Mat::<f64>::zeros(m, 1);
    matmul(g0.as_mut(), Accum::Replace, P1f, P1.subrows(0, 1).transpose(), w_d, Par::Seq);
    let rows: Vec<Result<Vec<f64>>> = (0..k2)
        .into_par_iter()
        .map(|i| {
            if m == 0 {
                return Ok(Vec::new());
            }
            let mut H = G.clone();
            for j in 0..m {
                H[(j, j)] += w_l * mask[(i, j + 1)] + eps;
            }
            let fi = if i == 0 { first_entry } else { 0.0 };
            let rhs = Mat::from_fn(m, 1, |j, _| B[(j, i)] - fi * g0[(j, 0)]);
            let llt =
                H.llt(Side::Lower).map_err(|_| Error::NotPositiveDefinite { what: "closed-form", row: i })?;
            let x = llt.solve(rhs);
            Ok((0..m).map(|j| x[(j, 0)]).collect())
        })
        .collect();
    let mut C = Mat::<f64>::zeros(k2, k1);
    C[(0, 0)] = first_entry;
    for (i, row) in rows.into_iter().enumerate() {
        for (j, v) in row?.into_iter().enumerate() {
            C[(i, j + 1)] = v;
        }
    }
    Ok(C)
}

/// Preconditioned CG on the free entries (module docs), from `x0`; `e0` is the energy at the
/// fixed part alone, so that `E(x) = e0 − ½ xᵀ(b + r)`.
fn pcg(
    q: &Quadratic,
    k2: usize,
    k1: usize,
    b: MatRef<'_, f64>,
    x0: Mat<f64>,
    e0: f64,
    config: &FitConfig,
) -> Result<(Mat<f64>, Vec<CgIteration>, bool)> {
    let n_free = b.nrows();
    let blocks = q.row_blocks(k2)?;
    let to_mat = |v: MatRef<'_, f64>| {
        let mut C = Mat::<f64>::zeros(k2, k1);
        for r in 0..n_free {
            C[(r % k2, r / k2 + 1)] = v[(r, 0)];
        }
        C
    };
    let h = |v: MatRef<'_, f64>| {
        let HC = q.apply(to_mat(v).as_ref());
        Mat::from_fn(n_free, 1, |r, _| HC[(r % k2, r / k2 + 1)])
    };
    let precondition = |r: MatRef<'_, f64>| {
        let m = k1 - 1;
        let parts: Vec<Mat<f64>> = (0..k2)
            .into_par_iter()
            .map(|i| blocks[i].solve(Mat::from_fn(m, 1, |j, _| r[(j * k2 + i, 0)])))
            .collect();
        Mat::from_fn(n_free, 1, |rr, _| parts[rr % k2][(rr / k2, 0)])
    };
    let dot =
        |a: MatRef<'_, f64>, c: MatRef<'_, f64>| (0..n_free).map(|i| a[(i, 0)] * c[(i, 0)]).sum::<f64>();
    let b_norm = b.norm_l2();
    let mut x = x0;
    let mut r = b.to_owned() - h(x.as_ref());
    let mut iterations = Vec::new();
    if b_norm == 0.0 || r.norm_l2() <= config.cg_tolerance * b_norm {
        return Ok((x, iterations, true));
    }
    let mut z = precondition(r.as_ref());
    let mut d = z.clone();
    let mut rz = dot(r.as_ref(), z.as_ref());
    for _ in 0..config.cg_max_iterations {
        let Hd = h(d.as_ref());
        let dHd = dot(d.as_ref(), Hd.as_ref());
        if dHd.is_nan() || dHd <= 0.0 {
            return Err(Error::NotPositiveDefinite { what: "CG normal-equation", row: 0 });
        }
        let alpha = rz / dHd;
        x += &d * alpha;
        r -= &Hd * alpha;
        let rel = r.norm_l2() / b_norm;
        let bx: f64 = (0..n_free).map(|i| x[(i, 0)] * (b[(i, 0)] + r[(i, 0)])).sum();
        iterations.push(CgIteration { relative_residual: rel, energy: e0 - 0.5 * bx });
        if rel <= config.cg_tolerance {
            return Ok((x, iterations, true));
        }
        z = precondition(r.as_ref());
        let rz_new = dot(r.as_ref(), z.as_ref());
        let beta = rz_new / rz;
        rz = rz_new;
        d = &z + &d * beta;
    }
    Ok((x, iterations, false))
}

/// The descriptors, each column divided by its A-norm when asked.
fn normalized(basis: &ShapeBasis<'_>, F: MatRef<'_, f64>, normalize: bool) -> Result<Mat<f64>> {
    let mut F = F.to_owned();
    if normalize {
        opsurf_spectral::descriptors::normalize_columns(F.as_mut(), basis.A())?;
    }
    Ok(F)
}

/// `Φᵀ A F` (k × p).
fn project(basis: &ShapeBasis<'_>, Phi: MatRef<'_, f64>, F: MatRef<'_, f64>) -> Mat<f64> {
    let AF = basis.mass_times(F);
    let mut P = Mat::<f64>::zeros(Phi.ncols(), F.ncols());
    matmul(P.as_mut(), Accum::Replace, Phi.transpose(), AF.as_ref(), 1.0, get_global_parallelism());
    P
}

/// The resolvent mask (see [`LaplacianMask::Resolvent`]), divided by its sum.
pub(crate) fn resolvent_mask(Lambda1: &[f64], Lambda2: &[f64], gamma: f64) -> Mat<f64> {
    let scale = Lambda1.iter().chain(Lambda2).fold(0.0_f64, |a, &b| a.max(b.abs()));
    let parts = |l: f64| {
        let mu = if scale > 0.0 { (l.abs() / scale).powf(gamma) } else { 0.0 };
        let d = 1.0 + mu * mu;
        (mu / d, 1.0 / d)
    };
    let M = Mat::from_fn(Lambda2.len(), Lambda1.len(), |i, j| {
        let (a2, b2) = parts(Lambda2[i]);
        let (a1, b1) = parts(Lambda1[j]);
        (a2 - a1).powi(2) + (b2 - b1).powi(2)
    });
    let sum: f64 = (0..M.ncols()).map(|j| M.col(j).iter().sum::<f64>()).sum();
    if sum > 0.0 { Mat::from_fn(M.nrows(), M.ncols(), |i, j| M[(i, j)] / sum) } else { M }
}

/// `M_ij = (λ2_i − λ1_j)² / Σ_ab (λ2_a − λ1_b)²` (k2 × k1); all zero when the sum is 0.
pub(crate) fn laplacian_mask(Lambda1: &[f64], Lambda2: &[f64]) -> Mat<f64> {
    let M = Mat::from_fn(Lambda2.len(), Lambda1.len(), |i, j| (Lambda2[i] - Lambda1[j]).powi(2));
    let sum: f64 = (0..M.ncols()).map(|j| M.col(j).iter().sum::<f64>()).sum();
    if sum > 0.0 { Mat::from_fn(M.nrows(), M.ncols(), |i, j| M[(i, j)] / sum) } else { M }
}

/// The three energy terms of the module docs.
pub(crate) fn energies(
    C: MatRef<'_, f64>,
    P1: MatRef<'_, f64>,
    P2: MatRef<'_, f64>,
    M: MatRef<'_, f64>,
    w_d: f64,
    w_l: f64,
    eps: f64,
) -> (f64, f64, f64) {
    let mut R = P2.to_owned();
    matmul(R.as_mut(), Accum::Add, C, P1, 1.0, Par::Seq);
    // R = P2 + C P1; we need C P1 − P2 = R − 2 P2.
    let mut descr = 0.0;
    for j in 0..R.ncols() {
        for i in 0..R.nrows() {
            let r = R[(i, j)] - 2.0 * P2[(i, j)];
            descr += r * r;
        }
    }
    let mut lap = 0.0;
    let mut ridge = 0.0;
    for j in 0..C.ncols() {
        for i in 0..C.nrows() {
            lap += M[(i, j)] * C[(i, j)] * C[(i, j)];
            if j > 0 {
                ridge += C[(i, j)] * C[(i, j)];
            }
        }
    }
    (0.5 * w_d * descr, 0.5 * w_l * lap, 0.5 * eps * ridge)
}

fn constant_deviation(basis: &ShapeBasis<'_>) -> f64 {
    let phi = basis.Phi().col(0);
    let scale = basis.area().sqrt();
    let s = phi[0].signum();
    phi.iter().fold(0.0_f64, |m, &v| m.max((v * scale - s).abs()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (*state >> 11) as f64 / (1_u64 << 53) as f64 - 0.5
    }

    /// A random quadratic with `n_ops` operator pairs (k2 × k1 maps, p descriptors).
    fn random_quadratic(k1: usize, k2: usize, p: usize, n_ops: usize, seed: u64) -> Quadratic {
        let mut st = seed;
        let P1 = Mat::from_fn(k1, p, |_, _| lcg(&mut st));
        let mask = Mat::from_fn(k2, k1, |_, _| lcg(&mut st) + 0.5);
        let ops = (0..n_ops)
            .map(|o| {
                let Y = Mat::from_fn(k1, k1, |_, _| lcg(&mut st));
                let X = Mat::from_fn(k2, k2, |_, _| lcg(&mut st));
                let kind = if o % 2 == 0 { OpKind::Commutativity } else { OpKind::Orientation };
                (Y, X, 0.3 + lcg(&mut st).abs(), kind)
            })
            .collect();
        Quadratic::new(0.7, 0.2, 1e-3, P1.as_ref(), mask, ops)
    }

    /// The free Hessian column by column, `H_ff e_c` from the matrix-free product.
    fn brute_force_hessian(q: &Quadratic, k2: usize) -> Mat<f64> {
        let k1 = q.G1.nrows();
        let n_free = k2 * (k1 - 1);
        let mut H = Mat::<f64>::zeros(n_free, n_free);
        for c in 0..n_free {
            let e = Mat::from_fn(n_free, 1, |r, _| if r == c { 1.0 } else { 0.0 });
            H.col_mut(c).copy_from(free_product(q, k2, k1, e.as_ref()).col(0));
        }
        H
    }

    fn max_abs(M: MatRef<'_, f64>) -> f64 {
        (0..M.ncols()).flat_map(|j| (0..M.nrows()).map(move |i| M[(i, j)].abs())).fold(0.0, f64::max)
    }

    #[test]
    fn assembled_lower_triangle_is_the_hessian() {
        for (k1, k2, n_ops) in [(7, 6, 5), (6, 8, 0), (2, 3, 1)] {
            let q = random_quadratic(k1, k2, 9, n_ops, 3 + n_ops as u64);
            let H = brute_force_hessian(&q, k2);
            let L = q.assemble_free_lower::<f64>(k2);
            let scale = max_abs(H.as_ref());
            let n_free = H.nrows();
            for c in 0..n_free {
                for r in 0..n_free {
                    // Block lower triangle: row block ≥ column block.
                    let expected = if r / k2 >= c / k2 { H[(r, c)] } else { 0.0 };
                    assert!(
                        (L[(r, c)] - expected).abs() <= 1e-13 * scale,
                        "({k1}, {k2}, {n_ops}) entry ({r}, {c}): {} vs {expected}",
                        L[(r, c)]
                    );
                }
            }
            // The matrix-free product is symmetric (the Hessian of a quadratic).
            assert!(max_abs((&H - H.transpose()).as_ref()) <= 1e-13 * scale);
        }
    }

    #[test]
    fn refined_single_precision_solve_agrees_with_the_f64_factorization() {
        let (k1, k2) = (12, 10);
        let q = random_quadratic(k1, k2, 15, 8, 11);
        let n_free = k2 * (k1 - 1);
        let mut st = 5;
        let b = Mat::from_fn(n_free, 1, |_, _| lcg(&mut st));
        let H = brute_force_hessian(&q, k2);
        let reference = H.llt(Side::Lower).unwrap().solve(b.as_ref());
        let (x, its) = dense_solve(&q, k2, b.as_ref()).unwrap();
        let x64 = dense_solve_f64(&q, k2, b.as_ref()).unwrap();
        let scale = max_abs(reference.as_ref());
        assert!(its > 0, "the single-precision path was used");
        assert!(max_abs((&x - &reference).as_ref()) <= 1e-11 * scale);
        assert!(max_abs((&x64 - &reference).as_ref()) <= 1e-11 * scale);
        // The refinement's stopping rule holds for the exact product.
        let r = &b - free_product(&q, k2, k1, x.as_ref());
        assert!(r.norm_l2() <= REFINE_TOLERANCE * b.norm_l2() * 10.0);
        // A zero right-hand side gives zero.
        let (z, _) = dense_solve(&q, k2, Mat::<f64>::zeros(n_free, 1).as_ref()).unwrap();
        assert_eq!(max_abs(z.as_ref()), 0.0);
    }
}
