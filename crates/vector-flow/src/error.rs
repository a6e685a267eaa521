//! The error type of the vector-flow crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong when building field bases, exponentials, advecting points or optimising
/// a flow.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A matrix, basis or point set that must not be empty is empty.
    ///
    /// Happens for a basis with no function, a field basis with no field, or a map with no
    /// point; give at least one of each.
    #[error("{what} is empty")]
    Empty {
        /// What was empty.
        what: &'static str,
    },
    /// A value is NaN or infinite.
    ///
    /// Usually a basis or a functional map computed on a degenerate mesh, or a diverging
    /// optimisation; clean the input first.
    #[error("non-finite value {value} in {what} at index {index}")]
    NonFinite {
        /// The input holding it (`"C_star"`, `"field"`, `"barycentric"`, ...).
        what: &'static str,
        /// Flat index (row-major for matrices: `row · ncols + col`) or point index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// Two operands have incompatible sizes.
    ///
    /// The message names the operation and both sizes; pass bases, maps and meshes of the same
    /// pair of shapes, in the documented direction (points of the source live on the target).
    #[error("{operation}: {left} has size {left_size} but {right} has size {right_size}")]
    SizeMismatch {
        /// The operation that detected it.
        operation: &'static str,
        /// Name of the first operand.
        left: &'static str,
        /// Its size.
        left_size: String,
        /// Name of the second operand.
        right: &'static str,
        /// Its size.
        right_size: String,
    },
    /// More fields or basis functions were asked for than the basis holds.
    ///
    /// The field basis uses eigenfunctions 2..K+1, so K must be below the number of computed
    /// eigenpairs; compute more eigenpairs or ask for fewer fields.
    #[error("{what}: {needed} functions needed but the basis has {available}")]
    BasisTooSmall {
        /// What needed them.
        what: &'static str,
        /// How many were needed.
        needed: usize,
        /// How many there are.
        available: usize,
    },
    /// A point refers to a face the mesh does not have.
    ///
    /// Points are `(face, barycentric)` pairs on the target mesh; check that the map was built
    /// for this mesh.
    #[error("point {point} lies on face {face}, but the mesh has {n_faces} faces")]
    FaceOutOfRange {
        /// The point index.
        point: usize,
        /// Its face.
        face: u32,
        /// The number of faces of the mesh.
        n_faces: usize,
    },
    /// A vertex index is out of range (in an initial vertex map, for instance).
    ///
    /// Check the index base (0-based here) and the direction of the map.
    #[error("entry {entry} refers to vertex {vertex}, but the mesh has {n_vertices} vertices")]
    VertexOutOfRange {
        /// The entry (source vertex) holding it.
        entry: usize,
        /// The vertex index.
        vertex: u32,
        /// The number of vertices.
        n_vertices: usize,
    },
    /// Barycentric coordinates that are negative beyond rounding or do not sum to one.
    ///
    /// Each point needs `b_j ≥ 0` and `Σ b_j = 1` (to 1e-9); renormalise them first.
    #[error("point {point} has invalid barycentric coordinates {bary:?}")]
    InvalidBarycentric {
        /// The point index.
        point: usize,
        /// Its coordinates.
        bary: [f64; 3],
    },
    /// An edge is shared by more than two faces, so points cannot cross it unambiguously.
    ///
    /// Advection needs an edge-manifold mesh; repair it (split the non-manifold edges) first.
    #[error("edge ({a}, {b}) is shared by more than two faces (third: face {face})")]
    NonManifoldEdge {
        /// First vertex of the edge.
        a: u32,
        /// Second vertex of the edge.
        b: u32,
        /// A face beyond the second one on that edge.
        face: usize,
    },
    /// A face has zero area, so its barycentric velocity is undefined.
    ///
    /// Remove degenerate faces (collapse them) before advecting points or building fields.
    #[error("face {face} has zero area")]
    DegenerateFace {
        /// The face index.
        face: usize,
    },
    /// A parameter is outside its valid range.
    ///
    /// The message names it and the range; use a value inside it.
    #[error("parameter {name} = {value} is invalid: {expected}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range, in words.
        expected: &'static str,
    },
    /// The matrix exponential could not be evaluated: the Padé denominator was singular or the
    /// norm is too large for scaling and squaring in f64.
    ///
    /// Happens only for matrices with a huge norm (beyond 1e300) or non-finite entries; scale
    /// the field down.
    #[error("matrix exponential failed: {reason}")]
    Exponential {
        /// Why.
        reason: &'static str,
    },
    /// An operator from fem-operators failed.
    #[error(transparent)]
    Operators(#[from] opsurf_fem_operators::Error),
    /// A functional-map operation failed.
    #[error(transparent)]
    Fmap(#[from] opsurf_fmap::Error),
}

/// A size as text, for [`Error::SizeMismatch`].
pub(crate) fn size2(rows: usize, cols: usize) -> String {
    format!("{rows} × {cols}")
}
