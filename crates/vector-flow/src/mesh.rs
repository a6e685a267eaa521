//! The target surface as advection needs it ([`FlowMesh`]: per-face geometry and edge
//! adjacency), points on it ([`SurfacePoint`]: a face and barycentric coordinates) and
//! continuous maps into it ([`SurfaceMap`]).

use crate::error::{Error, Result};
use opsurf_mesh_io::TriMesh;
use std::collections::HashMap;

/// No neighbour across an edge (a boundary edge).
pub(crate) const NO_FACE: u32 = u32::MAX;

/// A triangle mesh with what exact advection needs: unit normals, areas, the gradients of
/// the hat functions on every face, the face across every edge, and the faces around every
/// vertex.
///
/// Corner convention (as in fem-operators): edge `c` of face t is the edge *opposite* corner
/// c, joining corners `c+1` and `c+2` (mod 3); `∇φ_c|_t = N_t × e_c / (2 a_t)` with
/// `e_c = x_{c+2} − x_{c+1}`.
///
/// Invariants: every edge has one or two faces (edge-manifold); faces of zero area have zero
/// gradients, so a point on them does not move.
#[derive(Clone, Debug)]
pub struct FlowMesh {
    pub(crate) positions: Vec<[f64; 3]>,
    pub(crate) faces: Vec<[u32; 3]>,
    pub(crate) normals: Vec<[f64; 3]>,
    pub(crate) areas: Vec<f64>,
    pub(crate) grads: Vec<[[f64; 3]; 3]>,
    /// Area-weighted vertex normals (not normalised).
    pub(crate) vertex_normals: Vec<[f64; 3]>,
    /// `neighbour[t][c] = (t', c')`: the face across edge c of t and the corner of t' opposite
    /// the shared edge; `(NO_FACE, 0)` on the boundary.
    pub(crate) neighbour: Vec<[(u32, u8); 3]>,
    /// CSR of `(face, corner)` pairs around each vertex.
    pub(crate) vertex_offsets: Vec<usize>,
    pub(crate) vertex_faces: Vec<(u32, u8)>,
}

impl FlowMesh {
    /// Builds the advection structure of `mesh`.
    ///
    /// # Errors
    /// [`Error::NonManifoldEdge`] for an edge with more than two faces, [`Error::Empty`] for a
    /// mesh without faces.
    pub fn new(mesh: &TriMesh) -> Result<Self> {
        let faces = mesh.faces().to_vec();
        if faces.is_empty() {
            return Err(Error::Empty { what: "mesh faces" });
        }
        let positions = mesh.positions().to_vec();
        let normals = opsurf_fem_operators::face_normals(mesh);
        let areas = opsurf_fem_operators::face_areas(mesh);
        let grads = opsurf_fem_operators::hat_gradients(mesh);
        let mut edges: HashMap<(u32, u32), Vec<(u32, u8)>> = HashMap::with_capacity(faces.len() * 2);
        for (t, f) in faces.iter().enumerate() {
            for c in 0..3 {
                let (a, b) = (f[(c + 1) % 3], f[(c + 2) % 3]);
                let key = (a.min(b), a.max(b));
                let entry = edges.entry(key).or_default();
                if entry.len() == 2 {
                    return Err(Error::NonManifoldEdge { a: key.0, b: key.1, face: t });
                }
                entry.push((t as u32, c as u8));
            }
        }
        let mut neighbour = vec![[(NO_FACE, 0u8); 3]; faces.len()];
        for list in edges.values() {
            if let [(t0, c0), (t1, c1)] = list[..] {
                neighbour[t0 as usize][c0 as usize] = (t1, c1);
                neighbour[t1 as usize][c1 as usize] = (t0, c0);
            }
        }
        let n = positions.len();
        let mut counts = vec![0usize; n + 1];
        for f in &faces {
            for &v in f {
                counts[v as usize + 1] += 1;
            }
        }
        for i in 0..n {
            counts[i + 1] += counts[i];
        }
        let vertex_offsets = counts.clone();
        let mut fill = counts;
        let mut vertex_faces = vec![(0u32, 0u8); 3 * faces.len()];
        for (t, f) in faces.iter().enumerate() {
            for (c, &v) in f.iter().enumerate() {
                vertex_faces[fill[v as usize]] = (t as u32, c as u8);
                fill[v as usize] += 1;
            }
        }
        let mut vertex_normals = vec![[0.0; 3]; n];
        for (t, f) in faces.iter().enumerate() {
            for &v in f {
                for d in 0..3 {
                    vertex_normals[v as usize][d] += areas[t] * normals[t][d];
                }
            }
        }
        Ok(Self {
            positions,
            faces,
            normals,
            areas,
            grads,
            vertex_normals,
            neighbour,
            vertex_offsets,
            vertex_faces,
        })
    }

