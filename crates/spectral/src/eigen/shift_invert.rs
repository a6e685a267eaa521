//! The shift-invert operator: a sparse Cholesky factor of `K = W − σA` and multi-RHS solves.
//!
//! `K` is assembled once (lower triangle only), analysed once (AMD ordering, supernodal or
//! simplicial structure chosen by faer) and factorised once by faer. The factor is then copied
//! into a compact column-compressed lower triangle `L` (diagonal first in each column, 32-bit
//! row indices, the explicit zeros of supernodal diagonal blocks dropped) and faer's copy is
//! freed.
//!
//! Solves `K X = B` are done by this module on groups of up to [`GROUP`] right-hand sides
//! stored row-major (the values of one unknown contiguous): each entry `l_ij` of the factor
//! is read once per group and applied to a whole row of the group by vector
//! operation, instead of once per right-hand side. Measured on a 52k-vertex mesh this is
//! several times faster per right-hand side than faer's column-major simplicial and supernodal
//! solves on blocks of 8–32 columns. The arithmetic is exactly the forward and backward
//! substitution, in a fixed order: results do not depend on threads.
//!
//! With `Par::Rayon(t)`, `t > 1`, the groups are solved concurrently (one sequential task per
//! group: independent tasks that never wait on each other). A block is never split into
//! groups narrower than [`MIN_PARALLEL_GROUP`] for the sake of threads: narrower groups read
//! the factor more often in total, which made two threads slower than one on a busy machine.
//! On x86-64 with AVX2 and FMA (detected at run time through `pulp`) the substitutions use
//! fused multiply–adds on 256-bit vectors (measured 1.3× faster than the plain loops).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholeskyRaw, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat};
use faer::{MatMut, Par, Side};

use super::MassOp;
use crate::{Error, Result};

/// Right-hand sides per group of the row-major solve (at most).
pub(crate) const GROUP: usize = 16;
/// With several threads, a block is split into groups of at least this many columns so that
/// every thread has work; narrower groups would read the factor more often in total (on the
/// 50k torus with b = 8, two groups of 4 on two threads took 1.6× the time of one group of 8
/// on one thread under load), so a block of 8 stays one group.
const MIN_PARALLEL_GROUP: usize = 8;

/// A factorised `K = W − σA` ready for repeated block solves.
pub(crate) struct ShiftInvert {
    /// `perm[i]`: the original index of the i-th unknown of the factor's ordering.
    perm: Vec<u32>,
    /// Column pointers of `L` (n + 1).
    col_ptr: Vec<usize>,
    /// Row indices of `L`, diagonal first in each column.
    row_idx: Vec<u32>,
    /// Values of `L`.
    val: Vec<f64>,
    threads: usize,
    /// Row-major work buffers, one per concurrent group.
    work: Vec<Vec<f64>>,
}

impl ShiftInvert {
    /// Assembles and factorises `W − σA` (faer chooses simplicial or supernodal).
    pub(crate) fn new(
        W: SparseColMatRef<'_, usize, f64>,
        mass: &MassOp<'_>,
        sigma: f64,
        par: Par,
    ) -> Result<Self> {
        Self::with_threshold(W, mass, sigma, par, SupernodalThreshold::AUTO)
    }

