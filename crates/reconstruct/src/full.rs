//! Full-basis recovery (spec §3.3): triangle areas from the area-based shape difference and
//! squared edge lengths from the conformal one, by two sparse linear systems.
//!
//! With `S_A = A_M V = Fᵀ A_N F` (the target mass in the base's vertex numbering):
//! * **area system** `B a = vech(S_A)`: one row per stored entry `i ≤ j` of the pattern,
//!   `B_{(i,i),T} = 1/6` for `i ∈ T`, `B_{(i,j),T} = 1/12` for the faces of edge ij
//!   (FEM mass, spec §1.2); over-determined `(n + |E|) × m`;
//! * **length system** `G(a) x = (S_W)_{ij, e ∈ E}` with `S_W = A_M R` (L²-referenced) or
//!   `W_M D_C` (Rustamov): row e gets `+1/(8 a_T)` on `x_e` and `−1/(8 a_T)` on the two other
//!   edges of each face T of e; square `|E| × |E|`.
//!
//! The area system is first solved locally in O(m) from its edge equations ([`local_areas`]:
//! seeds at odd-degree vertices and boundary edges, propagation across edges, the null
//! direction of a 2-colourable closed component found combinatorially); the answer is kept
//! when it satisfies the whole system to `1e-12` relative residual, which exact operators do
//! (1e-16–1e-15). Otherwise, and always for the lengths, the system is solved by
//! [`crate::lsq`]'s corrected semi-normal equations with rank detection. Measured on the
//! benchmark tori: `recover_areas` 305 ms → 3.9 ms at 5k, 4.4 s → 40 ms at 50k, 159 ms at
//! 200k (linear), against the sparse factorisation's n^1.5.
//! The lengths are then refined by Gauss–Newton on G stacked with the Heron equations of the
//! recovered areas (`16 a_T² = 2(x₀x₁ + x₁x₂ + x₂x₀) − (x₀² + x₁² + x₂²)`): G alone is badly
//! conditioned on meshes with slivers (σ_min/σ_max ≈ 2e-7 on the Sumner lion, whose face areas
//! span 6.8e-8 … 1.2e-3), where the rounding of the operator entries alone costs 1e-7 relative
//! error; the stacked system brings every Sumner pose to ≤ 1.2e-13.
//! The octahedron (all vertex degrees even) has a one-dimensional area null space
//! (alternating ±1 over the face 2-colouring): the answer is completed by the prior
//! (`s · a_M`, s the total-area ratio, which the data determine exactly) or an error is
//! returned, as [`LsqOptions::rank_policy`] says.
//!
//! For a vertex bijection F (p2p map), `A_M V` is already expressed in the base's vertex
//! numbering, so the recovered areas and lengths are those of the target faces and edges that
//! correspond to the base's faces and edges; F itself is not needed.

use crate::error::{Error, Result, check_finite};
use crate::lsq::{self, LsqInfo, LsqOptions, RankPolicy, RowMatrix};
use crate::topology::{NO_FACE, Topology};
use faer::MatRef;
use faer::sparse::{SparseColMat, SparseColMatRef};
use opsurf_mesh_io::TriMesh;
use std::collections::VecDeque;

/// A full-basis (n × n) shape-difference operator.
#[derive(Clone, Copy, Debug)]
pub enum FullOperator<'a> {
    /// The operator itself as a dense n × n matrix (V, R or D_C).
    Dense(MatRef<'a, f64>),
    /// Its numerator `S = Fᵀ O_N F` (sparse, both triangles stored): `V = A_M⁻¹ S`,
    /// `R = A_M⁻¹ S`, `D_C = W_M⁺ S`. This is how a full-basis operator is best stored.
    Numerator(SparseColMatRef<'a, usize, f64>),
}

/// Which conformal operator the length recovery receives (spec §3.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum ConformalKind {
    /// `R = A_M⁻¹ Fᵀ W_N F` (L²-referenced; the thesis' "slightly modified" definition as we
    /// reconstruct it). Identity map: `R = A_M⁻¹ W_M`.
    #[default]
    L2,
    /// Rustamov's `D_C = W_M⁺ Fᵀ W_N F`. Identity map: `D_C = P_0`.
    Rustamov,
}

