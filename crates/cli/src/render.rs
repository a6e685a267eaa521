//! `opsurf render MESH --out FILE.png`: a PNG picture of a mesh, coloured by position (the
//! correspondence colouring), uniformly, or by a per-vertex scalar field read from `.npy`
//! (for example the distances `opsurf geodesic` writes or a column of `opsurf basis`).

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use opsurf_viz::{Axis, Camera, Coloring, Colormap, RenderOptions, Rgb, Scene, Shading};
use std::path::PathBuf;

/// Model axes that can point up.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum Up {
    /// x up.
    X,
    /// y up.
    Y,
    /// z up.
    Z,
}

/// Colour maps for `--field`.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum MapName {
    /// Sequential (distances, errors).
    Viridis,
    /// Diverging about 0 (eigenfunctions, signed fields).
    Coolwarm,
    /// Grey ramp.
    Greys,
}

/// Arguments of `opsurf render`.
#[derive(Args, Debug)]
pub(crate) struct RenderArgs {
    /// The mesh file (.off, .obj, .ply, .gltf, .glb).
    mesh: PathBuf,
    /// The PNG file to write.
    #[arg(long, value_name = "FILE.png")]
    out: PathBuf,
    /// Colour by a per-vertex scalar field: a .npy vector of n values, or an n × k matrix with
    /// `--column`.
    #[arg(long, value_name = "FILE.npy")]
    field: Option<PathBuf>,
    /// The column of a matrix `--field` to show (0-based).
    #[arg(long, default_value_t = 0)]
    column: usize,
    /// Colour map for `--field`.
    #[arg(long, value_enum, default_value_t = MapName::Viridis)]
    colormap: MapName,
    /// Without `--field`: one grey instead of the position colouring.
    #[arg(long)]
    plain: bool,
    /// The model axis shown vertical.
    #[arg(long, value_enum, default_value_t = Up::Y)]
    up: Up,
    /// Rotation about the vertical, degrees.
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    azimuth: f64,
    /// Tilt, degrees (positive looks down).
    #[arg(long, default_value_t = 15.0, allow_negative_numbers = true)]
    elevation: f64,
    /// Image width and height in pixels.
    #[arg(long, default_value_t = 640)]
    size: usize,
    /// Draw triangle edges.
    #[arg(long)]
    edges: bool,
    /// Flat instead of smooth shading.
    #[arg(long)]
    flat: bool,
}

/// Renders and writes the picture.
pub(crate) fn run(args: &RenderArgs) -> Result<()> {
    let mesh =
        opsurf_mesh_io::read(&args.mesh).with_context(|| format!("reading {}", args.mesh.display()))?;
    let n = mesh.n_vertices();
    let colors = match &args.field {
        Some(path) => {
            let array =
                opsurf_mesh_io::npy::read_npy(path).with_context(|| format!("reading {}", path.display()))?;
            let (rows, cols) = (array.n_rows(), array.data.len() / array.n_rows().max(1));
            if rows != n {
                bail!("{}: {rows} rows, but the mesh has {n} vertices", path.display());
            }
            if args.column >= cols {
                bail!("{}: column {} requested, the array has {cols}", path.display(), args.column);
            }
            let values: Vec<f64> = (0..n).map(|i| array.data[i * cols + args.column]).collect();
            let map = match args.colormap {
                MapName::Viridis => Colormap::Viridis,
                MapName::Coolwarm => Colormap::Coolwarm,
                MapName::Greys => Colormap::Greys,
            };
            Some(opsurf_viz::scalar_colors(&values, map, None).with_context(|| path.display().to_string())?)
        }
        None if args.plain => None,
        None => Some(opsurf_viz::position_colors(mesh.positions())),
    };
    let coloring = colors.as_deref().map_or(Coloring::Uniform(Rgb([200, 200, 200])), Coloring::PerVertex);
    let up = match args.up {
        Up::X => Axis::X,
        Up::Y => Axis::Y,
        Up::Z => Axis::Z,
    };
    let options = RenderOptions {
        width: args.size,
        height: args.size,
        camera: Camera { up, azimuth_deg: args.azimuth, elevation_deg: args.elevation },
        edges: args.edges.then_some(Rgb::BLACK),
        shading: if args.flat { Shading::Flat } else { Shading::Smooth },
        ..RenderOptions::default()
    };
    let image = Scene::new(&mesh, coloring).render(&options)?;
    image.save_png(&args.out)?;
    Ok(())
}
