//! Exact nearest neighbours in moderate dimension (spectral embeddings, d ≈ 20–200) by tiled
//! GEMM brute force.
//!
//! For queries `q_j` (rows of an m × d matrix) and points `p_i` (rows of an n × d matrix),
//! `‖q_j − p_i‖² = ‖q_j‖² + ‖p_i‖² − 2 p_i · q_j`. The products `P Qᵀ` are computed by faer's
//! matrix multiplication on tiles of `TILE_POINTS × TILE_QUERIES`, and each query keeps the
//! arg-min of `‖p_i‖² − 2 p_i · q_j` (its own norm is a constant). In this dimension a kd-tree
//! prunes almost nothing, while the GEMM runs near peak speed: brute force is faster and exact.
//! (Pruning whole tiles by enclosing balls was tried: in a 50-dimensional spectral embedding a
//! tile of a few hundred vertices has a radius larger than the distance between tile centres,
//! so nothing was pruned.)
//!
//! The screening GEMM and the expanded values run in f32 (twice the f64 throughput) when every
//! coordinate is at most `1e15` in magnitude, in f64 otherwise; the rounding window below accounts
//! for the precision used (the rounding of the inputs, of `‖p‖²` and of the subtraction
//! included), so the answer stays exact. Each tile column is scanned twice with vectorisable
//! loops: its minimum first, then, only when that minimum is within the window of the query's
//! running minimum, its candidates (most columns stop after the first pass).
//!
//! **Exactness and ties.** The expanded form suffers from cancellation: its rounding error is
//! about `d ε (‖q‖² + ‖p‖²)`, which can exceed the gap between the two nearest points. So every
//! point whose expanded value lies within a rigorous bound `2 (d + 4) ε (3 max‖p‖² + 2‖q‖²)` of
//! the running minimum (`2 (d + 8) ε` with f32's ε for the f32 screen) is kept as a candidate, and the winner is chosen by recomputing
//! `Σ_l (q_l − p_l)²` directly (no cancellation), the smallest index winning exact ties. The
//! result is therefore the true nearest neighbour up to the rounding of that direct sum, the
//! same answer a naive double loop gives, and it does not depend on the number of threads.
//!
//! **Both directions from one product** ([`nearest_neighbors_two_way`]): when a second pair of
//! embeddings has the same cross products (the standard and the reverse conversion of one
//! functional map), the product tiles are also reduced along their rows, with their own
//! window, so that the reverse nearest neighbours cost two vectorised passes per tile instead
//! of a second GEMM.
//!
//! Parallelism: query tiles are processed in parallel (rayon), each tile's GEMM sequentially;
//! the tiling is fixed, so results are deterministic (the reverse direction keeps a running
//! minimum per point in each rayon job and merges the jobs by exact minima, which does not
//! depend on the split).

use faer::linalg::matmul::matmul;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

use crate::types::{check_finite, mismatch};
use crate::{Error, Result};

/// Queries per tile (columns of a product tile).
const TILE_QUERIES: usize = 128;
/// Points per tile (rows of a product tile).
const TILE_POINTS: usize = 512;

/// The nearest neighbours found by [`nearest_neighbors`].
#[derive(Clone, Debug, PartialEq)]
pub struct Neighbors {
    /// For each query j, the index of its nearest point (smallest index on exact ties).
    pub index: Vec<u32>,
    /// For each query j, the squared distance `Σ_l (q_jl − p_il)²` to that point, computed
    /// directly (not by the expanded form).
    pub sq_dist: Vec<f64>,
}

/// For each row of `queries` (m × d), the nearest row of `points` (n × d) in Euclidean distance.
///
/// Exact (see the module docs): equal to a naive loop over all pairs, smallest index on ties.
/// Cost `2 m n d` flops in GEMM plus `O(m n)` comparisons; memory `O((m + n) d)`.
///
/// # Errors
/// [`Error::Empty`] when there is no point or no dimension, [`Error::ShapeMismatch`] when the
/// dimensions differ, [`Error::NonFinite`] for a NaN/infinite coordinate,
/// [`Error::TooManyVertices`] when `n > 2³²`.
pub fn nearest_neighbors(queries: MatRef<'_, f64>, points: MatRef<'_, f64>) -> Result<Neighbors> {
    check_pair("nearest_neighbors", ("queries", queries), ("points", points))?;
    if queries.nrows() == 0 {
        return Ok(Neighbors { index: Vec::new(), sq_dist: Vec::new() });
    }
    Ok(dispatch(points, queries, None).0)
}

