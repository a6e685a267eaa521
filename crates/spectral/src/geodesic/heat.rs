//! The heat method for geodesic distances (Crane, Weischedel, Wardetzky 2013).
//!
//! # Method
//!
//! With the stiffness `W` (positive semi-definite) and the lumped mass `A` of the mesh, and a
//! time step `t`:
//!
//! 1. heat flow: solve `(A + t W) u = A δ_S` (one implicit Euler step from the indicator of the
//!    sources S; the right-hand side is mass-weighted so that `u ≈ 1` at the source at any
//!    scale);
//! 2. per face, `X = −∇u / |∇u|` (the unit direction of increasing distance);
//! 3. Poisson: solve `W φ = b` with `b_i = Σ_f area_f ⟨∇ψ_i, X_f⟩ = ∫ ⟨∇ψ_i, X⟩` (the weak
//!    divergence; ψ_i is the hat function of vertex i), then shift φ so that it vanishes at the
//!    sources ([`SourceOffset`]).
//!
//! `t = m h²` with `h` the mean edge length and `m` = [`HeatOptions::time_multiplier`] (1 by
//! default, potpourri3d's and geometry-central's `t_coef`).
//! Both systems are factored once by [`HeatGeodesics::new`] (sparse Cholesky; they share
//! one symbolic analysis); each distance query is two triangular solves per source column
//! plus one pass over the faces.
//!
//! # The triangulation ([`HeatLaplacian`])
//!
//! Everything is computed from edge lengths only (an intrinsic triangulation), so the solver
//! can run either on the mesh's own triangles ([`HeatLaplacian::Cotan`]) or on its intrinsic
//! Delaunay triangulation ([`HeatLaplacian::IntrinsicDelaunay`], the default): the same
//! vertices, edges flipped until every edge is Delaunay (opposite angles sum ≤ π), after an
//! optional intrinsic mollification (Sharp & Crane 2020) that makes every triangle inequality
//! hold with a margin.
//! The Delaunay Laplacian has non-negative edge weights, so `A + t W` is an M-matrix and the
//! heat `u` is positive; with the plain cotangent Laplacian, obtuse triangles give `u` negative
//! lobes and the direction field X is wrong far from the source (on a remeshed TOSCA cat with
//! angles up to 177°, the cotangent version is 46% off the exact distances, the intrinsic
//! Delaunay version 2.6%).
//! This is what potpourri3d's default `use_robust=True` does for manifold meshes.
//!
//! The triangulation and its operators come from `opsurf_fem_operators`: the mesh's
//! [`IntrinsicGeometry`] (cotangent W, lumped mass, per-face hat gradients), or its
//! [`IntrinsicTriangulation`] after `mollify` and `flip_to_delaunay`, whose
//! [`IntrinsicTriangulation::geometry`] gives W, the mass and the per-face areas and hat
//! gradients of the flipped triangulation (which may join two vertices by several edges of
//! different lengths).
//! An edge is flipped when `cot α + cot β < −1e−12` (fem-operators' tolerance 5e−13 on
//! `½(cot α + cot β)`).
//!
//! # Boundaries ([`BoundaryCondition`])
//!
//! The Poisson step always uses the natural (Neumann) condition.
//! The heat step uses Neumann (the default), Dirichlet (`u = 0` on the boundary), or the
//! average of the two, which Crane et al. recommend on meshes with boundary.
//! A source on the boundary cannot use the Dirichlet condition (its heat would be removed);
//! such a source column falls back to Neumann and is listed in [`DistanceInfo`].
//!
//! # Robustness
//!
//! * Scale: all coordinates are divided by the power of two nearest to the mean edge length
//!   before anything else (exactly, without rounding), so meshes scaled by 1e−150 or 1e150 give
//!   the same (scaled) distances.
//! * Underflow: far from the source on large meshes `u` underflows (geometry-central#36,
//!   libigl#1664): `u ~ exp(−d/√t)` reaches 1e−308 about 700 mean edge lengths away with
//!   m = 1. Faces where `u` is zero or subnormal are re-solved with the time multiplied by
//!   100 (then 10⁴, 10⁶; [`HeatOptions::underflow_retries`]) and take their direction from the
//!   first solution that is defined there; faces still without direction, and faces where
//!   the values of `u` differ by less than 1e−12 of their size (round-off, not a direction),
//!   get `X = 0` instead of a NaN or random direction.
//!   Both counts are reported in [`DistanceInfo`].
//! * The Poisson matrix `W` is singular (constants, one per connected component). By default
//!   ([`PoissonSolve::Pinned`]) one vertex per component is pinned, which solves the singular
//!   system exactly; [`PoissonSolve::IdentityShift`] factors `W + εI` instead, as
//!   geometry-central does (with ε = 1e−6), which perturbs the lowest modes by about `ε/λ_2` of
//!   the matrix and is only there to reproduce that library's output.
//! * Vertices that are in no face of positive area, or in a connected component without a
//!   source, get `f64::INFINITY`.

use faer::linalg::solvers::Solve;
use faer::sparse::SparseColMat;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::{Mat, Side};
use opsurf_fem_operators::{Error as FemError, IntrinsicGeometry, IntrinsicTriangulation, MassKind};
use opsurf_mesh_io::TriMesh;
use rayon::prelude::*;
use std::sync::OnceLock;

use crate::{Error, Result};

/// Which triangulation (and hence which Laplacian) the heat method runs on.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum HeatLaplacian {
    /// The mesh's own triangles and their cotangent Laplacian `W` (the same matrix as
    /// `opsurf_fem_operators::stiffness`; libigl's and geometry-central's non-robust heat
    /// method).
    Cotan,
    /// The intrinsic Delaunay triangulation of the mesh (same vertices, flipped edges), after
    /// intrinsic mollification: every edge length is increased by the smallest ε ≥ 0 such that
    /// each triangle inequality holds with margin `mollify · h` (h the mean edge length);
    /// `mollify = 0` disables it (potpourri3d uses 1e−5).
    /// Needs an edge-manifold, consistently oriented mesh; otherwise the solver falls back to
    /// [`HeatLaplacian::Cotan`] and says so in [`HeatInfo::fallback`].
    IntrinsicDelaunay {
        /// Relative mollification margin (a multiple of the mean edge length).
        mollify: f64,
    },
}

