//! Spectral tools on triangle meshes: the Laplace–Beltrami basis (a sparse generalised
//! eigensolver), point descriptors, projection onto a basis, and geodesic distances.
//!
//! # Modules
//!
//! * [`eigs`] / [`laplacian_basis`]: the k smallest eigenpairs of `W φ = λ A φ` with
//!   `Φᵀ A Φ = I`, by shift-invert block Lanczos with thick restart on a sparse Cholesky
//!   factorisation of `W − σA` (σ < 0), or a dense solve for small problems; see [`Basis`].
//! * [`descriptors`]: heat and wave kernel signatures (HKS, WKS, pointwise and landmark),
//!   the global point signature (GPS), and the A-normalisation of descriptor columns.
//!   `HKS(x, t) = Σ_i e^{−λ_i t} φ_i(x)²`,
//!   `WKS(x, e) = Σ_i φ_i(x)² exp(−(e − log λ_i)² / 2σ²) / Σ_i exp(−(e − log λ_i)² / 2σ²)`.
//! * [`projection`]: spectral coefficients `a = Φᵀ A f` (k × p) and synthesis `f ≈ Φ a`.
//! * [`geodesic`]: geodesic distances; [`geodesic::exact`] computes exact polyhedral distances
//!   (window propagation); [`geodesic::heat`] is the heat method of Crane,
//!   Weischedel and Wardetzky (2013): solve `(A + t W) u = δ_s`, normalise `X = −∇u/|∇u|` per
//!   face, then solve `W φ = b` with `b_i = ∫ ⟨∇ψ_i, X⟩` (the weak divergence).
//!
//! # The generalised eigenproblem
//!
//! With `W` the cotangent stiffness (n × n, symmetric positive semi-definite, `W·1 = 0`) and `A`
//! a mass matrix (lumped/diagonal or Galerkin/sparse, symmetric positive definite), the basis is
//! the k smallest eigenpairs of
//!
//! ```text
//! W φ_i = λ_i A φ_i,      Φᵀ A Φ = I,      0 ≈ λ_1 ≤ λ_2 ≤ … ≤ λ_k,
//! ```
//!
//! the discrete weak form of `Δφ = λφ` (thesis §1, eq. 3.8–3.9). On a connected closed surface
//! (or with a boundary, where this is the Neumann problem) `λ_1 = 0` up to rounding with
//! `φ_1 = 1/√area`; a surface with c connected components has c null eigenvalues.
//!
//! # Method
//!
//! **Shift-invert.** For a shift `σ < 0`, `K = W − σA` is symmetric positive definite. It is
//! factorised once by sparse Cholesky (`K = L Lᵀ` after an AMD ordering, faer's supernodal or
//! simplicial LLᵀ). The factor is then copied to a compact column-compressed triangle and every
//! block of right-hand sides is solved by this crate row-major, up to 16 right-hand sides per vector
//! operation on each factor entry (several times faster per right-hand side than solving the
//! columns of a block separately); with several threads the groups of right-hand sides are
//! solved concurrently. The operator `OP = K⁻¹ A` is self-adjoint in the A-inner product
//! `⟨x, y⟩_A = xᵀ A y`, has the same eigenvectors, and eigenvalues `θ = 1/(λ − σ)`: the k
//! smallest λ become the k largest, best separated θ, found by a Krylov method in few
//! iterations.
//!
//! **Block Lanczos with full reorthogonalisation.** From a deterministic pseudo-random block of
//! b columns, each step applies OP to the last block (one multi-RHS solve with b columns),
//! A-orthogonalises the result locally against the last two blocks (the three-term recurrence),
//! then against the whole basis by block classical Gram–Schmidt (dense GEMM), repeated when it
//! cancels a large part of a column, and A-orthonormalises it by Cholesky QR twice (modified
//! Gram–Schmidt with random replacement on breakdown). The coefficients form the projected
//! matrix `T = Vᵀ A OP V`.
//!
//! **Rayleigh–Ritz and convergence.** The eigenpairs `(θ_i, s_i)` of `T` (all blocks but the
//! last) give Ritz pairs `(θ_i, V s_i)` with residual `‖OP V s_i − θ_i V s_i‖_A = ‖R s_i‖`, R the
//! coupling of the last block. A pair has converged when `‖R s_i‖ ≤ tol · θ_i` (ARPACK's test,
//! relative to each Ritz value). Checks run once the basis holds 1.5 k columns and every k/4
//! columns after that.
//!
//! **Refinement to a measured residual.** The test above bounds the shift-inverted residual
//! r only; on the pencil, `(W − λA) φ = −θ⁻¹ (W − σA) r`, and `W − σA` amplifies the rounding
//! noise r carries along high-frequency eigenvectors by up to `λ_max/λ` (10³–10⁴ on meshes with
//! tiny triangles: igea, 134k vertices, had scaled residuals of 3e-10 at `tol = 1e-13`). So the
//! residual `‖Wφ − λAφ‖/(‖Wφ‖ + λ‖Aφ‖)` of every pair is measured, and the pairs above
//! `residual_target` (default 1e-10) take one step of shift-inverted subspace iteration,
//! `y = OP φ (λ − σ)` (OP damps the error along the eigenvector of `λ_j` by
//! `(λ − σ)/(λ_j − σ)`), A-orthogonalised against the other pairs, A-orthonormalised, then
//! Rayleigh–Ritz on `(W, A)` itself. On igea this brings 3.2e-10 to 2.6e-11 for the cost of two
//! solves. Since the residual no longer depends on the Lanczos test alone, the default `tol`
//! is `1e-10`, which saves 5–15 % of the solves of `1e-13`.
//!
//! **Thick restart.** When the basis reaches `basis_size` columns, it is compressed in place to
//! the `p = (k + m)/2` best Ritz vectors followed by the last block (Wu & Simon 2000); `T`
//! becomes diagonal plus the last block's coupling (an arrow), and the iteration continues.
//! Memory stays `n × basis_size` doubles plus the factor.
//!
//! **Dense path.** For `n ≤ dense_threshold` (default 1500), or when k is too close to n for a
//! Krylov basis, the problem is reduced to a dense symmetric one (`D^{-1/2} W D^{-1/2}` for a
//! diagonal mass, `L⁻¹ W L⁻ᵀ` with `A = L Lᵀ` for a sparse one) and solved by faer's dense
//! self-adjoint eigensolver, so every size works.
//!
//! # Conventions
//!
//! * `Phi` is n × k (one eigenvector per column) with `Phiᵀ A Phi = I`; `Lambda` ascending.
//! * Signs follow [`SIGN_RULE`]: the first entry with `|φ_i| ≥ ½ max|φ|` is positive (so
//!   `φ_1 = +1/√area`). Within a repeated eigenvalue the basis of the eigenspace is arbitrary
//!   but deterministic: compare eigenvectors as subspaces.
//! * Scaling: W is scale-invariant and A ∝ s² under `x ↦ s x`, so `λ ∝ 1/s²`, `φ ∝ 1/s`
//!   (eigenvalues scale like 1/area). The default shift `Shift::Relative(1.0)` follows this
//!   scaling (`σ = −4π/area`); `Shift::Absolute(-0.01)` reproduces pyFM / scipy.
//! * Results are deterministic for a given input, options and thread count
//!   (`EigsOptions::par`); with more threads, the solves are split by columns and the GEMMs by
//!   rows, each part sequential, with fixed-order reductions.
//!
//! # Example: the Laplace–Beltrami basis
//!
//! The unit sphere's eigenvalues are `l(l+1)` with multiplicity `2l + 1`:
//!
//! ```
//! use opsurf_fem_operators::MassKind;
//! use opsurf_mesh_io::generate::icosphere;
//! use opsurf_spectral::{EigsOptions, laplacian_basis};
//!
//! let mesh = icosphere(3); // 642 vertices
//! let (basis, info) = laplacian_basis(&mesh, 9, MassKind::Lumped, &EigsOptions::default())?;
//! assert!(basis.Lambda[0].abs() < 1e-9);
//! for i in 1..4 {
//!     assert!((basis.Lambda[i] - 2.0).abs() < 0.01); // l = 1
//! }
//! for i in 4..9 {
//!     assert!((basis.Lambda[i] - 6.0).abs() < 0.05); // l = 2
//! }
//! assert!(info.max_residual < 1e-10 && info.orthogonality_error < 1e-10);
//! # Ok::<(), opsurf_spectral::Error>(())
//! ```
//!
//! # Example: projection and synthesis
//!
//! Projection followed by synthesis is the identity on coefficients:
//!
//! ```
//! use faer::Mat;
//! use faer::sparse::{SparseColMat, Triplet};
//! use opsurf_spectral::projection::{project, synthesize};
//!
//! // A lumped mass on 3 vertices and an A-orthonormal basis of two functions.
//! let areas = [0.5, 1.0, 2.0];
//! let A = SparseColMat::<usize, f64>::try_new_from_triplets(
//!     3,
//!     3,
//!     &areas.iter().enumerate().map(|(i, &a)| Triplet::new(i, i, a)).collect::<Vec<_>>(),
//! )
//! .unwrap();
//! let Phi = Mat::from_fn(3, 2, |i, j| if i == j { 1.0 / areas[i].sqrt() } else { 0.0 });
//! let a = Mat::from_fn(2, 1, |i, _| [3.0, -1.0][i]);
//! let f = synthesize(Phi.as_ref(), a.as_ref()).unwrap();
//! let back = project(Phi.as_ref(), A.as_ref(), f.as_ref()).unwrap();
//! assert!((back[(0, 0)] - 3.0).abs() < 1e-14 && (back[(1, 0)] + 1.0).abs() < 1e-14);
//! ```
//!
//! # Current limitations
//!
//! * Only the smallest eigenvalues (the shift is below the spectrum); no interior windows.
//! * The block size should be at least the largest eigenvalue multiplicity wanted; a block
//!   Krylov method can in exact arithmetic find at most b copies of an eigenvalue, and no
//!   inertia (Sturm) count checks for missed copies. The automatic block size (4 or 8) is
//!   raised to the number of connected components of W's graph, which covers the null space;
//!   symmetric shapes (spheres: multiplicity 2l + 1) rely on rounding and restarts for the
//!   other copies, which the sphere tests check up to l = 5.
//! * W must be positive semi-definite (a mesh with very obtuse triangles can give an indefinite
//!   cotangent matrix; use an intrinsic Delaunay Laplacian then), A positive definite.
//! * The dense path is limited to n ≤ 12,000 (for k too close to n on larger problems,
//!   [`Error::NoSuitableMethod`]).
//! * The convergence test bounds the shift-inverted residual; the residual of the original
//!   problem is measured afterwards and reported in [`EigsInfo`], not enforced.
//! * The heat method runs on the mesh's cotangent Laplacian or on its intrinsic Delaunay
//!   triangulation (see [`geodesic::heat`]). Sources are vertices only (no points inside faces);
//!   the mass is lumped (barycentric) only; the intrinsic Delaunay triangulation needs an
//!   edge-manifold, consistently oriented mesh (no tufted cover for non-manifold meshes yet:
//!   those fall back to the cotangent Laplacian, reported in `HeatInfo::fallback`).

mod basis;
mod eigen;
mod error;
mod union_find;

pub mod descriptors;
pub mod geodesic;
pub mod projection;

pub use basis::{
    Basis, EigsInfo, EigsOptions, Mass, Method, Progress, ProgressFn, Shift, Timings, laplacian_basis,
};
pub use eigen::{SIGN_RULE, eigs};
pub use error::{Error, Result};
