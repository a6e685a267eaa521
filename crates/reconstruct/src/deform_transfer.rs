//! Full-field recovery from a *truncated* operator (matrix-free CG) and stepped deformation
//! transfer (spec part 2 §4.5–4.6), re-exported by [`crate::deform`].
//!
//! Truncated recovery: `min_u ‖Φᵀ Δ_u Φ − D*‖_F² + μ uᵀ(W ⊗ I₃)u` over all 3n coordinates of u,
//! by conjugate gradients on the normal equations. With `L` the linear map `u ↦ values(Δ_u)`
//! on the sparsity pattern P of W: `L_k u = Φᵀ Δ(L u) Φ` and `L_kᵀ R = Lᵀ values_P(Φ R Φᵀ)`, so one
//! iteration costs O(nnz(L) + nnz(P)·k + n k²) and no dense 3n × 3n matrix is formed.

use crate::deform::{Conjugation, conjugate};
use crate::error::{Error, Result};
use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Col, Mat, MatRef};

/// Options of [`recover_truncated`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruncatedOptions {
    /// Smoothness weight μ on `uᵀ(W ⊗ I₃)u`, relative to the operator scale (default 1e-6).
    pub mu_smooth: f64,
    /// Maximum CG iterations (default 500).
    pub max_iterations: usize,
    /// Relative residual tolerance of the normal equations (default 1e-10).
    pub tol: f64,
}

impl Default for TruncatedOptions {
    fn default() -> Self {
        TruncatedOptions { mu_smooth: 1e-6, max_iterations: 500, tol: 1e-10 }
    }
}

/// Facts about a truncated recovery.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct TruncatedInfo {
    /// CG iterations performed.
    pub iterations: usize,
    /// Whether the CG tolerance was reached.
    pub converged: bool,
    /// `‖Φᵀ Δ_u Φ − D*‖_F / ‖D*‖_F`.
    pub relative_residual: f64,
}

/// Applies `u ↦ Φᵀ Δ_u Φ` and its adjoint.
struct TruncatedMap<'a> {
    L: SparseColMatRef<'a, usize, f64>,
    pattern: SymbolicSparseColMatRef<'a, usize>,
    Phi: MatRef<'a, f64>,
}

impl TruncatedMap<'_> {
    fn forward(&self, u: &Col<f64>) -> Mat<f64> {
        let vals = self.L * u;
        let D =
            SparseColMat::new(self.pattern.to_owned().expect("pattern copy"), vals.iter().copied().collect());
        let DPhi = D.as_ref() * self.Phi;
        self.Phi.transpose() * &DPhi
    }

    fn adjoint(&self, R: &Mat<f64>) -> Col<f64> {
        let PR = self.Phi * R;
        let n = self.pattern.ncols();
        let k = self.Phi.ncols();
        let mut vals = Vec::with_capacity(self.pattern.row_idx().len());
        for j in 0..n {
            for i in self.pattern.row_idx_of_col(j) {
                vals.push((0..k).map(|p| PR[(i, p)] * self.Phi[(j, p)]).sum::<f64>());
            }
        }
        self.L.transpose() * Col::from_fn(vals.len(), |r| vals[r])
    }
}

fn smooth_apply(W: Option<SparseColMatRef<'_, usize, f64>>, w: f64, u: &Col<f64>) -> Col<f64> {
    let p = u.nrows();
    let mut out = Col::zeros(p);
    if let (Some(W), true) = (W, w > 0.0) {
        for j in 0..W.ncols() {
            for (i, v) in W.row_idx_of_col(j).zip(W.val_of_col(j)) {
                for d in 0..3 {
                    out[3 * i + d] += w * v * u[3 * j + d];
                }
            }
        }
    }
    out
}