impl Default for HeatLaplacian {
    fn default() -> Self {
        Self::IntrinsicDelaunay { mollify: 1e-5 }
    }
}

/// Boundary condition of the heat step (the Poisson step is always Neumann).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum BoundaryCondition {
    /// Zero normal derivative (natural condition; what potpourri3d and libigl do).
    #[default]
    Neumann,
    /// `u = 0` on boundary vertices (sources on the boundary fall back to Neumann).
    Dirichlet,
    /// `u = (u_Neumann + u_Dirichlet) / 2`, Crane et al.'s recommendation for meshes with
    /// boundary.
    Average,
}

/// How the singular Poisson system `W φ = b` is solved.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum PoissonSolve {
    /// Pin one vertex per connected component (its row and column replaced by the identity):
    /// exact up to the constant that the source offset removes.
    #[default]
    Pinned,
    /// Factor `W + ε I` (geometry-central's choice with ε = 1e−6, potpourri3d's); `W` here is
    /// the stiffness of the triangulation in use. The constant mode is removed by the source
    /// offset, but the lowest modes are damped by about `ε/λ` relative.
    /// potpourri3d's robust mode works on a doubled (tufted) cover whose `W` is twice ours,
    /// so its ε = 1e−6 corresponds to ε = 5e−7 here.
    IdentityShift(f64),
}

/// Which constant is subtracted from φ so that it vanishes at the sources.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SourceOffset {
    /// The minimum of φ over the sources of each connected component (so no source is
    /// negative).
    #[default]
    Min,
    /// The mean of φ over the sources (geometry-central and potpourri3d's choice for a source
    /// set).
    Mean,
}

/// Options of [`HeatGeodesics`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeatOptions {
    /// `m` in `t = m h²` (h = mean edge length of the triangulation in use); 1 by default.
    pub time_multiplier: f64,
    /// The triangulation (default: intrinsic Delaunay with mollification 1e−5).
    pub laplacian: HeatLaplacian,
    /// Boundary condition of the heat step (default Neumann).
    pub boundary: BoundaryCondition,
    /// Solution of the Poisson step (default: pinned, exact).
    pub poisson: PoissonSolve,
    /// Offset convention at the sources (default: min over sources).
    pub source_offset: SourceOffset,
    /// Underflow recovery (an opsurf addition, default 3): in faces where the heat underflowed
    /// (all of `u` zero or subnormal, far from the source on large meshes), the heat step is
    /// solved again with the time multiplied by 100, up to this many times (each longer-time
    /// system is factored once, on first need, with the Neumann condition), and X is taken
    /// from the first of those solutions that is defined there. 0 disables it (X = 0 there,
    /// as geometry-central does).
    pub underflow_retries: usize,
}

impl Default for HeatOptions {
    fn default() -> Self {
        Self {
            time_multiplier: 1.0,
            laplacian: HeatLaplacian::default(),
            boundary: BoundaryCondition::default(),
            poisson: PoissonSolve::default(),
            source_offset: SourceOffset::default(),
            underflow_retries: 3,
        }
    }
}

impl HeatOptions {
    /// The settings of potpourri3d's `MeshHeatMethodDistanceSolver(V, F, t_coef, use_robust)`
    /// (geometry-central's `HeatMethodDistanceSolver`) for vertex sources: `W + 1e−6 I` for the
    /// Poisson step, mean offset, Neumann, no underflow recovery, and intrinsic Delaunay with
    /// mollification 1e−5 when `robust` (on manifold meshes).
    /// On the shared TOSCA cat (5,000 vertices) this reproduces potpourri3d 1.4.0 to 1.4e−14
    /// (robust) and 1.1e−13 (not robust) relative to the largest distance.
    #[must_use]
    pub fn potpourri3d(t_coef: f64, robust: bool) -> Self {
        Self {
            time_multiplier: t_coef,
            laplacian: if robust {
                HeatLaplacian::IntrinsicDelaunay { mollify: 1e-5 }
            } else {
                HeatLaplacian::Cotan
            },
            boundary: BoundaryCondition::Neumann,
            poisson: PoissonSolve::IdentityShift(if robust { 5e-7 } else { 1e-6 }),
            source_offset: SourceOffset::Mean,
            underflow_retries: 0,
        }
    }
}

/// Facts about the prefactored solver.
#[derive(Clone, Debug, PartialEq)]
pub struct HeatInfo {
    /// Mean edge length h of the input mesh (over its distinct edges).
    pub mean_edge_length: f64,
    /// Mean edge length of the triangulation the solver runs on (equal to the above for
    /// [`HeatLaplacian::Cotan`]).
    pub triangulation_mean_edge_length: f64,
    /// The time step `t = m h²` used (in squared mesh units, h of the triangulation in use).
    pub time: f64,
    /// The triangulation actually used.
    pub laplacian: HeatLaplacian,
    /// Why the requested intrinsic Delaunay triangulation was not used, if it was not.
    pub fallback: Option<Error>,
    /// Edge flips performed to reach the intrinsic Delaunay triangulation.
    pub n_flips: usize,
    /// The mollification ε added to every edge length (in mesh units).
    pub mollification: f64,
    /// Faces of zero area (ignored).
    pub n_degenerate_faces: usize,
    /// Vertices in no face of positive area (unreachable).
    pub n_isolated_vertices: usize,
    /// Connected components (through faces of positive area), isolated vertices excluded.
    pub n_components: usize,
    /// Vertices on the boundary.
    pub n_boundary_vertices: usize,
}

