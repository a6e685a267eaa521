//! Global extrinsic reconstruction from truncated operators (spec §3.10):
//! ```text
//! E(X) = Σ_O w_O ‖Y_Oᵀ O(X) Y_O − O*‖²_F,   O ∈ {A, W, A_t, W_t},   w_O = 1/‖O*‖²_F
//! ```
//! with `A_t = A(X + t N(X))`, `W_t` likewise, minimised by Levenberg–Marquardt with the
//! analytic, matrix-free Jacobian (through squared lengths, Heron areas and the vertex
//! normals; see [`crate::geom`]) from the base shape, multi-resolution in k: the terms are
//! matched with their first k basis functions for k = k₁ < k₂ < … < K, each level starting
//! from the previous solution. For source-truncated operators in an A_M-orthonormal basis the
//! leading k × k block of the K × K operator is exactly the operator at k, so one set of
//! operators serves every level.

use crate::error::{Error, Result};
use crate::geom::Geometry;
use crate::gn::{Linearized, LmInfo, LmOptions, levenberg_marquardt};
use crate::topology::{Topology, project, symmetrize};
use faer::{Mat, MatRef};
use rayon::prelude::*;

/// Which operator a term matches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum TermKind {
    /// The FEM mass A (area-based shape difference `V = Yᵀ A_N Y`).
    Area,
    /// The cotangent stiffness W (L²-referenced conformal difference `R = Yᵀ W_N Y`).
    Conformal,
}

/// One operator to match: `Yᵀ O(X + t N(X)) Y ≈ target`.
#[derive(Clone, Copy, Debug)]
pub struct OperatorTerm<'a> {
    /// Area or conformal.
    pub kind: TermKind,
    /// Offset distance t (0 for the intrinsic operators).
    pub offset: f64,
    /// The basis Y (n × K): `F Φ_M` for intrinsic terms; for offset terms the basis in which
    /// the offset operators were expressed (e.g. the offset base's eigenfunctions).
    pub basis: MatRef<'a, f64>,
    /// The target operator (K × K).
    pub target: MatRef<'a, f64>,
}

/// Options of [`reconstruct`].
#[derive(Clone, Debug)]
pub struct GlobalOptions {
    /// The k schedule (each ≤ the terms' K); empty (default): `K/4, K/2, K` (those ≥ 5).
    pub levels: Vec<usize>,
    /// Levenberg–Marquardt options per level.
    pub lm: LmOptions,
}

impl Default for GlobalOptions {
    fn default() -> Self {
        Self {
            levels: Vec::new(),
            lm: LmOptions { max_iterations: 30, max_cg: 60, cg_tol: 1e-6, ..LmOptions::default() },
        }
    }
}

/// Per-level report.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelInfo {
    /// k of this level.
    pub k: usize,
    /// Solver report.
    pub lm: LmInfo,
    /// `‖Yᵀ O(X) Y − O*‖_F / ‖O*‖_F` per term at the end of the level.
    pub term_residuals: Vec<f64>,
}

/// Result of [`reconstruct`].
#[derive(Clone, Debug)]
pub struct Reconstruction {
    /// The reconstructed positions (n).
    pub positions: Vec<[f64; 3]>,
    /// One report per level.
    pub levels: Vec<LevelInfo>,
}

/// Progress of [`reconstruct`]: (level index, number of levels, k, LM iteration, cost).
pub type GlobalProgress<'a> = &'a mut dyn FnMut(usize, usize, usize, usize, f64);

struct Term<'a> {
    kind: TermKind,
    geo: usize,
    Y: MatRef<'a, f64>,
    T: Mat<f64>,
    sw: f64,
}

struct GlobalLin<'a> {
    geos: Vec<Geometry<'a>>,
    terms: &'a [Term<'a>],
    r: Vec<f64>,
}

fn op_of(topo: &Topology, kind: TermKind, a: &[f64], w: &[f64]) -> faer::sparse::SparseColMat<usize, f64> {
    match kind {
        TermKind::Area => topo.mass_from_areas(a),
        TermKind::Conformal => topo.stiffness_from_weights(w),
    }
}

