//! Simple quality measures of a continuous map that need only the meshes: orientation flips
//! of the image triangles and the edge-length continuity (Euclidean, as a proxy for the
//! geodesic one of spec §7.1).

use crate::basis::{cross, dot};
use crate::error::{Error, Result};
use crate::mesh::{FlowMesh, SurfaceMap};
use rayon::prelude::*;

/// Orientation and continuity of a map `T: M → N`.
#[derive(Clone, Debug, PartialEq)]
pub struct MapQuality {
    /// Source faces whose image triangle is oriented against the target surface (the normal of
    /// `(T(x_i), T(x_j), T(x_k))` has a negative dot product with the sum of the target's
    /// smooth normals at the three images, [`FlowMesh::smooth_normal`]). An orientation-preserving map between consistently oriented meshes has
    /// none; an orientation-reversing one (a symmetry) has nearly all.
    pub flipped_faces: usize,
    /// Source faces whose image has zero area (collapsed); not counted as flipped.
    pub collapsed_faces: usize,
    /// Number of source faces.
    pub n_faces: usize,
    /// Mean over source edges of `|T(x_i) − T(x_j)| / |x_i − x_j|` (Euclidean).
    pub continuity: f64,
    /// Mean over source edges of `| |T(x_i) − T(x_j)| / |x_i − x_j| − 1 |`, the Euclidean
    /// edge-length distortion (0 for an isometry; meaningful when M and N have the same scale).
    pub mean_distortion: f64,
    /// Largest such ratio.
    pub max_stretch: f64,
}

/// Measures [`MapQuality`] of `map` from the source mesh (positions and faces of M) into
/// `target`.
///
/// # Errors
/// [`Error::SizeMismatch`] when the map does not have one point per source vertex.
pub fn map_quality(
    source_positions: &[[f64; 3]],
    source_faces: &[[u32; 3]],
    target: &FlowMesh,
    map: &SurfaceMap,
) -> Result<MapQuality> {
    if map.len() != source_positions.len() {
        return Err(Error::SizeMismatch {
            operation: "map_quality",
            left: "map points",
            left_size: map.len().to_string(),
            right: "source vertices",
            right_size: source_positions.len().to_string(),
        });
    }
    let x = map.positions(target);
    let orientation = orientations_at(source_faces, target, map, &x)?;
    let flipped = orientation.iter().filter(|&&o| o == FaceOrientation::Flipped).count();
    let collapsed = orientation.iter().filter(|&&o| o == FaceOrientation::Collapsed).count();
    let mut sum = 0.0;
    let mut distortion = 0.0;
    let mut count = 0usize;
    let mut max_stretch: f64 = 0.0;
    for f in source_faces {
        let [i, j, k] = f.map(|v| v as usize);
        for (p, q) in [(i, j), (j, k), (k, i)] {
            let d0 = norm(sub(source_positions[p], source_positions[q]));
            if d0 > 0.0 {
                let r = norm(sub(x[p], x[q])) / d0;
                sum += r;
                distortion += (r - 1.0).abs();
                count += 1;
                max_stretch = max_stretch.max(r);
            }
        }
    }
    Ok(MapQuality {
        flipped_faces: flipped,
        collapsed_faces: collapsed,
        n_faces: source_faces.len(),
        continuity: if count > 0 { sum / count as f64 } else { 0.0 },
        mean_distortion: if count > 0 { distortion / count as f64 } else { 0.0 },
        max_stretch,
    })
}

/// The orientation of one image triangle (see [`face_orientations`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FaceOrientation {
    /// The image triangle agrees with the target's orientation.
    Kept,
    /// The image triangle is oriented against the target surface.
    Flipped,
    /// The image triangle has zero area.
    Collapsed,
}

/// The orientation of every image triangle `(T(x_i), T(x_j), T(x_k))` of the source faces
/// under `map`: its normal against the sum of the target's smooth normals at the three images
/// (the test of [`MapQuality::flipped_faces`]). Only the source connectivity is needed.
///
/// # Errors
/// [`Error::SizeMismatch`] when a face refers to a vertex the map lacks,
/// [`Error::FaceOutOfRange`] for a point on a face the target lacks.
pub fn face_orientations(
    source_faces: &[[u32; 3]],
    target: &FlowMesh,
    map: &SurfaceMap,
) -> Result<Vec<FaceOrientation>> {
    for (i, p) in map.points().iter().enumerate() {
        if p.face as usize >= target.n_faces() {
            return Err(Error::FaceOutOfRange { point: i, face: p.face, n_faces: target.n_faces() });
        }
    }
    orientations_at(source_faces, target, map, &map.positions(target))
}

fn orientations_at(
    source_faces: &[[u32; 3]],
    target: &FlowMesh,
    map: &SurfaceMap,
    x: &[[f64; 3]],
) -> Result<Vec<FaceOrientation>> {
    let pts = map.points();
    if let Some(&v) = source_faces.iter().flatten().find(|&&v| v as usize >= pts.len()) {
        return Err(Error::SizeMismatch {
            operation: "face orientations",
            left: "source face vertex",
            left_size: v.to_string(),
            right: "map points",
            right_size: pts.len().to_string(),
        });
    }
    Ok(source_faces
        .par_iter()
        .with_min_len(1024)
        .map(|f| {
            let [i, j, k] = f.map(|v| v as usize);
            let a = sub(x[j], x[i]);
            let b = sub(x[k], x[i]);
            let n = cross(a, b);
            let mut reference = [0.0; 3];
            for &v in &[i, j, k] {
                let nv = target.smooth_normal(&pts[v]);
                let len = dot(nv, nv).sqrt();
                if len > 0.0 {
                    for d in 0..3 {
                        reference[d] += nv[d] / len;
                    }
                }
            }
            let scale = dot(a, a).max(dot(b, b));
            if dot(n, n).sqrt() <= 1e-14 * scale {
                FaceOrientation::Collapsed
            } else if dot(n, reference) < 0.0 {
                FaceOrientation::Flipped
            } else {
                FaceOrientation::Kept
            }
        })
        .collect())
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
