//! Figures for opsurf: meshes rendered to PNG by a small software rasteriser, and line,
//! scatter and bar plots written as SVG or PNG.
//!
//! This crate serves the tools on top of the library (the `opsurf` CLI, `cargo xtask`, tests,
//! benches); no library crate depends on it, so depending on one opsurf crate never pulls in
//! graphics code. It has no dependency beyond mesh-io and thiserror: PNG encoding (zlib with
//! LZ77 and the fixed DEFLATE code), the rasteriser and a 5×7 bitmap font are written here.
//!
//! # Rendering
//! [`Scene`] draws a [`TriMesh`](opsurf_mesh_io::TriMesh) under an orthographic [`Camera`]
//! with a z-buffer. A pixel's colour is `s · Σ_i b_i c_i`, the barycentric interpolation of
//! the vertex colours `c_i` scaled by the two-sided Lambert term
//! `s = 0.25 + 0.75 |n · l|` for a head-light `l`; `n` is the interpolated area-weighted vertex
//! normal (or the face normal with [`Shading::Flat`]). Edges, when asked for, darken pixels
//! whose distance to a triangle side, `min_i b_i h_i` with `h_i` the altitudes in pixels, is
//! below one pixel. Renders are supersampled and box-filtered.
//!
//! # Plots
//! [`Plot`] lays out axes with 1-2-5 ticks, series ([`Series`]: lines, markers, labels) or
//! bars, a legend and labels once, and draws through the same code path to SVG and to PNG.
//!
//! ```
//! use opsurf_viz::{Coloring, Colormap, Plot, RenderOptions, Scene, Series, scalar_colors};
//! let mesh = opsurf_mesh_io::generate::icosphere(2);
//! let height: Vec<f64> = mesh.positions().iter().map(|p| p[1]).collect();
//! let colors = scalar_colors(&height, Colormap::Viridis, None)?;
//! let image = Scene::new(&mesh, Coloring::PerVertex(&colors))
//!     .render(&RenderOptions { width: 64, height: 64, ..RenderOptions::default() })?;
//! assert_eq!((image.width(), image.height()), (64, 64));
//! let svg = Plot { series: vec![Series::line("y = x²", vec![[0.0, 0.0], [1.0, 1.0], [2.0, 4.0]])], ..Plot::default() }
//!     .to_svg(320, 240)?;
//! assert!(svg.starts_with("<svg"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Current limitations
//! - Orthographic projection only; no shadows, no transparency.
//! - The PNG font covers ASCII letters (upper case), digits and common punctuation; other
//!   characters show as a box. SVG output has no such limit.
//! - Single-threaded; a 50k-face mesh at 640×640 with 2× supersampling renders in well under a
//!   second, which is enough for figures.

mod color;
mod error;
mod font;
mod image;
mod plot;
mod png;
mod render;

pub use color::{Colormap, position_colors, scalar_colors};
pub use error::{Error, Result};
pub use image::{Image, Rgb};
pub use plot::{Mark, PALETTE, Plot, Series, ticks};
pub use render::{Axis, Camera, Coloring, RenderOptions, Scene, Shading, bounds};

use std::path::Path;

/// Writes `bytes` to a temporary file beside `path`, then renames it into place, so a failed
/// write never leaves a truncated figure at `path`.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |source| Error::Io { path: path.to_path_buf(), source };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    if let Err(e) = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saving_is_atomic_and_reports_the_path() {
        let dir = std::env::temp_dir().join(format!("opsurf-viz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("valid test input");
        let img = Image::new(4, 4, Rgb::WHITE).expect("valid test input");
        let path = dir.join("x.png");
        img.save_png(&path).expect("valid test input");
        assert_eq!(&std::fs::read(&path).expect("valid test input")[..4], b"\x89PNG");
        let missing = dir.join("no/such/dir/x.png");
        assert!(matches!(img.save_png(&missing), Err(Error::Io { path, .. }) if path == missing));
        std::fs::remove_dir_all(&dir).expect("valid test input");
    }
}