    /// [`ShiftInvert::new`] with faer's simplicial/supernodal choice forced or automatic.
    fn with_threshold(
        W: SparseColMatRef<'_, usize, f64>,
        mass: &MassOp<'_>,
        sigma: f64,
        par: Par,
        threshold: SupernodalThreshold,
    ) -> Result<Self> {
        let n = W.ncols();
        let fail = |reason: String| Error::Factorization { sigma, reason };
        if n > u32::MAX as usize {
            return Err(fail(format!("{n} unknowns exceed the 32-bit indices of the factor")));
        }
        let K = assemble_lower(W, mass, sigma)?;
        let params =
            CholeskySymbolicParams { supernodal_flop_ratio_threshold: threshold, ..Default::default() };
        let symbolic = factorize_symbolic_cholesky(K.symbolic(), Side::Lower, Default::default(), params)
            .map_err(|e| fail(format!("{e:?}")))?;
        let mut values = Vec::new();
        values
            .try_reserve_exact(symbolic.len_val())
            .map_err(|_| fail("out of memory for the factor".into()))?;
        values.resize(symbolic.len_val(), 0.0);
        let scratch = symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default());
        let mut mem = MemBuffer::try_new(scratch).map_err(|_| fail("out of memory".into()))?;
        symbolic
            .factorize_numeric_llt(
                &mut values,
                K.as_ref(),
                Side::Lower,
                Default::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| fail(format!("{e:?} (W − σA is not numerically positive definite)")))?;
        drop(mem);
        drop(K);
        let perm: Vec<u32> = match symbolic.perm() {
            Some(p) => p.arrays().0.iter().map(|&i| i as u32).collect(),
            None => (0..n as u32).collect(),
        };
        let (col_ptr, row_idx, val) = match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let (cp, ri) = (s.col_ptr(), s.row_idx());
                let mut row_idx = Vec::with_capacity(ri.len());
                for j in 0..n {
                    let rows = &ri[cp[j]..cp[j + 1]];
                    if rows.first() != Some(&j) {
                        return Err(fail(format!("column {j} of the factor does not start on the diagonal")));
                    }
                    row_idx.extend(rows.iter().map(|&i| i as u32));
                }
                (cp.to_vec(), row_idx, values)
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                let (begin, end) = (s.supernode_begin(), s.supernode_end());
                let mut nnz = 0;
                for sn in 0..s.n_supernodes() {
                    let (c, p) = (end[sn] - begin[sn], s.supernode(sn).pattern().len());
                    nnz += c * (c + 1) / 2 + c * p;
                }
                let mut col_ptr = Vec::with_capacity(n + 1);
                let mut row_idx = Vec::with_capacity(nnz);
                let mut val = Vec::with_capacity(nnz);
                col_ptr.push(0);
                let vptr = s.col_ptr_for_val();
                for sn in 0..s.n_supernodes() {
                    let (start, ncols) = (begin[sn], end[sn] - begin[sn]);
                    let pattern = s.supernode(sn).pattern();
                    let nrows = ncols + pattern.len();
                    let block = &values[vptr[sn]..vptr[sn + 1]];
                    for jj in 0..ncols {
                        let colv = &block[jj * nrows..(jj + 1) * nrows];
                        for (ii, &x) in colv.iter().enumerate().take(ncols).skip(jj) {
                            row_idx.push((start + ii) as u32);
                            val.push(x);
                        }
                        for (pi, &r) in pattern.iter().enumerate() {
                            row_idx.push(r as u32);
                            val.push(colv[ncols + pi]);
                        }
                        col_ptr.push(row_idx.len());
                    }
                }
                drop(values);
                (col_ptr, row_idx, val)
            }
        };
        Ok(Self { perm, col_ptr, row_idx, val, threads: par.degree().max(1), work: Vec::new() })
    }

    /// Number of stored entries of the Cholesky factor.
    pub(crate) fn factor_nnz(&self) -> usize {
        self.val.len()
    }

    /// Solves `K X = B` in place (`rhs` holds B on entry, X on exit).
    ///
    /// The columns are split into groups of at most [`GROUP`] right-hand sides (see
    /// [`group_widths`]); with several threads the groups are solved concurrently, one
    /// sequential task per group.
    pub(crate) fn solve_in_place(&mut self, rhs: MatMut<'_, f64>) {
        let r = rhs.ncols();
        if r == 0 {
            return;
        }
        let widths = group_widths(r, self.threads);
        let n = self.perm.len();
        if self.work.len() < widths.len() {
            self.work.resize_with(widths.len(), Vec::new);
        }
        let mut parts = Vec::with_capacity(widths.len());
        let mut rest = rhs;
        for &w in &widths {
            let (head, tail) = rest.split_at_col_mut(w);
            parts.push(head);
            rest = tail;
        }
        let factor =
            Factor { perm: &self.perm, col_ptr: &self.col_ptr, row_idx: &self.row_idx, val: &self.val };
        let run = |part: MatMut<'_, f64>, buf: &mut Vec<f64>| {
            let c = part.ncols();
            if c > GROUP / 2 {
                buf.resize(n * GROUP, 0.0);
                solve_group::<GROUP>(part, buf, factor);
            } else if c > GROUP / 4 {
                buf.resize(n * (GROUP / 2), 0.0);
                solve_group::<{ GROUP / 2 }>(part, buf, factor);
            } else {
                buf.resize(n * (GROUP / 4), 0.0);
                solve_group::<{ GROUP / 4 }>(part, buf, factor);
            }
        };
        if self.threads <= 1 || parts.len() == 1 {
            for (part, buf) in parts.into_iter().zip(self.work.iter_mut()) {
                run(part, buf);
            }
            return;
        }
        let run = &run;
        rayon::scope(|s| {
            for (part, buf) in parts.into_iter().zip(self.work.iter_mut()) {
                s.spawn(move |_| run(part, buf));
            }
        });
    }
}

