//! The Laplace–Beltrami basis (`Basis`), the solver options and the solver report.
//!
//! A [`Basis`] holds the k smallest eigenpairs of `W φ = λ A φ`, A-orthonormal
//! (`Φᵀ A Φ = I`), eigenvalues ascending, signs fixed by [`crate::SIGN_RULE`].

use faer::sparse::SparseColMatRef;
use faer::{Mat, MatRef, Par};
use opsurf_fem_operators::MassKind;
use opsurf_mesh_io::TriMesh;
use std::fmt;
use std::sync::Arc;

use crate::Result;

/// The mass matrix `A` of the generalised problem `W φ = λ A φ`.
#[derive(Clone, Copy, Debug)]
pub enum Mass<'a> {
    /// A diagonal (lumped) mass, given by its n diagonal entries (each must be positive).
    Diagonal(&'a [f64]),
    /// A sparse symmetric positive-definite mass (Galerkin), both triangles stored.
    Sparse(SparseColMatRef<'a, usize, f64>),
}

impl Mass<'_> {
    /// The size n of the mass matrix.
    #[must_use]
    pub fn dim(&self) -> usize {
        match self {
            Mass::Diagonal(d) => d.len(),
            Mass::Sparse(a) => a.nrows(),
        }
    }

    /// Whether the mass is diagonal.
    #[must_use]
    pub fn is_diagonal(&self) -> bool {
        matches!(self, Mass::Diagonal(_))
    }
}

/// How the shift `σ < 0` of the shift-invert transform is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shift {
    /// `σ = −c · 4π / area`, with `area = 1ᵀ A 1`: a shift that scales like the eigenvalues
    /// (`λ ∝ 1/area`), equal to `−c` on the unit sphere (whose `λ₂ = 2`).
    /// The default is `Relative(1.0)`: far enough from 0 that `W − σA` stays well conditioned
    /// (measured on TOSCA michael11, area ≈ 1.6·10⁴: `Relative(0.01)` put the null mode's
    /// `θ = 1/(λ − σ)` 10³ times above the others and left scaled residuals up to 9·10⁻¹⁰,
    /// `Relative(1.0)` gives 6·10⁻¹¹ with the same number of solves), and close enough that the
    /// convergence of the wanted pairs does not slow down.
    Relative(f64),
    /// A fixed shift `σ` (must be negative), e.g. `Absolute(-0.01)` to mimic pyFM / scipy.
    Absolute(f64),
}

/// Progress of a running Krylov solve, handed to [`EigsOptions::progress`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// Restarts performed so far.
    pub restarts: usize,
    /// Number of wanted eigenpairs converged at this Rayleigh–Ritz step.
    pub converged: usize,
    /// Number of wanted eigenpairs (`k`).
    pub wanted: usize,
    /// Linear solves (right-hand sides) so far.
    pub solves: usize,
}

/// A progress callback (called from the solving thread, never printing by itself).
pub type ProgressFn = Arc<dyn Fn(&Progress) + Send + Sync>;

