//! Functional maps between triangle meshes (thesis ch. 4.1; spec part 1 §1.1, §2): the
//! direction-carrying types, conversions between point maps and functional maps, estimation
//! from descriptors by an exact closed form, and ICP / ZoomOut refinement.
//!
//! # Conventions (stated once, repeated at each function)
//!
//! Shape 1 has n1 vertices and a basis `Φ1` (n1 × k1), shape 2 has n2 vertices and `Φ2`
//! (n2 × k2); each basis is A-orthonormal (`Φᵀ A Φ = I`, `W Φ = A Φ Λ`, Λ ascending), as
//! [`opsurf_spectral::laplacian_basis`] computes it.
//!
//! * A **point map** [`PointMap`] `T_21` sends every vertex y of shape 2 to a vertex `T_21[y]` of
//!   shape 1 (pyFM's `p2p_21`). Its matrix `Π_21` is n2 × n1 with one 1 per row.
//! * A **functional map** [`FunctionalMap`] `C_12` is **k2 × k1** and transfers functions from
//!   shape 1 to shape 2: it is the pull-back `f ↦ f ∘ T_21` in the reduced bases,
//!
//!   ```text
//!   C_12 = Φ2ᵀ A2 Π_21 Φ1        (k2 × k1)
//!   ```
//!
//!   so point maps and functional maps run in opposite directions. The constant function maps
//!   to the constant: `C_12 e_1 = s √(area2/area1) e_1`, `s = sign(Φ1[0,0] Φ2[0,0])`.
//! * Composition reverses the order: the map of `T ∘ U` is `C_U C_T`.
//!
//! # The math
//!
//! **Point map → functional map** ([`p2p_to_fmap`]): `C_12 = Φ2ᵀ A2 Π_21 Φ1`, computed as a row
//! gather `Φ1[T_21, :]` and one GEMM with `A2 Φ2` (A2 lumped or Galerkin). The sub-sampled
//! variant [`p2p_to_fmap_lstsq`] solves `min_C ‖Φ2[S, :] C − Φ1[T_21(S), :]‖_F` by QR.
//!
//! **Functional map → point map** ([`fmap_to_p2p`]): nearest neighbours in a spectral
//! embedding, `T_21(y) = argmin_x ‖emb1(x) − emb2(y)‖`, with `emb1 = Φ1 C_12ᵀ`, `emb2 = Φ2`
//! (standard; the minimiser over point maps of `‖Π_21 Φ1 C_12ᵀ − Φ2‖_F`, ZoomOut eq. 8) or
//! `emb1 = Φ1`, `emb2 = Φ2 C_12` (adjoint). The search is exact brute force by tiled GEMM
//! ([`nn`]), which in 20–200 dimensions beats trees; ties go to the smallest vertex index.
//!
//! **Estimation** ([`fit`], [`fit_with_meshes`]): with A-normalised descriptors projected as
//! `P1 = Φ1ᵀ A1 F1`, `P2 = Φ2ᵀ A2 F2` (k × p),
//!
//! ```text
//! E(C) = ½ w_d ‖C P1 − P2‖²_F + ½ w_l Σ_ij M_ij C_ij² + ½ ε ‖C[:, 2..]‖²_F
//!      + ½ w_dc Σ_p ‖C D1_p − D2_p C‖²_F + ½ w_o Σ_p ‖C O1_p ∓ O2_p C‖²_F,
//! M_ij = (λ2_i − λ1_j)² / Σ_ab (λ2_a − λ1_b)²   (or the resolvent mask),
//! ```
//!
//! with the first column fixed, `D_p = Φᵀ A diag(f_p) Φ` the multiplication operators
//! (Nogneng & Ovsjanikov 2017) and `O_p = Φᵀ W_{N×∇f_p} Φ` the orientation operators (Ren et
//! al. 2018; [`operators`]). Every term is quadratic, so the minimiser is computed exactly.
//! Without operator terms the rows decouple: row i's free part solves
//! `(w_d P1' P1'ᵀ + diag_j(w_l M_ij + ε)) x_i = w_d P1' (P2[i,:] − C_i1 P1[1,:])ᵀ` (`P1'`: rows
//! 2..k1 of P1), k2 independent SPD systems (spec §2.5). With them, one SPD system of size
//! k2(k1 − 1), assembled densely (Kronecker form, one GEMM for the cross terms) and factored,
//! or solved matrix-free by conjugate gradients preconditioned with its exact row blocks.
//!
//! **ICP** ([`icp`]): alternate `T_21 ← NN(Φ2, Φ1 C_12ᵀ)`, `C' ← Φ2ᵀ A2 Π_21 Φ1`, and the
//! orthogonal projection `C_12 ← U I Vᵀ` of the SVD `C' = U Σ Vᵀ` (spec §2.6).
//!
//! **ZoomOut** ([`zoomout`]): from a k0 × k0 map, at each size k convert to a point map with
//! the first k functions and back to a map of size `k + step`, up to `k_max` (spec §2.7); this
//! is half-quadratic splitting of `Σ_k (1/k) ‖C_kᵀ C_k − I‖²_F`. Rectangular maps grow k1 and
//! k2 at their own rates; the fast variant [`zoomout_sampled`] works on farthest-point samples
//! ([`farthest_point_sampling`], Euclidean or edge-graph) with least-squares conversions, and
//! converts densely only at the end.
//!
//! **Precise maps** ([`fmap_to_p2p_precise`]; Ezuz & Ben-Chen 2017): each vertex of shape 2
//! goes to the closest point of the embedded triangles of shape 1 (barycentric
//! [`PrecisePointMap`]); [`p2p_to_fmap_precise`] interpolates `Φ1` in the image triangles.
//!
//! **Evaluation** ([`eval`]): geodesic errors `d_1(T_21(y), x*) / √area(S1)` of ground-truth
//! pairs (Kim et al. 2011), their mean and cumulative curve, the symmetry-tolerant variant,
//! coverage and continuity, with distances from the needed sources only (exact or heat method,
//! stated in the result), and ground truth read from the benchmark formats.
//!
//! # Example: a mesh matched to itself
//!
//! ```
//! use opsurf_fem_operators::{MassKind, mass};
//! use opsurf_fmap::{FunctionalMap, P2pMethod, PointMap, ShapeBasis, fmap_to_p2p, p2p_to_fmap};
//! use opsurf_mesh_io::generate::icosphere;
//! use opsurf_spectral::{EigsOptions, laplacian_basis};
//!
//! let mesh = icosphere(2); // 162 vertices
//! let (basis, _) = laplacian_basis(&mesh, 10, MassKind::Lumped, &EigsOptions::default())?;
//! let A = mass(&mesh, MassKind::Lumped);
//! let b = ShapeBasis::from_basis(&basis, A.as_ref())?;
//!
//! // The identity point map gives C_12 = Φᵀ A Φ = I ...
//! let id = PointMap::identity(mesh.n_vertices())?;
//! let C = p2p_to_fmap(&id, &b, &b, 10, 10)?;
//! for i in 0..10 {
//!     for j in 0..10 {
//!         let expected = if i == j { 1.0 } else { 0.0 };
//!         assert!((C.C_12()[(i, j)] - expected).abs() < 1e-10);
//!     }
//! }
//! // ... and C_12 = I gives back the identity point map.
//! let T = fmap_to_p2p(&FunctionalMap::identity(10)?, &b, &b, P2pMethod::Standard)?;
//! assert_eq!(T, id);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Current limitations
//!
//! * Exact geodesic evaluation costs up to ~0.1 s per distinct ground-truth source on a
//!   5k-vertex TOSCA mesh on this (shared, loaded) machine when the errors are large; the
//!   radius-bounded propagation makes it ~7× cheaper for a good map (all 5,000 `.vts` rows of
//!   cat0 ↔ cat1 after ZoomOut: 40 s exact, 22 s heat, means 0.0386 and 0.0373). Errors of
//!   precise (barycentric) maps interpolate the distance field of the true image linearly in
//!   the image triangle.
//! * The precise conversion searches the triangles around the 8 nearest vertices only (see
//!   [`fmap_to_p2p_precise`]): exact in practice, not guaranteed.
//! * The dense general solve needs `(k1 k2)²` memory (3600² doubles = 100 MB at the default
//!   limit); beyond it CG costs `O(p k³)` per iteration, so use `operator_stride` to thin the
//!   operator terms for large k and many descriptors.
//! * Orientation operators use the unnormalised descriptor gradients (pyFM's default); the
//!   weights are absolute (no automatic rescaling of the orientation term as in pyFM/BCICP).
//! * No BCICP, no bijective/orthogonality terms (not quadratic), no `opsurf match` here (the
//!   CLI crate has it).
//!
//! Nearest neighbours are exact brute force, `O(n1 n2 k)`: measured side by side with pyFM
//! (one thread each) it is about 3× faster at 5k vertices but only on par with pyFM's kd-tree
//! at 50k (spectral embeddings have a low intrinsic dimension, which trees exploit); large
//! meshes need the sub-sampled ZoomOut or an approximate search.

mod convert;
mod error;
pub mod eval;
mod fit;
pub mod nn;
pub mod operators;
mod pipeline;
mod precise;
mod refine;
mod sampling;
mod types;

pub use convert::{P2pMethod, fmap_to_p2p, p2p_to_fmap, p2p_to_fmap_lstsq};
pub use error::{Error, Result};
pub use fit::{CgIteration, FitConfig, FitInfo, FitSolver, LaplacianMask, Orientation, fit, fit_with_meshes};
pub use pipeline::{
    Event, MatchResult, NoProgress, PipelineConfig, PipelineInfo, Progress, Stage, StageTimings,
    match_shapes, reverse_point_map,
};
pub use precise::{PreciseConfig, PreciseInfo, PrecisePointMap, fmap_to_p2p_precise, p2p_to_fmap_precise};
pub use refine::{
    IcpConfig, IcpInfo, IcpIteration, RectangularZoomOut, ZoomOutConfig, ZoomOutInfo, ZoomOutIteration, icp,
    icp_sampled, zoomout, zoomout_rectangular, zoomout_sampled,
};
pub use sampling::{FpsMetric, farthest_point_sampling};
pub use types::{FunctionalMap, PointMap, ShapeBasis};
