//! The weighted functional map `C(w)` (spec §4.2) by the per-row closed form, and the learning
//! loss with its exact gradient by the adjoint method (spec §4.3).
//!
//! For a pair (shape 1 → shape 2 for functions; `C_12` is k2 × k1) with projected descriptors
//! `P1` (k1 × p), `P2` (k2 × p), weights `w ≥ 0` and `Ω = diag(w)`,
//!
//! ```text
//! C(w) = argmin_C Σ_q w_q ‖C P1[:, q] − P2[:, q]‖² + μ Σ_rc M_rc C_rc² + ε(w) Σ_{r, c ≥ 2} C_rc²,
//! M_rc = (λ2_r − λ1_c)² / Σ_ab (λ2_a − λ1_b)²,    ε(w) = ε₀ Σ_q w_q,
//! ```
//!
//! with the first column fixed to `s √(area2/area1) e_1` as in [`opsurf_fmap::fit`]. Row r's
//! free part `x_r = C[r, 2..]` solves
//!
//! ```text
//! H_r x_r = b_r,   H_r = P1' Ω P1'ᵀ + diag_c(μ M_{r,c} + ε),   b_r = P1' Ω (P2[r, :] − f_r P1[1, :])ᵀ
//! ```
//!
//! (`P1'` = rows 2..k1 of P1, `f_r = C_r1`): k2 Cholesky factorisations of size k1 − 1 per pair.
//! The ridge `ε₀ = ridge · tr(P1' P1'ᵀ) / (p (k1 − 1))` is the mean diagonal of `H` at uniform
//! weights times `ridge`; it scales with `Σ w`, so with `μ = 0` `C(s w) = C(w)` exactly.
//!
//! **Loss and adjoint gradient.** `L(w) = (1/m) Σ_i ‖C_i(w) − X_i‖²_F + ρ ‖w‖²` over m pairs with
//! ground truth X_i. Differentiating `H_r x_r = b_r`,
//! `∂x_r/∂w_q = H_r⁻¹ (p'_q ρ_rq − ε₀ x_r)` with `ρ_rq = P2[r, q] − C[r, :] P1[:, q]`, so with the
//! adjoint `z_r = H_r⁻¹ (x_r − X_i[r, 2..]ᵀ)` (a second solve with the same Cholesky factor),
//!
//! ```text
//! ∂L/∂w_q = (2/m) Σ_{i, r} [ (z_rᵀ p'_q) ρ_rq − ε₀ z_rᵀ x_r ] + 2 ρ w_q.
//! ```
//!
//! Pairs and rows run in parallel (rayon); the sums are taken in a fixed order, so results do
//! not depend on the thread count.

use faer::linalg::matmul::matmul;
use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, MatRef, Par, Side};
use rayon::prelude::*;

use crate::bank::PreparedShape;
use crate::ground_truth::Correspondences;
use crate::{Error, Result};

/// Parameters of the weighted map `C(w)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WeightedConfig {
    /// `μ`, the Laplacian-commutativity weight against the descriptor term (whose weights sum
    /// to 1). Default `1e-3`. `μ = ν / p` with `ν = w_l / w_d` gives, at uniform weights, the
    /// map of [`opsurf_fmap::fit`] with `descriptor_weight = w_d`, `laplacian_weight = w_l`.
    pub mu: f64,
    /// The relative ridge (default `1e-8`): `ε₀ = ridge · tr(P1'P1'ᵀ)/(p (k1 − 1))`.
    pub ridge: f64,
}

impl Default for WeightedConfig {
    fn default() -> Self {
        Self { mu: 1e-3, ridge: 1e-8 }
    }
}

impl WeightedConfig {
    pub(crate) fn validate(&self) -> Result<()> {
        for (name, value) in [("mu", self.mu), ("ridge", self.ridge)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(Error::InvalidParameter { name, value, expected: "a finite value ≥ 0" });
            }
        }
        Ok(())
    }
}

