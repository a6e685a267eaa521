//! The parametrised operators of thesis ch. 7.4 (spec part 2 §3.2): the Galerkin mass `A(a)`,
//! linear in the face areas, and the stiffness `W(x; a)`, linear in the squared edge lengths for
//! fixed areas, on a fixed connectivity ([`Topology`]).

use crate::error::{Error, Result};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use opsurf_mesh_io::TriMesh;

/// The fixed connectivity of a triangle mesh, with its edge list and an assembly plan for the
/// parametrised operators `A(a)` and `W(x; a)`.
///
/// * `edges()`: the |E| edges as sorted vertex pairs `[i, j]`, `i < j`, in lexicographic order
///   (deterministic, independent of face order);
/// * `face_edges()`: `FE[t][c]`, the index of the edge opposite corner c of face t (joining
///   corners c+1 and c+2, mod 3);
/// * the compressed-column pattern of the operators: both triangles, every diagonal entry.
///
/// Unknown vectors are ordered by this topology: face areas `a ∈ R^m` by face index, squared
/// edge lengths `x ∈ R^{|E|}` by edge index.
#[derive(Clone, Debug)]
pub struct Topology {
    n_vertices: usize,
    faces: Vec<[u32; 3]>,
    edges: Vec<[u32; 2]>,
    face_edges: Vec<[u32; 3]>,
    symbolic: SymbolicSparseColMat<usize>,
    /// Value slot of the diagonal entry of each vertex.
    diag_slot: Vec<usize>,
    /// Value slots of the entries (i, j) and (j, i) of each edge.
    edge_slots: Vec<[usize; 2]>,
}

