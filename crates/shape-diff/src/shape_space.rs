//! Shape spaces of a collection from its shape differences to a base (Rustamov et al. 2013,
//! "parameterizing intrinsic variability"; spec §2.5): PCA of the operator features, classical
//! MDS on operator distances, and principal directions synthesised as functions on the base.
//!
//! Recipe (spec tag \[D\], our derivation):
//! 1. For every shape S_i, operators `D_{b,i}` (k × k, one block b per kind: area, conformal,
//!    offset, …) from the base M, all in the base's basis.
//! 2. Feature row `f_i = [vec(D_{b,i} − D_b^id) / s_b]_b`, with `D_b^id` the operator of the
//!    identity map (I for D_A, `diag(0,1,…,1)` for reduced D_C) and `s_b` the mean Frobenius
//!    norm of block b over the collection (blocks weighted equally; `s_b = 1` when all are 0).
//! 3. PCA: SVD of the centred feature matrix, `coords = U Σ`; or MDS on `d_ij = ‖f_i − f_j‖`.
//! 4. A principal direction, reshaped to a k × k operator per block, is read through its top
//!    eigenvectors v (of its symmetric part), synthesised as `Φ v` on the base.
//!
//! Invariant: isometric copies give identical operators, hence identical coordinates.
//! Signs are fixed deterministically: each component's largest-magnitude loading is positive.

use crate::dense::{check_finite, symmetrized};
use crate::error::{Error, Result, mismatch};
use faer::{Mat, MatRef, Side};

/// A block whose mean norm is below this fraction of the largest block's is not normalised.
pub const ZERO_BLOCK_RTOL: f64 = 1e-8;

/// The feature matrix (N × Σ_b k_b²) of a collection: `blocks[b][i]` is operator b of shape i
/// (k_b × k_b), `identities[b]` the operator of the identity map for block b.
///
/// Returns the features and the per-block scales `s_b` used.
///
/// # Errors
/// [`Error::BadSize`] for an empty collection or blocks of different lengths,
/// [`Error::ShapeMismatch`] for an operator of the wrong size, [`Error::NonFinite`].
pub fn features(blocks: &[Vec<Mat<f64>>], identities: &[Mat<f64>]) -> Result<(Mat<f64>, Vec<f64>)> {
    let n_blocks = blocks.len();
    if n_blocks == 0 || identities.len() != n_blocks {
        return Err(Error::BadSize {
            what: "identity operators per block",
            requested: n_blocks,
            available: identities.len(),
        });
    }
    let count = blocks[0].len();
    if count == 0 {
        return Err(Error::BadSize { what: "shapes in the collection", requested: 1, available: 0 });
    }
    let mut widths = Vec::with_capacity(n_blocks);
    let mut scales = Vec::with_capacity(n_blocks);
    for (b, block) in blocks.iter().enumerate() {
        if block.len() != count {
            return Err(Error::BadSize {
                what: "operators in a block",
                requested: count,
                available: block.len(),
            });
        }
        let id = &identities[b];
        let mut sum = 0.0;
        for D in block {
            if D.shape() != id.shape() {
                return Err(mismatch("features", "operator", D.shape(), "identity operator", id.shape()));
            }
            check_finite("shape difference", D.as_ref())?;
            sum += (D - id).norm_l2();
        }
        scales.push(sum / count as f64);
        widths.push(id.nrows() * id.ncols());
    }
    // Blocks are normalised by their mean norm, except a block that is zero up to rounding
    // (mean below ZERO_BLOCK_RTOL × the largest block mean), which would amplify noise.
    let largest = scales.iter().fold(0.0f64, |m, &s| m.max(s));
    for s in &mut scales {
        *s = if n_blocks > 1 && *s > ZERO_BLOCK_RTOL * largest && *s > 0.0 { *s } else { 1.0 };
    }
    let total: usize = widths.iter().sum();
    let mut F = Mat::<f64>::zeros(count, total);
    for i in 0..count {
        let mut off = 0;
        for (b, block) in blocks.iter().enumerate() {
            let (D, id) = (&block[i], &identities[b]);
            let k = id.nrows();
            for c in 0..id.ncols() {
                for r in 0..k {
                    F[(i, off + c * k + r)] = (D[(r, c)] - id[(r, c)]) / scales[b];
                }
            }
            off += widths[b];
        }
    }
    Ok((F, scales))
}

