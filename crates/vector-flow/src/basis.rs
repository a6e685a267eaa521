//! The vector-field basis of spec part 1 §6.4: gradients `∇φ_l` and rotated gradients `J∇φ_l`
//! of Laplace–Beltrami eigenfunctions (l = 2..K+1), scale-normalised, with a Sobolev-type
//! weight per field, and the reduced derivation operators `G_m = Φᵀ W_{B_m} Φ` (k × k).

use crate::error::{Error, Result};
use crate::mesh::FlowMesh;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

/// Which families of fields the basis holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FieldKinds {
    /// Gradients and rotated gradients (2K fields): every smooth field on a genus-0 surface.
    Both,
    /// Gradients only (K curl-free fields).
    Gradients,
    /// Rotated gradients only (K divergence-free, area-preserving fields).
    RotatedGradients,
}

/// Options of [`FieldBasis::new`].
#[derive(Clone, Debug, PartialEq)]
pub struct FieldBasisConfig {
    /// K: eigenfunctions 2..K+1 generate the fields (default 20).
    pub n_eigen: usize,
    /// The families used (default [`FieldKinds::Both`]).
    pub kinds: FieldKinds,
    /// Sobolev order s of the penalty `R = Σ_l λ_l^s (β_div a_l² + β_curl b_l²)` on the raw
    /// coefficients a (gradients) and b (rotated gradients); s = 1 is the L2 norm of the
    /// field, s = 2 the Hodge norm `‖div W‖² + ‖curl W‖²` (default 2).
    pub sobolev_order: f64,
    /// β_div, the weight of the gradient (divergence) part (default 1).
    pub beta_div: f64,
    /// β_curl, the weight of the rotated-gradient (curl) part (default 1).
    pub beta_curl: f64,
}

impl Default for FieldBasisConfig {
    fn default() -> Self {
        Self { n_eigen: 20, kinds: FieldKinds::Both, sobolev_order: 2.0, beta_div: 1.0, beta_curl: 1.0 }
    }
}

/// One field of the basis: `B_m = a ∇φ_l / √λ_l` or `a J∇φ_l / √λ_l`, with `a` the total
/// area. Since `‖∇φ_l‖² = φ_lᵀ W φ_l = λ_l`, `‖B_m‖² = a²`: the RMS speed is `√a`, the size
/// of the shape, so a coefficient v moves points by about `v` times the shape's size in unit
/// time, whatever the mesh's scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FieldLabel {
    /// The eigenfunction index l (0-based column of Φ; l ≥ 1).
    pub eigen: usize,
    /// Whether the field is the rotated gradient `J∇φ_l = N × ∇φ_l`.
    pub rotated: bool,
    /// The eigenvalue λ_l.
    pub lambda: f64,
}

/// A face-constant vector-field basis `B_1..B_M` on a mesh with its reduced operators.
///
/// * `G_m = Φᵀ W_{B_m} Φ` (k × k), `(G_m)_{ij} = ∫ φ_i ⟨B_m, ∇φ_j⟩`; for a field
///   `V = Σ v_m B_m`, `Σ v_m G_m` is the reduced derivation operator and `exp(Σ v_m G_m)`
///   approximates the pull-back by the flow of V for time 1.
/// * Weights `ω_m = β (λ_l / λ_2)^{s−1}`: the penalty `Σ ω_m v_m²` on the normalised
///   coefficients v equals `R` of [`FieldBasisConfig::sobolev_order`] divided by `λ_2^{s−1}`
///   (dimensionless weights; `λ_2` is the first non-zero eigenvalue).
#[derive(Clone, Debug)]
pub struct FieldBasis {
    k: usize,
    labels: Vec<FieldLabel>,
    weights: Vec<f64>,
    /// Normalised generating functions `a φ_l / √λ_l`, one column per field (n × M).
    generators: Mat<f64>,
    G: Vec<Mat<f64>>,
}