/// One pair in reduced form: the projected descriptors of both shapes, their Laplacian mask,
/// the fixed first entry and, for training, the ground-truth map `X = C_12*` (k2 × k1).
#[derive(Clone, Debug)]
pub struct PairProblem {
    /// Descriptors of shape 1 in its first k1 basis functions (k1 × p).
    pub P1: Mat<f64>,
    /// Descriptors of shape 2 in its first k2 basis functions (k2 × p).
    pub P2: Mat<f64>,
    /// `M_rc = (λ2_r − λ1_c)² / Σ (λ2_a − λ1_b)²` (k2 × k1).
    pub mask: Mat<f64>,
    /// `C_11 = s √(area2/area1)`, `s = sign(Φ1[0,0] Φ2[0,0])`.
    pub first_entry: f64,
    /// The ground-truth functional map `X` (k2 × k1), if known.
    pub X: Option<Mat<f64>>,
}

impl PairProblem {
    /// The pair (shape 1 → shape 2 for functions) in bases of sizes k1 and k2, with the
    /// ground-truth map fitted from `ground_truth` when given
    /// ([`Correspondences::functional_map`]).
    ///
    /// # Errors
    /// [`Error::SizeMismatch`] for different descriptor counts, [`Error::InvalidParameter`] for
    /// k out of range; the ground truth's errors.
    pub fn new(
        shape1: &PreparedShape,
        shape2: &PreparedShape,
        k1: usize,
        k2: usize,
        ground_truth: Option<&Correspondences>,
    ) -> Result<Self> {
        if shape1.n_descriptors() != shape2.n_descriptors() {
            return Err(Error::SizeMismatch {
                what: "descriptors of shape 2 (same recipe as shape 1)",
                expected: shape1.n_descriptors(),
                found: shape2.n_descriptors(),
            });
        }
        for (name, k, shape) in [("k1", k1, shape1), ("k2", k2, shape2)] {
            if k == 0 || k > shape.basis.k() {
                return Err(Error::InvalidParameter {
                    name,
                    value: k as f64,
                    expected: "between 1 and the shape's basis size",
                });
            }
        }
        let P1 = shape1.P.as_ref().subrows(0, k1).to_owned();
        let P2 = shape2.P.as_ref().subrows(0, k2).to_owned();
        let (L1, L2) = (&shape1.basis.Lambda[..k1], &shape2.basis.Lambda[..k2]);
        let mut mask = Mat::from_fn(k2, k1, |r, c| (L2[r] - L1[c]).powi(2));
        let sum: f64 = (0..k1).map(|c| mask.col(c).iter().sum::<f64>()).sum();
        if sum > 0.0 {
            mask = Mat::from_fn(k2, k1, |r, c| mask[(r, c)] / sum);
        }
        let s = (shape1.basis.Phi[(0, 0)] * shape2.basis.Phi[(0, 0)]).signum();
        let first_entry = s * (shape2.area / shape1.area).sqrt();
        let X = match ground_truth {
            Some(gt) => Some(gt.functional_map(shape1, shape2, k1, k2)?),
            None => None,
        };
        Ok(Self { P1, P2, mask, first_entry, X })
    }

    /// k1 (columns of C).
    #[must_use]
    pub fn k1(&self) -> usize {
        self.P1.nrows()
    }

    /// k2 (rows of C).
    #[must_use]
    pub fn k2(&self) -> usize {
        self.P2.nrows()
    }

    /// The number of descriptors p.
    #[must_use]
    pub fn n_descriptors(&self) -> usize {
        self.P1.ncols()
    }

    /// `ε₀` of the module docs (per unit of `Σ w`).
    fn ridge_unit(&self, ridge: f64) -> f64 {
        let (k1, p) = (self.k1(), self.n_descriptors());
        if k1 < 2 {
            return 0.0;
        }
        let tr: f64 = (1..k1).map(|c| (0..p).map(|q| self.P1[(c, q)] * self.P1[(c, q)]).sum::<f64>()).sum();
        let mean = tr / (p as f64 * (k1 - 1) as f64);
        ridge * if mean > 0.0 { mean } else { 1.0 }
    }
}

/// The loss, its gradient and the per-pair errors at one weight vector.
#[derive(Clone, Debug, PartialEq)]
pub struct LossEvaluation {
    /// `L(w)`.
    pub loss: f64,
    /// `∇L(w)` (p).
    pub gradient: Vec<f64>,
    /// `‖C_i(w) − X_i‖²_F` per pair.
    pub pair_errors: Vec<f64>,
}

