//! Edge topology of a triangle mesh and the sparse pattern `{diagonal} ∪ {edges}` shared by
//! every operator of this crate (A, W, and their derivatives).
//!
//! Edges are the sorted vertex pairs `(i, j)`, `i < j`, numbered in lexicographic order, so the
//! numbering depends only on the face list. `face_edges[t][c]` is the edge opposite corner `c`
//! of face `t` (spec §1.1, `FE[t][c]`).
//!
//! The numbering (edges, face edges, sparse pattern) is that of `opsurf_shape_diff::Topology`
//! (checked in `tests/full_basis.rs`), so edge and face vectors move between the two crates
//! unchanged. The type stays separate because its API differs: it takes a face slice and
//! rejects non-manifold edges, keeps the edge → face incidence ([`Topology::edge_faces`]) and
//! the value slots the Jacobians assemble into, and its geometry is infallible
//! (`heron_areas` gives `None` per violating face instead of an error).

use crate::error::{Error, Result};
use faer::Mat;
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use rayon::prelude::*;

/// Edges, face → edge incidence and the symmetric sparse pattern of a mesh.
#[derive(Clone, Debug)]
pub struct Topology {
    n_vertices: usize,
    faces: Vec<[u32; 3]>,
    edges: Vec<[u32; 2]>,
    face_edges: Vec<[u32; 3]>,
    edge_faces: Vec<[u32; 2]>,
    symbolic: SymbolicSparseColMat<usize>,
    /// Slot of the diagonal entry of each vertex in the value array.
    diag_slot: Vec<usize>,
    /// Slots of (i, j) and (j, i) for each edge.
    edge_slot: Vec<[usize; 2]>,
}

/// Marker for "no second face" in `edge_faces` (boundary edge).
pub const NO_FACE: u32 = u32::MAX;

impl Topology {
    /// Builds the topology of `faces` over `n_vertices` vertices.
    ///
    /// # Errors
    /// [`Error::NonManifoldEdge`] for an edge shared by more than two faces,
    /// [`Error::DimensionMismatch`] for a face index `>= n_vertices`.
    pub fn new(n_vertices: usize, faces: &[[u32; 3]]) -> Result<Self> {
        for f in faces {
            for &v in f {
                if v as usize >= n_vertices {
                    return Err(Error::DimensionMismatch {
                        what: "face vertex index bound",
                        expected: n_vertices,
                        got: v as usize + 1,
                    });
                }
            }
        }
        // Half-edges (min, max, face, corner), sorted: edges are the distinct pairs.
        let mut half: Vec<(u32, u32, u32, u8)> = Vec::with_capacity(3 * faces.len());
        for (t, f) in faces.iter().enumerate() {
            for c in 0..3 {
                let (a, b) = (f[(c + 1) % 3], f[(c + 2) % 3]);
                half.push((a.min(b), a.max(b), t as u32, c as u8));
            }
        }
        half.par_sort_unstable();
        let mut edges: Vec<[u32; 2]> = Vec::new();
        let mut edge_faces: Vec<[u32; 2]> = Vec::new();
        let mut face_edges = vec![[0u32; 3]; faces.len()];
        let mut k = 0;
        while k < half.len() {
            let (i, j, _, _) = half[k];
            let mut l = k;
            while l < half.len() && half[l].0 == i && half[l].1 == j {
                l += 1;
            }
            if l - k > 2 {
                return Err(Error::NonManifoldEdge { i: i as usize, j: j as usize, count: l - k });
            }
            let e = edges.len() as u32;
            edges.push([i, j]);
            let mut ef = [NO_FACE; 2];
            for (s, h) in half[k..l].iter().enumerate() {
                ef[s] = h.2;
                face_edges[h.2 as usize][h.3 as usize] = e;
            }
            edge_faces.push(ef);
            k = l;
        }
        // Symmetric pattern: column j holds j itself and every neighbour, sorted.
        let mut cols: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n_vertices];
        for (e, &[i, j]) in edges.iter().enumerate() {
            cols[j as usize].push((i as usize, 2 * e));
            cols[i as usize].push((j as usize, 2 * e + 1));
        }
        let mut col_ptr = Vec::with_capacity(n_vertices + 1);
        let mut row_idx = Vec::with_capacity(n_vertices + 2 * edges.len());
        let mut diag_slot = vec![0; n_vertices];
        let mut edge_slot = vec![[0usize; 2]; edges.len()];
        col_ptr.push(0);
        for (j, col) in cols.iter_mut().enumerate() {
            col.push((j, usize::MAX));
            col.sort_unstable();
            for &(i, tag) in col.iter() {
                let slot = row_idx.len();
                row_idx.push(i);
                if tag == usize::MAX {
                    diag_slot[j] = slot;
                } else {
                    edge_slot[tag / 2][tag % 2] = slot;
                }
            }
            col_ptr.push(row_idx.len());
        }
        let symbolic = SymbolicSparseColMat::new_checked(n_vertices, n_vertices, col_ptr, None, row_idx);
        Ok(Self {
            n_vertices,
            faces: faces.to_vec(),
            edges,
            face_edges,
            edge_faces,
            symbolic,
            diag_slot,
            edge_slot,
        })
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

    /// The faces (m × 3).
    #[must_use]
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// The edges as sorted vertex pairs `(i, j)`, `i < j`, in lexicographic order.
    #[must_use]
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// `face_edges()[t][c]`: the edge opposite corner `c` of face `t`.
    #[must_use]
    pub fn face_edges(&self) -> &[[u32; 3]] {
        &self.face_edges
    }

    /// The one or two faces of each edge (second entry [`NO_FACE`] on the boundary).
    #[must_use]
    pub fn edge_faces(&self) -> &[[u32; 2]] {
        &self.edge_faces
    }