/// The checks shared by both entry points on one (queries, points) pair: equal dimensions, at
/// least one point and one dimension, point indices that fit in `u32`, finite coordinates.
fn check_pair(
    operation: &'static str,
    (q_name, queries): (&'static str, MatRef<'_, f64>),
    (p_name, points): (&'static str, MatRef<'_, f64>),
) -> Result<()> {
    let (n, d) = points.shape();
    if queries.ncols() != d {
        return Err(mismatch(operation, q_name, queries.shape(), p_name, points.shape()));
    }
    if n == 0 {
        return Err(Error::Empty { what: "point set" });
    }
    if d == 0 {
        return Err(Error::Empty { what: "embedding dimension" });
    }
    if u32::try_from(n - 1).is_err() {
        return Err(Error::TooManyVertices { n_vertices: n });
    }
    check_finite(p_name, points)?;
    check_finite(q_name, queries)
}

/// The reverse direction of a two-way request (f64, row-major): `Pr` (n × dr, one row per
/// point), `Qr` (m × dr, one row per query) and the caller's cross-product tolerance γ.
struct Reverse {
    pr_rows: Vec<f64>,
    qr_rows: Vec<f64>,
    dr: usize,
    gamma: f64,
}

/// `‖Qr_j‖²` per query and the candidate window per point of the reverse direction (f64).
struct ReverseWindows {
    qr_norm: Vec<f64>,
    windows: Vec<f64>,
}

/// Row-major copies, the choice of the screening precision and its rounding windows, then
/// [`screen`]: shared by [`nearest_neighbors`] and [`nearest_neighbors_two_way`] (inputs
/// checked, at least one query).
fn dispatch(
    points: MatRef<'_, f64>,
    queries: MatRef<'_, f64>,
    reverse: Option<&Reverse>,
) -> (Neighbors, Option<Neighbors>) {
    let d = points.ncols();
    // Row-major f64 copies for the norms and the exact recomputation.
    let (p_rows, q_rows) = (row_major(points), row_major(queries));
    // The screening GEMM runs in f32 (twice the f64 throughput) unless squares could overflow
    // f32; its rounding (inputs and products) is covered by the candidate windows.
    let extra: &[f64] = reverse.map_or(&[], |r| &r.qr_rows);
    let max_abs = p_rows.iter().chain(&q_rows).chain(extra).fold(0.0_f64, |a, &b| a.max(b.abs()));
    let f32_screen = max_abs <= F32_SAFE;
    let eps = if f32_screen { f64::from(f32::EPSILON) } else { f64::EPSILON };
    let scale = 2.0 * (d as f64 + if f32_screen { 8.0 } else { 4.0 }) * eps;
    let sq = |r: &[f64]| r.iter().map(|x| x * x).sum::<f64>();
    // The reverse expanded value ‖Qr_j‖² − 2 H_ij carries the rounding of ‖Qr_j‖² (dr ε), of the
    // product (d ε ‖P_i‖ ‖Q_j‖, inputs included), of the subtraction, and the caller's γ; twice
    // that bound (the minimum's error and the candidate's) with room to spare.
    let reverse_windows = reverse.map(|rev| {
        let dr = rev.dr;
        let qr_norm: Vec<f64> = rev.qr_rows.chunks_exact(dr).map(sq).collect();
        let qr_max = qr_norm.iter().fold(0.0_f64, |a, &b| a.max(b));
        let q_max = q_rows.chunks_exact(d).map(sq).fold(0.0_f64, f64::max);
        let scale_r = 2.0 * ((d + dr) as f64 + 8.0) * eps;
        let windows: Vec<f64> = p_rows
            .chunks_exact(d)
            .zip(rev.pr_rows.chunks_exact(dr))
            .map(|(p, pr)| {
                scale_r * (3.0 * qr_max + 2.0 * sq(p) + 2.0 * q_max)
                    + 4.0 * rev.gamma * (sq(pr) * q_max).sqrt()
            })
            .collect();
        ReverseWindows { qr_norm, windows }
    });
    fn with_precision<T: Screen>(
        P: MatRef<'_, T>,
        Q: MatRef<'_, T>,
        rows: (&[f64], &[f64]),
        scale: f64,
        reverse: Option<(&Reverse, ReverseWindows)>,
    ) -> (Neighbors, Option<Neighbors>) {
        let rev = reverse.map(|(r, w)| ReverseScreen {
            qr_norm: w.qr_norm.into_iter().map(T::round_from).collect(),
            windows: w.windows,
            pr_rows: &r.pr_rows,
            qr_rows: &r.qr_rows,
            dr: r.dr,
        });
        screen(P, Q, rows.0, rows.1, scale, rev.as_ref())
    }
    let reverse = reverse.zip(reverse_windows);
    if f32_screen {
        let P = Mat::from_fn(points.nrows(), d, |i, l| points[(i, l)] as f32);
        let Q = Mat::from_fn(queries.nrows(), d, |j, l| queries[(j, l)] as f32);
        with_precision(P.as_ref(), Q.as_ref(), (&p_rows, &q_rows), scale, reverse)
    } else {
        with_precision(points, queries, (&p_rows, &q_rows), scale, reverse)
    }
}

