//! Smoothing of a continuous map `T: M → N` by projected Laplacian steps, to build a
//! continuous initial map for the flow from a discontinuous one (a nearest-neighbour or
//! ZoomOut vertex map, or its precise projection).
//!
//! One step moves every image point towards the mean image of its neighbours in M and puts
//! it back on N:
//!
//! ```text
//! y_i ← Proj_N((1 − μ) y_i + μ · mean_{j ~ i} y_j)
//! ```
//!
//! with `y_i = T(x_i) ∈ R³`, `j ~ i` the edges of M and `Proj_N` the closest point of N near
//! the current image ([`FlowMesh::closest_point_near`]: a greedy walk over the vertices of N
//! from the corners of the image's face, then the exact closest point over the faces of the
//! 2-ring of the vertex it stops at). Repeated steps remove the folds and outliers of a vertex
//! map (isolated wrong images are pulled to their neighbours' images) while the projection
//! keeps the points on N; they also shrink the map slightly towards its smooth part, so a few
//! steps (5–20) are used.
//!
//! There is no guarantee of a homeomorphism: the number of flipped image triangles
//! ([`crate::map_quality`]) says how far the result is from one.

use crate::basis::dot;
use crate::error::{Error, Result};
use crate::mesh::{FlowMesh, SurfaceMap, SurfacePoint};
use rayon::prelude::*;

/// Options of [`smooth_map`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmoothConfig {
    /// Number of projected Laplacian steps (default 10).
    pub iterations: usize,
    /// The step μ in (0, 1] (default 0.5).
    pub step: f64,
}

impl Default for SmoothConfig {
    fn default() -> Self {
        Self { iterations: 10, step: 0.5 }
    }
}

/// Smooths `map` (one image per vertex of the source M, whose triangles are `source_faces`)
/// by projected Laplacian steps on the target N (module docs).
///
/// # Errors
/// [`Error::SizeMismatch`] when a source face refers to a vertex beyond the map,
/// [`Error::InvalidParameter`] for a step outside (0, 1].
pub fn smooth_map(
    map: &SurfaceMap,
    source_faces: &[[u32; 3]],
    target: &FlowMesh,
    config: &SmoothConfig,
) -> Result<SurfaceMap> {
    if !(config.step > 0.0 && config.step <= 1.0) {
        return Err(Error::InvalidParameter { name: "step", value: config.step, expected: "in (0, 1]" });
    }
    let n = map.len();
    if let Some(f) = source_faces.iter().find(|f| f.iter().any(|&v| v as usize >= n)) {
        return Err(Error::SizeMismatch {
            operation: "smooth_map",
            left: "source face vertex",
            left_size: f.iter().max().copied().unwrap_or(0).to_string(),
            right: "map points",
            right_size: n.to_string(),
        });
    }
    let neighbours = adjacency(n, source_faces);
    let mut points = map.points().to_vec();
    for _ in 0..config.iterations {
        let y: Vec<[f64; 3]> = points.iter().map(|p| target.position(p)).collect();
        points = points
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                let nb = &neighbours[i];
                if nb.is_empty() {
                    return *p;
                }
                let mut mean = [0.0; 3];
                for &j in nb {
                    for d in 0..3 {
                        mean[d] += y[j as usize][d];
                    }
                }
                let x: [f64; 3] = std::array::from_fn(|d| {
                    (1.0 - config.step) * y[i][d] + config.step * mean[d] / nb.len() as f64
                });
                target.closest_point_near(x, p)
            })
            .collect();
    }
    SurfaceMap::new(points, target)
}

/// The vertex neighbours of every vertex of M (sorted, without repeats).
fn adjacency(n: usize, faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut nb = vec![Vec::new(); n];
    for f in faces {
        for c in 0..3 {
            let (a, b) = (f[c], f[(c + 1) % 3]);
            if a != b {
                nb[a as usize].push(b);
                nb[b as usize].push(a);
            }
        }
    }
    for l in &mut nb {
        l.sort_unstable();
        l.dedup();
    }
    nb
}

