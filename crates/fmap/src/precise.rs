//! Precise (vertex-to-triangle) point maps: every vertex of shape 2 is sent to a point inside
//! a triangle of shape 1, given by barycentric weights (Ezuz & Ben-Chen 2017, "Deblurring and
//! denoising of maps between shapes"; spec §2.2, §2.3).
//!
//! # Math
//!
//! A point `p = Σ_i w_i x_i` of a triangle `(x_0, x_1, x_2)` of shape 1 (`w ≥ 0`, `Σ w = 1`)
//! carries the linearly interpolated basis values `Φ1(p) = Σ_i w_i Φ1(x_i)`. The map `T_21`
//! sends vertex y to such a point; its matrix `Π_21` (n2 × n1) has the three weights in row y,
//! and as for vertex maps `C_12 = Φ2ᵀ A2 Π_21 Φ1` ([`p2p_to_fmap_precise`]).
//!
//! [`fmap_to_p2p_precise`] inverts a functional map the same way as [`crate::fmap_to_p2p`],
//! but minimises over all points of the surface instead of its vertices: for each vertex y, the
//! point p of shape 1 whose embedding `emb1(p)` (linear in each triangle) is closest to
//! `emb2(y)`, with the embeddings of [`crate::P2pMethod`]:
//! standard `emb1 = Φ1 C_12ᵀ`, `emb2 = Φ2`, or adjoint `emb1 = Φ1`, `emb2 = Φ2 C_12`, the
//! latter being Ezuz & Ben-Chen's deblurring condition `Π_21 Φ1 ≈ Φ2 C_12` row by row.
//! The closest point of an embedded triangle is computed exactly (the projection onto a
//! triangle in `R^d` from inner products only: the interior, an edge or a vertex).
//!
//! Triangles searched: those incident to the `n_candidates` nearest vertices of `emb2(y)`
//! (default 8). The nearest vertex is always among them, so the embedding residual of the
//! precise map is never larger than the vertex map's; it is the exact minimiser over the
//! surface whenever the minimising triangle touches one of those vertices (always in practice
//! for smooth maps; a tiny far-away triangle could in principle be missed).

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par, get_global_parallelism};
use opsurf_mesh_io::TriMesh;
use rayon::prelude::*;

use crate::types::{check_finite, mismatch};
use crate::{Error, FunctionalMap, P2pMethod, PointMap, Result, ShapeBasis};

/// Queries per tile of the k-nearest search.
const TILE: usize = 256;

/// A precise map `T_21`: every vertex y of shape 2 goes to the point
/// `Σ_i weights[y][i] · x_{triangles[y][i]}` of shape 1.
///
/// Invariants: n2 ≥ 1 rows, every index `< n1`, weights finite, non-negative, summing to 1
/// (to 1e-12, then renormalised).
#[derive(Clone, Debug, PartialEq)]
pub struct PrecisePointMap {
    triangles: Vec<[u32; 3]>,
    weights: Vec<[f64; 3]>,
    n1: usize,
}

impl PrecisePointMap {
    /// Wraps per-vertex triangles (vertices of shape 1) and barycentric weights.
    ///
    /// # Errors
    /// [`Error::Empty`], [`Error::CorrespondenceLength`] for lists of different lengths,
    /// [`Error::VertexOutOfRange`] for an index `≥ n1`, [`Error::InvalidParameter`] for a
    /// negative, non-finite or non-normalised weight row.
    pub fn new(triangles: Vec<[u32; 3]>, weights: Vec<[f64; 3]>, n1: usize) -> Result<Self> {
        if triangles.is_empty() || n1 == 0 {
            return Err(Error::Empty { what: "precise point map" });
        }
        if triangles.len() != weights.len() {
            return Err(Error::CorrespondenceLength {
                what: "triangles vs weights",
                left: triangles.len(),
                right: weights.len(),
            });
        }
        let mut weights = weights;
        for (row, (t, w)) in triangles.iter().zip(weights.iter_mut()).enumerate() {
            if let Some(&vertex) = t.iter().find(|&&v| v as usize >= n1) {
                return Err(Error::VertexOutOfRange { what: "precise map triangle", row, vertex, n: n1 });
            }
            let s: f64 = w.iter().sum();
            if w.iter().any(|x| !x.is_finite() || *x < -1e-12) || (s - 1.0).abs() > 1e-9 {
                return Err(Error::InvalidParameter {
                    name: "barycentric weight row sum",
                    value: s,
                    expected: "finite non-negative weights summing to 1",
                });
            }
            for x in w.iter_mut() {
                *x = x.max(0.0) / s;
            }
        }
        Ok(Self { triangles, weights, n1 })
    }

