//! Source-truncated (and source-and-target-truncated) recovery (spec §3.4–3.5, §3.9).
//!
//! The map is known through `Y = F Φ_M` (n × k: the base's first k A_M-orthonormal
//! eigenfunctions pulled to the target, `Y = Φ_M` for shared connectivity). The operators are
//! `V_k = Yᵀ A_N Y` and `R_k = Yᵀ W_N Y` (k × k; L²-referenced, see
//! [`rustamov_to_l2`] for D_C). Both are linear in the unknowns:
//!
//! * areas: `B_k a = V_k`, column T of `B_k` being `Y_Tᵀ M_ref Y_T` — `k(k+1)/2` equations;
//! * squared lengths at known areas: `G_k(a) x = R_k`, column e being
//!   `Σ_{T∋e} (Σ_{f∈T, f≠e} d_f d_fᵀ − d_e d_eᵀ)/(8 a_T)` with `d_f = Y_i − Y_j` —
//!   `k(k−1)/2` informative equations (the constant φ₁ row is zero).
//!
//! **Exact recovery needs `k(k+1)/2 ≥ m` (areas) and `k(k−1)/2 ≥ |E|` (lengths).** Below that
//! the systems are under-determined and we solve the regularised convex problems of §3.4
//! ```text
//! min_a ‖B_k a − V_k‖²_F + μ_a ‖L_dual (a − s a_M)‖²,   a ≥ ε s mean(a_M)
//! min_x ‖G_k x − R_k‖²_F + μ_x ‖x − s x_M‖²,           x ≥ ε s mean(x_M)
//! ```
//! (L_dual: graph Laplacian of the face adjacency; s = `(V_k)₁₁ / (Yᵀ A_M Y)₁₁`, the
//! total-area ratio when φ₁ is constant). Products with B_k, G_k and their transposes are matrix-free,
//! `O(nnz·k + n k²)` each, and the problems are solved by LSQR with a column-norm
//! preconditioner; the bounds by an active set (faces or edges below the floor are fixed at
//! the floor and the rest re-solved, a few rounds).

use crate::error::{Error, Result, check_finite};
use crate::full::base_areas;
use crate::lsq::RowMatrix;
use crate::lsqr::{LinOp, LsqrInfo, lsqr};
use crate::topology::{NO_FACE, Topology, project};
use faer::{Mat, MatRef};
use opsurf_mesh_io::TriMesh;
use rayon::prelude::*;

/// Options of the truncated recoveries.
#[derive(Clone, Copy, Debug)]
pub struct TruncatedOptions {
    /// Regularisation weight relative to the mean squared column norm of the data operator.
    /// `None` (default): 0 when the system has at least as many equations as unknowns
    /// (`k(k+1)/2 ≥ m`, resp. `k(k−1)/2 ≥ |E|`), else `1e-4`.
    pub mu: Option<f64>,
    /// Lower bound as a fraction of the scaled mean base value (default 1e-3).
    pub floor: f64,
    /// LSQR iteration cap per solve (default 5000).
    pub max_iterations: usize,
    /// LSQR tolerance on `‖Aᵀr‖/(‖A‖‖r‖)` and `‖r‖/‖b‖` (default 1e-14).
    pub tol: f64,
    /// Active-set rounds for the bounds (default 5).
    pub active_set_rounds: usize,
}

impl Default for TruncatedOptions {
    fn default() -> Self {
        Self { mu: None, floor: 1e-3, max_iterations: 5000, tol: 1e-14, active_set_rounds: 5 }
    }
}

/// Report of a truncated recovery.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TruncatedInfo {
    /// Basis size k.
    pub k: usize,
    /// Informative equations: `k(k+1)/2` (areas) or `k(k−1)/2` (lengths).
    pub n_equations: usize,
    /// Unknowns: m or |E|.
    pub n_unknowns: usize,
    /// Whether `n_equations ≥ n_unknowns` (the necessary condition for exact recovery).
    pub determined: bool,
    /// The relative regularisation weight used.
    pub mu: f64,
    /// The area scale s (`area(N)/area(M)` when φ₁ is constant).
    pub scale: f64,
    /// LSQR report of the last solve.
    pub lsqr: LsqrInfo,
    /// Entries held at the lower bound.
    pub clamped: Vec<usize>,
    /// `‖Yᵀ O(result) Y − O*‖_F / ‖O*‖_F`.
    pub operator_residual: f64,
    /// Faces violating the triangle inequality (lengths only).
    pub triangle_violations: Vec<usize>,
}