/// Column widths of the groups a block of `r` right-hand sides is solved in.
///
/// One thread: groups of [`GROUP`] columns (the last one narrower). Several threads: at least
/// as many groups as threads when that keeps groups at [`MIN_PARALLEL_GROUP`] columns or more,
/// with widths as even as possible (so that no thread waits long on another).
pub(crate) fn group_widths(r: usize, threads: usize) -> Vec<usize> {
    let mut groups = r.div_ceil(GROUP);
    if threads > 1 {
        let most = (r / MIN_PARALLEL_GROUP).max(1);
        groups = groups.max(threads.min(most));
        // A multiple of the thread count when possible, for balance.
        let balanced = groups.div_ceil(threads) * threads;
        if r.div_ceil(balanced) >= MIN_PARALLEL_GROUP && balanced <= most {
            groups = balanced;
        }
    }
    let (base, extra) = (r / groups, r % groups);
    (0..groups).map(|g| base + usize::from(g < extra)).collect()
}

/// The compact factor, borrowed by the solve kernels.
#[derive(Clone, Copy)]
struct Factor<'a> {
    perm: &'a [u32],
    col_ptr: &'a [usize],
    row_idx: &'a [u32],
    val: &'a [f64],
}

/// Solves `L Lᵀ Y = P B` for one group of at most `G` columns (`B` = `part`), row-major in
/// `buf` (zero-padded to `G` columns), and writes `X = Pᵀ Y` back into `part`.
///
/// On x86-64 with AVX2 and FMA (detected at run time) the substitutions run with fused
/// multiply–adds on 256-bit vectors; elsewhere with separate multiplies and adds. Either way
/// the operations and their order are fixed, so results depend only on the machine.
fn solve_group<const G: usize>(mut part: MatMut<'_, f64>, buf: &mut [f64], f: Factor<'_>) {
    let n = f.perm.len();
    let c = part.ncols();
    let buf = &mut buf[..n * G];
    for (i, row) in buf.chunks_exact_mut(G).enumerate() {
        let p = f.perm[i] as usize;
        for (l, x) in row.iter_mut().enumerate() {
            *x = if l < c { part[(p, l)] } else { 0.0 };
        }
    }
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        pulp::Simd::vectorize(simd, SubstOp::<G>(simd, buf, f));
    } else {
        substitute::<G>(buf, f);
    }
    #[cfg(not(target_arch = "x86_64"))]
    substitute::<G>(buf, f);
    for (i, row) in buf.chunks_exact(G).enumerate() {
        let p = f.perm[i] as usize;
        for (l, &x) in row.iter().enumerate().take(c) {
            part[(p, l)] = x;
        }
    }
}

/// [`substitute_v3`] run with AVX2/FMA enabled (see `lanczos::TnOp`).
#[cfg(target_arch = "x86_64")]
struct SubstOp<'a, const G: usize>(pulp::x86::V3, &'a mut [f64], Factor<'a>);

#[cfg(target_arch = "x86_64")]
impl<const G: usize> pulp::WithSimd for SubstOp<'_, G> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        substitute_v3::<G>(self.0, self.1, self.2);
    }
}

