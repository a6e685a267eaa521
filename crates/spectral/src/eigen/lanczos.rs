//! Shift-invert block Lanczos with full A-reorthogonalisation and thick restart.
//!
//! The operator is `OP = (W − σA)⁻¹ A`, self-adjoint in the A-inner product `⟨x, y⟩_A = xᵀ A y`,
//! with eigenvalues `θ = 1/(λ − σ) > 0`; the k smallest λ are the k largest θ.
//!
//! One step extends the A-orthonormal basis `V = [V_0 … V_j]` (blocks of b columns) by
//! `OP V_j`, orthogonalised first locally against `V_{j−1}, V_j` (the three-term recurrence; after
//! a restart, against everything), then against all of `V` by block classical Gram–Schmidt (two
//! GEMMs), repeated when that pass cancels a large part of a column (DGKS test), and
//! A-orthonormalised inside the block by Cholesky QR twice (modified Gram–Schmidt when the
//! block is ill-conditioned or breaks down). The Gram–Schmidt coefficients fill the projected matrix `T = Vᵀ A OP V`
//! (block tridiagonal, or arrow-shaped right after a restart). When `V` reaches its maximal
//! width, Rayleigh–Ritz on `T` (all blocks but the last) gives Ritz pairs `(θ_i, V s_i)`;
//! the residual of each is `‖R s_i‖`, `R` being the coupling of the last block, and a pair has
//! converged when `‖R s_i‖ ≤ tol · θ_i` (ARPACK's relative test). Unless the k wanted pairs
//! have all converged, the basis is compressed in place to the `p` best Ritz vectors followed
//! by the last block (thick restart, Wu & Simon 2000), so memory stays `n × basis_size`.

// Index loops mirror the formulas; negated comparisons are deliberate (NaN counts as failure).
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use faer::linalg::matmul::matmul;
use faer::reborrow::{IntoConst, Reborrow, ReborrowMut};
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use std::time::Instant;

use super::MassOp;
use super::rng::SplitMix64;
use super::shift_invert::ShiftInvert;
use crate::basis::{EigsOptions, Progress, Timings};
use crate::{Error, Result};

/// Breakdown threshold: a new direction whose A-norm fell below this fraction of its norm
/// before orthogonalisation is treated as exactly dependent and replaced by a random one.
const BREAKDOWN: f64 = 1e-12;

/// A full reorthogonalisation pass is repeated when it reduced a column's A-norm below this
/// fraction (1/√2, the classical choice).
const DGKS: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// The converged part of a Lanczos run.
pub(crate) struct LanczosResult {
    /// The k largest Ritz values θ, descending.
    pub(crate) theta: Vec<f64>,
    /// Their Ritz vectors, n × k, A-orthonormal.
    pub(crate) X: Mat<f64>,
    pub(crate) iterations: usize,
    pub(crate) restarts: usize,
    pub(crate) solves: usize,
    /// Second full reorthogonalisation passes that were needed.
    pub(crate) extra_passes: usize,
}

/// Block size and basis size actually used for `(n, k)` and a W graph of `components`
/// connected components (see [`EigsOptions::block_size`]), or `None` when the Krylov path does
/// not fit (`k + 2b > n`).
pub(crate) fn sizes(n: usize, k: usize, components: usize, options: &EigsOptions) -> Option<(usize, usize)> {
    let b = match options.block_size {
        Some(b) => b.max(1),
        None => {
            let base = if k <= 128 && n < 40_000 { 4 } else { 8 };
            base.max(components.min(k))
        }
    };
    let m = options.basis_size.unwrap_or((5 * k).div_ceil(2).max(k + 4 * b)).min(n);
    (m >= k + 2 * b).then_some((b, m))
}

pub(crate) fn col(M: MatRef<'_, f64>, j: usize) -> &[f64] {
    M.col(j).try_as_col_major().expect("columns of a faer Mat are contiguous").as_slice()
}

pub(crate) fn col_mut(M: MatMut<'_, f64>, j: usize) -> &mut [f64] {
    M.col_mut(j).try_as_col_major_mut().expect("columns of a faer Mat are contiguous").as_slice_mut()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Four partial sums in a fixed order: deterministic and vectorisable.
    let mut s = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            s[l] += x[l] * y[l];
        }
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for (x, y) in ra.iter().zip(rb) {
        t += x * y;
    }
    t
}

fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += alpha * x;
    }
}