/// Both directions between two point sets from one product: for each row `j` of `queries`
/// (m × d) its nearest row of `points` (n × d), and for each row `i` of `reverse_queries`
/// (n × dr, one per point) its nearest row of `reverse_points` (m × dr, one per query), when
/// the two pairs have the same cross products:
///
/// ```text
/// |points_i · queries_j − reverse_queries_i · reverse_points_j| ≤ γ ‖reverse_queries_i‖ ‖queries_j‖
/// ```
///
/// with `γ = cross_tolerance` (the rounding of how the caller formed them). The functional-map
/// case: `queries = Φ2`, `points = Φ1 C_12ᵀ`, `reverse_queries = Φ1`, `reverse_points = Φ2 C_12`
/// give the standard conversion `T_21` and the reverse map `T_12` of [`crate::reverse_point_map`]
/// for the cost of one product (the products `Φ1 C_12ᵀ Φ2ᵀ` are shared). Both directions are
/// exact as [`nearest_neighbors`] is (smallest index on exact ties); the reverse window also
/// covers `γ`.
///
/// # Errors
/// As [`nearest_neighbors`], for either direction, and [`Error::Empty`] for no query (the
/// reverse direction has no point then); [`Error::ShapeMismatch`] when the reverse
/// matrices do not have one row per point / query; [`Error::InvalidParameter`] for a negative
/// or NaN `cross_tolerance`.
pub fn nearest_neighbors_two_way(
    queries: MatRef<'_, f64>,
    points: MatRef<'_, f64>,
    reverse_queries: MatRef<'_, f64>,
    reverse_points: MatRef<'_, f64>,
    cross_tolerance: f64,
) -> Result<(Neighbors, Neighbors)> {
    const OPERATION: &str = "nearest_neighbors_two_way";
    check_pair(OPERATION, ("queries", queries), ("points", points))?;
    if reverse_queries.nrows() != points.nrows() || reverse_points.nrows() != queries.nrows() {
        return Err(mismatch(
            OPERATION,
            "reverse_queries",
            reverse_queries.shape(),
            "reverse_points",
            reverse_points.shape(),
        ));
    }
    if queries.nrows() == 0 {
        return Err(Error::Empty { what: "query set" });
    }
    check_pair(OPERATION, ("reverse_queries", reverse_queries), ("reverse_points", reverse_points))?;
    if cross_tolerance.is_nan() || cross_tolerance < 0.0 {
        return Err(Error::InvalidParameter {
            name: "cross_tolerance",
            value: cross_tolerance,
            expected: "a value ≥ 0",
        });
    }
    let reverse = Reverse {
        pr_rows: row_major(reverse_queries),
        qr_rows: row_major(reverse_points),
        dr: reverse_points.ncols(),
        gamma: cross_tolerance,
    };
    let (forward, backward) = dispatch(points, queries, Some(&reverse));
    Ok((forward, backward.expect("the reverse screen was requested")))
}

/// The entries of `M` row after row, in one pass over blocks of rows (each block's rows stay
/// in cache while its columns are read), into a single allocation.
fn row_major(M: MatRef<'_, f64>) -> Vec<f64> {
    const ROWS: usize = 64;
    let (n, d) = M.shape();
    let mut out = vec![0.0; n * d];
    for (b, block) in out.chunks_mut(ROWS * d).enumerate() {
        let i0 = b * ROWS;
        for l in 0..d {
            for (r, x) in M.col(l).subrows(i0, block.len() / d).iter().enumerate() {
                block[r * d + l] = *x;
            }
        }
    }
    out
}

/// Coordinates up to this magnitude keep all squares and products well inside f32's range.
const F32_SAFE: f64 = 1e15;

/// The scalar of the screening GEMM and scan (f32 or f64), with the plain arithmetic the scan
/// needs so that it compiles to vector instructions.
trait Screen:
    faer::traits::ComplexField
    + Copy
    + Into<f64>
    + PartialOrd
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + Send
    + Sync
{
    /// Positive infinity.
    const INFINITY: Self;
    /// Rounds an f64 to this precision.
    fn round_from(x: f64) -> Self;
}

impl Screen for f32 {
    const INFINITY: Self = f32::INFINITY;
    #[allow(clippy::cast_possible_truncation)]
    fn round_from(x: f64) -> Self {
        x as f32
    }
}

impl Screen for f64 {
    const INFINITY: Self = f64::INFINITY;
    fn round_from(x: f64) -> Self {
        x
    }
}

/// Lanes of the vectorised column minimum.
const LANES: usize = 8;

/// The expanded value `‖p_i‖² − 2 p_i · q` of one product entry, in the screening precision.
#[inline(always)]
fn expanded<T: Screen>(p_norm: T, h: T) -> T {
    p_norm - (h + h)
}

