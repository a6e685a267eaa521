//! Sparse linear least squares `min ‖N x − b‖` with rank detection, used by the full-basis
//! recovery systems (area system B, length system G(a); spec §3.3).
//!
//! Method (corrected semi-normal equations, equivalently iterated Tikhonov):
//! 1. column scaling `N' = N D`, `D = diag(1/‖N e_j‖)` (the length system's columns scale like
//!    `1/a_T`);
//! 2. one sparse Cholesky factorisation of `K + δ I`, `K = N'ᵀ N'` (sparse: columns sharing a
//!    row), with `δ = 1e-12 · max diag K`;
//! 3. rank detection: block inverse iteration with that factor gives the smallest eigenvalues
//!    μ of K; an eigenvalue below `rank_tol · ‖K‖` is a null direction;
//! 4. refinement from the prior x₀: conjugate gradients on `K x = N'ᵀ b` preconditioned by
//!    `(K + δI)⁻¹` (iterated Tikhonov accelerated by CG: it converges even when the smallest
//!    eigenvalue of K is below δ, where the plain iteration stalls), with the exact residual
//!    recomputed from N every 10 steps, so the attainable accuracy is that of a backward-stable
//!    solver for `cond(N) ≲ 1e7`; components along exact null directions are never changed, so
//!    a rank-deficient system returns the least-squares solution that agrees with the prior
//!    there.
//!
//! Cost: one sparse factorisation (near-linear for mesh-like patterns with AMD), a few
//! triangular solves, and sparse products. No dense `m × m` matrix is ever formed.

use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Llt;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Col, Mat, Side};

/// A sparse matrix given by rows: `rows[r]` lists `(column, value)`.
#[derive(Clone, Debug)]
pub(crate) struct RowMatrix {
    pub(crate) n_cols: usize,
    pub(crate) rows: Vec<Vec<(usize, f64)>>,
}

impl RowMatrix {
    pub(crate) fn apply(&self, x: &[f64]) -> Vec<f64> {
        self.rows.iter().map(|r| r.iter().map(|&(c, v)| v * x[c]).sum()).collect()
    }

    /// `‖N x − b‖ / ‖b‖`.
    pub(crate) fn relative_residual(&self, x: &[f64], b: &[f64]) -> f64 {
        let r2: f64 = self.apply(x).iter().zip(b).map(|(a, bb)| (bb - a) * (bb - a)).sum();
        let b2: f64 = b.iter().map(|v| v * v).sum();
        (r2 / b2.max(f64::MIN_POSITIVE)).sqrt()
    }

    fn apply_t(&self, y: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.n_cols];
        for (r, &yr) in self.rows.iter().zip(y) {
            for &(c, v) in r {
                out[c] += v * yr;
            }
        }
        out
    }
}

/// What to do when the system is rank deficient.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum RankPolicy {
    /// Return the least-squares solution completed by the prior along the null directions
    /// (reported in the info).
    #[default]
    Regularise,
    /// Return [`Error::RankDeficient`].
    Error,
}

/// Options of the sparse least-squares solves.
#[derive(Clone, Copy, Debug)]
pub struct LsqOptions {
    /// Eigenvalues of the scaled normal matrix below `rank_tol · ‖K‖` count as null
    /// (default 1e-14, i.e. singular-value ratio 1e-7).
    pub rank_tol: f64,
    /// Rank-deficiency policy (default: regularise).
    pub rank_policy: RankPolicy,
    /// Run the rank detection (default true; costs about 30 triangular solve pairs).
    pub detect_rank: bool,
    /// Maximum refinement (preconditioned CG) steps (default 100; well-conditioned systems stop
    /// after a few).
    pub max_refinements: usize,
}

impl Default for LsqOptions {
    fn default() -> Self {
        Self { rank_tol: 1e-14, rank_policy: RankPolicy::Regularise, detect_rank: true, max_refinements: 100 }
    }
}