impl Linearized for GlobalLin<'_> {
    fn residual(&self) -> &[f64] {
        &self.r
    }

    fn jv(&self, v: &[f64]) -> Vec<f64> {
        let dX: Vec<[f64; 3]> = v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let d: Vec<(Vec<f64>, Vec<f64>)> =
            self.geos.iter().map(|g| g.d_area_weights(&g.d_lengths(&dX))).collect();
        let mut out = Vec::with_capacity(self.r.len());
        for t in self.terms {
            let topo = self.geos[t.geo].topo;
            let (da, dw) = &d[t.geo];
            let P = project(&op_of(topo, t.kind, da, dw), t.Y);
            let k = P.nrows();
            out.extend((0..k * k).map(|l| t.sw * P[(l % k, l / k)]));
        }
        out
    }

    fn jtr(&self, r: &[f64]) -> Vec<f64> {
        let topo = self.geos[0].topo;
        let mut ga = vec![vec![0.0; topo.n_faces()]; self.geos.len()];
        let mut gw = vec![vec![0.0; topo.n_edges()]; self.geos.len()];
        let mut off = 0;
        for t in self.terms {
            let k = t.Y.ncols();
            let mut R = Mat::from_fn(k, k, |i, j| t.sw * r[off + i + k * j]);
            off += k * k;
            symmetrize(&mut R);
            match t.kind {
                TermKind::Area => {
                    for (g, v) in ga[t.geo].iter_mut().zip(mass_adjoint(topo, t.Y, &R)) {
                        *g += v;
                    }
                }
                TermKind::Conformal => {
                    for (g, v) in gw[t.geo].iter_mut().zip(stiffness_adjoint(topo, t.Y, &R)) {
                        *g += v;
                    }
                }
            }
        }
        let mut gX = vec![[0.0; 3]; topo.n_vertices()];
        for (i, g) in self.geos.iter().enumerate() {
            let gx = g.d_area_weights_t(&ga[i], &gw[i]);
            for (a, b) in gX.iter_mut().zip(g.d_lengths_t(&gx)) {
                for c in 0..3 {
                    a[c] += b[c];
                }
            }
        }
        gX.into_iter().flatten().collect()
    }
}

/// `∂/∂a_T ⟨Yᵀ A(a) Y, R⟩ = ⟨Y_Tᵀ M_ref Y_T, R⟩` per face.
pub(crate) fn mass_adjoint(topo: &Topology, Y: MatRef<'_, f64>, R: &Mat<f64>) -> Vec<f64> {
    let Z = Y * R;
    let k = Y.ncols();
    topo.faces()
        .par_iter()
        .map(|f| {
            let mut s = 0.0;
            for p in 0..3 {
                for q in 0..3 {
                    let w = if p == q { 2.0 / 12.0 } else { 1.0 / 12.0 };
                    let (i, j) = (f[p] as usize, f[q] as usize);
                    s += w * (0..k).map(|c| Y[(i, c)] * Z[(j, c)]).sum::<f64>();
                }
            }
            s
        })
        .collect()
}

/// `∂/∂w_e ⟨Yᵀ W(w) Y, R⟩ = d_eᵀ R d_e`, `d_e = Y_i − Y_j`, per edge.
pub(crate) fn stiffness_adjoint(topo: &Topology, Y: MatRef<'_, f64>, R: &Mat<f64>) -> Vec<f64> {
    let Z = Y * R;
    let k = Y.ncols();
    topo.edges()
        .par_iter()
        .map(|&[i, j]| {
            let (i, j) = (i as usize, j as usize);
            (0..k).map(|c| (Y[(i, c)] - Y[(j, c)]) * (Z[(i, c)] - Z[(j, c)])).sum()
        })
        .collect()
}

fn residuals_of<'a>(
    topo: &'a Topology,
    X: &[[f64; 3]],
    offsets: &[f64],
    terms: &'a [Term<'a>],
) -> GlobalLin<'a> {
    let geos: Vec<Geometry<'a>> = offsets.iter().map(|&t| Geometry::new(topo, X, t)).collect();
    let mut r = Vec::new();
    for t in terms {
        let g = &geos[t.geo];
        let P = project(&op_of(topo, t.kind, &g.a, &g.w), t.Y);
        let k = P.nrows();
        r.extend((0..k * k).map(|l| t.sw * (P[(l % k, l / k)] - t.T[(l % k, l / k)])));
    }
    GlobalLin { geos, terms, r }
}