/// The result of a truncated recovery: the values (per base face or edge) and the report.
#[derive(Clone, Debug)]
pub struct TruncatedRecovery {
    /// Recovered areas (m) or squared lengths (|E|).
    pub values: Vec<f64>,
    /// Report.
    pub info: TruncatedInfo,
}

/// `R = Λ_M D_C` (row scaling): Rustamov's reduced conformal difference `Λ_M⁺ Cᵀ Λ_N C` to the
/// L²-referenced `R` this module uses (spec §3.1); the first row stays zero.
///
/// # Errors
/// [`Error::DimensionMismatch`] if `Lambda_M.len() != D_C.nrows()`.
pub fn rustamov_to_l2(D_C: MatRef<'_, f64>, Lambda_M: &[f64]) -> Result<Mat<f64>> {
    if Lambda_M.len() != D_C.nrows() {
        return Err(Error::DimensionMismatch {
            what: "eigenvalues vs operator rows",
            expected: D_C.nrows(),
            got: Lambda_M.len(),
        });
    }
    Ok(Mat::from_fn(D_C.nrows(), D_C.ncols(), |i, j| Lambda_M[i] * D_C[(i, j)]))
}

/// Source-and-target-truncated operators from a functional map (spec §3.5):
/// `V = Cᵀ C` and `R = Cᵀ Λ_N C`, with `C = Φ_Nᵀ A_N F Φ_M` (k_N × k_M). They converge to the
/// source-truncated ones as k_N → n (target truncation is a low-pass projection), so they can
/// be passed to [`recover_areas_truncated`] / [`recover_lengths_truncated`] with `Y = F Φ_M`.
///
/// # Errors
/// [`Error::DimensionMismatch`] if `Lambda_N.len() != C.nrows()`.
pub fn operators_from_fmap(C: MatRef<'_, f64>, Lambda_N: &[f64]) -> Result<(Mat<f64>, Mat<f64>)> {
    if Lambda_N.len() != C.nrows() {
        return Err(Error::DimensionMismatch {
            what: "target eigenvalues vs C rows",
            expected: C.nrows(),
            got: Lambda_N.len(),
        });
    }
    let V = C.transpose() * C;
    let LC = Mat::from_fn(C.nrows(), C.ncols(), |i, j| Lambda_N[i] * C[(i, j)]);
    let R = C.transpose() * &LC;
    Ok((V, R))
}

/// Which unknowns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Area,
    Length,
}

/// The data operator `u ↦ vec(Yᵀ O(u) Y)` (k² entries, column-major), stacked with the
/// regulariser rows `√μ' L u`, acting on the free entries only (fixed ones are zero).
struct TruncOp<'a> {
    topo: &'a Topology,
    Y: MatRef<'a, f64>,
    kind: Kind,
    /// Areas for the length system.
    areas: &'a [f64],
    free: &'a [bool],
    reg: Option<(f64, &'a RowMatrix)>,
}

impl TruncOp<'_> {
    fn n_unknowns(&self) -> usize {
        match self.kind {
            Kind::Area => self.topo.n_faces(),
            Kind::Length => self.topo.n_edges(),
        }
    }

    fn data(&self, u: &[f64]) -> Mat<f64> {
        let S = match self.kind {
            Kind::Area => self.topo.mass_from_areas(u),
            Kind::Length => self.topo.stiffness_from_weights(&self.topo.cot_weights(u, self.areas)),
        };
        project(&S, self.Y)
    }

    /// Gradient of `⟨Yᵀ O(u) Y, R⟩` w.r.t. u (R symmetric).
    fn data_t(&self, R: &Mat<f64>) -> Vec<f64> {
        let Z = self.Y * R;
        let k = self.Y.ncols();
        let Y = self.Y;
        let dotyz = |i: usize, j: usize| -> f64 { (0..k).map(|c| Y[(i, c)] * Z[(j, c)]).sum() };
        match self.kind {
            Kind::Area => self
                .topo
                .faces()
                .par_iter()
                .map(|f| {
                    let mut s = 0.0;
                    for p in 0..3 {
                        for q in 0..3 {
                            let w = if p == q { 2.0 / 12.0 } else { 1.0 / 12.0 };
                            s += w * dotyz(f[p] as usize, f[q] as usize);
                        }
                    }
                    s
                })
                .collect(),
            Kind::Length => {
                let s: Vec<f64> = self
                    .topo
                    .edges()
                    .par_iter()
                    .map(|&[i, j]| {
                        let (i, j) = (i as usize, j as usize);
                        (0..k).map(|c| (Y[(i, c)] - Y[(j, c)]) * (Z[(i, c)] - Z[(j, c)])).sum()
                    })
                    .collect();
                let mut g = vec![0.0; self.topo.n_edges()];
                for (t, fe) in self.topo.face_edges().iter().enumerate() {
                    let w = 1.0 / (8.0 * self.areas[t]);
                    let tot: f64 = fe.iter().map(|&e| s[e as usize]).sum();
                    for &f in fe {
                        // Σ_{e≠f} s_e − s_f = tot − 2 s_f.
                        g[f as usize] += w * (tot - 2.0 * s[f as usize]);
                    }
                }
                g
            }
        }
    }
}

