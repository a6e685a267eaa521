//! The optimal-field iteration of spec part 1 §6.5: Gauss–Newton on
//! `E(v) = ‖C_n exp(Σ_m v_m G_m) − C*‖²_F + α σ_n Σ_m ω_m v_m²`, with every step accepted on
//! the true advected map.
//!
//! The flow lives on the target N and moves the image points (§6.3): for a map `T_n` with
//! `C_n = Φ_Mᵀ A_M Π_{T_n} Φ_N`, the flow ψ of `V = Σ v_m B_m` gives
//! `C_{ψ∘T_n} ≈ C_n exp(Σ v_m G_m)` (exact up to basis truncation).
//!
//! One iteration:
//! 1. `P_m = C_n G_m`, `H = [⟨P_m, P_l⟩]`, `g = [⟨P_m, C* − C_n⟩]`, `σ_n = tr(H)/M` (so α is
//!    relative to the data term's curvature and scale-free);
//! 2. the linear model (`exp X ≈ I + X`) gives `(H + α σ_n Ω) v = g`; the exponential model
//!    ([`StepModel::Exponential`]) continues with Gauss–Newton steps on the exact
//!    `‖C_n exp(X(v)) − C*‖²` using the Fréchet derivatives `C_n L(X, G_m)` as Jacobian;
//! 3. the image points are advected exactly along `V = Σ v_m B_m` for time τ = 1, ½, ¼, …
//!    (at most `max_halvings` halvings) until the true energy `‖C_{ψ∘T_n} − C*‖²` decreases.
//!
//! **Flip guard** ([`FlipGuard`], with the source connectivity: [`optimize_flow_guarded`]). The
//! image triangles `(T(x_i), T(x_j), T(x_k))` of a map flowed by exact advection invert where
//! the flow moves neighbouring images relative to each other by about a triangle's size; their
//! number grows with the advection time (on TOSCA hires cat1, a divergence-free perturbation
//! of the identity flips 44, 125, 351, 732 triangles at τ = 0.05, 0.25, 1, 2; the map itself
//! 21), and neither the advection rules nor the step size are the cause (see the crate docs).
//! The guard makes the step control see it: a trial step is accepted only if, besides lowering
//! the energy, it does not increase the number of flipped image triangles ([`FlipGuard::Count`],
//! the default) or flips no triangle that was not flipped ([`FlipGuard::Faces`]); otherwise τ is
//! halved (a shorter advection moves the images less). The price is a stop with
//! [`StopReason::NoDecrease`] when no halving passes.
//!
//! Stopping rules: the relative decrease of an accepted step is below `rel_tol`
//! ([`StopReason::Converged`]), no step size decreases the energy ([`StopReason::NoDecrease`]),
//! or `max_iterations` ([`StopReason::MaxIterations`]).

use crate::advect::{AdvectConfig, AdvectInfo, advect_map};
use crate::basis::FieldBasis;
use crate::error::{Error, Result, size2};
use crate::expm::{expm, expm_frechet_many};
use crate::mesh::{FlowMesh, SurfaceMap};
use crate::quality::{FaceOrientation, face_orientations};
use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, MatRef, Par, Side};
use opsurf_fmap::{FunctionalMap, ShapeBasis};
use std::time::Instant;

/// How the step is computed from the reduced model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum StepModel {
    /// One regularised least-squares solve of the linearisation `exp X ≈ I + X` (spec §6.5).
    Linear,
    /// The linear step followed by `inner` Gauss–Newton steps on the exact reduced model
    /// `‖C_n exp(X(v)) − C*‖²` (Fréchet derivatives of exp as Jacobian).
    Exponential {
        /// Number of inner Gauss–Newton steps.
        inner: usize,
    },
}

