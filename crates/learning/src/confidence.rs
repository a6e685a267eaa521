//! The per-point confidence of the learned maps on the reference R, measured on the training
//! pairs (spec §4.4; our definition, see below).
//!
//! Every training pair i comes with its stable-subspace map `T_21^i` (training shape S_i → R,
//! [`crate::reduced_point_map`] with the learned weights and Y) and its ground-truth rows
//! `(x_r ∈ R, y_r ∈ S_i)`. The observed error of row r is the normalised geodesic distance on R
//!
//! ```text
//! ε_ir = d_R(T_21^i(y_r), x_r) / √area(R)
//! ```
//!
//! (heat-method distances from the true images x_r, [`opsurf_fmap::eval`]). The expected error
//! at a vertex x of R is the heat-kernel (Nadaraya–Watson) average of the observations around
//! it, in the reference's basis (Φ, Λ), with point masses at the observed vertices:
//!
//! ```text
//! e(x) = [Φ e^{−tΛ} Φᵀ s](x) / [Φ e^{−tΛ} Φᵀ c](x),   s_x = Σ_{i,r: x_r = x} ε_ir,
//!                                                      c_x = #{(i, r): x_r = x},
//! t = τ / λ_k (default τ = 2: the last basis function is damped by e^{−2}).
//! ```
//!
//! Where the denominator is below a fraction of its mean (no observation nearby, or the
//! truncated kernel's ringing), e(x) is the mean training error; [`ConfidenceInfo::n_floored`]
//! counts those vertices. The confidence is `ē / (ē + e(x)) ∈ (0, 1]` with ē the mean of e
//! (½ at an average point). A matched vertex y of a test shape gets the confidence of its image
//! `T_21(y)`.
//!
//! # Why not the spectral fraction
//!
//! The spec's confidence `‖Φ_R(x) Y‖² / ‖Φ_R(x)‖²` ([`crate::point_confidence`]) and scores
//! built from the error spectrum did not predict the held-out per-point error on TOSCA cat or
//! on gorilla/human (`cargo xtask learning-report`: Spearman ≈ 0 or of the wrong sign), while
//! the errors the same method makes on the training pairs at the same reference point do
//! (Spearman +0.5 / +0.4 at the ground-truth rows): the maps fail at the same places of R on
//! training and test shapes (symmetric flips of limbs, thin parts), which the spectral fraction
//! does not see.
//!
//! Measured (`cargo xtask learning-report`, held-out pairs, error of learned weights + subspace
//! at every ground-truth row): Spearman(confidence, error) −0.46 on TOSCA cat and −0.45 on
//! gorilla/human with the default τ = 2; τ = 0 (raw means) −0.50 / −0.40, τ = 1 −0.47 / −0.44,
//! τ = 4 −0.43 / −0.45. For comparison, the errors of one held-out pair rank those of another
//! only to +0.34 / +0.30: a single pair is noisy, and the confidence averages all training pairs.

use faer::Mat;
use opsurf_fmap::PointMap;
use opsurf_fmap::eval::{SurfaceDistances, geodesic_errors};
use opsurf_mesh_io::TriMesh;
use opsurf_spectral::geodesic::HeatOptions;

use crate::bank::PreparedShape;
use crate::ground_truth::Correspondences;
use crate::matching::reduced_point_map;
use crate::model::Model;
use crate::weighted::{PairProblem, weighted_fmap};
use crate::{Error, Result};

/// Options of [`training_confidence`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConfidenceOptions {
    /// τ of the smoothing time `t = τ / λ_k` (k = the reference basis size; default 2; 0: no
    /// smoothing, e is then the raw mean at observed vertices and ē elsewhere).
    pub smoothing: f64,
    /// Denominators below this fraction of their mean fall back to ē (default 0.05).
    pub floor: f64,
    /// The heat method's options for the distances on R.
    pub heat: HeatOptions,
}

impl Default for ConfidenceOptions {
    fn default() -> Self {
        Self { smoothing: 2.0, floor: 0.05, heat: HeatOptions::default() }
    }
}

/// The observed map of one training pair: `T_21` (training shape → reference) and its
/// ground-truth rows `(x_r on the reference, y_r on the training shape)`.
#[derive(Clone, Copy, Debug)]
pub struct TrainingObservation<'a> {
    /// The map `T_21` computed by the learned model on the training shape.
    pub T_21: &'a PointMap,
    /// The ground truth, shape 1 = the reference.
    pub rows: &'a Correspondences,
}