impl FieldBasis {
    /// Builds the basis from an A-orthonormal eigenbasis (`Phi` n × k_Φ, `Lambda` ascending,
    /// `Phi[:,0]` constant), with reduced operators in the first `k` functions.
    ///
    /// # Errors
    /// [`Error::SizeMismatch`] when `Phi` does not match the mesh or `Lambda`,
    /// [`Error::BasisTooSmall`] when `K + 1` or `k` exceeds the number of eigenpairs,
    /// [`Error::InvalidParameter`] for K = 0, a non-positive eigenvalue used by a field, or
    /// negative weights.
    pub fn new(
        mesh: &FlowMesh,
        Phi: MatRef<'_, f64>,
        Lambda: &[f64],
        k: usize,
        config: &FieldBasisConfig,
    ) -> Result<Self> {
        let n = mesh.n_vertices();
        if Phi.nrows() != n {
            return Err(Error::SizeMismatch {
                operation: "FieldBasis::new",
                left: "Phi",
                left_size: crate::error::size2(Phi.nrows(), Phi.ncols()),
                right: "mesh vertices",
                right_size: n.to_string(),
            });
        }
        if Lambda.len() != Phi.ncols() {
            return Err(Error::SizeMismatch {
                operation: "FieldBasis::new",
                left: "Phi",
                left_size: crate::error::size2(Phi.nrows(), Phi.ncols()),
                right: "Lambda",
                right_size: Lambda.len().to_string(),
            });
        }
        let K = config.n_eigen;
        if K == 0 {
            return Err(Error::InvalidParameter { name: "n_eigen", value: 0.0, expected: "at least 1" });
        }
        if K + 1 > Phi.ncols() {
            return Err(Error::BasisTooSmall { what: "field basis", needed: K + 1, available: Phi.ncols() });
        }
        if k == 0 || k > Phi.ncols() {
            return Err(Error::BasisTooSmall {
                what: "reduced operators",
                needed: k.max(1),
                available: Phi.ncols(),
            });
        }
        for (name, value) in [("beta_div", config.beta_div), ("beta_curl", config.beta_curl)] {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(Error::InvalidParameter { name, value, expected: "finite and ≥ 0" });
            }
        }
        if !config.sobolev_order.is_finite() {
            return Err(Error::InvalidParameter {
                name: "sobolev_order",
                value: config.sobolev_order,
                expected: "finite",
            });
        }
        let lambda2 = Lambda[1];
        for &l in &Lambda[1..=K] {
            if !(l > 0.0 && l.is_finite()) {
                return Err(Error::InvalidParameter {
                    name: "eigenvalue",
                    value: l,
                    expected: "positive (a connected mesh has one zero eigenvalue)",
                });
            }
        }
        let mut labels = Vec::new();
        let mut weights = Vec::new();
        let families: &[bool] = match config.kinds {
            FieldKinds::Both => &[false, true],
            FieldKinds::Gradients => &[false],
            FieldKinds::RotatedGradients => &[true],
        };
        for &rotated in families {
            let beta = if rotated { config.beta_curl } else { config.beta_div };
            for (l, &lambda) in Lambda.iter().enumerate().take(K + 1).skip(1) {
                labels.push(FieldLabel { eigen: l, rotated, lambda });
                weights.push(beta * (lambda / lambda2).powf(config.sobolev_order - 1.0));
            }
        }
        let area: f64 = mesh.areas.iter().sum();
        let generators = Mat::from_fn(n, labels.len(), |i, m| {
            let l = labels[m];
            area * Phi[(i, l.eigen)] / l.lambda.sqrt()
        });
        let G = reduced_operators(mesh, Phi.subcols(0, k), generators.as_ref(), &labels);
        Ok(Self { k, labels, weights, generators, G })
    }

    /// Number of fields M.
    #[must_use]
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether the basis is empty (never, by construction).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Size k of the reduced operators.
    #[must_use]
    pub fn k(&self) -> usize {
        self.k
    }

    /// What each field is.
    #[must_use]
    pub fn labels(&self) -> &[FieldLabel] {
        &self.labels
    }

    /// The penalty weights `ω_m`.
    #[must_use]
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The reduced operator `G_m` (k × k).
    #[must_use]
    pub fn G(&self, m: usize) -> MatRef<'_, f64> {
        self.G[m].as_ref()
    }

    /// `X = Σ_m v_m G_m` (k × k).
    ///
    /// # Errors
    /// [`Error::SizeMismatch`] when `v` does not have one coefficient per field.
    pub fn operator(&self, v: &[f64]) -> Result<Mat<f64>> {
        self.check_coefficients(v)?;
        let mut X = Mat::<f64>::zeros(self.k, self.k);
        for (m, &c) in v.iter().enumerate() {
            if c != 0.0 {
                X += faer::Scale(c) * &self.G[m];
            }
        }
        Ok(X)
    }

    /// The face-constant field `V = Σ_m v_m B_m` (one tangent vector per face):
    /// `V = ∇g + N × ∇h` with `g`, `h` the combinations of the generating functions.
    ///
    /// # Errors
    /// [`Error::SizeMismatch`] when `v` does not have one coefficient per field or the mesh
    /// does not match.
    pub fn field(&self, mesh: &FlowMesh, v: &[f64]) -> Result<Vec<[f64; 3]>> {
        self.check_coefficients(v)?;
        if mesh.n_vertices() != self.generators.nrows() {
            return Err(Error::SizeMismatch {
                operation: "FieldBasis::field",
                left: "basis vertices",
                left_size: self.generators.nrows().to_string(),
                right: "mesh vertices",
                right_size: mesh.n_vertices().to_string(),
            });
        }
        let n = mesh.n_vertices();
        let mut g = vec![0.0; n];
        let mut h = vec![0.0; n];
        for (m, &c) in v.iter().enumerate() {
            if c == 0.0 {
                continue;
            }
            let target = if self.labels[m].rotated { &mut h } else { &mut g };
            let col = self.generators.col(m);
            for (i, t) in target.iter_mut().enumerate() {
                *t += c * col[i];
            }
        }
        Ok(gradient_field(mesh, &g, &h))
    }

    fn check_coefficients(&self, v: &[f64]) -> Result<()> {
        if v.len() != self.len() {
            return Err(Error::SizeMismatch {
                operation: "field coefficients",
                left: "v",
                left_size: v.len().to_string(),
                right: "field basis",
                right_size: self.len().to_string(),
            });
        }
        if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(Error::NonFinite { what: "field coefficients", index, value });
        }
        Ok(())
    }
}

