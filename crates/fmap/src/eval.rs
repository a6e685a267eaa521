//! Evaluation of point maps against ground truth (spec part 1 §7.1): geodesic error normalised
//! by √area (Kim, Lipman, Funkhouser 2011, the "Princeton protocol"), its mean and cumulative
//! curve, the symmetry-tolerant variant, coverage, and continuity (edge-length distortion).
//!
//! # Conventions
//!
//! A computed point map `T_21` sends vertices y of shape 2 to vertices of shape 1. A
//! [`GroundTruth`] is a list of corresponding pairs `(y_r, x_r)`, y_r a vertex of shape 2 and
//! x_r a vertex of shape 1 (rows may repeat vertices). The error of row r is measured **on
//! shape 1**, the shape that contains both the computed image and the true one:
//!
//! ```text
//! ε_r = d_1(T_21(y_r), x_r) / √area(S1)
//! ```
//!
//! with `d_1` the geodesic distance on shape 1 and `area(S1)` its total surface area (sum of the
//! face areas). With a symmetry `σ_1` of shape 1 (a vertex map, e.g. TOSCA's `.sym`), the
//! symmetry-tolerant error is `min(ε_r, d_1(T_21(y_r), σ_1(x_r)) / √area(S1))`.
//!
//! # Distances, never n × n
//!
//! [`SurfaceDistances`] computes distances only from the vertices the query needs, each source
//! solved once: the pairs are grouped by their source (the **true** image `x_r`, so that two
//! maps evaluated against the same ground truth use the same distance fields), and the sources
//! are processed in parallel (rayon; results do not depend on the thread count). Memory is
//! `O(n)` per thread (exact) or `O(n · 32)` per batch (heat), never `n × n`.
//!
//! * [`GeodesicMethod::Exact`]: exact polyhedral distances (window propagation,
//!   [`opsurf_spectral::geodesic::exact`]). Each source is first propagated only up to a
//!   radius (twice the largest Euclidean distance it is asked about, plus two mean edge
//!   lengths), and again without limit when a queried vertex lies beyond it, so the result is
//!   exact either way and local queries (continuity) stay cheap.
//! * [`GeodesicMethod::Heat`]: the prefactored heat method
//!   ([`opsurf_spectral::geodesic::HeatGeodesics`]), 32 sources per multi-right-hand-side
//!   solve; approximate (a few percent), much faster on large meshes. Negative values (round-off
//!   near the source) are clamped to 0.
//!
//! The method used is stated in every result.
//!
//! # Other metrics (pyFM's `eval` definitions)
//!
//! * [`coverage`]: the fraction of vertices of shape 1 hit by `T_21`, plain and area-weighted
//!   (lumped barycentric vertex areas).
//! * [`continuity`]: for every edge (i, j) of shape 2, the scale-normalised ratio
//!   `ρ_ij = (d_1(T(i), T(j)) / √area1) / (ℓ_ij / √area2)` with `ℓ_ij` the edge length
//!   (the geodesic distance between adjacent vertices); 1 for an isometry. Reported as mean,
//!   median, and mean `|ρ − 1|` (edge-length distortion).

use opsurf_fem_operators::face_areas;
use opsurf_mesh_io::TriMesh;
use opsurf_spectral::geodesic::exact::ExactGeodesic;
use opsurf_spectral::geodesic::{HeatGeodesics, HeatOptions};
use rayon::prelude::*;
use std::path::Path;

use crate::{Error, PointMap, Result};

/// Sources per multi-right-hand-side heat solve.
const HEAT_BATCH: usize = 32;

/// How geodesic distances are computed (stated in every result).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum GeodesicMethod {
    /// Exact polyhedral distances (improved Chen–Han window propagation).
    Exact,
    /// The heat method (Crane et al. 2013), approximate.
    Heat,
}

impl GeodesicMethod {
    /// A short name for reports: `"exact"` or `"heat"`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::Heat => "heat",
        }
    }
}

enum Solver {
    Exact(Box<ExactGeodesic>),
    Heat(Box<HeatGeodesics>),
}

impl std::fmt::Debug for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Exact(_) => f.write_str("Exact"),
            Self::Heat(_) => f.write_str("Heat"),
        }
    }
}

/// A shape prepared for distance queries between pairs of its vertices, with its area.
#[derive(Debug)]
pub struct SurfaceDistances {
    solver: Solver,
    positions: Vec<[f64; 3]>,
    area: f64,
    vertex_areas: Vec<f64>,
    mean_edge_length: f64,
}