/// Options of [`crate::eigs`] and [`crate::laplacian_basis`].
#[derive(Clone)]
pub struct EigsOptions {
    /// The shift `σ < 0` (default `Shift::Relative(1.0)`).
    pub shift: Shift,
    /// Convergence tolerance relative to each Ritz value, as ARPACK: a pair converged when
    /// `‖OP y − θ y‖_A ≤ tol · θ` (default `1e-10`). Must lie in `[1e-15, 1e-2]`. This bounds
    /// the residual of the shift-inverted operator; the residual of `W φ = λ A φ` is then
    /// measured and brought under [`EigsOptions::residual_target`] by refinement. Measured:
    /// `1e-10` needs 5–15 % fewer solves than `1e-13` (torus 50k k = 50/100/200, igea k = 100)
    /// and ends with scaled residuals of 1e-11–8e-11 after at most one refinement step.
    pub tol: f64,
    /// Target of the measured scaled residual [`EigsInfo::max_residual`] (default `1e-10`).
    /// The Lanczos test bounds the residual of the shift-inverted operator only; when the
    /// residual measured on `W φ = λ A φ` is above this target, the pairs are refined by a
    /// step of shift-inverted subspace iteration and Rayleigh–Ritz on the pencil (at most
    /// two steps; [`EigsInfo::refinements`] reports them). Not an error when still missed.
    pub residual_target: f64,
    /// Block size of the block Lanczos. `None` (default) chooses it from the problem: 4 when
    /// `k ≤ 128` and `n < 40 000`, otherwise 8, raised to the number of connected components
    /// of W's graph (at most k) so that the null space fits in one block. Larger blocks make
    /// each solve more efficient but, for a given basis size, reach a lower polynomial degree
    /// and need more restarts; the solves dominate only on large meshes. Measured, 1 thread,
    /// b = 4 against 8: cat 5k k = 50 0.119 / 0.151 s, k = 101 0.150 / 0.214 s, k = 200
    /// 0.614 / 0.518 s; hires cat 28k k = 100 1.15 / 1.31 s; michael 52k k = 100 2.04 / 2.04 s;
    /// torus 50k k = 50 1.77 / 1.65 s; igea 134k k = 100 7.57 / 7.31 s. `Some(b)` fixes it
    /// (it should be at least the largest expected eigenvalue multiplicity).
    pub block_size: Option<usize>,
    /// Maximum number of basis columns before a thick restart (`None`: `⌈2.5 k⌉`, at least
    /// `k + 4b` for the block size b, at most `n`); memory is about `n × basis_size` doubles.
    /// Must be at least `k + 2b`.
    pub basis_size: Option<usize>,
    /// Maximum number of thick restarts before [`crate::Error::NotConverged`] (default 300).
    pub max_restarts: usize,
    /// Problems with `n ≤ dense_threshold` use the dense path (default 1500).
    pub dense_threshold: usize,
    /// Parallelism (default `Par::Seq`). With `Par::Rayon(t)`, the multi-RHS solves are split
    /// across up to `t` column groups (never narrower than 8 columns, so a block of 8 stays one
    /// group: splitting it would add work) and the basis GEMMs across `t` row chunks, each
    /// chunk solved sequentially on the current rayon pool (coarse tasks that do not wait on
    /// each other); the numeric factorisation uses faer's own parallelism.
    pub par: Par,
    /// Seed of the deterministic starting block (default 0x5eed).
    pub seed: u64,
    /// Optional progress callback, called after each Rayleigh–Ritz step (at each restart, and
    /// every k/4 new basis vectors once the basis holds 1.5 k).
    pub progress: Option<ProgressFn>,
}

impl Default for EigsOptions {
    fn default() -> Self {
        Self {
            shift: Shift::Relative(1.0),
            tol: 1e-10,
            residual_target: 1e-10,
            block_size: None,
            basis_size: None,
            max_restarts: 300,
            dense_threshold: 1500,
            par: Par::Seq,
            seed: 0x5eed,
            progress: None,
        }
    }
}

impl fmt::Debug for EigsOptions {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("EigsOptions")
            .field("shift", &self.shift)
            .field("tol", &self.tol)
            .field("residual_target", &self.residual_target)
            .field("block_size", &self.block_size)
            .field("basis_size", &self.basis_size)
            .field("max_restarts", &self.max_restarts)
            .field("dense_threshold", &self.dense_threshold)
            .field("par", &self.par)
            .field("seed", &self.seed)
            .field("progress", &self.progress.as_ref().map(|_| "callback"))
            .finish()
    }
}

/// Which algorithm produced a basis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Method {
    /// Dense self-adjoint eigendecomposition of the reduced problem.
    Dense,
    /// Shift-invert block Lanczos with thick restart on a sparse Cholesky factor.
    BlockLanczos,
}

/// Wall-clock split of a solve, in seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timings {
    /// Assembly of `W − σA` and its symbolic + numeric Cholesky factorisation.
    pub factorization: f64,
    /// Multi-RHS triangular solves.
    pub solves: f64,
    /// Block A-orthogonalisation (GEMM) and in-block QR, including the mass products.
    pub orthogonalization: f64,
    /// Rayleigh–Ritz steps (projected eigenproblems, restarts and the final back-transform).
    pub rayleigh_ritz: f64,
    /// Refinement steps after the Lanczos run (see [`EigsInfo::refinements`]).
    pub refinement: f64,
    /// Everything (including the final residual check).
    pub total: f64,
}

