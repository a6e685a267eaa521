//! Deformation operators in bases (thesis 8.6, spec §4.4): the function basis Φ_k of the
//! undeformed shape for the operator, the per-coordinate basis Ψ_q for the field
//! (`U = Ψ_q α`, α ∈ R^{q×3}), and the precomputed basis operators
//! `B_ic = Φ_kᵀ Δ_{ψ_i e_c} Φ_k`, so that `Φ_kᵀ Δ_U Φ_k = Σ_ic α_ic B_ic`.
//!
//! With per-cell gradients `g_{T,p} = ∇(Φ e_p)|_T` and `h_{T,i} = ∇ψ_i|_T`:
//! `(B_ic)_pq = −Σ_T μ_T [g_{T,p,c} (h_{T,i}·g_{T,q}) + g_{T,q,c} (h_{T,i}·g_{T,p})]`,
//! computed as `−(P_cᵀ Z_i + Z_iᵀ P_c)` with `P_c = [g_{T,p,c}]_{T,p}` (m × k) and
//! `Z_i = diag(μ) [h_{T,i}·g_{T,q}]_{T,q}`: O(q k² m) flops in 3q dense products.

use crate::deform::Deformable;
use crate::error::{Error, Result};
use faer::{Mat, MatRef};
use rayon::prelude::*;

/// The 3q basis operators of a deformable shape in bases (Φ_k for functions, Ψ_q per
/// coordinate for the field).
#[derive(Clone, Debug)]
pub struct BasisOperators {
    k: usize,
    q: usize,
    /// `B[c * q + i]` = `B_ic` (k × k, symmetric).
    B: Vec<Mat<f64>>,
}

impl BasisOperators {
    /// Builds `B_ic = Φᵀ Δ_{ψ_i e_c} Φ` for i < q, c ∈ {x, y, z}.
    ///
    /// `Phi` (n × k) is the function basis (usually the first k eigenfunctions of the undeformed
    /// shape, A-orthonormal), `Psi` (n × q) the field basis (often the first q columns of Φ).
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] if Φ or Ψ has not n rows, [`Error::BadSize`] for k = 0 or q = 0,
    /// [`Error::NonFinite`] for a NaN entry of Φ or Ψ.
    pub fn new<const V: usize>(
        shape: &Deformable<V>,
        Phi: MatRef<'_, f64>,
        Psi: MatRef<'_, f64>,
    ) -> Result<Self> {
        let n = shape.n_vertices();
        for (name, M) in [("Φ", Phi), ("Ψ", Psi)] {
            if M.nrows() != n {
                return Err(Error::ShapeMismatch {
                    operation: "deformation basis operators",
                    left: name,
                    left_rows: M.nrows(),
                    left_cols: M.ncols(),
                    right: "shape (vertices × 3)",
                    right_rows: n,
                    right_cols: 3,
                });
            }
            if M.ncols() == 0 {
                return Err(Error::BadSize { what: "basis functions", requested: 0, available: n });
            }
            for j in 0..M.ncols() {
                for i in 0..n {
                    if !M[(i, j)].is_finite() {
                        return Err(Error::NonFinite {
                            what: name_of(name),
                            index: j * n + i,
                            value: M[(i, j)],
                        });
                    }
                }
            }
        }
        let (k, q) = (Phi.ncols(), Psi.ncols());
        let P = cell_gradients(shape, Phi);
        let H = cell_gradients(shape, Psi);
        let mu: Vec<f64> = shape.elements().iter().map(|e| e.measure).collect();
        let m = mu.len();
        let B: Vec<Mat<f64>> = (0..q)
            .into_par_iter()
            .flat_map_iter(|i| {
                // Z_i[T, p] = μ_T h_{T,i} · g_{T,p}.
                let Z = Mat::from_fn(m, k, |t, p| {
                    mu[t] * (0..3).map(|d| H[d][(t, i)] * P[d][(t, p)]).sum::<f64>()
                });
                (0..3)
                    .map(|c| {
                        let M = P[c].transpose() * &Z;
                        Mat::from_fn(k, k, |a, b| -(M[(a, b)] + M[(b, a)]))
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        // Reorder from (i, c) to c * q + i.
        let mut ordered = vec![Mat::zeros(0, 0); 3 * q];
        for (idx, b) in B.into_iter().enumerate() {
            let (i, c) = (idx / 3, idx % 3);
            ordered[c * q + i] = b;
        }
        Ok(BasisOperators { k, q, B: ordered })
    }

    /// Size k of the function basis.
    #[must_use]
    pub fn k(&self) -> usize {
        self.k
    }

    /// Size q of the per-coordinate field basis (3q operators).
    #[must_use]
    pub fn q(&self) -> usize {
        self.q
    }

    /// `B_ic` (k × k) for field function i < q and coordinate c < 3.
    ///
    /// # Panics
    /// If i ≥ q or c ≥ 3 (programming errors, not user input).
    #[must_use]
    pub fn B(&self, i: usize, c: usize) -> MatRef<'_, f64> {
        self.B[c * self.q + i].as_ref()
    }

    /// All 3q operators, `[c * q + i]` = `B_ic`.
    #[must_use]
    pub fn all(&self) -> &[Mat<f64>] {
        &self.B
    }

    /// `Φᵀ Δ_U Φ = Σ_ic α_ic B_ic` for coefficients α (q × 3).
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] if α is not q × 3.
    pub fn apply(&self, alpha: MatRef<'_, f64>) -> Result<Mat<f64>> {
        if alpha.nrows() != self.q || alpha.ncols() != 3 {
            return Err(Error::ShapeMismatch {
                operation: "Σ α_ic B_ic",
                left: "α",
                left_rows: alpha.nrows(),
                left_cols: alpha.ncols(),
                right: "field basis (q × 3)",
                right_rows: self.q,
                right_cols: 3,
            });
        }
        let mut D = Mat::zeros(self.k, self.k);
        for c in 0..3 {
            for i in 0..self.q {
                let s = alpha[(i, c)];
                if s != 0.0 {
                    D += faer::Scale(s) * &self.B[c * self.q + i];
                }
            }
        }
        Ok(D)
    }
}

fn name_of(name: &str) -> &'static str {
    if name == "Φ" { "function basis Φ" } else { "field basis Ψ" }
}

/// Per-cell gradients of the columns of a basis: three m × k matrices (x, y, z components).
fn cell_gradients<const V: usize>(shape: &Deformable<V>, Phi: MatRef<'_, f64>) -> [Mat<f64>; 3] {
    let (m, k) = (shape.n_cells(), Phi.ncols());
    let cells = shape.cells();
    let els = shape.elements();
    [0, 1, 2].map(|d| {
        Mat::from_fn(m, k, |t, p| {
            cells[t].iter().zip(&els[t].grads).map(|(&v, g)| g[d] * Phi[(v as usize, p)]).sum::<f64>()
        })
    })
}
