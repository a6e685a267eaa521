//! The descriptor bank: one recipe of HKS and WKS scales applied identically to every shape,
//! A-normalised and projected into each shape's basis (spec part 1 §3, §4.1).
//!
//! **Scale-free scales.** Eigenvalues scale like `1/area`, so the recipe is stated in
//! dimensionless units: a HKS time `τ` means `t = τ · area` on every shape (so
//! `e^{−λ t} = e^{−λ̃ τ}` with `λ̃ = λ · area`), and a WKS log-energy `ẽ` means
//! `e = ẽ − ln(area)` (a band centred at `log λ̃ = ẽ`). Descriptor q is then "the same"
//! function on every shape up to the shapes' geometry, which is what learning one weight per
//! descriptor needs. [`DescriptorRecipe::from_spectrum`] picks the scales once from one shape's
//! spectrum with pyFM's rules; the recipe is then stored in the model and reused unchanged.
//!
//! **Normalisation and projection.** Each descriptor column f is divided by its A-norm
//! `√(fᵀ A f)` and projected, `P = Φᵀ A F̂` (k × p), as in [`opsurf_fmap::fit`].

use faer::linalg::matmul::matmul;
use faer::sparse::SparseColMat;
use faer::{Accum, Mat, MatRef, Par};
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::ShapeBasis;
use opsurf_mesh_io::TriMesh;
use opsurf_spectral::descriptors::{HksScaling, WksScaling, hks, normalize_columns, wks};
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// The descriptor bank's recipe: which HKS times and WKS energies, in area-free units, and how
/// many eigenpairs enter their sums.
///
/// Descriptor order: the HKS columns (one per `hks_times` entry), then the WKS columns (one per
/// `wks_energies` entry).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DescriptorRecipe {
    /// Eigenpairs used in the HKS/WKS sums (at most the basis size of each shape).
    pub n_eigenpairs: usize,
    /// Dimensionless HKS times `τ`; on a shape of area `a` the time is `τ a`. Scaled by the heat
    /// trace (pyFM's default).
    pub hks_times: Vec<f64>,
    /// WKS log-energies `ẽ` in units of `log(λ · area)`, divided by `C_e` (pyFM's default).
    pub wks_energies: Vec<f64>,
    /// The WKS band width `σ` (in the same log units).
    pub wks_sigma: f64,
}