/// Recovers the full field U (n × 3) whose truncated operator `Φᵀ Δ_U Φ` best fits `D_target`
/// (k × k), with `L` = `Deformable::linear_map()` (nnz × 3n), `pattern` the sparsity of the
/// operators (that of W), `Phi` the n × k function basis and `W` the stiffness for the
/// smoothness term. CG starts from 0, so unseen directions (rigid motions, fields invisible to
/// the k functions) stay at their minimum-norm value 0 up to the smoothness term.
///
/// # Errors
/// [`Error::DimensionMismatch`] for inconsistent sizes, [`Error::NonFinite`] for NaN in
/// `D_target`, [`Error::InvalidParameter`] for bad options.
pub fn recover_truncated(
    L: SparseColMatRef<'_, usize, f64>,
    pattern: SymbolicSparseColMatRef<'_, usize>,
    Phi: MatRef<'_, f64>,
    D_target: MatRef<'_, f64>,
    W: Option<SparseColMatRef<'_, usize, f64>>,
    options: &TruncatedOptions,
) -> Result<(Vec<[f64; 3]>, TruncatedInfo)> {
    let n = pattern.ncols();
    if L.ncols() != 3 * n || L.nrows() != pattern.row_idx().len() {
        return Err(Error::DimensionMismatch {
            what: "linear map columns (3n)",
            expected: 3 * n,
            got: L.ncols(),
        });
    }
    if Phi.nrows() != n {
        return Err(Error::DimensionMismatch { what: "basis rows", expected: n, got: Phi.nrows() });
    }
    let k = Phi.ncols();
    if D_target.nrows() != k || D_target.ncols() != k {
        return Err(Error::DimensionMismatch {
            what: "target operator size (k)",
            expected: k,
            got: D_target.nrows(),
        });
    }
    for j in 0..k {
        for i in 0..k {
            if !D_target[(i, j)].is_finite() {
                return Err(Error::NonFinite {
                    what: "target operator",
                    index: i * k + j,
                    value: D_target[(i, j)],
                });
            }
        }
    }
    if !(options.mu_smooth.is_finite() && options.mu_smooth >= 0.0) {
        return Err(Error::InvalidParameter {
            name: "mu_smooth",
            value: options.mu_smooth,
            reason: "must be finite and non-negative",
        });
    }
    let map = TruncatedMap { L, pattern, Phi };
    let b = map.adjoint(&D_target.to_owned());
    // Scale of the smoothness term: ‖L_kᵀ L_k‖ estimated by a few power iterations vs ‖W‖.
    let mut v = Col::from_fn(3 * n, |i| 1.0 + (i % 7) as f64 * 0.1);
    let mut lam = 0.0;
    for _ in 0..8 {
        let nv = v.norm_l2();
        v = Col::from_fn(3 * n, |i| v[i] / nv);
        let Av = map.adjoint(&map.forward(&v));
        lam = Av.norm_l2();
        v = Av;
    }
    let w_scale = match W {
        Some(W) => {
            let mut m = 0.0f64;
            for j in 0..W.ncols() {
                for (i, x) in W.row_idx_of_col(j).zip(W.val_of_col(j)) {
                    if i == j {
                        m = m.max(*x);
                    }
                }
            }
            m
        }
        None => 1.0,
    };
    let w = options.mu_smooth * lam / w_scale.max(f64::MIN_POSITIVE);
    let apply = |x: &Col<f64>| -> Col<f64> { map.adjoint(&map.forward(x)) + smooth_apply(W, w, x) };
    let mut x = Col::<f64>::zeros(3 * n);
    let mut r = b.clone();
    let mut p = r.clone();
    let mut rr = r.squared_norm_l2();
    let b_norm = b.norm_l2().max(f64::MIN_POSITIVE);
    let (mut iterations, mut converged) = (0, rr.sqrt() <= options.tol * b_norm);
    while !converged && iterations < options.max_iterations {
        iterations += 1;
        let Ap = apply(&p);
        let pAp = p.transpose() * &Ap;
        if !(pAp > 0.0) {
            break;
        }
        let a = rr / pAp;
        x += faer::Scale(a) * &p;
        r -= faer::Scale(a) * &Ap;
        let rr_new = r.squared_norm_l2();
        converged = rr_new.sqrt() <= options.tol * b_norm;
        p = &r + faer::Scale(rr_new / rr) * &p;
        rr = rr_new;
    }
    let R = map.forward(&x) - D_target;
    let dn = D_target.norm_l2();
    let relative_residual = if dn > 0.0 { R.norm_l2() / dn } else { R.norm_l2() };
    let U = (0..n).map(|v| [x[3 * v], x[3 * v + 1], x[3 * v + 2]]).collect();
    Ok((U, TruncatedInfo { iterations, converged, relative_residual }))
}

