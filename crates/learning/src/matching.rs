//! Test-time maps (spec §4.5): the learned weighted map, read in the full basis or in the
//! reduced (stable) basis, then optionally refined by ZoomOut in the full basis.
//!
//! Shape 1 is the reference R (the source of functions), shape 2 the test shape S; the point
//! map `T_21` sends each vertex of S to a vertex of R. In the reduced basis Y (k1 × d),
//!
//! ```text
//! T_21(y) = argmin_x ‖Φ_S(y) C_12 Y − Φ_R(x) Y‖,
//! ```
//!
//! the adjoint (push-forward) embedding of spec §2.3 restricted to the d stable functions
//! `Φ_R Y`; with `Y = I` it is the adjoint conversion in the full k1 basis.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use opsurf_fmap::nn::nearest_neighbors;
use opsurf_fmap::{FunctionalMap, PointMap, ZoomOutConfig, p2p_to_fmap, zoomout};

use crate::bank::PreparedShape;
use crate::confidence::PointConfidence;
use crate::model::Model;
use crate::weighted::{PairProblem, weighted_fmap};
use crate::{Error, Result};

/// `T_21` from `C_12` (k2 × k1) by nearest neighbours of `Φ2[:, :k2] C_12 Y` among
/// `Φ1[:, :k1] Y` (`Y = None`: the identity, i.e. the full k1 basis).
///
/// # Errors
/// [`Error::SizeMismatch`] when the bases are smaller than C or Y has not k1 rows; the
/// nearest-neighbour errors.
pub fn reduced_point_map(
    C_12: MatRef<'_, f64>,
    Phi1: MatRef<'_, f64>,
    Phi2: MatRef<'_, f64>,
    Y: Option<MatRef<'_, f64>>,
) -> Result<PointMap> {
    let (k2, k1) = C_12.shape();
    if Phi1.ncols() < k1 {
        return Err(Error::SizeMismatch {
            what: "basis functions of shape 1",
            expected: k1,
            found: Phi1.ncols(),
        });
    }
    if Phi2.ncols() < k2 {
        return Err(Error::SizeMismatch {
            what: "basis functions of shape 2",
            expected: k2,
            found: Phi2.ncols(),
        });
    }
    let (P1, P2) = (Phi1.subcols(0, k1), Phi2.subcols(0, k2));
    let mut emb2 = Mat::<f64>::zeros(P2.nrows(), k1);
    matmul(emb2.as_mut(), Accum::Replace, P2, C_12, 1.0, Par::Seq);
    let nn = match Y {
        Some(Y) => {
            if Y.nrows() != k1 {
                return Err(Error::SizeMismatch {
                    what: "rows of the subspace Y (k1)",
                    expected: k1,
                    found: Y.nrows(),
                });
            }
            let mut q = Mat::<f64>::zeros(P2.nrows(), Y.ncols());
            matmul(q.as_mut(), Accum::Replace, emb2.as_ref(), Y, 1.0, Par::Seq);
            let mut pts = Mat::<f64>::zeros(P1.nrows(), Y.ncols());
            matmul(pts.as_mut(), Accum::Replace, P1, Y, 1.0, Par::Seq);
            nearest_neighbors(q.as_ref(), pts.as_ref())?
        }
        None => nearest_neighbors(emb2.as_ref(), P1)?,
    };
    Ok(PointMap::new(nn.index, Phi1.nrows())?)
}

/// ZoomOut refinement of a test-time map: the point map is converted to a `k0 × k0` functional
/// map ([`p2p_to_fmap`]) and grown by [`zoomout`] to `k_max`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refinement {
    /// The starting size k0 (default 20).
    pub k0: usize,
    /// The ZoomOut options (default `k_max` 80, step 4).
    pub zoomout: ZoomOutConfig,
}

impl Default for Refinement {
    fn default() -> Self {
        Self { k0: 20, zoomout: ZoomOutConfig { k_max: 80, step: 4, ..ZoomOutConfig::default() } }
    }
}

/// Refines `T_21` (shape 2 → shape 1) by ZoomOut (see [`Refinement`]).
///
/// # Errors
/// The fmap crate's errors (bases smaller than `k_max`).
pub fn refine(
    T_21: &PointMap,
    shape1: &PreparedShape,
    shape2: &PreparedShape,
    refinement: &Refinement,
) -> Result<(FunctionalMap, PointMap)> {
    let (b1, b2) = (shape1.shape_basis()?, shape2.shape_basis()?);
    let C0 = p2p_to_fmap(T_21, &b1, &b2, refinement.k0, refinement.k0)?;
    let (C, T, _) = zoomout(&C0, &b1, &b2, &refinement.zoomout)?;
    Ok((C, T))
}