/// The result of [`recover_areas`].
#[derive(Clone, Debug)]
pub struct AreaRecovery {
    /// Recovered target areas a (m, per base face).
    pub areas: Vec<f64>,
    /// Solver report (rank, residual).
    pub info: LsqInfo,
    /// Faces whose recovered area is not positive.
    pub non_positive: Vec<usize>,
}

/// The result of [`recover_lengths`].
#[derive(Clone, Debug)]
pub struct LengthRecovery {
    /// Recovered squared edge lengths x (|E|, per base edge, see [`Topology::edges`]).
    pub squared_lengths: Vec<f64>,
    /// Solver report.
    pub info: LsqInfo,
    /// Edges whose recovered squared length is not positive.
    pub non_positive: Vec<usize>,
    /// Faces violating the triangle inequality with the recovered lengths.
    pub triangle_violations: Vec<usize>,
    /// `max_T |Heron(x)_T − a_T| / max a`: consistency of the two recoveries (not enforced).
    pub heron_deviation: f64,
}

/// The values of `S = A_M V` (or `W_M D`) at the stored entries of the base pattern:
/// `(diag[i], off[e])`.
pub(crate) fn numerator_entries(
    topo: &Topology,
    left: &SparseColMat<usize, f64>,
    op: FullOperator<'_>,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let n = topo.n_vertices();
    let get_sparse = |S: SparseColMatRef<'_, usize, f64>, i: usize, j: usize| -> f64 {
        let rows = S.row_idx_of_col_raw(j);
        let vals = S.val_of_col(j);
        rows.iter().zip(vals).filter(|(r, _)| **r == i).map(|(_, v)| *v).sum()
    };
    match op {
        FullOperator::Numerator(S) => {
            if S.nrows() != n || S.ncols() != n {
                return Err(Error::DimensionMismatch {
                    what: "operator numerator size",
                    expected: n,
                    got: S.nrows(),
                });
            }
            check_finite("operator numerator", S.val())?;
            let diag = (0..n).map(|i| get_sparse(S, i, i)).collect();
            let off = topo
                .edges()
                .iter()
                .map(|&[i, j]| {
                    0.5 * (get_sparse(S, i as usize, j as usize) + get_sparse(S, j as usize, i as usize))
                })
                .collect();
            Ok((diag, off))
        }
        FullOperator::Dense(V) => {
            if V.nrows() != n || V.ncols() != n {
                return Err(Error::DimensionMismatch {
                    what: "full-basis operator size",
                    expected: n,
                    got: V.nrows(),
                });
            }
            for j in 0..n {
                for i in 0..n {
                    let v = V[(i, j)];
                    if !v.is_finite() {
                        return Err(Error::NonFinite {
                            what: "full-basis operator",
                            index: i * n + j,
                            value: v,
                        });
                    }
                }
            }
            // (L V)_ij = Σ_l L_il V_lj with L symmetric: row i of L = column i.
            let entry = |i: usize, j: usize| -> f64 {
                let rows = left.row_idx_of_col_raw(i);
                let vals = left.val_of_col(i);
                rows.iter().zip(vals).map(|(&l, &a)| a * V[(l, j)]).sum()
            };
            let diag = (0..n).map(|i| entry(i, i)).collect();
            let off = topo
                .edges()
                .iter()
                .map(|&[i, j]| 0.5 * (entry(i as usize, j as usize) + entry(j as usize, i as usize)))
                .collect();
            Ok((diag, off))
        }
    }
}

/// The area system B ((n + |E|) × m): rows in the order diagonal entries, then edges.
pub(crate) fn area_system(topo: &Topology) -> RowMatrix {
    let n = topo.n_vertices();
    let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for (t, f) in topo.faces().iter().enumerate() {
        for &v in f {
            rows[v as usize].push((t, 1.0 / 6.0));
        }
    }
    for ef in topo.edge_faces() {
        rows.push(ef.iter().filter(|&&t| t != NO_FACE).map(|&t| (t as usize, 1.0 / 12.0)).collect());
    }
    RowMatrix { n_cols: topo.n_faces(), rows }
}

