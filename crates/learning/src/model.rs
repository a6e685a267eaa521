//! A learned model as a value that can be saved and loaded: a small JSON document holding the
//! descriptor recipe, the basis sizes, the learned weights and the stable subspace, so training
//! and matching can run apart.
//!
//! # File format (`format = "opsurf-learning-model"`, `version = 1`)
//!
//! ```text
//! {
//!   "format": "opsurf-learning-model", "version": 1,
//!   "recipe": { "n_eigenpairs": 100, "hks_times": [τ…], "wks_energies": [ẽ…], "wks_sigma": σ },
//!   "basis_size": 100,          // eigenpairs computed per shape (≥ k1, k2, n_eigenpairs)
//!   "k1": 50, "k2": 50,         // C_12 is k2 × k1 (shape 1 = reference)
//!   "weighted": { "mu": 1e-3, "ridge": 1e-8 },
//!   "descriptor_names": ["hks(tau=…)", …, "wks(e=…)", …],
//!   "weights": [w_1, …, w_p],   // on the simplex
//!   "subspace": null | {
//!     "Y": [[…k1…], …d columns…], "error_spectrum": [σ_1², …, σ_k1²],
//!     "reference": { "n_vertices": n, "area": a, "Lambda": [λ_1 … λ_k1] },
//!     "expected_error": null | [e(x) for each of the n vertices of the reference]
//!   },
//!   "training": { "n_pairs": m, "uniform_loss": L(1/p), "final_loss": L(w*) }
//! }
//! ```
//!
//! HKS times and WKS energies are area-free (see [`crate::bank`]). The subspace is expressed in
//! the reference's basis; the fingerprint lets [`crate::match_with_model`] check that shape 1 is
//! that reference (same vertex count, area and eigenvalues) before using it.

use std::path::Path;

use faer::Mat;
use opsurf_mesh_io::TriMesh;
use opsurf_spectral::EigsOptions;
use serde::{Deserialize, Serialize};

use crate::bank::{DescriptorRecipe, PreparedShape};
use crate::subspace::{StableSubspace, stable_subspace, training_residuals};
use crate::train::{TrainConfig, TrainInfo, TrainProgress, train_with_progress};
use crate::weighted::{PairProblem, WeightedConfig};
use crate::{Error, Result};

/// The format tag of a model file.
pub const MODEL_FORMAT: &str = "opsurf-learning-model";
/// The version written by this crate.
pub const MODEL_VERSION: u32 = 1;

/// What identifies the reference shape of a stable subspace.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceFingerprint {
    /// Vertex count.
    pub n_vertices: usize,
    /// Total area.
    pub area: f64,
    /// The first k1 eigenvalues.
    pub Lambda: Vec<f64>,
}

impl ReferenceFingerprint {
    /// The fingerprint of a prepared shape (first k1 eigenvalues).
    #[must_use]
    pub fn of(shape: &PreparedShape, k1: usize) -> Self {
        Self {
            n_vertices: shape.n_vertices(),
            area: shape.area,
            Lambda: shape.basis.Lambda[..k1.min(shape.basis.k())].to_vec(),
        }
    }

    /// `Ok` when `shape` is this reference (vertex count, area to 1e-9 and eigenvalues to 1e-6
    /// relative), else why not.
    ///
    /// # Errors
    /// A message naming the first difference.
    pub fn matches(&self, shape: &PreparedShape, k1: usize) -> std::result::Result<(), String> {
        if shape.n_vertices() != self.n_vertices {
            return Err(format!("{} vertices, the reference has {}", shape.n_vertices(), self.n_vertices));
        }
        if (shape.area - self.area).abs() > 1e-9 * self.area.abs() {
            return Err(format!("area {}, the reference has {}", shape.area, self.area));
        }
        let k = k1.min(self.Lambda.len()).min(shape.basis.k());
        let scale = self.Lambda.iter().fold(0.0_f64, |m, l| m.max(l.abs())).max(f64::MIN_POSITIVE);
        for i in 0..k {
            if (shape.basis.Lambda[i] - self.Lambda[i]).abs() > 1e-6 * scale {
                return Err(format!(
                    "eigenvalue {i} is {}, the reference has {}",
                    shape.basis.Lambda[i], self.Lambda[i]
                ));
            }
        }
        Ok(())
    }
}

