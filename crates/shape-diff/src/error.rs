//! The error type of the shape-difference crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong when assembling parametrised operators, computing shape differences,
/// offsetting a surface or embedding a collection.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A per-face or per-edge vector has the wrong length.
    ///
    /// Happens when areas `a` (one per face, m) or squared lengths `x` (one per edge, |E|, in
    /// the order of [`crate::Topology::edges`]) come from another mesh; pass vectors of the
    /// topology they were computed on.
    #[error("{what} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// The vector.
        what: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A face area is zero, negative or not finite, so `W(x; a)` would divide by it.
    ///
    /// The face is degenerate (or the areas were recovered with noise); remove the sliver or
    /// clamp the areas to a positive floor before assembling.
    #[error("face {face} has area {value}, a positive finite area is needed")]
    NonPositiveArea {
        /// The face.
        face: usize,
        /// Its area.
        value: f64,
    },
    /// A squared edge length, coordinate or matrix entry is NaN or infinite.
    ///
    /// Clean the input (a mesh with NaN coordinates, a corrupt operator file).
    #[error("non-finite value {value} in {what} at index {index}")]
    NonFinite {
        /// What holds it.
        what: &'static str,
        /// The index (edge, vertex, or flattened matrix entry).
        index: usize,
        /// The value.
        value: f64,
    },
    /// The squared lengths of a face violate the triangle inequality (Heron's expression is
    /// negative), so the face has no area.
    ///
    /// The lengths do not come from a Euclidean triangle; check their source.
    #[error("face {face}: squared lengths {squared_lengths:?} violate the triangle inequality")]
    TriangleInequality {
        /// The face.
        face: usize,
        /// Its corner-opposite squared lengths.
        squared_lengths: [f64; 3],
    },
    /// Two operands have incompatible shapes.
    ///
    /// The message names the operation and both operands; pass the bases, operators and maps
    /// of the same pair of shapes, in the documented direction (M is the source).
    #[error("{operation}: {left} is {left_rows} × {left_cols} but {right} is {right_rows} × {right_cols}")]
    ShapeMismatch {
        /// The operation.
        operation: &'static str,
        /// The first operand.
        left: &'static str,
        /// Its rows.
        left_rows: usize,
        /// Its columns.
        left_cols: usize,
        /// The second operand.
        right: &'static str,
        /// Its rows.
        right_rows: usize,
        /// Its columns.
        right_cols: usize,
    },
    /// A dense n × n operator was requested on a mesh too large for it.
    ///
    /// Full-basis operators are stored as sparse pairs; use [`crate::FullShapeDifference::project`]
    /// (source-truncated operators) instead of densifying, or decimate the mesh.
    #[error("dense {n} × {n} operator requested, the limit is {limit}")]
    TooLargeForDense {
        /// The size requested.
        n: usize,
        /// The largest size allowed.
        limit: usize,
    },
    /// A mass matrix (or a Gram matrix `Ψᵀ A Ψ`) is not positive definite, so it cannot be
    /// inverted.
    ///
    /// The mesh has a vertex in no face of positive area, or the basis Ψ has dependent columns;
    /// remove unreferenced vertices or use an independent basis.
    #[error("{what} is not positive definite")]
    NotPositiveDefinite {
        /// The matrix.
        what: &'static str,
    },
    /// A dense factorisation (SVD or eigendecomposition) did not converge.
    ///
    /// Only happens for inputs with huge or non-finite entries; check the operators.
    #[error("{what} did not converge")]
    Decomposition {
        /// The decomposition.
        what: &'static str,
    },
    /// A requested size is zero or larger than what the input offers (basis functions, PCA
    /// dimensions, shapes in a collection).
    ///
    /// Ask for at most `available`.
    #[error("{what}: {requested} requested, {available} available")]
    BadSize {
        /// The quantity.
        what: &'static str,
        /// The size requested.
        requested: usize,
        /// The size available.
        available: usize,
    },
    /// A vertex has no usable normal (it is in no face of positive area, or its face normals
    /// cancel), so the offset surface is undefined there.
    ///
    /// Remove unreferenced vertices and degenerate faces.
    #[error("vertex {vertex} has no normal, the offset surface is undefined there")]
    ZeroNormal {
        /// The vertex.
        vertex: usize,
    },
    /// Offsetting by `t` inverts a face (its normal flips with respect to the original face),
    /// even after the allowed number of halvings of t.
    ///
    /// The offset distance exceeds the local radius of curvature 1/κ; use a smaller τ in
    /// [`crate::OffsetRule`].
    #[error("offset by t = {t} inverts face {face} (normal dot product {dot})")]
    InvertedOffsetFace {
        /// The first inverted face.
        face: usize,
        /// The offset distance.
        t: f64,
        /// `n_T · n_T(t)` (negative).
        dot: f64,
    },
    /// An offset parameter is not positive and finite.
    ///
    /// τ (and t) must be positive finite numbers.
    #[error("offset parameter {name} = {value} must be positive and finite")]
    BadOffset {
        /// The parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The eigensolver failed on the base shape (see the detail).
    ///
    /// Usually a mesh with unreferenced vertices or several components; clean the base mesh or
    /// ask for fewer basis functions.
    #[error("eigensolver failed on the base shape: {detail}")]
    Eigensolver {
        /// The eigensolver's message.
        detail: String,
    },
    /// An error of the mesh-io crate (building an offset mesh).
    #[error(transparent)]
    Mesh(#[from] opsurf_mesh_io::Error),
    /// An error of the fmap crate (point maps, functional maps).
    #[error(transparent)]
    Fmap(#[from] opsurf_fmap::Error),
}

pub(crate) fn mismatch(
    operation: &'static str,
    left: &'static str,
    (left_rows, left_cols): (usize, usize),
    right: &'static str,
    (right_rows, right_cols): (usize, usize),
) -> Error {
    Error::ShapeMismatch { operation, left, left_rows, left_cols, right, right_rows, right_cols }
}