/// `min_i expanded(p_norm[i], h[i])` over a tile column, in `LANES` independent lanes so that
/// it vectorises (the minimum does not depend on the order).
fn column_min<T: Screen>(p_norm: &[T], h: &[T]) -> T {
    let mut acc = [T::INFINITY; LANES];
    let (p_body, p_tail) = p_norm.split_at(p_norm.len() - p_norm.len() % LANES);
    let (h_body, h_tail) = h.split_at(p_body.len());
    for (p, hh) in p_body.chunks_exact(LANES).zip(h_body.chunks_exact(LANES)) {
        for l in 0..LANES {
            let v = expanded(p[l], hh[l]);
            acc[l] = if v < acc[l] { v } else { acc[l] };
        }
    }
    for (&p, &hh) in p_tail.iter().zip(h_tail) {
        let v = expanded(p, hh);
        acc[0] = if v < acc[0] { v } else { acc[0] };
    }
    acc.into_iter().fold(T::INFINITY, |a, b| if b < a { b } else { a })
}

/// Calls `f(i, v)` for every `i` with `v = expanded(p_norm[i], h[i]) ≤ threshold` (and
/// possibly a few more): chunks of `LANES` are tested with vectorisable comparisons and only
/// the chunks holding such an entry are visited one by one.
fn for_each_within<T: Screen>(p_norm: &[T], h: &[T], threshold: T, mut f: impl FnMut(usize, T)) {
    let body = p_norm.len() - p_norm.len() % LANES;
    for (c, (p, hh)) in p_norm[..body].chunks_exact(LANES).zip(h[..body].chunks_exact(LANES)).enumerate() {
        let mut hit = false;
        for l in 0..LANES {
            hit |= expanded(p[l], hh[l]) <= threshold;
        }
        if hit {
            for l in 0..LANES {
                f(c * LANES + l, expanded(p[l], hh[l]));
            }
        }
    }
    for i in body..p_norm.len() {
        f(i, expanded(p_norm[i], h[i]));
    }
}

/// The reverse direction of a two-way screen (see [`nearest_neighbors_two_way`]): for every
/// point `i` of the forward screen, the nearest row `j` of `Qr` (one per forward query) in
/// `‖Pr_i − Qr_j‖`, whose cross products equal the forward ones.
struct ReverseScreen<'a, T> {
    /// `‖Qr_j‖²` in the screening precision.
    qr_norm: Vec<T>,
    /// Candidate window of each point `i`.
    windows: Vec<f64>,
    /// Row-major `Pr` (n × dr) and `Qr` (m × dr), for the exact recomputation.
    pr_rows: &'a [f64],
    qr_rows: &'a [f64],
    dr: usize,
}

/// What one rayon job of [`screen`] accumulates over the query tiles it processes.
struct Accumulator {
    /// Forward winners per query tile (tile index, `(index, squared distance)` per query).
    forward: Vec<(usize, Vec<(u32, f64)>)>,
    /// Reverse: the running minimum of the expanded value per point, and the candidates
    /// `(point, query, expanded value)` that were within its window when visited.
    best: Vec<f64>,
    candidates: Vec<(u32, u32, f64)>,
}

impl Accumulator {
    fn new(n_reverse: usize) -> Self {
        Self { forward: Vec::new(), best: vec![f64::INFINITY; n_reverse], candidates: Vec::new() }
    }

    /// Merges two jobs' results. The minimum is exact in any order, and every candidate
    /// within the window of the overall minimum was kept by the job that visited it (its own
    /// running minimum is never below the overall one), so the merged result does not depend
    /// on how the tiles were split.
    fn merge(mut self, other: Self) -> Self {
        self.forward.extend(other.forward);
        for (b, o) in self.best.iter_mut().zip(other.best) {
            *b = b.min(o);
        }
        self.candidates.extend(other.candidates);
        self
    }
}

