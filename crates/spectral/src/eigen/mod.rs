//! The generalised symmetric eigensolver `W φ = λ A φ` (k smallest pairs).
//!
//! [`eigs`] validates the input, picks the dense path (small n) or shift-invert block Lanczos
//! (sparse Cholesky of `W − σA`), then normalises signs and measures the accuracy of the
//! result (residuals and A-orthogonality) into [`EigsInfo`].

mod dense;
mod lanczos;
mod refine;
mod rng;
mod shift_invert;

use faer::reborrow::{Reborrow, ReborrowMut};
use faer::sparse::SparseColMatRef;
use faer::sparse::linalg::matmul::sparse_dense_matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};
use std::time::Instant;

use crate::basis::{Basis, EigsInfo, EigsOptions, Mass, Method, Shift, Timings};
use crate::{Error, Result};

/// The sign convention of every basis this crate returns.
///
/// Each eigenvector φ is multiplied by ±1 so that its first entry (lowest vertex index) with
/// `|φ_i| ≥ ½ max_j |φ_j|` is positive. The threshold (rather than the exact maximum) keeps the
/// rule stable under rounding when several entries have almost the same magnitude.
/// The constant eigenvector of a connected mesh is therefore `+1/√area`.
pub const SIGN_RULE: &str = "the first entry with |phi_i| >= max_j |phi_j| / 2 is positive";

/// Above this size the dense path is refused (it would need n² doubles).
const DENSE_MAX: usize = 12_000;

/// At most this many refinement steps (each usually gains several digits: one suffices).
const MAX_REFINEMENTS: usize = 2;

/// Eigenvalues with `|λ| ≤ NULL_MODE · max|λ|` count as null modes in [`EigsInfo::max_residual`].
const NULL_MODE: f64 = 1e-8;

/// The mass as used internally.
pub(crate) enum MassOp<'a> {
    Diag(&'a [f64]),
    Sparse(SparseColMatRef<'a, usize, f64>),
}

impl MassOp<'_> {
    /// `Y = A X`.
    pub(crate) fn apply(&self, X: MatRef<'_, f64>, mut Y: MatMut<'_, f64>, par: Par) {
        match self {
            MassOp::Diag(d) => {
                for j in 0..X.ncols() {
                    let x = X.col(j).try_as_col_major().expect("contiguous column").as_slice();
                    let y = Y
                        .rb_mut()
                        .col_mut(j)
                        .try_as_col_major_mut()
                        .expect("contiguous column")
                        .as_slice_mut();
                    for ((y, x), d) in y.iter_mut().zip(x).zip(d.iter()) {
                        *y = d * x;
                    }
                }
            }
            MassOp::Sparse(A) => sparse_dense_matmul(Y, Accum::Replace, *A, X, 1.0, par),
        }
    }

    /// `y = A x` for one vector.
    pub(crate) fn apply_col(&self, x: &[f64], y: &mut [f64]) {
        match self {
            MassOp::Diag(d) => {
                for ((y, x), d) in y.iter_mut().zip(x).zip(d.iter()) {
                    *y = d * x;
                }
            }
            MassOp::Sparse(A) => {
                let n = x.len();
                sparse_dense_matmul(
                    MatMut::from_column_major_slice_mut(y, n, 1),
                    Accum::Replace,
                    *A,
                    MatRef::from_column_major_slice(x, n, 1),
                    1.0,
                    Par::Seq,
                );
            }
        }
    }

    /// `1ᵀ A 1`.
    fn total(&self) -> f64 {
        match self {
            MassOp::Diag(d) => d.iter().sum(),
            MassOp::Sparse(A) => A.val().iter().sum(),
        }
    }
}