/// The solver report returned with every [`Basis`] (non-fatal facts, accuracy measured on the
/// result).
#[derive(Clone, Debug, PartialEq)]
pub struct EigsInfo {
    /// The method used.
    pub method: Method,
    /// The shift `σ` used (0 for the dense path).
    pub sigma: f64,
    /// Stored entries of the sparse Cholesky factor of `W − σA` (0 for the dense path).
    pub factor_nnz: usize,
    /// The block size used (0 for the dense path; see [`EigsOptions::block_size`]).
    pub block_size: usize,
    /// Block Lanczos steps (one block of `block_size` solves each).
    pub iterations: usize,
    /// Thick restarts performed.
    pub restarts: usize,
    /// Linear solves (right-hand sides).
    pub solves: usize,
    /// Lanczos steps that needed a second full reorthogonalisation pass.
    pub extra_reorthogonalizations: usize,
    /// Refinement steps taken after the Lanczos run because the measured residual was above
    /// [`EigsOptions::residual_target`] (0 usually; each costs one solve per refined pair, counted in `solves`).
    pub refinements: usize,
    /// Number of converged wanted eigenpairs (always `k` on success).
    pub converged: usize,
    /// `max_i ‖W φ_i − λ_i A φ_i‖ / (‖W φ_i‖ + |λ_i| ‖A φ_i‖)` (2-norms), measured on the
    /// result, over the modes that are not null (`|λ_i| > 1e-8 · max_j |λ_j|`; for a null mode
    /// numerator and denominator are both rounding noise). 0 when every mode is null.
    pub max_residual: f64,
    /// `max_i ‖W φ_i − λ_i A φ_i‖ / ((‖W‖₁ + |λ_i| ‖A‖₁) ‖φ_i‖)`, the normwise backward error,
    /// over all modes including the null ones.
    pub max_backward_error: f64,
    /// `max_ij |(Φᵀ A Φ − I)_ij|`, measured on the result.
    pub orthogonality_error: f64,
    /// Where the time went.
    pub timings: Timings,
}

/// The k smallest eigenpairs of `W φ = λ A φ`.
///
/// Invariants: `Lambda` ascending, `Phi` is n × k with `Phiᵀ A Phi = I` (to the accuracy
/// reported in [`EigsInfo`]), each column's sign fixed by [`crate::SIGN_RULE`].
#[derive(Clone, Debug)]
pub struct Basis {
    /// Eigenvalues `λ_1 ≤ … ≤ λ_k` (scale like `1/area`; `λ_1 ≈ 0` up to rounding for a
    /// connected closed or Neumann-boundary surface).
    pub Lambda: Vec<f64>,
    /// Eigenvectors as columns, n × k, A-orthonormal.
    pub Phi: Mat<f64>,
    /// Whether the mass was diagonal (lumped) or sparse (Galerkin).
    pub diagonal_mass: bool,
}

impl Basis {
    /// The number of eigenpairs k.
    #[must_use]
    pub fn k(&self) -> usize {
        self.Lambda.len()
    }

    /// The number of vertices n.
    #[must_use]
    pub fn n_vertices(&self) -> usize {
        self.Phi.nrows()
    }

    /// The eigenvalues (alias of `Lambda`).
    #[must_use]
    pub fn evals(&self) -> &[f64] {
        &self.Lambda
    }

    /// The eigenvectors as a matrix view (n × k).
    #[must_use]
    pub fn Phi(&self) -> MatRef<'_, f64> {
        self.Phi.as_ref()
    }
}

/// The k smallest eigenpairs of the cotangent Laplacian of `mesh` with the mass `kind`
/// (`W` = [`opsurf_fem_operators::stiffness`], `A` = [`opsurf_fem_operators::mass`]).
///
/// Lumped and Voronoi masses are passed as diagonals, Galerkin as a sparse matrix.
///
/// # Errors
/// As [`crate::eigs`]; [`crate::Error::MassNotPositive`] for unreferenced vertices.
pub fn laplacian_basis(
    mesh: &TriMesh,
    k: usize,
    kind: MassKind,
    options: &EigsOptions,
) -> Result<(Basis, EigsInfo)> {
    let W = opsurf_fem_operators::stiffness(mesh);
    let A = opsurf_fem_operators::mass(mesh, kind);
    match kind {
        MassKind::Galerkin => crate::eigs(W.as_ref(), Mass::Sparse(A.as_ref()), k, options),
        _ => {
            let d = diagonal_of(A.as_ref());
            crate::eigs(W.as_ref(), Mass::Diagonal(&d), k, options)
        }
    }
}

/// The diagonal of a sparse matrix (zeros where no entry is stored).
pub(crate) fn diagonal_of(A: SparseColMatRef<'_, usize, f64>) -> Vec<f64> {
    let mut d = vec![0.0; A.nrows().min(A.ncols())];
    for (j, dj) in d.iter_mut().enumerate() {
        for (&i, &v) in A.row_idx_of_col_raw(j).iter().zip(A.val_of_col(j)) {
            if i == j {
                *dj += v;
            }
        }
    }
    d
}