/// The tiled screening and exact selection, with the GEMM and the expanded values in precision
/// `T` and the window `scale · (3 max‖p‖² + 2‖q‖²)`; with `reverse`, also the reverse direction
/// from the same products.
///
/// Each tile column is first reduced to its minimum expanded value (vectorised); only the
/// columns whose minimum lies within the window of the query's running minimum are scanned
/// again for candidates. Both passes compute the same values, so no candidate is missed. The
/// reverse direction does the same along the rows of each tile.
fn screen<T: Screen>(
    P: MatRef<'_, T>,
    Q: MatRef<'_, T>,
    p_rows: &[f64],
    q_rows: &[f64],
    bound_scale: f64,
    reverse: Option<&ReverseScreen<'_, T>>,
) -> (Neighbors, Option<Neighbors>) {
    let (n, d) = P.shape();
    let m = Q.nrows();
    let p_norm: Vec<f64> = p_rows.chunks_exact(d).map(|r| r.iter().map(|x| x * x).sum()).collect();
    let p_max = p_norm.iter().fold(0.0_f64, |a, &b| a.max(b));
    let p_norm: Vec<T> = p_norm.into_iter().map(T::round_from).collect();
    let n_tiles = m.div_ceil(TILE_QUERIES);
    let n_reverse = if reverse.is_some() { n } else { 0 };
    let tile = |acc: &mut Accumulator, work: &mut TileWork<T>, t: usize| {
        let j0 = t * TILE_QUERIES;
        let tq = TILE_QUERIES.min(m - j0);
        let Qt = Q.subrows(j0, tq);
        // Per query: running minimum of the expanded value, window, candidates.
        let TileWork { H, windows, best, candidates, scratch } = work;
        windows.clear();
        windows.extend((0..tq).map(|j| {
            let row = &q_rows[(j0 + j) * d..(j0 + j + 1) * d];
            let q_norm: f64 = row.iter().map(|x| x * x).sum();
            bound_scale * (3.0 * p_max + 2.0 * q_norm)
        }));
        best.clear();
        best.resize(tq, f64::INFINITY);
        for cand in candidates.iter_mut() {
            cand.clear();
        }
        let mut i0 = 0;
        while i0 < n {
            let tp = TILE_POINTS.min(n - i0);
            let mut Ht = H.as_mut().submatrix_mut(0, 0, tp, tq);
            matmul(
                Ht.rb_mut(),
                Accum::Replace,
                P.as_ref().subrows(i0, tp),
                Qt.transpose(),
                T::one_impl(),
                Par::Seq,
            );
            let pn = &p_norm[i0..i0 + tp];
            for j in 0..tq {
                let col = Ht.rb().col(j).try_as_col_major().map(|c| c.as_slice());
                let col = col.expect("the columns of a column-major matrix are contiguous");
                let w = windows[j];
                let tile_min: f64 = column_min(pn, col).into();
                if tile_min > best[j] + w {
                    continue;
                }
                let cand = &mut candidates[j];
                if tile_min < best[j] {
                    best[j] = tile_min;
                    cand.retain(|&(c, _)| c <= tile_min + w);
                }
                let threshold = best[j] + w;
                let thr = T::round_from(threshold);
                for_each_within(pn, col, thr, |i, v| {
                    let v: f64 = v.into();
                    if v <= threshold {
                        cand.push((v, (i0 + i) as u32));
                    }
                });
            }
            if let Some(rev) = reverse {
                reverse_tile(rev, Ht.rb(), i0, j0, scratch, acc);
            }
            i0 += tp;
        }
        let winners = (0..tq)
            .map(|j| {
                let q = &q_rows[(j0 + j) * d..(j0 + j + 1) * d];
                let threshold = best[j] + windows[j];
                let mut winner = (u32::MAX, f64::INFINITY);
                for &(v, i) in &candidates[j] {
                    if v > threshold {
                        continue;
                    }
                    let p = &p_rows[i as usize * d..(i as usize + 1) * d];
                    let exact: f64 = q.iter().zip(p).map(|(a, b)| (a - b) * (a - b)).sum();
                    if exact < winner.1 || (exact == winner.1 && i < winner.0) {
                        winner = (i, exact);
                    }
                }
                winner
            })
            .collect();
        acc.forward.push((t, winners));
    };
    // With the reverse direction each job keeps a running minimum per point: contiguous runs
    // of query tiles (about one per thread; rayon splits a run only when both halves keep at
    // least `min_len` tiles, hence the floor) keep the first, full-window tiles few.
    let min_len = if reverse.is_some() { (n_tiles / rayon::current_num_threads()).max(1) } else { 1 };
    let mut acc = (0..n_tiles)
        .into_par_iter()
        .with_min_len(min_len)
        .fold(
            || (Accumulator::new(n_reverse), TileWork::new()),
            |(mut acc, mut work), t| {
                tile(&mut acc, &mut work, t);
                (acc, work)
            },
        )
        .map(|(acc, _)| acc)
        .reduce(|| Accumulator::new(n_reverse), Accumulator::merge);
    acc.forward.sort_unstable_by_key(|&(t, _)| t);
    let mut forward = Neighbors { index: Vec::with_capacity(m), sq_dist: Vec::with_capacity(m) };
    for (i, dist) in acc.forward.into_iter().flat_map(|(_, w)| w) {
        forward.index.push(i);
        forward.sq_dist.push(dist);
    }
    let backward = reverse.map(|rev| reverse_winners(rev, &acc.best, acc.candidates));
    (forward, backward)
}