/// A per-vertex expected error and confidence on the reference.
#[derive(Clone, Debug, PartialEq)]
pub struct PointConfidence {
    /// `e(x)`, in units of √area(R), one per vertex of R.
    pub expected_error: Vec<f64>,
    /// `ē / (ē + e(x)) ∈ (0, 1]`, one per vertex of R.
    pub confidence: Vec<f64>,
}

impl PointConfidence {
    /// From the expected errors (the stored form): the confidence `ē / (ē + e)`.
    #[must_use]
    pub fn from_expected_error(expected_error: Vec<f64>) -> Self {
        let n = expected_error.len().max(1) as f64;
        let mean = expected_error.iter().sum::<f64>() / n;
        let confidence = expected_error
            .iter()
            .map(|&e| if mean > 0.0 { mean / (mean + e.max(0.0)) } else { 1.0 })
            .collect();
        Self { expected_error, confidence }
    }

    /// The confidence of each vertex y of another shape mapped by `T_21` (shape → reference):
    /// `confidence[T_21(y)]`.
    ///
    /// # Errors
    /// [`Error::SizeMismatch`] when `T_21` does not map into a shape of this many vertices.
    pub fn pull_back(&self, T_21: &PointMap) -> Result<Vec<f64>> {
        if T_21.n1() != self.confidence.len() {
            return Err(Error::SizeMismatch {
                what: "vertices of the map's target (the reference)",
                expected: self.confidence.len(),
                found: T_21.n1(),
            });
        }
        Ok(T_21.T_21().iter().map(|&x| self.confidence[x as usize]).collect())
    }
}

/// Facts about a [`training_confidence`] run.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfidenceInfo {
    /// Observations (rows over all pairs).
    pub n_rows: usize,
    /// Distinct vertices of R with at least one observation.
    pub n_observed: usize,
    /// The mean training error ē_train (units of √area(R)).
    pub mean_training_error: f64,
    /// The smoothing time t.
    pub t: f64,
    /// Vertices that fell back to the mean (denominator below the floor).
    pub n_floored: usize,
    /// How the distances were computed.
    pub geodesics: String,
}

