//! The error type of the viz crate.

use std::path::PathBuf;

/// Everything that can go wrong while drawing or writing a figure.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An image of zero width or height, or one too large to allocate (more than 2^28 pixels).
    /// Fix: ask for a size between 1×1 and 16384×16384.
    #[error("invalid image size {width}×{height}")]
    InvalidSize {
        /// Requested width in pixels.
        width: usize,
        /// Requested height in pixels.
        height: usize,
    },
    /// A colouring or scalar field whose length does not match the mesh (per vertex or per face).
    /// Fix: pass one value per vertex (or per face for face colourings).
    #[error("{what}: expected {expected} values, got {got}")]
    LengthMismatch {
        /// Which input, e.g. `vertex colours`.
        what: &'static str,
        /// The mesh's vertex or face count.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A NaN or infinite value where a finite one is needed (plot data, scalar field, overlay point).
    /// Fix: filter or replace the value before plotting.
    #[error("{what}: non-finite value {value} at index {index}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Position of the offending value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A plot with no data point at all, or a mesh with no face: there is nothing to frame.
    /// Fix: add a series with at least one point (or a mesh with a face).
    #[error("nothing to draw: {0}")]
    Empty(&'static str),
    /// Writing the output file failed (no partial file is left at `path`).
    #[error("writing {}: {source}", path.display())]
    Io {
        /// The destination.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
}

/// The result type of the viz crate.
pub type Result<T> = std::result::Result<T, Error>;
