//! The error type of the learning crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong when preparing shapes, learning weights, extracting stable subspaces,
/// matching with a model or reading / writing a model file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The eigensolver, a descriptor or a geodesic computation of the spectral crate failed.
    ///
    /// The wrapped error names the problem (degenerate mesh, k too large, ...); fix the mesh
    /// or the basis size.
    #[error("spectral: {0}")]
    Spectral(#[from] opsurf_spectral::Error),
    /// A functional-map operation (conversion, nearest neighbours, ZoomOut) failed.
    ///
    /// The wrapped error names the operands; usually a basis smaller than a requested size.
    #[error("functional map: {0}")]
    Fmap(#[from] opsurf_fmap::Error),
    /// A parameter is out of its documented range.
    ///
    /// Happens for a negative or non-finite weight, a zero size, a subspace dimension above
    /// the basis size; the message says what is expected.
    #[error("parameter {name} = {value} is invalid: expected {expected}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// The value given (sizes converted to f64).
        value: f64,
        /// What is expected.
        expected: &'static str,
    },
    /// Two inputs that must agree in size do not.
    ///
    /// Happens when the descriptor counts of two shapes differ (different recipes), a weight
    /// vector does not have one entry per descriptor, a pair's basis sizes differ from the
    /// model's; prepare every shape with the same recipe and sizes.
    #[error("{what}: expected {expected}, found {found}")]
    SizeMismatch {
        /// What was compared.
        what: &'static str,
        /// The expected size.
        expected: usize,
        /// The size found.
        found: usize,
    },
    /// A list that must not be empty is empty.
    ///
    /// Happens for no training pair, no descriptor, no correspondence; give at least one.
    #[error("{what} is empty")]
    Empty {
        /// What was empty.
        what: &'static str,
    },
    /// A value is NaN or infinite.
    ///
    /// Happens for weights or model entries that are not finite; check the input file.
    #[error("non-finite value {value} in {what} at index {index}")]
    NonFinite {
        /// What held it.
        what: &'static str,
        /// Its position.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A ground-truth correspondence names a vertex a shape does not have.
    ///
    /// Check the index base of the correspondence file (1-based `.vts` files must be converted)
    /// and that the file belongs to the mesh.
    #[error("correspondence {row} names vertex {vertex} of shape {shape}, which has {n_vertices} vertices")]
    CorrespondenceOutOfRange {
        /// The row of the correspondence.
        row: usize,
        /// The vertex named.
        vertex: u32,
        /// 1 (source) or 2 (target).
        shape: u8,
        /// The vertices of that shape.
        n_vertices: usize,
    },
    /// Fewer distinct correspondences than basis functions: the ground-truth map cannot be
    /// fitted by least squares.
    ///
    /// Give more correspondences or use smaller bases (k2 at most the number of distinct
    /// target vertices).
    #[error("{distinct} distinct corresponded vertices on shape 2, but k2 = {k2} needs at least as many")]
    TooFewCorrespondences {
        /// Distinct corresponded vertices on shape 2.
        distinct: usize,
        /// The basis size that needs them.
        k2: usize,
    },
    /// A per-row system `M_{i,r}(w)` is not positive definite (numerically).
    ///
    /// Happens with zero weights on every informative descriptor and no ridge; use a ridge > 0.
    #[error("weighted system of pair {pair}, row {row} is not positive definite (use a ridge > 0)")]
    NotPositiveDefinite {
        /// The pair index.
        pair: usize,
        /// The row of C.
        row: usize,
    },
    /// The stable subspace of a model belongs to another reference shape than the one given.
    ///
    /// A subspace Y is expressed in the reference's basis; pass the reference the model was
    /// trained on as shape 1, or match without the subspace.
    #[error("shape 1 does not match the model's reference ({reason})")]
    ReferenceMismatch {
        /// What differs (vertex count, area, eigenvalues).
        reason: String,
    },
    /// A model file could not be parsed or holds inconsistent data.
    ///
    /// The message names the field; regenerate the model with `opsurf learn`.
    #[error("model file: {reason}")]
    ModelFormat {
        /// What is wrong.
        reason: String,
    },
    /// Reading or writing a file failed.
    ///
    /// The message names the path; check it exists and is writable.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}
