//! Global extrinsic reconstruction from truncated operators (spec §3.10):
//! ```text
//! E(X) = Σ_O w_O ‖Y_Oᵀ O(X) Y_O − O*‖²_F,   O ∈ {A, W, A_t, W_t},   w_O = 1/‖O*‖²_F
//! ```
//! with `A_t = A(X + t N(X))`, `W_t` likewise, minimised by Levenberg–Marquardt with the
//! analytic, matrix-free Jacobian (through squared lengths, Heron areas and the vertex
//! normals; see [`crate::geom`]) from the base shape, multi-resolution in k: the terms are
//! matched with their first k basis functions for k = k₁ < k₂ < … < K, each level starting
//! from the previous solution. For source-truncated operators in an A_M-orthonormal basis the
//! leading k × k block of the K × K operator is exactly the operator at k, so one set of
//! operators serves every level.

use crate::error::{Error, Result};
use crate::geom::Geometry;
use crate::gn::{Linearized, LmInfo, LmOptions, Metric, levenberg_marquardt};
use crate::procrustes::kabsch_rotation;
use crate::topology::{Topology, project, sub, symmetrize};
use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Llt;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, MatRef};
use rayon::prelude::*;

/// Which operator a term matches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum TermKind {
    /// The FEM mass A (area-based shape difference `V = Yᵀ A_N Y`).
    Area,
    /// The cotangent stiffness W (L²-referenced conformal difference `R = Yᵀ W_N Y`).
    Conformal,
}

/// One operator to match: `Yᵀ O(X + t N(X)) Y ≈ target`.
#[derive(Clone, Copy, Debug)]
pub struct OperatorTerm<'a> {
    /// Area or conformal.
    pub kind: TermKind,
    /// Offset distance t (0 for the intrinsic operators).
    pub offset: f64,
    /// The basis Y (n × K): `F Φ_M` for intrinsic terms; for offset terms the basis in which
    /// the offset operators were expressed (e.g. the offset base's eigenfunctions).
    pub basis: MatRef<'a, f64>,
    /// The target operator (K × K).
    pub target: MatRef<'a, f64>,
}

/// Options of [`reconstruct`].
#[derive(Clone, Debug)]
pub struct GlobalOptions {
    /// The k schedule (each ≤ the terms' K); empty (default): `K/4, K/2, K` (those ≥ 5).
    /// On the Sumner poses the coarse levels are strongly under-determined (4·k(k+1)/2
    /// equations for 3n unknowns) and fit their few equations by distortions that the finer
    /// levels do not undo: lion-03 at K = 50 ends at 0.1142 RMS/√area with `10, 25, 50` and at
    /// 0.1064 with `50` alone (same LM budget per level); pass `vec![K]` there.
    pub levels: Vec<usize>,
    /// Levenberg–Marquardt options per level (default: 30 iterations, 100 CG steps at
    /// tolerance 1e-6, initial damping 1e-3·‖J‖²_P). The damping must be allowed to fall
    /// well below ‖J‖²: Nielsen's update shrinks it only for gain ratios near 1, and the pose
    /// directions have curvatures far below the largest one. With 0.1·‖J‖²_P the damping
    /// stayed at ≈ 3e-2·‖J‖²_P on lion-03 (k = 50) and the intrinsic cost stalled at 5.8e-4
    /// (RMS/√area 0.1064); with 1e-3 and 100 CG steps it reaches 3.4e-5 (0.0995).
    pub lm: LmOptions,
    /// Match each offset term as an *extrinsic difference*: `Yᵀ(O(X_t) − O(X))Y ≈ O*_t − O*`,
    /// against the intrinsic term of the same kind and the same basis, weighted by
    /// `1/‖O*_t − O*‖` instead of `1/‖O*_t‖` (default false). The plain offset term is
    /// dominated by its intrinsic part (`A_t ≈ A + 2t H A`), so that the extrinsic signal is
    /// `O(t)` of its weight; the difference form weighs it as much as the intrinsic terms. On
    /// scanned meshes, however, the difference `O(X_t) − O(X)` is dominated by the
    /// triangle-scale variation of the vertex normals, which smooth moves cannot reproduce:
    /// on lion-03 (k = 50, t from shape-diff's rule) the conformal difference starts at 0.9
    /// relative residual, ends at 0.83 and the pose does not move (0.1172 → 0.1171 RMS/√area),
    /// while the plain terms in the same basis reach 0.0997. Hence off by default; it works on
    /// smooth synthetic shapes.
    pub extrinsic_difference: bool,
    /// Multipliers of the term weights, one per term (empty: all 1).
    pub term_weights: Vec<f64>,
    /// Weight ρ of the as-rigid-as-possible prior `ρ Σ_{e=(i,j)} Σ_{v∈{i,j}} ‖(x_i − x_j) −
    /// s R_v (x̄_i − x̄_j)‖² / Σ_e ‖x̄_i − x̄_j‖²` relative to the base X̄ (R_v the best rotation of
    /// vertex v's edges, refitted at every linearisation; s the square root of the area ratio
    /// read from the first intrinsic area term), per level: the last value repeats; empty
    /// (default): no prior. Truncated operators see only smooth distortions; this prior keeps
    /// the unseen high frequencies of `X − X̄` locally rigid, so that the extrinsic terms move
    /// limbs instead of crumpling joints.
    pub rigidity: Vec<f64>,
    /// Damping metric of the LM steps: `Some(σ)` for the Sobolev metric
    /// `P = (L + σ I) ⊗ I₃`, L the unit-weight graph Laplacian of the mesh (its sparse
    /// Cholesky factor also preconditions the inner CG); `None` for the Euclidean `P = I`.
    /// The Euclidean metric makes local moves of few vertices the cheapest steps, so that the
    /// solver lowers the operator energy by crumpling the mesh locally while the pose (a large,
    /// smooth displacement) barely moves; in the Sobolev metric the smooth steps are the cheap
    /// ones (default `Some(1e-2)`: smoothing over ≈ 10 rings).
    pub sobolev_shift: Option<f64>,
}

