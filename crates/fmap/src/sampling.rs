//! Farthest-point sampling of mesh vertices, for the fast (sub-sampled) ZoomOut.
//!
//! Starting from a given vertex, each new sample is the vertex farthest from all samples so
//! far (ties: smallest index), which spreads `s` samples evenly over the surface. Two
//! distances are offered ([`FpsMetric`]):
//!
//! * [`FpsMetric::Euclidean`] (ZoomOut's choice, "Euclidean FPS"): straight-line distance in
//!   R³, `O(n s)`;
//! * [`FpsMetric::EdgeGraph`]: shortest paths along mesh edges (Dijkstra, updated
//!   incrementally from each new sample and pruned where the current distance is already
//!   smaller), an upper bound of the geodesic distance within a few percent on regular meshes,
//!   and intrinsic: it never jumps between parts that touch in space (e.g. a hand near a leg).
//!
//! Both are deterministic.

use opsurf_mesh_io::TriMesh;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::{Error, Result};

/// The distance of [`farthest_point_sampling`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FpsMetric {
    /// Euclidean distance between vertex positions.
    #[default]
    Euclidean,
    /// Shortest-path distance along the edges of the mesh.
    EdgeGraph,
}

/// `n_samples` vertices of `mesh` by farthest-point sampling from vertex `start` (module docs).
/// With `n_samples ≥ n` every vertex is returned (in sampling order). Vertices unreachable
/// along edges (other components, isolated vertices) are at infinite edge-graph distance, so
/// they are sampled first after `start`.
///
/// # Errors
/// [`Error::Empty`] for a mesh without vertices or `n_samples = 0`,
/// [`Error::SampleOutOfRange`] for `start ≥ n`.
pub fn farthest_point_sampling(
    mesh: &TriMesh,
    n_samples: usize,
    metric: FpsMetric,
    start: u32,
) -> Result<Vec<u32>> {
    let n = mesh.n_vertices();
    if n == 0 {
        return Err(Error::Empty { what: "mesh for farthest-point sampling" });
    }
    if n_samples == 0 {
        return Err(Error::Empty { what: "requested sample count" });
    }
    if start as usize >= n {
        return Err(Error::SampleOutOfRange { sample: start, n2: n });
    }
    let p = mesh.positions();
    let s = n_samples.min(n);
    // Euclidean: squared distances (the same order as the distances, without a square root
    // per vertex), coordinates split into three arrays so that the update loop vectorises.
    // Edge graph: path lengths.
    let mut dist = vec![f64::INFINITY; n];
    let mut samples = Vec::with_capacity(s);
    let adjacency = (metric == FpsMetric::EdgeGraph).then(|| adjacency(mesh));
    let coords: [Vec<f64>; 3] = [0, 1, 2].map(|c| p.iter().map(|x| x[c]).collect());
    let mut taken = vec![false; n];
    let mut next = start as usize;
    for _ in 0..s {
        samples.push(next as u32);
        taken[next] = true;
        match &adjacency {
            None => {
                let q = p[next];
                let [xs, ys, zs] = &coords;
                for (((d, x), y), z) in dist.iter_mut().zip(xs).zip(ys).zip(zs) {
                    let e = (x - q[0]) * (x - q[0]) + (y - q[1]) * (y - q[1]) + (z - q[2]) * (z - q[2]);
                    *d = if e < *d { e } else { *d };
                }
            }
            Some((start_idx, nbrs)) => relax_from(next, &mut dist, start_idx, nbrs),
        }
        next = farthest_untaken(&dist, &taken);
    }
    Ok(samples)
}

/// The vertex of largest `dist` that is not taken, the smallest index on ties. Every taken
/// vertex is at distance 0 from itself, so when the maximum is positive its first occurrence is
/// not taken; a zero maximum (only duplicates of samples left) falls back to the first vertex
/// not taken.
fn farthest_untaken(dist: &[f64], taken: &[bool]) -> usize {
    const LANES: usize = 8;
    let mut acc = [f64::NEG_INFINITY; LANES];
    let chunks = dist.chunks_exact(LANES);
    let tail = chunks.remainder();
    for c in chunks {
        for l in 0..LANES {
            acc[l] = if c[l] > acc[l] { c[l] } else { acc[l] };
        }
    }
    let max = tail.iter().chain(&acc).copied().fold(f64::NEG_INFINITY, f64::max);
    match dist.iter().position(|&d| d == max) {
        Some(v) if !taken[v] => v,
        _ => taken.iter().position(|&t| !t).unwrap_or(0),
    }
}

/// CSR adjacency with edge lengths.
fn adjacency(mesh: &TriMesh) -> (Vec<usize>, Vec<(u32, f64)>) {
    let n = mesh.n_vertices();
    let p = mesh.positions();
    let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(6 * mesh.n_faces());
    for f in mesh.faces() {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            if a != b {
                pairs.push((a, b));
                pairs.push((b, a));
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut start = vec![0usize; n + 1];
    for &(a, _) in &pairs {
        start[a as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let nbrs = pairs
        .iter()
        .map(|&(a, b)| {
            let (x, y) = (p[a as usize], p[b as usize]);
            (b, ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt())
        })
        .collect();
    (start, nbrs)
}

#[derive(PartialEq)]
struct Item(f64, usize);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Item {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on distance, then index.
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Dijkstra from `source`, lowering `dist` only where the new path is shorter.
fn relax_from(source: usize, dist: &mut [f64], start: &[usize], nbrs: &[(u32, f64)]) {
    let mut heap = BinaryHeap::new();
    dist[source] = 0.0;
    heap.push(Item(0.0, source));
    while let Some(Item(d, v)) = heap.pop() {
        if d > dist[v] {
            continue;
        }
        for &(w, l) in &nbrs[start[v]..start[v + 1]] {
            let nd = d + l;
            if nd < dist[w as usize] {
                dist[w as usize] = nd;
                heap.push(Item(nd, w as usize));
            }
        }
    }
}
