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
        let max = match &adjacency {
            None => lower_to_squared_distance(&mut dist, &coords, p[next]),
            Some((start_idx, nbrs)) => {
                relax_from(next, &mut dist, start_idx, nbrs);
                maximum(&dist)
            }
        };
        next = farthest_untaken(&dist, &taken, max);
    }
    Ok(samples)
}

/// Lanes of the vectorised passes over the vertices.
const LANES: usize = 8;

/// Lowers each `dist[v]` to the squared distance from vertex `v` (coordinates `xs, ys, zs`) to
/// `q` where that is smaller, and returns the largest updated value: the update and the
/// maximum in one vectorisable pass.
fn lower_to_squared_distance(dist: &mut [f64], coords: &[Vec<f64>; 3], q: [f64; 3]) -> f64 {
    let [xs, ys, zs] = coords;
    let lower = |d: &mut f64, x: f64, y: f64, z: f64| {
        let e = (x - q[0]) * (x - q[0]) + (y - q[1]) * (y - q[1]) + (z - q[2]) * (z - q[2]);
        *d = if e < *d { e } else { *d };
        *d
    };
    let body = dist.len() - dist.len() % LANES;
    let (head, tail) = dist.split_at_mut(body);
    let mut acc = [f64::NEG_INFINITY; LANES];
    let chunks = xs.chunks_exact(LANES).zip(ys.chunks_exact(LANES)).zip(zs.chunks_exact(LANES));
    for (d, ((x, y), z)) in head.chunks_exact_mut(LANES).zip(chunks) {
        for l in 0..LANES {
            let v = lower(&mut d[l], x[l], y[l], z[l]);
            acc[l] = if v > acc[l] { v } else { acc[l] };
        }
    }
    let mut max = acc.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for (i, d) in tail.iter_mut().enumerate() {
        max = max.max(lower(d, xs[body + i], ys[body + i], zs[body + i]));
    }
    max
}

/// The largest entry of `dist` (vectorised).
fn maximum(dist: &[f64]) -> f64 {
    let mut acc = [f64::NEG_INFINITY; LANES];
    let chunks = dist.chunks_exact(LANES);
    let tail = chunks.remainder();
    for c in chunks {
        for l in 0..LANES {
            acc[l] = if c[l] > acc[l] { c[l] } else { acc[l] };
        }
    }
    tail.iter().chain(&acc).copied().fold(f64::NEG_INFINITY, f64::max)
}

/// The vertex of largest `dist` (whose value is `max`) that is not taken, the smallest index
/// on ties. Every taken vertex is at distance 0 from itself, so when the maximum is positive
/// its first occurrence is not taken; a zero maximum (only duplicates of samples left) falls
/// back to the first vertex not taken.
fn farthest_untaken(dist: &[f64], taken: &[bool], max: f64) -> usize {
    match dist.iter().position(|&d| d == max) {
        Some(v) if !taken[v] => v,
        _ => taken.iter().position(|&t| !t).unwrap_or(0),
    }
}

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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use opsurf_mesh_io::generate::perturbed_icosphere;

    /// Farthest-point sampling by its definition: the squared distance of every vertex to
    /// every sample so far, the largest (smallest index on ties) next.
    fn naive_euclidean(mesh: &TriMesh, s: usize, start: u32) -> Vec<u32> {
        let p = mesh.positions();
        let sq = |a: [f64; 3], b: [f64; 3]| (0..3).map(|c| (a[c] - b[c]) * (a[c] - b[c])).sum::<f64>();
        let mut samples = vec![start];
        while samples.len() < s {
            let d = |v: usize| samples.iter().map(|&t| sq(p[v], p[t as usize])).fold(f64::INFINITY, f64::min);
            let best = (0..p.len()).fold(0, |b, v| if d(v) > d(b) { v } else { b });
            samples.push(best as u32);
        }
        samples
    }

    #[test]
    fn euclidean_sampling_follows_its_definition() {
        // 642 vertices: not a multiple of the lane count, so the tail is exercised.
        let mesh = perturbed_icosphere(3, 0.3, 5);
        assert_ne!(mesh.n_vertices() % LANES, 0);
        for start in [0, 17, 641] {
            let fast = farthest_point_sampling(&mesh, 60, FpsMetric::Euclidean, start).unwrap();
            assert_eq!(fast, naive_euclidean(&mesh, 60, start), "start {start}");
        }
    }

    #[test]
    fn every_vertex_once_when_all_are_asked() {
        let mesh = perturbed_icosphere(1, 0.2, 3);
        for metric in [FpsMetric::Euclidean, FpsMetric::EdgeGraph] {
            let mut all = farthest_point_sampling(&mesh, mesh.n_vertices() + 5, metric, 3).unwrap();
            assert_eq!(all.len(), mesh.n_vertices());
            all.sort_unstable();
            assert_eq!(all, (0..mesh.n_vertices() as u32).collect::<Vec<_>>());
        }
    }
}