impl LinOp for TruncOp<'_> {
    fn nrows(&self) -> usize {
        let k = self.Y.ncols();
        k * k + self.reg.map_or(0, |(_, L)| L.rows.len())
    }

    fn ncols(&self) -> usize {
        self.n_unknowns()
    }

    fn apply(&self, x: &[f64]) -> Vec<f64> {
        let u: Vec<f64> = x.iter().zip(self.free).map(|(v, &f)| if f { *v } else { 0.0 }).collect();
        let P = self.data(&u);
        let k = P.nrows();
        let mut out: Vec<f64> = (0..k * k).map(|l| P[(l % k, l / k)]).collect();
        if let Some((w, L)) = self.reg {
            out.extend(L.rows.iter().map(|r| w * r.iter().map(|&(c, v)| v * u[c]).sum::<f64>()));
        }
        out
    }

    fn apply_t(&self, y: &[f64]) -> Vec<f64> {
        let k = self.Y.ncols();
        let mut R = Mat::from_fn(k, k, |i, j| y[i + k * j]);
        crate::topology::symmetrize(&mut R);
        let mut g = self.data_t(&R);
        if let Some((w, L)) = self.reg {
            for (r, &yr) in L.rows.iter().zip(&y[k * k..]) {
                for &(c, v) in r {
                    g[c] += w * v * yr;
                }
            }
        }
        for (gi, &f) in g.iter_mut().zip(self.free) {
            if !f {
                *gi = 0.0;
            }
        }
        g
    }
}

/// Graph Laplacian of the face adjacency (rows = faces).
fn dual_laplacian(topo: &Topology) -> RowMatrix {
    let m = topo.n_faces();
    let mut rows: Vec<Vec<(usize, f64)>> = (0..m).map(|t| vec![(t, 0.0)]).collect();
    for ef in topo.edge_faces() {
        if ef[1] == NO_FACE {
            continue;
        }
        let (a, b) = (ef[0] as usize, ef[1] as usize);
        rows[a][0].1 += 1.0;
        rows[b][0].1 += 1.0;
        rows[a].push((b, -1.0));
        rows[b].push((a, -1.0));
    }
    RowMatrix { n_cols: m, rows }
}

fn identity_rows(n: usize) -> RowMatrix {
    RowMatrix { n_cols: n, rows: (0..n).map(|i| vec![(i, 1.0)]).collect() }
}

fn check_inputs(topo: &Topology, Y: MatRef<'_, f64>, O: MatRef<'_, f64>) -> Result<()> {
    if Y.nrows() != topo.n_vertices() {
        return Err(Error::DimensionMismatch {
            what: "basis rows",
            expected: topo.n_vertices(),
            got: Y.nrows(),
        });
    }
    let k = Y.ncols();
    if O.nrows() != k || O.ncols() != k {
        return Err(Error::DimensionMismatch {
            what: "truncated operator size (k × k)",
            expected: k,
            got: O.nrows(),
        });
    }
    for j in 0..k {
        for i in 0..Y.nrows() {
            if !Y[(i, j)].is_finite() {
                return Err(Error::NonFinite { what: "basis", index: i * k + j, value: Y[(i, j)] });
            }
        }
        for i in 0..k {
            if !O[(i, j)].is_finite() {
                return Err(Error::NonFinite {
                    what: "truncated operator",
                    index: i * k + j,
                    value: O[(i, j)],
                });
            }
        }
    }
    Ok(())
}

fn frob(A: &Mat<f64>) -> f64 {
    A.norm_l2()
}