fn check_weights(w: &[f64], p: usize) -> Result<()> {
    if w.len() != p {
        return Err(Error::SizeMismatch {
            what: "weights (one per descriptor)",
            expected: p,
            found: w.len(),
        });
    }
    if let Some((index, &value)) = w.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v >= 0.0)) {
        return Err(Error::NonFinite { what: "weights (must be finite and ≥ 0)", index, value });
    }
    if w.iter().sum::<f64>() <= 0.0 {
        return Err(Error::InvalidParameter { name: "sum of weights", value: 0.0, expected: "> 0" });
    }
    Ok(())
}

/// The weighted functional map `C_12(w)` (k2 × k1) of one pair (module docs).
///
/// # Errors
/// [`Error::SizeMismatch`] / [`Error::NonFinite`] / [`Error::InvalidParameter`] for bad
/// weights (negative, all zero, wrong count), [`Error::NotPositiveDefinite`] when a row system
/// is singular (ridge 0).
pub fn weighted_fmap(pair: &PairProblem, w: &[f64], config: &WeightedConfig) -> Result<Mat<f64>> {
    config.validate()?;
    check_weights(w, pair.n_descriptors())?;
    Ok(solve_pair(0, pair, w, config, false)?.0)
}

/// `L(w)` and its exact gradient over training pairs (each must carry its ground truth `X`),
/// with the smoothness regulariser `rho ‖w‖²` (module docs).
///
/// # Errors
/// As [`weighted_fmap`]; [`Error::Empty`] for no pair or a pair without ground truth;
/// [`Error::SizeMismatch`] when pairs have different descriptor counts.
pub fn loss_and_gradient(
    pairs: &[PairProblem],
    w: &[f64],
    config: &WeightedConfig,
    rho: f64,
) -> Result<LossEvaluation> {
    config.validate()?;
    if pairs.is_empty() {
        return Err(Error::Empty { what: "training pairs" });
    }
    let p = pairs[0].n_descriptors();
    for pair in pairs {
        if pair.n_descriptors() != p {
            return Err(Error::SizeMismatch {
                what: "descriptors of a pair",
                expected: p,
                found: pair.n_descriptors(),
            });
        }
        if pair.X.is_none() {
            return Err(Error::Empty { what: "ground truth of a training pair" });
        }
    }
    check_weights(w, p)?;
    let parts: Vec<Result<(Mat<f64>, f64, Vec<f64>)>> =
        pairs.par_iter().enumerate().map(|(i, pair)| solve_pair(i, pair, w, config, true)).collect();
    let m = pairs.len() as f64;
    let mut gradient: Vec<f64> = w.iter().map(|&wq| 2.0 * rho * wq).collect();
    let mut loss = rho * w.iter().map(|x| x * x).sum::<f64>();
    let mut pair_errors = Vec::with_capacity(pairs.len());
    for part in parts {
        let (_, err, g) = part?;
        loss += err / m;
        pair_errors.push(err);
        for (gq, v) in gradient.iter_mut().zip(g) {
            *gq += v / m;
        }
    }
    Ok(LossEvaluation { loss, gradient, pair_errors })
}