/// Facts about one batch of distance queries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DistanceQueryInfo {
    /// Distinct source vertices solved (each once).
    pub n_sources: usize,
    /// Exact method: sources propagated a second time without radius limit.
    pub n_unbounded_reruns: usize,
    /// Heat method: faces (summed over sources) where the heat gradient vanished, so the
    /// distance there is interpolated (see `opsurf_spectral::geodesic::DistanceInfo`).
    pub faces_without_direction: usize,
    /// Pairs whose vertices are not connected (distance `+∞`).
    pub n_unreachable: usize,
}

impl SurfaceDistances {
    /// Exact polyhedral geodesic distances on `mesh`.
    ///
    /// # Errors
    /// [`Error::Geodesic`] when the mesh has an edge with more than two faces, or no face of
    /// positive area.
    pub fn exact(mesh: &TriMesh) -> Result<Self> {
        let solver = ExactGeodesic::new(mesh).map_err(Error::Geodesic)?;
        Self::with_solver(mesh, Solver::Exact(Box::new(solver)))
    }

    /// Heat-method geodesic distances on `mesh` (both systems factored once).
    ///
    /// # Errors
    /// [`Error::Geodesic`] for invalid options, a mesh without faces of positive area, or a
    /// failed factorisation.
    pub fn heat(mesh: &TriMesh, options: &HeatOptions) -> Result<Self> {
        let solver = HeatGeodesics::new(mesh, options).map_err(Error::Geodesic)?;
        Self::with_solver(mesh, Solver::Heat(Box::new(solver)))
    }

    fn with_solver(mesh: &TriMesh, solver: Solver) -> Result<Self> {
        let vertex_areas = vertex_areas(mesh);
        let area: f64 = vertex_areas.iter().sum();
        if !(area > 0.0 && area.is_finite()) {
            return Err(Error::Geodesic(opsurf_spectral::Error::NoFaces { n_faces: mesh.n_faces() }));
        }
        let edges = mesh_edges(mesh);
        let p = mesh.positions();
        let total: f64 = edges.iter().map(|&[a, b]| chord(p, a, b)).sum();
        let mean_edge_length = if edges.is_empty() { 0.0 } else { total / edges.len() as f64 };
        Ok(Self { solver, positions: p.to_vec(), area, vertex_areas, mean_edge_length })
    }

    /// The method in use.
    #[must_use]
    pub fn method(&self) -> GeodesicMethod {
        match self.solver {
            Solver::Exact(_) => GeodesicMethod::Exact,
            Solver::Heat(_) => GeodesicMethod::Heat,
        }
    }

