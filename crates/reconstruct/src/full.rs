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
//! Both are solved by [`crate::lsq`]'s corrected semi-normal equations with rank detection.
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
use crate::lsq::{self, LsqInfo, LsqOptions, RowMatrix};
use crate::topology::{NO_FACE, Topology};
use faer::MatRef;
use faer::sparse::{SparseColMat, SparseColMatRef};
use opsurf_mesh_io::TriMesh;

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
    let rhs: Vec<f64> = diag.into_iter().chain(off).collect();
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
    for _ in 0..4 {
        let mut rows = G.rows.clone();
        rows.extend(fe.iter().zip(a).map(|(f, &at)| {
            let xs = f.map(|e| x[e as usize]);
            (0..3)
                .map(|k| (f[k] as usize, (xs[(k + 1) % 3] + xs[(k + 2) % 3] - xs[k]) / (16.0 * at * at)))
                .collect()
        }));
        let J = RowMatrix { n_cols: G.n_cols, rows };
        let (dx, _) = lsq::solve("length (Heron-augmented)", &J, &r, &vec![0.0; x.len()], &opts)?;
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