/// The per-vertex confidence on the reference from the training pairs' maps (module docs).
///
/// `reference_mesh` and `reference` are the same shape (its mesh, and its prepared basis).
///
/// # Errors
/// [`Error::Empty`] for no observation; [`Error::SizeMismatch`] when a map does not map into
/// the reference; [`Error::CorrespondenceOutOfRange`] for rows outside the shapes;
/// [`Error::InvalidParameter`] for a negative or non-finite option; the distance errors.
pub fn training_confidence(
    reference_mesh: &TriMesh,
    reference: &PreparedShape,
    observations: &[TrainingObservation<'_>],
    options: &ConfidenceOptions,
) -> Result<(PointConfidence, ConfidenceInfo)> {
    for (name, value) in [("smoothing", options.smoothing), ("floor", options.floor)] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(Error::InvalidParameter { name, value, expected: "finite and ≥ 0" });
        }
    }
    let n = reference_mesh.n_vertices();
    if reference.basis.Phi.nrows() != n {
        return Err(Error::SizeMismatch {
            what: "vertices of the reference basis (mesh)",
            expected: n,
            found: reference.basis.Phi.nrows(),
        });
    }
    let (mut computed, mut truth) = (Vec::new(), Vec::new());
    for obs in observations {
        if obs.T_21.n1() != n {
            return Err(Error::SizeMismatch {
                what: "vertices of a training map's target (the reference)",
                expected: n,
                found: obs.T_21.n1(),
            });
        }
        obs.rows.check(n, obs.T_21.n2())?;
        for &(x, y) in &obs.rows.rows {
            computed.push(obs.T_21.T_21()[y as usize]);
            truth.push(x);
        }
    }
    if computed.is_empty() {
        return Err(Error::Empty { what: "training observations" });
    }
    let distances = SurfaceDistances::heat(reference_mesh, &options.heat)?;
    let errors = geodesic_errors(&computed, &truth, &distances)?;
    let (mut s, mut c) = (vec![0.0; n], vec![0.0; n]);
    for (&x, &e) in truth.iter().zip(&errors.errors) {
        // Unreachable rows (another component) carry no finite error: left out.
        if e.is_finite() {
            s[x as usize] += e;
            c[x as usize] += 1.0;
        }
    }
    let n_observed = c.iter().filter(|&&v| v > 0.0).count();
    if n_observed == 0 {
        return Err(Error::Empty { what: "training observations with a finite error" });
    }
    let mean_training_error = s.iter().sum::<f64>() / c.iter().sum::<f64>();
    let Phi = reference.basis.Phi.as_ref();
    let Lambda = &reference.basis.Lambda;
    let lambda_k = Lambda.last().copied().unwrap_or(0.0);
    let t = if lambda_k > 0.0 { options.smoothing / lambda_k } else { 0.0 };
    let (num, den) = if t > 0.0 {
        // Φ e^{−tΛ} Φᵀ [s c]: point masses, so no mass matrix.
        let sc = Mat::from_fn(n, 2, |i, j| if j == 0 { s[i] } else { c[i] });
        let mut coef = Phi.transpose() * &sc;
        for (j, &l) in Lambda.iter().enumerate() {
            let damp = (-t * l.max(0.0)).exp();
            coef[(j, 0)] *= damp;
            coef[(j, 1)] *= damp;
        }
        let out = Phi * &coef;
        ((0..n).map(|i| out[(i, 0)]).collect(), (0..n).map(|i| out[(i, 1)]).collect())
    } else {
        (s, c)
    };
    let den_mean = den.iter().sum::<f64>() / n as f64;
    let threshold = options.floor * den_mean;
    let mut n_floored = 0;
    let expected_error: Vec<f64> = num
        .iter()
        .zip(&den)
        .map(|(&a, &b)| {
            if b > threshold && b > 0.0 {
                (a / b).max(0.0)
            } else {
                n_floored += 1;
                mean_training_error
            }
        })
        .collect();
    let info = ConfidenceInfo {
        n_rows: computed.len(),
        n_observed,
        mean_training_error,
        t,
        n_floored,
        geodesics: errors.method.name().to_string(),
    };
    Ok((PointConfidence::from_expected_error(expected_error), info))
}