/// Solves one bounded, regularised truncated system.
#[allow(clippy::too_many_arguments)]
fn solve_bounded(
    topo: &Topology,
    Y: MatRef<'_, f64>,
    kind: Kind,
    areas: &[f64],
    target: MatRef<'_, f64>,
    prior: &[f64],
    reg_matrix: &RowMatrix,
    n_equations: usize,
    options: &TruncatedOptions,
) -> Result<(Vec<f64>, TruncatedInfo)> {
    let n_unknowns = prior.len();
    let k = Y.ncols();
    let determined = n_equations >= n_unknowns;
    let mu = options.mu.unwrap_or(if determined { 0.0 } else { 1e-4 });
    if !(mu >= 0.0 && mu.is_finite()) {
        return Err(Error::InvalidParameter {
            name: "mu",
            value: mu,
            reason: "must be finite and non-negative",
        });
    }
    let floor_value = options.floor * prior.iter().sum::<f64>() / n_unknowns.max(1) as f64;
    let all_free = vec![true; n_unknowns];
    // Column norms of the data operator (the preconditioner), by probing unit columns in
    // blocks would be O(m) products; instead use the exact local formula via one transpose
    // product per column group is too costly, so estimate them from the local Gram blocks.
    let probe = TruncOp { topo, Y, kind, areas, free: &all_free, reg: None };
    let colnorm = column_norms(&probe);
    let mean_sq = colnorm.iter().map(|c| c * c).sum::<f64>() / n_unknowns.max(1) as f64;
    let w_reg = (mu * mean_sq).sqrt();
    let mut free = vec![true; n_unknowns];
    let mut values = prior.to_vec();
    let mut info = TruncatedInfo { k, n_equations, n_unknowns, determined, mu, ..TruncatedInfo::default() };
    for _round in 0..options.active_set_rounds.max(1) {
        // Unknowns δ = u − u₀ on the free set, fixed entries at the floor.
        let base_u: Vec<f64> =
            (0..n_unknowns).map(|i| if free[i] { prior[i] } else { floor_value }).collect();
        let op =
            TruncOp { topo, Y, kind, areas, free: &free, reg: (w_reg > 0.0).then_some((w_reg, reg_matrix)) };
        let full_free = TruncOp {
            topo,
            Y,
            kind,
            areas,
            free: &all_free,
            reg: (w_reg > 0.0).then_some((w_reg, reg_matrix)),
        };
        // rhs = [target; L u₀] − Op(base_u) = data residual and regulariser pull to the prior.
        let mut rhs: Vec<f64> = (0..k * k).map(|l| target[(l % k, l / k)]).collect();
        if w_reg > 0.0 {
            rhs.extend(
                reg_matrix.rows.iter().map(|r| w_reg * r.iter().map(|&(c, v)| v * prior[c]).sum::<f64>()),
            );
        }
        let applied = full_free.apply(&base_u);
        for (r, a) in rhs.iter_mut().zip(&applied) {
            *r -= a;
        }
        let d: Vec<f64> = (0..n_unknowns)
            .map(|i| {
                let c = (colnorm[i] * colnorm[i] + w_reg * w_reg).sqrt();
                if free[i] && c > 0.0 { 1.0 / c } else { 0.0 }
            })
            .collect();
        let (delta, li) = lsqr(&op, &rhs, &d, options.tol, options.tol, options.max_iterations);
        info.lsqr = li;
        for i in 0..n_unknowns {
            values[i] = if free[i] { base_u[i] + delta[i] } else { floor_value };
        }
        let newly: Vec<usize> = (0..n_unknowns).filter(|&i| free[i] && !(values[i] >= floor_value)).collect();
        if newly.is_empty() {
            break;
        }
        for &i in &newly {
            free[i] = false;
            values[i] = floor_value;
        }
    }
    info.clamped = (0..n_unknowns).filter(|&i| !free[i]).collect();
    let P = probe.data(&values);
    let T = target.to_owned();
    info.operator_residual = frob(&(&P - &T)) / frob(&T).max(f64::MIN_POSITIVE);
    Ok((values, info))
}