    /// Number of stored entries of the pattern (`n + 2|E|`).
    #[must_use]
    pub fn nnz(&self) -> usize {
        self.n_vertices + 2 * self.edges.len()
    }

    /// The symmetric matrix with diagonal `diag` (n) and off-diagonal `off[e]` at `(i, j)` and
    /// `(j, i)` for each edge `e = (i, j)`.
    pub(crate) fn assemble(&self, diag: &[f64], off: &[f64]) -> SparseColMat<usize, f64> {
        let mut val = vec![0.0; self.nnz()];
        for (v, &s) in self.diag_slot.iter().enumerate() {
            val[s] = diag[v];
        }
        for (e, s) in self.edge_slot.iter().enumerate() {
            val[s[0]] = off[e];
            val[s[1]] = off[e];
        }
        SparseColMat::new(self.symbolic.clone(), val)
    }

    /// The FEM (Galerkin) mass A(a) = Σ_T a_T P_Tᵀ M_ref P_T of face areas `a` (spec §1.2).
    pub(crate) fn mass_from_areas(&self, a: &[f64]) -> SparseColMat<usize, f64> {
        let (diag, off) = self.mass_entries(a);
        self.assemble(&diag, &off)
    }

    /// Diagonal and edge entries of A(a): `A_ii = Σ_{T∋i} a_T/6`, `A_ij = Σ_{T∋ij} a_T/12`.
    pub(crate) fn mass_entries(&self, a: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut diag = vec![0.0; self.n_vertices];
        for (f, &at) in self.faces.iter().zip(a) {
            for &v in f {
                diag[v as usize] += at / 6.0;
            }
        }
        let off: Vec<f64> = self
            .edge_faces
            .iter()
            .map(|ef| ef.iter().filter(|&&t| t != NO_FACE).map(|&t| a[t as usize] / 12.0).sum())
            .collect();
        (diag, off)
    }

    /// The stiffness W = Σ_e w_e q_e q_eᵀ of per-edge weights w (`W_ij = −w_e`, W·1 = 0).
    pub(crate) fn stiffness_from_weights(&self, w: &[f64]) -> SparseColMat<usize, f64> {
        let mut diag = vec![0.0; self.n_vertices];
        for (&[i, j], &we) in self.edges.iter().zip(w) {
            diag[i as usize] += we;
            diag[j as usize] += we;
        }
        let off: Vec<f64> = w.iter().map(|v| -v).collect();
        self.assemble(&diag, &off)
    }

    /// Per-edge weights `w_e = Σ_{T∋e} c_{e,T}`, `c_{e,T} = (x_o1 + x_o2 − x_e)/(8 a_T)`, from
    /// per-edge squared lengths `x` and per-face areas `a` (spec §1.3).
    pub(crate) fn cot_weights(&self, x: &[f64], a: &[f64]) -> Vec<f64> {
        let mut w = vec![0.0; self.edges.len()];
        for (t, fe) in self.face_edges.iter().enumerate() {
            let xs = fe.map(|e| x[e as usize]);
            let inv = 1.0 / (8.0 * a[t]);
            for c in 0..3 {
                w[fe[c] as usize] += (xs[(c + 1) % 3] + xs[(c + 2) % 3] - xs[c]) * inv;
            }
        }
        w
    }

    /// Squared edge lengths of vertex positions `p`.
    #[must_use]
    pub fn squared_lengths(&self, p: &[[f64; 3]]) -> Vec<f64> {
        self.edges
            .iter()
            .map(|&[i, j]| {
                let d = sub(p[i as usize], p[j as usize]);
                dot(d, d)
            })
            .collect()
    }

    /// Face areas of vertex positions `p`.
    #[must_use]
    pub fn areas(&self, p: &[[f64; 3]]) -> Vec<f64> {
        self.faces
            .iter()
            .map(|f| {
                let c =
                    cross(sub(p[f[1] as usize], p[f[0] as usize]), sub(p[f[2] as usize], p[f[0] as usize]));
                0.5 * dot(c, c).sqrt()
            })
            .collect()
    }

    /// Face areas from squared edge lengths by Heron's formula in the stable form
    /// `16 a² = 2(x₀x₁ + x₁x₂ + x₂x₀) − (x₀² + x₁² + x₂²)`; `None` in the entry of a face that
    /// violates the triangle inequality (negative 16 a²).
    #[must_use]
    pub fn heron_areas(&self, x: &[f64]) -> Vec<Option<f64>> {
        self.face_edges
            .iter()
            .map(|fe| {
                let [a, b, c] = fe.map(|e| x[e as usize]);
                let s = 2.0 * (a * b + b * c + c * a) - (a * a + b * b + c * c);
                (s >= 0.0 && a > 0.0 && b > 0.0 && c > 0.0).then(|| 0.25 * s.sqrt())
            })
            .collect()
    }
}

/// `Yᵀ S Y` for a sparse symmetric S (n × n) and a dense Y (n × k), symmetrised.
pub(crate) fn project(S: &SparseColMat<usize, f64>, Y: faer::MatRef<'_, f64>) -> Mat<f64> {
    let SY = S * Y;
    let mut P = Y.transpose() * &SY;
    symmetrize(&mut P);
    P
}

/// `P ← (P + Pᵀ)/2`.
pub(crate) fn symmetrize(P: &mut Mat<f64>) {
    let k = P.nrows();
    for j in 0..k {
        for i in 0..j {
            let v = 0.5 * (P[(i, j)] + P[(j, i)]);
            P[(i, j)] = v;
            P[(j, i)] = v;
        }
    }
}

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