impl FlowMesh {
    /// The closest point of the mesh to `x`, searched near the surface point `near`: a greedy
    /// walk over vertices (from the corners of `near`'s face to the neighbour closest to `x`,
    /// while it gets closer), then the exact closest point over the faces of the 2-ring of the
    /// vertex reached. Exact when the closest point lies in that neighbourhood (x near the
    /// surface and near `near`); a local minimum of the distance otherwise.
    #[must_use]
    pub fn closest_point_near(&self, x: [f64; 3], near: &SurfacePoint) -> SurfacePoint {
        let d2 = |v: u32| {
            let p = self.positions[v as usize];
            let e = [p[0] - x[0], p[1] - x[1], p[2] - x[2]];
            dot(e, e)
        };
        let face = self.faces[near.face as usize];
        let mut v = face.into_iter().min_by(|&a, &b| d2(a).total_cmp(&d2(b))).unwrap_or(face[0]);
        let mut best = d2(v);
        loop {
            let mut next = None;
            for &(f, _) in self.faces_around(v) {
                for &w in &self.faces[f as usize] {
                    let d = d2(w);
                    if d < best {
                        best = d;
                        next = Some(w);
                    }
                }
            }
            match next {
                Some(w) => v = w,
                None => break,
            }
        }
        // Faces of the 2-ring of v.
        let mut candidates: Vec<u32> = Vec::new();
        for &(f, _) in self.faces_around(v) {
            for &w in &self.faces[f as usize] {
                candidates.extend(self.faces_around(w).iter().map(|&(g, _)| g));
            }
        }
        candidates.sort_unstable();
        candidates.dedup();
        let mut out = SurfacePoint { face: near.face, bary: [1.0 / 3.0; 3] };
        let mut out_d = f64::INFINITY;
        for t in candidates {
            let f = self.faces[t as usize];
            let [a, b, c] = f.map(|i| self.positions[i as usize]);
            let (bary, d) = closest_on_triangle(x, a, b, c);
            if d < out_d {
                out_d = d;
                out = SurfacePoint { face: t, bary };
            }
        }
        out
    }
}