/// The k smallest eigenpairs of `W φ = λ A φ` with `Φᵀ A Φ = I`, eigenvalues ascending.
///
/// * `W`: n × n symmetric positive semi-definite (both triangles stored), e.g. the cotangent
///   stiffness;
/// * `A`: the mass, [`Mass::Diagonal`] (lumped) or [`Mass::Sparse`] (Galerkin), positive
///   definite;
/// * `k`: number of pairs, `1 ≤ k ≤ n`.
///
/// Small problems (`n ≤ options.dense_threshold`, or `k` too close to n for a Krylov basis)
/// are solved densely; others by shift-invert block Lanczos with thick restart on a sparse
/// Cholesky factor of `W − σA` (see the crate documentation). Signs follow [`SIGN_RULE`].
/// The result is deterministic for a given input, options and thread count.
///
/// # Errors
/// [`Error::Empty`], [`Error::ZeroK`], [`Error::TooManyEigenpairs`], [`Error::ShapeMismatch`],
/// [`Error::NonFinite`], [`Error::MassNotPositive`], [`Error::InvalidShift`],
/// [`Error::InvalidOption`], [`Error::Factorization`], [`Error::NotConverged`] (fewer than k
/// pairs converged: never a silent partial result), [`Error::DenseEigen`],
/// [`Error::NoSuitableMethod`].
pub fn eigs(
    W: SparseColMatRef<'_, usize, f64>,
    A: Mass<'_>,
    k: usize,
    options: &EigsOptions,
) -> Result<(Basis, EigsInfo)> {
    let start = Instant::now();
    let n = validate(W, &A, k, options)?;
    let mass = match A {
        Mass::Diagonal(d) => MassOp::Diag(d),
        Mass::Sparse(a) => MassOp::Sparse(a),
    };
    let mut timings = Timings::default();
    let components = graph_components(W);
    let krylov = lanczos::sizes(n, k, components, options);
    let use_dense = n <= options.dense_threshold || krylov.is_none();
    let (mut Lambda, mut Phi, method, sigma, iterations, restarts, mut solves);
    let (mut factor_nnz, mut extra, mut refinements) = (0, 0, 0);
    let acc;
    if use_dense {
        if n > DENSE_MAX {
            return Err(Error::NoSuitableMethod { k, n });
        }
        let t0 = Instant::now();
        let (l, p) = dense::dense_eigs(W, &mass, k)?;
        timings.rayleigh_ritz = t0.elapsed().as_secs_f64();
        (Lambda, Phi, method, sigma, iterations, restarts, solves) = (l, p, Method::Dense, 0.0, 0, 0, 0);
        sort_ascending(&mut Lambda, &mut Phi);
        acc = accuracy(W, &mass, &Lambda, Phi.as_ref(), options.par);
    } else {
        let s = match options.shift {
            Shift::Relative(c) => -c * 4.0 * std::f64::consts::PI / mass.total(),
            Shift::Absolute(s) => s,
        };
        if !(s.is_finite() && s < 0.0) {
            return Err(Error::InvalidShift { sigma: s });
        }
        let t0 = Instant::now();
        let mut op = shift_invert::ShiftInvert::new(W, &mass, s, options.par)?;
        timings.factorization = t0.elapsed().as_secs_f64();
        let out = lanczos::block_lanczos(&mut op, &mass, n, k, components, options, &mut timings)?;
        factor_nnz = op.factor_nnz();
        Lambda = out.theta.iter().map(|&t| s + 1.0 / t).collect();
        Phi = out.X;
        extra = out.extra_passes;
        (method, sigma, iterations, restarts, solves) =
            (Method::BlockLanczos, s, out.iterations, out.restarts, out.solves);
        sort_ascending(&mut Lambda, &mut Phi);
        let mut a = accuracy(W, &mass, &Lambda, Phi.as_ref(), options.par);
        // The Lanczos test bounds the shift-inverted residual; refine when the measured one
        // of the pencil misses the target (see `refine`).
        while a.max_residual() > options.residual_target && refinements < MAX_REFINEMENTS {
            let t0 = Instant::now();
            let J: Vec<usize> = (0..k).filter(|&j| a.residuals[j] > options.residual_target).collect();
            let done = refine::refine(&mut op, W, &mass, s, &mut Lambda, &mut Phi, &J, options.par)?;
            timings.refinement += t0.elapsed().as_secs_f64();
            if !done {
                break;
            }
            refinements += 1;
            solves += J.len();
            if Lambda.is_sorted() {
                remeasure(W, &mass, &Lambda, Phi.as_ref(), &J, options.par, &mut a);
            } else {
                sort_ascending(&mut Lambda, &mut Phi);
                a = accuracy(W, &mass, &Lambda, Phi.as_ref(), options.par);
            }
        }
        acc = a;
    }
    // The sign rule flips columns only: the accuracy measured above is unchanged.
    apply_sign_rule(Phi.as_mut());
    timings.total = start.elapsed().as_secs_f64();
    let info = EigsInfo {
        method,
        sigma,
        block_size: if use_dense { 0 } else { krylov.map_or(0, |(b, _)| b) },
        factor_nnz,
        iterations,
        restarts,
        solves,
        extra_reorthogonalizations: extra,
        refinements,
        converged: k,
        max_residual: acc.max_residual(),
        max_backward_error: acc.max_backward_error(),
        orthogonality_error: acc.orthogonality_error(),
        timings,
    };
    Ok((Basis { Lambda, Phi, diagonal_mass: A.is_diagonal() }, info))
}