/// Options of [`match_with_model`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MatchOptions {
    /// Read the map in the model's stable subspace (default true; needs shape 1 to be the
    /// model's reference, otherwise the full basis is used and [`MatchInfo::subspace_used`]
    /// is false).
    pub use_subspace: bool,
    /// ZoomOut refinement in the full basis (default none).
    pub refinement: Option<Refinement>,
}

impl Default for MatchOptions {
    fn default() -> Self {
        Self { use_subspace: true, refinement: None }
    }
}

/// The report of [`match_with_model`].
#[derive(Clone, Debug, PartialEq)]
pub struct MatchInfo {
    /// The weighted map `C_12(w*)` (k2 × k1).
    pub C_12: Mat<f64>,
    /// Whether the stable subspace was used.
    pub subspace_used: bool,
    /// Why it was not, when it was asked for (no subspace in the model, or shape 1 is not the
    /// model's reference).
    pub subspace_fallback: Option<String>,
    /// The map before refinement (equal to the result without refinement).
    pub unrefined: PointMap,
    /// The refined functional map (k_max × k_max), when refined.
    pub refined_fmap: Option<FunctionalMap>,
    /// The confidence of each vertex y of shape 2, `confidence[T_21(y)]` of the model's
    /// measured confidence on the reference ([`crate::confidence`]), when the subspace was used
    /// and the model carries its expected errors ([`Model::measure_confidence`]).
    pub confidence: Option<Vec<f64>>,
}

/// Matches shape 2 to shape 1 with a learned model: the weighted map `C_12(w*)` (k2 × k1 of the
/// model), read as a point map `T_21` (shape 2 → shape 1) in the model's stable subspace when
/// shape 1 is the model's reference (else in the full basis), optionally refined by ZoomOut.
///
/// Both shapes must be prepared with the model's recipe and basis size
/// ([`Model::prepare`]). This is the function behind `opsurf match --model`.
///
/// # Errors
/// [`Error::SizeMismatch`] when the shapes' descriptors or bases do not fit the model; the
/// errors of [`weighted_fmap`], [`reduced_point_map`], [`refine`].
pub fn match_with_model(
    model: &Model,
    shape1: &PreparedShape,
    shape2: &PreparedShape,
    options: &MatchOptions,
) -> Result<(PointMap, MatchInfo)> {
    model.validate()?;
    let pair = PairProblem::new(shape1, shape2, model.k1, model.k2, None)?;
    if pair.n_descriptors() != model.weights.len() {
        return Err(Error::SizeMismatch {
            what: "descriptors of the shapes (model recipe)",
            expected: model.weights.len(),
            found: pair.n_descriptors(),
        });
    }
    let C = weighted_fmap(&pair, &model.weights, &model.weighted)?;
    let mut fallback = None;
    let Y = if options.use_subspace {
        match &model.subspace {
            None => {
                fallback = Some("the model has no stable subspace".to_string());
                None
            }
            Some(s) => match s.reference.matches(shape1, model.k1) {
                Ok(()) => Some(s.matrix(model.k1)?),
                Err(reason) => {
                    fallback = Some(reason);
                    None
                }
            },
        }
    } else {
        None
    };
    let T = reduced_point_map(
        C.as_ref(),
        shape1.basis.Phi(),
        shape2.basis.Phi(),
        Y.as_ref().map(|y| y.as_ref()),
    )?;
    let (T_final, refined_fmap) = match &options.refinement {
        Some(r) => {
            let (Cr, Tr) = refine(&T, shape1, shape2, r)?;
            (Tr, Some(Cr))
        }
        None => (T.clone(), None),
    };
    let confidence = match (&Y, model.subspace.as_ref().and_then(|s| s.expected_error.as_ref())) {
        (Some(_), Some(e)) => Some(PointConfidence::from_expected_error(e.clone()).pull_back(&T_final)?),
        _ => None,
    };
    let info = MatchInfo {
        C_12: C,
        confidence,
        subspace_used: Y.is_some(),
        subspace_fallback: fallback,
        unrefined: T,
        refined_fmap,
    };
    Ok((T_final, info))
}