    /// A vertex map seen as a precise map (weight 1 on the image vertex).
    #[must_use]
    pub fn from_point_map(T_21: &PointMap) -> Self {
        Self {
            triangles: T_21.T_21().iter().map(|&x| [x, x, x]).collect(),
            weights: vec![[1.0, 0.0, 0.0]; T_21.n2()],
            n1: T_21.n1(),
        }
    }

    /// The vertices of shape 1 spanning the image triangle of each vertex of shape 2.
    #[must_use]
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The barycentric weights of each image point.
    #[must_use]
    pub fn weights(&self) -> &[[f64; 3]] {
        &self.weights
    }

    /// Vertices of shape 1.
    #[must_use]
    pub fn n1(&self) -> usize {
        self.n1
    }

    /// Vertices of shape 2 (rows).
    #[must_use]
    pub fn n2(&self) -> usize {
        self.triangles.len()
    }

    /// The vertex map that sends y to the vertex of largest weight (smallest index on ties).
    ///
    /// # Errors
    /// Never in practice (the invariants hold); kept fallible for the `PointMap` checks.
    pub fn to_point_map(&self) -> Result<PointMap> {
        let T = self
            .triangles
            .iter()
            .zip(&self.weights)
            .map(|(t, w)| {
                let mut best = 0;
                for i in 1..3 {
                    if w[i] > w[best] || (w[i] == w[best] && t[i] < t[best]) {
                        best = i;
                    }
                }
                t[best]
            })
            .collect();
        PointMap::new(T, self.n1)
    }

    /// The image points in 3D, `Σ_i w_i x_i` with the positions of shape 1.
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] when `mesh1` does not have n1 vertices.
    pub fn positions(&self, mesh1: &TriMesh) -> Result<Vec<[f64; 3]>> {
        if mesh1.n_vertices() != self.n1 {
            return Err(mismatch(
                "PrecisePointMap::positions",
                "map (n2 × n1)",
                (self.n2(), self.n1),
                "mesh1",
                (mesh1.n_vertices(), 3),
            ));
        }
        let p = mesh1.positions();
        Ok(self
            .triangles
            .iter()
            .zip(&self.weights)
            .map(|(t, w)| {
                let mut x = [0.0; 3];
                for i in 0..3 {
                    for (c, xc) in x.iter_mut().enumerate() {
                        *xc += w[i] * p[t[i] as usize][c];
                    }
                }
                x
            })
            .collect())
    }
}

/// Options of [`fmap_to_p2p_precise`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreciseConfig {
    /// The embeddings (default [`P2pMethod::Standard`], as [`crate::fmap_to_p2p`]).
    pub method: P2pMethod,
    /// Nearest vertices whose incident triangles are searched (default 8, at least 1).
    pub n_candidates: usize,
}

impl Default for PreciseConfig {
    fn default() -> Self {
        Self { method: P2pMethod::Standard, n_candidates: 8 }
    }
}

/// The report of [`fmap_to_p2p_precise`].
#[derive(Clone, Debug, PartialEq)]
pub struct PreciseInfo {
    /// Per vertex of shape 2, the squared embedding distance `‖emb1(T_21(y)) − emb2(y)‖²` of
    /// the precise map.
    pub sq_dist: Vec<f64>,
    /// Per vertex of shape 2, the squared embedding distance to the nearest vertex (the vertex
    /// map's residual); `sq_dist ≤ vertex_sq_dist` everywhere.
    pub vertex_sq_dist: Vec<f64>,
    /// Vertices of shape 2 whose image is strictly inside a triangle or an edge (not a vertex).
    pub n_off_vertex: usize,
}