/// A stored stable subspace.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SubspaceRecord {
    /// The d columns of Y, each of length k1.
    pub Y: Vec<Vec<f64>>,
    /// The error spectrum (k1 values, ascending).
    pub error_spectrum: Vec<f64>,
    /// The reference the subspace lives on.
    pub reference: ReferenceFingerprint,
    /// The expected error `e(x)` of the subspace maps at each vertex of the reference
    /// ([`crate::training_confidence`]), if measured; absent in older files.
    #[serde(default)]
    pub expected_error: Option<Vec<f64>>,
}

impl SubspaceRecord {
    /// Y as a k1 × d matrix.
    ///
    /// # Errors
    /// [`Error::ModelFormat`] when a column does not have k1 entries.
    pub fn matrix(&self, k1: usize) -> Result<Mat<f64>> {
        if let Some(j) = self.Y.iter().position(|c| c.len() != k1) {
            return Err(Error::ModelFormat {
                reason: format!("subspace column {j} does not have k1 = {k1} entries"),
            });
        }
        Ok(Mat::from_fn(k1, self.Y.len(), |i, j| self.Y[j][i]))
    }
}

/// A summary of the training run stored with the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// Training pairs.
    pub n_pairs: usize,
    /// Loss at uniform weights.
    pub uniform_loss: f64,
    /// Loss at the learned weights.
    pub final_loss: f64,
}

/// A learned model (see the module docs for the file format).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// [`MODEL_VERSION`].
    pub version: u32,
    /// The descriptor recipe.
    pub recipe: DescriptorRecipe,
    /// Eigenpairs computed per shape.
    pub basis_size: usize,
    /// Basis functions of shape 1 (columns of `C_12`).
    pub k1: usize,
    /// Basis functions of shape 2 (rows of `C_12`).
    pub k2: usize,
    /// The weighted map's parameters.
    pub weighted: WeightedConfig,
    /// One name per descriptor.
    pub descriptor_names: Vec<String>,
    /// The learned weights (on the simplex).
    pub weights: Vec<f64>,
    /// The stable subspace, if learned.
    pub subspace: Option<SubspaceRecord>,
    /// The training summary.
    pub training: TrainingSummary,
}

/// Options of [`learn`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearnConfig {
    /// The weight optimisation.
    pub train: TrainConfig,
    /// The stable subspace dimension d (None: no subspace). Only meaningful when every
    /// training pair has the same shape 1 (the reference).
    pub subspace_dim: Option<usize>,
}

impl Default for LearnConfig {
    fn default() -> Self {
        Self { train: TrainConfig::default(), subspace_dim: Some(30) }
    }
}

/// Trains a model: the weights on `pairs` (all built with `recipe`, sizes k1 × k2) and, when
/// `reference` is given and `subspace_dim` is set, the stable subspace on that reference (the
/// shape 1 of every pair).
///
/// # Errors
/// The errors of [`crate::train()`] and [`stable_subspace`]; [`Error::SizeMismatch`] for pairs of
/// other sizes or descriptor counts than the recipe.
pub fn learn(
    pairs: &[PairProblem],
    reference: Option<&PreparedShape>,
    recipe: &DescriptorRecipe,
    basis_size: usize,
    config: &LearnConfig,
    progress: &mut dyn FnMut(TrainProgress),
) -> Result<(Model, TrainInfo, Option<StableSubspace>)> {
    recipe.validate()?;
    let first = pairs.first().ok_or(Error::Empty { what: "training pairs" })?;
    let (k1, k2) = (first.k1(), first.k2());
    for pair in pairs {
        if pair.k1() != k1 || pair.k2() != k2 {
            return Err(Error::SizeMismatch {
                what: "basis sizes of a training pair (k1)",
                expected: k1,
                found: pair.k1(),
            });
        }
        if pair.n_descriptors() != recipe.n_descriptors() {
            return Err(Error::SizeMismatch {
                what: "descriptors of a training pair (recipe)",
                expected: recipe.n_descriptors(),
                found: pair.n_descriptors(),
            });
        }
    }
    let (weights, info) = train_with_progress(pairs, &config.train, progress)?;
    let subspace = match (reference, config.subspace_dim) {
        (Some(r), Some(d)) => {
            let residuals = training_residuals(pairs, &weights, &config.train.weighted)?;
            Some((stable_subspace(&residuals, d)?, ReferenceFingerprint::of(r, k1)))
        }
        _ => None,
    };
    let model = Model {
        format: MODEL_FORMAT.to_string(),
        version: MODEL_VERSION,
        recipe: recipe.clone(),
        basis_size,
        k1,
        k2,
        weighted: config.train.weighted,
        descriptor_names: recipe.names(),
        weights,
        subspace: subspace.as_ref().map(|(s, reference)| SubspaceRecord {
            Y: (0..s.dim()).map(|j| s.Y.col(j).iter().copied().collect()).collect(),
            error_spectrum: s.error_spectrum.clone(),
            reference: reference.clone(),
            expected_error: None,
        }),
        training: TrainingSummary {
            n_pairs: pairs.len(),
            uniform_loss: info.uniform_loss,
            final_loss: info.final_loss,
        },
    };
    Ok((model, info, subspace.map(|(s, _)| s)))
}

