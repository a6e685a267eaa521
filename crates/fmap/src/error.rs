//! The error type of the functional-map crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong when building, converting, estimating or refining maps.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A matrix or map that must not be empty is empty (zero rows, columns or vertices).
    ///
    /// Happens for a `k = 0` functional map, a point map of a shape without vertices, or a
    /// basis with no column; give at least one vertex and one basis function.
    #[error("{what} is empty")]
    Empty {
        /// What was empty.
        what: &'static str,
    },
    /// An entry is NaN or infinite.
    ///
    /// Usually a basis or descriptor computed on a degenerate mesh; clean the mesh or the input
    /// matrix first.
    #[error("non-finite entry {value} in {what} at (row {row}, column {col})")]
    NonFinite {
        /// The matrix holding it (`"C_12"`, `"Phi1"`, `"F2"`, ...).
        what: &'static str,
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// A point map sends a vertex of shape 2 to a vertex index that shape 1 does not have.
    ///
    /// `T_21[vertex] = target` must be below `n1`; check the index base (0-based here) and the
    /// direction of the map (T_21 goes from shape 2 to shape 1).
    #[error("point map T_21 sends vertex {vertex} of shape 2 to {target}, but shape 1 has {n1} vertices")]
    IndexOutOfRange {
        /// The vertex of shape 2.
        vertex: usize,
        /// Its image.
        target: u32,
        /// The number of vertices of shape 1.
        n1: usize,
    },
    /// A shape has more vertices than a `u32` index can address.
    ///
    /// Point maps store `u32` indices; split the mesh or decimate it.
    #[error("shape has {n_vertices} vertices, more than u32 indices can address")]
    TooManyVertices {
        /// The number of vertices.
        n_vertices: usize,
    },
    /// Two operands have incompatible shapes.
    ///
    /// The message names the operation and both operands; pass the bases, masses and maps of the
    /// same pair of shapes, in the documented direction (shape 1 is the source of `C_12`).
    #[error("{operation}: {left} is {left_rows} × {left_cols} but {right} is {right_rows} × {right_cols}")]
    ShapeMismatch {
        /// The operation that detected it.
        operation: &'static str,
        /// Name of the first operand.
        left: &'static str,
        /// Its rows.
        left_rows: usize,
        /// Its columns.
        left_cols: usize,
        /// Name of the second operand.
        right: &'static str,
        /// Its rows.
        right_rows: usize,
        /// Its columns.
        right_cols: usize,
    },
    /// A basis has fewer functions than the operation needs.
    ///
    /// Compute more eigenpairs (`k` at least the size asked for), or ask for a smaller map.
    #[error("basis of shape {shape} has {available} functions but {needed} are needed")]
    BasisTooSmall {
        /// 1 or 2.
        shape: u8,
        /// Functions needed.
        needed: usize,
        /// Functions available.
        available: usize,
    },
    /// A parameter is out of its valid range.
    ///
    /// The message names the parameter and the valid range; see the config struct's docs.
    #[error("invalid parameter {name} = {value}: expected {expected}")]
    InvalidParameter {
        /// Name of the parameter.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// The valid range.
        expected: &'static str,
    },
    /// The sub-sampled least-squares conversion has fewer samples than basis functions of
    /// shape 2, so the fit `Φ2[S, :] C = Φ1[T_21(S), :]` is under-determined.
    ///
    /// Use at least `k2` samples (in practice several times more).
    #[error("{samples} samples cannot determine a map with k2 = {k2} rows; use at least k2 samples")]
    TooFewSamples {
        /// Number of samples given.
        samples: usize,
        /// Rows of the map.
        k2: usize,
    },
    /// A sample index is not a vertex of shape 2.
    ///
    /// Samples are 0-based vertex indices of shape 2 (the domain of `T_21`).
    #[error("sample {sample} is not a vertex of shape 2, which has {n2} vertices")]
    SampleOutOfRange {
        /// The sample index.
        sample: u32,
        /// The number of vertices of shape 2.
        n2: usize,
    },
    /// A linear system that should be positive definite is not (numerically).
    ///
    /// In the closed-form estimation this means the descriptors do not determine row `row` of
    /// `C_12` and the ridge is zero; raise [`crate::FitConfig::ridge`], add descriptors, or
    /// raise the Laplacian weight.
    #[error("the {what} system of row {row} is not positive definite")]
    NotPositiveDefinite {
        /// Which system.
        what: &'static str,
        /// The row of `C_12`.
        row: usize,
    },
    /// A dense factorisation (SVD, QR) failed to converge.
    ///
    /// Happens only for pathological (e.g. huge-magnitude) input; rescale the input.
    #[error("{what} failed to converge")]
    Factorization {
        /// Which factorisation.
        what: &'static str,
    },
    /// A descriptor column could not be A-normalised (zero or non-finite A-norm), or another
    /// descriptor-module failure.
    ///
    /// Drop constant-zero descriptor columns before fitting.
    #[error("descriptor: {0}")]
    Descriptor(#[from] opsurf_spectral::Error),
    /// A vertex index in a ground truth, symmetry map, or distance query is not a vertex of
    /// the shape it refers to.
    ///
    /// Check the index base (0-based in memory; `.vts`/`.sym` files are read as 1-based) and
    /// which shape each list indexes (shape 2 is the domain of `T_21`).
    #[error("{what}: row {row} holds vertex {vertex}, but the shape has {n} vertices")]
    VertexOutOfRange {
        /// Which list.
        what: &'static str,
        /// The 0-based row.
        row: usize,
        /// The offending index.
        vertex: u32,
        /// Vertices of the shape.
        n: usize,
    },
    /// Two lists that must correspond row by row have different lengths.
    ///
    /// Happens for `.vts` files of different collections, a symmetry or dense map file of
    /// another mesh, or vertex areas of the wrong shape; pair files of the same collection.
    #[error("{what}: {left} against {right}")]
    CorrespondenceLength {
        /// Which lists.
        what: &'static str,
        /// Length of the first.
        left: usize,
        /// Length of the second.
        right: usize,
    },
    /// Geodesic distances could not be computed (non-manifold edge, no face of positive area,
    /// invalid heat-method options, failed factorisation).
    ///
    /// Clean the mesh (remove degenerate faces, split non-manifold edges) or use the other
    /// method ([`crate::eval::SurfaceDistances::heat`] accepts non-manifold meshes).
    #[error("geodesic distances: {0}")]
    Geodesic(opsurf_spectral::Error),
    /// A ground-truth file could not be read or parsed (the message names the file and line).
    ///
    /// Check the path and the format (one index per line; see the data README).
    #[error("ground truth file: {message}")]
    GroundTruthFile {
        /// The reader's message (file, line, problem).
        message: String,
    },
}