/// The precise point map `T_21` (vertices of shape 2 → points of shape 1) of `C_12` (k2 × k1):
/// for each vertex y, the closest point to `emb2(y)` over the embedded triangles of `mesh1`
/// incident to the nearest vertices.
///
/// The embeddings are those of [`P2pMethod`] (standard `emb1 = Φ1 C_12ᵀ`, `emb2 = Φ2`;
/// adjoint `emb1 = Φ1`, `emb2 = Φ2 C_12`, Ezuz & Ben-Chen's `Π_21 Φ1 ≈ Φ2 C_12`), linear inside
/// each triangle. The triangles searched are those incident to the `n_candidates` nearest
/// vertices of `emb2(y)`; the nearest vertex is among them, so the residual never exceeds the
/// vertex map's, and it is the exact minimiser over the surface whenever the minimising
/// triangle touches one of those vertices. The closest point of each embedded triangle is
/// exact (interior, edge or vertex). Parallel over vertices of shape 2; deterministic.
///
/// # Errors
/// [`Error::ShapeMismatch`] when `mesh1` does not have the vertices of `basis1`,
/// [`Error::BasisTooSmall`], [`Error::InvalidParameter`] for `n_candidates = 0`.
pub fn fmap_to_p2p_precise(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    mesh1: &TriMesh,
    config: &PreciseConfig,
) -> Result<(PrecisePointMap, PreciseInfo)> {
    if mesh1.n_vertices() != basis1.n_vertices() {
        return Err(mismatch(
            "fmap_to_p2p_precise",
            "mesh1",
            (mesh1.n_vertices(), 3),
            "Phi1",
            basis1.Phi().shape(),
        ));
    }
    if config.n_candidates == 0 {
        return Err(Error::InvalidParameter { name: "n_candidates", value: 0.0, expected: "at least 1" });
    }
    let C = C_12.C_12();
    let (k2, k1) = C.shape();
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    let par = get_global_parallelism();
    let (emb1, emb2) = match config.method {
        P2pMethod::Standard => {
            let mut e1 = Mat::<f64>::zeros(Phi1.nrows(), k2);
            matmul(e1.as_mut(), Accum::Replace, Phi1, C.transpose(), 1.0, par);
            (e1, Phi2.to_owned())
        }
        P2pMethod::Adjoint => {
            let mut e2 = Mat::<f64>::zeros(Phi2.nrows(), k1);
            matmul(e2.as_mut(), Accum::Replace, Phi2, C, 1.0, par);
            (Phi1.to_owned(), e2)
        }
    };
    project_to_triangles(emb1.as_ref(), mesh1.faces(), emb2.as_ref(), config.n_candidates)
}

