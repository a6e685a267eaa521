//! Deformation fields as operators (thesis ch. 8, spec part 2 §4): the unified shape difference
//! `S(X_N)`, the infinitesimal shape difference `Δ_U` of a displacement field U (Jacobian and
//! edge forms), the rates `Ȧ`, `Ẇ`, the first-order offset term, and their volumetric
//! (tetrahedral) versions.
//!
//! # The math (spec §4.1–4.3, our reconstruction \[D\])
//!
//! On a simplex T (triangle or tetrahedron) of the undeformed shape M with measure `μ_T`
//! (area or volume) and hat-function gradients `∇φ_c` (stacked as `G_T`):
//!
//! ```text
//! unified        S(X_N) = Σ_T μ_T^M · G_T(X_N)ᵀ G_T(X_N)                 (= W_M iff isometric)
//! Jacobian       J_T = Σ_c u_c ∇φ_cᵀ,  div_T U = tr J_T
//! infinitesimal  Δ_U = dS(X + tU)/dt|₀ = −Σ_T μ_T G_Tᵀ (J_T + J_Tᵀ) G_T
//! area rate      Ȧ = Σ_T μ_T (div_T U) M_T            (M_T the Galerkin element mass / μ_T)
//! Dirichlet rate Ẇ = Δ_U + Σ_T μ_T (div_T U) G_Tᵀ G_T
//! ```
//!
//! Edge form (triangles): with `ẋ_e = 2⟨x_i − x_j, u_i − u_j⟩`, `c_e = (x_o1 + x_o2 − x_e)/(8a)`
//! and `ȧ = ½ Σ_e c_e ẋ_e`, `Δ_U|_T = Σ_e [(ẋ_o1 + ẋ_o2 − ẋ_e)/(8a) − 2 c_e ȧ/a] q_e q_eᵀ`, so
//! Δ_U depends on U only through the first-order edge-length changes. Δ_U is linear in U,
//! symmetric, zero on rigid motions `U = ω × X + b`, and `Δ_X = −2W`.
//!
//! All operators are n × n sparse matrices with the sparsity of W (both triangles stored); the
//! operator acting on functions is `A⁻¹Δ_U`, whose matrix in an A-orthonormal basis is `ΦᵀΔ_UΦ`.

use crate::error::{Error, Result};
use faer::sparse::{SparseColMat, SymbolicSparseColMat, Triplet};
use faer::{Mat, MatRef};
use opsurf_mesh_io::{TetMesh, TriMesh};
use rayon::prelude::*;

/// Simplices per rayon task in the per-element loops.
const MIN_PAR: usize = 2048;