impl Topology {
    /// The topology of `n_vertices` vertices and `faces` (0-based, no repeated vertex per face).
    ///
    /// # Errors
    /// [`Error::Mesh`] (index out of range, repeated vertex) when the faces are invalid.
    pub fn new(n_vertices: usize, faces: Vec<[u32; 3]>) -> Result<Self> {
        for (face, f) in faces.iter().enumerate() {
            for &i in f {
                if i as usize >= n_vertices {
                    return Err(opsurf_mesh_io::Error::IndexOutOfRange {
                        face,
                        index: u64::from(i),
                        n_vertices,
                    }
                    .into());
                }
            }
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                let vertex = if f[0] == f[1] || f[0] == f[2] { f[0] } else { f[1] };
                return Err(opsurf_mesh_io::Error::RepeatedVertex { face, vertex, corners: *f }.into());
            }
        }
        Ok(Self::build(n_vertices, faces))
    }

    /// The topology of a mesh (already validated).
    #[must_use]
    pub fn from_mesh(mesh: &TriMesh) -> Self {
        Self::build(mesh.n_vertices(), mesh.faces().to_vec())
    }

    fn build(n: usize, faces: Vec<[u32; 3]>) -> Self {
        let mut half: Vec<([u32; 2], u32)> = Vec::with_capacity(3 * faces.len());
        for (t, f) in faces.iter().enumerate() {
            for c in 0..3 {
                let (p, q) = (f[(c + 1) % 3], f[(c + 2) % 3]);
                half.push(([p.min(q), p.max(q)], (3 * t + c) as u32));
            }
        }
        half.sort_unstable();
        let mut edges: Vec<[u32; 2]> = Vec::with_capacity(half.len() / 2 + 1);
        let mut face_edges = vec![[0u32; 3]; faces.len()];
        for (e, h) in &half {
            if edges.last() != Some(e) {
                edges.push(*e);
            }
            let idx = (edges.len() - 1) as u32;
            face_edges[*h as usize / 3][*h as usize % 3] = idx;
        }
        // Column lists: the diagonal plus the neighbours, sorted.
        let mut cols: Vec<Vec<usize>> = (0..n).map(|j| vec![j]).collect();
        for &[i, j] in &edges {
            cols[j as usize].push(i as usize);
            cols[i as usize].push(j as usize);
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(n + 2 * edges.len());
        col_ptr.push(0);
        for c in &mut cols {
            c.sort_unstable();
            row_idx.extend_from_slice(c);
            col_ptr.push(row_idx.len());
        }
        let slot = |i: usize, j: usize| -> usize {
            let rows = &row_idx[col_ptr[j]..col_ptr[j + 1]];
            col_ptr[j] + rows.binary_search(&i).unwrap_or_else(|_| unreachable!("entry in pattern"))
        };
        let diag_slot = (0..n).map(|i| slot(i, i)).collect();
        let edge_slots = edges
            .iter()
            .map(|&[i, j]| [slot(i as usize, j as usize), slot(j as usize, i as usize)])
            .collect();
        let symbolic = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        Self { n_vertices: n, faces, edges, face_edges, symbolic, diag_slot, edge_slots }
    }

    /// Number of vertices n.
    #[must_use]
    pub fn n_vertices(&self) -> usize {
        self.n_vertices
    }

    /// Number of faces m.
    #[must_use]
    pub fn n_faces(&self) -> usize {
        self.faces.len()
    }

    /// Number of edges |E|.
    #[must_use]
    pub fn n_edges(&self) -> usize {
        self.edges.len()
    }

    /// Faces, m × 3.
    #[must_use]
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// Edges as sorted vertex pairs `[i, j]` (`i < j`), lexicographic order, |E| entries.
    #[must_use]
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// `FE[t][c]`: the edge opposite corner c of face t, m × 3.
    #[must_use]
    pub fn face_edges(&self) -> &[[u32; 3]] {
        &self.face_edges
    }

    /// The index of edge {i, j}, if it exists (binary search, O(log |E|)).
    #[must_use]
    pub fn edge_index(&self, i: u32, j: u32) -> Option<usize> {
        self.edges.binary_search(&[i.min(j), i.max(j)]).ok()
    }

    /// The squared edge lengths `x_e = |x_i − x_j|²` of the embedding `positions` (n × 3),
    /// one per edge.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] when `positions.len() != n`, [`Error::NonFinite`] for a NaN
    /// coordinate.
    pub fn squared_lengths(&self, positions: &[[f64; 3]]) -> Result<Vec<f64>> {
        self.check_positions(positions)?;
        Ok(self
            .edges
            .iter()
            .map(|&[i, j]| {
                let (p, q) = (positions[i as usize], positions[j as usize]);
                (0..3).map(|d| (p[d] - q[d]).powi(2)).sum()
            })
            .collect())
    }

    /// The face areas `a_T = ½ |(x_1 − x_0) × (x_2 − x_0)|` of the embedding `positions`.
    ///
    /// # Errors
    /// As [`Topology::squared_lengths`].
    pub fn areas(&self, positions: &[[f64; 3]]) -> Result<Vec<f64>> {
        self.check_positions(positions)?;
        Ok(self
            .faces
            .iter()
            .map(|f| {
                let p = f.map(|i| positions[i as usize]);
                let u = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]];
                let v = [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]];
                let c = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
                0.5 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()
            })
            .collect())
    }

    /// Face areas from squared edge lengths by Heron's formula,
    /// `16 a² = 2(x_0 x_1 + x_1 x_2 + x_2 x_0) − (x_0² + x_1² + x_2²)`.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`], [`Error::NonFinite`], [`Error::TriangleInequality`] when
    /// `16 a² < 0` beyond rounding (`−1e-12 Σ x²`; smaller negatives give area 0).
    pub fn heron_areas(&self, x: &[f64]) -> Result<Vec<f64>> {
        self.check_edge_vector("squared lengths x", x)?;
        self.face_edges
            .iter()
            .enumerate()
            .map(|(t, fe)| {
                let s = fe.map(|e| x[e as usize]);
                let q = s[0] * s[0] + s[1] * s[1] + s[2] * s[2];
                let a16 = 2.0 * (s[0] * s[1] + s[1] * s[2] + s[2] * s[0]) - q;
                if a16 < -1e-12 * q {
                    Err(Error::TriangleInequality { face: t, squared_lengths: s })
                } else {
                    Ok(0.25 * a16.max(0.0).sqrt())
                }
            })
            .collect()
    }

    /// The Galerkin mass `A(a) = Σ_T a_T P_Tᵀ M_ref P_T`, `M_ref = (1/12)[[2,1,1],[1,2,1],[1,1,2]]`
    /// (n × n, both triangles, diagonal stored): `A_ii = Σ_{T∋i} a_T/6`,
    /// `A_ij = Σ_{T∋{i,j}} a_T/12`. Linear in `a`; any real `a` is accepted (only finiteness is
    /// checked), so that linear combinations can be assembled.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] when `a.len() != m`, [`Error::NonFinite`].
    pub fn mass(&self, a: &[f64]) -> Result<SparseColMat<usize, f64>> {
        self.check_face_vector("areas a", a)?;
        let mut val = vec![0.0; self.symbolic.row_idx().len()];
        for ((f, fe), &at) in self.faces.iter().zip(&self.face_edges).zip(a) {
            for c in 0..3 {
                val[self.diag_slot[f[c] as usize]] += at / 6.0;
                let [s0, s1] = self.edge_slots[fe[c] as usize];
                val[s0] += at / 12.0;
                val[s1] += at / 12.0;
            }
        }
        Ok(SparseColMat::new(self.symbolic.clone(), val))
    }

    /// The cotangent stiffness `W(x; a) = Σ_T Σ_{e ⊂ T} c_{e,T} q_e q_eᵀ` with `q_e = δ_i − δ_j`
    /// and `c_{e,T} = (x_{e'} + x_{e''} − x_e)/(8 a_T) = ½ cot θ_e` (e', e'' the two other
    /// edges of T, θ_e the angle opposite e). PSD convention: `W_ij = −½(cot α + cot β)`,
    /// `W·1 = 0`. Linear in `x` for fixed `a` (any real `x` is accepted); with `a` the Heron
    /// areas of `x` it is the cotangent stiffness of the metric `x`.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`], [`Error::NonFinite`], [`Error::NonPositiveArea`] for a face
    /// with `a_T ≤ 0`.
    pub fn stiffness(&self, x: &[f64], a: &[f64]) -> Result<SparseColMat<usize, f64>> {
        self.check_edge_vector("squared lengths x", x)?;
        self.check_face_vector("areas a", a)?;
        if let Some((face, &value)) = a.iter().enumerate().find(|(_, v)| !(**v > 0.0)) {
            return Err(Error::NonPositiveArea { face, value });
        }
        let mut val = vec![0.0; self.symbolic.row_idx().len()];
        for ((f, fe), &at) in self.faces.iter().zip(&self.face_edges).zip(a) {
            let s = fe.map(|e| x[e as usize]);
            let inv = 1.0 / (8.0 * at);
            for c in 0..3 {
                let w = (s[(c + 1) % 3] + s[(c + 2) % 3] - s[c]) * inv;
                let (i, j) = (f[(c + 1) % 3] as usize, f[(c + 2) % 3] as usize);
                val[self.diag_slot[i]] += w;
                val[self.diag_slot[j]] += w;
                let [s0, s1] = self.edge_slots[fe[c] as usize];
                val[s0] -= w;
                val[s1] -= w;
            }
        }
        Ok(SparseColMat::new(self.symbolic.clone(), val))
    }

    /// `(W, A)` of an embedding with this connectivity: `W(x(X); a(X))` and `A(a(X))`, the
    /// cotangent stiffness and the Galerkin mass (equal to `opsurf_fem_operators::stiffness`
    /// and `mass(.., MassKind::Galerkin)` up to rounding).
    ///
    /// # Errors
    /// As [`Topology::squared_lengths`]; [`Error::NonPositiveArea`] for a degenerate face.
    pub fn operators(&self, positions: &[[f64; 3]]) -> Result<SurfaceOperators> {
        let x = self.squared_lengths(positions)?;
        let a = self.areas(positions)?;
        Ok(SurfaceOperators { W: self.stiffness(&x, &a)?, A: self.mass(&a)? })
    }

    fn check_positions(&self, positions: &[[f64; 3]]) -> Result<()> {
        if positions.len() != self.n_vertices {
            return Err(Error::LengthMismatch {
                what: "positions",
                expected: self.n_vertices,
                got: positions.len(),
            });
        }
        for (i, p) in positions.iter().enumerate() {
            if let Some(&value) = p.iter().find(|v| !v.is_finite()) {
                return Err(Error::NonFinite { what: "positions", index: i, value });
            }
        }
        Ok(())
    }

    fn check_face_vector(&self, what: &'static str, a: &[f64]) -> Result<()> {
        check_vector(what, a, self.faces.len())
    }

    fn check_edge_vector(&self, what: &'static str, x: &[f64]) -> Result<()> {
        check_vector(what, x, self.edges.len())
    }
}

fn check_vector(what: &'static str, v: &[f64], expected: usize) -> Result<()> {
    if v.len() != expected {
        return Err(Error::LengthMismatch { what, expected, got: v.len() });
    }
    if let Some((index, &value)) = v.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NonFinite { what, index, value });
    }
    Ok(())
}

/// The two inner products of a surface: the stiffness `W` (Dirichlet form, PSD, `W·1 = 0`)
/// and the Galerkin mass `A` (L² form), both n × n sparse with the pattern of the mesh edges.
#[derive(Clone, Debug)]
pub struct SurfaceOperators {
    /// The cotangent stiffness W.
    pub W: SparseColMat<usize, f64>,
    /// The Galerkin mass A.
    pub A: SparseColMat<usize, f64>,
}

impl SurfaceOperators {
    /// `(W, A)` of a mesh: its [`Topology`]'s operators at its own positions.
    ///
    /// # Errors
    /// [`Error::NonPositiveArea`] for a face of zero area.
    pub fn from_mesh(mesh: &TriMesh) -> Result<Self> {
        Topology::from_mesh(mesh).operators(mesh.positions())
    }

    /// Number of vertices n.
    #[must_use]
    pub fn n_vertices(&self) -> usize {
        self.A.nrows()
    }
}