/// Options of [`optimize_flow`].
#[derive(Clone, Debug, PartialEq)]
pub struct FlowConfig {
    /// Largest number of outer iterations (default 30).
    pub max_iterations: usize,
    /// Stop when an accepted step decreases the energy by less than this fraction (default 1e-4).
    pub rel_tol: f64,
    /// Relative regularisation weight α (default 1e-3); the penalty is `α σ_n Σ ω_m v_m²`.
    pub alpha: f64,
    /// Largest number of step halvings per iteration (default 5).
    pub max_halvings: usize,
    /// The reduced model (default [`StepModel::Linear`]).
    pub model: StepModel,
    /// Advection options.
    pub advect: AdvectConfig,
    /// Orientation control of the trial steps (default [`FlipGuard::Count`]); applied by
    /// [`optimize_flow_guarded`] (which knows the source faces), ignored by [`optimize_flow`].
    pub flip_guard: FlipGuard,
}

/// Orientation control of a trial step (module docs): which steps the flip test of
/// [`crate::map_quality`] lets through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum FlipGuard {
    /// Any step that lowers the energy.
    Off,
    /// Steps that do not increase the number of flipped image triangles (default).
    #[default]
    Count,
    /// Steps that flip no image triangle that was not flipped before (the set of flipped
    /// triangles can only shrink).
    Faces,
}

impl Default for FlowConfig {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            rel_tol: 1e-4,
            alpha: 1e-3,
            max_halvings: 5,
            model: StepModel::Linear,
            advect: AdvectConfig::default(),
            flip_guard: FlipGuard::Count,
        }
    }
}

/// Why the iteration stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum StopReason {
    /// The relative decrease fell below `rel_tol`.
    Converged,
    /// No step size decreased the true energy (within the flip guard, when active).
    NoDecrease,
    /// `max_iterations` were done.
    MaxIterations,
}

/// One accepted (or final rejected) outer iteration.
#[derive(Clone, Debug, PartialEq)]
pub struct FlowIteration {
    /// The energy `‖C_n − C*‖²` before the step.
    pub energy_before: f64,
    /// The true energy after the step (equal to `energy_before` when rejected).
    pub energy: f64,
    /// The energy the reduced model predicted for τ = 1.
    pub predicted: f64,
    /// The step size τ used (0 when rejected).
    pub tau: f64,
    /// Number of halvings.
    pub halvings: usize,
    /// `‖v‖₂` of the field coefficients.
    pub field_norm: f64,
    /// Whether the step was accepted.
    pub accepted: bool,
    /// The advection of the accepted step (default when rejected).
    pub advection: AdvectInfo,
    /// Flipped image triangles after the iteration (`None` without the source faces).
    pub flipped: Option<usize>,
    /// Trial steps that lowered the energy but were refused by the flip guard.
    pub refused_by_guard: usize,
    /// Wall time of the iteration in seconds.
    pub seconds: f64,
}

/// What [`optimize_flow`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct FlowInfo {
    /// The energy of the initial map.
    pub initial_energy: f64,
    /// The energy of the returned map.
    pub final_energy: f64,
    /// Every iteration, in order.
    pub iterations: Vec<FlowIteration>,
    /// Flipped image triangles of the initial map (`None` without the source faces).
    pub initial_flipped: Option<usize>,
    /// Why it stopped.
    pub stop: StopReason,
}

/// The pull-back functional map of a continuous map, `C_T = Φ_Mᵀ A_M Π_T Φ_N` (k_M × k_N):
/// fmap's `C_12` with shape 1 = the target N and shape 2 = the source M.
///
/// # Errors
/// [`Error::SizeMismatch`] when the map has not one point per source vertex or the target basis
/// does not match the mesh, [`Error::BasisTooSmall`] when `k_M` / `k_N` exceed the bases.
pub fn surface_map_fmap(
    map: &SurfaceMap,
    target: &FlowMesh,
    source_basis: &ShapeBasis<'_>,
    target_basis: &ShapeBasis<'_>,
    k_M: usize,
    k_N: usize,
) -> Result<FunctionalMap> {
    let APhi = mass_phi(source_basis, k_M)?;
    let C = fmap_with(map, target, APhi.as_ref(), target_basis.Phi(), k_N)?;
    Ok(FunctionalMap::new(C)?)
}

