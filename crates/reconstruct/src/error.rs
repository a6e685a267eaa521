//! The crate's error type.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong while recovering areas, lengths or an embedding.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An input has the wrong size (operator not n × n, basis with the wrong number of rows,
    /// a target vector of the wrong length). Fix: pass data built on the same mesh and basis.
    #[error("{what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was being checked.
        what: &'static str,
        /// The size that was expected.
        expected: usize,
        /// The size that was found.
        got: usize,
    },
    /// A NaN or infinite value in an input. Fix: clean the operator or mesh that produced it.
    #[error("non-finite value {value} in {what} at index {index}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Linear (row-major) index of the first offending value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A face of the base mesh has zero area (or a NaN one), so the cotangent weights and the
    /// Jacobians are undefined there. Fix: remove degenerate faces of the base mesh.
    #[error("face {face} of the base mesh is degenerate (area {area:e})")]
    DegenerateFace {
        /// The face.
        face: usize,
        /// Its area.
        area: f64,
    },
    /// An edge is shared by more than two faces; the length system of spec §3.3 assumes an
    /// edge-manifold mesh. Fix: repair the non-manifold edge.
    #[error("edge ({i}, {j}) is shared by {count} faces (at most 2 are supported)")]
    NonManifoldEdge {
        /// First vertex (smaller index).
        i: usize,
        /// Second vertex.
        j: usize,
        /// Number of incident faces.
        count: usize,
    },
    /// The linear system is rank deficient and the options ask for an error rather than the
    /// regularised (prior-completed) answer. Fix: allow regularisation, or give more data
    /// (a larger k, a mesh without all-even vertex degrees).
    #[error(
        "{system} system is rank deficient: {null_dim} null direction(s) among {unknowns} unknowns (smallest singular value ratio {ratio:e})"
    )]
    RankDeficient {
        /// Which system ("area", "length", ...).
        system: &'static str,
        /// Number of detected null directions.
        null_dim: usize,
        /// Number of unknowns.
        unknowns: usize,
        /// σ_min / σ_max estimated.
        ratio: f64,
    },
    /// The requested k exceeds the number of basis columns available. Fix: lower k or pass a
    /// larger basis.
    #[error("k = {k} requested but only {available} basis functions are available")]
    KTooLarge {
        /// Requested k.
        k: usize,
        /// Available columns.
        available: usize,
    },
    /// A parameter is outside its valid range. Fix: see the option's documentation.
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it is invalid.
        reason: &'static str,
    },
    /// The sparse Cholesky factorisation of a normal matrix failed even after the diagonal
    /// shift (the system is numerically singular beyond repair). Fix: check the inputs for
    /// huge or tiny values; scale the mesh to unit area.
    #[error("sparse factorisation of the {system} normal equations failed: {reason}")]
    Factorization {
        /// Which system.
        system: &'static str,
        /// faer's message.
        reason: String,
    },
    /// Recovered areas or squared lengths are not positive, so no triangle with those
    /// measurements exists (noisy or inconsistent operators). Fix: regularise, or use the
    /// truncated solver whose bounds keep the values positive.
    #[error("recovered {what} {index} is not positive ({value:e})")]
    NotPositive {
        /// "area" or "squared length".
        what: &'static str,
        /// Face or edge index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A file-level problem from mesh-io (reading operators or meshes).
    #[error(transparent)]
    MeshIo(#[from] opsurf_mesh_io::Error),
    /// A deformation operator could not be built (degenerate or collapsed cell, bad field).
    #[error(transparent)]
    Deformation(#[from] opsurf_shape_diff::Error),
}

/// The first non-finite entry of `values`, as an error naming `what`.
pub(crate) fn check_finite(what: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index, value: values[index] }),
        None => Ok(()),
    }
}