/// The reverse direction on one product tile `H` (points `i0..`, queries `j0..`), in two
/// vectorised passes down the columns: the row minima of the expanded values
/// `‖Qr_j‖² − 2 H_ij` update each point's running minimum, then the entries within the window
/// of it are kept as candidates (skipped when no row of the tile can have one).
fn reverse_tile<T: Screen>(
    rev: &ReverseScreen<'_, T>,
    H: MatRef<'_, T>,
    i0: usize,
    j0: usize,
    scratch: &mut ReverseScratch<T>,
    acc: &mut Accumulator,
) {
    let (tp, tq) = H.shape();
    let qn = &rev.qr_norm[j0..j0 + tq];
    let col = |j: usize| {
        let c = H.col(j).try_as_col_major().map(|c| c.as_slice());
        c.expect("the columns of a column-major matrix are contiguous")
    };
    let row_min = &mut scratch.row_min[..tp];
    row_min.fill(T::INFINITY);
    for (j, &q) in qn.iter().enumerate() {
        for (r, &h) in row_min.iter_mut().zip(col(j)) {
            let v = expanded(q, h);
            *r = if v < *r { v } else { *r };
        }
    }
    let (threshold, thr) = (&mut scratch.threshold[..tp], &mut scratch.thr[..tp]);
    let mut any = false;
    for i in 0..tp {
        let gi = i0 + i;
        let (r, w): (f64, f64) = (row_min[i].into(), rev.windows[gi]);
        if r < acc.best[gi] {
            acc.best[gi] = r;
        }
        // Rows whose minimum here is outside the window get a threshold no value reaches.
        threshold[i] = if r <= acc.best[gi] + w { acc.best[gi] + w } else { f64::NEG_INFINITY };
        thr[i] = T::round_from(threshold[i]);
        any |= threshold[i] > f64::NEG_INFINITY;
    }
    if !any {
        return;
    }
    let body = tp - tp % LANES;
    for (j, &q) in qn.iter().enumerate() {
        let c = col(j);
        for (k, (cc, tt)) in c[..body].chunks_exact(LANES).zip(thr[..body].chunks_exact(LANES)).enumerate() {
            let mut hit = false;
            for l in 0..LANES {
                hit |= expanded(q, cc[l]) <= tt[l];
            }
            if hit {
                for i in k * LANES..(k + 1) * LANES {
                    push_within(acc, threshold[i], expanded(q, c[i]).into(), i0 + i, j0 + j);
                }
            }
        }
        for i in body..tp {
            push_within(acc, threshold[i], expanded(q, c[i]).into(), i0 + i, j0 + j);
        }
    }
}

/// Keeps `(point, query, value)` as a reverse candidate when `value ≤ threshold`.
#[inline(always)]
fn push_within(acc: &mut Accumulator, threshold: f64, value: f64, point: usize, query: usize) {
    if value <= threshold {
        acc.candidates.push((point as u32, query as u32, value));
    }
}

/// The buffers of one rayon job of [`screen`], reused from tile to tile: the product tile
/// `H`, and per query of the tile its window, running minimum and candidates
/// `(expanded value, point)`.
struct TileWork<T: Screen> {
    H: Mat<T>,
    windows: Vec<f64>,
    best: Vec<f64>,
    candidates: Vec<Vec<(f64, u32)>>,
    scratch: ReverseScratch<T>,
}

impl<T: Screen> TileWork<T> {
    fn new() -> Self {
        Self {
            H: Mat::zeros(TILE_POINTS, TILE_QUERIES),
            windows: Vec::with_capacity(TILE_QUERIES),
            best: Vec::with_capacity(TILE_QUERIES),
            candidates: vec![Vec::new(); TILE_QUERIES],
            scratch: ReverseScratch {
                row_min: vec![T::INFINITY; TILE_POINTS],
                threshold: vec![0.0; TILE_POINTS],
                thr: vec![T::INFINITY; TILE_POINTS],
            },
        }
    }
}

/// Per-tile buffers of [`reverse_tile`].
struct ReverseScratch<T> {
    row_min: Vec<T>,
    threshold: Vec<f64>,
    thr: Vec<T>,
}