/// Runs the block Lanczos on `OP = K⁻¹ A` and returns the k largest Ritz pairs.
pub(crate) fn block_lanczos(
    op: &mut ShiftInvert,
    mass: &MassOp<'_>,
    n: usize,
    k: usize,
    components: usize,
    options: &EigsOptions,
    timings: &mut Timings,
) -> Result<LanczosResult> {
    let (b, m_max) = sizes(n, k, components, options).ok_or(Error::NoSuitableMethod { k, n })?;
    let par = options.par;
    let threads = par.degree().max(1);
    let mut rng = SplitMix64::new(options.seed);

    let mut V = Mat::<f64>::zeros(n, m_max);
    let mut Wb = Mat::<f64>::zeros(n, b); // the new block OP V_j
    let mut AW = Mat::<f64>::zeros(n, b); // A times a block
    let mut H = Mat::<f64>::zeros(m_max, b); // Gram–Schmidt coefficients
    let mut H2 = Mat::<f64>::zeros(m_max, b);
    let mut T = Mat::<f64>::zeros(m_max, m_max);
    let mut R = Mat::<f64>::zeros(b, b);
    let mut qr = QrWork::new(n, b);
    let mut aw_col = vec![0.0; n];
    let mut pre_norm = vec![0.0; b];
    let mut norm_before = vec![0.0; b];
    // The first step (and the first after each restart) orthogonalises locally against all.
    let mut local_all = true;
    let mut extra_passes = 0usize;

    // Starting block: deterministic pseudo-random, A-orthonormalised.
    for j in 0..b {
        rng.fill(col_mut(Wb.as_mut(), j));
        pre_norm[j] = f64::INFINITY; // a random block has no meaningful "before" norm
    }
    {
        let t0 = Instant::now();
        let (basis, mut rest) = V.as_mut().split_at_col_mut(0);
        block_qr(
            Wb.as_ref(),
            rest.rb_mut().subcols_mut(0, b),
            basis.rb(),
            &[],
            mass,
            &mut rng,
            R.as_mut(),
            &mut qr,
            &mut aw_col,
            par,
        )?;
        timings.orthogonalization += t0.elapsed().as_secs_f64();
    }

    let mut cur = b; // columns of V in use
    let (mut iterations, mut restarts, mut solves) = (0usize, 0usize, 0usize);
    // Rayleigh–Ritz checks before the basis is full, so that an easy problem stops early:
    // from 1.5 k columns on, every k/4 new columns or more ([`check_spacing`]).
    let first_check = (k + k / 2 + b).min(m_max - b);
    let check_every = (k / (4 * b)).max(1);
    let mut since_check = 0usize;
    loop {
        // Expansion.
        while cur + b <= m_max {
            let t0 = Instant::now();
            mass.apply(V.as_ref().subcols(cur - b, b), Wb.as_mut(), Par::Seq);
            op.solve_in_place(Wb.as_mut());
            solves += b;
            let t1 = Instant::now();
            timings.solves += (t1 - t0).as_secs_f64();

            let (basis, mut rest) = V.as_mut().split_at_col_mut(cur);
            let basis = basis.rb();
            // First pass, local: in exact arithmetic OP V_j lies in the span of the previous,
            // current and next blocks (and, right after a restart, of all kept Ritz vectors).
            let ls = if local_all { 0 } else { cur - 2 * b };
            local_all = false;
            mass.apply(Wb.as_ref(), AW.as_mut(), Par::Seq);
            for j in 0..b {
                pre_norm[j] = dot(col(Wb.as_ref(), j), col(AW.as_ref(), j)).max(0.0).sqrt();
            }
            H.fill(0.0);
            {
                let local = basis.subcols(ls, cur - ls);
                let mut Hl = H.as_mut().subrows_mut(ls, cur - ls);
                gemm_tn(Hl.rb_mut(), local, AW.as_ref(), threads);
                gemm_sub(Wb.as_mut(), local, Hl.rb(), threads);
            }
            // Full reorthogonalisation against the whole basis, repeated once more when it
            // still cancelled a large part of a column (Daniel–Gragg–Kaufman–Stewart test).
            mass.apply(Wb.as_ref(), AW.as_mut(), Par::Seq);
            for pass in 0..2 {
                for j in 0..b {
                    norm_before[j] = dot(col(Wb.as_ref(), j), col(AW.as_ref(), j)).max(0.0).sqrt();
                }
                let mut H2c = H2.as_mut().subrows_mut(0, cur);
                gemm_tn(H2c.rb_mut(), basis, AW.as_ref(), threads);
                gemm_sub(Wb.as_mut(), basis, H2.as_ref().subrows(0, cur), threads);
                for j in 0..b {
                    for i in 0..cur {
                        H[(i, j)] += H2[(i, j)];
                    }
                }
                if pass == 1 {
                    break;
                }
                mass.apply(Wb.as_ref(), AW.as_mut(), Par::Seq);
                let again = (0..b).any(|j| {
                    let after = dot(col(Wb.as_ref(), j), col(AW.as_ref(), j)).max(0.0).sqrt();
                    after < DGKS * norm_before[j]
                });
                if !again {
                    break;
                }
                extra_passes += 1;
            }
            for j in 0..b {
                for i in 0..cur {
                    let h = H[(i, j)];
                    T[(i, cur - b + j)] = h;
                    T[(cur - b + j, i)] = h;
                }
            }
            // The diagonal block of T is symmetric in exact arithmetic: symmetrise it.
            for j in 0..b {
                for i in 0..j {
                    let (p, q) = (cur - b + i, cur - b + j);
                    let s = 0.5 * (T[(p, q)] + T[(q, p)]);
                    T[(p, q)] = s;
                    T[(q, p)] = s;
                }
            }
            block_qr(
                Wb.as_ref(),
                rest.rb_mut().subcols_mut(0, b),
                basis,
                &pre_norm,
                mass,
                &mut rng,
                R.as_mut(),
                &mut qr,
                &mut aw_col,
                par,
            )?;
            for j in 0..b {
                for i in 0..b {
                    T[(cur + i, cur - b + j)] = R[(i, j)];
                    T[(cur - b + j, cur + i)] = R[(i, j)];
                }
            }
            cur += b;
            iterations += 1;
            since_check += 1;
            timings.orthogonalization += t1.elapsed().as_secs_f64();
            if cur - b >= first_check
                && since_check >= check_spacing(check_every, n, cur, b)
                && cur + b <= m_max
            {
                break;
            }
        }
        since_check = 0;

        // Rayleigh–Ritz on the first m columns; the last block is the residual direction.
        let t0 = Instant::now();
        let m = cur - b;
        let Tm = T.as_ref().submatrix(0, 0, m, m).to_owned();
        let evd = Tm.self_adjoint_eigen(Side::Lower).map_err(|_| Error::DenseEigen { n: m })?;
        // Descending order: θ_0 ≥ θ_1 ≥ …
        let theta: Vec<f64> = (0..m).rev().map(|i| evd.S().column_vector()[i]).collect();
        let mut S = Mat::<f64>::zeros(m, m);
        for (jj, j) in (0..m).rev().enumerate() {
            S.col_mut(jj).copy_from(evd.U().col(j));
        }
        let Rlast = T.as_ref().submatrix(m, 0, b, m);
        let mut RS = Mat::<f64>::zeros(b, m);
        matmul(RS.as_mut(), Accum::Replace, Rlast, S.as_ref(), 1.0, Par::Seq);
        let residual: Vec<f64> =
            (0..m).map(|j| col(RS.as_ref(), j).iter().map(|x| x * x).sum::<f64>().sqrt()).collect();
        let converged = (0..k).filter(|&i| residual[i] <= options.tol * theta[i].abs()).count();
        if let Some(cb) = &options.progress {
            cb(&Progress { restarts, converged, wanted: k, solves });
        }
        if converged == k {
            // Ritz vectors computed in place in V's storage (no second n × k buffer).
            compress(V.as_mut(), m, S.as_ref().subcols(0, k), threads);
            V.truncate(n, k);
            timings.rayleigh_ritz += t0.elapsed().as_secs_f64();
            return Ok(LanczosResult {
                theta: theta[..k].to_vec(),
                X: V,
                iterations,
                restarts,
                solves,
                extra_passes,
            });
        }
        if cur + b <= m_max {
            // An early check: keep expanding.
            timings.rayleigh_ritz += t0.elapsed().as_secs_f64();
            continue;
        }
        if restarts >= options.max_restarts {
            return Err(Error::NotConverged { k, converged, restarts, solves });
        }
        // Thick restart: keep p Ritz vectors, then the last block.
        let p = (k + (m - k) / 2).clamp(k, m - b);
        compress(V.as_mut(), m, S.as_ref().subcols(0, p), threads);
        for j in 0..b {
            let (head, tail) = V.as_mut().split_at_col_mut(m);
            let mut head = head;
            col_mut(head.rb_mut(), p + j).copy_from_slice(col(tail.rb(), j));
        }
        T.fill(0.0);
        for i in 0..p {
            T[(i, i)] = theta[i];
            for r in 0..b {
                T[(p + r, i)] = RS[(r, i)];
                T[(i, p + r)] = RS[(r, i)];
            }
        }
        cur = p + b;
        restarts += 1;
        local_all = true;
        timings.rayleigh_ritz += t0.elapsed().as_secs_f64();
    }
}