    /// Number of vertices n.
    #[must_use]
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Total surface area (sum of face areas).
    #[must_use]
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Lumped barycentric vertex areas (a third of each incident face's area; they sum to
    /// [`SurfaceDistances::area`]).
    #[must_use]
    pub fn vertex_areas(&self) -> &[f64] {
        &self.vertex_areas
    }

    /// The geodesic distances `d(s_r, t_r)` for the pairs `(s_r, t_r)`, in the order given.
    ///
    /// Pairs are grouped by their first vertex, so every distinct source is solved once;
    /// sources run in parallel. Unconnected pairs get `+∞` (counted in the info).
    ///
    /// # Errors
    /// [`Error::VertexOutOfRange`] for an index `≥ n`; [`Error::Geodesic`] if a solve fails.
    pub fn pair_distances(&self, pairs: &[(u32, u32)]) -> Result<(Vec<f64>, DistanceQueryInfo)> {
        let n = self.n_vertices();
        for (row, &(s, t)) in pairs.iter().enumerate() {
            for v in [s, t] {
                if v as usize >= n {
                    return Err(Error::VertexOutOfRange { what: "distance query", row, vertex: v, n });
                }
            }
        }
        // Group rows by source: (source, [rows]) in increasing source order.
        let mut order: Vec<usize> = (0..pairs.len()).collect();
        order.sort_by_key(|&r| (pairs[r].0, r));
        let mut groups: Vec<(u32, Vec<usize>)> = Vec::new();
        for r in order {
            match groups.last_mut() {
                Some((s, rows)) if *s == pairs[r].0 => rows.push(r),
                _ => groups.push((pairs[r].0, vec![r])),
            }
        }
        let mut out = vec![0.0; pairs.len()];
        let mut info = DistanceQueryInfo { n_sources: groups.len(), ..DistanceQueryInfo::default() };
        match &self.solver {
            Solver::Exact(solver) => {
                let results: Vec<Result<(Vec<f64>, bool)>> = groups
                    .par_iter()
                    .map(|(s, rows)| {
                        let radius = rows
                            .iter()
                            .map(|&r| chord(&self.positions, *s, pairs[r].1))
                            .fold(0.0_f64, f64::max);
                        let radius = 2.0 * radius + 2.0 * self.mean_edge_length;
                        let (d, _) = solver.distances(&[*s], Some(radius)).map_err(Error::Geodesic)?;
                        let mut values: Vec<f64> = rows.iter().map(|&r| d[pairs[r].1 as usize]).collect();
                        let rerun = values.iter().any(|v| v.is_infinite());
                        if rerun {
                            let (d, _) = solver.distances(&[*s], None).map_err(Error::Geodesic)?;
                            values = rows.iter().map(|&r| d[pairs[r].1 as usize]).collect();
                        }
                        Ok((values, rerun))
                    })
                    .collect();
                for ((_, rows), result) in groups.iter().zip(results) {
                    let (values, rerun) = result?;
                    info.n_unbounded_reruns += usize::from(rerun);
                    for (&r, v) in rows.iter().zip(values) {
                        out[r] = v;
                    }
                }
            }
            Solver::Heat(solver) => {
                let results: Vec<Result<(Vec<Vec<f64>>, usize)>> = groups
                    .par_chunks(HEAT_BATCH)
                    .map(|chunk| {
                        let sources: Vec<usize> = chunk.iter().map(|(s, _)| *s as usize).collect();
                        let (D, dinfo) = solver.distances_with_info(&sources).map_err(Error::Geodesic)?;
                        let values = chunk
                            .iter()
                            .enumerate()
                            .map(|(c, (s, rows))| {
                                rows.iter()
                                    .map(|&r| {
                                        let t = pairs[r].1;
                                        if t == *s { 0.0 } else { D[(t as usize, c)].max(0.0) }
                                    })
                                    .collect()
                            })
                            .collect();
                        Ok((values, dinfo.faces_without_direction))
                    })
                    .collect();
                for (chunk, result) in groups.chunks(HEAT_BATCH).zip(results) {
                    let (values, faces) = result?;
                    info.faces_without_direction += faces;
                    for ((_, rows), vals) in chunk.iter().zip(values) {
                        for (&r, v) in rows.iter().zip(vals) {
                            out[r] = v;
                        }
                    }
                }
            }
        }
        info.n_unreachable = out.iter().filter(|v| v.is_infinite()).count();
        Ok((out, info))
    }
}

#[allow(clippy::needless_pass_by_value)]
fn file_error(e: opsurf_mesh_io::Error) -> Error {
    Error::GroundTruthFile { message: e.to_string() }
}

/// Lumped barycentric vertex areas of `mesh`: a third of the area of every incident face.
#[must_use]
pub fn vertex_areas(mesh: &TriMesh) -> Vec<f64> {
    let mut a = vec![0.0; mesh.n_vertices()];
    for (f, area) in mesh.faces().iter().zip(face_areas(mesh)) {
        for &v in f {
            a[v as usize] += area / 3.0;
        }
    }
    a
}

/// Ground-truth correspondences between shape 2 (the domain of `T_21`) and shape 1: rows
/// `(y_r, x_r)` meaning "vertex y_r of shape 2 corresponds to vertex x_r of shape 1".
///
/// Invariants: at least one row, every `y_r < n2`, every `x_r < n1`. Vertices may repeat (a
/// `.vts` file may sample one vertex twice).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GroundTruth {
    vertices2: Vec<u32>,
    vertices1: Vec<u32>,
    n2: usize,
    n1: usize,
}

impl GroundTruth {
    /// Rows `(vertices2[r], vertices1[r])` between a shape 2 of `n2` vertices and a shape 1 of
    /// `n1` vertices.
    ///
    /// # Errors
    /// [`Error::Empty`] for no row; [`Error::CorrespondenceLength`] when the lists differ in
    /// length; [`Error::VertexOutOfRange`] naming the first bad row.
    pub fn new(vertices2: Vec<u32>, vertices1: Vec<u32>, n2: usize, n1: usize) -> Result<Self> {
        if vertices2.is_empty() {
            return Err(Error::Empty { what: "ground truth" });
        }
        if vertices2.len() != vertices1.len() {
            return Err(Error::CorrespondenceLength {
                what: "ground truth rows",
                left: vertices2.len(),
                right: vertices1.len(),
            });
        }
        for (row, (&y, &x)) in vertices2.iter().zip(&vertices1).enumerate() {
            if y as usize >= n2 {
                return Err(Error::VertexOutOfRange {
                    what: "ground truth (shape 2)",
                    row,
                    vertex: y,
                    n: n2,
                });
            }
            if x as usize >= n1 {
                return Err(Error::VertexOutOfRange {
                    what: "ground truth (shape 1)",
                    row,
                    vertex: x,
                    n: n1,
                });
            }
        }
        Ok(Self { vertices2, vertices1, n2, n1 })
    }