impl DescriptorRecipe {
    /// The recipe of pyFM's automatic scales on the area-normalised spectrum `Lambda` (ascending,
    /// `Lambda[0] ≈ 0`) of a shape of area `area`: `n_hks` times log-spaced in
    /// `[4 ln 10 / λ̃_max, 4 ln 10 / λ̃_2]` and `n_wks` energies `linspace(log λ̃_2 + 2σ,
    /// log λ̃_max − 2σ)` with `σ = 7 (log λ̃_max − log λ̃_2) / n_wks`, where `λ̃ = λ · area` over
    /// the first `n_eigenpairs` eigenvalues.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for fewer than 3 eigenpairs, `n_hks + n_wks = 0`, a
    /// non-positive area or `λ_2 ≤ 0` / `λ_2 = λ_max`.
    pub fn from_spectrum(
        Lambda: &[f64],
        area: f64,
        n_eigenpairs: usize,
        n_hks: usize,
        n_wks: usize,
    ) -> Result<Self> {
        if n_eigenpairs < 3 || n_eigenpairs > Lambda.len() {
            return Err(Error::InvalidParameter {
                name: "n_eigenpairs",
                value: n_eigenpairs as f64,
                expected: "between 3 and the number of eigenvalues given",
            });
        }
        if n_hks + n_wks == 0 {
            return Err(Error::InvalidParameter { name: "n_hks + n_wks", value: 0.0, expected: "≥ 1" });
        }
        if !(area > 0.0 && area.is_finite()) {
            return Err(Error::InvalidParameter { name: "area", value: area, expected: "> 0" });
        }
        let l2 = Lambda[1] * area;
        let lmax = Lambda[n_eigenpairs - 1] * area;
        if !(l2 > 0.0 && lmax > l2 && lmax.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "lambda_2 * area",
                value: l2,
                expected: "> 0 and below lambda_max * area",
            });
        }
        let c = 4.0 * 10f64.ln();
        let hks_times = linspace((c / lmax).ln(), (c / l2).ln(), n_hks).into_iter().map(f64::exp).collect();
        let (e0, e1) = (l2.ln(), lmax.ln());
        let wks_sigma = if n_wks > 0 { 7.0 * (e1 - e0) / n_wks as f64 } else { 1.0 };
        let wks_energies = linspace(e0 + 2.0 * wks_sigma, e1 - 2.0 * wks_sigma, n_wks);
        Ok(Self { n_eigenpairs, hks_times, wks_energies, wks_sigma })
    }

    /// The number of descriptors p.
    #[must_use]
    pub fn n_descriptors(&self) -> usize {
        self.hks_times.len() + self.wks_energies.len()
    }

    /// A short name per descriptor: `hks(τ=…)` then `wks(ẽ=…)`.
    #[must_use]
    pub fn names(&self) -> Vec<String> {
        self.hks_times
            .iter()
            .map(|t| format!("hks(tau={t:.3e})"))
            .chain(self.wks_energies.iter().map(|e| format!("wks(e={e:.3})")))
            .collect()
    }

    /// Checks sizes and finiteness.
    ///
    /// # Errors
    /// [`Error::Empty`] for no descriptor, [`Error::NonFinite`] / [`Error::InvalidParameter`]
    /// for a bad scale.
    pub fn validate(&self) -> Result<()> {
        if self.n_descriptors() == 0 {
            return Err(Error::Empty { what: "descriptor recipe" });
        }
        for (index, &t) in self.hks_times.iter().enumerate() {
            if !(t > 0.0 && t.is_finite()) {
                return Err(Error::NonFinite { what: "hks_times (must be > 0)", index, value: t });
            }
        }
        for (index, &e) in self.wks_energies.iter().enumerate() {
            if !e.is_finite() {
                return Err(Error::NonFinite { what: "wks_energies", index, value: e });
            }
        }
        if !(self.wks_sigma > 0.0 && self.wks_sigma.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "wks_sigma",
                value: self.wks_sigma,
                expected: "> 0",
            });
        }
        if self.n_eigenpairs < 2 {
            return Err(Error::InvalidParameter {
                name: "n_eigenpairs",
                value: self.n_eigenpairs as f64,
                expected: "≥ 2",
            });
        }
        Ok(())
    }

    /// The raw descriptors `F` (n × p) of a shape with eigenpairs `(Lambda, Phi)` and area `area`.
    ///
    /// # Errors
    /// [`Error::SizeMismatch`] when the basis has fewer than `n_eigenpairs` functions; the
    /// spectral crate's checks.
    pub fn evaluate(&self, Lambda: &[f64], Phi: MatRef<'_, f64>, area: f64) -> Result<Mat<f64>> {
        self.validate()?;
        if Phi.ncols() < self.n_eigenpairs || Lambda.len() < self.n_eigenpairs {
            return Err(Error::SizeMismatch {
                what: "eigenpairs available for the descriptor recipe",
                expected: self.n_eigenpairs,
                found: Phi.ncols().min(Lambda.len()),
            });
        }
        let k = self.n_eigenpairs;
        let (L, P) = (&Lambda[..k], Phi.subcols(0, k));
        let n = Phi.nrows();
        let mut F = Mat::<f64>::zeros(n, self.n_descriptors());
        let nh = self.hks_times.len();
        if nh > 0 {
            let times: Vec<f64> = self.hks_times.iter().map(|t| t * area).collect();
            let H = hks(L, P, &times, HksScaling::HeatTrace)?;
            F.as_mut().subcols_mut(0, nh).copy_from(H.as_ref());
        }
        if !self.wks_energies.is_empty() {
            let shift = area.ln();
            let energies: Vec<f64> = self.wks_energies.iter().map(|e| e - shift).collect();
            let Wk = wks(L, P, &energies, self.wks_sigma, WksScaling::BandSum)?;
            F.as_mut().subcols_mut(nh, Wk.ncols()).copy_from(Wk.as_ref());
        }
        Ok(F)
    }
}