/// Facts about one distance query.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DistanceInfo {
    /// Faces (summed over source columns) where `∇u` was zero, subnormal, not finite, or at
    /// the round-off level of `u`, so `X = 0` was used (heat underflow far from the source, or
    /// a face where u is flat by symmetry): distances there are interpolated, and too small
    /// when it is underflow. Increase [`HeatOptions::time_multiplier`] if this is not 0.
    pub faces_without_direction: usize,
    /// Faces (summed over source columns) whose direction came from a longer-time heat solve
    /// because the heat underflowed there ([`HeatOptions::underflow_retries`]).
    pub faces_with_longer_time: usize,
    /// Vertices (summed over source columns) set to `f64::INFINITY` because no source shares
    /// their connected component.
    pub unreachable_vertices: usize,
    /// Source columns (indices into the query) whose heat step used Neumann instead of the
    /// requested Dirichlet/average condition because a source lies on the boundary.
    pub neumann_fallback_columns: Vec<usize>,
}

/// Per-face data of the intrinsic kernel: area and the gradients of the three hat functions in
/// a local 2D frame of the face.
#[derive(Clone, Copy, Debug)]
struct FaceGeometry {
    area: f64,
    grad_hat: [[f64; 2]; 3],
}

/// The prefactored heat method on one mesh.
///
/// ```
/// use opsurf_mesh_io::generate::icosphere;
/// use opsurf_spectral::geodesic::{HeatGeodesics, HeatOptions};
///
/// let sphere = icosphere(3);
/// let solver = HeatGeodesics::new(&sphere, &HeatOptions::default()).unwrap();
/// let d = solver.distance(&[0]).unwrap();
/// // The antipode of vertex 0 is at great-circle distance π on the unit sphere.
/// let far = d.iter().cloned().fold(0.0, f64::max);
/// assert!((far - std::f64::consts::PI).abs() < 0.1);
/// ```
#[derive(Debug)]
pub struct HeatGeodesics {
    n_vertices: usize,
    /// Faces of the triangulation in use (positive area only).
    faces: Vec<[u32; 3]>,
    geometry: Vec<FaceGeometry>,
    /// Corners incident to each vertex (CSR: `corner_start[v]..corner_start[v + 1]` into
    /// `corners`, a corner being `3 f + c`).
    corner_start: Vec<usize>,
    corners: Vec<usize>,
    /// Lumped mass (normalised units).
    mass: Vec<f64>,
    /// Connected component of each vertex (`usize::MAX` for isolated vertices).
    component: Vec<usize>,
    /// Vertices whose Poisson row is replaced by the identity (pinned and isolated).
    poisson_fixed: Vec<bool>,
    boundary: Vec<bool>,
    heat: Llt<usize, f64>,
    heat_dirichlet: Option<Llt<usize, f64>>,
    /// Stiffness, symbolic analysis and time step (normalised units), kept for the
    /// longer-time heat systems of the underflow recovery.
    W: SparseColMat<usize, f64>,
    symbolic: SymbolicLlt<usize>,
    isolated: Vec<bool>,
    time: f64,
    longer_time_heat: Vec<OnceLock<Result<Llt<usize, f64>>>>,
    poisson: Llt<usize, f64>,
    /// Lengths were divided by this scale (the power of two nearest to the input's mean edge
    /// length).
    scale: f64,
    options: HeatOptions,
    info: HeatInfo,
}

