//! Ground-truth correspondences and the functional map they define (spec §4.1).
//!
//! Row r pairs vertex `x_r` of shape 1 with vertex `y_r` of shape 2 (the same surface point),
//! as rows r of two `.vts` files do. The ground-truth map `T_21(y_r) = x_r` is known on the
//! sampled vertices only, so its functional map `X = C_12*` (k2 × k1) is fitted by least
//! squares, `X = argmin ‖Φ2[y, :k2] X − Φ1[x, :k1]‖_F` ([`opsurf_fmap::p2p_to_fmap_lstsq`],
//! one row per distinct `y`, the first row wins for a repeated `y`).

use opsurf_fmap::{PointMap, p2p_to_fmap_lstsq};

use crate::bank::PreparedShape;
use crate::{Error, Result};
use faer::Mat;

/// Corresponding vertex pairs `(x_r on shape 1, y_r on shape 2)`, 0-based.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Correspondences {
    /// The rows `(x_r, y_r)`.
    pub rows: Vec<(u32, u32)>,
}

impl Correspondences {
    /// Rows r of two equally long index lists (e.g. two `.vts` files read 0-based):
    /// `(on_shape1[r], on_shape2[r])`.
    ///
    /// # Errors
    /// [`Error::SizeMismatch`] for lists of different lengths, [`Error::Empty`] for none.
    pub fn from_rows(on_shape1: &[u32], on_shape2: &[u32]) -> Result<Self> {
        if on_shape1.len() != on_shape2.len() {
            return Err(Error::SizeMismatch {
                what: "correspondence rows of shape 2",
                expected: on_shape1.len(),
                found: on_shape2.len(),
            });
        }
        if on_shape1.is_empty() {
            return Err(Error::Empty { what: "correspondences" });
        }
        Ok(Self { rows: on_shape1.iter().copied().zip(on_shape2.iter().copied()).collect() })
    }

    /// The identity between two shapes of `n` vertices each (same connectivity).
    ///
    /// # Errors
    /// [`Error::Empty`] for `n = 0`.
    pub fn identity(n: usize) -> Result<Self> {
        if n == 0 {
            return Err(Error::Empty { what: "correspondences" });
        }
        Ok(Self { rows: (0..n as u32).map(|v| (v, v)).collect() })
    }

    /// Checks every index against the vertex counts.
    ///
    /// # Errors
    /// [`Error::CorrespondenceOutOfRange`] for the first bad row.
    pub fn check(&self, n1: usize, n2: usize) -> Result<()> {
        for (row, &(x, y)) in self.rows.iter().enumerate() {
            if x as usize >= n1 {
                return Err(Error::CorrespondenceOutOfRange { row, vertex: x, shape: 1, n_vertices: n1 });
            }
            if y as usize >= n2 {
                return Err(Error::CorrespondenceOutOfRange { row, vertex: y, shape: 2, n_vertices: n2 });
            }
        }
        Ok(())
    }

    /// The ground-truth functional map `X = C_12*` (k2 × k1) by least squares (module docs).
    ///
    /// # Errors
    /// [`Error::CorrespondenceOutOfRange`], [`Error::TooFewCorrespondences`] when fewer than k2
    /// distinct vertices of shape 2 are corresponded; the fmap crate's errors (a rank-deficient
    /// sampled basis).
    pub fn functional_map(
        &self,
        shape1: &PreparedShape,
        shape2: &PreparedShape,
        k1: usize,
        k2: usize,
    ) -> Result<Mat<f64>> {
        let (n1, n2) = (shape1.n_vertices(), shape2.n_vertices());
        self.check(n1, n2)?;
        let (T, samples) = self.sampled_map(n2);
        if samples.len() < k2 {
            return Err(Error::TooFewCorrespondences { distinct: samples.len(), k2 });
        }
        let map = PointMap::new(T, n1)?;
        let X =
            p2p_to_fmap_lstsq(&map, &shape1.shape_basis()?, &shape2.shape_basis()?, k1, k2, Some(&samples))?;
        Ok(X.into_matrix())
    }

    /// `T_21` on the sampled vertices (0 elsewhere) and the distinct sampled vertices of shape
    /// 2, in first-appearance order.
    pub(crate) fn sampled_map(&self, n2: usize) -> (Vec<u32>, Vec<u32>) {
        let mut T = vec![0u32; n2];
        let mut seen = vec![false; n2];
        let mut samples = Vec::new();
        for &(x, y) in &self.rows {
            if !seen[y as usize] {
                seen[y as usize] = true;
                T[y as usize] = x;
                samples.push(y);
            }
        }
        (T, samples)
    }
}