/// `A_M Φ_M[:, :k_M]` (n_M × k_M).
pub(crate) fn mass_phi(source: &ShapeBasis<'_>, k_M: usize) -> Result<Mat<f64>> {
    if k_M == 0 || k_M > source.k() {
        return Err(Error::BasisTooSmall { what: "source basis", needed: k_M.max(1), available: source.k() });
    }
    let Phi = source.Phi().subcols(0, k_M);
    let mut out = Mat::<f64>::zeros(Phi.nrows(), k_M);
    faer::sparse::linalg::matmul::sparse_dense_matmul(
        out.as_mut(),
        Accum::Replace,
        source.A(),
        Phi,
        1.0,
        faer::get_global_parallelism(),
    );
    Ok(out)
}

fn fmap_with(
    map: &SurfaceMap,
    target: &FlowMesh,
    APhi_M: MatRef<'_, f64>,
    Phi_N: MatRef<'_, f64>,
    k_N: usize,
) -> Result<Mat<f64>> {
    if map.len() != APhi_M.nrows() {
        return Err(Error::SizeMismatch {
            operation: "functional map of a surface map",
            left: "map points",
            left_size: map.len().to_string(),
            right: "source vertices",
            right_size: APhi_M.nrows().to_string(),
        });
    }
    if Phi_N.nrows() != target.n_vertices() {
        return Err(Error::SizeMismatch {
            operation: "functional map of a surface map",
            left: "target basis",
            left_size: size2(Phi_N.nrows(), Phi_N.ncols()),
            right: "target vertices",
            right_size: target.n_vertices().to_string(),
        });
    }
    if k_N == 0 || k_N > Phi_N.ncols() {
        return Err(Error::BasisTooSmall {
            what: "target basis",
            needed: k_N.max(1),
            available: Phi_N.ncols(),
        });
    }
    let pts = map.points();
    let X = Mat::from_fn(pts.len(), k_N, |y, j| {
        let p = &pts[y];
        let f = target.faces[p.face as usize];
        p.bary[0] * Phi_N[(f[0] as usize, j)]
            + p.bary[1] * Phi_N[(f[1] as usize, j)]
            + p.bary[2] * Phi_N[(f[2] as usize, j)]
    });
    let mut C = Mat::<f64>::zeros(APhi_M.ncols(), k_N);
    faer::linalg::matmul::matmul(C.as_mut(), Accum::Replace, APhi_M.transpose(), X.as_ref(), 1.0, par());
    Ok(C)
}

fn par() -> Par {
    faer::get_global_parallelism()
}

fn sq_dist(A: MatRef<'_, f64>, B: MatRef<'_, f64>) -> f64 {
    let d = A - B;
    let n = d.norm_l2();
    n * n
}

fn mul(A: MatRef<'_, f64>, B: MatRef<'_, f64>) -> Mat<f64> {
    let mut C = Mat::<f64>::zeros(A.nrows(), B.ncols());
    faer::linalg::matmul::matmul(C.as_mut(), Accum::Replace, A, B, 1.0, Par::Seq);
    C
}

/// Solves `(H + D) v = g` for SPD H + D (Cholesky; LU if Cholesky fails).
fn solve_spd(H: &Mat<f64>, g: &[f64]) -> Vec<f64> {
    let rhs = Mat::from_fn(g.len(), 1, |i, _| g[i]);
    let x = match H.llt(Side::Lower) {
        Ok(llt) => llt.solve(&rhs),
        Err(_) => H.partial_piv_lu().solve(&rhs),
    };
    (0..g.len()).map(|i| x[(i, 0)]).collect()
}

/// The data of one Gauss–Newton solve.
struct Step {
    v: Vec<f64>,
    predicted: f64,
}