impl HeatGeodesics {
    /// Builds and factors the heat and Poisson systems for `mesh`.
    ///
    /// # Errors
    /// [`Error::InvalidGeodesicOption`] for a time multiplier or mollification or ε that is not
    /// positive and finite (mollification may be 0), or for a mesh whose extent is not finite in
    /// units of its mean edge length (components more than ~1e308 mean edge lengths apart);
    /// [`Error::NoFaces`] when no face has positive area; [`Error::SystemFactorization`] if a
    /// Cholesky factorisation fails.
    pub fn new(mesh: &TriMesh, options: &HeatOptions) -> Result<Self> {
        check_options(options)?;
        let n = mesh.n_vertices();
        let input_edges = EdgeSummary::new(mesh.faces(), &opsurf_fem_operators::edge_lengths(mesh), n);
        let h = input_edges.mean_length;
        if !(h > 0.0 && h.is_finite()) {
            return Err(Error::NoFaces { n_faces: mesh.n_faces() });
        }
        // Work in units of about the mean edge length (a power of two: exact).
        let (scale, unit) = unit_mesh(mesh, h)?;
        let embedded = IntrinsicGeometry::from_mesh(&unit);
        let mut info = HeatInfo {
            mean_edge_length: h,
            triangulation_mean_edge_length: h,
            time: 0.0,
            laplacian: options.laplacian,
            fallback: None,
            n_flips: 0,
            mollification: 0.0,
            n_degenerate_faces: 0,
            n_isolated_vertices: 0,
            n_components: 0,
            n_boundary_vertices: 0,
        };
        let mut delaunay = None;
        if let HeatLaplacian::IntrinsicDelaunay { mollify } = options.laplacian {
            match IntrinsicTriangulation::new(&embedded) {
                Ok(mut tri) => {
                    // The margin is `mollify` times the mean edge length.
                    let eps = tri.mollify(mollify)?;
                    info.mollification = eps * scale;
                    let budget = FLIPS_PER_HALFEDGE * 3 * mesh.n_faces() + 1000;
                    info.n_flips = tri.flip_to_delaunay(DELAUNAY_TOLERANCE, budget).0;
                    // Flips keep the boundary edges (one halfedge each, lengthened by ε) and turn
                    // interior edges (two halfedges each) into interior edges.
                    let boundary_length =
                        input_edges.boundary_length / scale + input_edges.n_boundary as f64 * eps;
                    let lengths = tri.edge_lengths();
                    let halfedge_length: f64 = lengths.iter().flatten().sum();
                    info.triangulation_mean_edge_length =
                        scale * (halfedge_length + boundary_length) / (2.0 * tri.n_edges() as f64);
                    delaunay = Some((tri, lengths));
                }
                Err(e) => {
                    info.laplacian = HeatLaplacian::Cotan;
                    info.fallback = Some(manifold_error(&e, mesh.faces()));
                }
            }
        }
        let h_tri = info.triangulation_mean_edge_length / scale;
        let t = options.time_multiplier * h_tri * h_tri;
        info.time = t * scale * scale;

        // Boundary vertices (flips keep the boundary).
        let boundary = input_edges.boundary_vertex;
        info.n_boundary_vertices = boundary.iter().filter(|&&b| b).count();

        // W, the lumped mass and the per-face geometry of the triangulation in use (faces of zero
        // area contribute nothing to W and A; they are dropped from the face list).
        let mut face_geometry: Vec<Option<FaceGeometry>> = embedded
            .face_areas()
            .iter()
            .zip(embedded.hat_gradients())
            .map(|(&area, grad_hat)| (area > 0.0).then_some(FaceGeometry { area, grad_hat }))
            .collect();
        let (all_faces, W, lumped) = match &delaunay {
            Some((tri, lengths)) => {
                // The faces that the flips (and mollification) changed; the others keep the
                // embedded geometry.
                let (tri_faces, mesh_lengths) = (tri.faces(), embedded.edge_lengths());
                let changed: Vec<usize> = (0..tri_faces.len())
                    .filter(|&t| tri_faces[t] != embedded.faces()[t] || lengths[t] != mesh_lengths[t])
                    .collect();
                let tri_geometry = tri.geometry();
                let (areas, grads) = (tri_geometry.face_areas(), tri_geometry.hat_gradients());
                for t in changed {
                    face_geometry[t] =
                        (areas[t] > 0.0).then(|| FaceGeometry { area: areas[t], grad_hat: grads[t] });
                }
                (tri_faces.to_vec(), tri_geometry.stiffness(), tri_geometry.mass(MassKind::Lumped))
            }
            None => (embedded.faces().to_vec(), embedded.stiffness(), embedded.mass(MassKind::Lumped)),
        };
        drop(delaunay);
        let mass: Vec<f64> = (0..n).map(|v| lumped.val_of_col(v).iter().sum()).collect();
        let mut faces = Vec::with_capacity(all_faces.len());
        let mut geometry = Vec::with_capacity(all_faces.len());
        for (f, g) in all_faces.iter().zip(face_geometry) {
            match g {
                Some(g) => {
                    faces.push(*f);
                    geometry.push(g);
                }
                None => info.n_degenerate_faces += 1,
            }
        }
        if faces.is_empty() {
            return Err(Error::NoFaces { n_faces: mesh.n_faces() });
        }

        let (component, n_components) = components(n, &faces);
        info.n_components = n_components;
        info.n_isolated_vertices = component.iter().filter(|&&c| c == usize::MAX).count();

        let mut corner_start = vec![0usize; n + 1];
        for f in &faces {
            for &v in f {
                corner_start[v as usize + 1] += 1;
            }
        }
        for v in 0..n {
            corner_start[v + 1] += corner_start[v];
        }
        let mut corners = vec![0usize; corner_start[n]];
        let mut fill = corner_start.clone();
        for (fi, f) in faces.iter().enumerate() {
            for (c, &v) in f.iter().enumerate() {
                corners[fill[v as usize]] = 3 * fi + c;
                fill[v as usize] += 1;
            }
        }

        // W (normalised units: dimensionless) stores every diagonal entry, as `combine` needs.
        let isolated: Vec<bool> = component.iter().map(|&c| c == usize::MAX).collect();
        let symbolic = SymbolicLlt::try_new(W.symbolic(), Side::Lower)
            .map_err(|e| Error::SystemFactorization { system: "heat system", detail: format!("{e:?}") })?;

        let heat_matrix = combine(&W, |i, j, w| {
            if isolated[i] || isolated[j] {
                if i == j { 1.0 } else { 0.0 }
            } else {
                t * w + if i == j { mass[i] } else { 0.0 }
            }
        });
        let heat = factor(&symbolic, &heat_matrix, "heat system")?;
        let heat_dirichlet = if options.boundary != BoundaryCondition::Neumann && info.n_boundary_vertices > 0
        {
            let m = combine(&W, |i, j, w| {
                if isolated[i] || isolated[j] || boundary[i] || boundary[j] {
                    if i == j { 1.0 } else { 0.0 }
                } else {
                    t * w + if i == j { mass[i] } else { 0.0 }
                }
            });
            Some(factor(&symbolic, &m, "dirichlet heat system")?)
        } else {
            None
        };

        let mut poisson_fixed = isolated.clone();
        let poisson_matrix = match options.poisson {
            PoissonSolve::Pinned => {
                let mut pinned = vec![false; n_components];
                for v in 0..n {
                    let c = component[v];
                    if c != usize::MAX && !pinned[c] {
                        pinned[c] = true;
                        poisson_fixed[v] = true;
                    }
                }
                combine(&W, |i, j, w| {
                    if poisson_fixed[i] || poisson_fixed[j] { if i == j { 1.0 } else { 0.0 } } else { w }
                })
            }
            PoissonSolve::IdentityShift(eps) => combine(&W, |i, j, w| {
                if isolated[i] || isolated[j] {
                    if i == j { 1.0 } else { 0.0 }
                } else {
                    w + if i == j { eps } else { 0.0 }
                }
            }),
        };
        let poisson = factor(&symbolic, &poisson_matrix, "poisson system")?;

        Ok(Self {
            n_vertices: n,
            faces,
            geometry,
            corner_start,
            corners,
            mass,
            component,
            poisson_fixed,
            boundary,
            heat,
            heat_dirichlet,
            longer_time_heat: (0..options.underflow_retries).map(|_| OnceLock::new()).collect(),
            W,
            symbolic,
            isolated,
            time: t,
            poisson,
            scale,
            options: *options,
            info,
        })
    }