/// Steps between two early Rayleigh–Ritz checks at `cur` columns: `every` (k/4 new columns),
/// or more when a check is expensive next to a step. A check is a dense eigendecomposition of
/// the m × m projected matrix (m ≈ cur, ∝ m³), a step chiefly the reorthogonalisation of b
/// columns against cur (∝ n · cur · b), so a check costs about `RR_STEP_RATIO · cur² / (n · b)`
/// steps; the checks are spaced by at least that. Only sizes enter: deterministic. At k = 100
/// (cur ≈ 200, b = 8) this is 8 steps on a 5k mesh and below the fixed 3 from 50k vertices on.
fn check_spacing(every: usize, n: usize, cur: usize, b: usize) -> usize {
    let steps = RR_STEP_RATIO * (cur * cur) as f64 / (n * b) as f64;
    every.max(steps.ceil() as usize)
}

/// A check's cost in units of one step's `n · cur · b` at `cur³`, with a factor 2 of margin:
/// measured 8.9 ms per check against 2.1 ms per step on a 5k mesh at m ≈ 200, b = 8.
const RR_STEP_RATIO: f64 = 8.0;

/// Row chunks per thread of the parallel GEMMs: more chunks than threads, so that a thread
/// descheduled by a busy machine delays only a small task while the others take the rest
/// (rayon's work stealing). The chunks depend only on the thread count: deterministic.
const CHUNKS_PER_THREAD: usize = 4;