/// Forward (`L y = b`, column by column) then backward (`Lᵀ x = y`, in reverse) substitution
/// on the row-major buffer, plain arithmetic.
fn substitute<const G: usize>(buf: &mut [f64], f: Factor<'_>) {
    let n = f.perm.len();
    let (col_ptr, row_idx, val) = (f.col_ptr, f.row_idx, f.val);
    for j in 0..n {
        let (s, e) = (col_ptr[j], col_ptr[j + 1]);
        let d = 1.0 / val[s];
        let xj = {
            let rj = row::<G>(buf, j);
            for x in rj.iter_mut() {
                *x *= d;
            }
            *rj
        };
        for (&i, &l) in row_idx[s + 1..e].iter().zip(&val[s + 1..e]) {
            let ri = row::<G>(buf, i as usize);
            for q in 0..G {
                ri[q] -= l * xj[q];
            }
        }
    }
    for j in (0..n).rev() {
        let (s, e) = (col_ptr[j], col_ptr[j + 1]);
        let mut acc = *row::<G>(buf, j);
        for (&i, &l) in row_idx[s + 1..e].iter().zip(&val[s + 1..e]) {
            let ri = row::<G>(buf, i as usize);
            for q in 0..G {
                acc[q] -= l * ri[q];
            }
        }
        let d = 1.0 / val[s];
        for x in &mut acc {
            *x *= d;
        }
        *row::<G>(buf, j) = acc;
    }
}

/// [`substitute`] on 256-bit vectors with fused multiply–adds (G a multiple of 4).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn substitute_v3<const G: usize>(simd: pulp::x86::V3, buf: &mut [f64], f: Factor<'_>) {
    use pulp::f64x4;
    let n = f.perm.len();
    let (col_ptr, row_idx, val) = (f.col_ptr, f.row_idx, f.val);
    let buf: &mut [f64x4] = pulp::bytemuck::cast_slice_mut(buf);
    let w = G / 4;
    for j in 0..n {
        let (s, e) = (col_ptr[j], col_ptr[j + 1]);
        let d = simd.splat_f64x4(1.0 / val[s]);
        let mut xj = [simd.splat_f64x4(0.0); 4];
        for (q, x) in xj.iter_mut().enumerate().take(w) {
            *x = simd.mul_f64x4(buf[j * w + q], d);
            buf[j * w + q] = *x;
        }
        for (&i, &l) in row_idx[s + 1..e].iter().zip(&val[s + 1..e]) {
            let ml = simd.splat_f64x4(-l);
            let ri = &mut buf[i as usize * w..i as usize * w + w];
            for q in 0..w {
                ri[q] = simd.mul_add_f64x4(ml, xj[q], ri[q]);
            }
        }
    }
    for j in (0..n).rev() {
        let (s, e) = (col_ptr[j], col_ptr[j + 1]);
        let mut acc = [simd.splat_f64x4(0.0); 4];
        acc[..w].copy_from_slice(&buf[j * w..j * w + w]);
        for (&i, &l) in row_idx[s + 1..e].iter().zip(&val[s + 1..e]) {
            let ml = simd.splat_f64x4(-l);
            let ri = &buf[i as usize * w..i as usize * w + w];
            for q in 0..w {
                acc[q] = simd.mul_add_f64x4(ml, ri[q], acc[q]);
            }
        }
        let d = simd.splat_f64x4(1.0 / val[s]);
        for q in 0..w {
            buf[j * w + q] = simd.mul_f64x4(acc[q], d);
        }
    }
}

/// Row `j` (G contiguous values) of a row-major buffer.
#[inline(always)]
fn row<const G: usize>(buf: &mut [f64], j: usize) -> &mut [f64; G] {
    (&mut buf[j * G..(j + 1) * G]).try_into().expect("a row holds G values")
}

