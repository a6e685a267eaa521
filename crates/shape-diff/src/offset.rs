//! Offset surfaces `X_t = X + t N` and the extrinsic shape differences `V^E`, `R^E`
//! (thesis ch. 7.5.2, spec §3.6).
//!
//! **Normal rule** (the only one, used for source, target and reconstruction alike): unit
//! area-weighted vertex normals `N_i ∝ Σ_{T∋i} (x_1 − x_0) × (x_2 − x_0)` of the mesh's own
//! face orientation ([`opsurf_fem_operators::vertex_normals`] with
//! [`VertexNormalWeighting::Area`]). Changing the rule between shapes adds spurious extrinsic
//! differences (spec §8.4).
//!
//! **Offset distance**: one global `t = τ · (mean edge length of the base)` ([`OffsetRule`],
//! default τ = 0.2). A face is inverted when its offset normal points against its original
//! normal (`n_T · n_T(t) ≤ 0`, which happens when t exceeds the local radius of curvature);
//! [`offset_collection`] halves t until no face of any shape inverts.
//!
//! Continuous reference (spec §3.6): `dA_t = (1 + 2tH + t²K) dA`, so for a sphere of radius r
//! with outward normals every area grows by `(1 + t/r)²`.

use crate::error::{Error, Result};
use crate::sd::{FullShapeDifference, SdKind, full_basis};
use crate::topology::SurfaceOperators;
use opsurf_fem_operators::{VertexNormalWeighting, vertex_normals};
use opsurf_fmap::PointMap;
use opsurf_mesh_io::TriMesh;

/// How the offset distance t is chosen: `t = tau · mean edge length` of the base shape, halved
/// at most `max_halvings` times while an offset face inverts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffsetRule {
    /// τ, the offset distance in units of the mean edge length (default 0.2; spec §3.6
    /// suggests 0.1–0.5).
    pub tau: f64,
    /// How many times t may be halved to avoid inverted faces (default 8: real scans have a few
    /// faces whose vertex normals disagree strongly, which invert already at t ≈ 0.01 of an
    /// edge).
    pub max_halvings: u32,
}

impl Default for OffsetRule {
    fn default() -> Self {
        Self { tau: 0.2, max_halvings: 8 }
    }
}

impl OffsetRule {
    /// `t = τ · mean edge length` of `mesh` (each edge counted once per incident face).
    ///
    /// # Errors
    /// [`Error::BadOffset`] when τ is not positive and finite or the mesh has no face.
    pub fn distance(&self, mesh: &TriMesh) -> Result<f64> {
        if !(self.tau.is_finite() && self.tau > 0.0) {
            return Err(Error::BadOffset { name: "tau", value: self.tau });
        }
        let p = mesh.positions();
        let (mut sum, mut count) = (0.0, 0usize);
        for f in mesh.faces() {
            for c in 0..3 {
                let (a, b) = (p[f[c] as usize], p[f[(c + 1) % 3] as usize]);
                sum += ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
                count += 1;
            }
        }
        if count == 0 {
            return Err(Error::BadOffset { name: "mean edge length", value: 0.0 });
        }
        Ok(self.tau * sum / count as f64)
    }
}

/// An offset surface: the mesh `X + t N` with the same faces, the distance t and the unit
/// vertex normals N used.
#[derive(Clone, Debug)]
pub struct OffsetSurface {
    /// The offset mesh `X_t = X + t N` (same connectivity).
    pub mesh: TriMesh,
    /// The offset distance t.
    pub t: f64,
    /// The unit area-weighted vertex normals N of the original mesh (n × 3).
    pub normals: Vec<[f64; 3]>,
    /// The smallest `n_T · n_T(t) / (|n_T| |n_T(t)|)` over faces (1 for a uniform offset of a
    /// plane; ≤ 0 would be an inverted face).
    pub min_normal_cosine: f64,
}

/// Facts about the choice of t in [`offset_collection`].
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct OffsetInfo {
    /// `τ · mean edge length` of the base, before any halving.
    pub t_initial: f64,
    /// The distance used.
    pub t: f64,
    /// How many times t was halved.
    pub halvings: u32,
}