impl Model {
    /// Checks the format tag, version, sizes and finiteness.
    ///
    /// # Errors
    /// [`Error::ModelFormat`] naming the inconsistent field.
    pub fn validate(&self) -> Result<()> {
        let bad = |reason: String| Err(Error::ModelFormat { reason });
        if self.format != MODEL_FORMAT {
            return bad(format!("format is \"{}\", expected \"{MODEL_FORMAT}\"", self.format));
        }
        if self.version != MODEL_VERSION {
            return bad(format!("version {} is not supported (expected {MODEL_VERSION})", self.version));
        }
        self.recipe.validate().or_else(|e| bad(format!("recipe: {e}")))?;
        let p = self.recipe.n_descriptors();
        if self.weights.len() != p {
            return bad(format!("{} weights for {p} descriptors", self.weights.len()));
        }
        if let Some(i) = self.weights.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
            return bad(format!("weight {i} is {} (must be finite and ≥ 0)", self.weights[i]));
        }
        if self.weights.iter().sum::<f64>() <= 0.0 {
            return bad("the weights sum to 0".to_string());
        }
        if self.k1 == 0
            || self.k2 == 0
            || self.k1.max(self.k2).max(self.recipe.n_eigenpairs) > self.basis_size
        {
            return bad(format!(
                "sizes k1 = {}, k2 = {}, n_eigenpairs = {} must be ≥ 1 and ≤ basis_size = {}",
                self.k1, self.k2, self.recipe.n_eigenpairs, self.basis_size
            ));
        }
        self.weighted.validate().or_else(|e| bad(format!("weighted: {e}")))?;
        if let Some(s) = &self.subspace {
            if s.Y.is_empty() || s.Y.len() > self.k1 {
                return bad(format!("subspace dimension {} not in 1..=k1 = {}", s.Y.len(), self.k1));
            }
            s.matrix(self.k1)?;
            if s.Y.iter().flatten().chain(&s.error_spectrum).any(|v| !v.is_finite()) {
                return bad("non-finite entry in the subspace".to_string());
            }
            if let Some(e) = &s.expected_error {
                if e.len() != s.reference.n_vertices {
                    return bad(format!(
                        "{} expected errors for a reference of {} vertices",
                        e.len(),
                        s.reference.n_vertices
                    ));
                }
                if let Some(i) = e.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
                    return bad(format!("expected error {i} is {} (must be finite and ≥ 0)", e[i]));
                }
            }
        }
        Ok(())
    }

    /// Prepares a mesh with the model's basis size and recipe (lumped mass, default
    /// eigensolver options unless given).
    ///
    /// # Errors
    /// As [`PreparedShape::new`].
    pub fn prepare(&self, mesh: &TriMesh, options: &EigsOptions) -> Result<PreparedShape> {
        PreparedShape::new(mesh, self.basis_size, &self.recipe, options)
    }

    /// The model as pretty JSON.
    ///
    /// # Errors
    /// [`Error::ModelFormat`] if serialisation fails (a non-finite number).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| Error::ModelFormat { reason: e.to_string() })
    }

    /// Parses and validates a model.
    ///
    /// # Errors
    /// [`Error::ModelFormat`] with serde's line and column, or the failed check.
    pub fn from_json(text: &str) -> Result<Self> {
        let model: Self =
            serde_json::from_str(text).map_err(|e| Error::ModelFormat { reason: e.to_string() })?;
        model.validate()?;
        Ok(model)
    }

    /// Writes the model to a file.
    ///
    /// # Errors
    /// [`Error::Io`] naming the path.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_json()?)
            .map_err(|source| Error::Io { path: path.display().to_string(), source })
    }

    /// Reads a model from a file.
    ///
    /// # Errors
    /// [`Error::Io`] naming the path, [`Error::ModelFormat`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        Self::from_json(&text)
    }
}