impl Default for GlobalOptions {
    fn default() -> Self {
        Self {
            levels: Vec::new(),
            lm: LmOptions {
                max_iterations: 30,
                max_cg: 100,
                cg_tol: 1e-6,
                lambda0: 1e-3,
                ..LmOptions::default()
            },
            extrinsic_difference: false,
            term_weights: Vec::new(),
            rigidity: Vec::new(),
            sobolev_shift: Some(1e-2),
        }
    }
}

/// Per-level report.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelInfo {
    /// k of this level.
    pub k: usize,
    /// Solver report.
    pub lm: LmInfo,
    /// `‖Yᵀ O(X) Y − O*‖_F / ‖O*‖_F` per term at the end of the level (for a term in the
    /// difference form, of the difference).
    pub term_residuals: Vec<f64>,
    /// The rigidity weight ρ of this level (0: none).
    pub rigidity: f64,
    /// The rigidity energy (without ρ) at the end of the level.
    pub rigidity_energy: f64,
}

/// Result of [`reconstruct`].
#[derive(Clone, Debug)]
pub struct Reconstruction {
    /// The reconstructed positions (n).
    pub positions: Vec<[f64; 3]>,
    /// One report per level.
    pub levels: Vec<LevelInfo>,
}

/// Progress of [`reconstruct`]: (level index, number of levels, k, LM iteration, cost).
pub type GlobalProgress<'a> = &'a mut dyn FnMut(usize, usize, usize, usize, f64);

struct Term<'a> {
    kind: TermKind,
    geo: usize,
    /// Geometry whose operator is subtracted (difference form).
    minus: Option<usize>,
    Y: MatRef<'a, f64>,
    T: Mat<f64>,
    sw: f64,
}

/// The as-rigid-as-possible block: residuals `s_r ((x_i − x_j) − s R_v d̄_e)`, v ∈ {i, j}.
struct Rigidity<'a> {
    topo: &'a Topology,
    /// Rest edge vectors d̄_e (scaled by s).
    rest: &'a [[f64; 3]],
    /// Residual weight √(ρ / Σ_e ‖d̄_e‖²).
    sr: f64,
}

