//! Continuous point maps from functional maps by vector-field flow (thesis ch. 6; Corman,
//! Ovsjanikov, Chambolle, "Continuous matching via vector field flow", SGP 2015; spec part 1
//! §6). Starting from a continuous map `T0: M → N`, find a flow ψ on N such that the pull-back
//! of `ψ ∘ T0` is as close as possible to a given functional map `C*`.
//!
//! # The math
//!
//! **Vector fields as operators** (§6.1). A face-constant tangent field V on N acts on P1
//! functions by derivation, `D_V f = ⟨V, ∇f⟩`; its Galerkin matrix is
//! `W_V[i, j] = ∫ φ_i ⟨V, ∇φ_j⟩` ([`opsurf_fem_operators::derivation`]) and its reduced
//! operator in an A-orthonormal eigenbasis Φ (n × k) is `𝐃_V = Φᵀ W_V Φ` (k × k). For
//! `V = J∇f` on a closed mesh, W_V is antisymmetric, so `exp(𝐃_V)` is orthogonal.
//!
//! **Field basis** (§6.4, [`FieldBasis`]). `B_m ∈ {a∇φ_l/√λ_l, aJ∇φ_l/√λ_l}`, l = 2..K+1,
//! a the area (RMS speed √a: coefficients are fractions of the shape's size), with reduced operators `G_m = Φᵀ W_{B_m} Φ` precomputed and penalty weights
//! `ω_m = β (λ_l/λ_2)^{s−1}` (s = 2: the Hodge norm `‖div V‖² + ‖curl V‖²`).
//!
//! **Flows** (§6.2). The pull-back by the time-1 flow of `V = Σ v_m B_m` is
//! `exp(Σ v_m G_m)` up to truncation; [`expm`] evaluates it by scaling and squaring (Padé 13)
//! and [`expm_frechet`] its Fréchet derivative.
//!
//! **Matching** (§6.3, §6.5, [`optimize_flow`]). Maps are stored as image points on N
//! ([`SurfaceMap`], a face and barycentric coordinates per source vertex), and
//! `C_T = Φ_Mᵀ A_M Π_T Φ_N` (k_M × k_N, fmap's `C_12` with shape 1 = N, shape 2 = M).
//! The flow lives on N: `C_{ψ∘T} ≈ C_T exp(Σ v_m G_m)`. Each Gauss–Newton iteration solves
//! `(𝒜ᵀ𝒜 + α σ Ω) v = 𝒜ᵀ vec(C* − C_n)` with `𝒜[:, m] = vec(C_n G_m)`, then advects the
//! points exactly ([`advect`], §6.6) and accepts the step on the true map, halving it when
//! the energy does not decrease.
//!
//! **Advection** (§6.6). Inside a face the barycentric coordinates move linearly,
//! `ḃ_c = ⟨V_t, ∇φ_c⟩`; points cross edges into the next face, slide along colliding edges
//! (Filippov velocity), pass through vertices into the sector that contains the velocity, and
//! slide along or stop at boundaries, exactly for the piecewise-constant field.
//!
//! **Initial maps** ([`smooth_map`]). A continuous initial map can be built from a vertex map
//! (nearest neighbours, ZoomOut) or its precise projection by projected Laplacian steps
//! `y_i ← Proj_N((1 − μ) y_i + μ mean_{j∼i} y_j)` on the images.
//!
//! # Conventions
//!
//! * Source M, target N. The continuous map `T: M → N` has one image per vertex of M.
//! * `C*` and every `C_T` are `k_M × k_N` (rows: source basis, columns: target basis).
//! * Bases are A-orthonormal with `Phi[:, 0]` constant (as [`opsurf_spectral::laplacian_basis`]
//!   computes them); the field basis needs a connected mesh (one zero eigenvalue).
//! * `J = N ×` is the counter-clockwise quarter turn in each face (outward normals).
//!
//! # Example: a rotation field on a sphere
//!
//! ```
//! use opsurf_vector_flow::{AdvectConfig, FlowMesh, gradient_field, advect};
//! use opsurf_mesh_io::generate::icosphere;
//!
//! let mesh = FlowMesh::new(&icosphere(3))?;
//! // J∇z with z the height: the rotation about the z axis (unit angular speed).
//! let z: Vec<f64> = mesh.positions().iter().map(|p| p[2]).collect();
//! let zero = vec![0.0; z.len()];
//! let field = gradient_field(&mesh, &zero, &z);
//! let mut points = vec![mesh.vertex_point(7)?];
//! let before = mesh.position(&points[0]);
//! let info = advect(&mesh, &field, &mut points, 0.5, &AdvectConfig::default())?;
//! let after = mesh.position(&points[0]);
//! // The height is preserved exactly (level sets of z are trajectories).
//! assert!((after[2] - before[2]).abs() < 1e-12);
//! assert_eq!(info.n_sink, 0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Current limitations
//!
//! * The thesis' own basis, norm and iteration are unknown (spec §6 is our reconstruction);
//!   the sliding velocity on colliding edges is Filippov's convex combination, not the mean of
//!   the two faces' tangential components proposed by the spec.
//! * Symmetry blending with `C* = ½(C_id + C_sym)` (spec §6.7a): the flow keeps the
//!   orientation class of the initial map (flows are isotopic to the identity), but the exact
//!   symmetry is *not* a minimiser of the blended energy, not even a stationary point: `C*`
//!   kills the odd functions, and any map that blurs them (barycentric images between
//!   vertices, or compression towards the symmetry plane with gradient fields) has a lower
//!   energy than the symmetry itself. Measured on the ellipsoid of the tests (energy of the
//!   symmetry 8.0): started *at* the symmetry the flow lowers the energy to 7.56 and moves
//!   0.044 away from it (more than the 0.037 of the perturbation), while from the perturbed
//!   symmetry towards `C_sym` itself it converges (0.037 → 0.0002). TOSCA hires cat0 (k 60 × 30,
//!   K = 15, `cargo xtask flow-experiments`; errors √area-normalised, to the symmetry): started at
//!   the symmetry the ∇+J∇ flow moves to 0.0100 from it (energy 10.0 → 9.783); from the
//!   perturbed symmetry (0.0161) it reaches 0.0108 at energy 9.786, the same minimum; towards
//!   `C_sym` from the same start it reaches 0.0003 (michael11, whose `.sym` is approximate:
//!   0.0114 → 0.0103 towards the blend, 0.0160 started at the symmetry, 0.0016 towards
//!   `C_sym`). So the flow does converge, to the blended
//!   energy's minimiser next to the symmetry, which is not the symmetry: "from a perturbed
//!   symmetry it converges to the symmetry" (spec §6.7a) cannot hold for this `C*`. Rotated
//!   gradients only
//!   ([`FieldKinds::RotatedGradients`], area-preserving flows) and a rectangular `C*`
//!   (k_M > k_N) limit the drift.
//! * Triangle flips (measured on TOSCA hires cat0 → cat1 and the horse gallop, `cargo xtask
//!   flow-experiments`). A map flowed by exact advection gets flipped image triangles in
//!   proportion to how far it moves: the identity of cat1 moved by a rotated-gradient flow
//!   (area-preserving, no edge collisions) has 44 / 64 / 125 / 216 / 351 / 732 flipped triangles
//!   of 55 712 at τ = 0.05 / 0.1 / 0.25 / 0.5 / 1 / 2 (the ground truth 21). Ruled out as
//!   causes: the advection (exact; ten steps of 0.1 and one step of 1 agree to 6e-14, so
//!   sub-stepping changes nothing), slivers (the newly flipped triangles have median aspect
//!   4.1 against 2.45 over all faces and were well oriented, median cos 0.99), and the
//!   face-to-face jumps of the field: the same field averaged to the vertices, interpolated
//!   linearly and followed by 3000 Euler sub-steps with |Δt|·Lip ≤ 0.1 flips more (551 at τ = 1;
//!   that variant was measured and not kept). At τ = 0.05 the mean displacement is 0.16 edge
//!   lengths, but the flipped triangles sit where the field is fast (their corners move
//!   0.3–1 edge lengths); on regular icospheres exact flows flip only at large amplitudes, more on
//!   the finer mesh. The step control therefore has a flip guard ([`FlipGuard`],
//!   [`optimize_flow_guarded`]): no accepted step increases the flipped count (or, with
//!   [`FlipGuard::Faces`], flips a new triangle). It cannot repair the flips the initial map
//!   already has, and it can stop the iteration early.
//!   Towards the functional map of the matching pipeline (`opsurf match`'s defaults, ZoomOut
//!   to k = 100, truncated to 60 × 30; start: the ground truth moved by a rotated-gradient flow,
//!   `cargo xtask flow-experiments`) the rotated-gradient flow lowers the error on every pair,
//!   and with the flip guard below the pipeline's own point map too: hires cat0 → cat1
//!   0.0234 → 0.0147 unguarded, 0.0187 guarded (pipeline point map 0.0336); horse gallop
//!   1 → 10 0.0289 → 0.0153 / 0.0150 (0.0155); michael11 → michael12 0.0214 → 0.0170 / 0.0128
//!   (0.0152); with 1–4% flipped triangles against the point maps' 6.6–12%. A wrong `C*` (a
//!   left–right flipped fit) is followed as faithfully, and the error then grows.
//! * Where the flips sit (hires cat1, the 351 flipped triangles of the quick experiment's
//!   start: the ground truth moved by a rotated-gradient flow of 8 eigenfunctions, amplitude
//!   0.05). Their corners moved 0.7–5 edge lengths (median 3.5) and apart from each other by
//!   a median 1.6 edge lengths; the field speeds in the faces where neighbouring corners start
//!   differ by 10–50% (P1 gradients on irregular triangles), and the inverted triangles include
//!   slivers (h²/2a of 30–55; median 4.1 against 2.45 over all faces), which a relative drift
//!   above their height inverts. Only 17 lie within two rings of the target's 19 folded faces
//!   (faces whose normal opposes the sum of their corners' smooth normals: what the ground
//!   truth's own 21 "flips" measure). With [`FlipGuard::Faces`] (no triangle may become
//!   flipped) every trial step towards the pipeline's map is refused on that pair (quick
//!   sizes) at perturbation amplitudes 0.05 and 0.2, and at 0.05 still when image triangles
//!   whose projected area is below 10⁻³ or 10⁻² of their squared longest edge are not counted:
//!   each trial, down to 1/32 of the Gauss–Newton step, inverts some triangle that was not
//!   inverted.
//! * [`smooth_map`] gives no homeomorphism guarantee: on the remeshed TOSCA cats (5k vertices,
//!   `cargo xtask flow-experiments`, C* the 50 × 50 WKS fit) the precise ZoomOut map smoothed
//!   by 300 steps still has 10–13% flipped image triangles (NN / ICP / ZoomOut vertex maps 7–9%),
//!   although its continuity is the best of all maps. The guarded flow from it keeps that
//!   continuity and lowers the start's error on every pair. Geodesic continuity (mean edge
//!   ratio with heat distances; best of NN, ICP, ZoomOut in brackets): cat0 → cat1 1.229
//!   (ICP 1.687), cat0 → cat2 1.100 (ICP 1.408), cat0 → cat3 0.916 (ICP 1.327). Error: 0.1061
//!   → 0.0985, 0.0719 → 0.0705 and 0.0754 → 0.0744, against ZoomOut's 0.0972, 0.0658 and 0.0742
//!   (ICP 0.0870, 0.0741, 0.0810). Unguarded, the flow from the same start has the lowest error
//!   of all maps on cat2 and cat3 (0.0620, 0.0698; cat1 0.0902). It gives up part of the
//!   continuity (geodesic 1.697, 1.395, 1.315), still ahead of ZoomOut and NN, and ahead of ICP
//!   except on cat1 (1.687). With 40 smoothing steps instead, ICP had the better geodesic
//!   continuity on cat2; with 120, the guard refused every step on cat1 and cat3.
//! * Fields are stationary within an outer iteration; a map is the composition of one flow
//!   per accepted iteration.
//! * Genus > 0 lacks the harmonic fields; boundaries break the antisymmetry of rotated
//!   gradients.
//! * [`map_quality`] measures continuity with Euclidean edge lengths; geodesic error and
//!   coverage are fmap's evaluation.
//! * Advection needs an edge-manifold target.

mod advect;
mod basis;
mod error;
mod expm;
mod flow;
mod mesh;
mod quality;
mod smooth;

pub use advect::{AdvectConfig, AdvectInfo, BoundaryRule, PointStatus, advect, advect_map, trajectory};
pub use basis::{FieldBasis, FieldBasisConfig, FieldKinds, FieldLabel, gradient_field};
pub use error::{Error, Result};
pub use expm::{ExpmInfo, expm, expm_frechet, expm_frechet_many, expm_with_info};
pub use flow::{
    FlipGuard, FlowConfig, FlowInfo, FlowIteration, StepModel, StopReason, optimize_flow,
    optimize_flow_guarded, optimize_flow_with_progress, smooth_random_coefficients, surface_map_fmap,
};
pub use mesh::{FlowMesh, SurfaceMap, SurfacePoint};
pub use quality::{FaceOrientation, MapQuality, face_orientations, map_quality};
pub use smooth::{SmoothConfig, smooth_map};