/// Report of one sparse least-squares solve.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LsqInfo {
    /// Number of equations.
    pub n_equations: usize,
    /// Number of unknowns.
    pub n_unknowns: usize,
    /// Detected null-space dimension (0 when full rank or when detection was off).
    pub null_dim: usize,
    /// Estimated σ_min / σ_max of the column-scaled system.
    pub sigma_ratio: f64,
    /// Null directions (unit vectors in the unknowns), empty when full rank.
    pub null_vectors: Vec<Vec<f64>>,
    /// Refinement steps performed.
    pub refinements: usize,
    /// Final `‖N x − b‖ / ‖b‖`.
    pub relative_residual: f64,
    /// Diagonal shift δ used in the factorisation (relative to max diag K).
    pub shift: f64,
    /// Whether the answer came from a local, factorisation-free solve that satisfied the
    /// whole system (the area system with consistent data, see [`crate::recover_areas`]);
    /// then `sigma_ratio` is NaN (not estimated), `null_dim` 0 and `shift` 0.
    pub local: bool,
}

/// The column scaling D of a system and the sparse Cholesky factor of `(N D)ᵀ (N D) + δI`,
/// kept so that a nearby system with the same unknowns (the next Gauss–Newton step of the
/// length refinement) can be solved by CG preconditioned with it, without a new factorisation.
pub(crate) struct Factored {
    d: Vec<f64>,
    llt: Llt<usize, f64>,
    shift: f64,
}

/// Solves `min ‖N x − b‖` from the prior `x0`; see the module documentation.
pub(crate) fn solve(
    system: &'static str,
    N: &RowMatrix,
    b: &[f64],
    x0: &[f64],
    options: &LsqOptions,
) -> Result<(Vec<f64>, LsqInfo)> {
    let (x, info, _) = solve_with(system, N, b, x0, options, None)?;
    Ok((x, info))
}