    /// Identity ground truth between two meshes of `n` vertices with the same connectivity
    /// (vertex i ↔ vertex i; TOSCA hires classes, animation sequences).
    ///
    /// # Errors
    /// [`Error::Empty`] for `n = 0`, [`Error::TooManyVertices`] beyond `u32`.
    pub fn identity(n: usize) -> Result<Self> {
        let id = PointMap::identity(n)?.into_vec();
        Self::new(id.clone(), id, n, n)
    }

    /// The rows of a point map `T_21` taken as ground truth (every vertex of shape 2).
    #[must_use]
    pub fn from_point_map(T_21: &PointMap) -> Self {
        let n2 = T_21.n2();
        Self {
            vertices2: (0..n2).map(|y| y as u32).collect(),
            vertices1: T_21.T_21().to_vec(),
            n2,
            n1: T_21.n1(),
        }
    }

    /// A dense map in the other direction, `T_12` (line x: the vertex of shape 2 that vertex x
    /// of shape 1 maps to), read as the rows `(T_12[x], x)`. Shape 2 need not be covered.
    ///
    /// # Errors
    /// As [`GroundTruth::new`].
    pub fn from_map_12(T_12: &[u32], n2: usize) -> Result<Self> {
        let n1 = T_12.len();
        Self::new(T_12.to_vec(), (0..n1).map(|x| x as u32).collect(), n2, n1)
    }

    /// Two `.vts` files (1-based, one vertex per line; row r of both is the same surface
    /// point): `path2` indexes shape 2 and `path1` shape 1.
    ///
    /// # Errors
    /// [`Error::GroundTruthFile`] for unreadable or malformed files (naming the line), then as
    /// [`GroundTruth::new`].
    pub fn read_vts(path2: impl AsRef<Path>, path1: impl AsRef<Path>, n2: usize, n1: usize) -> Result<Self> {
        let v2 = opsurf_mesh_io::corres::read_vts(path2).map_err(file_error)?;
        let v1 = opsurf_mesh_io::corres::read_vts(path1).map_err(file_error)?;
        Self::new(v2, v1, n2, n1)
    }

    /// A dense 0-based map file from shape 2 to shape 1 (line y holds `T_21[y]`, as
    /// `lion2cat.txt` read with the lion as shape 2).
    ///
    /// # Errors
    /// [`Error::GroundTruthFile`], then [`Error::CorrespondenceLength`] when the file does not have `n2`
    /// lines, [`Error::VertexOutOfRange`].
    pub fn read_dense_map_21(path: impl AsRef<Path>, n2: usize, n1: usize) -> Result<Self> {
        let map = opsurf_mesh_io::corres::read_dense_map(path).map_err(file_error)?;
        if map.len() != n2 {
            return Err(Error::CorrespondenceLength {
                what: "dense map lines vs shape 2 vertices",
                left: map.len(),
                right: n2,
            });
        }
        Self::new((0..n2).map(|y| y as u32).collect(), map, n2, n1)
    }

    /// A dense 0-based map file from shape 1 to shape 2 (line x holds `T_12[x]`), read as the
    /// rows `(T_12[x], x)` (see [`GroundTruth::from_map_12`]).
    ///
    /// # Errors
    /// As [`GroundTruth::read_dense_map_21`] with the roles of the shapes exchanged.
    pub fn read_dense_map_12(path: impl AsRef<Path>, n2: usize, n1: usize) -> Result<Self> {
        let map = opsurf_mesh_io::corres::read_dense_map(path).map_err(file_error)?;
        if map.len() != n1 {
            return Err(Error::CorrespondenceLength {
                what: "dense map lines vs shape 1 vertices",
                left: map.len(),
                right: n1,
            });
        }
        Self::from_map_12(&map, n2)
    }

    /// The ground truth composed with a symmetry `σ_1` of shape 1 (rows `(y_r, σ_1(x_r))`):
    /// the mirrored ground truth.
    ///
    /// # Errors
    /// [`Error::CorrespondenceLength`] when `symmetry_1` does not have n1 entries,
    /// [`Error::VertexOutOfRange`] for an entry `≥ n1`.
    pub fn with_symmetry_1(&self, symmetry_1: &[u32]) -> Result<Self> {
        check_symmetry(symmetry_1, self.n1)?;
        let v1 = self.vertices1.iter().map(|&x| symmetry_1[x as usize]).collect();
        Self::new(self.vertices2.clone(), v1, self.n2, self.n1)
    }

    /// The same correspondences read in the other direction (shape 1 becomes shape 2).
    #[must_use]
    pub fn reversed(&self) -> Self {
        Self {
            vertices2: self.vertices1.clone(),
            vertices1: self.vertices2.clone(),
            n2: self.n1,
            n1: self.n2,
        }
    }

    /// Vertices of shape 2, one per row.
    #[must_use]
    pub fn vertices2(&self) -> &[u32] {
        &self.vertices2
    }