impl Rigidity<'_> {
    /// Best rotation per vertex of its edges: `argmin_R Σ_{e∋v} ‖d_e − R d̄_e‖²`.
    fn rotations(&self, X: &[[f64; 3]]) -> Vec<[[f64; 3]; 3]> {
        let n = self.topo.n_vertices();
        let mut H = vec![[[0.0; 3]; 3]; n];
        for (e, &[i, j]) in self.topo.edges().iter().enumerate() {
            let d = sub(X[i as usize], X[j as usize]);
            let r = self.rest[e];
            for v in [i, j] {
                let h = &mut H[v as usize];
                for p in 0..3 {
                    for q in 0..3 {
                        h[p][q] += r[p] * d[q];
                    }
                }
            }
        }
        H.par_iter().map(rotation_of).collect()
    }

    fn residual(&self, X: &[[f64; 3]], R: &[[[f64; 3]; 3]], out: &mut Vec<f64>) {
        for (e, &[i, j]) in self.topo.edges().iter().enumerate() {
            let d = sub(X[i as usize], X[j as usize]);
            for v in [i, j] {
                let Rv = &R[v as usize];
                let r = self.rest[e];
                for p in 0..3 {
                    out.push(self.sr * (d[p] - (Rv[p][0] * r[0] + Rv[p][1] * r[1] + Rv[p][2] * r[2])));
                }
            }
        }
    }

    fn jv(&self, dX: &[[f64; 3]], out: &mut Vec<f64>) {
        for &[i, j] in self.topo.edges() {
            let d = sub(dX[i as usize], dX[j as usize]);
            for _ in 0..2 {
                out.extend(d.map(|v| self.sr * v));
            }
        }
    }

    fn jtr(&self, r: &[f64], gX: &mut [[f64; 3]]) {
        for (e, &[i, j]) in self.topo.edges().iter().enumerate() {
            let o = 6 * e;
            for p in 0..3 {
                let g = self.sr * (r[o + p] + r[o + 3 + p]);
                gX[i as usize][p] += g;
                gX[j as usize][p] -= g;
            }
        }
    }
}

/// The per-vertex rotation `argmin_R Σ ‖d − R r‖²` for `H = Σ r dᵀ` (the Kabsch rotation of
/// [`crate::procrustes`]); the identity if the 3 × 3 SVD fails.
fn rotation_of(h: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    kabsch_rotation(h).unwrap_or([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
}

/// The Sobolev metric `(L + σI) ⊗ I₃` on interleaved xyz parameters.
pub(crate) struct SobolevMetric {
    L: SparseColMat<usize, f64>,
    llt: Llt<usize, f64>,
}

impl SobolevMetric {
    pub(crate) fn new(topo: &Topology, sigma: f64) -> Result<Self> {
        let n = topo.n_vertices();
        let mut deg = vec![sigma; n];
        let mut trip = Vec::with_capacity(n + 2 * topo.n_edges());
        for &[i, j] in topo.edges() {
            deg[i as usize] += 1.0;
            deg[j as usize] += 1.0;
            trip.push(Triplet::new(i as usize, j as usize, -1.0));
            trip.push(Triplet::new(j as usize, i as usize, -1.0));
        }
        trip.extend(deg.iter().enumerate().map(|(i, &d)| Triplet::new(i, i, d)));
        let L = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &trip)
            .map_err(|e| Error::Factorization { system: "Sobolev metric", reason: format!("{e:?}") })?;
        let llt = L
            .sp_cholesky(Side::Lower)
            .map_err(|e| Error::Factorization { system: "Sobolev metric", reason: format!("{e:?}") })?;
        Ok(Self { L, llt })
    }

    fn as_mat(v: &[f64]) -> Mat<f64> {
        Mat::from_fn(v.len() / 3, 3, |i, c| v[3 * i + c])
    }

    fn flat(M: &Mat<f64>) -> Vec<f64> {
        (0..M.nrows()).flat_map(|i| [M[(i, 0)], M[(i, 1)], M[(i, 2)]]).collect()
    }
}

impl Metric for SobolevMetric {
    fn apply(&self, v: &[f64]) -> Vec<f64> {
        Self::flat(&(&self.L * Self::as_mat(v)))
    }

    fn solve(&self, v: &[f64]) -> Vec<f64> {
        let mut M = Self::as_mat(v);
        self.llt.solve_in_place(M.as_mut());
        Self::flat(&M)
    }
}

struct GlobalLin<'a> {
    geos: Vec<Geometry<'a>>,
    terms: &'a [Term<'a>],
    rigidity: Option<&'a Rigidity<'a>>,
    r: Vec<f64>,
}

fn op_of(topo: &Topology, kind: TermKind, a: &[f64], w: &[f64]) -> faer::sparse::SparseColMat<usize, f64> {
    match kind {
        TermKind::Area => topo.mass_from_areas(a),
        TermKind::Conformal => topo.stiffness_from_weights(w),
    }
}