/// One simplex of the undeformed shape: its measure and the gradients of its V hat functions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Element<const V: usize> {
    /// Area (V = 3) or volume (V = 4).
    pub measure: f64,
    /// `∇φ_c` ∈ R³ for each corner c (they sum to zero).
    pub grads: [[f64; 3]; V],
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Measure and gradients of a simplex with corners `p` (V = 3: triangle in R³, V = 4:
/// tetrahedron); `None` when it is degenerate (zero or non-finite measure).
#[must_use]
pub fn element<const V: usize>(p: &[[f64; 3]; V]) -> Option<Element<V>> {
    let mut grads = [[0.0; 3]; V];
    let measure;
    match V {
        3 => {
            let (e1, e2) = (sub(p[1], p[0]), sub(p[2], p[0]));
            let n2 = cross(e1, e2);
            let r2 = dot(n2, n2);
            if !(r2 > 0.0 && r2.is_finite()) {
                return None;
            }
            measure = 0.5 * r2.sqrt();
            // ∇φ_c = n × e_c / |n|², e_c the edge opposite c (counter-clockwise).
            for c in 0..3 {
                let e = sub(p[(c + 2) % 3], p[(c + 1) % 3]);
                grads[c] = cross(n2, e).map(|v| v / r2);
            }
        }
        4 => {
            let (e1, e2, e3) = (sub(p[1], p[0]), sub(p[2], p[0]), sub(p[3], p[0]));
            let det = dot(e1, cross(e2, e3));
            if !(det.abs() > 0.0 && det.is_finite()) {
                return None;
            }
            measure = det.abs() / 6.0;
            // Rows of E⁻¹ (E = [e1 e2 e3]) are the gradients of φ_1, φ_2, φ_3.
            grads[1] = cross(e2, e3).map(|v| v / det);
            grads[2] = cross(e3, e1).map(|v| v / det);
            grads[3] = cross(e1, e2).map(|v| v / det);
            for d in 0..3 {
                grads[0][d] = -(grads[1][d] + grads[2][d] + grads[3][d]);
            }
        }
        _ => return None,
    }
    Some(Element { measure, grads })
}

/// Sparsity pattern of an n × n operator assembled from V-vertex cells, with the value slot of
/// every (cell, corner, corner) contribution.
#[derive(Clone, Debug)]
struct Pattern<const V: usize> {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    slots: Vec<[[usize; V]; V]>,
}

impl<const V: usize> Pattern<V> {
    fn new(n: usize, cells: &[[u32; V]]) -> Self {
        let mut cols: Vec<Vec<usize>> = vec![Vec::new(); n];
        for c in cells {
            for &i in c {
                for &j in c {
                    cols[j as usize].push(i as usize);
                }
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0);
        let mut row_idx = Vec::new();
        for col in &mut cols {
            col.sort_unstable();
            col.dedup();
            row_idx.extend_from_slice(col);
            col_ptr.push(row_idx.len());
        }
        let slots = cells
            .iter()
            .map(|c| {
                let mut s = [[0usize; V]; V];
                for (a, &i) in c.iter().enumerate() {
                    for (b, &j) in c.iter().enumerate() {
                        let (lo, hi) = (col_ptr[j as usize], col_ptr[j as usize + 1]);
                        let off = row_idx[lo..hi].binary_search(&(i as usize)).unwrap_or(0);
                        s[a][b] = lo + off;
                    }
                }
                s
            })
            .collect();
        Pattern { n, col_ptr, row_idx, slots }
    }

    fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Sums per-cell local matrices into a sparse matrix (sequential scatter: deterministic).
    fn assemble(&self, locals: &[[[f64; V]; V]]) -> SparseColMat<usize, f64> {
        let mut values = vec![0.0; self.nnz()];
        for (s, l) in self.slots.iter().zip(locals) {
            for a in 0..V {
                for b in 0..V {
                    values[s[a][b]] += l[a][b];
                }
            }
        }
        let symbolic = SymbolicSparseColMat::new_checked(
            self.n,
            self.n,
            self.col_ptr.clone(),
            None,
            self.row_idx.clone(),
        );
        SparseColMat::new(symbolic, values)
    }
}

/// The undeformed shape M as a simplicial complex (triangles, V = 3, or tetrahedra, V = 4) with
/// its per-cell measures and gradients, ready to build the operators of deformations of M.
///
/// Build it with [`Deformable::from_mesh`] (surfaces) or [`Deformable::from_tet_mesh`] (solids).
#[derive(Clone, Debug)]
pub struct Deformable<const V: usize> {
    positions: Vec<[f64; 3]>,
    cells: Vec<[u32; V]>,
    elements: Vec<Element<V>>,
    pattern: Pattern<V>,
}

/// A triangle surface ready for deformation operators.
pub type DeformableSurface = Deformable<3>;
/// A tetrahedral solid ready for deformation operators.
pub type DeformableSolid = Deformable<4>;

impl Deformable<3> {
    /// The surface of `mesh`.
    ///
    /// # Errors
    /// [`Error::NonPositiveArea`] for the first face of zero area (the gradients are undefined).
    pub fn from_mesh(mesh: &TriMesh) -> Result<Self> {
        Self::new(mesh.positions().to_vec(), mesh.faces().to_vec())
    }

    /// Δ_U in **edge form** (spec §4.2): from the first-order squared-length changes
    /// `ẋ_e = 2⟨x_i − x_j, u_i − u_j⟩` only. Equals [`Deformable::infinitesimal`] up to rounding.
    ///
    /// # Errors
    /// As [`Deformable::infinitesimal`].
    pub fn infinitesimal_edge(&self, U: &[[f64; 3]]) -> Result<SparseColMat<usize, f64>> {
        self.check_field(U)?;
        let locals: Vec<[[f64; 3]; 3]> = self
            .cells
            .par_iter()
            .with_min_len(MIN_PAR)
            .zip(&self.elements)
            .map(|(f, e)| {
                let p = f.map(|i| self.positions[i as usize]);
                let u = f.map(|i| U[i as usize]);
                // Edge c is opposite corner c: between corners c+1 and c+2.
                let mut x = [0.0; 3];
                let mut xd = [0.0; 3];
                for c in 0..3 {
                    let (i, j) = ((c + 1) % 3, (c + 2) % 3);
                    let d = sub(p[i], p[j]);
                    x[c] = dot(d, d);
                    xd[c] = 2.0 * dot(d, sub(u[i], u[j]));
                }
                let a = e.measure;
                let coef: [f64; 3] = [0, 1, 2].map(|c| (x[(c + 1) % 3] + x[(c + 2) % 3] - x[c]) / (8.0 * a));
                let a_dot = 0.5 * (0..3).map(|c| coef[c] * xd[c]).sum::<f64>();
                let mut l = [[0.0; 3]; 3];
                for c in 0..3 {
                    let w =
                        (xd[(c + 1) % 3] + xd[(c + 2) % 3] - xd[c]) / (8.0 * a) - 2.0 * coef[c] * a_dot / a;
                    let (i, j) = ((c + 1) % 3, (c + 2) % 3);
                    l[i][i] += w;
                    l[j][j] += w;
                    l[i][j] -= w;
                    l[j][i] -= w;
                }
                l
            })
            .collect();
        Ok(self.pattern.assemble(&locals))
    }

    /// Unit area-weighted vertex normals of the undeformed surface (the rule of
    /// [`crate::offset::normals`]).
    ///
    /// # Errors
    /// [`Error::ZeroNormal`] for a vertex whose face normals cancel or that is in no face.
    pub fn normals(&self) -> Result<Vec<[f64; 3]>> {
        let raw = self.raw_normals();
        raw.iter()
            .enumerate()
            .map(|(v, r)| {
                let l = dot(*r, *r).sqrt();
                if l > 0.0 { Ok(r.map(|c| c / l)) } else { Err(Error::ZeroNormal { vertex: v }) }
            })
            .collect()
    }

    fn raw_normals(&self) -> Vec<[f64; 3]> {
        let mut raw = vec![[0.0; 3]; self.positions.len()];
        for f in &self.cells {
            let p = f.map(|i| self.positions[i as usize]);
            let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
            for &i in f {
                for d in 0..3 {
                    raw[i as usize][d] += n[d];
                }
            }
        }
        raw
    }

    /// First-order change `Ṅ` of the unit area-weighted vertex normals along U:
    /// `Ṅ_i = (I − N_i N_iᵀ) ṅ_i / |n_i|`, with `n_i = Σ_{T∋i} (x_j − x_i) × (x_k − x_i)`.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`], [`Error::NonFinite`] for a bad U, [`Error::ZeroNormal`].
    pub fn normal_rate(&self, U: &[[f64; 3]]) -> Result<Vec<[f64; 3]>> {
        self.check_field(U)?;
        let raw = self.raw_normals();
        let mut rate = vec![[0.0; 3]; raw.len()];
        for f in &self.cells {
            let p = f.map(|i| self.positions[i as usize]);
            let u = f.map(|i| U[i as usize]);
            let (e1, e2) = (sub(p[1], p[0]), sub(p[2], p[0]));
            let (d1, d2) = (sub(u[1], u[0]), sub(u[2], u[0]));
            let (a, b) = (cross(d1, e2), cross(e1, d2));
            for &i in f {
                for d in 0..3 {
                    rate[i as usize][d] += a[d] + b[d];
                }
            }
        }
        raw.iter()
            .zip(rate)
            .enumerate()
            .map(|(v, (r, nd))| {
                let l = dot(*r, *r).sqrt();
                if !(l > 0.0) {
                    return Err(Error::ZeroNormal { vertex: v });
                }
                let n = r.map(|c| c / l);
                let s = dot(n, nd);
                Ok([0, 1, 2].map(|d| (nd[d] - s * n[d]) / l))
            })
            .collect()
    }

    /// The offset surface `X + tN` of the undeformed shape, ready for its own operators.
    ///
    /// # Errors
    /// [`Error::BadOffset`] for a non-finite or zero t, [`Error::ZeroNormal`],
    /// [`Error::NonPositiveArea`] if the offset collapses a face.
    pub fn offset(&self, t: f64) -> Result<Self> {
        if !(t.is_finite() && t != 0.0) {
            return Err(Error::BadOffset { name: "t", value: t });
        }
        let n = self.normals()?;
        let p = self.positions.iter().zip(&n).map(|(x, n)| [0, 1, 2].map(|d| x[d] + t * n[d])).collect();
        Self::new(p, self.cells.clone())
    }

    /// First-order **offset term** (extrinsic, spec §4.3): the derivative along U of the unified
    /// operator of the offset surface, `Δ^{M_t}_{U + t Ṅ(U)}`, with `offset = self.offset(t)`.
    /// Together with Δ_U it removes the infinitesimal flexes of open surfaces.
    ///
    /// # Errors
    /// As [`Deformable::normal_rate`]; [`Error::ShapeMismatch`] if `offset` has another size.
    pub fn offset_infinitesimal(
        &self,
        offset: &Self,
        t: f64,
        U: &[[f64; 3]],
    ) -> Result<SparseColMat<usize, f64>> {
        if offset.cells.len() != self.cells.len() || offset.positions.len() != self.positions.len() {
            return Err(Error::ShapeMismatch {
                operation: "offset infinitesimal operator",
                left: "surface",
                left_rows: self.positions.len(),
                left_cols: self.cells.len(),
                right: "offset surface",
                right_rows: offset.positions.len(),
                right_cols: offset.cells.len(),
            });
        }
        let nd = self.normal_rate(U)?;
        let Ut: Vec<[f64; 3]> = U.iter().zip(&nd).map(|(u, n)| [0, 1, 2].map(|d| u[d] + t * n[d])).collect();
        offset.infinitesimal(&Ut)
    }
}

impl Deformable<4> {
    /// The solid of `mesh`.
    ///
    /// # Errors
    /// [`Error::NonPositiveArea`] for the first tetrahedron of zero volume.
    pub fn from_tet_mesh(mesh: &TetMesh) -> Result<Self> {
        Self::new(mesh.positions().to_vec(), mesh.tets().to_vec())
    }
}

impl<const V: usize> Deformable<V> {
    /// The complex with vertex positions and cells (V = 3 or 4).
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite coordinate, [`Error::BadSize`] for a vertex index
    /// out of range, [`Error::NonPositiveArea`] for a degenerate cell (area or volume zero).
    pub fn new(positions: Vec<[f64; 3]>, cells: Vec<[u32; V]>) -> Result<Self> {
        for (v, p) in positions.iter().enumerate() {
            if let Some(d) = p.iter().position(|c| !c.is_finite()) {
                return Err(Error::NonFinite { what: "vertex position", index: 3 * v + d, value: p[d] });
            }
        }
        let n = positions.len();
        if let Some(bad) = cells.iter().flatten().find(|&&i| i as usize >= n) {
            return Err(Error::BadSize {
                what: "vertex index in a cell",
                requested: *bad as usize + 1,
                available: n,
            });
        }
        let elements: Vec<Option<Element<V>>> = cells
            .par_iter()
            .with_min_len(MIN_PAR)
            .map(|c| element::<V>(&c.map(|i| positions[i as usize])))
            .collect();
        if let Some(face) = elements.iter().position(Option::is_none) {
            return Err(Error::NonPositiveArea { face, value: 0.0 });
        }
        let elements = elements.into_iter().flatten().collect();
        let pattern = Pattern::new(n, &cells);
        Ok(Deformable { positions, cells, elements, pattern })
    }

    /// Number of vertices n.
    #[must_use]
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of cells (faces or tetrahedra).
    #[must_use]
    pub fn n_cells(&self) -> usize {
        self.cells.len()
    }

    /// The undeformed positions X.
    #[must_use]
    pub fn positions(&self) -> &[[f64; 3]] {
        &self.positions
    }

    /// The cells.
    #[must_use]
    pub fn cells(&self) -> &[[u32; V]] {
        &self.cells
    }

    /// Per-cell measures and gradients of the undeformed shape.
    #[must_use]
    pub fn elements(&self) -> &[Element<V>] {
        &self.elements
    }

    /// Number of stored entries of every operator (the sparsity of W).
    #[must_use]
    pub fn nnz(&self) -> usize {
        self.pattern.nnz()
    }

    fn check_field(&self, U: &[[f64; 3]]) -> Result<()> {
        if U.len() != self.positions.len() {
            return Err(Error::LengthMismatch {
                what: "vector field",
                expected: self.positions.len(),
                got: U.len(),
            });
        }
        if let Some((v, p)) = U.iter().enumerate().find(|(_, p)| p.iter().any(|c| !c.is_finite())) {
            let d = p.iter().position(|c| !c.is_finite()).unwrap_or(0);
            return Err(Error::NonFinite { what: "vector field", index: 3 * v + d, value: p[d] });
        }
        Ok(())
    }

    fn locals<F>(&self, U: &[[f64; 3]], f: F) -> Vec<[[f64; V]; V]>
    where
        F: Fn(&Element<V>, [[f64; 3]; 3], f64) -> [[f64; V]; V] + Sync,
    {
        self.cells
            .par_iter()
            .with_min_len(MIN_PAR)
            .zip(&self.elements)
            .map(|(c, e)| {
                let mut J = [[0.0; 3]; 3];
                for (k, &i) in c.iter().enumerate() {
                    let u = U[i as usize];
                    for a in 0..3 {
                        for b in 0..3 {
                            J[a][b] += u[a] * e.grads[k][b];
                        }
                    }
                }
                let div = J[0][0] + J[1][1] + J[2][2];
                f(e, J, div)
            })
            .collect()
    }

    /// `−μ ∇φ_cᵀ (J + Jᵀ) ∇φ_d` for all corner pairs.
    fn delta_local(e: &Element<V>, J: &[[f64; 3]; 3]) -> [[f64; V]; V] {
        let mut Jg = [[0.0; 3]; V];
        for c in 0..V {
            for a in 0..3 {
                Jg[c][a] = (0..3).map(|b| J[a][b] * e.grads[c][b]).sum();
            }
        }
        let mut l = [[0.0; V]; V];
        for c in 0..V {
            for d in 0..V {
                l[c][d] = -e.measure * (dot(e.grads[c], Jg[d]) + dot(e.grads[d], Jg[c]));
            }
        }
        l
    }

    /// The **unified shape difference** `S(X_N) = Σ_T μ_T^M G_T(X_N)ᵀ G_T(X_N)` (spec §4.1) of
    /// the deformed positions `X_N` (same connectivity), n × n, symmetric PSD, `S·1 = 0`;
    /// `S(X_M) = W_M`, and S is unchanged by rigid motions of X_N.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`], [`Error::NonFinite`] for bad positions,
    /// [`Error::NonPositiveArea`] for the first cell that X_N collapses.
    pub fn unified(&self, X_N: &[[f64; 3]]) -> Result<SparseColMat<usize, f64>> {
        self.check_field(X_N)?;
        let deformed: Vec<Option<Element<V>>> = self
            .cells
            .par_iter()
            .with_min_len(MIN_PAR)
            .map(|c| element::<V>(&c.map(|i| X_N[i as usize])))
            .collect();
        if let Some(face) = deformed.iter().position(Option::is_none) {
            return Err(Error::NonPositiveArea { face, value: 0.0 });
        }
        let locals: Vec<[[f64; V]; V]> = deformed
            .iter()
            .flatten()
            .zip(&self.elements)
            .map(|(d, e)| {
                let mut l = [[0.0; V]; V];
                for a in 0..V {
                    for b in 0..V {
                        l[a][b] = e.measure * dot(d.grads[a], d.grads[b]);
                    }
                }
                l
            })
            .collect();
        Ok(self.pattern.assemble(&locals))
    }

    /// The stiffness W of the undeformed shape (`= S(X_M)`).
    #[must_use]
    pub fn stiffness(&self) -> SparseColMat<usize, f64> {
        let locals: Vec<[[f64; V]; V]> = self
            .elements
            .iter()
            .map(|e| {
                let mut l = [[0.0; V]; V];
                for a in 0..V {
                    for b in 0..V {
                        l[a][b] = e.measure * dot(e.grads[a], e.grads[b]);
                    }
                }
                l
            })
            .collect();
        self.pattern.assemble(&locals)
    }

    /// The Galerkin mass A of the undeformed shape (`μ_T (1 + δ_cd)/((k+1)(k+2))` per cell).
    #[must_use]
    pub fn mass(&self) -> SparseColMat<usize, f64> {
        let denom = (V * (V + 1)) as f64;
        let locals: Vec<[[f64; V]; V]> = self
            .elements
            .iter()
            .map(|e| {
                let mut l = [[e.measure / denom; V]; V];
                for a in 0..V {
                    l[a][a] *= 2.0;
                }
                l
            })
            .collect();
        self.pattern.assemble(&locals)
    }

    /// The **infinitesimal shape difference** `Δ_U = −Σ_T μ_T G_Tᵀ (J_T + J_Tᵀ) G_T` (Jacobian
    /// form, spec §4.2) of the displacement field U (one 3-vector per vertex): the derivative of
    /// [`Deformable::unified`] at t = 0 along `X + tU`. n × n, symmetric, `Δ_U·1 = 0`.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] if U has not n rows, [`Error::NonFinite`] for NaN or ∞ in U.
    pub fn infinitesimal(&self, U: &[[f64; 3]]) -> Result<SparseColMat<usize, f64>> {
        self.check_field(U)?;
        Ok(self.pattern.assemble(&self.locals(U, |e, J, _| Self::delta_local(e, &J))))
    }

    /// The rate of the Galerkin mass `Ȧ = Σ_T μ_T (div_T U) M_T` along U.
    ///
    /// # Errors
    /// As [`Deformable::infinitesimal`].
    pub fn mass_rate(&self, U: &[[f64; 3]]) -> Result<SparseColMat<usize, f64>> {
        self.check_field(U)?;
        let denom = (V * (V + 1)) as f64;
        Ok(self.pattern.assemble(&self.locals(U, |e, _, div| {
            let mut l = [[e.measure * div / denom; V]; V];
            for a in 0..V {
                l[a][a] *= 2.0;
            }
            l
        })))
    }

    /// The rate of the stiffness `Ẇ = Δ_U + Σ_T μ_T (div_T U) G_Tᵀ G_T` along U (for surfaces
    /// traceless: zero on conformal motions, e.g. `U = X`).
    ///
    /// # Errors
    /// As [`Deformable::infinitesimal`].
    pub fn stiffness_rate(&self, U: &[[f64; 3]]) -> Result<SparseColMat<usize, f64>> {
        self.check_field(U)?;
        Ok(self.pattern.assemble(&self.locals(U, |e, J, div| {
            let mut l = Self::delta_local(e, &J);
            for a in 0..V {
                for b in 0..V {
                    l[a][b] += e.measure * div * dot(e.grads[a], e.grads[b]);
                }
            }
            l
        })))
    }

    /// The linear map `U ↦ values of Δ_U` as a sparse `nnz × 3n` matrix L: row r is the r-th
    /// stored entry of Δ_U (column-major order of the pattern of W), column `3i + d` the
    /// component d of `u_i`. So `L vec(U) = values(Δ_U)` with `vec(U) = [u_0x, u_0y, u_0z, u_1x, …]`.
    ///
    /// Its kernel is the set of fields with `Δ_U = 0` (rigid motions, plus flexes on open
    /// surfaces); it is the system matrix of full-basis recovery.
    #[must_use]
    pub fn linear_map(&self) -> SparseColMat<usize, f64> {
        let per_cell: Vec<Vec<Triplet<usize, usize, f64>>> = self
            .cells
            .par_iter()
            .with_min_len(MIN_PAR)
            .zip(&self.elements)
            .zip(&self.pattern.slots)
            .map(|((cell, e), slots)| {
                let mut t = Vec::with_capacity(V * V * V * 3);
                for c in 0..V {
                    for d in 0..V {
                        for (k, &vk) in cell.iter().enumerate() {
                            // ∂/∂u_k of −μ(∇φ_c·J∇φ_d + ∇φ_d·J∇φ_c) with J = Σ_k u_k ∇φ_kᵀ.
                            let (gkd, gkc) = (dot(e.grads[k], e.grads[d]), dot(e.grads[k], e.grads[c]));
                            for a in 0..3 {
                                let v = -e.measure * (e.grads[c][a] * gkd + e.grads[d][a] * gkc);
                                t.push(Triplet::new(slots[c][d], 3 * vk as usize + a, v));
                            }
                        }
                    }
                }
                t
            })
            .collect();
        let triplets: Vec<_> = per_cell.into_iter().flatten().collect();
        SparseColMat::try_new_from_triplets(self.nnz(), 3 * self.n_vertices(), &triplets)
            .expect("triplet indices are in range by construction")
    }

    /// The stored values of an operator assembled on this shape (the right-hand side for
    /// [`Deformable::linear_map`]).
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] if `op` does not have the sparsity of this shape's operators.
    pub fn values(&self, op: &SparseColMat<usize, f64>) -> Result<Vec<f64>> {
        if op.nrows() != self.pattern.n
            || op.symbolic().col_ptr() != self.pattern.col_ptr.as_slice()
            || op.symbolic().row_idx() != self.pattern.row_idx.as_slice()
        {
            return Err(Error::ShapeMismatch {
                operation: "operator values",
                left: "operator",
                left_rows: op.nrows(),
                left_cols: op.compute_nnz(),
                right: "pattern of the shape",
                right_rows: self.pattern.n,
                right_cols: self.nnz(),
            });
        }
        Ok(op.val().to_vec())
    }
}

/// `Φᵀ O Φ` (k × k) for a sparse n × n operator O and a basis Φ (n × k).
///
/// # Errors
/// [`Error::ShapeMismatch`] if Φ has not n rows.
pub fn project(O: &SparseColMat<usize, f64>, Phi: MatRef<'_, f64>) -> Result<Mat<f64>> {
    if O.ncols() != Phi.nrows() {
        return Err(Error::ShapeMismatch {
            operation: "projection Φᵀ O Φ",
            left: "O",
            left_rows: O.nrows(),
            left_cols: O.ncols(),
            right: "Φ",
            right_rows: Phi.nrows(),
            right_cols: Phi.ncols(),
        });
    }
    let OPhi = O.as_ref() * Phi;
    let mut P = Phi.transpose() * &OPhi;
    let k = P.nrows();
    for i in 0..k {
        for j in 0..i {
            let s = 0.5 * (P[(i, j)] + P[(j, i)]);
            P[(i, j)] = s;
            P[(j, i)] = s;
        }
    }
    Ok(P)
}

/// Flattens an n × 3 field given as rows into `[u_0x, u_0y, u_0z, u_1x, …]`.
#[must_use]
pub fn flatten(U: &[[f64; 3]]) -> Vec<f64> {
    U.iter().flatten().copied().collect()
}

/// Inverse of [`flatten`] (a trailing incomplete row is dropped).
#[must_use]
pub fn unflatten(u: &[f64]) -> Vec<[f64; 3]> {
    u.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}