/// Options of [`transfer`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransferOptions {
    /// Number of time steps T the source motion is split into (default 8).
    pub steps: usize,
    /// How operators are carried by the map (default: the polar factor of C).
    pub conjugation: Conjugation,
}

impl Default for TransferOptions {
    fn default() -> Self {
        TransferOptions { steps: 8, conjugation: Conjugation::Polar }
    }
}

/// One time step of a transfer.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct TransferStep {
    /// `‖D_M‖_F` of the source step operator.
    pub source_norm: f64,
    /// Relative residual of the target recovery in this step.
    pub relative_residual: f64,
    /// RMS of the recovered target step displacement.
    pub step_rms: f64,
}

/// Stepped deformation transfer (spec §4.6): for s = 0..T, the source step operator
/// `D_M^s = source(s)` (k_M × k_M, e.g. `Φ_Mᵀ Δ_{U/T}(X_{s+½}) Φ_M`) is carried to the target
/// ([`conjugate`], by default `Q D_M^s Qᵀ`), the target step `U_N^s = recover(Y_s, D_N^s)`
/// is recovered at the current target geometry `Y_s`, and `Y_{s+1} = Y_s + U_N^s`. Returns the final target positions.
///
/// `on_step` is called after every step (progress reporting).
///
/// # Errors
/// [`Error::InvalidParameter`] for zero steps, and whatever the closures or [`conjugate`]
/// return (converted into E).
pub fn transfer<E, S, R, P>(
    Y0: &[[f64; 3]],
    C: MatRef<'_, f64>,
    mut source: S,
    mut recover: R,
    mut on_step: P,
    options: &TransferOptions,
) -> std::result::Result<(Vec<[f64; 3]>, Vec<TransferStep>), E>
where
    E: From<Error>,
    S: FnMut(usize) -> std::result::Result<Mat<f64>, E>,
    R: FnMut(&[[f64; 3]], MatRef<'_, f64>) -> std::result::Result<(Vec<[f64; 3]>, f64), E>,
    P: FnMut(usize, &TransferStep),
{
    if options.steps == 0 {
        return Err(Error::InvalidParameter {
            name: "steps",
            value: 0.0,
            reason: "at least one step is needed",
        }
        .into());
    }
    let mut Y = Y0.to_vec();
    let mut log = Vec::with_capacity(options.steps);
    for s in 0..options.steps {
        let D_M = source(s)?;
        let D_N = conjugate(D_M.as_ref(), C, options.conjugation)?;
        let (U, relative_residual) = recover(&Y, D_N.as_ref())?;
        if U.len() != Y.len() {
            return Err(Error::DimensionMismatch {
                what: "recovered field rows",
                expected: Y.len(),
                got: U.len(),
            }
            .into());
        }
        let mut sq = 0.0;
        for (y, u) in Y.iter_mut().zip(&U) {
            for d in 0..3 {
                y[d] += u[d];
                sq += u[d] * u[d];
            }
        }
        let step = TransferStep {
            source_norm: D_M.norm_l2(),
            relative_residual,
            step_rms: (sq / Y.len().max(1) as f64).sqrt(),
        };
        on_step(s, &step);
        log.push(step);
    }
    Ok((Y, log))
}

/// How [`transfer_pose`] recovers each target step from its transported operator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TargetRecovery {
    /// `U = Ψ_q α` per coordinate in the first q functions of the target basis (thesis 8.6.2,
    /// spec §4.4): the 3q basis operators `B_ic = Φ_Nᵀ Δ_{ψ_i e_c} Φ_N` are built at the current
    /// target geometry and α solves the 3q × 3q Gram system of [`crate::deform::recover_reduced`]
    /// (`options`; its smoothness weights are the Rayleigh quotients `ψ_iᵀ W ψ_i / ψ_qᵀ W ψ_q` at
    /// the current geometry). The default.
    Reduced {
        /// Field basis size q (≤ the columns of Φ_N).
        q: usize,
        /// Regularisation of the Gram solve.
        options: crate::deform::ReducedOptions,
    },
    /// The full 3n field by matrix-free CG ([`recover_truncated`]). Under-determined
    /// (k(k+1)/2 equations for 3n unknowns): the components the truncated operator does not
    /// see are set by the smoothness term alone, which on real meshes leaves vertex-scale noise
    /// (kept for comparison and for small meshes).
    Field(TruncatedOptions),
}