/// The reverse winners: the candidates within the window of each point's minimum, recomputed
/// exactly, the smallest query index winning exact ties.
fn reverse_winners<T>(
    rev: &ReverseScreen<'_, T>,
    best: &[f64],
    mut candidates: Vec<(u32, u32, f64)>,
) -> Neighbors {
    candidates.retain(|&(i, _, v)| v <= best[i as usize] + rev.windows[i as usize]);
    candidates.sort_unstable_by_key(|&(i, j, _)| (i, j));
    let n = best.len();
    let dr = rev.dr;
    let mut winners = vec![(u32::MAX, f64::INFINITY); n];
    for &(i, j, _) in &candidates {
        let p = &rev.pr_rows[i as usize * dr..(i as usize + 1) * dr];
        let q = &rev.qr_rows[j as usize * dr..(j as usize + 1) * dr];
        let exact: f64 = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
        let w = &mut winners[i as usize];
        if exact < w.1 {
            *w = (j, exact);
        }
    }
    Neighbors { index: winners.iter().map(|w| w.0).collect(), sq_dist: winners.iter().map(|w| w.1).collect() }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn naive(queries: MatRef<'_, f64>, points: MatRef<'_, f64>) -> Vec<u32> {
        (0..queries.nrows())
            .map(|j| {
                let mut best = (0u32, f64::INFINITY);
                for i in 0..points.nrows() {
                    let d: f64 =
                        (0..points.ncols()).map(|l| (queries[(j, l)] - points[(i, l)]).powi(2)).sum();
                    if d < best.1 {
                        best = (i as u32, d);
                    }
                }
                best.0
            })
            .collect()
    }

    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn equals_naive_loop_on_random_data() {
        let mut s = 7;
        for &(m, n, d) in &[(1, 1, 1), (300, 1100, 20), (129, 513, 57), (50, 2000, 3)] {
            let P = Mat::from_fn(n, d, |_, _| lcg(&mut s) - 0.5);
            let Q = Mat::from_fn(m, d, |_, _| lcg(&mut s) - 0.5);
            let nn = nearest_neighbors(Q.as_ref(), P.as_ref()).unwrap();
            assert_eq!(nn.index, naive(Q.as_ref(), P.as_ref()), "m = {m}, n = {n}, d = {d}");
        }
    }

    #[test]
    fn ties_go_to_the_smallest_index() {
        // Integer points with many duplicates (exact ties), queries on the points and between.
        let mut s = 3;
        let d = 30;
        let base = Mat::from_fn(40, d, |_, _| (lcg(&mut s) * 3.0).floor());
        // 1200 points: each base row repeated 30 times, interleaved.
        let P = Mat::from_fn(1200, d, |i, l| base[(i % 40, l)]);
        let Q = Mat::from_fn(200, d, |j, l| base[(j % 40, l)] + if j >= 100 { 0.5 } else { 0.0 });
        let nn = nearest_neighbors(Q.as_ref(), P.as_ref()).unwrap();
        assert_eq!(nn.index, naive(Q.as_ref(), P.as_ref()));
        // The reverse direction too (identity C: the pairs are (Q, P) and (P, Q)).
        let (forward, backward) =
            nearest_neighbors_two_way(Q.as_ref(), P.as_ref(), P.as_ref(), Q.as_ref(), 0.0).unwrap();
        assert_eq!(forward, nn);
        assert_eq!(backward.index, naive(P.as_ref(), Q.as_ref()));
        for j in 0..100 {
            assert_eq!(nn.index[j] as usize, j % 40);
            assert_eq!(nn.sq_dist[j], 0.0);
        }
    }

    #[test]
    fn cancellation_does_not_pick_a_wrong_neighbor() {
        // Points far from the origin with tiny separations: the expanded form loses all digits
        // of the gap, the exact recomputation does not.
        let d = 50;
        let offset = 1e6;
        let P = Mat::from_fn(600, d, |i, l| offset + if l == i % d { 1e-5 * (i / d) as f64 } else { 0.0 });
        let Q = Mat::from_fn(100, d, |j, l| P[((j * 7) % 600, l)] + if l == 0 { 1e-7 } else { 0.0 });
        let nn = nearest_neighbors(Q.as_ref(), P.as_ref()).unwrap();
        assert_eq!(nn.index, naive(Q.as_ref(), P.as_ref()));
    }

    #[test]
    fn equals_naive_loop_on_a_surface_embedding() {
        // Points on a 2-manifold in 30 dimensions (where the leaf balls prune most tiles), with
        // queries near the surface and some exactly on points (ties with duplicates).
        let d = 30;
        let emb = |u: f64, v: f64, l: usize| ((l as f64 + 1.0) * u).sin() * ((l % 7) as f64 * v + 0.3).cos();
        let mut s = 5;
        let uv: Vec<(f64, f64)> = (0..4000).map(|_| (6.0 * lcg(&mut s), 6.0 * lcg(&mut s))).collect();
        let P = Mat::from_fn(4000, d, |i, l| emb(uv[i].0, uv[i].1, l % 10) / (1.0 + (l / 10) as f64));
        let Q = Mat::from_fn(900, d, |j, l| {
            if j % 3 == 0 {
                P[((j * 13) % 4000, l)]
            } else {
                P[((j * 13) % 4000, l)] + 1e-3 * (lcg(&mut s) - 0.5)
            }
        });
        let nn = nearest_neighbors(Q.as_ref(), P.as_ref()).unwrap();
        assert_eq!(nn.index, naive(Q.as_ref(), P.as_ref()));
    }

    #[test]
    fn huge_coordinates_use_the_f64_screen() {
        let mut s = 17;
        let P = Mat::from_fn(700, 25, |_, _| 1e16 * (lcg(&mut s) - 0.5));
        let Q = Mat::from_fn(150, 25, |_, _| 1e16 * (lcg(&mut s) - 0.5));
        let nn = nearest_neighbors(Q.as_ref(), P.as_ref()).unwrap();
        assert_eq!(nn.index, naive(Q.as_ref(), P.as_ref()));
    }

    #[test]
    fn independent_of_the_thread_count() {
        let mut s = 11;
        let P = Mat::from_fn(3000, 40, |_, _| lcg(&mut s));
        let Q = Mat::from_fn(700, 40, |_, _| lcg(&mut s));
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| nearest_neighbors(Q.as_ref(), P.as_ref()).unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert_eq!(one.index, naive(Q.as_ref(), P.as_ref()));
    }

    /// The functional-map construction of [`nearest_neighbors_two_way`] with a random
    /// (not orthogonal) C: both directions equal the naive loops, for any thread count.
    #[test]
    fn two_way_equals_both_naive_loops() {
        let mut s = 23;
        for &(n1, n2, k1, k2) in &[(700, 900, 20, 15), (1030, 515, 30, 30), (1, 3, 4, 2)] {
            let Phi1 = Mat::from_fn(n1, k1, |_, _| lcg(&mut s) - 0.5);
            let Phi2 = Mat::from_fn(n2, k2, |_, _| lcg(&mut s) - 0.5);
            let C = Mat::from_fn(k2, k1, |i, j| if i == j { 1.0 } else { 0.3 * (lcg(&mut s) - 0.5) });
            let emb1 = &Phi1 * C.transpose();
            let emb2 = &Phi2 * &C;
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| {
                    nearest_neighbors_two_way(
                        Phi2.as_ref(),
                        emb1.as_ref(),
                        Phi1.as_ref(),
                        emb2.as_ref(),
                        1e-13,
                    )
                    .unwrap()
                })
            };
            let (forward, backward) = run(1);
            assert_eq!(forward.index, naive(Phi2.as_ref(), emb1.as_ref()), "T_21, n1 = {n1}");
            assert_eq!(backward.index, naive(Phi1.as_ref(), emb2.as_ref()), "T_12, n1 = {n1}");
            assert_eq!(forward, nearest_neighbors(Phi2.as_ref(), emb1.as_ref()).unwrap());
            assert_eq!(backward, nearest_neighbors(Phi1.as_ref(), emb2.as_ref()).unwrap());
            assert_eq!((forward, backward), run(3));
        }
    }

    #[test]
    fn two_way_errors_name_the_problem() {
        let P = Mat::<f64>::zeros(5, 3);
        let Q = Mat::<f64>::zeros(4, 3);
        let (Pr, Qr) = (Mat::<f64>::zeros(5, 2), Mat::<f64>::zeros(4, 2));
        let bad = Mat::<f64>::zeros(3, 2);
        let two = |q: &Mat<f64>, p: &Mat<f64>, pr: &Mat<f64>, qr: &Mat<f64>, g: f64| {
            nearest_neighbors_two_way(q.as_ref(), p.as_ref(), pr.as_ref(), qr.as_ref(), g)
        };
        assert!(two(&Q, &P, &Pr, &Qr, 0.0).is_ok());
        assert!(matches!(two(&Q, &P, &bad, &Qr, 0.0), Err(Error::ShapeMismatch { .. })));
        assert!(matches!(two(&Q, &P, &Pr, &bad, 0.0), Err(Error::ShapeMismatch { .. })));
        assert!(matches!(two(&Q, &P, &Pr, &Qr, f64::NAN), Err(Error::InvalidParameter { .. })));
        let mut nan = Pr.clone();
        nan[(2, 1)] = f64::NAN;
        assert!(matches!(two(&Q, &P, &nan, &Qr, 0.0), Err(Error::NonFinite { what: "reverse_queries", .. })));
    }

    #[test]
    fn errors_name_the_problem() {
        let P = Mat::<f64>::zeros(3, 2);
        let Q = Mat::<f64>::zeros(3, 4);
        assert!(matches!(nearest_neighbors(Q.as_ref(), P.as_ref()), Err(Error::ShapeMismatch { .. })));
        let mut Q = Mat::<f64>::zeros(3, 2);
        Q[(1, 1)] = f64::NAN;
        assert!(matches!(
            nearest_neighbors(Q.as_ref(), P.as_ref()),
            Err(Error::NonFinite { what: "queries", row: 1, col: 1, .. })
        ));
        let empty = Mat::<f64>::zeros(0, 2);
        assert!(matches!(nearest_neighbors(Q.as_ref(), empty.as_ref()), Err(Error::Empty { .. })));
    }
}