/// `Yᵀ O Y` of a term at the geometries' values (or derivatives) `aw[geo] = (a, w)`, minus the
/// subtracted geometry's.
fn term_op(topo: &Topology, t: &Term<'_>, aw: &[(&[f64], &[f64])]) -> Mat<f64> {
    let (a, w) = aw[t.geo];
    match t.minus {
        None => project(&op_of(topo, t.kind, a, w), t.Y),
        Some(g) => {
            let (a0, w0) = aw[g];
            let d: (Vec<f64>, Vec<f64>) = match t.kind {
                TermKind::Area => (a.iter().zip(a0).map(|(x, y)| x - y).collect(), Vec::new()),
                TermKind::Conformal => (Vec::new(), w.iter().zip(w0).map(|(x, y)| x - y).collect()),
            };
            project(&op_of(topo, t.kind, &d.0, &d.1), t.Y)
        }
    }
}

impl Linearized for GlobalLin<'_> {
    fn residual(&self) -> &[f64] {
        &self.r
    }

    fn jv(&self, v: &[f64]) -> Vec<f64> {
        let dX: Vec<[f64; 3]> = v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let d: Vec<(Vec<f64>, Vec<f64>)> =
            self.geos.par_iter().map(|g| g.d_area_weights(&g.d_lengths(&dX))).collect();
        let aw: Vec<(&[f64], &[f64])> = d.iter().map(|(a, w)| (a.as_slice(), w.as_slice())).collect();
        let topo = self.geos[0].topo;
        let mut out = Vec::with_capacity(self.r.len());
        for t in self.terms {
            let P = term_op(topo, t, &aw);
            let k = P.nrows();
            out.extend((0..k * k).map(|l| t.sw * P[(l % k, l / k)]));
        }
        if let Some(rg) = self.rigidity {
            rg.jv(&dX, &mut out);
        }
        out
    }

    fn jtr(&self, r: &[f64]) -> Vec<f64> {
        let topo = self.geos[0].topo;
        let mut ga = vec![vec![0.0; topo.n_faces()]; self.geos.len()];
        let mut gw = vec![vec![0.0; topo.n_edges()]; self.geos.len()];
        let mut off = 0;
        for t in self.terms {
            let k = t.Y.ncols();
            let mut R = Mat::from_fn(k, k, |i, j| t.sw * r[off + i + k * j]);
            off += k * k;
            symmetrize(&mut R);
            let (geo, minus) = (t.geo, t.minus);
            let add = |g: &mut Vec<Vec<f64>>, v: Vec<f64>| {
                for (x, y) in g[geo].iter_mut().zip(&v) {
                    *x += y;
                }
                if let Some(m) = minus {
                    for (x, y) in g[m].iter_mut().zip(&v) {
                        *x -= y;
                    }
                }
            };
            match t.kind {
                TermKind::Area => add(&mut ga, mass_adjoint(topo, t.Y, &R)),
                TermKind::Conformal => add(&mut gw, stiffness_adjoint(topo, t.Y, &R)),
            }
        }
        let parts: Vec<Vec<[f64; 3]>> = self
            .geos
            .par_iter()
            .enumerate()
            .map(|(i, g)| g.d_lengths_t(&g.d_area_weights_t(&ga[i], &gw[i])))
            .collect();
        let mut gX = vec![[0.0; 3]; topo.n_vertices()];
        for p in parts {
            for (a, b) in gX.iter_mut().zip(p) {
                for c in 0..3 {
                    a[c] += b[c];
                }
            }
        }
        if let Some(rg) = self.rigidity {
            rg.jtr(&r[off..], &mut gX);
        }
        gX.into_iter().flatten().collect()
    }
}

/// `∂/∂a_T ⟨Yᵀ A(a) Y, R⟩ = ⟨Y_Tᵀ M_ref Y_T, R⟩` per face.
pub(crate) fn mass_adjoint(topo: &Topology, Y: MatRef<'_, f64>, R: &Mat<f64>) -> Vec<f64> {
    let Z = Y * R;
    let k = Y.ncols();
    topo.faces()
        .par_iter()
        .map(|f| {
            let mut s = 0.0;
            for p in 0..3 {
                for q in 0..3 {
                    let w = if p == q { 2.0 / 12.0 } else { 1.0 / 12.0 };
                    let (i, j) = (f[p] as usize, f[q] as usize);
                    s += w * (0..k).map(|c| Y[(i, c)] * Z[(j, c)]).sum::<f64>();
                }
            }
            s
        })
        .collect()
}