/// [`solve`], with the scaling and factor of `reuse` (same unknowns) as the preconditioner
/// instead of a new factorisation when given (no rank detection then); returns the factor it
/// made, if any.
pub(crate) fn solve_with(
    system: &'static str,
    N: &RowMatrix,
    b: &[f64],
    x0: &[f64],
    options: &LsqOptions,
    reuse: Option<&Factored>,
) -> Result<(Vec<f64>, LsqInfo, Option<Factored>)> {
    let n = N.n_cols;
    if let Some(f) = reuse
        && f.d.len() != n
    {
        return Err(Error::DimensionMismatch { what: "reused factor unknowns", expected: n, got: f.d.len() });
    }
    // Column scaling.
    let d: Vec<f64> = match reuse {
        Some(f) => f.d.clone(),
        None => {
            let mut colsq = vec![0.0; n];
            for r in &N.rows {
                for &(c, v) in r {
                    colsq[c] += v * v;
                }
            }
            colsq.iter().map(|&s| if s > 0.0 { 1.0 / s.sqrt() } else { 1.0 }).collect()
        }
    };
    let Ns = RowMatrix {
        n_cols: n,
        rows: N.rows.iter().map(|r| r.iter().map(|&(c, v)| (c, v * d[c])).collect()).collect(),
    };
    let mut made = None;
    let f: &Factored = match reuse {
        Some(f) => f,
        None => made.insert(factor(system, &Ns, d.clone())?),
    };
    let (llt, shift) = (&f.llt, f.shift);
    let detect_rank = options.detect_rank && reuse.is_none();
    // Gershgorin bound of ‖K‖ (rows of K: |K| row sums).
    let knorm = {
        let mut rs = vec![0.0; n];
        for r in &Ns.rows {
            let s: f64 = r.iter().map(|&(_, v)| v.abs()).sum();
            for &(c, v) in r {
                rs[c] += v.abs() * s;
            }
        }
        rs.into_iter().fold(0.0, f64::max).max(f64::MIN_POSITIVE)
    };
    let mut info = LsqInfo {
        n_equations: N.rows.len(),
        n_unknowns: n,
        // Relative to max diag K, which is 1 after the column scaling.
        shift,
        sigma_ratio: f64::NAN,
        ..LsqInfo::default()
    };
    let mut null_scaled: Vec<Vec<f64>> = Vec::new();
    if detect_rank && n > 0 {
        let (mu, vecs) = smallest_eigs(&Ns, llt, n, 8.min(n), 6);
        info.sigma_ratio = (mu[0].max(0.0) / knorm).sqrt();
        for (j, &m) in mu.iter().enumerate() {
            if m < options.rank_tol * knorm {
                info.null_dim += 1;
                null_scaled.push((0..n).map(|i| vecs[(i, j)]).collect());
                // Back to unscaled unknowns: x = D x', normalised.
                let mut v: Vec<f64> = (0..n).map(|i| vecs[(i, j)] * d[i]).collect();
                let nv = v.iter().map(|a| a * a).sum::<f64>().sqrt();
                v.iter_mut().for_each(|a| *a /= nv);
                info.null_vectors.push(v);
            }
        }
        if info.null_dim > 0 && options.rank_policy == RankPolicy::Error {
            return Err(Error::RankDeficient {
                system,
                null_dim: info.null_dim,
                unknowns: n,
                ratio: info.sigma_ratio,
            });
        }
    }
    // Refinement in scaled unknowns x' = D⁻¹ x: conjugate gradients on `K x' = N'ᵀ b` from
    // the prior, preconditioned by the shifted factor `(K + δI)⁻¹`. The preconditioned
    // spectrum is `μ/(μ + δ)`; plain refinement (x ← x + (K + δI)⁻¹ N'ᵀ r) converges like
    // `(δ/(μ_min + δ))^it` and stalls when μ_min ≲ δ (the Sumner lion's length system:
    // μ_min ≈ 5e-14 < δ = 1e-12, 6e-7 relative error after 30 steps); CG needs about
    // `√(δ/μ_min)` steps per digit instead.
    let mut xs: Vec<f64> = x0.iter().zip(&d).map(|(x, di)| x / di).collect();
    let bnorm = b.iter().map(|v| v * v).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
    let precond = |g: &[f64]| -> Vec<f64> {
        let mut z = Col::<f64>::from_fn(n, |i| g[i]);
        llt.solve_in_place(z.as_mut());
        // Rounding noise along null directions is amplified by 1/δ: keep the prior there.
        for v in &null_scaled {
            let c: f64 = (0..n).map(|i| v[i] * z[i]).sum();
            for i in 0..n {
                z[i] -= c * v[i];
            }
        }
        (0..n).map(|i| z[i]).collect()
    };
    let dotv = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let normal_residual = |xs: &[f64]| {
        let r: Vec<f64> = Ns.apply(xs).iter().zip(b).map(|(a, bb)| bb - a).collect();
        Ns.apply_t(&r)
    };
    let mut g = normal_residual(&xs);
    let mut z = precond(&g);
    let mut p = z.clone();
    let mut rz = dotv(&g, &z);
    // Stop after three consecutive steps below 4 ε ‖x‖: the preconditioned residual norm is
    // no criterion (the small eigenvalues, which converge last, hardly contribute to it).
    let mut small_steps = 0;
    for it in 0..options.max_refinements {
        if !(rz > 0.0) {
            break;
        }
        let q = Ns.apply_t(&Ns.apply(&p));
        let pq = dotv(&p, &q);
        if !(pq > 0.0) {
            break;
        }
        let alpha = rz / pq;
        for i in 0..n {
            xs[i] += alpha * p[i];
        }
        info.refinements = it + 1;
        let step = alpha.abs() * dotv(&p, &p).sqrt();
        small_steps = if step <= 4.0 * f64::EPSILON * dotv(&xs, &xs).sqrt() { small_steps + 1 } else { 0 };
        if small_steps == 3 {
            break;
        }
        // The exact normal residual every 10 steps (no drift of the recursion).
        if (it + 1) % 10 == 0 {
            g = normal_residual(&xs);
        } else {
            for i in 0..n {
                g[i] -= alpha * q[i];
            }
        }
        z = precond(&g);
        let rz_new = dotv(&g, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
    }
    let x: Vec<f64> = xs.iter().zip(&d).map(|(x, di)| x * di).collect();
    let r: Vec<f64> = N.apply(&x).iter().zip(b).map(|(a, bb)| bb - a).collect();
    info.relative_residual = r.iter().map(|v| v * v).sum::<f64>().sqrt() / bnorm;
    Ok((x, info, made))
}

/// The sparse Cholesky factor of `K + δI`, `K = N'ᵀ N'` for `N' = N D` scaled by `d`, with
/// `δ = 1e-12 · max diag K` raised 1000-fold (up to three times) when the factorisation fails.
fn factor(system: &'static str, Ns: &RowMatrix, d: Vec<f64>) -> Result<Factored> {
    let n = Ns.n_cols;
    // K = N'ᵀ N' by triplets (duplicates are summed); full symmetric storage.
    let mut trip = Vec::new();
    for r in &Ns.rows {
        for &(ci, vi) in r {
            for &(cj, vj) in r {
                trip.push(Triplet::new(ci, cj, vi * vj));
            }
        }
    }
    // After the column scaling every non-empty column of N' has unit norm: diag K ≤ 1.
    let kdiag_max = 1.0;
    let mut shift = 1e-12 * kdiag_max;
    let mut base = trip.clone();
    let mut llt: Option<Llt<usize, f64>> = None;
    let mut last_err = String::new();
    for _ in 0..4 {
        base.truncate(trip.len());
        for c in 0..n {
            base.push(Triplet::new(c, c, shift));
        }
        let K = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &base)
            .map_err(|e| Error::Factorization { system, reason: format!("{e:?}") })?;
        match K.sp_cholesky(Side::Lower) {
            Ok(f) => {
                llt = Some(f);
                break;
            }
            Err(e) => {
                last_err = format!("{e:?}");
                shift *= 1e3;
            }
        }
    }
    let Some(llt) = llt else {
        return Err(Error::Factorization { system, reason: last_err });
    };
    Ok(Factored { d, llt, shift })
}