/// Unit area-weighted vertex normals, the crate's single normal rule.
///
/// # Errors
/// [`Error::ZeroNormal`] for a vertex in no face of positive area.
pub fn normals(mesh: &TriMesh) -> Result<Vec<[f64; 3]>> {
    let n = vertex_normals(mesh, VertexNormalWeighting::Area);
    if let Some(vertex) = n.iter().position(|v| v.iter().all(|&c| c == 0.0)) {
        return Err(Error::ZeroNormal { vertex });
    }
    Ok(n)
}

/// The offset `X + t N` of `mesh` by the distance t.
///
/// # Errors
/// [`Error::BadOffset`] for a non-finite t, [`Error::ZeroNormal`],
/// [`Error::InvertedOffsetFace`] for the first face whose normal flips.
pub fn offset_mesh(mesh: &TriMesh, t: f64) -> Result<OffsetSurface> {
    if !t.is_finite() {
        return Err(Error::BadOffset { name: "t", value: t });
    }
    let normals = normals(mesh)?;
    let pos: Vec<[f64; 3]> = mesh
        .positions()
        .iter()
        .zip(&normals)
        .map(|(p, n)| [p[0] + t * n[0], p[1] + t * n[1], p[2] + t * n[2]])
        .collect();
    let offset = mesh.with_positions(pos)?;
    let mut min_cos = f64::INFINITY;
    for (face, f) in mesh.faces().iter().enumerate() {
        let a = cross(mesh.positions(), *f);
        let b = cross(offset.positions(), *f);
        let (na, nb) = (norm(a), norm(b));
        if na == 0.0 {
            continue;
        }
        let dot = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (na * nb.max(f64::MIN_POSITIVE));
        if !(dot > 0.0) {
            return Err(Error::InvertedOffsetFace { face, t, dot });
        }
        min_cos = min_cos.min(dot);
    }
    Ok(OffsetSurface { mesh: offset, t, normals, min_normal_cosine: min_cos })
}

/// Offsets every shape of a collection by the same distance t, chosen by `rule` from the first
/// shape (the base): `t = τ · mean edge length`, halved while any offset face inverts.
///
/// # Errors
/// [`Error::BadSize`] for an empty collection; [`Error::InvertedOffsetFace`] when t is still
/// too large after `max_halvings`; as [`offset_mesh`].
pub fn offset_collection(shapes: &[&TriMesh], rule: &OffsetRule) -> Result<(Vec<OffsetSurface>, OffsetInfo)> {
    let base =
        shapes.first().ok_or(Error::BadSize { what: "shapes to offset", requested: 1, available: 0 })?;
    let t_initial = rule.distance(base)?;
    let mut t = t_initial;
    let mut halvings = 0;
    loop {
        match shapes.iter().map(|m| offset_mesh(m, t)).collect::<Result<Vec<_>>>() {
            Ok(v) => return Ok((v, OffsetInfo { t_initial, t, halvings })),
            Err(Error::InvertedOffsetFace { .. }) if halvings < rule.max_halvings => {
                t *= 0.5;
                halvings += 1;
            }
            Err(e) => return Err(e),
        }
    }
}

/// The extrinsic shape difference of kind `kind` (`Area` gives `V^E`, `ConformalL2` gives `R^E`,
/// `ConformalRustamov` the offset D_C) between the offset surfaces of M and N through `T_NM`:
/// `V^E = A_{M_t}⁻¹ Fᵀ A_{N_t} F`, `R^E = A_{M_t}⁻¹ Fᵀ W_{N_t} F` (full basis; reduce it with
/// [`FullShapeDifference::project_general`] in the base's basis, which is not
/// A_{M_t}-orthonormal).
///
/// # Errors
/// [`Error::BadOffset`] when the two offsets use different t; as [`full_basis`].
pub fn extrinsic(
    kind: SdKind,
    source: &OffsetSurface,
    target: &OffsetSurface,
    T_NM: &PointMap,
) -> Result<FullShapeDifference> {
    if source.t != target.t {
        return Err(Error::BadOffset { name: "target t (differs from the source t)", value: target.t });
    }
    let M = SurfaceOperators::from_mesh(&source.mesh)?;
    let N = SurfaceOperators::from_mesh(&target.mesh)?;
    full_basis(kind, &M, &N, T_NM)
}

fn cross(p: &[[f64; 3]], f: [u32; 3]) -> [f64; 3] {
    let (a, b, c) = (p[f[0] as usize], p[f[1] as usize], p[f[2] as usize]);
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}