/// Rows of the sub-chunks summed by [`gemm_tn`] (a chunk of V and X that stays in cache:
/// measured 1.5× faster than one product over all rows for b = 8).
const TN_ROWS: usize = 256;

/// Multiply-adds below which a skinny product runs on one thread: the spawns and the partial
/// sums cost more than they save, and the basis is read from the shared cache either way.
/// Measured on a 5k mesh at k = 100 (b = 4, full passes of at most 5000 · 250 · 4 = 5e6):
/// the orthogonalisation took 0.065–0.076 s on 2 threads against 0.051–0.057 s on 1. The
/// passes of a 50k solve (1e7–1e8) stay parallel.
const PAR_MIN_WORK: usize = 1 << 23;

/// The contiguous row ranges `(first_row, rows)` of `n` rows for `threads` threads, for a
/// product of `work_per_row` multiply-adds per row (one range when that is too little work).
fn row_ranges(n: usize, threads: usize, work_per_row: usize) -> Vec<(usize, usize)> {
    let small = n < 1024 * threads || n.saturating_mul(work_per_row) < PAR_MIN_WORK;
    let parts = if threads <= 1 || small { 1 } else { CHUNKS_PER_THREAD * threads };
    let chunk = n.div_ceil(parts).max(1);
    (0..n).step_by(chunk).map(|r0| (r0, chunk.min(n - r0))).collect()
}

/// Runs `f(first_row, rows)` on the row chunks of [`row_ranges`], concurrently when
/// `threads > 1` (each chunk's work is sequential, so the result does not depend on timing).
fn for_row_chunks<F>(M: MatMut<'_, f64>, threads: usize, work_per_row: usize, f: F)
where
    F: Fn(usize, MatMut<'_, f64>) + Sync,
{
    let ranges = row_ranges(M.nrows(), threads, work_per_row);
    if ranges.len() <= 1 {
        f(0, M);
        return;
    }
    let mut parts = Vec::with_capacity(ranges.len());
    let mut rest = M;
    for &(r0, rows) in &ranges {
        let (head, tail) = rest.split_at_row_mut(rows);
        parts.push((r0, head));
        rest = tail;
    }
    let f = &f;
    rayon::scope(|s| {
        for (r0, part) in parts {
            s.spawn(move |_| f(r0, part));
        }
    });
}

/// `out = Σ_chunks V_cᵀ X_c` over consecutive row sub-chunks of [`TN_ROWS`] rows, in order.
///
/// A kernel of this crate rather than a general GEMM: V is wide (up to the basis size) and X
/// narrow (one block), so the product is bound by reading V, which this kernel does exactly
/// once, in place (no packing), with 4 × 2 dot products per pass over a chunk of rows held in
/// the L1 cache. AVX2/FMA when detected at run time (pulp), plain arithmetic otherwise.
fn gemm_tn_seq(mut out: MatMut<'_, f64>, V: MatRef<'_, f64>, X: MatRef<'_, f64>) {
    out.fill(0.0);
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        pulp::Simd::vectorize(simd, TnOp(simd, out, V, X));
        return;
    }
    let (c, b) = (V.ncols(), X.ncols());
    let mut r0 = 0;
    while r0 < V.nrows() {
        let rows = TN_ROWS.min(V.nrows() - r0);
        for q in 0..b {
            for j in 0..c {
                out[(j, q)] += dot(&col(V, j)[r0..r0 + rows], &col(X, q)[r0..r0 + rows]);
            }
        }
        r0 += rows;
    }
}

/// The kernels run by `pulp::Simd::vectorize` with AVX2/FMA enabled: `with_simd` is
/// `#[inline(always)]` and calls an `#[inline(always)]` kernel, so the kernel is compiled
/// inside the function that carries the target features (a closure would not be inlined).
#[cfg(target_arch = "x86_64")]
struct TnOp<'a>(pulp::x86::V3, MatMut<'a, f64>, MatRef<'a, f64>, MatRef<'a, f64>);