    /// Vertices of shape 1, one per row.
    #[must_use]
    pub fn vertices1(&self) -> &[u32] {
        &self.vertices1
    }

    /// Number of rows.
    #[must_use]
    pub fn len(&self) -> usize {
        self.vertices2.len()
    }

    /// Always `false` (a ground truth has at least one row).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.vertices2.is_empty()
    }

    /// Vertex counts `(n2, n1)` of the two shapes.
    #[must_use]
    pub fn sizes(&self) -> (usize, usize) {
        (self.n2, self.n1)
    }

    /// The two vertex lists to compare on shape 1: `(T_21(y_r), x_r)` for every row r.
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] when `T_21` is not a map between shapes of sizes `(n2, n1)`.
    pub fn compare(&self, T_21: &PointMap) -> Result<(Vec<u32>, Vec<u32>)> {
        if T_21.n2() != self.n2 || T_21.n1() != self.n1 {
            return Err(crate::types::mismatch(
                "GroundTruth::compare",
                "T_21 (n2 × n1)",
                (T_21.n2(), T_21.n1()),
                "ground truth (n2 × n1)",
                (self.n2, self.n1),
            ));
        }
        let T = T_21.T_21();
        Ok((self.vertices2.iter().map(|&y| T[y as usize]).collect(), self.vertices1.clone()))
    }
}

/// A cumulative error curve: `fractions[i]` is the fraction of rows with `ε ≤ thresholds[i]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorCurve {
    /// Thresholds (√area-normalised), increasing.
    pub thresholds: Vec<f64>,
    /// Fraction of correspondences (in `[0, 1]`) at or below each threshold.
    pub fractions: Vec<f64>,
}

impl ErrorCurve {
    /// The normalised area under the curve, `∫ fraction / (t_max − t_0)` by trapezoids
    /// (1 for a perfect map; 0 with fewer than two thresholds).
    #[must_use]
    pub fn area_under_curve(&self) -> f64 {
        let t = &self.thresholds;
        if t.len() < 2 || t[t.len() - 1] <= t[0] {
            return 0.0;
        }
        let s: f64 =
            (1..t.len()).map(|i| 0.5 * (self.fractions[i] + self.fractions[i - 1]) * (t[i] - t[i - 1])).sum();
        s / (t[t.len() - 1] - t[0])
    }
}

/// Per-correspondence geodesic errors and their statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct GeodesicErrors {
    /// `ε_r = d(computed_r, truth_r) / √area`, one per row (`+∞` for unconnected pairs).
    pub errors: Vec<f64>,
    /// Mean of the finite errors.
    pub mean: f64,
    /// Median of the finite errors.
    pub median: f64,
    /// Largest finite error.
    pub max: f64,
    /// Rows whose computed and true vertices are in different connected components
    /// (error `+∞`, left out of mean/median/max).
    pub n_unreachable: usize,
    /// `√area` of the shape the errors are measured on (the normaliser).
    pub sqrt_area: f64,
    /// How distances were computed.
    pub method: GeodesicMethod,
    /// Whether the error is symmetry-tolerant (min over the truth and its mirror image).
    pub symmetric: bool,
    /// Symmetry-tolerant only: rows where the mirror image was strictly closer.
    pub n_mirror_closer: usize,
    /// Facts about the distance queries.
    pub query: DistanceQueryInfo,
}

impl GeodesicErrors {
    /// The cumulative curve at the given thresholds (sorted increasingly first; NaN dropped).
    #[must_use]
    pub fn curve(&self, thresholds: &[f64]) -> ErrorCurve {
        let mut t: Vec<f64> = thresholds.iter().copied().filter(|x| !x.is_nan()).collect();
        t.sort_by(f64::total_cmp);
        let mut sorted = self.errors.clone();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len().max(1) as f64;
        let fractions = t.iter().map(|&x| sorted.partition_point(|&e| e <= x) as f64 / n).collect();
        ErrorCurve { thresholds: t, fractions }
    }

    /// The cumulative curve at `n_steps + 1` uniform thresholds on `[0, max_threshold]`
    /// (0.25 is customary for shape matching; ZoomOut's symmetry plots use 0.1).
    #[must_use]
    pub fn uniform_curve(&self, max_threshold: f64, n_steps: usize) -> ErrorCurve {
        let n = n_steps.max(1);
        let t: Vec<f64> = (0..=n).map(|i| max_threshold * i as f64 / n as f64).collect();
        self.curve(&t)
    }

    /// The fraction of rows with error exactly 0 (the computed vertex is the true one).
    #[must_use]
    pub fn exact_fraction(&self) -> f64 {
        self.errors.iter().filter(|&&e| e == 0.0).count() as f64 / self.errors.len().max(1) as f64
    }
}