    /// Facts about the solver (time step, triangulation, flips, components).
    #[must_use]
    pub fn info(&self) -> &HeatInfo {
        &self.info
    }

    /// Distance from the source set `sources` (one field, zero at the sources), per vertex.
    ///
    /// # Errors
    /// [`Error::NoSources`], [`Error::SourceOutOfRange`].
    pub fn distance(&self, sources: &[usize]) -> Result<Vec<f64>> {
        self.distance_with_info(sources).map(|(d, _)| d)
    }

    /// As [`HeatGeodesics::distance`], with the facts of the query.
    ///
    /// # Errors
    /// As [`HeatGeodesics::distance`].
    pub fn distance_with_info(&self, sources: &[usize]) -> Result<(Vec<f64>, DistanceInfo)> {
        let (D, info) = self.solve(&[sources])?;
        Ok((D.col(0).iter().copied().collect(), info))
    }

    /// Distances from each of several sources: an n × s matrix whose column j is the distance
    /// from vertex `sources[j]` (all columns solved together, multi-right-hand-side).
    ///
    /// # Errors
    /// [`Error::NoSources`], [`Error::SourceOutOfRange`].
    pub fn distances(&self, sources: &[usize]) -> Result<Mat<f64>> {
        self.distances_with_info(sources).map(|(d, _)| d)
    }

    /// As [`HeatGeodesics::distances`], with the facts of the query.
    ///
    /// # Errors
    /// As [`HeatGeodesics::distances`].
    pub fn distances_with_info(&self, sources: &[usize]) -> Result<(Mat<f64>, DistanceInfo)> {
        let sets: Vec<&[usize]> = sources.iter().map(std::slice::from_ref).collect();
        self.solve(&sets)
    }

    fn solve(&self, sets: &[&[usize]]) -> Result<(Mat<f64>, DistanceInfo)> {
        let n = self.n_vertices;
        if sets.is_empty() || sets.iter().any(|s| s.is_empty()) {
            return Err(Error::NoSources);
        }
        for set in sets {
            if let Some(&source_vertex) = set.iter().find(|&&s| s >= n) {
                return Err(Error::SourceOutOfRange { source_vertex, n_vertices: n });
            }
        }
        let s = sets.len();
        let mut info = DistanceInfo::default();

        // Heat step, right-hand side A δ_S.
        let mut rhs = Mat::<f64>::zeros(n, s);
        for (j, set) in sets.iter().enumerate() {
            for &v in *set {
                rhs[(v, j)] = self.mass[v];
            }
        }
        let mut U = rhs.clone();
        self.heat.solve_in_place(U.as_mut());
        let rhs_heat = if self.longer_time_heat.is_empty() { None } else { Some(rhs.clone()) };
        if let Some(dirichlet) = &self.heat_dirichlet {
            let mut UD = rhs;
            let mut usable = vec![true; s];
            for (j, set) in sets.iter().enumerate() {
                if set.iter().any(|&v| self.boundary[v]) {
                    usable[j] = false;
                    info.neumann_fallback_columns.push(j);
                }
            }
            dirichlet.solve_in_place(UD.as_mut());
            for j in (0..s).filter(|&j| usable[j]) {
                for i in 0..n {
                    let ud = if self.boundary[i] { 0.0 } else { UD[(i, j)] };
                    U[(i, j)] = match self.options.boundary {
                        BoundaryCondition::Dirichlet => ud,
                        _ => 0.5 * (U[(i, j)] + ud),
                    };
                }
            }
        }

        // Normalised gradient and its weak divergence.
        let mut B = Mat::<f64>::zeros(n, s);
        let mut contrib = vec![0.0; 3 * self.faces.len()];
        for j in 0..s {
            let mut missing = self.divergence_of_direction(U.col(j), &mut contrib);
            // Underflow recovery: longer-time heat where u vanished.
            for level in 0..self.longer_time_heat.len() {
                if !missing.iter().any(|&(_, why)| why == Direction::Underflow) {
                    break;
                }
                let Some(rhs) = &rhs_heat else { break };
                let system = self.longer_time_system(level).as_ref().map_err(Clone::clone)?;
                let mut u = rhs.col(j).to_owned();
                system.solve_in_place(u.as_mat_mut());
                missing.retain(|&(face, why)| {
                    if why != Direction::Underflow {
                        return true;
                    }
                    match self.face_contribution(face, u.as_ref()) {
                        Ok(c) => {
                            contrib[3 * face..3 * face + 3].copy_from_slice(&c);
                            info.faces_with_longer_time += 1;
                            false
                        }
                        Err(_) => true,
                    }
                });
            }
            info.faces_without_direction += missing.len();
            let bj: Vec<f64> = (0..n)
                .into_par_iter()
                .map(|v| {
                    if self.poisson_fixed[v] {
                        0.0
                    } else {
                        self.corners[self.corner_start[v]..self.corner_start[v + 1]]
                            .iter()
                            .map(|&c| contrib[c])
                            .sum()
                    }
                })
                .collect();
            B.col_mut(j).iter_mut().zip(bj).for_each(|(b, x)| *b = x);
        }

        // Poisson step.
        self.poisson.solve_in_place(B.as_mut());

        // Offsets per component, unreachable vertices, and back to mesh units.
        let n_comp = self.info.n_components;
        for (j, set) in sets.iter().enumerate() {
            let mut offset = vec![(f64::INFINITY, 0.0, 0usize); n_comp];
            for &v in *set {
                let c = self.component[v];
                if c != usize::MAX {
                    let (min, sum, count) = &mut offset[c];
                    *min = min.min(B[(v, j)]);
                    *sum += B[(v, j)];
                    *count += 1;
                }
            }
            for i in 0..n {
                let c = self.component[i];
                let value = if c == usize::MAX || offset[c].2 == 0 {
                    if set.contains(&i) { 0.0 } else { f64::INFINITY }
                } else {
                    let (min, sum, count) = offset[c];
                    let o = match self.options.source_offset {
                        SourceOffset::Min => min,
                        SourceOffset::Mean => sum / count as f64,
                    };
                    (B[(i, j)] - o) * self.scale
                };
                if value == f64::INFINITY {
                    info.unreachable_vertices += 1;
                }
                B[(i, j)] = value;
            }
        }
        Ok((B, info))
    }