/// Solves one pair; with `adjoint`, also `‖C − X‖²` and the gradient of it (unscaled).
fn solve_pair(
    index: usize,
    pair: &PairProblem,
    w: &[f64],
    config: &WeightedConfig,
    adjoint: bool,
) -> Result<(Mat<f64>, f64, Vec<f64>)> {
    let (k1, k2, p) = (pair.k1(), pair.k2(), pair.n_descriptors());
    let m = k1 - 1;
    let P1 = pair.P1.as_ref();
    let P1f = P1.subrows(1, m);
    let eps_unit = pair.ridge_unit(config.ridge);
    let eps = eps_unit * w.iter().sum::<f64>();
    // P1' Ω (m × p), G = P1' Ω P1'ᵀ (m × m), B = P1' Ω P2ᵀ (m × k2), g0 = P1' Ω P1[0, :]ᵀ.
    let P1w = Mat::from_fn(m, p, |c, q| P1f[(c, q)] * w[q]);
    let mut G = Mat::<f64>::zeros(m, m);
    matmul(G.as_mut(), Accum::Replace, P1w.as_ref(), P1f.transpose(), 1.0, Par::Seq);
    let mut B = Mat::<f64>::zeros(m, k2);
    matmul(B.as_mut(), Accum::Replace, P1w.as_ref(), pair.P2.transpose(), 1.0, Par::Seq);
    let mut g0 = Mat::<f64>::zeros(m, 1);
    matmul(g0.as_mut(), Accum::Replace, P1w.as_ref(), P1.subrows(0, 1).transpose(), 1.0, Par::Seq);
    let X = pair.X.as_ref();
    // Per row: the free part x_r and, with the adjoint, z_r.
    let rows: Vec<Result<(Vec<f64>, Vec<f64>)>> = (0..k2)
        .into_par_iter()
        .map(|r| {
            if m == 0 {
                return Ok((Vec::new(), Vec::new()));
            }
            let mut H = G.clone();
            for c in 0..m {
                H[(c, c)] += config.mu * pair.mask[(r, c + 1)] + eps;
            }
            let f = if r == 0 { pair.first_entry } else { 0.0 };
            let rhs = Mat::from_fn(m, 1, |c, _| B[(c, r)] - f * g0[(c, 0)]);
            let llt = H.llt(Side::Lower).map_err(|_| Error::NotPositiveDefinite { pair: index, row: r })?;
            let x = llt.solve(rhs);
            let xr: Vec<f64> = (0..m).map(|c| x[(c, 0)]).collect();
            if !xr.iter().all(|v| v.is_finite()) {
                return Err(Error::NotPositiveDefinite { pair: index, row: r });
            }
            let z = match (adjoint, X) {
                (true, Some(X)) => {
                    let e = Mat::from_fn(m, 1, |c, _| xr[c] - X[(r, c + 1)]);
                    let z = llt.solve(e);
                    (0..m).map(|c| z[(c, 0)]).collect()
                }
                _ => Vec::new(),
            };
            Ok((xr, z))
        })
        .collect();
    let mut C = Mat::<f64>::zeros(k2, k1);
    C[(0, 0)] = pair.first_entry;
    let mut Z = Mat::<f64>::zeros(m, if adjoint { k2 } else { 0 });
    let mut zx = 0.0;
    for (r, row) in rows.into_iter().enumerate() {
        let (xr, z) = row?;
        for (c, v) in xr.iter().enumerate() {
            C[(r, c + 1)] = *v;
        }
        if adjoint {
            for (c, v) in z.iter().enumerate() {
                Z[(c, r)] = *v;
                zx += v * xr[c];
            }
        }
    }
    let Some(X) = X.filter(|_| adjoint) else {
        return Ok((C, 0.0, Vec::new()));
    };
    let mut err = 0.0;
    for c in 0..k1 {
        for r in 0..k2 {
            let d = C[(r, c)] - X[(r, c)];
            err += d * d;
        }
    }
    // Res = C P1 − P2 (k2 × p), Q = P1'ᵀ Z (p × k2).
    let mut Res = pair.P2.clone();
    matmul(Res.as_mut(), Accum::Replace, C.as_ref(), P1, 1.0, Par::Seq);
    Res -= &pair.P2;
    let mut Q = Mat::<f64>::zeros(p, k2);
    if m > 0 {
        matmul(Q.as_mut(), Accum::Replace, P1f.transpose(), Z.as_ref(), 1.0, Par::Seq);
    }
    let grad: Vec<f64> = (0..p)
        .map(|q| {
            let s: f64 = (0..k2).map(|r| Q[(q, r)] * Res[(r, q)]).sum();
            // ρ_rq = −Res[r, q]
            -2.0 * s - 2.0 * eps_unit * zx
        })
        .collect();
    Ok((C, err, grad))
}

/// The Frobenius error `‖C − X‖²_F` of a map against a ground truth of the same size.
#[must_use]
pub fn frobenius_error(C: MatRef<'_, f64>, X: MatRef<'_, f64>) -> f64 {
    let mut s = 0.0;
    for c in 0..C.ncols().min(X.ncols()) {
        for r in 0..C.nrows().min(X.nrows()) {
            let d = C[(r, c)] - X[(r, c)];
            s += d * d;
        }
    }
    s
}