/// Geodesic errors `ε_r = d(computed_r, truth_r) / √area` of two vertex lists on the shape
/// prepared in `distances` (for a point map `T_21`, shape 1: see [`GroundTruth::compare`]).
///
/// # Errors
/// [`Error::Empty`] for no row, [`Error::CorrespondenceLength`] for lists of different
/// lengths, [`Error::VertexOutOfRange`], [`Error::Geodesic`].
pub fn geodesic_errors(
    computed: &[u32],
    truth: &[u32],
    distances: &SurfaceDistances,
) -> Result<GeodesicErrors> {
    check_lists(computed, truth)?;
    let pairs: Vec<(u32, u32)> = truth.iter().copied().zip(computed.iter().copied()).collect();
    let (d, query) = distances.pair_distances(&pairs)?;
    Ok(summarise(d, distances, false, 0, query))
}

/// Symmetry-tolerant geodesic errors: `min(d(c_r, t_r), d(c_r, σ(t_r))) / √area` with `σ` a
/// symmetry (vertex map) of the shape prepared in `distances`.
///
/// # Errors
/// As [`geodesic_errors`]; [`Error::CorrespondenceLength`] / [`Error::VertexOutOfRange`] for a
/// symmetry that is not a vertex map of that shape.
pub fn geodesic_errors_symmetric(
    computed: &[u32],
    truth: &[u32],
    symmetry: &[u32],
    distances: &SurfaceDistances,
) -> Result<GeodesicErrors> {
    check_lists(computed, truth)?;
    check_symmetry(symmetry, distances.n_vertices())?;
    let n_rows = computed.len();
    let mut pairs: Vec<(u32, u32)> = truth.iter().copied().zip(computed.iter().copied()).collect();
    for r in 0..n_rows {
        let t = truth[r] as usize;
        if t >= symmetry.len() {
            return Err(Error::VertexOutOfRange {
                what: "truth",
                row: r,
                vertex: truth[r],
                n: symmetry.len(),
            });
        }
        pairs.push((symmetry[t], computed[r]));
    }
    let (d, query) = distances.pair_distances(&pairs)?;
    let mut n_mirror_closer = 0;
    let mins = (0..n_rows)
        .map(|r| {
            if d[n_rows + r] < d[r] {
                n_mirror_closer += 1;
                d[n_rows + r]
            } else {
                d[r]
            }
        })
        .collect();
    Ok(summarise(mins, distances, true, n_mirror_closer, query))
}

/// Geodesic errors of a point map `T_21` against ground truth, measured on shape 1
/// (`distances_1` must be prepared on shape 1), optionally symmetry-tolerant with a symmetry
/// `σ_1` of shape 1.
///
/// # Errors
/// As [`GroundTruth::compare`] and [`geodesic_errors`] / [`geodesic_errors_symmetric`];
/// [`Error::ShapeMismatch`] when `distances_1` is not on a shape with n1 vertices.
pub fn map_geodesic_errors(
    T_21: &PointMap,
    ground_truth: &GroundTruth,
    distances_1: &SurfaceDistances,
    symmetry_1: Option<&[u32]>,
) -> Result<GeodesicErrors> {
    if distances_1.n_vertices() != T_21.n1() {
        return Err(crate::types::mismatch(
            "map_geodesic_errors",
            "T_21 (n2 × n1)",
            (T_21.n2(), T_21.n1()),
            "distances on shape 1 (n × n)",
            (distances_1.n_vertices(), distances_1.n_vertices()),
        ));
    }
    let (computed, truth) = ground_truth.compare(T_21)?;
    match symmetry_1 {
        Some(sym) => geodesic_errors_symmetric(&computed, &truth, sym, distances_1),
        None => geodesic_errors(&computed, &truth, distances_1),
    }
}

fn summarise(
    errors_raw: Vec<f64>,
    distances: &SurfaceDistances,
    symmetric: bool,
    n_mirror_closer: usize,
    query: DistanceQueryInfo,
) -> GeodesicErrors {
    let sqrt_area = distances.area().sqrt();
    let errors: Vec<f64> = errors_raw.into_iter().map(|d| d / sqrt_area).collect();
    let mut finite: Vec<f64> = errors.iter().copied().filter(|e| e.is_finite()).collect();
    finite.sort_by(f64::total_cmp);
    let n_unreachable = errors.len() - finite.len();
    let mean = if finite.is_empty() { f64::NAN } else { finite.iter().sum::<f64>() / finite.len() as f64 };
    let median = median_sorted(&finite);
    let max = finite.last().copied().unwrap_or(f64::NAN);
    GeodesicErrors {
        errors,
        mean,
        median,
        max,
        n_unreachable,
        sqrt_area,
        method: distances.method(),
        symmetric,
        n_mirror_closer,
        query,
    }
}