/// The number of connected components of the graph of W's off-diagonal entries (union–find
/// over the stored entries; `O(nnz)`).
fn graph_components(W: SparseColMatRef<'_, usize, f64>) -> usize {
    let mut sets = crate::union_find::UnionFind::new(W.nrows());
    let mut count = W.nrows();
    for j in 0..W.ncols() {
        for i in W.row_idx_of_col(j) {
            if i != j && sets.union(i, j) {
                count -= 1;
            }
        }
    }
    count
}

fn validate(
    W: SparseColMatRef<'_, usize, f64>,
    A: &Mass<'_>,
    k: usize,
    options: &EigsOptions,
) -> Result<usize> {
    let n = W.nrows();
    let (a_rows, a_cols) = match A {
        Mass::Diagonal(d) => (d.len(), 1),
        Mass::Sparse(a) => (a.nrows(), a.ncols()),
    };
    let a_square = match A {
        Mass::Diagonal(_) => true,
        Mass::Sparse(a) => a.nrows() == a.ncols(),
    };
    if W.ncols() != n || a_rows != n || !a_square {
        return Err(Error::ShapeMismatch { w_rows: n, w_cols: W.ncols(), a_rows, a_cols });
    }
    if n == 0 {
        return Err(Error::Empty);
    }
    if k == 0 {
        return Err(Error::ZeroK);
    }
    if k > n {
        return Err(Error::TooManyEigenpairs { k, n });
    }
    if !(options.tol >= 1e-15 && options.tol <= 1e-2) {
        return Err(Error::InvalidOption {
            name: "tol",
            reason: format!("{} is outside [1e-15, 1e-2]", options.tol),
        });
    }
    if options.residual_target.is_nan() || options.residual_target <= 0.0 {
        return Err(Error::InvalidOption {
            name: "residual_target",
            reason: format!("{} is not positive (use infinity to never refine)", options.residual_target),
        });
    }
    if options.block_size == Some(0) {
        return Err(Error::InvalidOption { name: "block_size", reason: "must be at least 1".into() });
    }
    check_finite("W", W)?;
    match A {
        Mass::Diagonal(d) => {
            for (i, &v) in d.iter().enumerate() {
                if !v.is_finite() {
                    return Err(Error::NonFinite { matrix: "A", row: i, col: i, value: v });
                }
                if v <= 0.0 {
                    return Err(Error::MassNotPositive { vertex: i, mass: v });
                }
            }
        }
        Mass::Sparse(a) => {
            check_finite("A", *a)?;
            for (i, v) in crate::basis::diagonal_of(*a).into_iter().enumerate() {
                if v <= 0.0 {
                    return Err(Error::MassNotPositive { vertex: i, mass: v });
                }
            }
        }
    }
    Ok(n)
}

fn check_finite(matrix: &'static str, M: SparseColMatRef<'_, usize, f64>) -> Result<()> {
    for j in 0..M.ncols() {
        for (&i, &v) in M.row_idx_of_col_raw(j).iter().zip(M.val_of_col(j)) {
            if !v.is_finite() {
                return Err(Error::NonFinite { matrix, row: i, col: j, value: v });
            }
        }
    }
    Ok(())
}

/// Sorts the pairs by ascending eigenvalue (stable, so equal values keep their order).
fn sort_ascending(Lambda: &mut Vec<f64>, Phi: &mut Mat<f64>) {
    let k = Lambda.len();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| Lambda[a].total_cmp(&Lambda[b]));
    if order.iter().enumerate().all(|(i, &j)| i == j) {
        return;
    }
    let sorted = Mat::from_fn(Phi.nrows(), k, |i, j| Phi[(i, order[j])]);
    *Lambda = order.iter().map(|&j| Lambda[j]).collect();
    *Phi = sorted;
}