/// The lower triangle of `W − σA` (rows sorted in each column, duplicates summed).
fn assemble_lower(
    W: SparseColMatRef<'_, usize, f64>,
    mass: &MassOp<'_>,
    sigma: f64,
) -> Result<SparseColMat<usize, f64>> {
    let n = W.ncols();
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(W.compute_nnz() / 2 + n);
    let mut val = Vec::with_capacity(W.compute_nnz() / 2 + n);
    let mut buf: Vec<(usize, f64)> = Vec::new();
    col_ptr.push(0usize);
    for j in 0..n {
        buf.clear();
        for (&i, &v) in W.row_idx_of_col_raw(j).iter().zip(W.val_of_col(j)) {
            if i >= j {
                buf.push((i, v));
            }
        }
        match mass {
            MassOp::Diag(d) => buf.push((j, -sigma * d[j])),
            MassOp::Sparse(A) => {
                for (&i, &v) in A.row_idx_of_col_raw(j).iter().zip(A.val_of_col(j)) {
                    if i >= j {
                        buf.push((i, -sigma * v));
                    }
                }
            }
        }
        buf.sort_by_key(|&(i, _)| i);
        let mut last = usize::MAX;
        for &(i, v) in &buf {
            if i == last {
                *val.last_mut().expect("an entry was pushed for this row") += v;
            } else {
                row_idx.push(i);
                val.push(v);
                last = i;
            }
        }
        col_ptr.push(row_idx.len());
    }
    let symbolic = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
    Ok(SparseColMat::new(symbolic, val))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use faer::Mat;
    use faer::sparse::linalg::matmul::sparse_dense_matmul;
    use opsurf_fem_operators::{MassKind, mass, stiffness};
    use opsurf_mesh_io::generate::icosphere;

    /// `max |K X − B| / max |B|` with `K = W − σA` applied without the factor.
    fn relative_residual(
        W: SparseColMatRef<'_, usize, f64>,
        d: &[f64],
        sigma: f64,
        X: &Mat<f64>,
        B: &Mat<f64>,
    ) -> f64 {
        let mut KX = Mat::<f64>::zeros(X.nrows(), X.ncols());
        sparse_dense_matmul(KX.as_mut(), faer::Accum::Replace, W, X.as_ref(), 1.0, Par::Seq);
        let (mut r, mut b) = (0.0_f64, 0.0_f64);
        for j in 0..X.ncols() {
            for i in 0..X.nrows() {
                r = r.max((KX[(i, j)] - sigma * d[i] * X[(i, j)] - B[(i, j)]).abs());
                b = b.max(B[(i, j)].abs());
            }
        }
        r / b
    }

    #[test]
    fn groups_cover_the_block_and_never_split_below_the_minimum() {
        for r in 1..=40 {
            for threads in [1, 2, 3] {
                let w = group_widths(r, threads);
                assert_eq!(w.iter().sum::<usize>(), r, "r={r} t={threads}");
                assert!(w.iter().all(|&x| (1..=GROUP).contains(&x)), "r={r} t={threads}: {w:?}");
                if threads == 1 {
                    assert_eq!(w.len(), r.div_ceil(GROUP), "r={r}");
                } else if r >= threads * MIN_PARALLEL_GROUP {
                    assert!(w.len() >= threads, "r={r} t={threads}: {w:?}");
                    assert!(w.iter().all(|&x| x >= MIN_PARALLEL_GROUP), "r={r} t={threads}: {w:?}");
                }
            }
        }
        assert_eq!(group_widths(8, 2), vec![8]);
        assert_eq!(group_widths(16, 2), vec![8, 8]);
    }

    #[test]
    fn row_major_solves_match_k_for_both_factor_kinds_any_width_and_threads() {
        let mesh = icosphere(4);
        let n = mesh.n_vertices();
        let W = stiffness(&mesh);
        let M = mass(&mesh, MassKind::Lumped);
        let d = crate::basis::diagonal_of(M.as_ref());
        let sigma = -0.3;
        let simplicial = SupernodalThreshold::FORCE_SIMPLICIAL;
        let supernodal = SupernodalThreshold::FORCE_SUPERNODAL;
        let mut previous: Option<Mat<f64>> = None;
        for threshold in [simplicial, supernodal] {
            for par in [Par::Seq, Par::rayon(2)] {
                let mut op =
                    ShiftInvert::with_threshold(W.as_ref(), &MassOp::Diag(&d), sigma, par, threshold)
                        .unwrap();
                assert!(op.factor_nnz() >= W.compute_nnz() / 2);
                for r in [1usize, 3, 8, 13, 16, 21] {
                    let B = Mat::<f64>::from_fn(n, r, |i, j| ((i * 31 + j * 17) % 23) as f64 - 11.0);
                    let mut X = B.clone();
                    op.solve_in_place(X.as_mut());
                    let res = relative_residual(W.as_ref(), &d, sigma, &X, &B);
                    assert!(res < 1e-12, "{threshold:?} {par:?} r={r}: relative residual {res:e}");
                    if r == 21 {
                        // Same solution whatever the factor kind and thread count (to rounding).
                        if let Some(p) = &previous {
                            let diff = (0..r)
                                .flat_map(|j| (0..n).map(move |i| (i, j)))
                                .map(|(i, j)| (p[(i, j)] - X[(i, j)]).abs())
                                .fold(0.0, f64::max);
                            assert!(diff < 1e-10, "{threshold:?} {par:?}: {diff:e}");
                        }
                        previous = Some(X);
                    }
                }
            }
        }
    }
}