/// `∂/∂w_e ⟨Yᵀ W(w) Y, R⟩ = d_eᵀ R d_e`, `d_e = Y_i − Y_j`, per edge.
pub(crate) fn stiffness_adjoint(topo: &Topology, Y: MatRef<'_, f64>, R: &Mat<f64>) -> Vec<f64> {
    let Z = Y * R;
    let k = Y.ncols();
    topo.edges()
        .par_iter()
        .map(|&[i, j]| {
            let (i, j) = (i as usize, j as usize);
            (0..k).map(|c| (Y[(i, c)] - Y[(j, c)]) * (Z[(i, c)] - Z[(j, c)])).sum()
        })
        .collect()
}

fn residuals_of<'a>(
    topo: &'a Topology,
    X: &[[f64; 3]],
    offsets: &[f64],
    terms: &'a [Term<'a>],
    rigidity: Option<&'a Rigidity<'a>>,
) -> GlobalLin<'a> {
    let geos: Vec<Geometry<'a>> = offsets.par_iter().map(|&t| Geometry::new(topo, X, t)).collect();
    let aw: Vec<(&[f64], &[f64])> = geos.iter().map(|g| (g.a.as_slice(), g.w.as_slice())).collect();
    let mut r = Vec::new();
    for t in terms {
        let P = term_op(topo, t, &aw);
        let k = P.nrows();
        r.extend((0..k * k).map(|l| t.sw * (P[(l % k, l / k)] - t.T[(l % k, l / k)])));
    }
    if let Some(rg) = rigidity {
        let R = rg.rotations(X);
        rg.residual(X, &R, &mut r);
    }
    GlobalLin { geos, terms, rigidity, r }
}