    /// Fills `contrib[3f + c] = area_f ⟨∇ψ_c, X_f⟩` with `X = −∇u/|∇u|`; returns the faces
    /// where the direction is undefined (X = 0 there), with why.
    fn divergence_of_direction(
        &self,
        u: faer::ColRef<'_, f64>,
        contrib: &mut [f64],
    ) -> Vec<(usize, Direction)> {
        contrib
            .par_chunks_mut(3)
            .enumerate()
            .filter_map(|(face, out)| match self.face_contribution(face, u) {
                Ok(c) => {
                    out.copy_from_slice(&c);
                    None
                }
                Err(why) => {
                    out.fill(0.0);
                    Some((face, why))
                }
            })
            .collect()
    }

    /// `area ⟨∇ψ_c, X⟩` for the three corners of `face`, or why X is undefined there.
    fn face_contribution(
        &self,
        face: usize,
        u: faer::ColRef<'_, f64>,
    ) -> std::result::Result<[f64; 3], Direction> {
        let (f, g) = (self.faces[face], &self.geometry[face]);
        let uc = f.map(|v| u[v as usize]);
        let mut grad = [0.0; 2];
        for (value, hat) in uc.iter().zip(&g.grad_hat) {
            grad[0] += value * hat[0];
            grad[1] += value * hat[1];
        }
        let norm = grad[0].hypot(grad[1]);
        let u_max = uc.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if !u_max.is_normal() || !norm.is_normal() {
            return Err(Direction::Underflow);
        }
        // The direction is noise when the differences of u across the face are at the
        // round-off level of u itself (a face where u is flat, e.g. the face of a tetrahedron
        // opposite its source).
        let spread = uc.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x))
            - uc.iter().fold(f64::INFINITY, |m, &x| m.min(x));
        if !norm.is_finite() || spread <= FLAT_RELATIVE * u_max {
            return Err(Direction::Flat);
        }
        let x = [-grad[0] / norm, -grad[1] / norm];
        Ok(g.grad_hat.map(|hat| g.area * (hat[0] * x[0] + hat[1] * x[1])))
    }

    /// The heat system with the time multiplied by `100^(level + 1)` (factored on first use).
    fn longer_time_system(&self, level: usize) -> &Result<Llt<usize, f64>> {
        self.longer_time_heat[level].get_or_init(|| {
            let t = self.time * 100f64.powi(level as i32 + 1);
            let m = combine(&self.W, |i, j, w| {
                if self.isolated[i] || self.isolated[j] {
                    if i == j { 1.0 } else { 0.0 }
                } else {
                    t * w + if i == j { self.mass[i] } else { 0.0 }
                }
            });
            factor(&self.symbolic, &m, "longer-time heat system")
        })
    }
}

/// Why a face has no direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Direction {
    /// u underflowed (zero or subnormal) in the face.
    Underflow,
    /// u is flat to round-off in the face (or its gradient overflowed).
    Flat,
}

/// Below this relative spread `(max − min) / max |u|` across a face, `∇u` is round-off.
const FLAT_RELATIVE: f64 = 1e-12;

fn check_options(options: &HeatOptions) -> Result<()> {
    let m = options.time_multiplier;
    if !(m > 0.0 && m.is_finite()) {
        return Err(Error::InvalidGeodesicOption {
            name: "time_multiplier",
            value: m,
            expected: "positive and finite",
        });
    }
    if let HeatLaplacian::IntrinsicDelaunay { mollify } = options.laplacian {
        if !(mollify >= 0.0 && mollify.is_finite()) {
            return Err(Error::InvalidGeodesicOption {
                name: "mollify",
                value: mollify,
                expected: "≥ 0 and finite",
            });
        }
    }
    if let PoissonSolve::IdentityShift(eps) = options.poisson {
        if !(eps > 0.0 && eps.is_finite()) {
            return Err(Error::InvalidGeodesicOption {
                name: "identity shift",
                value: eps,
                expected: "positive and finite",
            });
        }
    }
    Ok(())
}

fn factor(
    symbolic: &SymbolicLlt<usize>,
    m: &SparseColMat<usize, f64>,
    system: &'static str,
) -> Result<Llt<usize, f64>> {
    Llt::try_new_with_symbolic(symbolic.clone(), m.as_ref(), Side::Lower)
        .map_err(|e| Error::SystemFactorization { system, detail: format!("{e:?}") })
}

/// A matrix with the sparsity pattern of `W` and values `value(i, j, W_ij)`.
fn combine(
    W: &SparseColMat<usize, f64>,
    value: impl Fn(usize, usize, f64) -> f64,
) -> SparseColMat<usize, f64> {
    let symbolic = W.symbolic();
    let mut values = Vec::with_capacity(W.val().len());
    for j in 0..W.ncols() {
        let rows = symbolic.row_idx_of_col_raw(j);
        let vals = W.val_of_col(j);
        for (&i, &w) in rows.iter().zip(vals) {
            values.push(value(i, j, w));
        }
    }
    SparseColMat::new(symbolic.to_owned().expect("allocation of a sparsity pattern"), values)
}

/// An interior edge is flipped when `½(cot α + cot β) < −DELAUNAY_TOLERANCE`, i.e. when
/// `cot α + cot β < −1e−12`: every edge is Delaunay to round-off, and the margin keeps (nearly)
/// co-circular quadrilaterals from being flipped back and forth.
const DELAUNAY_TOLERANCE: f64 = 5e-13;

/// Flip budget per halfedge (plus 1000 in all); the flips end long before in practice.
const FLIPS_PER_HALFEDGE: usize = 100;