/// The length system G(a) (|E| × |E|) of spec §3.3 for areas `a`.
pub(crate) fn length_system(topo: &Topology, a: &[f64]) -> RowMatrix {
    let fe = topo.face_edges();
    let rows = topo
        .edge_faces()
        .iter()
        .enumerate()
        .map(|(e, ef)| {
            let mut row: Vec<(usize, f64)> = Vec::with_capacity(5);
            for &t in ef.iter().filter(|&&t| t != NO_FACE) {
                let w = 1.0 / (8.0 * a[t as usize]);
                for &f in &fe[t as usize] {
                    let f = f as usize;
                    let v = if f == e { w } else { -w };
                    match row.iter_mut().find(|(c, _)| *c == f) {
                        Some(entry) => entry.1 += v,
                        None => row.push((f, v)),
                    }
                }
            }
            row
        })
        .collect();
    RowMatrix { n_cols: topo.n_edges(), rows }
}

/// Largest relative residual `‖B a − b‖ / ‖b‖` at which [`recover_areas`] accepts the local
/// solution of [`local_areas`] (exact operators reach 1e-16–1e-15).
const LOCAL_RESIDUAL: f64 = 1e-12;

/// The areas determined by the edge equations alone, in O(m): `a_T = 12 S_e` for the face T
/// of a boundary edge e, `a_T + a_T' = 12 S_e` for an interior edge between T and T', and,
/// around an interior vertex of odd degree d with faces `T_0 … T_{d−1}` and spokes
/// `e_k = T_k ∩ T_{k+1}`, `a_{T_0} = ½ Σ_j (−1)^j 12 S_{e_j}` (the spoke equations alternate
/// back to T_0). Every face next to an odd vertex or a boundary edge is a seed; the others
/// follow across edges, breadth first from all seeds at once (short paths keep the rounding
/// small).
///
/// A connected component without a seed (closed, every vertex degree even) is solved with a
/// free value t at one face: `a_T = α_T + σ_T t`, `σ = ±1` alternating across edges. An edge
/// whose faces have equal σ (an odd cycle of the dual graph) fixes t. Otherwise the dual is
/// bipartite, σ is a null direction of the whole area system (edge sums and the even fans'
/// sums are unchanged), and t is chosen so that the answer agrees with `prior` along it, as
/// the least squares of [`crate::lsq`] do. Returns the areas and those null directions (unit
/// vectors).
///
/// The diagonal equations are not used; [`recover_areas`] checks the result against the whole
/// system.
pub(crate) fn local_areas(topo: &Topology, off: &[f64], prior: &[f64]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let (n, m) = (topo.n_vertices(), topo.n_faces());
    let (faces, face_edges, edge_faces, edges) =
        (topo.faces(), topo.face_edges(), topo.edge_faces(), topo.edges());
    let sum = |e: usize| 12.0 * off[e];
    let across = |e: usize, t: usize| -> Option<usize> {
        let ef = edge_faces[e];
        if ef.contains(&NO_FACE) {
            return None;
        }
        Some(if ef[0] as usize == t { ef[1] } else { ef[0] } as usize)
    };
    let mut area = vec![f64::NAN; m];
    let mut queue = VecDeque::new();
    for (e, ef) in edge_faces.iter().enumerate() {
        let t = match *ef {
            [t, NO_FACE] | [NO_FACE, t] => t,
            _ => continue,
        };
        if t != NO_FACE && area[t as usize].is_nan() {
            area[t as usize] = sum(e);
            queue.push_back(t as usize);
        }
    }
    // The fans of the odd interior vertices.
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (t, f) in faces.iter().enumerate() {
        for &v in f {
            incident[v as usize].push(t as u32);
        }
    }
    let spoke_of = |t: usize, v: u32, not: usize| -> Option<usize> {
        face_edges[t].iter().map(|&e| e as usize).find(|&e| e != not && edges[e].contains(&v))
    };
    for (v, fan) in incident.iter().enumerate() {
        if fan.len() % 2 == 0 || fan.iter().any(|&t| !area[t as usize].is_nan()) {
            continue;
        }
        let v = v as u32;
        let t0 = fan[0] as usize;
        let Some(mut e) = spoke_of(t0, v, usize::MAX) else { continue };
        let (mut ring, mut spokes, mut t) = (vec![t0], Vec::with_capacity(fan.len()), t0);
        let closed = loop {
            let Some(next) = across(e, t) else { break false };
            spokes.push(e);
            if next == t0 {
                break true;
            }
            if ring.len() == fan.len() {
                break false;
            }
            ring.push(next);
            match spoke_of(next, v, e) {
                Some(e2) => (t, e) = (next, e2),
                None => break false,
            }
        };
        if !closed || ring.len() != fan.len() {
            continue;
        }
        let alternating: f64 =
            spokes.iter().enumerate().map(|(j, &e)| if j % 2 == 0 { sum(e) } else { -sum(e) }).sum();
        let mut a = 0.5 * alternating;
        for (&t, &e) in ring.iter().zip(&spokes) {
            area[t] = a;
            queue.push_back(t);
            a = sum(e) - a;
        }
    }
    let mut sign = vec![0.0_f64; m];
    // Breadth-first propagation across interior edges; returns the faces it reached.
    let spread = |area: &mut [f64], sign: &mut [f64], queue: &mut VecDeque<usize>| {
        let mut reached = Vec::new();
        while let Some(t) = queue.pop_front() {
            reached.push(t);
            for &e in &face_edges[t] {
                if let Some(g) = across(e as usize, t)
                    && area[g].is_nan()
                {
                    area[g] = sum(e as usize) - area[t];
                    sign[g] = -sign[t];
                    queue.push_back(g);
                }
            }
        }
        reached
    };
    spread(&mut area, &mut sign, &mut queue);
    // Components without a seed: a free value at their first face.
    let mut null_vectors = Vec::new();
    for t0 in 0..m {
        if !area[t0].is_nan() {
            continue;
        }
        area[t0] = 0.0;
        sign[t0] = 1.0;
        queue.push_back(t0);
        let component = spread(&mut area, &mut sign, &mut queue);
        let odd_cycle = component.iter().find_map(|&t| {
            face_edges[t].iter().find_map(|&e| {
                let g = across(e as usize, t)?;
                (sign[g] == sign[t]).then(|| (sum(e as usize) - area[t] - area[g]) / (2.0 * sign[t]))
            })
        });
        let value = odd_cycle.unwrap_or_else(|| {
            component.iter().map(|&t| sign[t] * (prior[t] - area[t])).sum::<f64>() / component.len() as f64
        });
        if odd_cycle.is_none() {
            let norm = (component.len() as f64).sqrt();
            let mut z = vec![0.0; m];
            for &t in &component {
                z[t] = sign[t] / norm;
            }
            null_vectors.push(z);
        }
        for &t in &component {
            area[t] += sign[t] * value;
        }
    }
    (area, null_vectors)
}