/// Applies [`SIGN_RULE`] to every column.
pub(crate) fn apply_sign_rule(mut Phi: MatMut<'_, f64>) {
    for j in 0..Phi.ncols() {
        let c = Phi.rb_mut().col_mut(j).try_as_col_major_mut().expect("contiguous column").as_slice_mut();
        let max = c.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        if let Some(&first) = c.iter().find(|x| x.abs() >= 0.5 * max) {
            if first < 0.0 {
                for x in c.iter_mut() {
                    *x = -*x;
                }
            }
        }
    }
}

/// The 1-norm (max absolute column sum) of a sparse matrix.
fn norm_1(M: SparseColMatRef<'_, usize, f64>) -> f64 {
    (0..M.ncols()).map(|j| M.val_of_col(j).iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max)
}

/// Accuracy measured on the result, per pair, so that refined pairs can be re-measured alone.
struct Accuracy {
    /// The scaled residual of each pair (0 for the null modes).
    residuals: Vec<f64>,
    /// The normwise backward error of each pair.
    backward: Vec<f64>,
    /// `Φᵀ A Φ` (k × k).
    gram: Mat<f64>,
}

impl Accuracy {
    fn max_residual(&self) -> f64 {
        self.residuals.iter().fold(0.0, |m: f64, &r| m.max(r))
    }

    fn max_backward_error(&self) -> f64 {
        self.backward.iter().fold(0.0, |m: f64, &r| m.max(r))
    }

    fn orthogonality_error(&self) -> f64 {
        let k = self.gram.nrows();
        let mut orth = 0.0_f64;
        for j in 0..k {
            for i in 0..k {
                let e = self.gram[(i, j)] - if i == j { 1.0 } else { 0.0 };
                orth = orth.max(e.abs());
            }
        }
        orth
    }
}

/// Residuals and A-orthogonality of all computed pairs (see [`EigsInfo`]).
fn accuracy(
    W: SparseColMatRef<'_, usize, f64>,
    mass: &MassOp<'_>,
    Lambda: &[f64],
    Phi: MatRef<'_, f64>,
    par: Par,
) -> Accuracy {
    let k = Phi.ncols();
    let mut acc = Accuracy { residuals: vec![0.0; k], backward: vec![0.0; k], gram: Mat::zeros(k, k) };
    let all: Vec<usize> = (0..k).collect();
    remeasure(W, mass, Lambda, Phi, &all, par, &mut acc);
    acc
}