/// The face-constant field `∇g + N × ∇h` of two vertex functions (either may be all zero).
#[must_use]
pub fn gradient_field(mesh: &FlowMesh, g: &[f64], h: &[f64]) -> Vec<[f64; 3]> {
    mesh.faces
        .par_iter()
        .zip(&mesh.grads)
        .zip(&mesh.normals)
        .map(|((f, gr), nrm)| {
            let mut dg = [0.0; 3];
            let mut dh = [0.0; 3];
            for c in 0..3 {
                let (gc, hc) = (g[f[c] as usize], h[f[c] as usize]);
                for d in 0..3 {
                    dg[d] += gc * gr[c][d];
                    dh[d] += hc * gr[c][d];
                }
            }
            let r = cross(*nrm, dh);
            [dg[0] + r[0], dg[1] + r[1], dg[2] + r[2]]
        })
        .collect()
}

/// `G_m = Sᵀ D_m` with `S[t, i] = (a_t/3) Σ_c φ_i(v_c)` and
/// `D_m[t, j] = ⟨B_m|_t, ∇φ_j|_t⟩ = Σ_c φ_j(v_c) ⟨B_m|_t, ∇φ_c|_t⟩`.
fn reduced_operators(
    mesh: &FlowMesh,
    Phi: MatRef<'_, f64>,
    generators: MatRef<'_, f64>,
    labels: &[FieldLabel],
) -> Vec<Mat<f64>> {
    let nf = mesh.n_faces();
    let k = Phi.ncols();
    let S = Mat::from_fn(nf, k, |t, i| {
        let f = mesh.faces[t];
        mesh.areas[t] / 3.0 * (Phi[(f[0] as usize, i)] + Phi[(f[1] as usize, i)] + Phi[(f[2] as usize, i)])
    });
    let corners: Vec<Mat<f64>> =
        (0..3).map(|c| Mat::from_fn(nf, k, |t, j| Phi[(mesh.faces[t][c] as usize, j)])).collect();
    (0..labels.len())
        .into_par_iter()
        .map(|m| {
            let u: Vec<f64> = generators.col(m).iter().copied().collect();
            let field = face_gradient_seq(mesh, &u, labels[m].rotated);
            let beta: Vec<[f64; 3]> =
                field.iter().zip(&mesh.grads).map(|(v, gr)| gr.map(|gc| dot(*v, gc))).collect();
            let D = Mat::from_fn(nf, k, |t, j| {
                beta[t][0] * corners[0][(t, j)]
                    + beta[t][1] * corners[1][(t, j)]
                    + beta[t][2] * corners[2][(t, j)]
            });
            let mut Gm = Mat::<f64>::zeros(k, k);
            faer::linalg::matmul::matmul(
                Gm.as_mut(),
                Accum::Replace,
                S.transpose(),
                D.as_ref(),
                1.0,
                Par::Seq,
            );
            Gm
        })
        .collect()
}

/// `∇u` (or `N × ∇u` when `rotated`) per face, sequentially (called inside a parallel loop).
fn face_gradient_seq(mesh: &FlowMesh, u: &[f64], rotated: bool) -> Vec<[f64; 3]> {
    mesh.faces
        .iter()
        .zip(&mesh.grads)
        .zip(&mesh.normals)
        .map(|((f, gr), nrm)| {
            let mut d = [0.0; 3];
            for c in 0..3 {
                let uc = u[f[c] as usize];
                for x in 0..3 {
                    d[x] += uc * gr[c][x];
                }
            }
            if rotated { cross(*nrm, d) } else { d }
        })
        .collect()
}

#[inline]
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