/// The p smallest eigenpairs of K = N'ᵀN' by block inverse iteration with the shifted factor,
/// then Rayleigh–Ritz on K. Deterministic start.
fn smallest_eigs(
    Ns: &RowMatrix,
    llt: &Llt<usize, f64>,
    n: usize,
    p: usize,
    iters: usize,
) -> (Vec<f64>, Mat<f64>) {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut X = Mat::<f64>::from_fn(n, p, |_, _| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    });
    for _ in 0..iters {
        orthonormalize(&mut X);
        llt.solve_in_place(X.as_mut());
    }
    orthonormalize(&mut X);
    // Rayleigh–Ritz: H = Xᵀ K X = (N'X)ᵀ(N'X).
    let mut NX = Mat::<f64>::zeros(Ns.rows.len(), p);
    for j in 0..p {
        let col: Vec<f64> = (0..n).map(|i| X[(i, j)]).collect();
        let y = Ns.apply(&col);
        for (i, v) in y.into_iter().enumerate() {
            NX[(i, j)] = v;
        }
    }
    let H = NX.transpose() * &NX;
    let Some(evd) = H.self_adjoint_eigen(Side::Lower).ok() else {
        return (vec![f64::INFINITY; p], X);
    };
    let mu: Vec<f64> = (0..p).map(|i| evd.S().column_vector()[i]).collect();
    let V = &X * evd.U();
    (mu, V)
}

/// Modified Gram–Schmidt on the columns (twice, for stability).
fn orthonormalize(X: &mut Mat<f64>) {
    let (n, p) = (X.nrows(), X.ncols());
    for _ in 0..2 {
        for j in 0..p {
            for i in 0..j {
                let d: f64 = (0..n).map(|r| X[(r, i)] * X[(r, j)]).sum();
                for r in 0..n {
                    let v = X[(r, i)];
                    X[(r, j)] -= d * v;
                }
            }
            let nj = (0..n).map(|r| X[(r, j)] * X[(r, j)]).sum::<f64>().sqrt();
            if nj > 0.0 {
                for r in 0..n {
                    X[(r, j)] /= nj;
                }
            }
        }
    }
}