impl Default for TargetRecovery {
    fn default() -> Self {
        TargetRecovery::Reduced {
            q: 60,
            options: crate::deform::ReducedOptions { mu_l2: 1e-2, mu_smooth: 0.0, rank_tol: 1e-10 },
        }
    }
}

/// Options of [`transfer_pose`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseTransferOptions {
    /// How the finite source motion is linearised (default: one linear transfer at the rest
    /// geometries, [`Integration::Linear`]).
    pub integration: Integration,
    /// How operators are carried by the map (default: the polar factor, [`Conjugation::Polar`]).
    pub conjugation: Conjugation,
    /// How each target step is recovered (default: reduced basis, q = 60, μ_1 = 10⁻²).
    pub recovery: TargetRecovery,
}

impl Default for PoseTransferOptions {
    fn default() -> Self {
        PoseTransferOptions {
            integration: Integration::Linear,
            conjugation: Conjugation::Polar,
            recovery: TargetRecovery::default(),
        }
    }
}

/// How [`transfer_pose`] linearises a finite source motion `U = X' − X`.
///
/// Measured on the Sumner cat → lion (9 poses, k = 100, reduced recovery q = 60; vertex RMS
/// after Procrustes / √area, as a ratio to leaving the lion at rest; `cargo xtask
/// deform-checks`): through the map induced by `lion2cat`, `Linear` gives a mean ratio of 0.57
/// and beats the rest pose on all 9 poses; `Stepped { steps: 8 }` gives 1.41 and loses on 5.
/// The intermediate shapes `X + tU` of a limb that swings are shrunk and their nearly collapsed
/// triangles dominate the step operators, and each step's recovery error accumulates: even a
/// lion pose transferred to itself through the identity comes out worse than the rest pose on
/// poses 04 and 09 when stepped (0.53, 0.26 against 0.22, 0.20; before the rigid alignment was
/// added), while one linear step gives 0.15 and 0.09.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Integration {
    /// One step at the rest geometries (default): `D_M = Φ_Mᵀ Δ_U(X) Φ_M`, the operator of the
    /// whole displacement field on the undeformed source (the thesis' representation of a
    /// deformation field, linear in U), carried to the target and recovered on the undeformed
    /// target. Exact for infinitesimal motions; for finite ones, Δ_U encodes the symmetric
    /// part of the displacement gradient, whose finite rotations are not zero but are carried
    /// like any other strain, so corresponding motions still give corresponding operators.
    #[default]
    Linear,
    /// T steps of `U/T`: step s uses the source operator at the midpoint geometry
    /// `X + (s + ½)/T · U` and recovers the target step at the current target geometry
    /// (forward Euler in shape space, spec §4.5).
    Stepped {
        /// The number of steps T (at least 1).
        steps: usize,
    },
}

/// The result of [`transfer_pose`].
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct PoseTransfer {
    /// The transferred target positions (connectivity of the target rest shape).
    pub positions: Vec<[f64; 3]>,
    /// One report per time step.
    pub steps: Vec<TransferStep>,
    /// Extreme singular values of C (`σ_max / σ_min` is the amplification of
    /// [`Conjugation::PseudoInverse`]).
    pub map: crate::deform::MapConditioning,
}