/// Reconstructs an embedding matching the operator `terms`, from `init` (the base shape).
///
/// # Errors
/// [`Error::DimensionMismatch`] for bases or targets of the wrong size,
/// [`Error::KTooLarge`] for a level above a term's K, [`Error::NonFinite`],
/// [`Error::InvalidParameter`] for an empty term list or a non-finite offset.
pub fn reconstruct(
    topo: &Topology,
    init: &[[f64; 3]],
    terms: &[OperatorTerm<'_>],
    options: &GlobalOptions,
    progress: GlobalProgress<'_>,
) -> Result<Reconstruction> {
    let n = topo.n_vertices();
    if init.len() != n {
        return Err(Error::DimensionMismatch { what: "initial positions", expected: n, got: init.len() });
    }
    crate::error::check_finite("initial positions", init.as_flattened())?;
    if terms.is_empty() {
        return Err(Error::InvalidParameter {
            name: "terms",
            value: 0.0,
            reason: "at least one operator term is needed",
        });
    }
    let mut kmax = usize::MAX;
    for t in terms {
        if t.basis.nrows() != n {
            return Err(Error::DimensionMismatch {
                what: "term basis rows",
                expected: n,
                got: t.basis.nrows(),
            });
        }
        let K = t.basis.ncols();
        if t.target.nrows() != K || t.target.ncols() != K {
            return Err(Error::DimensionMismatch {
                what: "term target size (K × K)",
                expected: K,
                got: t.target.nrows(),
            });
        }
        if !t.offset.is_finite() {
            return Err(Error::InvalidParameter {
                name: "offset",
                value: t.offset,
                reason: "must be finite",
            });
        }
        for j in 0..K {
            for i in 0..K {
                if !t.target[(i, j)].is_finite() {
                    return Err(Error::NonFinite {
                        what: "term target",
                        index: i * K + j,
                        value: t.target[(i, j)],
                    });
                }
            }
        }
        kmax = kmax.min(K);
    }
    let levels: Vec<usize> = if options.levels.is_empty() {
        let mut l: Vec<usize> = [kmax / 4, kmax / 2].into_iter().filter(|&k| k >= 5).collect();
        l.push(kmax);
        l.dedup();
        l
    } else {
        options.levels.clone()
    };
    if let Some(&k) = levels.iter().find(|&&k| k > kmax || k == 0) {
        return Err(Error::KTooLarge { k, available: kmax });
    }
    let mut offsets: Vec<f64> = Vec::new();
    for t in terms {
        if !offsets.contains(&t.offset) {
            offsets.push(t.offset);
        }
    }
    let mut X = init.to_vec();
    let mut reports = Vec::new();
    for (li, &k) in levels.iter().enumerate() {
        let built: Vec<Term<'_>> = terms
            .iter()
            .map(|t| {
                let T = t.target.submatrix(0, 0, k, k).to_owned();
                let nrm = T.norm_l2();
                Term {
                    kind: t.kind,
                    geo: offsets.iter().position(|&o| o == t.offset).unwrap_or(0),
                    Y: t.basis.subcols(0, k),
                    T,
                    sw: if nrm > 0.0 { 1.0 / nrm } else { 1.0 },
                }
            })
            .collect();
        let linearize = |p: &[f64]| {
            let Xp: Vec<[f64; 3]> = p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            residuals_of(topo, &Xp, &offsets, &built)
        };
        let p0: Vec<f64> = X.iter().flatten().copied().collect();
        let nl = levels.len();
        let (p, lm) =
            levenberg_marquardt(p0, &linearize, &options.lm, &mut |it, cost| progress(li, nl, k, it, cost));
        X = p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let lin = residuals_of(topo, &X, &offsets, &built);
        let mut off = 0;
        let term_residuals = built
            .iter()
            .map(|t| {
                let kk = t.Y.ncols() * t.Y.ncols();
                let s = lin.r[off..off + kk].iter().map(|v| v * v).sum::<f64>().sqrt();
                off += kk;
                s
            })
            .collect();
        reports.push(LevelInfo { k, lm, term_residuals });
    }
    Ok(Reconstruction { positions: X, levels: reports })
}

/// The source-truncated operators of an embedding `X` offset by `t`:
/// `(Yᵀ A(X_t) Y, Yᵀ W(X_t) Y)` with the FEM mass and the cotangent stiffness
/// (`X_t = X + t N(X)`, N the area-weighted unit vertex normals). With `X` the target shape and
/// `Y = F Φ_M`, these are the `V_k`, `R_k` (t = 0) or `V^E_k`, `R^E_k` of spec §3.4 and §3.6.
///
/// # Errors
/// [`Error::DimensionMismatch`] for positions or a basis of the wrong size.
pub fn truncated_operators(
    topo: &Topology,
    X: &[[f64; 3]],
    t: f64,
    Y: MatRef<'_, f64>,
) -> Result<(Mat<f64>, Mat<f64>)> {
    let n = topo.n_vertices();
    if X.len() != n || Y.nrows() != n {
        return Err(Error::DimensionMismatch {
            what: "positions / basis rows",
            expected: n,
            got: X.len().min(Y.nrows()),
        });
    }
    let g = Geometry::new(topo, X, t);
    Ok((project(&topo.mass_from_areas(&g.a), Y), project(&topo.stiffness_from_weights(&g.w), Y)))
}

/// The offset positions `X + t N(X)` with the area-weighted unit vertex normals of this crate.
///
/// # Errors
/// [`Error::DimensionMismatch`] for positions of the wrong size.
pub fn offset_positions(topo: &Topology, X: &[[f64; 3]], t: f64) -> Result<Vec<[f64; 3]>> {
    if X.len() != topo.n_vertices() {
        return Err(Error::DimensionMismatch {
            what: "positions",
            expected: topo.n_vertices(),
            got: X.len(),
        });
    }
    Ok(Geometry::new(topo, X, t).P)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use opsurf_mesh_io::generate::perturbed_icosphere;

    fn pseudo(n: usize, seed: u64) -> Vec<f64> {
        (0..n).map(|i| (((i as u64 + 1) * 2_654_435_761 + seed * 97) % 1000) as f64 / 1000.0 - 0.5).collect()
    }

    /// J v against central differences and ⟨J v, r⟩ = ⟨v, Jᵀ r⟩, with and without offsets.
    #[test]
    fn jacobian_matches_finite_differences_and_adjoint() {
        let m = perturbed_icosphere(1, 0.2, 9);
        let topo = Topology::new(m.n_vertices(), m.faces()).unwrap();
        let n = m.n_vertices();
        let k = 6;
        let Y = Mat::from_fn(n, k, |i, j| ((i * 31 + j * 17) % 13) as f64 / 13.0 - 0.4);
        let T = Mat::<f64>::zeros(k, k);
        for (kind, t) in [
            (TermKind::Area, 0.0),
            (TermKind::Conformal, 0.0),
            (TermKind::Area, 0.1),
            (TermKind::Conformal, 0.1),
        ] {
            let terms = [Term { kind, geo: 0, Y: Y.as_ref(), T: T.clone(), sw: 1.0 }];
            let X = m.positions().to_vec();
            let lin = residuals_of(&topo, &X, &[t], &terms);
            let v = pseudo(3 * n, 1);
            let jv = lin.jv(&v);
            let h = 1e-6;
            let shifted = |s: f64| -> Vec<f64> {
                let Xs: Vec<[f64; 3]> =
                    X.iter().enumerate().map(|(i, p)| [0, 1, 2].map(|d| p[d] + s * v[3 * i + d])).collect();
                residuals_of(&topo, &Xs, &[t], &terms).r
            };
            let (rp, rm) = (shifted(h), shifted(-h));
            let fd: Vec<f64> = rp.iter().zip(&rm).map(|(a, b)| (a - b) / (2.0 * h)).collect();
            let scale = fd.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            let err = jv.iter().zip(&fd).fold(0.0f64, |a, (x, y)| a.max((x - y).abs())) / scale;
            assert!(err < 1e-6, "{kind:?} t = {t}: J v vs finite differences {err:e}");
            let r = pseudo(jv.len(), 2);
            let lhs: f64 = jv.iter().zip(&r).map(|(a, b)| a * b).sum();
            let jtr = lin.jtr(&r);
            let rhs: f64 = v.iter().zip(&jtr).map(|(a, b)| a * b).sum();
            assert!(
                (lhs - rhs).abs() < 1e-11 * lhs.abs().max(1.0),
                "{kind:?} t = {t}: adjoint {lhs} vs {rhs}"
            );
        }
    }
}