    /// Number of vertices.
    #[must_use]
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces.
    #[must_use]
    pub fn n_faces(&self) -> usize {
        self.faces.len()
    }

    /// The faces (counter-clockwise vertex triples).
    #[must_use]
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// The vertex positions.
    #[must_use]
    pub fn positions(&self) -> &[[f64; 3]] {
        &self.positions
    }

    /// Unit face normals (zero for faces of zero area).
    #[must_use]
    pub fn normals(&self) -> &[[f64; 3]] {
        &self.normals
    }

    /// Whether every edge has two faces.
    #[must_use]
    pub fn is_closed(&self) -> bool {
        self.neighbour.iter().all(|n| n.iter().all(|&(t, _)| t != NO_FACE))
    }

    /// The `(face, corner)` pairs around vertex `v`.
    pub(crate) fn faces_around(&self, v: u32) -> &[(u32, u8)] {
        let v = v as usize;
        &self.vertex_faces[self.vertex_offsets[v]..self.vertex_offsets[v + 1]]
    }

    /// The 3-D position of a surface point.
    #[must_use]
    pub fn position(&self, p: &SurfacePoint) -> [f64; 3] {
        let f = self.faces[p.face as usize];
        let mut x = [0.0; 3];
        for (&v, &w) in f.iter().zip(&p.bary) {
            let q = self.positions[v as usize];
            for d in 0..3 {
                x[d] += w * q[d];
            }
        }
        x
    }

    /// The point at vertex `v` (on its first incident face).
    ///
    /// # Errors
    /// [`Error::VertexOutOfRange`] for a vertex the mesh does not have or that no face uses.
    pub fn vertex_point(&self, v: u32) -> Result<SurfacePoint> {
        if v as usize >= self.n_vertices() {
            return Err(Error::VertexOutOfRange { entry: 0, vertex: v, n_vertices: self.n_vertices() });
        }
        let &(t, c) = self.faces_around(v).first().ok_or(Error::VertexOutOfRange {
            entry: 0,
            vertex: v,
            n_vertices: self.n_vertices(),
        })?;
        let mut bary = [0.0; 3];
        bary[c as usize] = 1.0;
        Ok(SurfacePoint { face: t, bary })
    }

    /// The surface normal at a point: the barycentric interpolation of the area-weighted vertex
    /// normals (not normalised; smoother than the face normal at vertices and edges).
    #[must_use]
    pub fn smooth_normal(&self, p: &SurfacePoint) -> [f64; 3] {
        let f = self.faces[p.face as usize];
        let mut n = [0.0; 3];
        for (&v, &w) in f.iter().zip(&p.bary) {
            for (nd, vd) in n.iter_mut().zip(self.vertex_normals[v as usize]) {
                *nd += w * vd;
            }
        }
        n
    }

    /// Interpolates a per-vertex function `f` at a surface point (`Σ_c b_c f(v_c)`).
    #[must_use]
    pub fn interpolate(&self, f: &[f64], p: &SurfacePoint) -> f64 {
        let face = self.faces[p.face as usize];
        (0..3).map(|c| p.bary[c] * f[face[c] as usize]).sum()
    }
}