/// `n` values from `a` to `b` inclusive (`[a]` for n = 1, empty for 0).
pub(crate) fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![a],
        _ => (0..n).map(|i| if i + 1 == n { b } else { a + (b - a) * i as f64 / (n - 1) as f64 }).collect(),
    }
}

/// One shape ready for learning and matching: its Laplace–Beltrami basis, lumped mass, area
/// and the projected descriptor bank `P = Φᵀ A F̂` (k × p, all k basis functions).
#[derive(Clone, Debug)]
pub struct PreparedShape {
    /// The basis (`Φ` n × k, A-orthonormal, Λ ascending).
    pub basis: Basis,
    /// The lumped (barycentric) mass A (n × n, diagonal).
    pub A: SparseColMat<usize, f64>,
    /// The total area `1ᵀ A 1`.
    pub area: f64,
    /// The projected, A-normalised descriptors `Φᵀ A F̂` (k × p).
    pub P: Mat<f64>,
}

impl PreparedShape {
    /// Computes the k-eigenpair basis of `mesh` (lumped mass, [`laplacian_basis`]) and the
    /// recipe's descriptors, A-normalised and projected.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `k < recipe.n_eigenpairs`; the eigensolver's and the
    /// descriptors' errors (a descriptor of zero norm on a degenerate shape).
    pub fn new(mesh: &TriMesh, k: usize, recipe: &DescriptorRecipe, options: &EigsOptions) -> Result<Self> {
        if k < recipe.n_eigenpairs {
            return Err(Error::InvalidParameter {
                name: "k (basis size)",
                value: k as f64,
                expected: "at least the recipe's n_eigenpairs",
            });
        }
        let (basis, _) = laplacian_basis(mesh, k, MassKind::Lumped, options)?;
        let A = mass(mesh, MassKind::Lumped);
        Self::from_parts(basis, A, recipe)
    }

    /// A prepared shape from an existing basis and the mass it is orthonormal for.
    ///
    /// # Errors
    /// As [`PreparedShape::new`].
    pub fn from_parts(basis: Basis, A: SparseColMat<usize, f64>, recipe: &DescriptorRecipe) -> Result<Self> {
        let area = ShapeBasis::from_basis(&basis, A.as_ref())?.area();
        let mut F = recipe.evaluate(&basis.Lambda, basis.Phi.as_ref(), area)?;
        normalize_columns(F.as_mut(), A.as_ref())?;
        let sb = ShapeBasis::from_basis(&basis, A.as_ref())?;
        let AF = mass_times(&sb, F.as_ref());
        let mut P = Mat::<f64>::zeros(basis.k(), F.ncols());
        matmul(P.as_mut(), Accum::Replace, basis.Phi.transpose(), AF.as_ref(), 1.0, Par::Seq);
        Ok(Self { basis, A, area, P })
    }

    /// The borrowed basis in the form the fmap crate takes.
    ///
    /// # Errors
    /// Never for a shape built by [`PreparedShape::new`]; the checks of [`ShapeBasis::new`].
    pub fn shape_basis(&self) -> Result<ShapeBasis<'_>> {
        Ok(ShapeBasis::from_basis(&self.basis, self.A.as_ref())?)
    }

    /// Number of vertices.
    #[must_use]
    pub fn n_vertices(&self) -> usize {
        self.basis.n_vertices()
    }

    /// Number of descriptors p.
    #[must_use]
    pub fn n_descriptors(&self) -> usize {
        self.P.ncols()
    }
}

/// `A X` for a lumped (diagonal) or sparse A.
fn mass_times(b: &ShapeBasis<'_>, X: MatRef<'_, f64>) -> Mat<f64> {
    let A = b.A();
    let mut AX = Mat::<f64>::zeros(X.nrows(), X.ncols());
    faer::sparse::linalg::matmul::sparse_dense_matmul(AX.as_mut(), Accum::Replace, A, X, 1.0, Par::Seq);
    AX
}