fn median_sorted(v: &[f64]) -> f64 {
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

fn check_lists(computed: &[u32], truth: &[u32]) -> Result<()> {
    if computed.is_empty() {
        return Err(Error::Empty { what: "list of computed correspondences" });
    }
    if computed.len() != truth.len() {
        return Err(Error::CorrespondenceLength {
            what: "computed vs true vertices",
            left: computed.len(),
            right: truth.len(),
        });
    }
    Ok(())
}

fn check_symmetry(symmetry: &[u32], n: usize) -> Result<()> {
    if symmetry.len() != n {
        return Err(Error::CorrespondenceLength {
            what: "symmetry entries vs vertices",
            left: symmetry.len(),
            right: n,
        });
    }
    if let Some((row, &v)) = symmetry.iter().enumerate().find(|(_, v)| **v as usize >= n) {
        return Err(Error::VertexOutOfRange { what: "symmetry", row, vertex: v, n });
    }
    Ok(())
}

/// Coverage of a point map `T_21`: how much of shape 1 it hits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coverage {
    /// Distinct vertices of shape 1 that are the image of some vertex of shape 2.
    pub n_hit: usize,
    /// `n_hit / n1`.
    pub fraction_vertices: f64,
    /// Area of the hit vertices (lumped) over the total area of shape 1.
    pub fraction_area: f64,
}

/// The coverage of `T_21` on shape 1, with the vertex areas of shape 1 ([`vertex_areas`] or
/// [`SurfaceDistances::vertex_areas`]).
///
/// # Errors
/// [`Error::CorrespondenceLength`] when `vertex_areas_1` does not have n1 entries,
/// [`Error::NonFinite`] for a NaN/infinite area, [`Error::Empty`] when the total area is not
/// positive.
pub fn coverage(T_21: &PointMap, vertex_areas_1: &[f64]) -> Result<Coverage> {
    let n1 = T_21.n1();
    if vertex_areas_1.len() != n1 {
        return Err(Error::CorrespondenceLength {
            what: "vertex areas vs vertices of shape 1",
            left: vertex_areas_1.len(),
            right: n1,
        });
    }
    if let Some((row, &value)) = vertex_areas_1.iter().enumerate().find(|(_, a)| !a.is_finite()) {
        return Err(Error::NonFinite { what: "vertex areas", row, col: 0, value });
    }
    let total: f64 = vertex_areas_1.iter().sum();
    if total <= 0.0 {
        return Err(Error::Empty { what: "area of shape 1" });
    }
    let mut hit = vec![false; n1];
    for &x in T_21.T_21() {
        hit[x as usize] = true;
    }
    let n_hit = hit.iter().filter(|&&h| h).count();
    let area: f64 = hit.iter().zip(vertex_areas_1).filter(|(h, _)| **h).map(|(_, a)| a).sum();
    Ok(Coverage { n_hit, fraction_vertices: n_hit as f64 / n1 as f64, fraction_area: area / total })
}

/// Continuity of a point map: how it stretches the edges of shape 2 (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Continuity {
    /// Mean of the scale-normalised ratios `ρ_ij` over the edges of shape 2 (1 for an
    /// isometry).
    pub mean_ratio: f64,
    /// Median of `ρ_ij`.
    pub median_ratio: f64,
    /// Mean of `|ρ_ij − 1|`, the edge-length distortion (0 for an isometry).
    pub mean_distortion: f64,
    /// Edges of shape 2 (of positive length) measured.
    pub n_edges: usize,
    /// Edges whose two ends map to the same vertex (`ρ = 0`).
    pub n_collapsed: usize,
    /// Edges whose images are not connected (left out of the statistics).
    pub n_unreachable: usize,
    /// How the image distances were computed.
    pub method: GeodesicMethod,
}

