//! Fixtures shared by the integration tests of this crate.
#![allow(dead_code, clippy::unwrap_used)]

use faer::{Mat, MatRef};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::{grid, octahedron, perturbed_icosphere};

/// A deterministic pseudo-random number in [0, 1) (splitmix64 of `seed`, `i`).
pub(crate) fn rand01(seed: u64, i: u64) -> f64 {
    let mut z = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(i.wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// A deterministic random permutation of 0..n (Fisher–Yates).
pub(crate) fn permutation(n: usize, seed: u64) -> Vec<u32> {
    let mut p: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        let j = (rand01(seed, i as u64) * (i + 1) as f64) as usize;
        p.swap(i, j.min(i));
    }
    p
}

/// The generic fixtures of spec §9 with their names.
pub(crate) fn fixtures() -> Vec<(&'static str, TriMesh)> {
    vec![
        ("perturbed icosphere 1", perturbed_icosphere(1, 0.15, 3)),
        ("perturbed icosphere 2", perturbed_icosphere(2, 0.1, 5)),
        ("octahedron", octahedron()),
        ("grid zigzag", bumpy(grid(6, 6, 1.0, 1.0, true))),
        ("grid regular", bumpy(grid(6, 6, 1.0, 1.0, false))),
    ]
}

/// A grid lifted by a smooth bump (non-planar, generic).
pub(crate) fn bumpy(m: TriMesh) -> TriMesh {
    let p = m
        .positions()
        .iter()
        .map(|p| [p[0], p[1], 0.2 * (3.0 * p[0]).sin() * (2.0 * p[1] + 0.3).cos()])
        .collect();
    m.with_positions(p).unwrap()
}

/// Maps positions by `f`.
pub(crate) fn deform(m: &TriMesh, f: impl Fn([f64; 3]) -> [f64; 3]) -> TriMesh {
    m.with_positions(m.positions().iter().map(|&p| f(p)).collect()).unwrap()
}

/// A rigid motion: rotation about an oblique axis plus a translation.
pub(crate) fn rigid(p: [f64; 3]) -> [f64; 3] {
    let (c, s) = (0.7f64.cos(), 0.7f64.sin());
    let q = [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]];
    let (c2, s2) = (0.4f64.cos(), 0.4f64.sin());
    [q[0] + 0.3, c2 * q[1] - s2 * q[2] - 1.2, s2 * q[1] + c2 * q[2] + 2.0]
}

/// A non-isometric smooth deformation (anisotropic scaling + twist).
pub(crate) fn stretch(p: [f64; 3]) -> [f64; 3] {
    let a = 0.5 * p[2];
    let (c, s) = (a.cos(), a.sin());
    [1.3 * (c * p[0] - s * p[1]), 0.9 * (s * p[0] + c * p[1]), 1.1 * p[2] + 0.1 * p[0] * p[0]]
}

/// Relabels the vertices of `m`: new vertex `perm[i]` is old vertex i. Returns the mesh and
/// the vertex map from the new mesh to the old one (`T[new] = old`).
pub(crate) fn relabel(m: &TriMesh, perm: &[u32]) -> (TriMesh, Vec<u32>) {
    let n = m.n_vertices();
    let mut pos = vec![[0.0; 3]; n];
    let mut back = vec![0u32; n];
    for (old, &new) in perm.iter().enumerate() {
        pos[new as usize] = m.positions()[old];
        back[new as usize] = old as u32;
    }
    let faces = m.faces().iter().map(|f| f.map(|i| perm[i as usize])).collect();
    (TriMesh::new(pos, faces).unwrap(), back)
}

/// `max |A − B| / max(|B|, 1)`.
pub(crate) fn max_diff(A: MatRef<'_, f64>, B: MatRef<'_, f64>) -> f64 {
    assert_eq!(A.shape(), B.shape());
    let mut d = 0.0f64;
    let mut s = 1.0f64;
    for j in 0..A.ncols() {
        for i in 0..A.nrows() {
            d = d.max((A[(i, j)] - B[(i, j)]).abs());
            s = s.max(B[(i, j)].abs());
        }
    }
    d / s
}

/// The dense matrix of a sparse one.
pub(crate) fn dense(S: &faer::sparse::SparseColMat<usize, f64>) -> Mat<f64> {
    S.to_dense()
}