/// Reconstructs an embedding matching the operator `terms`, from `init` (the base shape).
///
/// # Errors
/// [`Error::DimensionMismatch`] for bases or targets of the wrong size,
/// [`Error::KTooLarge`] for a level above a term's K, [`Error::NonFinite`],
/// [`Error::InvalidParameter`] for an empty term list or a non-finite offset.
pub fn reconstruct(
    topo: &Topology,
    init: &[[f64; 3]],
    terms: &[OperatorTerm<'_>],
    options: &GlobalOptions,
    progress: GlobalProgress<'_>,
) -> Result<Reconstruction> {
    let n = topo.n_vertices();
    if init.len() != n {
        return Err(Error::DimensionMismatch { what: "initial positions", expected: n, got: init.len() });
    }
    crate::error::check_finite("initial positions", init.as_flattened())?;
    if terms.is_empty() {
        return Err(Error::InvalidParameter {
            name: "terms",
            value: 0.0,
            reason: "at least one operator term is needed",
        });
    }
    let mut kmax = usize::MAX;
    for t in terms {
        if t.basis.nrows() != n {
            return Err(Error::DimensionMismatch {
                what: "term basis rows",
                expected: n,
                got: t.basis.nrows(),
            });
        }
        let K = t.basis.ncols();
        if t.target.nrows() != K || t.target.ncols() != K {
            return Err(Error::DimensionMismatch {
                what: "term target size (K × K)",
                expected: K,
                got: t.target.nrows(),
            });
        }
        if !t.offset.is_finite() {
            return Err(Error::InvalidParameter {
                name: "offset",
                value: t.offset,
                reason: "must be finite",
            });
        }
        for j in 0..K {
            for i in 0..K {
                if !t.target[(i, j)].is_finite() {
                    return Err(Error::NonFinite {
                        what: "term target",
                        index: i * K + j,
                        value: t.target[(i, j)],
                    });
                }
            }
        }
        kmax = kmax.min(K);
    }
    let levels: Vec<usize> = if options.levels.is_empty() {
        let mut l: Vec<usize> = [kmax / 4, kmax / 2].into_iter().filter(|&k| k >= 5).collect();
        l.push(kmax);
        l.dedup();
        l
    } else {
        options.levels.clone()
    };
    if let Some(&k) = levels.iter().find(|&&k| k > kmax || k == 0) {
        return Err(Error::KTooLarge { k, available: kmax });
    }
    let mut offsets: Vec<f64> = Vec::new();
    for t in terms {
        if !offsets.contains(&t.offset) {
            offsets.push(t.offset);
        }
    }
    if !options.term_weights.is_empty() && options.term_weights.len() != terms.len() {
        return Err(Error::DimensionMismatch {
            what: "term weights",
            expected: terms.len(),
            got: options.term_weights.len(),
        });
    }
    if let Some(&w) =
        options.term_weights.iter().chain(&options.rigidity).find(|w| !(w.is_finite() && **w >= 0.0))
    {
        return Err(Error::InvalidParameter {
            name: "weight",
            value: w,
            reason: "term weights and rigidity must be finite and non-negative",
        });
    }
    // Difference-form partners: the intrinsic term of the same kind and the same basis.
    let partner: Vec<Option<usize>> = terms
        .iter()
        .map(|t| {
            if !options.extrinsic_difference || t.offset == 0.0 {
                return None;
            }
            terms.iter().position(|u| {
                u.offset == 0.0
                    && u.kind == t.kind
                    && u.basis.shape() == t.basis.shape()
                    && (u.basis.as_ptr() == t.basis.as_ptr() || u.basis == t.basis)
            })
        })
        .collect();
    // Rigidity: rest edges of the initial shape, scaled by √(area ratio) of the first
    // intrinsic area term.
    let scale = terms
        .iter()
        .find(|t| t.kind == TermKind::Area && t.offset == 0.0)
        .map(|t| {
            let Y1 = t.basis.subcols(0, 1);
            let P = project(&topo.mass_from_areas(&topo.areas(init)), Y1);
            (t.target[(0, 0)] / P[(0, 0)]).sqrt()
        })
        .filter(|s| s.is_finite() && *s > 0.0)
        .unwrap_or(1.0);
    let rest: Vec<[f64; 3]> = topo
        .edges()
        .iter()
        .map(|&[i, j]| sub(init[i as usize], init[j as usize]).map(|v| scale * v))
        .collect();
    let rest_norm: f64 = rest.iter().map(|d| d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sum::<f64>();
    let metric = match options.sobolev_shift {
        Some(sigma) if sigma.is_finite() && sigma > 0.0 => Some(SobolevMetric::new(topo, sigma)?),
        Some(sigma) => {
            return Err(Error::InvalidParameter {
                name: "sobolev_shift",
                value: sigma,
                reason: "must be finite and positive",
            });
        }
        None => None,
    };
    let mut X = init.to_vec();
    let mut reports = Vec::new();
    for (li, &k) in levels.iter().enumerate() {
        let built: Vec<Term<'_>> = terms
            .iter()
            .enumerate()
            .map(|(ti, t)| {
                let mut T = t.target.submatrix(0, 0, k, k).to_owned();
                if let Some(p) = partner[ti] {
                    T -= terms[p].target.submatrix(0, 0, k, k);
                }
                let nrm = T.norm_l2();
                let mult = options.term_weights.get(ti).copied().unwrap_or(1.0);
                let geo = |o: f64| offsets.iter().position(|&x| x == o).unwrap_or(0);
                Term {
                    kind: t.kind,
                    geo: geo(t.offset),
                    minus: partner[ti].map(|_| geo(0.0)),
                    Y: t.basis.subcols(0, k),
                    T,
                    sw: mult.sqrt() * if nrm > 0.0 { 1.0 / nrm } else { 1.0 },
                }
            })
            .collect();
        let rho = options.rigidity.get(li).or(options.rigidity.last()).copied().unwrap_or(0.0);
        let rig = Rigidity { topo, rest: &rest, sr: (rho / rest_norm.max(f64::MIN_POSITIVE)).sqrt() };
        let rig_ref = (rho > 0.0).then_some(&rig);
        let linearize = |p: &[f64]| {
            let Xp: Vec<[f64; 3]> = p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            residuals_of(topo, &Xp, &offsets, &built, rig_ref)
        };
        let p0: Vec<f64> = X.iter().flatten().copied().collect();
        let nl = levels.len();
        let (p, lm) = levenberg_marquardt(
            p0,
            &linearize,
            metric.as_ref().map(|m| m as &dyn Metric),
            &options.lm,
            &mut |it, cost| progress(li, nl, k, it, cost),
        );
        X = p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let lin = residuals_of(topo, &X, &offsets, &built, rig_ref);
        let mut off = 0;
        let term_residuals = built
            .iter()
            .enumerate()
            .map(|(ti, t)| {
                let kk = t.Y.ncols() * t.Y.ncols();
                let mult = options.term_weights.get(ti).copied().unwrap_or(1.0);
                let s = lin.r[off..off + kk].iter().map(|v| v * v).sum::<f64>().sqrt()
                    / mult.sqrt().max(f64::MIN_POSITIVE);
                off += kk;
                s
            })
            .collect();
        let rigidity_energy =
            if rho > 0.0 { lin.r[off..].iter().map(|v| v * v).sum::<f64>() / rho } else { 0.0 };
        reports.push(LevelInfo { k, lm, term_residuals, rigidity: rho, rigidity_energy });
    }
    Ok(Reconstruction { positions: X, levels: reports })
}

/// The source-truncated operators of an embedding `X` offset by `t`:
/// `(Yᵀ A(X_t) Y, Yᵀ W(X_t) Y)` with the FEM mass and the cotangent stiffness
/// (`X_t = X + t N(X)`, N the area-weighted unit vertex normals). With `X` the target shape and
/// `Y = F Φ_M`, these are the `V_k`, `R_k` (t = 0) or `V^E_k`, `R^E_k` of spec §3.4 and §3.6.
///
/// # Errors
/// [`Error::DimensionMismatch`] for positions or a basis of the wrong size.
pub fn truncated_operators(
    topo: &Topology,
    X: &[[f64; 3]],
    t: f64,
    Y: MatRef<'_, f64>,
) -> Result<(Mat<f64>, Mat<f64>)> {
    let n = topo.n_vertices();
    if X.len() != n || Y.nrows() != n {
        return Err(Error::DimensionMismatch {
            what: "positions / basis rows",
            expected: n,
            got: X.len().min(Y.nrows()),
        });
    }
    let g = Geometry::new(topo, X, t);
    Ok((project(&topo.mass_from_areas(&g.a), Y), project(&topo.stiffness_from_weights(&g.w), Y)))
}

/// The offset positions `X + t N(X)` with the area-weighted unit vertex normals of this crate.
///
/// # Errors
/// [`Error::DimensionMismatch`] for positions of the wrong size.
pub fn offset_positions(topo: &Topology, X: &[[f64; 3]], t: f64) -> Result<Vec<[f64; 3]>> {
    if X.len() != topo.n_vertices() {
        return Err(Error::DimensionMismatch {
            what: "positions",
            expected: topo.n_vertices(),
            got: X.len(),
        });
    }
    Ok(Geometry::new(topo, X, t).P)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use opsurf_mesh_io::generate::perturbed_icosphere;

    fn pseudo(n: usize, seed: u64) -> Vec<f64> {
        (0..n).map(|i| (((i as u64 + 1) * 2_654_435_761 + seed * 97) % 1000) as f64 / 1000.0 - 0.5).collect()
    }

    /// J v against central differences and ⟨J v, r⟩ = ⟨v, Jᵀ r⟩, with and without offsets.
    #[test]
    fn jacobian_matches_finite_differences_and_adjoint() {
        let m = perturbed_icosphere(1, 0.2, 9);
        let topo = Topology::new(m.n_vertices(), m.faces()).unwrap();
        let n = m.n_vertices();
        let k = 6;
        let Y = Mat::from_fn(n, k, |i, j| ((i * 31 + j * 17) % 13) as f64 / 13.0 - 0.4);
        let T = Mat::<f64>::zeros(k, k);
        for (kind, t) in [
            (TermKind::Area, 0.0),
            (TermKind::Conformal, 0.0),
            (TermKind::Area, 0.1),
            (TermKind::Conformal, 0.1),
        ] {
            let terms = [Term { kind, geo: 0, minus: None, Y: Y.as_ref(), T: T.clone(), sw: 1.0 }];
            let X = m.positions().to_vec();
            let lin = residuals_of(&topo, &X, &[t], &terms, None);
            let v = pseudo(3 * n, 1);
            let jv = lin.jv(&v);
            let h = 1e-6;
            let shifted = |s: f64| -> Vec<f64> {
                let Xs: Vec<[f64; 3]> =
                    X.iter().enumerate().map(|(i, p)| [0, 1, 2].map(|d| p[d] + s * v[3 * i + d])).collect();
                residuals_of(&topo, &Xs, &[t], &terms, None).r
            };
            let (rp, rm) = (shifted(h), shifted(-h));
            let fd: Vec<f64> = rp.iter().zip(&rm).map(|(a, b)| (a - b) / (2.0 * h)).collect();
            let scale = fd.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            let err = jv.iter().zip(&fd).fold(0.0f64, |a, (x, y)| a.max((x - y).abs())) / scale;
            assert!(err < 1e-6, "{kind:?} t = {t}: J v vs finite differences {err:e}");
            let r = pseudo(jv.len(), 2);
            let lhs: f64 = jv.iter().zip(&r).map(|(a, b)| a * b).sum();
            let jtr = lin.jtr(&r);
            let rhs: f64 = v.iter().zip(&jtr).map(|(a, b)| a * b).sum();
            assert!(
                (lhs - rhs).abs() < 1e-11 * lhs.abs().max(1.0),
                "{kind:?} t = {t}: adjoint {lhs} vs {rhs}"
            );
        }
    }

    /// The difference form (offset minus intrinsic operator) against finite differences, and
    /// the adjoint of the full residual including the rigidity block.
    #[test]
    fn difference_form_and_rigidity_derivatives() {
        let m = perturbed_icosphere(1, 0.2, 5);
        let topo = Topology::new(m.n_vertices(), m.faces()).unwrap();
        let n = m.n_vertices();
        let k = 5;
        let Y = Mat::from_fn(n, k, |i, j| ((i * 29 + j * 11) % 17) as f64 / 17.0 - 0.45);
        let T = Mat::<f64>::zeros(k, k);
        let X = m.positions().to_vec();
        let rest: Vec<[f64; 3]> =
            topo.edges().iter().map(|&[i, j]| sub(X[i as usize], X[j as usize]).map(|v| 1.1 * v)).collect();
        let rig = Rigidity { topo: &topo, rest: &rest, sr: 0.7 };
        for kind in [TermKind::Area, TermKind::Conformal] {
            let terms = [Term { kind, geo: 1, minus: Some(0), Y: Y.as_ref(), T: T.clone(), sw: 1.0 }];
            let lin = residuals_of(&topo, &X, &[0.0, 0.1], &terms, None);
            let v = pseudo(3 * n, 3);
            let jv = lin.jv(&v);
            let h = 1e-6;
            let shifted = |s: f64| -> Vec<f64> {
                let Xs: Vec<[f64; 3]> =
                    X.iter().enumerate().map(|(i, p)| [0, 1, 2].map(|d| p[d] + s * v[3 * i + d])).collect();
                residuals_of(&topo, &Xs, &[0.0, 0.1], &terms, None).r
            };
            let (rp, rm) = (shifted(h), shifted(-h));
            let fd: Vec<f64> = rp.iter().zip(&rm).map(|(a, b)| (a - b) / (2.0 * h)).collect();
            let scale = fd.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            let err = jv.iter().zip(&fd).fold(0.0f64, |a, (x, y)| a.max((x - y).abs())) / scale;
            assert!(err < 1e-6, "{kind:?} difference form: J v vs finite differences {err:e}");
            let lin = residuals_of(&topo, &X, &[0.0, 0.1], &terms, Some(&rig));
            let jv = lin.jv(&v);
            assert_eq!(jv.len(), lin.r.len());
            let r = pseudo(jv.len(), 4);
            let lhs: f64 = jv.iter().zip(&r).map(|(a, b)| a * b).sum();
            let rhs: f64 = v.iter().zip(&lin.jtr(&r)).map(|(a, b)| a * b).sum();
            assert!((lhs - rhs).abs() < 1e-11 * lhs.abs().max(1.0), "{kind:?}: adjoint {lhs} vs {rhs}");
        }
        // At the rest shape scaled by 1.1 the rigidity residual vanishes.
        let X11: Vec<[f64; 3]> = X.iter().map(|p| p.map(|v| 1.1 * v)).collect();
        let mut r = Vec::new();
        rig.residual(&X11, &rig.rotations(&X11), &mut r);
        assert!(r.iter().all(|v| v.abs() < 1e-12));
        // The Sobolev metric: solve inverts apply.
        let P = SobolevMetric::new(&topo, 1e-2).unwrap();
        let v = pseudo(3 * n, 5);
        let back = P.apply(&P.solve(&v));
        let e = back.iter().zip(&v).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        assert!(e < 1e-9, "metric solve/apply {e:e}");
    }
}