/// The closest point of triangle (a, b, c) to p: barycentric coordinates and squared distance
/// (Ericson, "Real-Time Collision Detection", §5.1.5).
fn closest_on_triangle(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> ([f64; 3], f64) {
    let sub = |u: [f64; 3], v: [f64; 3]| [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    let bary = if d1 <= 0.0 && d2 <= 0.0 {
        [1.0, 0.0, 0.0]
    } else {
        let bp = sub(p, b);
        let d3 = dot(ab, bp);
        let d4 = dot(ac, bp);
        if d3 >= 0.0 && d4 <= d3 {
            [0.0, 1.0, 0.0]
        } else {
            let vc = d1 * d4 - d3 * d2;
            if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
                let v = d1 / (d1 - d3);
                [1.0 - v, v, 0.0]
            } else {
                let cp = sub(p, c);
                let d5 = dot(ab, cp);
                let d6 = dot(ac, cp);
                if d6 >= 0.0 && d5 <= d6 {
                    [0.0, 0.0, 1.0]
                } else {
                    let vb = d5 * d2 - d1 * d6;
                    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
                        let w = d2 / (d2 - d6);
                        [1.0 - w, 0.0, w]
                    } else {
                        let va = d3 * d6 - d5 * d4;
                        if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
                            let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
                            [0.0, 1.0 - w, w]
                        } else {
                            let denom = va + vb + vc;
                            if denom > 0.0 {
                                let v = vb / denom;
                                let w = vc / denom;
                                [1.0 - v - w, v, w]
                            } else {
                                [1.0, 0.0, 0.0]
                            }
                        }
                    }
                }
            }
        }
    };
    let q: [f64; 3] = std::array::from_fn(|d| bary[0] * a[d] + bary[1] * b[d] + bary[2] * c[d]);
    let e = sub(p, q);
    (bary.map(|x: f64| x.max(0.0)), dot(e, e))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use opsurf_mesh_io::generate::icosphere;

    #[test]
    fn closest_point_on_a_triangle_is_exact() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let (bary, d) = closest_on_triangle([0.25, 0.25, 2.0], a, b, c);
        assert!((bary[0] - 0.5).abs() < 1e-15 && (bary[1] - 0.25).abs() < 1e-15 && (d - 4.0).abs() < 1e-14);
        let (bary, d) = closest_on_triangle([2.0, -1.0, 0.0], a, b, c);
        assert_eq!(bary, [0.0, 1.0, 0.0]);
        assert!((d - 2.0).abs() < 1e-14);
        let (bary, _) = closest_on_triangle([1.0, 1.0, 0.0], a, b, c);
        assert!((bary[1] - 0.5).abs() < 1e-15 && (bary[2] - 0.5).abs() < 1e-15);
    }

    #[test]
    fn smoothing_fixes_isolated_wrong_images_and_keeps_the_identity() {
        let tri = icosphere(3);
        let mesh = FlowMesh::new(&tri).unwrap();
        let id = SurfaceMap::identity(&mesh).unwrap();
        let config = SmoothConfig { iterations: 3, step: 0.5 };
        let smoothed = smooth_map(&id, tri.faces(), &mesh, &config).unwrap();
        let move_of = |a: &SurfaceMap, b: &SurfaceMap| -> Vec<f64> {
            a.positions(&mesh)
                .iter()
                .zip(b.positions(&mesh))
                .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
                .collect()
        };
        // The identity of a uniform sphere barely moves (the umbrella mean is close to the
        // vertex, and the projection puts it back on the sphere).
        let moved = move_of(&id, &smoothed);
        assert!(
            moved.iter().fold(0.0f64, |a, &b| a.max(b)) < 0.02,
            "{:?}",
            moved.iter().fold(0.0f64, |a, &b| a.max(b))
        );
        // Send every 17th vertex to the vertex nearest its image under a rotation by 0.8 rad
        // about the x axis: smoothing pulls them back near their origin.
        let (c, s) = (0.8f64.cos(), 0.8f64.sin());
        let nearest = |x: [f64; 3]| {
            (0..tri.n_vertices())
                .min_by(|&a, &b| {
                    let (p, q) = (tri.positions()[a], tri.positions()[b]);
                    dot(q, x).total_cmp(&dot(p, x))
                })
                .unwrap() as u32
        };
        let mut vertices: Vec<u32> = (0..tri.n_vertices() as u32).collect();
        let wrong: Vec<usize> = (0..tri.n_vertices()).step_by(17).collect();
        for &v in &wrong {
            let p = tri.positions()[v];
            vertices[v] = nearest([p[0], c * p[1] - s * p[2], s * p[1] + c * p[2]]);
        }
        let noisy = SurfaceMap::from_vertices(&vertices, &mesh).unwrap();
        let fixed = smooth_map(&noisy, tri.faces(), &mesh, &SmoothConfig::default()).unwrap();
        let before = move_of(&noisy, &id);
        let after = move_of(&fixed, &id);
        let mean = |d: &[f64], rows: &[usize]| rows.iter().map(|&r| d[r]).sum::<f64>() / rows.len() as f64;
        assert!(mean(&before, &wrong) > 0.4, "{}", mean(&before, &wrong));
        assert!(
            mean(&after, &wrong) < 0.25 * mean(&before, &wrong),
            "wrong images after smoothing: {} (before {})",
            mean(&after, &wrong),
            mean(&before, &wrong)
        );
        let q_noisy = crate::map_quality(tri.positions(), tri.faces(), &mesh, &noisy).unwrap();
        let q_fixed = crate::map_quality(tri.positions(), tri.faces(), &mesh, &fixed).unwrap();
        assert!(q_fixed.flipped_faces < q_noisy.flipped_faces / 4, "{q_noisy:?} {q_fixed:?}");
    }
}