/// Column norms `‖Yᵀ O(e_i) Y‖_F` from the local Gram matrices of Y (exact, O(m k)).
fn column_norms(op: &TruncOp<'_>) -> Vec<f64> {
    let Y = op.Y;
    let k = Y.ncols();
    let gram = |i: usize, j: usize| -> f64 { (0..k).map(|c| Y[(i, c)] * Y[(j, c)]).sum() };
    match op.kind {
        Kind::Area => op
            .topo
            .faces()
            .par_iter()
            .map(|f| {
                // ‖Y_Tᵀ M Y_T‖² = tr(M G M G), G = Y_T Y_Tᵀ.
                let v = f.map(|i| i as usize);
                let mut G = [[0.0; 3]; 3];
                for p in 0..3 {
                    for q in 0..3 {
                        G[p][q] = gram(v[p], v[q]);
                    }
                }
                let M = |p: usize, q: usize| if p == q { 2.0 / 12.0 } else { 1.0 / 12.0 };
                let mut MG = [[0.0; 3]; 3];
                for p in 0..3 {
                    for q in 0..3 {
                        MG[p][q] = (0..3).map(|r| M(p, r) * G[r][q]).sum();
                    }
                }
                let mut tr = 0.0;
                for p in 0..3 {
                    for q in 0..3 {
                        tr += MG[p][q] * MG[q][p];
                    }
                }
                tr.max(0.0).sqrt()
            })
            .collect(),
        Kind::Length => {
            let topo = op.topo;
            let fe = topo.face_edges();
            topo.edge_faces()
                .par_iter()
                .enumerate()
                .map(|(e, ef)| {
                    // Σ_i c_i d_i d_iᵀ over the (≤ 5) distinct edges; ‖·‖² = Σ c_i c_j (d_i·d_j)².
                    let mut terms: Vec<(usize, f64)> = Vec::with_capacity(5);
                    for &t in ef.iter().filter(|&&t| t != NO_FACE) {
                        let w = 1.0 / (8.0 * op.areas[t as usize]);
                        for &f in &fe[t as usize] {
                            let f = f as usize;
                            let c = if f == e { -w } else { w };
                            match terms.iter_mut().find(|(g, _)| *g == f) {
                                Some(entry) => entry.1 += c,
                                None => terms.push((f, c)),
                            }
                        }
                    }
                    let ed = topo.edges();
                    let dd = |a: usize, b: usize| -> f64 {
                        let [i, j] = ed[a].map(|v| v as usize);
                        let [p, q] = ed[b].map(|v| v as usize);
                        gram(i, p) - gram(i, q) - gram(j, p) + gram(j, q)
                    };
                    let mut s = 0.0;
                    for &(a, ca) in &terms {
                        for &(b, cb) in &terms {
                            let v = dd(a, b);
                            s += ca * cb * v * v;
                        }
                    }
                    s.max(0.0).sqrt()
                })
                .collect()
        }
    }
}

/// Area scale `s = (V_k)_{11} / (Yᵀ A_M Y)_{11}`: `area(N)/area(M)` when φ₁ is constant
/// (spec §3.4); falls back to 1 when the ratio is not positive.
fn area_scale(topo: &Topology, Y: MatRef<'_, f64>, a_M: &[f64], V: MatRef<'_, f64>) -> f64 {
    let P = project(&topo.mass_from_areas(a_M), Y);
    let s = V[(0, 0)] / P[(0, 0)];
    if s.is_finite() && s > 0.0 { s } else { 1.0 }
}

/// Recovers target areas from the source-truncated area operator `V_k = Yᵀ A_N Y`
/// (spec §3.4). `Y` is n × k (the pulled-back base basis `F Φ_M`).
///
/// # Errors
/// [`Error::DimensionMismatch`], [`Error::NonFinite`], [`Error::DegenerateFace`],
/// [`Error::InvalidParameter`] for a negative or NaN μ.
pub fn recover_areas_truncated(
    topo: &Topology,
    base: &TriMesh,
    Y: MatRef<'_, f64>,
    V_k: MatRef<'_, f64>,
    options: &TruncatedOptions,
) -> Result<TruncatedRecovery> {
    check_inputs(topo, Y, V_k)?;
    let a_M = base_areas(topo, base)?;
    let s = area_scale(topo, Y, &a_M, V_k);
    let prior: Vec<f64> = a_M.iter().map(|a| s * a).collect();
    let k = Y.ncols();
    let L = dual_laplacian(topo);
    let (values, mut info) =
        solve_bounded(topo, Y, Kind::Area, &a_M, V_k, &prior, &L, k * (k + 1) / 2, options)?;
    info.scale = s;
    Ok(TruncatedRecovery { values, info })
}