/// Re-measures the pairs `cols` of `acc` (their residuals, and their rows and columns of the
/// Gram matrix).
fn remeasure(
    W: SparseColMatRef<'_, usize, f64>,
    mass: &MassOp<'_>,
    Lambda: &[f64],
    Phi: MatRef<'_, f64>,
    cols: &[usize],
    par: Par,
    acc: &mut Accuracy,
) {
    let n = Phi.nrows();
    let w_norm = norm_1(W);
    let a_norm = match mass {
        MassOp::Diag(d) => d.iter().fold(0.0, |m: f64, x| m.max(x.abs())),
        MassOp::Sparse(A) => norm_1(*A),
    };
    let lambda_max = Lambda.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    // Column chunks keep the extra memory at n × CHUNK.
    const CHUNK: usize = 16;
    let width = CHUNK.min(cols.len());
    let (mut P, mut WP, mut AP) =
        (Mat::<f64>::zeros(n, width), Mat::<f64>::zeros(n, width), Mat::<f64>::zeros(n, width));
    let mut G = Mat::<f64>::zeros(Phi.ncols(), width);
    for chunk in cols.chunks(CHUNK) {
        let c = chunk.len();
        for (jj, &j) in chunk.iter().enumerate() {
            P.col_mut(jj).copy_from(Phi.col(j));
        }
        let p = P.as_ref().subcols(0, c);
        let mut wp = WP.as_mut().subcols_mut(0, c);
        let mut ap = AP.as_mut().subcols_mut(0, c);
        sparse_dense_matmul(wp.rb_mut(), Accum::Replace, W, p, 1.0, par);
        mass.apply(p, ap.rb_mut(), par);
        // The Gram matrix is symmetric: when every pair is measured in ascending order (as
        // `accuracy` does), the rows up to the chunk's last pair fill the upper triangle and
        // their transposes the lower one. A subset needs its whole rows and columns.
        let all = cols.len() == Phi.ncols() && cols.iter().enumerate().all(|(i, &j)| i == j);
        let rows = if all { chunk[c - 1] + 1 } else { Phi.ncols() };
        let mut g = G.as_mut().submatrix_mut(0, 0, rows, c);
        lanczos::gemm_tn(g.rb_mut(), Phi.subcols(0, rows), ap.rb(), par.degree().max(1));
        for (jj, &j) in chunk.iter().enumerate() {
            for i in 0..rows {
                acc.gram[(i, j)] = G[(i, jj)];
                acc.gram[(j, i)] = G[(i, jj)];
            }
            let l = Lambda[j];
            let (w, a) = (lanczos::col(wp.rb(), jj), lanczos::col(ap.rb(), jj));
            let (mut r2, mut w2, mut a2, mut p2) = (0.0, 0.0, 0.0, 0.0);
            for ((&w, &a), &p) in w.iter().zip(a).zip(lanczos::col(P.as_ref(), jj)) {
                r2 += (w - l * a) * (w - l * a);
                w2 += w * w;
                a2 += a * a;
                p2 += p * p;
            }
            let r = r2.sqrt();
            let backward = (w_norm + l.abs() * a_norm) * p2.sqrt();
            acc.backward[j] = if backward > 0.0 { r / backward } else { 0.0 };
            // The relative residual is meaningless for the null modes (0 / 0): skip them.
            acc.residuals[j] =
                if l.abs() > NULL_MODE * lambda_max { r / (w2.sqrt() + l.abs() * a2.sqrt()) } else { 0.0 };
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use opsurf_fem_operators::{MassKind, mass, stiffness};
    use opsurf_mesh_io::generate::icosphere;

    /// `Φᵀ A Φ` and the residuals computed directly, on columns that are neither eigenvectors
    /// nor A-orthonormal (so that every Gram entry matters), with more columns than one chunk.
    #[test]
    fn accuracy_matches_a_direct_computation_in_full_and_for_a_subset() {
        let m = icosphere(2);
        let (W, A) = (stiffness(&m), mass(&m, MassKind::Galerkin));
        let n = m.n_vertices();
        let k = 37;
        let mut Phi =
            Mat::from_fn(n, k, |i, j| (((i * 7 + j * 13) % 29) as f64 / 29.0 - 0.4) * (1.0 + j as f64));
        let Lambda: Vec<f64> = (0..k).map(|j| 0.5 * j as f64).collect();
        let mass_op = MassOp::Sparse(A.as_ref());
        let direct = |Phi: &Mat<f64>| {
            let AP = A.as_ref() * Phi.as_ref();
            let WP = W.as_ref() * Phi.as_ref();
            let gram = Phi.transpose() * &AP;
            let res: Vec<f64> = (0..k)
                .map(|j| {
                    let r: f64 = (0..n).map(|i| (WP[(i, j)] - Lambda[j] * AP[(i, j)]).powi(2)).sum();
                    let w: f64 = (0..n).map(|i| WP[(i, j)].powi(2)).sum();
                    let a: f64 = (0..n).map(|i| AP[(i, j)].powi(2)).sum();
                    if j == 0 { 0.0 } else { r.sqrt() / (w.sqrt() + Lambda[j] * a.sqrt()) }
                })
                .collect();
            (gram, res)
        };
        let check = |acc: &Accuracy, Phi: &Mat<f64>| {
            let (gram, res) = direct(Phi);
            let scale = gram.norm_max();
            for j in 0..k {
                for i in 0..k {
                    assert!((acc.gram[(i, j)] - gram[(i, j)]).abs() <= 1e-12 * scale, "gram ({i}, {j})");
                }
                assert!((acc.residuals[j] - res[j]).abs() <= 1e-12 * res[j].max(1e-300), "residual {j}");
            }
        };
        let mut acc = accuracy(W.as_ref(), &mass_op, &Lambda, Phi.as_ref(), Par::Seq);
        check(&acc, &Phi);
        // Change a few columns, re-measure only them: every entry must again be current.
        let J = [3usize, 20, 21];
        for &j in &J {
            for i in 0..n {
                Phi[(i, j)] += 0.01 * ((i % 5) as f64 - 2.0);
            }
        }
        remeasure(W.as_ref(), &mass_op, &Lambda, Phi.as_ref(), &J, Par::Seq, &mut acc);
        check(&acc, &Phi);
    }
}
