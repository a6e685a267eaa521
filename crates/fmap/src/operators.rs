//! Reduced operators of descriptors for the functional-map energy (spec §2.4):
//! multiplication operators (Nogneng & Ovsjanikov 2017) and orientation operators (Ren et al.
//! 2018).
//!
//! * **Multiplication** by a function f: `D_f = Φᵀ A diag(f) Φ` (k × k, symmetric for a lumped
//!   or Galerkin A). A point map preserves products, `(f g) ∘ T = (f ∘ T)(g ∘ T)`, so for
//!   corresponding descriptors `C_12 D1_f = D2_f C_12` (exactly in the full basis).
//!   For `f ≡ 1`, `D_f = Φᵀ A Φ = I`.
//! * **Orientation**: `O_f(g) = ⟨N × ∇f, ∇g⟩`, the derivative along the rotated gradient
//!   `J∇f = N × ∇f` of f. With the derivation operator `W_V` of fem-operators
//!   (`W_V[i, j] = ∫ φ_i ⟨V, ∇φ_j⟩`, `D_V = A⁻¹ W_V`), the reduced operator is
//!   `O_f = Φᵀ A D_V Φ = Φᵀ W_{N×∇f} Φ` (the lumped A⁻¹ and A cancel). An orientation-
//!   preserving isometry satisfies `C_12 O1_f = O2_f C_12`, a reversing one
//!   `C_12 O1_f = −O2_f C_12`, which is what lets the energy tell a shape from its mirror
//!   image. On a closed mesh `O_f` is antisymmetric.
//!
//! ∇f is the per-face gradient of the piecewise-linear f, not normalised (pyFM's default).

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use opsurf_fem_operators::{face_areas, face_normals, hat_gradients};
use opsurf_mesh_io::TriMesh;
use rayon::prelude::*;

use crate::types::{check_finite, mismatch};
use crate::{Result, ShapeBasis};

/// The multiplication operators `D_p = Φ[:, :k]ᵀ A diag(F[:, p]) Φ[:, :k]` (k × k), one per
/// column of `F` (n × p), in parallel over descriptors.
///
/// # Errors
/// [`Error::BasisTooSmall`](crate::Error::BasisTooSmall) / [`Error::Empty`](crate::Error::Empty)
/// for k, [`Error::ShapeMismatch`](crate::Error::ShapeMismatch) when `F` does not have n rows,
/// [`Error::NonFinite`](crate::Error::NonFinite) in `F`.
pub fn multiplication_operators(
    basis: &ShapeBasis<'_>,
    k: usize,
    F: MatRef<'_, f64>,
) -> Result<Vec<Mat<f64>>> {
    let Phi = basis.leading(k, 1)?;
    if F.nrows() != basis.n_vertices() {
        return Err(mismatch("multiplication_operators", "F", F.shape(), "Phi", basis.Phi().shape()));
    }
    check_finite("F", F)?;
    let APhi = basis.mass_times(Phi);
    Ok((0..F.ncols())
        .into_par_iter()
        .map(|p| {
            let fPhi = Mat::from_fn(Phi.nrows(), k, |i, j| F[(i, p)] * Phi[(i, j)]);
            let mut D = Mat::<f64>::zeros(k, k);
            matmul(D.as_mut(), Accum::Replace, APhi.transpose(), fPhi.as_ref(), 1.0, Par::Seq);
            D
        })
        .collect())
}

/// The orientation operators `O_p = Φ[:, :k]ᵀ W_{N × ∇f_p} Φ[:, :k]` (k × k), one per column
/// `f_p` of `F` (n × p), with `W_V` of [`opsurf_fem_operators::derivation`], in parallel over
/// descriptors.
///
/// `W_V` is never assembled: its row i is `Σ_{t∋i} Σ_{c∈t} (a_t/3)⟨∇φ_c, V_t⟩ e_{x_c}ᵀ` (its
/// diagonal entry `−Σ_{j≠i} W_V[i, j]` is the `c = i` term, as `Σ_c ∇φ_c = 0`), the same for the
/// three vertices of a face, so `W_V Φ` is a scatter over faces of
/// `u_t = Σ_c (a_t/3)⟨∇φ_c, V_t⟩ Φ[x_c, :]` to the rows of the face's vertices (`O(n k)` per
/// descriptor), followed by one product `Φᵀ (W_V Φ)`.
///
/// # Errors
/// As [`multiplication_operators`]; [`Error::ShapeMismatch`](crate::Error::ShapeMismatch) when
/// `mesh` does not have the basis's vertices.
pub fn orientation_operators(
    mesh: &TriMesh,
    basis: &ShapeBasis<'_>,
    k: usize,
    F: MatRef<'_, f64>,
) -> Result<Vec<Mat<f64>>> {
    let Phi = basis.leading(k, 1)?;
    if mesh.n_vertices() != basis.n_vertices() {
        return Err(mismatch(
            "orientation_operators",
            "mesh",
            (mesh.n_vertices(), 3),
            "Phi",
            basis.Phi().shape(),
        ));
    }
    if F.nrows() != basis.n_vertices() {
        return Err(mismatch("orientation_operators", "F", F.shape(), "Phi", basis.Phi().shape()));
    }
    check_finite("F", F)?;
    let grads = hat_gradients(mesh);
    let normals = face_normals(mesh);
    let areas = face_areas(mesh);
    let faces = mesh.faces();
    let n = Phi.nrows();
    // Φᵀ (k × n): row i of Φ is column i here, contiguous for the scatter.
    let PhiT = Phi.transpose().to_owned();
    Ok((0..F.ncols())
        .into_par_iter()
        .map(|p| {
            // (W_V Φ)ᵀ, column i = Σ_{t∋i} u_t with u_t = Σ_c (a_t/3)⟨∇φ_c, V_t⟩ Φ[f_c, :]ᵀ,
            // V_t = N_t × ∇f|_t, ∇f|_t = Σ_c f(x_c) ∇φ_c (row i of W_V: Σ_{t∋i} over the
            // columns j ∈ t, the same for the three vertices of t).
            let mut WPhiT = Mat::<f64>::zeros(k, n);
            let mut u = vec![0.0; k];
            for (t, f) in faces.iter().enumerate() {
                let (g, nt) = (&grads[t], &normals[t]);
                let mut gf = [0.0; 3];
                for c in 0..3 {
                    let v = F[(f[c] as usize, p)];
                    for d in 0..3 {
                        gf[d] += v * g[c][d];
                    }
                }
                let V = [
                    nt[1] * gf[2] - nt[2] * gf[1],
                    nt[2] * gf[0] - nt[0] * gf[2],
                    nt[0] * gf[1] - nt[1] * gf[0],
                ];
                let a3 = areas[t] / 3.0;
                let w = g.map(|gc| a3 * (gc[0] * V[0] + gc[1] * V[1] + gc[2] * V[2]));
                let (r0, r1, r2) = (
                    PhiT.col_as_slice(f[0] as usize),
                    PhiT.col_as_slice(f[1] as usize),
                    PhiT.col_as_slice(f[2] as usize),
                );
                for (b, ub) in u.iter_mut().enumerate() {
                    *ub = w[0] * r0[b] + w[1] * r1[b] + w[2] * r2[b];
                }
                for &i in f {
                    for (o, &ub) in WPhiT.col_as_slice_mut(i as usize).iter_mut().zip(&u) {
                        *o += ub;
                    }
                }
            }
            let mut O = Mat::<f64>::zeros(k, k);
            matmul(O.as_mut(), Accum::Replace, PhiT.as_ref(), WPhiT.transpose(), 1.0, Par::Seq);
            O
        })
        .collect())
}