/// Checks the base mesh: every face of positive area.
pub(crate) fn base_areas(topo: &Topology, base: &TriMesh) -> Result<Vec<f64>> {
    let a = topo.areas(base.positions());
    if let Some((face, &area)) = a.iter().enumerate().find(|(_, a)| !(**a > 0.0)) {
        return Err(Error::DegenerateFace { face, area });
    }
    Ok(a)
}

/// Recovers the target triangle areas from the full-basis area-based shape difference
/// `V = A_M⁻¹ Fᵀ A_N F` (spec §3.3 step 1).
///
/// `topo` must be the topology of `base`. The prior (used only along null directions) is
/// `s · a_M` with `s = 1ᵀ S 1 / 1ᵀ A_M 1`, the exact total-area ratio.
///
/// # Errors
/// [`Error::DimensionMismatch`], [`Error::NonFinite`] for bad operators,
/// [`Error::DegenerateFace`] for a zero-area base face, [`Error::RankDeficient`] under
/// [`crate::RankPolicy::Error`], [`Error::Factorization`].
pub fn recover_areas(
    topo: &Topology,
    base: &TriMesh,
    V: FullOperator<'_>,
    options: &LsqOptions,
) -> Result<AreaRecovery> {
    let a_M = base_areas(topo, base)?;
    let A_M = topo.mass_from_areas(&a_M);
    let (diag, off) = numerator_entries(topo, &A_M, V)?;
    let total: f64 = diag.iter().sum::<f64>() + 2.0 * off.iter().sum::<f64>();
    let s = total / a_M.iter().sum::<f64>();
    let prior: Vec<f64> = a_M.iter().map(|a| s * a).collect();
    let B = area_system(topo);
    let (local, null_vectors) = local_areas(topo, &off, &prior);
    let rhs: Vec<f64> = diag.into_iter().chain(off).collect();
    // Consistent data (every exact operator): the local solution solves the whole system and
    // is the least-squares solution (completed by the prior along the null directions);
    // otherwise (noise) the sparse least squares decide.
    let relative_residual = B.relative_residual(&local, &rhs);
    if relative_residual <= LOCAL_RESIDUAL {
        let (m, null_dim) = (topo.n_faces(), if options.detect_rank { null_vectors.len() } else { 0 });
        if null_dim > 0 && options.rank_policy == RankPolicy::Error {
            return Err(Error::RankDeficient { system: "area", null_dim, unknowns: m, ratio: 0.0 });
        }
        let non_positive = local.iter().enumerate().filter(|(_, a)| !(**a > 0.0)).map(|(t, _)| t).collect();
        let info = LsqInfo {
            n_equations: B.rows.len(),
            n_unknowns: m,
            null_dim,
            sigma_ratio: f64::NAN,
            null_vectors: if options.detect_rank { null_vectors } else { Vec::new() },
            refinements: 0,
            relative_residual,
            shift: 0.0,
            local: true,
        };
        return Ok(AreaRecovery { areas: local, info, non_positive });
    }
    let (areas, info) = lsq::solve("area", &B, &rhs, &prior, options)?;
    let non_positive = areas.iter().enumerate().filter(|(_, a)| !(**a > 0.0)).map(|(t, _)| t).collect();
    Ok(AreaRecovery { areas, info, non_positive })
}

