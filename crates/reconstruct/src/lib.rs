//! Recovery of a surface from its shape-difference operators (thesis ch. 7; Corman, Solomon,
//! Ben-Chen, Guibas and Ovsjanikov 2017): triangle areas, squared edge lengths and, with offset
//! surfaces, the embedding up to rigid motion.
//!
//! # What is computed
//!
//! | step | function | spec |
//! |---|---|---|
//! | areas from the full-basis area operator V | [`recover_areas`] | §3.3 (1) |
//! | squared lengths from the full-basis conformal operator R or D_C | [`recover_lengths`] | §3.3 (2) |
//! | areas / lengths from source-truncated `V_k`, `R_k` | [`recover_areas_truncated`], [`recover_lengths_truncated`] | §3.4, §3.9 |
//! | source-and-target-truncated operators `CᵀC`, `CᵀΛ_N C` | [`operators_from_fmap`] | §3.5 |
//! | embedding from lengths (+ offset lengths) | [`embed_from_lengths`] | §3.8 |
//! | global reconstruction from truncated intrinsic (+ offset) operators | [`reconstruct`] | §3.10 |
//! | rigid alignment for error reports | [`procrustes`] | §6.2 |
//!
//! # The math
//!
//! With the FEM mass `A(a) = Σ_T a_T P_Tᵀ M_ref P_T`, `M_ref = (1 + δ_pq)/12`, and the
//! cotangent stiffness `W(x; a) = Σ_T Σ_{e⊂T} c_{e,T} q_e q_eᵀ`,
//! `c_{e,T} = (x_o1 + x_o2 − x_e)/(8 a_T) = ½ cot θ_e`, `q_e = δ_i − δ_j` (spec §1.2–1.3):
//!
//! * A is linear in the areas a; W is linear in the squared lengths x for fixed a.
//! * Full basis: `A_M V = Fᵀ A_N F` and `A_M R = Fᵀ W_N F`, so **B a = vech(A_M V)** (one row
//!   per stored entry, over-determined) and **G(a) x = (A_M R)_{ij}** (one row per edge,
//!   square). B is purely combinatorial; its null space is non-trivial exactly when the dual
//!   graph is bipartite with vanishing alternating star sums (the octahedron: rank m − 1).
//! * Source-truncated (`Y = F Φ_M`, n × k): `Yᵀ A(a) Y = V_k` has k(k+1)/2 equations and
//!   `Yᵀ W(x; a) Y = R_k` has k(k−1)/2 informative ones: exact recovery needs
//!   **k(k+1)/2 ≥ m** and **k(k−1)/2 ≥ |E|**; below, regularised convex problems.
//! * Offset surfaces `X_t = X + t N(X)` (unit area-weighted vertex normals) carry the
//!   extrinsic information: lengths of X and X_t determine X up to rigid motion generically
//!   (2|E| equations for 3n − 6 unknowns).
//! * Global: `min_X Σ_O w_O ‖Y_Oᵀ O(X) Y_O − O*‖²_F` over O ∈ {A, W, A_t, W_t},
//!   `w_O = 1/‖O*‖²`, by Levenberg–Marquardt with the analytic Jacobian
//!   (`∂a_T/∂x_e = c_{e,T}/2`, the derivative of the normalised vertex normals), CG inner
//!   solves, multi-resolution in k.
//!
//! # Conventions
//!
//! * W is positive semi-definite (`W·1 = 0`), A the Galerkin mass, bases A_M-orthonormal
//!   (`Φᵀ A_M Φ = I`); maps as in `opsurf_fmap`: F = Π_NM pulls functions from M (base) to N.
//! * Recovered areas are indexed by the base's faces, squared lengths by [`Topology::edges`]
//!   (sorted vertex pairs in lexicographic order).
//! * The conformal operator is the L²-referenced `R = A_M⁻¹ Fᵀ W_N F` ([`ConformalKind::L2`],
//!   our reading of the thesis' "slightly modified" definition), or Rustamov's
//!   `D_C = W_M⁺ Fᵀ W_N F` ([`ConformalKind::Rustamov`]; reduced: [`rustamov_to_l2`]).
//! * Non-fatal facts (rank deficiency completed by the prior, clamped values, triangle
//!   inequality violations, solver iterations) are reported in the `info` of each result;
//!   nothing is printed.
//!
//! # Example
//!
//! ```
//! use opsurf_fem_operators::{MassKind, mass, stiffness};
//! use opsurf_mesh_io::generate::perturbed_icosphere;
//! use opsurf_reconstruct::{ConformalKind, FullOperator, LsqOptions, Topology, recover_areas, recover_lengths};
//!
//! let base = perturbed_icosphere(1, 0.1, 1);
//! // The target: base stretched along z (same connectivity, F = identity).
//! let p = base.positions().iter().map(|&[x, y, z]| [x, y, 1.5 * z]).collect();
//! let target = base.with_positions(p).unwrap();
//! let topo = Topology::new(base.n_vertices(), base.faces()).unwrap();
//!
//! // Full-basis operators given by their numerators A_M V = A_N and A_M R = W_N.
//! let (A_N, W_N) = (mass(&target, MassKind::Galerkin), stiffness(&target));
//! let areas = recover_areas(&topo, &base, FullOperator::Numerator(A_N.as_ref()), &LsqOptions::default()).unwrap();
//! assert_eq!(areas.info.null_dim, 0);
//! let lengths = recover_lengths(
//!     &topo, &base, &areas.areas, FullOperator::Numerator(W_N.as_ref()), ConformalKind::L2, &LsqOptions::default(),
//! ).unwrap();
//! let truth = topo.squared_lengths(target.positions());
//! let err = lengths.squared_lengths.iter().zip(&truth).map(|(a, b)| (a - b).abs() / b).fold(0.0, f64::max);
//! assert!(err < 1e-11);
//! ```
//!
//! **Deformations** ([`deform`], thesis ch. 8, spec §4.5–4.6): recovery of a displacement field
//! U from its infinitesimal shape difference, in a per-coordinate basis (`U = Ψα`, a 3q × 3q
//! Gram system) or in the full basis (CG on `LᵀL` preconditioned by its shifted factor,
//! minimum-norm, so modulo rigid motions), rigid-motion removal, transport of operators by a
//! functional map (`Q D_M Qᵀ` with the orthogonal polar factor Q of C by default, or
//! `C D_M C⁺`, `C D_M Cᵀ`), deformation transfer of a pose (`deform::transfer_pose`,
//! operators built with `opsurf_shape_diff::Deformable`: by default one linear transfer of the
//! rigidly aligned displacement at the rest geometries, or stepped; the target motion recovered
//! in q eigenfunctions per coordinate: the full-field recovery from a k × k operator is
//! under-determined and returned vertex-scale noise on real meshes), and functional-map
//! inference with deformation commutativity terms added to the fmap energy (`deform::fit_with_deformations`, §4.7),
//! the operators of a pose sequence being `Φᵀ Δ_U Φ` of each pose's rigidly aligned
//! displacement field U (`deform::displacement_operators`): on the Sumner cat → lion they cut
//! the mean geodesic error of a WKS fit from 0.42 to 0.056 (0.021 after ZoomOut).
//!
//! # Current limitations
//!
//! * F must be a vertex bijection (or the identity): soft or non-bijective maps (spec §3.3,
//!   last point) are not supported by the full-basis solvers.
//! * The bounds of the truncated problems are handled by a simple active set (fix violators at
//!   the floor, re-solve), not a full NNLS with multiplier checks; lengths are checked against
//!   the triangle inequality but not projected onto it.
//! * The global reconstruction on the Sumner poses (issue 5 (b)) improves on the base but
//!   stays far from the pose, and the offset terms gain little over the intrinsic ones.
//!   Measured (single level at k, 15 LM × ≤ 100 CG, default damping, t from shape-diff's
//!   offset rule; RMS after Procrustes / √area; base → intrinsic / intrinsic + offset):
//!   lion-03 k = 50: 0.1172 → 0.0995 / 0.0999; cat-03 k = 50: 0.1383 → 0.1258 / 0.1249;
//!   horse-0010 k = 50: 0.1249 → 0.1128 / 0.1125; lion-03 k = 100: → 0.0932 / 0.0948;
//!   cat-03 k = 100: → 0.1184 / 0.1193; lion-03 k = 200: → 0.1004 / 0.1028 (15 iterations
//!   are not enough at k = 200: relative residuals 0.016–0.068 left). Diagnosis:
//!   - conventions: every term vanishes at the true pose (asserted by the slow sequences
//!     test) and J matches finite differences (unit tests);
//!   - information: at k = 50 the four operators give 4·k(k+1)/2 = 5100 equations for
//!     3n − 6 ≈ 15000 unknowns (lion). Fitted to ≈ 1e-4 relative residual they still leave
//!     most of the vertex error — from three quarters of the way to lion-03 (0.0293):
//!     0.0238 intrinsic, 0.0257 with offsets; for a smooth synthetic bend of the lion base
//!     (0.0121): 0.0105 / 0.0090 at k = 50 and 0.0068 with offsets at k = 200 (operators
//!     fitted to 2e-4). The plain offset terms carry the extrinsic signal with `O(tH)` of
//!     their weight, so the fits would have to be far tighter to pin the bending;
//!   - offsets: the difference form (which weighs the extrinsic signal fully) is dominated on
//!     these scans by the triangle-scale variation of the vertex normals and does not fit
//!     (see [`GlobalOptions::extrinsic_difference`]); `t = 0.2 ·` mean edge inverts base
//!     faces (shape-diff's rule halves it 4–5 times);
//!   - optimiser: the former defaults (damping 0.1·‖J‖², 60 CG) and the coarse levels of
//!     the multi-resolution schedule stalled the fit (see [`GlobalOptions::lm`],
//!     [`GlobalOptions::levels`]). The ARAP prior (`rigidity`) did not help (lion-03, k = 50,
//!     ρ = 0.01: 0.0971 intrinsic, 0.1010 with offsets).
//!   - next steps, not implemented: a smoother normal rule for the offsets, or a reduced
//!     (e.g. skinning-like) deformation model.
//! * Tetrahedral meshes are not handled (W is not linear in squared lengths at fixed volumes).
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod deform;
mod deform_fmap;
mod deform_transfer;
mod embed;
mod error;
mod full;
mod geom;
mod global;
mod gn;
mod lsq;
mod lsqr;
mod procrustes;
mod topology;
mod truncated;

pub use embed::{Embedding, embed_from_lengths};
pub use error::{Error, Result};
pub use full::{AreaRecovery, ConformalKind, FullOperator, LengthRecovery, recover_areas, recover_lengths};
pub use global::{
    GlobalOptions, GlobalProgress, LevelInfo, OperatorTerm, Reconstruction, TermKind, offset_positions,
    reconstruct, truncated_operators,
};
pub use gn::{LmInfo, LmOptions};
pub use lsq::{LsqInfo, LsqOptions, RankPolicy};
pub use lsqr::LsqrInfo;
pub use procrustes::{Alignment, procrustes};
pub use topology::{NO_FACE, Topology};
pub use truncated::{
    TruncatedInfo, TruncatedOptions, TruncatedRecovery, operators_from_fmap, recover_areas_truncated,
    recover_lengths_truncated, rustamov_to_l2, truncated_area_matrix, truncated_length_matrix,
};