/// Computes the reduced-model step at `C_n`.
fn gauss_newton_step(
    fields: &FieldBasis,
    C_n: MatRef<'_, f64>,
    C_star: MatRef<'_, f64>,
    alpha: f64,
    model: StepModel,
) -> Result<Step> {
    let M = fields.len();
    let (kM, kN) = C_n.shape();
    // Design matrix, one column vec(C_n G_m) per field.
    let P: Vec<Mat<f64>> = (0..M).map(|m| mul(C_n, fields.G(m))).collect();
    let R = C_star - C_n;
    let (H, g) = normal_equations(&P, R.as_ref());
    let sigma = (0..M).map(|m| H[(m, m)]).sum::<f64>() / M as f64;
    let reg: Vec<f64> = fields.weights().iter().map(|w| alpha * sigma.max(f64::MIN_POSITIVE) * w).collect();
    let mut A = H.clone();
    for m in 0..M {
        A[(m, m)] += reg[m];
    }
    let mut v = solve_spd(&A, &g);
    let model_energy = |v: &[f64]| -> Result<f64> {
        let X = fields.operator(v)?;
        let E = expm(X.as_ref())?;
        let pen: f64 = v.iter().zip(&reg).map(|(x, r)| r * x * x).sum();
        Ok(sq_dist(mul(C_n, E.as_ref()).as_ref(), C_star) + pen)
    };
    let mut predicted = model_energy(&v)?;
    if let StepModel::Exponential { inner } = model {
        let Gs: Vec<MatRef<'_, f64>> = (0..M).map(|m| fields.G(m)).collect();
        for _ in 0..inner {
            let X = fields.operator(&v)?;
            let eX = expm(X.as_ref())?;
            let L = expm_frechet_many(X.as_ref(), &Gs)?;
            let J: Vec<Mat<f64>> = L.iter().map(|Lm| mul(C_n, Lm.as_ref())).collect();
            let r = C_star - mul(C_n, eX.as_ref());
            let (H, mut g) = normal_equations(&J, r.as_ref());
            let mut A = H;
            for m in 0..M {
                A[(m, m)] += reg[m];
                g[m] -= reg[m] * v[m];
            }
            let delta = solve_spd(&A, &g);
            let trial: Vec<f64> = v.iter().zip(&delta).map(|(a, d)| a + d).collect();
            let e = model_energy(&trial)?;
            if e < predicted {
                v = trial;
                predicted = e;
            } else {
                break;
            }
        }
    }
    debug_assert_eq!((kM, kN), C_star.shape());
    Ok(Step { v, predicted })
}

/// `H = [⟨P_m, P_l⟩]`, `g = [⟨P_m, R⟩]`.
fn normal_equations(P: &[Mat<f64>], R: MatRef<'_, f64>) -> (Mat<f64>, Vec<f64>) {
    let M = P.len();
    let (r, c) = R.shape();
    let flat = Mat::from_fn(r * c, M, |i, m| P[m][(i % r, i / r)]);
    let mut H = Mat::<f64>::zeros(M, M);
    faer::linalg::matmul::matmul(H.as_mut(), Accum::Replace, flat.transpose(), flat.as_ref(), 1.0, par());
    let rv = Mat::from_fn(r * c, 1, |i, _| R[(i % r, i / r)]);
    let mut g = Mat::<f64>::zeros(M, 1);
    faer::linalg::matmul::matmul(g.as_mut(), Accum::Replace, flat.transpose(), rv.as_ref(), 1.0, par());
    (H, (0..M).map(|m| g[(m, 0)]).collect())
}