#[cfg(target_arch = "x86_64")]
impl pulp::WithSimd for TnOp<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        tn_v3(self.0, self.1, self.2, self.3);
    }
}

/// See [`TnOp`].
#[cfg(target_arch = "x86_64")]
struct SubOp<'a>(pulp::x86::V3, MatMut<'a, f64>, MatRef<'a, f64>, MatRef<'a, f64>);

#[cfg(target_arch = "x86_64")]
impl pulp::WithSimd for SubOp<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        sub_v3(self.0, self.1, self.2, self.3);
    }
}

/// Four consecutive values as one vector.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn ld(s: &[f64], i: usize) -> pulp::f64x4 {
    let a: &[f64; 4] = s[i..i + 4].try_into().expect("4 values");
    pulp::f64x4(a[0], a[1], a[2], a[3])
}

/// The AVX2 body of [`gemm_tn_seq`] (`out` zeroed on entry).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn tn_v3(simd: pulp::x86::V3, mut out: MatMut<'_, f64>, V: MatRef<'_, f64>, X: MatRef<'_, f64>) {
    let (n, c, b) = (V.nrows(), V.ncols(), X.ncols());
    let mut r0 = 0;
    while r0 < n {
        let rows = TN_ROWS.min(n - r0);
        let split = rows - rows % 4;
        for j0 in (0..c).step_by(4) {
            let vc: [&[f64]; 4] = std::array::from_fn(|jj| &col(V, (j0 + jj).min(c - 1))[r0..r0 + rows]);
            for q0 in (0..b).step_by(2) {
                let xc: [&[f64]; 2] = std::array::from_fn(|qq| &col(X, (q0 + qq).min(b - 1))[r0..r0 + rows]);
                let mut acc = [simd.splat_f64x4(0.0); 8];
                let mut i = 0;
                while i < split {
                    let x0 = ld(xc[0], i);
                    let x1 = ld(xc[1], i);
                    for jj in 0..4 {
                        let v = ld(vc[jj], i);
                        acc[2 * jj] = simd.mul_add_f64x4(v, x0, acc[2 * jj]);
                        acc[2 * jj + 1] = simd.mul_add_f64x4(v, x1, acc[2 * jj + 1]);
                    }
                    i += 4;
                }
                for jj in 0..(c - j0).min(4) {
                    for qq in 0..(b - q0).min(2) {
                        let a = acc[2 * jj + qq];
                        let mut t = (a.0 + a.1) + (a.2 + a.3);
                        for r in split..rows {
                            t = vc[jj][r].mul_add(xc[qq][r], t);
                        }
                        out[(j0 + jj, q0 + qq)] += t;
                    }
                }
            }
        }
        r0 += rows;
    }
}

/// `W −= V H` on one row chunk (V n × c, H c × b, W n × b), reading V once: 8 rows × 4
/// columns of W stay in registers while the c columns of V stream past (AVX2/FMA when
/// detected at run time, faer's GEMM otherwise).
fn sub_seq(W: MatMut<'_, f64>, V: MatRef<'_, f64>, H: MatRef<'_, f64>) {
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        pulp::Simd::vectorize(simd, SubOp(simd, W, V, H));
        return;
    }
    let mut W = W;
    matmul(W.rb_mut(), Accum::Add, V, H, -1.0, Par::Seq);
}