/// The continuity of `T_21` (shape 2 → shape 1): for every edge (i, j) of `mesh2`,
/// `ρ_ij = (d_1(T(i), T(j)) / √area1) / (ℓ_ij / √area2)`, with `d_1` from `distances_1`
/// (prepared on shape 1) and `ℓ_ij` the edge length of shape 2.
///
/// # Errors
/// [`Error::ShapeMismatch`] when `mesh2` or `distances_1` do not match `T_21`'s sizes,
/// [`Error::Empty`] for a mesh without edges of positive length, [`Error::Geodesic`].
pub fn continuity(T_21: &PointMap, mesh2: &TriMesh, distances_1: &SurfaceDistances) -> Result<Continuity> {
    if mesh2.n_vertices() != T_21.n2() || distances_1.n_vertices() != T_21.n1() {
        return Err(crate::types::mismatch(
            "continuity",
            "T_21 (n2 × n1)",
            (T_21.n2(), T_21.n1()),
            "mesh2 / distances on shape 1 (n2 × n1)",
            (mesh2.n_vertices(), distances_1.n_vertices()),
        ));
    }
    let area2: f64 = face_areas(mesh2).iter().sum();
    let p2 = mesh2.positions();
    let edges: Vec<([u32; 2], f64)> =
        mesh_edges(mesh2).into_iter().map(|e| (e, chord(p2, e[0], e[1]))).filter(|(_, l)| *l > 0.0).collect();
    if edges.is_empty() || area2.is_nan() || area2 <= 0.0 {
        return Err(Error::Empty { what: "edges of positive length in mesh2" });
    }
    let T = T_21.T_21();
    let pairs: Vec<(u32, u32)> = edges.iter().map(|(e, _)| (T[e[0] as usize], T[e[1] as usize])).collect();
    let (d, _) = distances_1.pair_distances(&pairs)?;
    let scale = (area2 / distances_1.area()).sqrt();
    let mut ratios: Vec<f64> = Vec::with_capacity(edges.len());
    let mut n_unreachable = 0;
    let mut n_collapsed = 0;
    for ((_, l), &dij) in edges.iter().zip(&d) {
        if dij.is_infinite() {
            n_unreachable += 1;
            continue;
        }
        if dij == 0.0 {
            n_collapsed += 1;
        }
        ratios.push(dij * scale / l);
    }
    let n = ratios.len().max(1) as f64;
    let mean_ratio = ratios.iter().sum::<f64>() / n;
    let mean_distortion = ratios.iter().map(|r| (r - 1.0).abs()).sum::<f64>() / n;
    ratios.sort_by(f64::total_cmp);
    Ok(Continuity {
        mean_ratio,
        median_ratio: median_sorted(&ratios),
        mean_distortion,
        n_edges: edges.len(),
        n_collapsed,
        n_unreachable,
        method: distances_1.method(),
    })
}

/// The distinct edges of a mesh, smaller index first, sorted.
fn mesh_edges(mesh: &TriMesh) -> Vec<[u32; 2]> {
    let mut e: Vec<[u32; 2]> = mesh
        .faces()
        .iter()
        .flat_map(|f| [[f[0], f[1]], [f[1], f[2]], [f[2], f[0]]])
        .map(|[a, b]| if a < b { [a, b] } else { [b, a] })
        .filter(|[a, b]| a != b)
        .collect();
    e.sort_unstable();
    e.dedup();
    e
}

fn chord(p: &[[f64; 3]], a: u32, b: u32) -> f64 {
    let (x, y) = (p[a as usize], p[b as usize]);
    ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt()
}

/// Geodesic errors of a precise (barycentric) map against ground truth, on shape 1: for row r
/// with image point `p = Σ_i w_i v_i` in a triangle of shape 1 and true vertex `x_r`,
/// `ε_r = Σ_i w_i d_1(x_r, v_i) / √area(S1)`, the distance field of `x_r` interpolated linearly
/// in the triangle (exact at the vertices; an upper bound of the polyhedral distance inside a
/// triangle when the field is concave there, accurate to the square of the triangle size
/// otherwise). Each distinct true vertex is solved once, as in [`map_geodesic_errors`].
///
/// # Errors
/// [`Error::ShapeMismatch`] when the map, the ground truth and `distances_1` disagree on the
/// sizes; [`Error::Geodesic`].
pub fn precise_map_geodesic_errors(
    T_21: &crate::PrecisePointMap,
    ground_truth: &GroundTruth,
    distances_1: &SurfaceDistances,
) -> Result<GeodesicErrors> {
    let (n2, n1) = ground_truth.sizes();
    if T_21.n2() != n2 || T_21.n1() != n1 || distances_1.n_vertices() != n1 {
        return Err(crate::types::mismatch(
            "precise_map_geodesic_errors",
            "T_21 (n2 × n1)",
            (T_21.n2(), T_21.n1()),
            "ground truth (n2 × n1)",
            (n2, n1),
        ));
    }
    let mut pairs = Vec::with_capacity(3 * ground_truth.len());
    for (&y, &x) in ground_truth.vertices2().iter().zip(ground_truth.vertices1()) {
        for &v in &T_21.triangles()[y as usize] {
            pairs.push((x, v));
        }
    }
    let (d, query) = distances_1.pair_distances(&pairs)?;
    let values = ground_truth
        .vertices2()
        .iter()
        .enumerate()
        .map(|(r, &y)| {
            let w = T_21.weights()[y as usize];
            (0..3).filter(|&i| w[i] > 0.0).map(|i| w[i] * d[3 * r + i]).sum()
        })
        .collect();
    Ok(summarise(values, distances_1, false, 0, query))
}