/// The distinct edges (vertex pairs) of a face list.
struct EdgeSummary {
    /// Mean length over the distinct edges (0 without faces).
    mean_length: f64,
    /// Number of edges in exactly one face.
    n_boundary: usize,
    /// Total length of the edges in exactly one face.
    boundary_length: f64,
    /// Vertices of the edges in exactly one face.
    boundary_vertex: Vec<bool>,
}

impl EdgeSummary {
    /// From faces and their corner-opposite lengths (`lengths[t][c]` is the edge opposite
    /// corner c).
    fn new(faces: &[[u32; 3]], lengths: &[[f64; 3]], n_vertices: usize) -> Self {
        // The sides of the faces bucketed by their smaller vertex (a counting sort), as
        // (larger vertex, length).
        let mut start = vec![0usize; n_vertices + 1];
        for f in faces {
            for c in 0..3 {
                start[f[(c + 1) % 3].min(f[(c + 2) % 3]) as usize + 1] += 1;
            }
        }
        for v in 0..n_vertices {
            start[v + 1] += start[v];
        }
        let mut fill = start.clone();
        let mut sides = vec![(0u32, 0.0); start[n_vertices]];
        for (f, l) in faces.iter().zip(lengths) {
            for c in 0..3 {
                let (a, b) = (f[(c + 1) % 3], f[(c + 2) % 3]);
                let low = a.min(b) as usize;
                sides[fill[low]] = (a.max(b), l[c]);
                fill[low] += 1;
            }
        }
        let mut summary = Self {
            mean_length: 0.0,
            n_boundary: 0,
            boundary_length: 0.0,
            boundary_vertex: vec![false; n_vertices],
        };
        let (mut sum, mut count) = (0.0, 0usize);
        for v in 0..n_vertices {
            let bucket = &mut sides[start[v]..start[v + 1]];
            bucket.sort_unstable_by_key(|s| s.0);
            for group in bucket.chunk_by(|x, y| x.0 == y.0) {
                let (other, length) = group[0];
                sum += length;
                count += 1;
                if group.len() == 1 {
                    summary.n_boundary += 1;
                    summary.boundary_length += length;
                    summary.boundary_vertex[v] = true;
                    summary.boundary_vertex[other as usize] = true;
                }
            }
        }
        if count > 0 {
            summary.mean_length = sum / count as f64;
        }
        summary
    }
}