/// The AVX2 body of [`sub_seq`]: by chunks of [`TN_ROWS`] rows (the chunk of W stays in L1),
/// four columns of V at a time streamed contiguously, each W entry updated by four fused
/// multiply–adds per load and store.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn sub_v3(simd: pulp::x86::V3, mut W: MatMut<'_, f64>, V: MatRef<'_, f64>, H: MatRef<'_, f64>) {
    let (n, c, b) = (V.nrows(), V.ncols(), H.ncols());
    let mut r0 = 0;
    while r0 < n {
        let rows = TN_ROWS.min(n - r0);
        let split = rows - rows % 4;
        for j0 in (0..c).step_by(4) {
            let jw = (c - j0).min(4);
            let vc: [&[f64]; 4] = std::array::from_fn(|jj| &col(V, (j0 + jj).min(c - 1))[r0..r0 + rows]);
            for q in 0..b {
                let hs: [f64; 4] = std::array::from_fn(|jj| if jj < jw { -H[(j0 + jj, q)] } else { 0.0 });
                let h: [pulp::f64x4; 4] = std::array::from_fn(|jj| simd.splat_f64x4(hs[jj]));
                let w = &mut col_mut(W.rb_mut(), q)[r0..r0 + rows];
                let mut i = 0;
                while i < split {
                    let mut acc = ld(w, i);
                    for jj in 0..4 {
                        acc = simd.mul_add_f64x4(ld(vc[jj], i), h[jj], acc);
                    }
                    w[i..i + 4].copy_from_slice(&[acc.0, acc.1, acc.2, acc.3]);
                    i += 4;
                }
                for r in split..rows {
                    let mut t = w[r];
                    for jj in 0..4 {
                        t = vc[jj][r].mul_add(hs[jj], t);
                    }
                    w[r] = t;
                }
            }
        }
        r0 += rows;
    }
}

/// `out = Vᵀ X` (V n × c, X n × b): partial products over the row chunks of [`row_ranges`],
/// summed in chunk order (deterministic for a given thread count).
pub(crate) fn gemm_tn(mut out: MatMut<'_, f64>, V: MatRef<'_, f64>, X: MatRef<'_, f64>, threads: usize) {
    let ranges = row_ranges(V.nrows(), threads, V.ncols() * X.ncols());
    if ranges.len() <= 1 {
        gemm_tn_seq(out, V, X);
        return;
    }
    let (c, b) = (V.ncols(), X.ncols());
    let mut partials: Vec<Mat<f64>> = ranges.iter().map(|_| Mat::zeros(c, b)).collect();
    rayon::scope(|s| {
        for (part, &(r0, rows)) in partials.iter_mut().zip(&ranges) {
            s.spawn(move |_| gemm_tn_seq(part.as_mut(), V.subrows(r0, rows), X.subrows(r0, rows)));
        }
    });
    out.copy_from(&partials[0]);
    for p in &partials[1..] {
        for j in 0..b {
            for i in 0..c {
                out[(i, j)] += p[(i, j)];
            }
        }
    }
}

/// `W −= V H`, by row chunks.
pub(crate) fn gemm_sub(W: MatMut<'_, f64>, V: MatRef<'_, f64>, H: MatRef<'_, f64>, threads: usize) {
    let c = V.ncols();
    let work = c * H.ncols();
    for_row_chunks(W, threads, work, |r0, w| {
        let rows = w.nrows();
        sub_seq(w, V.submatrix(r0, 0, rows, c), H);
    });
}

/// `V[:, 0..p] ← V[:, 0..m] · S` in place (S is m × p, p ≤ m), by row blocks.
pub(crate) fn compress(V: MatMut<'_, f64>, m: usize, S: MatRef<'_, f64>, threads: usize) {
    let p = S.ncols();
    for_row_chunks(V, threads, m * p, |_, mut Vc| {
        let n = Vc.nrows();
        let chunk = 2048.min(n).max(1);
        let mut tmp = Mat::<f64>::zeros(chunk, p);
        let mut r0 = 0;
        while r0 < n {
            let rows = chunk.min(n - r0);
            let mut t = tmp.as_mut().subrows_mut(0, rows);
            matmul(t.rb_mut(), Accum::Replace, Vc.rb().submatrix(r0, 0, rows, m), S, 1.0, Par::Seq);
            Vc.rb_mut().submatrix_mut(r0, 0, rows, p).copy_from(t.rb());
            r0 += rows;
        }
    });
}

/// Preallocated buffers of [`block_qr`] (allocated once per solve, not once per step).
struct QrWork {
    /// A times the block (n × b).
    AX: Mat<f64>,
    /// The two Cholesky QR factors and the Gram matrix (b × b).
    R1: Mat<f64>,
    R2: Mat<f64>,
    G: Mat<f64>,
}

impl QrWork {
    fn new(n: usize, b: usize) -> Self {
        Self { AX: Mat::zeros(n, b), R1: Mat::zeros(b, b), R2: Mat::zeros(b, b), G: Mat::zeros(b, b) }
    }
}