/// Recovers the target squared edge lengths from the full-basis conformal operator and the
/// target areas (spec §3.3 step 2): `G(a) x = (S_W)_{ij}`, then Gauss–Newton steps on G stacked
/// with the Heron equations of `areas` (see the module docs).
///
/// `areas` are the target areas (from [`recover_areas`]); non-positive ones are clamped to
/// `1e-12 · max a` before building G (spec §8.4), which makes the answer inexact there.
/// The prior (null directions only) is `s · x_M`, `s = Σ a / Σ a_M`.
///
/// # Errors
/// As [`recover_areas`]; [`Error::DimensionMismatch`] for `areas.len() != m`.
pub fn recover_lengths(
    topo: &Topology,
    base: &TriMesh,
    areas: &[f64],
    R: FullOperator<'_>,
    kind: ConformalKind,
    options: &LsqOptions,
) -> Result<LengthRecovery> {
    if areas.len() != topo.n_faces() {
        return Err(Error::DimensionMismatch {
            what: "number of areas",
            expected: topo.n_faces(),
            got: areas.len(),
        });
    }
    check_finite("areas", areas)?;
    let a_M = base_areas(topo, base)?;
    let left = match kind {
        ConformalKind::L2 => topo.mass_from_areas(&a_M),
        ConformalKind::Rustamov => {
            let x_M = topo.squared_lengths(base.positions());
            topo.stiffness_from_weights(&topo.cot_weights(&x_M, &a_M))
        }
    };
    let (_, off) = numerator_entries(topo, &left, R)?;
    // W_ij = −w_e and w_e = Σ_T (x_o1 + x_o2 − x_e)/(8 a_T): G x = W_ij with G's sign above.
    let amax = areas.iter().cloned().fold(0.0, f64::max);
    let a: Vec<f64> = areas.iter().map(|&v| v.max(1e-12 * amax)).collect();
    let G = length_system(topo, &a);
    let x_M = topo.squared_lengths(base.positions());
    let s = a.iter().sum::<f64>() / a_M.iter().sum::<f64>();
    let prior: Vec<f64> = x_M.iter().map(|x| s * x).collect();
    let (mut x, mut info) = lsq::solve("length", &G, &off, &prior, options)?;
    heron_refinement(topo, &G, &off, &a, &mut x, &mut info, options)?;
    let non_positive = x.iter().enumerate().filter(|(_, v)| !(**v > 0.0)).map(|(e, _)| e).collect();
    let heron = topo.heron_areas(&x);
    let triangle_violations = heron.iter().enumerate().filter(|(_, h)| h.is_none()).map(|(t, _)| t).collect();
    let heron_deviation =
        heron.iter().zip(areas).map(|(h, a)| h.map_or(f64::INFINITY, |h| (h - a).abs())).fold(0.0, f64::max)
            / amax.max(f64::MIN_POSITIVE);
    Ok(LengthRecovery { squared_lengths: x, info, non_positive, triangle_violations, heron_deviation })
}