/// Optimises a flow on the target N so that the pull-back of `ψ ∘ T0` approaches `C*`.
///
/// * `target`, `fields`, `target_basis`: the target mesh N, its field basis (reduced operators
///   of size `k_N = fields.k()`) and its eigenbasis;
/// * `source_basis`: the source M's eigenbasis and mass;
/// * `C_star`: the target functional map, `k_M × k_N` (fmap's `C_12` with shape 1 = N);
/// * `init`: the initial continuous map `T0: M → N`, one point per source vertex.
///
/// Returns the final map and the per-iteration energies.
///
/// # Errors
/// [`Error::SizeMismatch`] for inconsistent sizes, [`Error::InvalidParameter`] for a negative
/// or non-finite α or tolerance, and the errors of advection and the exponential.
pub fn optimize_flow(
    target: &FlowMesh,
    fields: &FieldBasis,
    source_basis: &ShapeBasis<'_>,
    target_basis: &ShapeBasis<'_>,
    C_star: &FunctionalMap,
    init: &SurfaceMap,
    config: &FlowConfig,
) -> Result<(SurfaceMap, FlowInfo)> {
    optimize_flow_with_progress(
        target,
        fields,
        source_basis,
        target_basis,
        C_star,
        init,
        None,
        config,
        &mut |_| {},
    )
}

/// [`optimize_flow`] with the flip guard ([`FlowConfig::flip_guard`]): `source_faces` are the
/// faces of the source M (indices into the map's points), whose image triangles are tested.
///
/// # Errors
/// As [`optimize_flow`]; [`Error::SizeMismatch`] when a face refers to a vertex the map lacks.
#[allow(clippy::too_many_arguments)]
pub fn optimize_flow_guarded(
    target: &FlowMesh,
    fields: &FieldBasis,
    source_basis: &ShapeBasis<'_>,
    target_basis: &ShapeBasis<'_>,
    C_star: &FunctionalMap,
    init: &SurfaceMap,
    source_faces: &[[u32; 3]],
    config: &FlowConfig,
) -> Result<(SurfaceMap, FlowInfo)> {
    optimize_flow_with_progress(
        target,
        fields,
        source_basis,
        target_basis,
        C_star,
        init,
        Some(source_faces),
        config,
        &mut |_| {},
    )
}