/// A PCA embedding of a collection.
#[derive(Clone, Debug)]
pub struct Pca {
    /// Coordinates, N × d (`U Σ` of the centred features).
    pub coords: Mat<f64>,
    /// Variance explained by each of the d components (`σ²/(N − 1)`, or `σ²` for N = 1).
    pub variance: Vec<f64>,
    /// Fraction of the total variance explained by each component.
    pub explained_ratio: Vec<f64>,
    /// The principal directions in feature space, as columns (features × d, unit norm).
    pub components: Mat<f64>,
    /// The mean feature vector.
    pub mean: Vec<f64>,
}

/// PCA of a feature matrix (N × p) to `dims` components (SVD of the centred matrix).
///
/// # Errors
/// [`Error::BadSize`] when `dims` is 0 or exceeds `min(N, p)`; [`Error::Decomposition`].
pub fn pca(features: MatRef<'_, f64>, dims: usize) -> Result<Pca> {
    let (count, p) = features.shape();
    let max_dims = count.min(p);
    if dims == 0 || dims > max_dims {
        return Err(Error::BadSize { what: "PCA dimensions", requested: dims, available: max_dims });
    }
    check_finite("features", features)?;
    let mean: Vec<f64> =
        (0..p).map(|j| (0..count).map(|i| features[(i, j)]).sum::<f64>() / count as f64).collect();
    let X = Mat::from_fn(count, p, |i, j| features[(i, j)] - mean[j]);
    let svd = X.thin_svd().map_err(|_| Error::Decomposition { what: "singular value decomposition" })?;
    let (U, V) = (svd.U(), svd.V());
    let s = svd.S().column_vector();
    let denom = if count > 1 { (count - 1) as f64 } else { 1.0 };
    let total: f64 = (0..s.nrows()).map(|i| s[i] * s[i]).sum::<f64>() / denom;
    let mut coords = Mat::<f64>::zeros(count, dims);
    let mut components = Mat::<f64>::zeros(p, dims);
    let mut variance = Vec::with_capacity(dims);
    for c in 0..dims {
        // Sign rule: the largest-magnitude loading is positive.
        let (mut best, mut arg) = (0.0f64, 0);
        for j in 0..p {
            if V[(j, c)].abs() > best {
                best = V[(j, c)].abs();
                arg = j;
            }
        }
        let sign = if V[(arg, c)] < 0.0 { -1.0 } else { 1.0 };
        for j in 0..p {
            components[(j, c)] = sign * V[(j, c)];
        }
        for i in 0..count {
            coords[(i, c)] = sign * U[(i, c)] * s[c];
        }
        variance.push(s[c] * s[c] / denom);
    }
    let explained_ratio = variance.iter().map(|v| if total > 0.0 { v / total } else { 0.0 }).collect();
    Ok(Pca { coords, variance, explained_ratio, components, mean })
}

impl Pca {
    /// Component `c` restricted to block b of the features, reshaped to a k × k operator
    /// (`offset` = Σ of the previous blocks' k²).
    ///
    /// # Errors
    /// [`Error::BadSize`] when `c` or the block range is out of bounds.
    pub fn direction_operator(&self, c: usize, offset: usize, k: usize) -> Result<Mat<f64>> {
        if c >= self.components.ncols() {
            return Err(Error::BadSize {
                what: "principal component",
                requested: c + 1,
                available: self.components.ncols(),
            });
        }
        if offset + k * k > self.components.nrows() {
            return Err(Error::BadSize {
                what: "feature block",
                requested: offset + k * k,
                available: self.components.nrows(),
            });
        }
        Ok(Mat::from_fn(k, k, |r, col| self.components[(offset + col * k + r, c)]))
    }
}