/// The power of two nearest to `h`, and the mesh scaled by its inverse (exactly: a power of two
/// does not round); vertices in no face are moved to the origin (they carry no geometry).
///
/// # Errors
/// [`Error::InvalidGeodesicOption`] when a scaled coordinate overflows.
fn unit_mesh(mesh: &TriMesh, h: f64) -> Result<(f64, TriMesh)> {
    // h is positive and finite, so the exponent is in [−1074, 1024].
    let e = h.log2().round() as i32;
    // 2^−e in two factors, each finite over that range.
    let (s1, s2) = (2f64.powi(-e / 2), 2f64.powi(-e - (-e / 2)));
    let mut used = vec![false; mesh.n_vertices()];
    for f in mesh.faces() {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let positions = mesh
        .positions()
        .iter()
        .zip(&used)
        .map(|(p, &u)| if u { p.map(|x| x * s1 * s2) } else { [0.0; 3] })
        .collect();
    let unit = mesh.with_positions(positions).map_err(|_| Error::InvalidGeodesicOption {
        name: "mesh extent in mean edge lengths",
        value: f64::INFINITY,
        expected: "finite (coordinates below 1e308 mean edge lengths)",
    })?;
    Ok((2f64.powi(e), unit))
}

/// Our error for fem-operators' refusal to build the intrinsic triangulation: an edge in more
/// than two faces, or in two faces that traverse it in the same direction (which
/// fem-operators reports as a non-manifold edge with two faces).
fn manifold_error(e: &FemError, faces: &[[u32; 3]]) -> Error {
    match *e {
        FemError::NonManifoldEdge { i, j, n_faces: 2 } => {
            let mut with_edge = faces.iter().enumerate().filter(|(_, f)| f.contains(&i) && f.contains(&j));
            match (with_edge.next(), with_edge.next()) {
                (Some((a, f)), Some((b, _))) => {
                    let c = f.iter().position(|&v| v == i).unwrap_or(0);
                    let edge = if f[(c + 1) % 3] == j { (i, j) } else { (j, i) };
                    Error::InconsistentOrientation { edge, faces: (a, b) }
                }
                _ => Error::NonManifoldEdge { edge: (i, j), n_faces: 2 },
            }
        }
        FemError::NonManifoldEdge { i, j, n_faces } => Error::NonManifoldEdge { edge: (i, j), n_faces },
        ref other => Error::Operators(other.clone()),
    }
}

/// Connected components through faces (union–find); isolated vertices get `usize::MAX`.
fn components(n: usize, faces: &[[u32; 3]]) -> (Vec<usize>, usize) {
    let mut sets = crate::union_find::UnionFind::new(n);
    let mut used = vec![false; n];
    for f in faces {
        for &v in f {
            used[v as usize] = true;
        }
        for &v in &f[1..] {
            sets.union(f[0] as usize, v as usize);
        }
    }
    let mut label = vec![usize::MAX; n];
    let mut component = vec![usize::MAX; n];
    let mut count = 0;
    for v in 0..n {
        if used[v] {
            let r = sets.find(v);
            if label[r] == usize::MAX {
                label[r] = count;
                count += 1;
            }
            component[v] = label[r];
        }
    }
    (component, count)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use opsurf_fem_operators::{RobustOptions, robust_operators};
    use opsurf_mesh_io::generate::{grid, icosphere};

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    /// A sheared grid: many non-Delaunay edges.
    fn sheared_grid() -> TriMesh {
        let mesh = grid(8, 8, 1.0, 1.0, false);
        let p = mesh.positions().iter().map(|x| [x[0] + 0.9 * x[1], x[1], 0.0]).collect();
        mesh.with_positions(p).unwrap()
    }

    fn assert_same_matrix(a: &SparseColMat<usize, f64>, b: &SparseColMat<usize, f64>, what: &str) {
        let d = a.to_dense() - b.to_dense();
        assert!(d.norm_max() < 1e-12 * b.to_dense().norm_max(), "{what}: {}", d.norm_max());
    }

    #[test]
    fn intrinsic_stiffness_matches_fem_operators() {
        // The mesh's own triangles: fem-operators' cotangent stiffness and lumped mass (W is
        // scale-invariant, the mass is in units of scale²).
        for mesh in [icosphere(2), grid(6, 5, 2.0, 1.0, true)] {
            let options = HeatOptions { laplacian: HeatLaplacian::Cotan, ..Default::default() };
            let solver = HeatGeodesics::new(&mesh, &options).unwrap();
            assert_same_matrix(&solver.W, &opsurf_fem_operators::stiffness(&mesh), "cotan W");
            let A = opsurf_fem_operators::mass(&mesh, MassKind::Lumped);
            for v in 0..mesh.n_vertices() {
                let expected: f64 = A.val_of_col(v).iter().sum();
                let ours = solver.mass[v] * solver.scale * solver.scale;
                assert!((ours - expected).abs() < 1e-12 * expected, "vertex {v}: {ours} vs {expected}");
            }
        }
        // The intrinsic Delaunay triangulation: fem-operators' robust operators with the same
        // mollification and flip rule.
        for mesh in [sheared_grid(), icosphere(2)] {
            let solver = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
            let robust = RobustOptions {
                mollify_factor: 1e-5,
                delaunay_tolerance: DELAUNAY_TOLERANCE,
                max_flips_per_edge: 300,
            };
            let (W, _, info) = robust_operators(&mesh, MassKind::Lumped, &robust).unwrap();
            assert_eq!(info.flips, solver.info().n_flips);
            assert_same_matrix(&solver.W, &W, "intrinsic Delaunay W");
        }
    }

    #[test]
    fn direction_divergence_matches_fem_gradient_and_divergence() {
        // On the mesh's own triangles, b = −D X with X = −G u / |G u| per face (fem-operators'
        // G and D = −Gᵀ diag(area)).
        let mesh = icosphere(3);
        let options = HeatOptions { laplacian: HeatLaplacian::Cotan, ..Default::default() };
        let solver = HeatGeodesics::new(&mesh, &options).unwrap();
        let n = mesh.n_vertices();
        let u = faer::Col::<f64>::from_fn(n, |i| (-(mesh.positions()[i][0] - 1.0).powi(2) * 3.0).exp());
        let mut contrib = vec![0.0; 3 * solver.faces.len()];
        assert!(solver.divergence_of_direction(u.as_ref(), &mut contrib).is_empty());
        let b: Vec<f64> = (0..n)
            .map(|v| {
                solver.corners[solver.corner_start[v]..solver.corner_start[v + 1]]
                    .iter()
                    .map(|&c| contrib[c])
                    .sum()
            })
            .collect();
        let G = opsurf_fem_operators::gradient(&mesh);
        let D = opsurf_fem_operators::divergence(&mesh);
        let gu = &G * &u;
        let X = faer::Col::<f64>::from_fn(3 * mesh.n_faces(), |r| {
            let t = r / 3;
            let norm = (gu[3 * t].powi(2) + gu[3 * t + 1].powi(2) + gu[3 * t + 2].powi(2)).sqrt();
            -gu[r] / norm
        });
        let expected = -(&D * &X);
        let scale = expected.norm_max();
        for v in 0..n {
            // Lengths are normalised inside the solver.
            let ours = b[v] * solver.scale;
            assert!((ours - expected[v]).abs() < 1e-12 * scale, "vertex {v}: {ours} vs {}", expected[v]);
        }
    }

    #[test]
    fn flips_make_every_edge_delaunay_and_keep_area() {
        let mesh = sheared_grid();
        let p = mesh.positions();
        let options = HeatOptions {
            laplacian: HeatLaplacian::IntrinsicDelaunay { mollify: 0.0 },
            ..Default::default()
        };
        let solver = HeatGeodesics::new(&mesh, &options).unwrap();
        assert!(solver.info().n_flips > 0);
        let s2 = solver.scale * solver.scale;
        let area_before: f64 = opsurf_fem_operators::face_areas(&mesh).iter().sum();
        let area_after: f64 = solver.geometry.iter().map(|g| g.area * s2).sum();
        assert!((area_after - area_before).abs() < 1e-12 * area_before);
        // Every interior edge is Delaunay: W_ij = −½(cot α + cot β) ≤ 0 up to round-off.
        let mut pairs: Vec<(u32, u32)> = solver
            .faces
            .iter()
            .flat_map(|f| (0..3).map(move |c| (f[c].min(f[(c + 1) % 3]), f[c].max(f[(c + 1) % 3]))))
            .collect();
        pairs.sort_unstable();
        let dense = solver.W.to_dense();
        for pair in pairs.chunk_by(|a, b| a == b).filter(|g| g.len() == 2) {
            let (i, j) = (pair[0].0 as usize, pair[0].1 as usize);
            assert!(dense[(i, j)] < 0.5e-9, "edge ({i}, {j}): {}", dense[(i, j)]);
        }
        // The flipped triangulation of a flat domain has lengths that are Euclidean distances
        // (length of the edge opposite corner c = 2 area |∇ψ_c|).
        for (f, g) in solver.faces.iter().zip(&solver.geometry) {
            for c in 0..3 {
                let l = 2.0 * g.area * g.grad_hat[c][0].hypot(g.grad_hat[c][1]) * solver.scale;
                let d = dist(p[f[(c + 1) % 3] as usize], p[f[(c + 2) % 3] as usize]);
                assert!((d - l).abs() < 1e-12, "{d} vs {l}");
            }
        }
    }
}