/// A point on a triangle mesh: a face and barycentric coordinates (`b_c ≥ 0`, `Σ b_c = 1`),
/// `x = Σ_c b_c x_{f[c]}`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// The face index.
    pub face: u32,
    /// Barycentric coordinates with respect to the face's corners, in face order.
    pub bary: [f64; 3],
}

/// A continuous map `T: M → N` from the vertices of a source mesh M to points on a target
/// mesh N, one [`SurfacePoint`] of N per source vertex. Its matrix `Π_T` (n_M × n_N) is
/// row-stochastic with up to three non-zeros per row, and its functional map is
/// `C_T = Φ_Mᵀ A_M Π_T Φ_N` (k_M × k_N; fmap's `C_12` with shape 1 = N, shape 2 = M).
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceMap {
    points: Vec<SurfacePoint>,
}

impl SurfaceMap {
    /// Wraps the images of the source vertices, checked against the target mesh.
    ///
    /// # Errors
    /// [`Error::Empty`] for no point, [`Error::FaceOutOfRange`] for a face the target lacks,
    /// [`Error::NonFinite`] / [`Error::InvalidBarycentric`] for coordinates that are not finite,
    /// negative (below −1e-9) or do not sum to 1 (to 1e-9).
    pub fn new(points: Vec<SurfacePoint>, target: &FlowMesh) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::Empty { what: "surface map" });
        }
        for (i, p) in points.iter().enumerate() {
            if p.face as usize >= target.n_faces() {
                return Err(Error::FaceOutOfRange { point: i, face: p.face, n_faces: target.n_faces() });
            }
            if let Some(&value) = p.bary.iter().find(|b| !b.is_finite()) {
                return Err(Error::NonFinite { what: "barycentric", index: i, value });
            }
            let sum: f64 = p.bary.iter().sum();
            if p.bary.iter().any(|&b| b < -1e-9) || (sum - 1.0).abs() > 1e-9 {
                return Err(Error::InvalidBarycentric { point: i, bary: p.bary });
            }
        }
        Ok(Self { points })
    }

    /// The identity of a mesh onto itself: vertex i ↦ vertex i.
    ///
    /// # Errors
    /// [`Error::VertexOutOfRange`] if a vertex has no face.
    pub fn identity(target: &FlowMesh) -> Result<Self> {
        let points = (0..target.n_vertices() as u32)
            .map(|v| target.vertex_point(v).map_err(|e| with_entry(e, v as usize)))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { points })
    }

    /// The map sending source vertex i to target vertex `vertices[i]`.
    ///
    /// # Errors
    /// [`Error::Empty`] for an empty list, [`Error::VertexOutOfRange`] for an index the target
    /// does not have (naming the entry).
    pub fn from_vertices(vertices: &[u32], target: &FlowMesh) -> Result<Self> {
        if vertices.is_empty() {
            return Err(Error::Empty { what: "vertex map" });
        }
        let points = vertices
            .iter()
            .enumerate()
            .map(|(i, &v)| target.vertex_point(v).map_err(|e| with_entry(e, i)))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { points })
    }

    /// The image points, one per source vertex.
    #[must_use]
    pub fn points(&self) -> &[SurfacePoint] {
        &self.points
    }

    /// Number of source vertices.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false (a map has at least one point).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The 3-D positions of the images.
    #[must_use]
    pub fn positions(&self, target: &FlowMesh) -> Vec<[f64; 3]> {
        self.points.iter().map(|p| target.position(p)).collect()
    }

    /// The vertex rounding: each image replaced by the corner of its face with the largest
    /// barycentric weight (ties to the lowest corner).
    #[must_use]
    pub fn vertex_rounding(&self, target: &FlowMesh) -> Vec<u32> {
        self.points
            .iter()
            .map(|p| {
                let mut best = 0;
                for c in 1..3 {
                    if p.bary[c] > p.bary[best] {
                        best = c;
                    }
                }
                target.faces[p.face as usize][best]
            })
            .collect()
    }

    /// The vertex rounding as an fmap [`opsurf_fmap::PointMap`] `T_21` (shape 2 = source).
    ///
    /// # Errors
    /// As [`opsurf_fmap::PointMap::new`].
    pub fn to_point_map(&self, target: &FlowMesh) -> Result<opsurf_fmap::PointMap> {
        Ok(opsurf_fmap::PointMap::new(self.vertex_rounding(target), target.n_vertices())?)
    }

    /// The map as an fmap [`opsurf_fmap::PrecisePointMap`] `T_21` (shape 2 = source, shape 1 =
    /// target): per source vertex, the target triangle's vertices and the barycentric weights.
    ///
    /// # Errors
    /// As [`opsurf_fmap::PrecisePointMap::new`].
    pub fn to_precise(&self, target: &FlowMesh) -> Result<opsurf_fmap::PrecisePointMap> {
        let triangles = self.points.iter().map(|p| target.faces[p.face as usize]).collect();
        let weights = self.points.iter().map(|p| p.bary).collect();
        Ok(opsurf_fmap::PrecisePointMap::new(triangles, weights, target.n_vertices())?)
    }

    /// The inverse of [`SurfaceMap::to_precise`]: an fmap precise map `T_21` (shape 1 = the
    /// target, e.g. from [`opsurf_fmap::fmap_to_p2p_precise`]) as a surface map. A triangle
    /// that is a face of the target keeps its weights (reordered to the face's corners); a
    /// degenerate triple (the image is a vertex, `[v, v, v]`) or a triple that is not a face
    /// goes to the vertex of largest weight.
    ///
    /// # Errors
    /// [`Error::SizeMismatch`] when the precise map is not into a mesh with the target's
    /// vertex count, [`Error::VertexOutOfRange`] for a vertex no face uses.
    pub fn from_precise(map: &opsurf_fmap::PrecisePointMap, target: &FlowMesh) -> Result<Self> {
        if map.n1() != target.n_vertices() {
            return Err(Error::SizeMismatch {
                operation: "SurfaceMap::from_precise",
                left: "precise map codomain",
                left_size: map.n1().to_string(),
                right: "target vertices",
                right_size: target.n_vertices().to_string(),
            });
        }
        let mut by_vertices: HashMap<[u32; 3], u32> = HashMap::with_capacity(target.n_faces());
        for (t, f) in target.faces.iter().enumerate() {
            let mut key = *f;
            key.sort_unstable();
            by_vertices.insert(key, t as u32);
        }
        let points = map
            .triangles()
            .iter()
            .zip(map.weights())
            .enumerate()
            .map(|(i, (tri, w))| {
                let mut key = *tri;
                key.sort_unstable();
                if let Some(&t) = by_vertices.get(&key) {
                    let f = target.faces[t as usize];
                    let mut bary = [0.0; 3];
                    for (c, &v) in f.iter().enumerate() {
                        bary[c] = tri.iter().zip(w).filter(|(u, _)| **u == v).map(|(_, x)| x).sum();
                    }
                    let s: f64 = bary.iter().sum();
                    if s > 0.0 {
                        return Ok(SurfacePoint { face: t, bary: bary.map(|b| b / s) });
                    }
                }
                let best = (0..3).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap_or(0);
                target.vertex_point(tri[best]).map_err(|e| with_entry(e, i))
            })
            .collect::<Result<Vec<_>>>()?;
        Self::new(points, target)
    }

    pub(crate) fn points_mut(&mut self) -> &mut [SurfacePoint] {
        &mut self.points
    }
}

fn with_entry(e: Error, entry: usize) -> Error {
    match e {
        Error::VertexOutOfRange { vertex, n_vertices, .. } => {
            Error::VertexOutOfRange { entry, vertex, n_vertices }
        }
        other => other,
    }
}
