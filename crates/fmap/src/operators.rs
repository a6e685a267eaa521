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
use faer::sparse::linalg::matmul::sparse_dense_matmul;
use faer::{Accum, Mat, MatRef, Par};
use opsurf_fem_operators::{derivation, face_normals, hat_gradients};
use opsurf_mesh_io::TriMesh;
use rayon::prelude::*;

use crate::types::{check_finite, mismatch};
use crate::{Error, Result, ShapeBasis};

/// The multiplication operators `D_p = Φ[:, :k]ᵀ A diag(F[:, p]) Φ[:, :k]` (k × k), one per
/// column of `F` (n × p), in parallel over descriptors.
///
/// # Errors
/// [`Error::BasisTooSmall`] / [`Error::Empty`] for k, [`Error::ShapeMismatch`] when `F` does
/// not have n rows, [`Error::NonFinite`] in `F`.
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
/// `f_p` of `F` (n × p), with `W_V` from [`opsurf_fem_operators::derivation`].
///
/// # Errors
/// As [`multiplication_operators`]; [`Error::ShapeMismatch`] when `mesh` does not have the
/// basis's vertices; [`Error::InvalidParameter`] if the derivation operator cannot be built
/// (too many faces for 32-bit indices).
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
    let faces = mesh.faces();
    (0..F.ncols())
        .into_par_iter()
        .map(|p| {
            // V_t = N_t × ∇f|_t, ∇f|_t = Σ_c f(x_c) ∇φ_c.
            let field: Vec<[f64; 3]> = faces
                .iter()
                .zip(&grads)
                .zip(&normals)
                .map(|((f, g), n)| {
                    let mut gf = [0.0; 3];
                    for c in 0..3 {
                        let v = F[(f[c] as usize, p)];
                        for d in 0..3 {
                            gf[d] += v * g[c][d];
                        }
                    }
                    [n[1] * gf[2] - n[2] * gf[1], n[2] * gf[0] - n[0] * gf[2], n[0] * gf[1] - n[1] * gf[0]]
                })
                .collect();
            let W = derivation(mesh, &field).map_err(|e| Error::InvalidParameter {
                name: "orientation field (derivation operator)",
                value: f64::NAN,
                expected: match e {
                    opsurf_fem_operators::Error::TooLarge { .. } => "fewer faces than 32-bit indices allow",
                    _ => "a finite field with one vector per face",
                },
            })?;
            let mut WPhi = Mat::<f64>::zeros(Phi.nrows(), k);
            sparse_dense_matmul(WPhi.as_mut(), Accum::Replace, W.as_ref(), Phi, 1.0, Par::Seq);
            let mut O = Mat::<f64>::zeros(k, k);
            matmul(O.as_mut(), Accum::Replace, Phi.transpose(), WPhi.as_ref(), 1.0, Par::Seq);
            Ok(O)
        })
        .collect()
}
