//! Rigid Procrustes alignment (Kabsch), for reporting reconstruction errors modulo rigid
//! motion (spec §6.2).

use crate::error::{Error, Result};
use faer::Mat;

/// A rigid motion `y ≈ R x + b` and the alignment errors.
#[derive(Clone, Debug, PartialEq)]
pub struct Alignment {
    /// Rotation R (det = +1), row-major.
    pub rotation: [[f64; 3]; 3],
    /// Translation b.
    pub translation: [f64; 3],
    /// `R x_i + b` for every point.
    pub aligned: Vec<[f64; 3]>,
    /// `sqrt(mean_i |R x_i + b − y_i|²)`.
    pub rms: f64,
    /// `max_i |R x_i + b − y_i|`.
    pub max: f64,
}

/// The rotation and translation minimising `Σ_i |R x_i + b − y_i|²` (no scaling, no
/// reflection).
///
/// # Errors
/// [`Error::DimensionMismatch`] for point sets of different sizes or empty ones,
/// [`Error::NonFinite`] for NaN coordinates.
pub fn procrustes(x: &[[f64; 3]], y: &[[f64; 3]]) -> Result<Alignment> {
    if x.len() != y.len() || x.is_empty() {
        return Err(Error::DimensionMismatch {
            what: "procrustes point counts",
            expected: y.len().max(1),
            got: x.len(),
        });
    }
    for (what, p) in [("procrustes source", x), ("procrustes target", y)] {
        if let Some(i) = p.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(Error::NonFinite { what, index: 3 * i, value: p[i][0] + p[i][1] + p[i][2] });
        }
    }
    let n = x.len() as f64;
    let mean = |p: &[[f64; 3]]| {
        let mut m = [0.0; 3];
        for v in p {
            for d in 0..3 {
                m[d] += v[d] / n;
            }
        }
        m
    };
    let (mx, my) = (mean(x), mean(y));
    let mut H = [[0.0; 3]; 3];
    for (a, b) in x.iter().zip(y) {
        for i in 0..3 {
            for j in 0..3 {
                H[i][j] += (a[i] - mx[i]) * (b[j] - my[j]);
            }
        }
    }
    let R = kabsch_rotation(&H).ok_or(Error::InvalidParameter {
        name: "points",
        value: n,
        reason: "3 x 3 svd failed",
    })?;
    let mut b = my;
    for i in 0..3 {
        for j in 0..3 {
            b[i] -= R[i][j] * mx[j];
        }
    }
    let aligned: Vec<[f64; 3]> = x
        .iter()
        .map(|p| [0, 1, 2].map(|i| R[i][0] * p[0] + R[i][1] * p[1] + R[i][2] * p[2] + b[i]))
        .collect();
    let (mut sq, mut max) = (0.0, 0.0f64);
    for (a, t) in aligned.iter().zip(y) {
        let d = (0..3).map(|i| (a[i] - t[i]).powi(2)).sum::<f64>();
        sq += d;
        max = max.max(d.sqrt());
    }
    Ok(Alignment { rotation: R, translation: b, aligned, rms: (sq / n).sqrt(), max })
}

/// The rotation maximising `tr(R H)` for a cross-covariance `H = Σ_i x_i y_iᵀ`, i.e.
/// `argmin_R Σ_i ‖y_i − R x_i‖²` (Kabsch: `R = V diag(1, 1, ±1) Uᵀ` from `H = U Σ Vᵀ`, the sign
/// making det R = +1). `None` when the 3 × 3 SVD fails.
pub(crate) fn kabsch_rotation(h: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let H = Mat::from_fn(3, 3, |p, q| h[p][q]);
    let svd = H.svd().ok()?;
    let (U, V) = (svd.U(), svd.V());
    let VU = V * U.transpose();
    let det = VU[(0, 0)] * (VU[(1, 1)] * VU[(2, 2)] - VU[(1, 2)] * VU[(2, 1)])
        - VU[(0, 1)] * (VU[(1, 0)] * VU[(2, 2)] - VU[(1, 2)] * VU[(2, 0)])
        + VU[(0, 2)] * (VU[(1, 0)] * VU[(2, 1)] - VU[(1, 1)] * VU[(2, 0)]);
    let s = [1.0, 1.0, if det < 0.0 { -1.0 } else { 1.0 }];
    let mut R = [[0.0; 3]; 3];
    for p in 0..3 {
        for q in 0..3 {
            R[p][q] = (0..3).map(|c| V[(p, c)] * s[c] * U[(q, c)]).sum();
        }
    }
    Some(R)
}