impl Model {
    /// Measures the confidence of the model's subspace maps on its training pairs and stores the
    /// expected error in the subspace record ([`crate::model::SubspaceRecord::expected_error`]), so that
    /// [`crate::match_with_model`] reports a confidence per matched vertex.
    ///
    /// `reference_mesh` / `reference` are the model's reference (shape 1 of every pair), each
    /// training entry a training shape (prepared with the model's recipe) and its ground truth
    /// (shape 1 = the reference).
    ///
    /// # Errors
    /// [`Error::Empty`] when the model has no subspace; [`Error::ModelFormat`] when `reference`
    /// is not the model's reference; the errors of [`training_confidence`] and of the maps.
    pub fn measure_confidence(
        &mut self,
        reference_mesh: &TriMesh,
        reference: &PreparedShape,
        training: &[(&PreparedShape, &Correspondences)],
        options: &ConfidenceOptions,
    ) -> Result<ConfidenceInfo> {
        let k1 = self.k1;
        let record = self.subspace.as_ref().ok_or(Error::Empty { what: "stable subspace of the model" })?;
        record.reference.matches(reference, k1).map_err(|reason| Error::ModelFormat {
            reason: format!("not the model's reference: {reason}"),
        })?;
        let Y = record.matrix(k1)?;
        let maps = training
            .iter()
            .map(|(shape, _)| {
                let pair = PairProblem::new(reference, shape, k1, self.k2, None)?;
                let C = weighted_fmap(&pair, &self.weights, &self.weighted)?;
                reduced_point_map(C.as_ref(), reference.basis.Phi(), shape.basis.Phi(), Some(Y.as_ref()))
            })
            .collect::<Result<Vec<PointMap>>>()?;
        let observations: Vec<TrainingObservation<'_>> =
            maps.iter().zip(training).map(|(T_21, (_, rows))| TrainingObservation { T_21, rows }).collect();
        let (confidence, info) = training_confidence(reference_mesh, reference, &observations, options)?;
        if let Some(record) = self.subspace.as_mut() {
            record.expected_error = Some(confidence.expected_error);
        }
        Ok(info)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bank::DescriptorRecipe;
    use opsurf_mesh_io::generate::icosphere;
    use opsurf_spectral::EigsOptions;

    fn sphere() -> (TriMesh, PreparedShape) {
        let mesh = icosphere(3);
        let opts = EigsOptions::default();
        let (b, _) =
            opsurf_spectral::laplacian_basis(&mesh, 30, opsurf_fem_operators::MassKind::Lumped, &opts)
                .expect("test fixture");
        let area: f64 =
            opsurf_fem_operators::mass(&mesh, opsurf_fem_operators::MassKind::Lumped).val().iter().sum();
        let recipe = DescriptorRecipe::from_spectrum(&b.Lambda, area, 30, 4, 4).expect("test fixture");
        let shape = PreparedShape::new(&mesh, 30, &recipe, &opts).expect("test fixture");
        (mesh, shape)
    }

    #[test]
    fn exact_maps_have_zero_expected_error_and_full_confidence() {
        let (mesh, shape) = sphere();
        let n = mesh.n_vertices();
        let T = PointMap::new((0..n as u32).collect(), n).expect("test fixture");
        let rows = Correspondences::identity(n).expect("test fixture");
        let obs = [TrainingObservation { T_21: &T, rows: &rows }];
        let (conf, info) =
            training_confidence(&mesh, &shape, &obs, &ConfidenceOptions::default()).expect("test fixture");
        assert_eq!(info.n_observed, n);
        assert_eq!(info.mean_training_error, 0.0);
        assert!(conf.expected_error.iter().all(|&e| e.abs() < 1e-12));
        assert!(conf.confidence.iter().all(|&c| c == 1.0));
    }

    #[test]
    fn errors_concentrated_on_one_side_lower_the_confidence_there() {
        let (mesh, shape) = sphere();
        let n = mesh.n_vertices();
        let p = mesh.positions();
        // Vertices of the upper cap are sent to their antipode-ish neighbour far away: the
        // map is wrong for z > 0.5 and exact elsewhere.
        let lowest = (0..n).min_by(|&a, &b| p[a][2].total_cmp(&p[b][2])).expect("test fixture") as u32;
        let T = PointMap::new((0..n).map(|v| if p[v][2] > 0.5 { lowest } else { v as u32 }).collect(), n)
            .expect("test fixture");
        let rows = Correspondences::identity(n).expect("test fixture");
        let obs = [TrainingObservation { T_21: &T, rows: &rows }];
        let (conf, info) =
            training_confidence(&mesh, &shape, &obs, &ConfidenceOptions::default()).expect("test fixture");
        assert!(info.mean_training_error > 0.0);
        let mean_over = |pick: &dyn Fn(usize) -> bool| {
            let v: Vec<f64> = (0..n).filter(|&i| pick(i)).map(|i| conf.confidence[i]).collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let top = mean_over(&|i| p[i][2] > 0.7);
        let bottom = mean_over(&|i| p[i][2] < -0.3);
        assert!(top < 0.5 && bottom > 0.8, "confidence top {top}, bottom {bottom}");
        // The pull-back through the identity is the confidence itself.
        let id = PointMap::new((0..n as u32).collect(), n).expect("test fixture");
        assert_eq!(conf.pull_back(&id).expect("test fixture"), conf.confidence);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let (mesh, shape) = sphere();
        let n = mesh.n_vertices();
        assert!(matches!(
            training_confidence(&mesh, &shape, &[], &ConfidenceOptions::default()),
            Err(Error::Empty { .. })
        ));
        let small = PointMap::new(vec![0; n], 10).expect("test fixture");
        let rows = Correspondences::identity(n).expect("test fixture");
        let obs = [TrainingObservation { T_21: &small, rows: &rows }];
        assert!(matches!(
            training_confidence(&mesh, &shape, &obs, &ConfidenceOptions::default()),
            Err(Error::SizeMismatch { .. })
        ));
        let T = PointMap::new((0..n as u32).collect(), n).expect("test fixture");
        let obs = [TrainingObservation { T_21: &T, rows: &rows }];
        let bad = ConfidenceOptions { smoothing: f64::NAN, ..ConfidenceOptions::default() };
        assert!(matches!(
            training_confidence(&mesh, &shape, &obs, &bad),
            Err(Error::InvalidParameter { .. })
        ));
    }
}