/// Gauss–Newton refinement of the squared lengths on the length system stacked with the Heron
/// equations of the known areas, `f_T(x) = (Q_T(x) − 16 a_T²)/(32 a_T²) = 0`,
/// `Q_T = 2(x₀x₁ + x₁x₂ + x₂x₀) − (x₀² + x₁² + x₂²)` (= 16 Heron², so `f_T ≈ (Heron − a)/a`),
/// `∂f_T/∂x_e = (x_o1 + x_o2 − x_e)/(16 a_T²)`, the same scale as G's `±1/(8 a_T)`.
///
/// G alone is badly conditioned on meshes with slivers (σ_min/σ_max ≈ 2e-7 after column
/// scaling on the Sumner lion: rounding of the operator entries alone gives 1e-7 relative
/// error in x); the areas, recovered to 1e-15 by the well-conditioned area system, pin one
/// combination of each face's lengths and remove those near-null directions. For exact data
/// both systems have the same solution; for inconsistent data this is the least-squares
/// compromise of both. Steps stop when they no longer shrink; a step that raises the
/// stacked residual is not taken.
fn heron_refinement(
    topo: &Topology,
    G: &RowMatrix,
    off: &[f64],
    a: &[f64],
    x: &mut [f64],
    info: &mut LsqInfo,
    options: &LsqOptions,
) -> Result<()> {
    let fe = topo.face_edges();
    let residual = |x: &[f64]| -> Vec<f64> {
        let mut r: Vec<f64> = G.apply(x).iter().zip(off).map(|(g, b)| b - g).collect();
        r.extend(fe.iter().zip(a).map(|(f, &at)| {
            let [p, q, s] = f.map(|e| x[e as usize]);
            let Q = 2.0 * (p * q + q * s + s * p) - (p * p + q * q + s * s);
            -(Q - 16.0 * at * at) / (32.0 * at * at)
        }));
        r
    };
    let norm = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>().sqrt();
    let opts = LsqOptions { detect_rank: false, ..*options };
    let mut r = residual(x);
    let mut rn = norm(&r);
    let mut prev_step = f64::INFINITY;
    // The first step's factor preconditions the later steps: their Jacobians differ from it
    // only through the Heron rows at a point that moved by the first step's small correction.
    let mut factored: Option<lsq::Factored> = None;
    for _ in 0..4 {
        let mut rows = G.rows.clone();
        rows.extend(fe.iter().zip(a).map(|(f, &at)| {
            let xs = f.map(|e| x[e as usize]);
            (0..3)
                .map(|k| (f[k] as usize, (xs[(k + 1) % 3] + xs[(k + 2) % 3] - xs[k]) / (16.0 * at * at)))
                .collect()
        }));
        let J = RowMatrix { n_cols: G.n_cols, rows };
        let (dx, _, made) = lsq::solve_with(
            "length (Heron-augmented)",
            &J,
            &r,
            &vec![0.0; x.len()],
            &opts,
            factored.as_ref(),
        )?;
        factored = factored.or(made);
        let xn: Vec<f64> = x.iter().zip(&dx).map(|(v, d)| v + d).collect();
        let r_new = residual(&xn);
        let rn_new = norm(&r_new);
        let step = norm(&dx);
        if !(rn_new <= rn) || !(step < prev_step) {
            break;
        }
        x.copy_from_slice(&xn);
        (r, rn, prev_step) = (r_new, rn_new, step);
        info.refinements += 1;
        if step <= 4.0 * f64::EPSILON * norm(x) {
            break;
        }
    }
    info.relative_residual = G.relative_residual(x, off);
    Ok(())
}