/// Recovers target squared edge lengths from the source-truncated conformal operator
/// `R_k = Yᵀ W_N Y` and the target areas (spec §3.4); then checks the triangle inequalities.
///
/// Non-positive `areas` are clamped to `1e-12 · max a` before building G (spec §8.4).
///
/// # Errors
/// As [`recover_areas_truncated`]; [`Error::DimensionMismatch`] for `areas.len() != m`.
pub fn recover_lengths_truncated(
    topo: &Topology,
    base: &TriMesh,
    Y: MatRef<'_, f64>,
    areas: &[f64],
    R_k: MatRef<'_, f64>,
    options: &TruncatedOptions,
) -> Result<TruncatedRecovery> {
    check_inputs(topo, Y, R_k)?;
    if areas.len() != topo.n_faces() {
        return Err(Error::DimensionMismatch {
            what: "number of areas",
            expected: topo.n_faces(),
            got: areas.len(),
        });
    }
    check_finite("areas", areas)?;
    let a_M = base_areas(topo, base)?;
    let amax = areas.iter().cloned().fold(0.0, f64::max);
    let a: Vec<f64> = areas.iter().map(|&v| v.max(1e-12 * amax)).collect();
    let s = a.iter().sum::<f64>() / a_M.iter().sum::<f64>();
    let x_M = topo.squared_lengths(base.positions());
    let prior: Vec<f64> = x_M.iter().map(|x| s * x).collect();
    let k = Y.ncols();
    let I = identity_rows(topo.n_edges());
    let (values, mut info) =
        solve_bounded(topo, Y, Kind::Length, &a, R_k, &prior, &I, k * k.saturating_sub(1) / 2, options)?;
    info.scale = s;
    info.triangle_violations =
        topo.heron_areas(&values).iter().enumerate().filter(|(_, h)| h.is_none()).map(|(t, _)| t).collect();
    Ok(TruncatedRecovery { values, info })
}

/// The dense truncated area matrix (k(k+1)/2 × m, rows `vech` with off-diagonal weight √2 so
/// that its 2-norm is the Frobenius norm of the k × k residual), for rank analysis of small
/// problems.
///
/// # Errors
/// [`Error::DimensionMismatch`] for a basis with the wrong number of rows;
/// [`Error::InvalidParameter`] when the matrix would exceed 5·10⁷ entries.
pub fn truncated_area_matrix(topo: &Topology, Y: MatRef<'_, f64>) -> Result<Mat<f64>> {
    dense_matrix(topo, Y, Kind::Area, &[])
}

/// The dense truncated length matrix G_k(a) (k(k+1)/2 × |E|, same row convention as
/// [`truncated_area_matrix`]; the rows of the constant function are zero when `Y`'s first
/// column is constant).
///
/// # Errors
/// As [`truncated_area_matrix`]; [`Error::DimensionMismatch`] for `areas.len() != m`.
pub fn truncated_length_matrix(topo: &Topology, Y: MatRef<'_, f64>, areas: &[f64]) -> Result<Mat<f64>> {
    if areas.len() != topo.n_faces() {
        return Err(Error::DimensionMismatch {
            what: "number of areas",
            expected: topo.n_faces(),
            got: areas.len(),
        });
    }
    dense_matrix(topo, Y, Kind::Length, areas)
}

fn dense_matrix(topo: &Topology, Y: MatRef<'_, f64>, kind: Kind, areas: &[f64]) -> Result<Mat<f64>> {
    if Y.nrows() != topo.n_vertices() {
        return Err(Error::DimensionMismatch {
            what: "basis rows",
            expected: topo.n_vertices(),
            got: Y.nrows(),
        });
    }
    let k = Y.ncols();
    let cols = match kind {
        Kind::Area => topo.n_faces(),
        Kind::Length => topo.n_edges(),
    };
    let rows = k * (k + 1) / 2;
    if (rows as f64) * (cols as f64) > 5e7 {
        return Err(Error::InvalidParameter {
            name: "k",
            value: k as f64,
            reason: "dense truncated matrix too large (more than 5e7 entries)",
        });
    }
    let free = vec![true; cols];
    let op = TruncOp { topo, Y, kind, areas, free: &free, reg: None };
    let columns: Vec<Vec<f64>> = (0..cols)
        .into_par_iter()
        .map(|c| {
            let mut e = vec![0.0; cols];
            e[c] = 1.0;
            let P = op.data(&e);
            let mut out = Vec::with_capacity(rows);
            for j in 0..k {
                for i in 0..=j {
                    out.push(if i == j { P[(i, j)] } else { std::f64::consts::SQRT_2 * P[(i, j)] });
                }
            }
            out
        })
        .collect();
    Ok(Mat::from_fn(rows, cols, |r, c| columns[c][r]))
}