/// For each row of `queries` (m × d), the closest point over the triangles `faces` of the
/// point set `points` (n × d) incident to its `n_candidates` nearest points.
fn project_to_triangles(
    points: MatRef<'_, f64>,
    faces: &[[u32; 3]],
    queries: MatRef<'_, f64>,
    n_candidates: usize,
) -> Result<(PrecisePointMap, PreciseInfo)> {
    let (n, d) = points.shape();
    check_finite("embedding of shape 1", points)?;
    check_finite("embedding of shape 2", queries)?;
    // Vertex → incident faces (CSR).
    let mut start = vec![0usize; n + 1];
    for f in faces {
        for &v in f {
            start[v as usize + 1] += 1;
        }
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut incident = vec![0u32; start[n]];
    for (fi, f) in faces.iter().enumerate() {
        for &v in f {
            incident[fill[v as usize]] = fi as u32;
            fill[v as usize] += 1;
        }
    }
    let p_rows: Vec<f64> = (0..n).flat_map(|i| (0..d).map(move |l| points[(i, l)])).collect();
    let m = queries.nrows();
    let q_rows: Vec<f64> = (0..m).flat_map(|j| (0..d).map(move |l| queries[(j, l)])).collect();
    let knn = k_nearest(points, queries, &p_rows, &q_rows, n_candidates.min(n));
    let rows: Vec<([u32; 3], [f64; 3], f64, f64)> = (0..m)
        .into_par_iter()
        .map(|j| {
            let q = &q_rows[j * d..(j + 1) * d];
            let (v0, d0) = knn[j][0];
            let mut best = ([v0, v0, v0], [1.0, 0.0, 0.0], d0);
            let mut seen: Vec<u32> = Vec::new();
            for &(v, _) in &knn[j] {
                for &f in &incident[start[v as usize]..start[v as usize + 1]] {
                    if seen.contains(&f) {
                        continue;
                    }
                    seen.push(f);
                    let t = faces[f as usize];
                    let row = |i: u32| &p_rows[i as usize * d..(i as usize + 1) * d];
                    let (w, dist) = closest_on_triangle(q, row(t[0]), row(t[1]), row(t[2]));
                    if dist < best.2 {
                        best = (t, w, dist);
                    }
                }
            }
            (best.0, best.1, best.2, d0)
        })
        .collect();
    let mut triangles = Vec::with_capacity(m);
    let mut weights = Vec::with_capacity(m);
    let mut sq_dist = Vec::with_capacity(m);
    let mut vertex_sq_dist = Vec::with_capacity(m);
    let mut n_off_vertex = 0;
    for (t, w, dist, d0) in rows {
        if w.iter().filter(|&&x| x > 0.0).count() > 1 {
            n_off_vertex += 1;
        }
        triangles.push(t);
        weights.push(w);
        sq_dist.push(dist);
        vertex_sq_dist.push(d0);
    }
    let map = PrecisePointMap { triangles, weights, n1: n };
    Ok((map, PreciseInfo { sq_dist, vertex_sq_dist, n_off_vertex }))
}

/// The `K` nearest rows of `points` for every row of `queries` (increasing exact squared
/// distance, smallest index on ties), by tiled f64 GEMM screening and exact recomputation.
fn k_nearest(
    points: MatRef<'_, f64>,
    queries: MatRef<'_, f64>,
    p_rows: &[f64],
    q_rows: &[f64],
    K: usize,
) -> Vec<Vec<(u32, f64)>> {
    let (n, d) = points.shape();
    let m = queries.nrows();
    let p_norm: Vec<f64> = p_rows.chunks_exact(d).map(|r| r.iter().map(|x| x * x).sum()).collect();
    // Screening keeps 2K + 4 candidates by the expanded value; the exact distance then picks K.
    let keep = 2 * K + 4;
    (0..m.div_ceil(TILE))
        .into_par_iter()
        .flat_map_iter(|t| {
            let j0 = t * TILE;
            let tq = TILE.min(m - j0);
            let mut H = Mat::<f64>::zeros(n, tq);
            matmul(H.as_mut(), Accum::Replace, points, queries.subrows(j0, tq).transpose(), 1.0, Par::Seq);
            (0..tq)
                .map(|j| {
                    let mut cand: Vec<(f64, u32)> =
                        (0..n).map(|i| (p_norm[i] - 2.0 * H[(i, j)], i as u32)).collect();
                    let keep = keep.min(n);
                    if keep < n {
                        cand.select_nth_unstable_by(keep - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                        cand.truncate(keep);
                    }
                    let q = &q_rows[(j0 + j) * d..(j0 + j + 1) * d];
                    let mut exact: Vec<(u32, f64)> = cand
                        .iter()
                        .map(|&(_, i)| {
                            let p = &p_rows[i as usize * d..(i as usize + 1) * d];
                            (i, q.iter().zip(p).map(|(a, b)| (a - b) * (a - b)).sum())
                        })
                        .collect();
                    exact.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                    exact.truncate(K);
                    exact
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The closest point to `q` of the triangle `(a, b, c)` in `R^d`: its barycentric weights
/// and the squared distance. Works from inner products only (region tests of the vertex,
/// edge and face regions); a degenerate triangle falls back to its edges.
pub(crate) fn closest_on_triangle(q: &[f64], a: &[f64], b: &[f64], c: &[f64]) -> ([f64; 3], f64) {
    let dot =
        |x: &dyn Fn(usize) -> f64, y: &dyn Fn(usize) -> f64| (0..q.len()).map(|l| x(l) * y(l)).sum::<f64>();
    let ab = |l: usize| b[l] - a[l];
    let ac = |l: usize| c[l] - a[l];
    let aq = |l: usize| q[l] - a[l];
    let (e00, e01, e11) = (dot(&ab, &ab), dot(&ab, &ac), dot(&ac, &ac));
    let (f0, f1) = (dot(&ab, &aq), dot(&ac, &aq));
    let sq = |w: [f64; 3]| -> f64 {
        (0..q.len())
            .map(|l| {
                let p = w[0] * a[l] + w[1] * b[l] + w[2] * c[l];
                (q[l] - p) * (q[l] - p)
            })
            .sum()
    };
    let det = e00 * e11 - e01 * e01;
    // Interior: solve the 2 × 2 normal equations for (s, t), p = a + s ab + t ac.
    if det > 1e-14 * (e00 * e11).max(f64::MIN_POSITIVE) {
        let s = (e11 * f0 - e01 * f1) / det;
        let t = (e00 * f1 - e01 * f0) / det;
        if s >= 0.0 && t >= 0.0 && s + t <= 1.0 {
            let w = [1.0 - s - t, s, t];
            return (w, sq(w));
        }
    }
    // Otherwise the closest point is on an edge (or a vertex): take the best of the three.
    let seg = |i: usize, j: usize| -> ([f64; 3], f64) {
        let (x, y) = ([a, b, c][i], [a, b, c][j]);
        let (mut xy, mut xq) = (0.0, 0.0);
        for l in 0..q.len() {
            let e = y[l] - x[l];
            xy += e * e;
            xq += e * (q[l] - x[l]);
        }
        let u = if xy > 0.0 { (xq / xy).clamp(0.0, 1.0) } else { 0.0 };
        let mut w = [0.0; 3];
        w[i] = 1.0 - u;
        w[j] += u;
        (w, sq(w))
    };
    let mut best = seg(0, 1);
    for (i, j) in [(1, 2), (2, 0)] {
        let cand = seg(i, j);
        if cand.1 < best.1 {
            best = cand;
        }
    }
    best
}

/// The functional map `C_12 = Φ2ᵀ A2 Π_21 Φ1` (k2 × k1) of a precise map, with the
/// barycentric rows `Π_21[y] = Σ_i w_i e_{x_i}` (so `Φ1` is interpolated linearly in the
/// image triangle). Equal to [`crate::p2p_to_fmap`] for a precise map made from a vertex map.
///
/// # Errors
/// [`Error::ShapeMismatch`] when the map does not go from `basis2`'s shape to `basis1`'s,
/// [`Error::BasisTooSmall`] / [`Error::Empty`] for `k1`, `k2` out of range.
pub fn p2p_to_fmap_precise(
    T_21: &PrecisePointMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    k1: usize,
    k2: usize,
) -> Result<FunctionalMap> {
    if T_21.n1() != basis1.n_vertices() || T_21.n2() != basis2.n_vertices() {
        return Err(mismatch(
            "p2p_to_fmap_precise",
            "T_21 (n2 × n1)",
            (T_21.n2(), T_21.n1()),
            "bases (n2 × n1)",
            (basis2.n_vertices(), basis1.n_vertices()),
        ));
    }
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    let A2Phi2 = basis2.mass_times(Phi2);
    let G = Mat::from_fn(T_21.n2(), k1, |y, j| {
        let (t, w) = (T_21.triangles[y], T_21.weights[y]);
        w[0] * Phi1[(t[0] as usize, j)] + w[1] * Phi1[(t[1] as usize, j)] + w[2] * Phi1[(t[2] as usize, j)]
    });
    let mut C = Mat::<f64>::zeros(k2, k1);
    matmul(C.as_mut(), Accum::Replace, A2Phi2.transpose(), G.as_ref(), 1.0, get_global_parallelism());
    FunctionalMap::new(C)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::closest_on_triangle;

    #[test]
    fn closest_point_regions_in_4d() {
        let a = [0.0, 0.0, 0.0, 0.0];
        let b = [1.0, 0.0, 0.0, 0.0];
        let c = [0.0, 1.0, 0.0, 0.0];
        // Above the interior: weights of the foot point, distance the height.
        let (w, d) = closest_on_triangle(&[0.25, 0.25, 2.0, -1.0], &a, &b, &c);
        assert!((w[0] - 0.5).abs() < 1e-15 && (w[1] - 0.25).abs() < 1e-15 && (w[2] - 0.25).abs() < 1e-15);
        assert!((d - 5.0).abs() < 1e-14);
        // Beyond edge bc: the foot on the hypotenuse.
        let (w, d) = closest_on_triangle(&[1.0, 1.0, 0.0, 0.0], &a, &b, &c);
        assert!(w[0].abs() < 1e-15 && (w[1] - 0.5).abs() < 1e-15 && (w[2] - 0.5).abs() < 1e-15);
        assert!((d - 0.5).abs() < 1e-14);
        // Beyond vertex b.
        let (w, d) = closest_on_triangle(&[3.0, -1.0, 0.0, 0.0], &a, &b, &c);
        assert_eq!(w, [0.0, 1.0, 0.0]);
        assert!((d - 5.0).abs() < 1e-14);
        // A degenerate (collinear) triangle falls back to its edges.
        let (w, d) = closest_on_triangle(&[0.5, 1.0, 0.0, 0.0], &a, &b, &[2.0, 0.0, 0.0, 0.0]);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!((d - 1.0).abs() < 1e-14);
    }
}
