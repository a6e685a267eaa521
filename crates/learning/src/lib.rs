//! Supervised descriptor learning for functional maps (thesis ch. 5; spec part 1 §4, a
//! reconstruction marked \[D\]): learn from training pairs with known maps which descriptors to
//! trust, extract the subspace of functions that the learned maps transfer reliably, and match
//! new shapes in that subspace.
//!
//! # Conventions
//!
//! Shape 1 is the reference R (the source of functions), shape 2 a training or test shape S.
//! `C_12` is **k2 × k1** and transfers coefficients of functions on shape 1 to shape 2 (the
//! pull-back by the point map `T_21: S → R`), `C_12 = Φ2ᵀ A2 Π_21 Φ1` (spec §1.1, as in
//! [`opsurf_fmap`]). Bases are A-orthonormal with the lumped mass.
//!
//! # The math
//!
//! **Descriptor bank** ([`bank`]): p functions from one area-free recipe of HKS times and WKS
//! energies, A-normalised and projected, `P = Φᵀ A F̂` (k × p), identical on every shape.
//!
//! **Weighted map** ([`weighted`], spec §4.2): for `w ≥ 0`, `Ω = diag(w)`,
//!
//! ```text
//! C(w) = argmin_C Σ_q w_q ‖C P1[:, q] − P2[:, q]‖² + μ Σ_rc M_rc C_rc² (+ ridge),
//! ```
//!
//! first column fixed to the constant's image; row r solves
//! `(P1' Ω P1'ᵀ + diag(μ M_r + ε)) x_r = P1' Ω (P2[r, :] − f_r P1[1, :])ᵀ` by Cholesky.
//!
//! **Learning** ([`mod@train`], spec §4.3): `min_{w ∈ Δ} L(w) = (1/m) Σ_i ‖C_i(w) − X_i‖²_F + ρ‖w‖²`
//! over the simplex, with the exact gradient by the adjoint method (one extra solve per row with
//! the same Cholesky factor): `∂L/∂w_q = (2/m) Σ_{i,r} (z_rᵀ p'_q) ρ_rq + …`, `z_r = H_r⁻¹ e_r`;
//! projected gradient or mirror descent with Armijo backtracking, restarts, and a convex
//! surrogate (the ground truth plugged into the normal equations) as initialiser.
//!
//! **Stable subspace** ([`subspace`], spec §4.4): the d eigenvectors Y of
//! `H = (1/m) Σ_i E_iᵀ E_i`, `E_i = C_i(w*) − X_i`, with the smallest eigenvalues (the error
//! spectrum). The spec's confidence of x ∈ R, `‖Φ_R(x) Y‖² / ‖Φ_R(x)‖²`, is
//! [`point_confidence`].
//!
//! **Confidence** ([`confidence`]): the per-point confidence the model carries is measured, not
//! predicted: the subspace maps of the training pairs are evaluated against their ground truth,
//! their geodesic errors are heat-kernel averaged on R into an expected error `e(x)`, and the
//! confidence is `ē / (ē + e(x))`. It predicts the held-out error where the spectral fraction
//! does not (see the limitations below).
//!
//! **Test maps** ([`matching`], spec §4.5): `T_21(y) = argmin_x ‖Φ_S(y) C Y − Φ_R(x) Y‖`, then
//! optionally ZoomOut in the full basis. [`match_with_model`] does all of it from a saved
//! [`Model`] ([`model`]: a small JSON file with recipe, sizes, weights and subspace).
//!
//! # Matching with a saved model (the API behind `opsurf match --model`)
//!
//! 1. [`Model::load`] reads and validates the JSON file (recipe, sizes, weights, subspace);
//! 2. [`Model::prepare`] computes a mesh's basis and descriptor bank with the model's recipe
//!    and basis size (both shapes: shape 1 is the reference, the source of functions);
//! 3. [`match_with_model`] returns `T_21` (each vertex of shape 2 ↦ a vertex of shape 1) and a
//!    [`MatchInfo`] (the weighted `C_12`, whether the stable subspace was used and why not, the
//!    map before refinement, the refined functional map). [`MatchOptions::refinement`] set to a
//!    [`Refinement`] runs ZoomOut in the full basis (`k_max` at most the model's basis size).
//!
//! The subspace is used only when shape 1 is the model's reference (vertex count, area and
//! eigenvalues are compared); otherwise the map is read in the full k1 basis and
//! [`MatchInfo::subspace_fallback`] says why.
//!
//! # Example: learn on one pair, match another
//!
//! ```
//! use opsurf_learning::{
//!     Correspondences, DescriptorRecipe, LearnConfig, MatchOptions, PairProblem, PreparedShape,
//!     Refinement, learn, match_with_model,
//! };
//! use opsurf_mesh_io::generate::{icosphere, perturbed_icosphere};
//! use opsurf_spectral::EigsOptions;
//!
//! let opts = EigsOptions::default();
//! let reference = icosphere(2); // 162 vertices; the others share its connectivity
//! let (k, k_fmap) = (24, 12);
//! let (b0, _) = opsurf_spectral::laplacian_basis(&reference, k, opsurf_fem_operators::MassKind::Lumped, &opts)?;
//! let area = opsurf_fem_operators::mass(&reference, opsurf_fem_operators::MassKind::Lumped)
//!     .val().iter().sum::<f64>();
//! let recipe = DescriptorRecipe::from_spectrum(&b0.Lambda, area, k, 8, 16)?;
//! let r = PreparedShape::new(&reference, k, &recipe, &opts)?;
//! let s1 = PreparedShape::new(&perturbed_icosphere(2, 0.05, 1), k, &recipe, &opts)?;
//! let gt = Correspondences::identity(reference.n_vertices())?;
//! let pairs = vec![PairProblem::new(&r, &s1, k_fmap, k_fmap, Some(&gt))?];
//! let config = LearnConfig { subspace_dim: Some(6), ..LearnConfig::default() };
//! let (model, info, _) = learn(&pairs, Some(&r), &recipe, k, &config, &mut |_| {})?;
//! assert!(info.final_loss <= info.uniform_loss);
//! let json = model.to_json()?;
//! let model = opsurf_learning::Model::from_json(&json)?;
//! let s2 = PreparedShape::new(&perturbed_icosphere(2, 0.05, 2), k, &recipe, &opts)?;
//! let (T_21, match_info) = match_with_model(&model, &r, &s2, &MatchOptions::default())?;
//! assert_eq!(T_21.n2(), 162);
//! assert!(match_info.subspace_used);
//! // The same, refined by ZoomOut from 10 to 24 basis functions.
//! let zoomout = opsurf_fmap::ZoomOutConfig { k_max: 24, step: 2, ..Default::default() };
//! let options = MatchOptions { refinement: Some(Refinement { k0: 10, zoomout }), ..MatchOptions::default() };
//! let (_, refined) = match_with_model(&model, &r, &s2, &options)?;
//! assert_eq!(refined.refined_fmap.map(|C| C.C_12().nrows()), Some(24));
//! assert_eq!(refined.unrefined, match_info.unrefined);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Current limitations
//!
//! * The whole method is our reconstruction (spec §4 is \[D\]): the objective, the surrogate, the
//!   subspace and the confidence are not checked against the thesis text.
//! * The descriptor bank has HKS and WKS only (no curvature-like functions, no landmarks).
//! * The stable subspace needs every training pair to share shape 1 (the reference); a test
//!   shape is matched to that reference only. Learned weights alone transfer to any pair.
//! * Only descriptor preservation + Laplacian commutativity enter `C(w)` (no commutativity with
//!   descriptor operators, no orientation term).
//! * On near-isometric pairs (TOSCA cat) the loss `‖C(w) − X‖²` drives the simplex weights onto
//!   one or two descriptors (the Laplacian term then shapes most of C); `ρ ‖w‖²` spreads them
//!   but changed the held-out error little in our runs.
//! * The spec's per-point confidence `‖Φ_R(x) Y‖² / ‖Φ_R(x)‖²` does not predict the per-point
//!   error on held-out pairs (`cargo xtask learning-report`, every ground-truth row, error of
//!   learned weights + subspace): Spearman −0.01 on TOSCA cat, −0.18 on gorilla/human. Scores
//!   built from the error spectrum (the Rayleigh quotient of `H` at the spectral delta, in full
//!   or in Y) are not consistently better (+0.21 / −0.18 for the one in Y, where > 0 is right),
//!   while the training errors at the same reference point do predict it (+0.51 / +0.40 raw):
//!   hence the measured confidence of [`confidence`], whose figures verify reports. The
//!   per-point error itself agrees between two held-out pairs only to +0.36 / +0.30, a ceiling
//!   for any score on R.
//! * Ground-truth maps from sparse correspondences are fitted by unweighted least squares on the
//!   corresponded vertices.

pub mod bank;
pub mod confidence;
mod error;
pub mod ground_truth;
pub mod matching;
pub mod model;
pub mod subspace;
pub mod train;
pub mod weighted;

pub use bank::{DescriptorRecipe, PreparedShape};
pub use confidence::{
    ConfidenceInfo, ConfidenceOptions, PointConfidence, TrainingObservation, training_confidence,
};
pub use error::{Error, Result};
pub use ground_truth::Correspondences;
pub use matching::{MatchInfo, MatchOptions, Refinement, match_with_model, reduced_point_map, refine};
pub use model::{LearnConfig, Model, learn};
pub use subspace::{StableSubspace, point_confidence, stable_subspace, training_residuals};
pub use train::{
    Optimizer, TrainConfig, TrainInfo, TrainProgress, project_simplex, surrogate_minimiser, train,
};
pub use weighted::{LossEvaluation, PairProblem, WeightedConfig, loss_and_gradient, weighted_fmap};
