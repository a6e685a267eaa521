//! Embedding from squared edge lengths, optionally with the squared lengths of the offset
//! surface `X + t N(X)` (spec §3.8):
//! ```text
//! min_X Σ_e (‖x_i − x_j‖² − x_e)² + Σ_e (‖(x_i + t n_i) − (x_j + t n_j)‖² − x_{t,e})²
//! ```
//! (each block divided by the mean target value), by Levenberg–Marquardt from an initial
//! embedding (typically the base mesh). Intrinsic data alone leave the flexes of open sheets
//! (and, globally, isometric "folds") undetermined; the offset lengths fix them generically.

use crate::error::{Error, Result, check_finite};
use crate::geom::Geometry;
use crate::gn::{Linearized, LmInfo, LmOptions, levenberg_marquardt};
use crate::topology::Topology;

/// Result of [`embed_from_lengths`].
#[derive(Clone, Debug)]
pub struct Embedding {
    /// Recovered positions (n), in the frame of the initial embedding.
    pub positions: Vec<[f64; 3]>,
    /// Solver report.
    pub info: LmInfo,
    /// `max_e |x_e(X) − x_e| / max x` at the end.
    pub length_residual: f64,
    /// The same for the offset lengths (0 without offsets).
    pub offset_residual: f64,
}

struct EmbedLin<'a> {
    geo: Geometry<'a>,
    geo_t: Option<Geometry<'a>>,
    r: Vec<f64>,
    scale: f64,
    scale_t: f64,
}

impl Linearized for EmbedLin<'_> {
    fn residual(&self) -> &[f64] {
        &self.r
    }

    fn jv(&self, v: &[f64]) -> Vec<f64> {
        let dX: Vec<[f64; 3]> = v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let mut out: Vec<f64> = self.geo.d_lengths(&dX).into_iter().map(|d| d / self.scale).collect();
        if let Some(g) = &self.geo_t {
            out.extend(g.d_lengths(&dX).into_iter().map(|d| d / self.scale_t));
        }
        out
    }

    fn jtr(&self, r: &[f64]) -> Vec<f64> {
        let ne = self.geo.x.len();
        let g1: Vec<f64> = r[..ne].iter().map(|v| v / self.scale).collect();
        let mut gX = self.geo.d_lengths_t(&g1);
        if let Some(g) = &self.geo_t {
            let g2: Vec<f64> = r[ne..].iter().map(|v| v / self.scale_t).collect();
            let gt = g.d_lengths_t(&g2);
            for (a, b) in gX.iter_mut().zip(gt) {
                for d in 0..3 {
                    a[d] += b[d];
                }
            }
        }
        gX.into_iter().flatten().collect()
    }
}

/// Recovers an embedding whose squared edge lengths are `squared_lengths` (and whose offset
/// at distance `t` has squared lengths `offset.1`), starting from `init`.
///
/// # Errors
/// [`Error::DimensionMismatch`] for inputs of the wrong size, [`Error::NonFinite`],
/// [`Error::InvalidParameter`] for a non-finite or zero offset distance.
pub fn embed_from_lengths(
    topo: &Topology,
    init: &[[f64; 3]],
    squared_lengths: &[f64],
    offset: Option<(f64, &[f64])>,
    options: &LmOptions,
) -> Result<Embedding> {
    if init.len() != topo.n_vertices() {
        return Err(Error::DimensionMismatch {
            what: "initial positions",
            expected: topo.n_vertices(),
            got: init.len(),
        });
    }
    if squared_lengths.len() != topo.n_edges() {
        return Err(Error::DimensionMismatch {
            what: "squared lengths",
            expected: topo.n_edges(),
            got: squared_lengths.len(),
        });
    }
    check_finite("squared lengths", squared_lengths)?;
    check_finite("initial positions", init.as_flattened())?;
    if let Some((t, xt)) = offset {
        if !(t.is_finite() && t != 0.0) {
            return Err(Error::InvalidParameter {
                name: "t",
                value: t,
                reason: "offset distance must be finite and non-zero",
            });
        }
        if xt.len() != topo.n_edges() {
            return Err(Error::DimensionMismatch {
                what: "offset squared lengths",
                expected: topo.n_edges(),
                got: xt.len(),
            });
        }
        check_finite("offset squared lengths", xt)?;
    }
    let mean = |v: &[f64]| (v.iter().sum::<f64>() / v.len().max(1) as f64).max(f64::MIN_POSITIVE);
    let scale = mean(squared_lengths);
    let scale_t = offset.map_or(1.0, |(_, xt)| mean(xt));
    let linearize = |p: &[f64]| -> EmbedLin<'_> {
        let X: Vec<[f64; 3]> = p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let geo = Geometry::new(topo, &X, 0.0);
        let mut r: Vec<f64> = geo.x.iter().zip(squared_lengths).map(|(a, b)| (a - b) / scale).collect();
        let geo_t = offset.map(|(t, xt)| {
            let g = Geometry::new(topo, &X, t);
            r.extend(g.x.iter().zip(xt).map(|(a, b)| (a - b) / scale_t));
            g
        });
        EmbedLin { geo, geo_t, r, scale, scale_t }
    };
    let p0: Vec<f64> = init.iter().flatten().copied().collect();
    let (p, info) = levenberg_marquardt(p0, &linearize, None, options, &mut |_, _| {});
    let positions: Vec<[f64; 3]> = p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let maxabs = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(f64::MIN_POSITIVE);
    let x_now = topo.squared_lengths(&positions);
    let length_residual = x_now.iter().zip(squared_lengths).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
        / maxabs(squared_lengths);
    let offset_residual = offset.map_or(0.0, |(t, xt)| {
        let g = Geometry::new(topo, &positions, t);
        g.x.iter().zip(xt).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / maxabs(xt)
    });
    Ok(Embedding { positions, info, length_residual, offset_residual })
}