/// The basis rescaled to be orthonormal for the mass of the unit-area copy of its mesh
/// (`Φ̃ᵀ (A / area) Φ̃ = I` in the mean): operators `Φ̃ᵀ Δ_U Φ̃` are then comparable between
/// shapes of different sizes (Δ_U is scale-invariant, `Φᵀ Δ Φ` scales like 1/area).
fn unit_area_basis(mesh: &opsurf_mesh_io::TriMesh, Phi: MatRef<'_, f64>) -> Mat<f64> {
    let A = opsurf_fem_operators::mass(mesh, opsurf_fem_operators::MassKind::Galerkin);
    let area: f64 = opsurf_fem_operators::face_areas(mesh).iter().sum();
    let APhi = A.as_ref() * Phi;
    let k = Phi.ncols().max(1);
    let gamma = (0..Phi.ncols())
        .map(|j| (0..Phi.nrows()).map(|i| Phi[(i, j)] * APhi[(i, j)]).sum::<f64>())
        .sum::<f64>()
        / k as f64;
    let s = if gamma > 0.0 && area > 0.0 { (area / gamma).sqrt() } else { 1.0 };
    Mat::from_fn(Phi.nrows(), Phi.ncols(), |i, j| s * Phi[(i, j)])
}

/// Deformation transfer of a pose (spec §4.6) without pointwise correspondence: the source
/// pose X' (same connectivity as the source rest shape X) is first rigidly aligned onto X
/// (Procrustes: a rigid motion of the whole pose carries no deformation), giving the motion
/// `U = X' − X`. With [`Integration::Linear`] (default) its operator at the rest geometry,
/// `D_M = Φ_Mᵀ Δ_U(X) Φ_M`, is carried to the target by `C = C_MN` (k_N × k_M, [`conjugate`])
/// and recovered on the target rest shape ([`TargetRecovery`]); with
/// [`Integration::Stepped`], U is split into T steps, step s has the source operator
/// `D_M^s = Φ_Mᵀ Δ_{U/T}(X_{s+½}) Φ_M` (the infinitesimal shape difference at the midpoint
/// geometry of the step, projected on the rest basis), and each target step is recovered on
/// the current target geometry. The result is in the target rest shape's frame. `Phi_M` (n_M × k_M) and `Phi_N` (n_N × k_N) are the rest bases C is
/// expressed in; both are rescaled internally to be orthonormal for the unit-area masses, so
/// that the operators of shapes of different sizes are compared at the same scale (C itself is
/// used as given; [`Conjugation::Polar`] and [`Conjugation::PseudoInverse`] do not depend on
/// its scale).
///
/// `on_step(s, report)` is called after every step.
///
/// # Errors
/// [`Error::DimensionMismatch`] when the source pose does not share the source connectivity or
/// a basis does not fit C or its mesh, or q exceeds the target basis;
/// [`Error::Deformation`] for a step geometry with a collapsed face; the errors of
/// [`conjugate`], [`crate::deform::recover_reduced`] and [`recover_truncated`].
#[allow(clippy::too_many_arguments, clippy::too_many_lines)]
pub fn transfer_pose(
    source_rest: &opsurf_mesh_io::TriMesh,
    source_pose: &opsurf_mesh_io::TriMesh,
    target_rest: &opsurf_mesh_io::TriMesh,
    Phi_M: MatRef<'_, f64>,
    Phi_N: MatRef<'_, f64>,
    C: MatRef<'_, f64>,
    options: &PoseTransferOptions,
    mut on_step: impl FnMut(usize, &TransferStep),
) -> Result<PoseTransfer> {
    use opsurf_shape_diff::deform::project;
    use opsurf_shape_diff::{BasisOperators, Deformable};
    if source_pose.faces() != source_rest.faces() {
        return Err(Error::DimensionMismatch {
            what: "source pose faces (the connectivity of the source rest shape)",
            expected: source_rest.n_faces(),
            got: source_pose.n_faces(),
        });
    }
    if Phi_M.nrows() != source_rest.n_vertices() || C.ncols() != Phi_M.ncols() {
        return Err(Error::DimensionMismatch {
            what: "source basis (n_M × k_M, k_M = columns of C)",
            expected: C.ncols(),
            got: Phi_M.ncols(),
        });
    }
    if Phi_N.nrows() != target_rest.n_vertices() || C.nrows() != Phi_N.ncols() {
        return Err(Error::DimensionMismatch {
            what: "target basis (n_N × k_N, k_N = rows of C)",
            expected: C.nrows(),
            got: Phi_N.ncols(),
        });
    }
    if let TargetRecovery::Reduced { q, .. } = options.recovery
        && (q == 0 || q > Phi_N.ncols())
    {
        return Err(Error::DimensionMismatch {
            what: "field basis size q (1 ..= columns of the target basis)",
            expected: Phi_N.ncols(),
            got: q,
        });
    }
    let map = crate::deform::map_conditioning(C)?;
    let Phi_M = unit_area_basis(source_rest, Phi_M);
    let Phi_N = unit_area_basis(target_rest, Phi_N);
    let X = source_rest.positions();
    let aligned = crate::procrustes(source_pose.positions(), X)?.aligned;
    let Xp = aligned.as_slice();
    // (steps, where in a step the source geometry is taken: 0 = its start, ½ = its midpoint).
    let (n_steps, at) = match options.integration {
        Integration::Linear => (1, 0.0),
        Integration::Stepped { steps } => (steps, 0.5),
    };
    let T = n_steps.max(1) as f64;
    let U_step: Vec<[f64; 3]> = X.iter().zip(Xp).map(|(a, b)| [0, 1, 2].map(|d| (b[d] - a[d]) / T)).collect();
    let (faces_M, faces_N) = (source_rest.faces(), target_rest.faces());
    let (Y, steps) = transfer::<Error, _, _, _>(
        target_rest.positions(),
        C,
        |s| {
            let t = (s as f64 + at) / T;
            let mid: Vec<[f64; 3]> =
                X.iter().zip(Xp).map(|(a, b)| [0, 1, 2].map(|d| a[d] + t * (b[d] - a[d]))).collect();
            let shape = Deformable::new(mid, faces_M.to_vec())?;
            Ok(project(&shape.infinitesimal(&U_step)?, Phi_M.as_ref())?)
        },
        |Y, D_N| {
            let shape = Deformable::new(Y.to_vec(), faces_N.to_vec())?;
            let W = shape.stiffness();
            match options.recovery {
                TargetRecovery::Field(ref opts) => {
                    let (U, info) = recover_truncated(
                        shape.linear_map().as_ref(),
                        W.symbolic(),
                        Phi_N.as_ref(),
                        D_N,
                        Some(W.as_ref()),
                        opts,
                    )?;
                    Ok((U, info.relative_residual))
                }
                TargetRecovery::Reduced { q, options: ref opts } => {
                    let Psi = Phi_N.subcols(0, q);
                    let ops = BasisOperators::new(&shape, Phi_N.as_ref(), Psi)?;
                    let lambda: Vec<f64> = if opts.mu_smooth > 0.0 {
                        let WPsi = W.as_ref() * Psi;
                        let r: Vec<f64> = (0..q)
                            .map(|i| (0..Psi.nrows()).map(|v| Psi[(v, i)] * WPsi[(v, i)]).sum::<f64>())
                            .collect();
                        let top = r.iter().copied().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
                        r.iter().map(|x| x / top).collect()
                    } else {
                        Vec::new()
                    };
                    let rec = crate::deform::recover_reduced(ops.all(), D_N, &lambda, opts)?;
                    let U = crate::deform::synthesize_field(Psi, rec.alpha.as_ref())?;
                    Ok((U, rec.relative_residual))
                }
            }
        },
        |s, step| on_step(s, step),
        &TransferOptions { steps: n_steps, conjugation: options.conjugation },
    )?;
    Ok(PoseTransfer { positions: Y, steps, map })
}