/// A-orthonormalises the block `Wb` (already A-orthogonal to `basis`) into `out`, so that
/// `Wb = out · R` with R upper triangular: Cholesky QR twice (two b × b Gram matrices through
/// GEMM) when the block is well conditioned, else modified Gram–Schmidt ([`mgs_qr`]).
#[allow(clippy::too_many_arguments)]
fn block_qr(
    Wb: MatRef<'_, f64>,
    mut out: MatMut<'_, f64>,
    basis: MatRef<'_, f64>,
    pre_norm: &[f64],
    mass: &MassOp<'_>,
    rng: &mut SplitMix64,
    mut R: MatMut<'_, f64>,
    work: &mut QrWork,
    aw: &mut [f64],
    par: Par,
) -> Result<()> {
    out.copy_from(Wb);
    let threads = par.degree().max(1);
    let QrWork { AX, R1, R2, G } = work;
    let ok = cholqr_pass(out.rb_mut(), AX, mass, R1, G, pre_norm, threads)
        && cholqr_pass(out.rb_mut(), AX, mass, R2, G, &[], threads);
    if ok {
        matmul(R.rb_mut(), Accum::Replace, R2.as_ref(), R1.as_ref(), 1.0, Par::Seq);
        return Ok(());
    }
    mgs_qr(Wb, out, basis, pre_norm, mass, rng, R, aw, par)
}

/// One column-equilibrated Cholesky QR pass in the A-inner product: `X ← X R⁻¹` with
/// `Rᵀ R = Xᵀ A X`. Returns false (leaving X partly updated) when a column is numerically
/// dependent or the Gram matrix too ill-conditioned for the pass to be accurate.
pub(crate) fn cholqr_pass(
    mut X: MatMut<'_, f64>,
    AX: &mut Mat<f64>,
    mass: &MassOp<'_>,
    R: &mut Mat<f64>,
    G: &mut Mat<f64>,
    pre_norm: &[f64],
    threads: usize,
) -> bool {
    let b = X.ncols();
    mass.apply(X.rb(), AX.as_mut(), Par::Seq);
    gemm_tn(G.as_mut(), X.rb(), AX.as_ref(), threads);
    let d: Vec<f64> = (0..b).map(|i| G[(i, i)].max(0.0).sqrt()).collect();
    for i in 0..b {
        let reference = pre_norm.get(i).copied().unwrap_or(f64::INFINITY);
        if !(d[i] > 0.0) || (reference.is_finite() && d[i] <= BREAKDOWN * reference) {
            return false;
        }
    }
    // Equilibrated Gram matrix and its Cholesky factor (upper, in R).
    R.fill(0.0);
    for j in 0..b {
        for i in 0..=j {
            let mut s = 0.5 * (G[(i, j)] + G[(j, i)]) / (d[i] * d[j]);
            for l in 0..i {
                s -= R[(l, i)] * R[(l, j)];
            }
            if i == j {
                // Pivot below 1e-10: the pass would lose more than half the digits.
                if !(s > 1e-10) {
                    return false;
                }
                R[(i, i)] = s.sqrt();
            } else {
                R[(i, j)] = s / R[(i, i)];
            }
        }
    }
    // X ← X D⁻¹ R'⁻¹, i.e. solve R'ᵀ (X D⁻¹)ᵀ… column by column of the transposed system.
    for j in 0..b {
        let c = col_mut(X.rb_mut(), j);
        for x in c.iter_mut() {
            *x /= d[j];
        }
    }
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(
        R.as_ref().transpose(),
        X.rb_mut().transpose_mut(),
        Par::Seq,
    );
    // R ← R' D.
    for j in 0..b {
        for i in 0..=j {
            R[(i, j)] *= d[j];
        }
    }
    true
}