/// [`optimize_flow`] (`source_faces = None`) or [`optimize_flow_guarded`] (`Some`) calling
/// `progress` after every iteration.
///
/// # Errors
/// As [`optimize_flow_guarded`].
#[allow(clippy::too_many_arguments)]
pub fn optimize_flow_with_progress(
    target: &FlowMesh,
    fields: &FieldBasis,
    source_basis: &ShapeBasis<'_>,
    target_basis: &ShapeBasis<'_>,
    C_star: &FunctionalMap,
    init: &SurfaceMap,
    source_faces: Option<&[[u32; 3]]>,
    config: &FlowConfig,
    progress: &mut dyn FnMut(&FlowIteration),
) -> Result<(SurfaceMap, FlowInfo)> {
    for (name, value) in [("alpha", config.alpha), ("rel_tol", config.rel_tol)] {
        if !(value >= 0.0 && value.is_finite()) {
            return Err(Error::InvalidParameter { name, value, expected: "finite and ≥ 0" });
        }
    }
    let k_N = fields.k();
    if C_star.k1() != k_N {
        return Err(Error::SizeMismatch {
            operation: "optimize_flow",
            left: "C_star",
            left_size: size2(C_star.k2(), C_star.k1()),
            right: "field operators",
            right_size: size2(k_N, k_N),
        });
    }
    if target_basis.n_vertices() != target.n_vertices() {
        return Err(Error::SizeMismatch {
            operation: "optimize_flow",
            left: "target basis",
            left_size: target_basis.n_vertices().to_string(),
            right: "target mesh",
            right_size: target.n_vertices().to_string(),
        });
    }
    let APhi = mass_phi(source_basis, C_star.k2())?;
    let Cs = C_star.C_12();
    let eval = |map: &SurfaceMap| -> Result<(Mat<f64>, f64)> {
        let C = fmap_with(map, target, APhi.as_ref(), target_basis.Phi(), k_N)?;
        let e = sq_dist(C.as_ref(), Cs);
        Ok((C, e))
    };
    let guard = match source_faces {
        Some(faces) if config.flip_guard != FlipGuard::Off => Some(faces),
        _ => None,
    };
    let flipped_of = |map: &SurfaceMap| -> Result<Option<Vec<bool>>> {
        source_faces
            .map(|faces| {
                face_orientations(faces, target, map)
                    .map(|o| o.into_iter().map(|x| x == FaceOrientation::Flipped).collect())
            })
            .transpose()
    };
    let mut map = init.clone();
    let (mut C_n, mut energy) = eval(&map)?;
    let mut flipped = flipped_of(&map)?;
    let count = |f: &Option<Vec<bool>>| f.as_ref().map(|f| f.iter().filter(|&&x| x).count());
    let initial_flipped = count(&flipped);
    let initial_energy = energy;
    let mut iterations = Vec::new();
    let mut stop = StopReason::MaxIterations;
    for _ in 0..config.max_iterations {
        let start = Instant::now();
        let step = gauss_newton_step(fields, C_n.as_ref(), Cs, config.alpha, config.model)?;
        let field = fields.field(target, &step.v)?;
        let field_norm = step.v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let mut tau = 1.0;
        let mut accepted = None;
        let mut refused_by_guard = 0;
        for halvings in 0..=config.max_halvings {
            let (moved, info) = advect_map(target, &field, &map, tau, &config.advect)?;
            let (C_new, e_new) = eval(&moved)?;
            if e_new < energy {
                let f_new = flipped_of(&moved)?;
                let allowed = match (guard, &flipped, &f_new) {
                    (Some(_), Some(old), Some(new)) => match config.flip_guard {
                        FlipGuard::Count => count(&f_new) <= count(&flipped),
                        FlipGuard::Faces => old.iter().zip(new).all(|(&o, &n)| o || !n),
                        FlipGuard::Off => true,
                    },
                    _ => true,
                };
                if allowed {
                    accepted = Some((moved, info, C_new, e_new, halvings, f_new));
                    break;
                }
                refused_by_guard += 1;
            }
            tau *= 0.5;
        }
        match accepted {
            Some((moved, info, C_new, e_new, halvings, f_new)) => {
                let it = FlowIteration {
                    energy_before: energy,
                    energy: e_new,
                    predicted: step.predicted,
                    tau: 0.5f64.powi(halvings as i32),
                    halvings,
                    field_norm,
                    accepted: true,
                    advection: info,
                    flipped: count(&f_new),
                    refused_by_guard,
                    seconds: start.elapsed().as_secs_f64(),
                };
                progress(&it);
                iterations.push(it);
                let rel = (energy - e_new) / energy.max(f64::MIN_POSITIVE);
                map = moved;
                C_n = C_new;
                energy = e_new;
                flipped = f_new;
                if rel < config.rel_tol {
                    stop = StopReason::Converged;
                    break;
                }
            }
            None => {
                let it = FlowIteration {
                    energy_before: energy,
                    energy,
                    predicted: step.predicted,
                    tau: 0.0,
                    halvings: config.max_halvings,
                    field_norm,
                    accepted: false,
                    advection: AdvectInfo::default(),
                    flipped: count(&flipped),
                    refused_by_guard,
                    seconds: start.elapsed().as_secs_f64(),
                };
                progress(&it);
                iterations.push(it);
                stop = StopReason::NoDecrease;
                break;
            }
        }
    }
    Ok((map, FlowInfo { initial_energy, final_energy: energy, iterations, initial_flipped, stop }))
}

/// Deterministic pseudo-random field coefficients with a smooth spectrum:
/// `v_m = amplitude · u_m / √ω_m` with `u_m` uniform in [−1, 1] (splitmix64 from `seed`), so
/// high-frequency fields get small weights. For experiments (perturbing maps by a random
/// smooth flow) and tests.
#[must_use]
pub fn smooth_random_coefficients(fields: &FieldBasis, amplitude: f64, seed: u64) -> Vec<f64> {
    let mut state = seed;
    fields
        .weights()
        .iter()
        .map(|&w| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            let u = (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
            amplitude * u / w.max(1e-12).sqrt()
        })
        .collect()
}
