//! Shape difference operators (Rustamov et al. 2013; E. Corman's thesis ch. 4.2 and 7): how
//! the inner products of a surface change under a map, as linear operators on functions.
//!
//! # The math
//!
//! Let M (source, the base) and N (target) be triangle meshes and `F: L²(M) → L²(N)` the
//! pull-back by a vertex map `T_NM` (`F = Π_NM`, n_N × n_M), or `C = Φ_Nᵀ A_N Π_NM Φ_M`
//! (k_N × k_M) in reduced bases. The shape difference of a pair of inner products
//! (`r_M` on M, `o_N` on N) is the unique operator D on functions of M with
//! `r_M(f, D g) = o_N(F f, F g)`:
//!
//! ```text
//! area-based           D_A = A_M⁻¹ Fᵀ A_N F        (= V of ch. 7)
//! conformal (Rustamov) D_C = W_M⁺ Fᵀ W_N F        (on mean-zero functions)
//! conformal, L²-ref.   R   = A_M⁻¹ Fᵀ W_N F        (ch. 7's modified definition, spec §3.1)
//! ```
//!
//! Settings ([`SdKind`] × where the functions live, spec §2.2):
//!
//! | setting | D_A | D_C | R | function |
//! |---|---|---|---|---|
//! | full vertex basis | `A_M⁻¹ Fᵀ A_N F` | `W_M⁺ Fᵀ W_N F` | `A_M⁻¹ Fᵀ W_N F` | [`full_basis`] |
//! | reduced, A-orthonormal | `Cᵀ C` | `Λ_M⁺ Cᵀ Λ_N C` | `Cᵀ Λ_N C` | [`reduced`] |
//! | source-truncated | `Φ_Mᵀ Fᵀ A_N F Φ_M` | `Λ_M⁺ Φ_Mᵀ Fᵀ W_N F Φ_M` | `Φ_Mᵀ Fᵀ W_N F Φ_M` | [`source_truncated`], [`FullShapeDifference::project`] |
//! | general bases Ψ | `G^A_M⁻¹ Cᵀ G^A_N C` | `G^W_M⁺ Cᵀ G^W_N C` | `G^A_M⁻¹ Cᵀ G^W_N C` | [`reduced_general`], [`FullShapeDifference::project_general`] |
//!
//! with `G^O_X = Ψ_Xᵀ O_X Ψ_X`. The inner products are the **Galerkin (FEM) mass** A and the
//! cotangent stiffness W. Both are linear in the metric ([`Topology`], spec §3.2):
//!
//! ```text
//! A(a)    = Σ_T a_T P_Tᵀ M_ref P_T,   M_ref = (1/12)[[2,1,1],[1,2,1],[1,1,2]]   (linear in areas a)
//! W(x; a) = Σ_T Σ_{e⊂T} (x_e' + x_e'' − x_e)/(8 a_T) q_e q_eᵀ,  q_e = δ_i − δ_j   (linear in x for fixed a)
//! ```
//!
//! The lumped mass is deliberately not offered here: a lumped D_A gives only n equations for the
//! m ≈ 2n areas, so areas cannot be recovered from it (spec §1.2).
//!
//! **Algebra** (thesis 4.2.3, spec §2.4; [`algebra`]): with `F_MP = F_NP F_MN`,
//! `D_MP = D_MN · (F_MN⁻¹ D_NP F_MN)` (composition), `D_NM = F_MN D_MN⁻¹ F_MN⁻¹` (inverse),
//! `F_MN⁻¹ D_NP F_MN = D_MN⁻¹ D_MP` (relative difference in a collection with base M). Exact in
//! the full basis (pseudo-inverses on mean-zero functions for D_C), up to truncation with
//! `C⁺` in reduced bases.
//!
//! **Offset surfaces** (ch. 7.5.2, spec §3.6; [`offset`]): `X_t = X + t N` with unit
//! area-weighted vertex normals; the extrinsic operators `V^E`, `R^E` are the shape differences
//! of the offset pair. Continuous area element: `dA_t = (1 + 2tH + t²K) dA`.
//!
//! **Collections** ([`collection`]): the operators of every pose of a fixed-connectivity
//! sequence relative to a base, intrinsic and offset, and their PCA embedding (what
//! `opsurf shape-diff` and `cargo xtask verify` run on the Sumner–Popović sequences).
//!
//! **Shape space** ([`shape_space`], spec §2.5): PCA of the features `vec(D_i − D_id)` of a
//! collection's differences to a base, or classical MDS on `‖D_i − D_j‖_F`; principal
//! directions are synthesised as functions `Φ v` on the base.
//!
//! **Deformation fields as operators** (thesis ch. 8, spec §4; [`deform`]): for the undeformed
//! shape M (triangles or tetrahedra, [`Deformable`]), the unified shape difference
//! `S(X_N) = Σ_T μ_T^M G_T(X_N)ᵀ G_T(X_N)` (= W_M iff isometric) and its derivative along a
//! displacement field U, the infinitesimal shape difference
//! `Δ_U = −Σ_T μ_T G_Tᵀ (J_T + J_Tᵀ) G_T` (`J_T = Σ_c u_c ∇φ_cᵀ`; Jacobian and edge forms), linear
//! in U, zero on rigid motions, `Δ_X = −2W`; the rates `Ȧ`, `Ẇ`, the first-order offset term of
//! open surfaces, and the basis operators `B_ic = Φᵀ Δ_{ψ_i e_c} Φ` ([`BasisOperators`]).
//! Recovery of U and transfer live in `opsurf_reconstruct::deform`.
//!
//! # Conventions
//!
//! * M is "shape 1" and N "shape 2" of `opsurf_fmap`: the vertex map is a
//!   [`PointMap`](opsurf_fmap::PointMap) `T_21 = T_NM`, the functional map a
//!   [`FunctionalMap`](opsurf_fmap::FunctionalMap) `C_12 = C_MN` (k_N × k_M).
//! * W is PSD (`W·1 = 0`); eigenbases solve `W φ = λ A φ` with the same Galerkin A,
//!   `Φᵀ A Φ = I` (mixing masses breaks `D_A(id) = I`).
//! * `Λ⁺` sets `1/λ := 0` for `λ ≤ 1e-9 max λ` ([`dense::LAMBDA_RTOL`]); never divides by λ_1.
//! * Reduced operators are k_M × k_M and act on coefficient vectors of M.
//! * Deterministic: sequential assembly in face order; dense products via faer.
//!
//! # Example
//!
//! ```
//! use opsurf_fmap::PointMap;
//! use opsurf_mesh_io::generate::perturbed_icosphere;
//! use opsurf_shape_diff::{SdKind, SurfaceOperators, full_basis};
//!
//! let m = perturbed_icosphere(1, 0.1, 7);
//! // N: M scaled by s = 2; areas scale by s², the Dirichlet energy is scale invariant.
//! let n = m.with_positions(m.positions().iter().map(|p| p.map(|c| 2.0 * c)).collect()).unwrap();
//! let (M, N) = (SurfaceOperators::from_mesh(&m).unwrap(), SurfaceOperators::from_mesh(&n).unwrap());
//! let id = PointMap::identity(m.n_vertices()).unwrap();
//! let D_A = full_basis(SdKind::Area, &M, &N, &id).unwrap().to_dense().unwrap();
//! let D_C = full_basis(SdKind::ConformalRustamov, &M, &N, &id).unwrap().to_dense().unwrap();
//! let k = m.n_vertices();
//! for i in 0..k {
//!     for j in 0..k {
//!         let delta = if i == j { 1.0 } else { 0.0 };
//!         assert!((D_A[(i, j)] - 4.0 * delta).abs() < 1e-11);
//!         assert!((D_C[(i, j)] - (delta - 1.0 / k as f64)).abs() < 1e-11);
//!     }
//! }
//! ```
//!
//! # Current limitations
//!
//! * Full-basis maps are vertex maps (0/1 matrices); soft (non-binary) full-basis maps are not
//!   supported, reduced maps may be arbitrary matrices.
//! * Dense full-basis operators are limited to n ≤ [`MAX_DENSE`]; larger meshes use the sparse
//!   pair representation or the source-truncated form.
//! * D_C assumes connected meshes (null space of W = constants); on a disconnected mesh the
//!   pseudo-inverse still removes every component's constant.
//! * One vertex-normal rule for offsets (area-weighted); the offset distance is one global t.
//!   On real scans a handful of faces whose vertex normals disagree strongly invert already at
//!   t ≈ 0.005 mean edge lengths, so [`OffsetRule`] halves t five to seven times on the Sumner
//!   meshes (t = 1.3e-4 on the horse, 1.1e-5 on the cat) and the extrinsic signal is then
//!   small; a rule tolerating a few inverted faces is not implemented.
//! * The inversion test compares face normals, so an offset that maps a face to its point
//!   reflection (t < −2r on a sphere) is not detected.
//! * Composition in the form `D_MP = D_MN (F⁻¹ D_NP F)` holds for `Area` and
//!   `ConformalRustamov`; for `ConformalL2` the identity is `R_MP = V_MN (F⁻¹ R_NP F)` (tested).
//! * The unified/infinitesimal operators of ch. 8 and the volumetric alternatives of §3.7 are
//!   not implemented.

#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod algebra;
pub mod collection;
pub mod deform;
mod deform_basis;
#[cfg(test)]
mod deform_tests;
pub mod dense;
mod error;
pub mod offset;
mod sd;
pub mod shape_space;
mod topology;

pub use deform::{Deformable, DeformableSolid, DeformableSurface, Element};
pub use deform_basis::BasisOperators;
pub use error::{Error, Result};
pub use offset::{OffsetInfo, OffsetRule, OffsetSurface};
pub use sd::{
    FullShapeDifference, MAX_DENSE, SdKind, full_basis, identity_expectation, reduced, reduced_general,
    source_truncated,
};
pub use topology::{SurfaceOperators, Topology};