/// A-orthonormalises the block `Wb` (already A-orthogonal to `basis`) into `out` by modified
/// Gram–Schmidt with reorthogonalisation, so that `Wb = out · R` (R upper triangular).
/// A column that is numerically dependent (A-norm below `BREAKDOWN · pre_norm`) gets
/// `R_cc = 0` and is replaced by a random direction A-orthogonal to everything before it.
#[allow(clippy::too_many_arguments)]
fn mgs_qr(
    Wb: MatRef<'_, f64>,
    mut out: MatMut<'_, f64>,
    basis: MatRef<'_, f64>,
    pre_norm: &[f64],
    mass: &MassOp<'_>,
    rng: &mut SplitMix64,
    mut R: MatMut<'_, f64>,
    aw: &mut [f64],
    par: Par,
) -> Result<()> {
    let n = Wb.nrows();
    let b = Wb.ncols();
    R.fill(0.0);
    for c in 0..b {
        out.rb_mut().col_mut(c).copy_from(Wb.col(c));
        for _ in 0..2 {
            mass.apply_col(col(out.rb(), c), aw);
            for i in 0..c {
                let h = dot(col(out.rb(), i), aw);
                R[(i, c)] += h;
                let (qi, mut wc) = split_two(out.rb_mut(), i, c);
                axpy(-h, qi, col_mut(wc.rb_mut(), 0));
            }
        }
        mass.apply_col(col(out.rb(), c), aw);
        let nrm = dot(col(out.rb(), c), aw).max(0.0).sqrt();
        let reference = pre_norm.get(c).copied().unwrap_or(f64::INFINITY);
        let dependent = !(nrm > 0.0) || (reference.is_finite() && nrm <= BREAKDOWN * reference);
        if !dependent {
            R[(c, c)] = nrm;
            for x in col_mut(out.rb_mut(), c) {
                *x /= nrm;
            }
            continue;
        }
        // Breakdown: a random direction, A-orthogonal to the basis and the block so far.
        rng.fill(col_mut(out.rb_mut(), c));
        let mut h = Mat::<f64>::zeros(basis.ncols(), 1);
        for _ in 0..2 {
            if basis.ncols() > 0 {
                mass.apply_col(col(out.rb(), c), aw);
                let awm = MatRef::from_column_major_slice(&aw[..], n, 1);
                matmul(h.as_mut(), Accum::Replace, basis.transpose(), awm, 1.0, par);
                matmul(out.rb_mut().subcols_mut(c, 1), Accum::Add, basis, h.as_ref(), -1.0, par);
            }
            mass.apply_col(col(out.rb(), c), aw);
            for i in 0..c {
                let hh = dot(col(out.rb(), i), aw);
                let (qi, mut wc) = split_two(out.rb_mut(), i, c);
                axpy(-hh, qi, col_mut(wc.rb_mut(), 0));
            }
        }
        mass.apply_col(col(out.rb(), c), aw);
        let nrm = dot(col(out.rb(), c), aw).max(0.0).sqrt();
        if !(nrm > 0.0) {
            return Err(Error::NoSuitableMethod { k: basis.ncols() + c, n });
        }
        for x in col_mut(out.rb_mut(), c) {
            *x /= nrm;
        }
    }
    Ok(())
}

/// Column `i` (read) and column `c > i` (write) of the same matrix.
fn split_two(M: MatMut<'_, f64>, i: usize, c: usize) -> (&[f64], MatMut<'_, f64>) {
    debug_assert!(i < c);
    let (left, right) = M.split_at_col_mut(c);
    let qi = left.into_const().col(i).try_as_col_major().expect("contiguous column").as_slice();
    (qi, right.subcols_mut(0, 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random matrix.
    fn filled(n: usize, c: usize, seed: u64) -> Mat<f64> {
        let mut rng = SplitMix64::new(seed);
        let mut M = Mat::<f64>::zeros(n, c);
        for j in 0..c {
            rng.fill(col_mut(M.as_mut(), j));
        }
        M
    }

    #[test]
    fn skinny_kernels_match_faer_gemm_on_every_remainder() {
        // Row counts around the chunk size and the vector widths, odd column counts; the last
        // is large enough for the parallel split (the others run on one thread).
        assert!(row_ranges(20_011, 2, 33 * 13).len() > 1);
        for &(n, c, b) in
            &[(1, 1, 1), (7, 3, 5), (257, 9, 8), (1030, 13, 3), (5000, 21, 16), (20_011, 33, 13)]
        {
            let V = filled(n, c, 1);
            let X = filled(n, b, 2);
            let H = filled(c, b, 3);
            for threads in [1, 2] {
                let mut out = Mat::<f64>::zeros(c, b);
                gemm_tn(out.as_mut(), V.as_ref(), X.as_ref(), threads);
                let mut reference = Mat::<f64>::zeros(c, b);
                matmul(reference.as_mut(), Accum::Replace, V.transpose(), X.as_ref(), 1.0, Par::Seq);
                let err = (&out - &reference).norm_max() / reference.norm_max().max(1e-300);
                assert!(err < 1e-13, "tn n={n} c={c} b={b} t={threads}: {err:e}");

                let mut W = X.clone();
                gemm_sub(W.as_mut(), V.as_ref(), H.as_ref(), threads);
                let mut reference = X.clone();
                matmul(reference.as_mut(), Accum::Add, V.as_ref(), H.as_ref(), -1.0, Par::Seq);
                let err = (&W - &reference).norm_max() / reference.norm_max().max(1e-300);
                assert!(err < 1e-13, "sub n={n} c={c} b={b} t={threads}: {err:e}");
            }
        }
    }
}