/// Classical (Torgerson) MDS of the rows of `features` to `dims` coordinates: the top
/// eigenvectors of `B = −½ J D² J` (D the Euclidean distances between rows, J the centring),
/// scaled by `√μ`. Equals PCA coordinates up to signs; also usable for distances that are not
/// Euclidean in features (negative μ are clamped to 0).
///
/// # Errors
/// [`Error::BadSize`] when `dims` is 0 or exceeds N; [`Error::Decomposition`].
pub fn mds(features: MatRef<'_, f64>, dims: usize) -> Result<Mat<f64>> {
    let count = features.nrows();
    if dims == 0 || dims > count {
        return Err(Error::BadSize { what: "MDS dimensions", requested: dims, available: count });
    }
    check_finite("features", features)?;
    let G = features * features.transpose();
    let d2 = Mat::from_fn(count, count, |i, j| (G[(i, i)] + G[(j, j)] - 2.0 * G[(i, j)]).max(0.0));
    mds_from_squared_distances(d2.as_ref(), dims)
}

/// Classical MDS from a matrix of squared distances (N × N, symmetric).
///
/// # Errors
/// As [`mds`]; [`Error::ShapeMismatch`] for a non-square input.
pub fn mds_from_squared_distances(d2: MatRef<'_, f64>, dims: usize) -> Result<Mat<f64>> {
    let count = d2.nrows();
    if d2.ncols() != count {
        return Err(mismatch("mds", "squared distances", d2.shape(), "square", (count, count)));
    }
    if dims == 0 || dims > count {
        return Err(Error::BadSize { what: "MDS dimensions", requested: dims, available: count });
    }
    let row: Vec<f64> =
        (0..count).map(|i| (0..count).map(|j| d2[(i, j)]).sum::<f64>() / count as f64).collect();
    let all = row.iter().sum::<f64>() / count as f64;
    let B = Mat::from_fn(count, count, |i, j| -0.5 * (d2[(i, j)] - row[i] - row[j] + all));
    let evd = symmetrized(B.as_ref())
        .self_adjoint_eigen(Side::Lower)
        .map_err(|_| Error::Decomposition { what: "eigendecomposition" })?;
    let (U, S) = (evd.U(), evd.S().column_vector());
    let mut X = Mat::<f64>::zeros(count, dims);
    for c in 0..dims {
        let e = count - 1 - c; // descending
        let scale = S[e].max(0.0).sqrt();
        let (mut best, mut arg) = (0.0f64, 0);
        for i in 0..count {
            if U[(i, e)].abs() > best {
                best = U[(i, e)].abs();
                arg = i;
            }
        }
        let sign = if U[(arg, e)] < 0.0 { -1.0 } else { 1.0 };
        for i in 0..count {
            X[(i, c)] = sign * scale * U[(i, e)];
        }
    }
    Ok(X)
}

/// The `count` eigenvectors v of the symmetric part of a k × k direction operator with the
/// largest |eigenvalue|, synthesised as functions `Φ v` on the base (n × count, columns in
/// decreasing |eigenvalue|), with those eigenvalues. `Phi` is the base's basis (n × k).
///
/// # Errors
/// [`Error::ShapeMismatch`] when `Phi` has not k columns, [`Error::BadSize`] for
/// `count > k`, [`Error::Decomposition`].
pub fn synthesize(
    direction: MatRef<'_, f64>,
    Phi: MatRef<'_, f64>,
    count: usize,
) -> Result<(Mat<f64>, Vec<f64>)> {
    let k = direction.nrows();
    if direction.ncols() != k || Phi.ncols() != k {
        return Err(mismatch("synthesize", "direction", direction.shape(), "Phi", Phi.shape()));
    }
    if count == 0 || count > k {
        return Err(Error::BadSize { what: "synthesised functions", requested: count, available: k });
    }
    let evd = symmetrized(direction)
        .self_adjoint_eigen(Side::Lower)
        .map_err(|_| Error::Decomposition { what: "eigendecomposition" })?;
    let (U, S) = (evd.U(), evd.S().column_vector());
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| S[b].abs().total_cmp(&S[a].abs()).then(a.cmp(&b)));
    let V = Mat::from_fn(k, count, |i, c| U[(i, order[c])]);
    let values = order[..count].iter().map(|&e| S[e]).collect();
    Ok((Phi * V, values))
}
