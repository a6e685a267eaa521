//! Vector-field flow (thesis ch. 6, spec part 1 §6.7): the experiments of `cargo xtask
//! flow-experiments` and the small version run by `cargo xtask verify`.
//!
//! * **Symmetry blending** (§6.7a): self-maps of the TOSCA hires cat with
//!   `C* = ½(C_id + C_sym)`, flowed from the identity and from a perturbed symmetry; geodesic
//!   errors (heat method, √area-normalised, vertex rounding, sampled rows) to the direct and the
//!   symmetric ground truth, and the fraction of flipped triangles (orientation class).
//! * **Map improvement** (§6.7b): cat0 → cat1 (shared connectivity, ground truth = identity),
//!   from the ground truth moved on cat1 by a random smooth flow, towards the ground-truth
//!   functional map; geodesic error, Euclidean continuity and triangle flips before and after.
//!
//! Figures go to `target/flow/`.

use crate::verify::Check;
use anyhow::{Context, Result};
use faer::Mat;
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::eval::{SurfaceDistances, geodesic_errors};
use opsurf_fmap::{FunctionalMap, P2pMethod, ShapeBasis, fmap_to_p2p};
use opsurf_mesh_io::TriMesh;
use opsurf_spectral::geodesic::HeatOptions;
use opsurf_spectral::{EigsOptions, laplacian_basis};
use opsurf_vector_flow::{
    AdvectConfig, FieldBasis, FieldBasisConfig, FieldKinds, FlowConfig, FlowInfo, FlowMesh, SurfaceMap,
    advect_map, map_quality, optimize_flow, smooth_random_coefficients, surface_map_fmap,
};
use opsurf_viz::{
    Camera, Coloring, Colormap, Image, RenderOptions, Rgb, Scene, position_colors, scalar_colors,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Sizes of one experiment.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Sizes {
    /// Source basis size k_M.
    pub(crate) k_M: usize,
    /// Target basis size k_N (reduced operators).
    pub(crate) k_N: usize,
    /// K: eigenfunctions generating the fields.
    pub(crate) n_eigen: usize,
    /// Outer iterations.
    pub(crate) iterations: usize,
    /// Rows sampled for geodesic errors.
    pub(crate) n_eval: usize,
}

/// One shape with everything the flow needs.
struct Shape {
    tri: TriMesh,
    mesh: FlowMesh,
    Phi: Mat<f64>,
    Lambda: Vec<f64>,
    A: faer::sparse::SparseColMat<usize, f64>,
}

impl Shape {
    fn load(path: &Path, k: usize) -> Result<Self> {
        let tri = opsurf_mesh_io::read(path).with_context(|| format!("reading {}", path.display()))?;
        let mesh = FlowMesh::new(&tri)?;
        let (basis, _) = laplacian_basis(&tri, k, MassKind::Lumped, &EigsOptions::default())?;
        let A = mass(&tri, MassKind::Lumped);
        Ok(Self { tri, mesh, Phi: basis.Phi, Lambda: basis.Lambda, A })
    }

    fn basis(&self) -> Result<ShapeBasis<'_>> {
        Ok(ShapeBasis::new(self.Phi.as_ref(), &self.Lambda, self.A.as_ref())?)
    }

    fn fields(&self, sizes: &Sizes, kinds: FieldKinds) -> Result<FieldBasis> {
        let config = FieldBasisConfig { n_eigen: sizes.n_eigen, kinds, ..FieldBasisConfig::default() };
        Ok(FieldBasis::new(&self.mesh, self.Phi.as_ref(), &self.Lambda, sizes.k_N, &config)?)
    }
}

/// Mean geodesic error (√area-normalised, heat method) of the vertex rounding of `map`
/// against `truth` (target vertices per source vertex), on `n_eval` evenly spaced rows.
fn mean_error(
    map: &SurfaceMap,
    target: &Shape,
    truth: &[u32],
    distances: &SurfaceDistances,
    n_eval: usize,
) -> Result<f64> {
    let rounded = map.vertex_rounding(&target.mesh);
    let step = (rounded.len() / n_eval.max(1)).max(1);
    let rows: Vec<usize> = (0..rounded.len()).step_by(step).collect();
    let computed: Vec<u32> = rows.iter().map(|&r| rounded[r]).collect();
    let want: Vec<u32> = rows.iter().map(|&r| truth[r]).collect();
    Ok(geodesic_errors(&computed, &want, distances)?.mean)
}

/// A row of the results table.
struct Row {
    name: String,
    error_direct: f64,
    error_symmetric: f64,
    flipped: f64,
    continuity: f64,
    energy: (f64, f64),
    iterations: usize,
    seconds: f64,
}

fn print_rows(title: &str, rows: &[Row]) {
    eprintln!("\n{title}");
    eprintln!(
        "{:<44} {:>10} {:>10} {:>9} {:>10} {:>22} {:>5} {:>8}",
        "method", "err direct", "err sym", "flipped", "continuity", "energy before→after", "iters", "seconds"
    );
    for r in rows {
        eprintln!(
            "{:<44} {:>10.4} {:>10.4} {:>8.2}% {:>10.4} {:>10.4} → {:>9.4} {:>5} {:>8.2}",
            r.name,
            r.error_direct,
            r.error_symmetric,
            100.0 * r.flipped,
            r.continuity,
            r.energy.0,
            r.energy.1,
            r.iterations,
            r.seconds
        );
    }
}

fn out_dir() -> Result<PathBuf> {
    let dir = crate::shared::target_dir()?.join("flow");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

fn render_colors(tri: &TriMesh, colors: &[Rgb], title: &str) -> Result<Image> {
    let options = RenderOptions {
        width: 420,
        height: 420,
        camera: Camera { up: opsurf_viz::Axis::Z, azimuth_deg: 60.0, elevation_deg: 20.0 },
        ..RenderOptions::default()
    };
    let image = Scene::new(tri, Coloring::PerVertex(colors)).render(&options)?;
    Ok(image.with_title(title, 2, Rgb::WHITE)?)
}

/// The colour a source vertex gets from the target's position colouring, pulled back by `map`.
fn pulled_back_colors(map: &SurfaceMap, target: &Shape) -> Vec<Rgb> {
    position_colors(&map.positions(&target.mesh))
}

fn run_flow(
    name: &str,
    source: &Shape,
    target: &Shape,
    fields: &FieldBasis,
    C_star: &FunctionalMap,
    init: &SurfaceMap,
    iterations: usize,
) -> Result<(SurfaceMap, FlowInfo, f64)> {
    let start = Instant::now();
    let config = FlowConfig { max_iterations: iterations, ..FlowConfig::default() };
    let (out, info) =
        optimize_flow(&target.mesh, fields, &source.basis()?, &target.basis()?, C_star, init, &config)
            .with_context(|| format!("flow {name}"))?;
    Ok((out, info, start.elapsed().as_secs_f64()))
}

/// §6.7a on one TOSCA class: returns the table rows and writes a figure.
fn symmetry_blending(
    shared: &Path,
    class: &str,
    file: &str,
    sizes: &Sizes,
    figures: bool,
) -> Result<Vec<Row>> {
    let hires = shared.join("data/tosca/hires");
    let shape = Shape::load(&hires.join(format!("{file}.off")), sizes.k_M)?;
    let sym = opsurf_mesh_io::corres::read_sym(hires.join("symmetry").join(format!("{class}.sym")))?;
    let n = shape.tri.n_vertices();
    let identity: Vec<u32> = (0..n as u32).collect();
    let distances = SurfaceDistances::heat(&shape.tri, &HeatOptions::default())?;
    let b = shape.basis()?;
    let id_map = SurfaceMap::identity(&shape.mesh)?;
    let sym_map = SurfaceMap::from_vertices(&sym, &shape.mesh)?;
    let C_id = surface_map_fmap(&id_map, &shape.mesh, &b, &b, sizes.k_M, sizes.k_N)?;
    let C_sym = surface_map_fmap(&sym_map, &shape.mesh, &b, &b, sizes.k_M, sizes.k_N)?;
    let C_star = FunctionalMap::new((C_id.C_12() + C_sym.C_12()) * faer::Scale(0.5))?;
    let energy = |m: &SurfaceMap| -> Result<f64> {
        let C = surface_map_fmap(m, &shape.mesh, &b, &b, sizes.k_M, sizes.k_N)?;
        Ok((C.C_12() - C_star.C_12()).norm_l2().powi(2))
    };
    let row = |name: &str, m: &SurfaceMap, e: (f64, f64), iterations: usize, seconds: f64| -> Result<Row> {
        let q = map_quality(shape.tri.positions(), shape.tri.faces(), &shape.mesh, m)?;
        Ok(Row {
            name: format!("{class}: {name}"),
            error_direct: mean_error(m, &shape, &identity, &distances, sizes.n_eval)?,
            error_symmetric: mean_error(m, &shape, &sym, &distances, sizes.n_eval)?,
            flipped: q.flipped_faces as f64 / q.n_faces as f64,
            continuity: q.continuity,
            energy: e,
            iterations,
            seconds,
        })
    };
    let mut rows = Vec::new();
    // Nearest-neighbour conversion of the blend (square part, shape 1 = shape 2).
    let square = C_star.truncated(sizes.k_N, sizes.k_N)?;
    let nn = fmap_to_p2p(&square, &b, &b, P2pMethod::Standard)?;
    let nn_map = SurfaceMap::from_vertices(nn.T_21(), &shape.mesh)?;
    let e_nn = energy(&nn_map)?;
    rows.push(row("NN conversion of C*", &nn_map, (e_nn, e_nn), 0, 0.0)?);
    let rotated = shape.fields(sizes, FieldKinds::RotatedGradients)?;
    let both = shape.fields(sizes, FieldKinds::Both)?;
    let (from_id, info, secs) =
        run_flow("from identity", &shape, &shape, &rotated, &C_star, &id_map, sizes.iterations)?;
    rows.push(row(
        "flow J∇ from identity",
        &from_id,
        (info.initial_energy, info.final_energy),
        info.iterations.len(),
        secs,
    )?);
    let v0 = smooth_random_coefficients(&both, 0.02, 11);
    let field = both.field(&shape.mesh, &v0)?;
    let (perturbed, _) = advect_map(&shape.mesh, &field, &sym_map, 1.0, &AdvectConfig::default())?;
    let e_p = energy(&perturbed)?;
    rows.push(row("perturbed symmetry (start)", &perturbed, (e_p, e_p), 0, 0.0)?);
    let (from_sym, info, secs) =
        run_flow("from perturbed symmetry", &shape, &shape, &rotated, &C_star, &perturbed, sizes.iterations)?;
    rows.push(row(
        "flow J∇ from perturbed symmetry",
        &from_sym,
        (info.initial_energy, info.final_energy),
        info.iterations.len(),
        secs,
    )?);
    let (from_sym_both, info, secs) = run_flow(
        "from perturbed symmetry (∇ and J∇)",
        &shape,
        &shape,
        &both,
        &C_star,
        &perturbed,
        sizes.iterations,
    )?;
    rows.push(row(
        "flow ∇+J∇ from perturbed symmetry",
        &from_sym_both,
        (info.initial_energy, info.final_energy),
        info.iterations.len(),
        secs,
    )?);
    if figures {
        let panels = [
            render_colors(&shape.tri, &position_colors(shape.tri.positions()), "identity")?,
            render_colors(&shape.tri, &pulled_back_colors(&nn_map, &shape), "NN of C*")?,
            render_colors(&shape.tri, &pulled_back_colors(&from_id, &shape), "flow from id")?,
            render_colors(&shape.tri, &pulled_back_colors(&perturbed, &shape), "perturbed sym")?,
            render_colors(&shape.tri, &pulled_back_colors(&from_sym, &shape), "flow from sym")?,
        ];
        let path = out_dir()?.join(format!("symmetry_{class}.png"));
        Image::hstack(&panels, 8, Rgb::WHITE)?.save_png(&path)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(rows)
}

/// §6.7b on cat0 → cat1: returns the rows (start, flow) and writes a figure.
fn map_improvement(shared: &Path, sizes: &Sizes, amplitude: f64, figures: bool) -> Result<Vec<Row>> {
    let hires = shared.join("data/tosca/hires");
    let source = Shape::load(&hires.join("cat0.off"), sizes.k_M)?;
    let target = Shape::load(&hires.join("cat1.off"), sizes.k_M)?;
    let n = source.tri.n_vertices();
    let truth: Vec<u32> = (0..n as u32).collect();
    let distances = SurfaceDistances::heat(&target.tri, &HeatOptions::default())?;
    let (bs, bt) = (source.basis()?, target.basis()?);
    let gt = SurfaceMap::from_vertices(&truth, &target.mesh)?;
    let C_star = surface_map_fmap(&gt, &target.mesh, &bs, &bt, sizes.k_M, sizes.k_N)?;
    let both = target.fields(sizes, FieldKinds::Both)?;
    let v0 = smooth_random_coefficients(&both, amplitude, 5);
    let field = both.field(&target.mesh, &v0)?;
    let (start, _) = advect_map(&target.mesh, &field, &gt, 1.0, &AdvectConfig::default())?;
    let energy = |m: &SurfaceMap| -> Result<f64> {
        let C = surface_map_fmap(m, &target.mesh, &bs, &bt, sizes.k_M, sizes.k_N)?;
        Ok((C.C_12() - C_star.C_12()).norm_l2().powi(2))
    };
    let row = |name: &str, m: &SurfaceMap, e: (f64, f64), iterations: usize, seconds: f64| -> Result<Row> {
        let q = map_quality(source.tri.positions(), source.tri.faces(), &target.mesh, m)?;
        Ok(Row {
            name: format!("cat0→cat1: {name}"),
            error_direct: mean_error(m, &target, &truth, &distances, sizes.n_eval)?,
            error_symmetric: f64::NAN,
            flipped: q.flipped_faces as f64 / q.n_faces as f64,
            continuity: q.continuity,
            energy: e,
            iterations,
            seconds,
        })
    };
    let e0 = energy(&start)?;
    let mut rows = vec![row("perturbed ground truth (start)", &start, (e0, e0), 0, 0.0)?];
    let (out, info, secs) =
        run_flow("cat0→cat1", &source, &target, &both, &C_star, &start, sizes.iterations)?;
    rows.push(row(
        "flow ∇+J∇ towards C_gt",
        &out,
        (info.initial_energy, info.final_energy),
        info.iterations.len(),
        secs,
    )?);
    if figures {
        let gt_pos = gt.positions(&target.mesh);
        let err = |m: &SurfaceMap| -> Vec<f64> {
            m.positions(&target.mesh)
                .iter()
                .zip(&gt_pos)
                .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
                .collect()
        };
        let (e_start, e_out) = (err(&start), err(&out));
        let hi = e_start.iter().fold(0.0f64, |a, &b| a.max(b));
        let c0 = scalar_colors(&e_start, Colormap::Viridis, Some((0.0, hi)))?;
        let c1 = scalar_colors(&e_out, Colormap::Viridis, Some((0.0, hi)))?;
        let panels = [
            render_colors(&source.tri, &c0, "error before")?,
            render_colors(&source.tri, &c1, "error after")?,
            render_colors(&source.tri, &pulled_back_colors(&start, &target), "colours before")?,
            render_colors(&source.tri, &pulled_back_colors(&out, &target), "colours after")?,
        ];
        let path = out_dir()?.join("improvement_cat0_cat1.png");
        Image::hstack(&panels, 8, Rgb::WHITE)?.save_png(&path)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(rows)
}

/// `cargo xtask flow-experiments`: both experiments at full size, with figures.
pub(crate) fn experiments(quick: bool) -> Result<()> {
    let shared = crate::shared::shared_dir()
        .context("the shared data directory was not found (set OPSURF_SHARED or place it at ../shared)")?;
    let sizes = if quick {
        Sizes { k_M: 30, k_N: 15, n_eigen: 8, iterations: 5, n_eval: 200 }
    } else {
        Sizes { k_M: 60, k_N: 30, n_eigen: 15, iterations: 20, n_eval: 1000 }
    };
    eprintln!("sizes: {sizes:?}");
    let rows = symmetry_blending(&shared, "cat", "cat0", &sizes, true)?;
    print_rows("symmetry blending (§6.7a), C* = ½(C_id + C_sym), errors ×1 (√area-normalised)", &rows);
    let rows = map_improvement(&shared, &sizes, 0.05, true)?;
    print_rows("map improvement (§6.7b), cat0 → cat1, C* = C_gt", &rows);
    if !quick {
        let rows = symmetry_blending(&shared, "michael", "michael11", &sizes, true)?;
        print_rows("symmetry blending (§6.7a), michael11", &rows);
    }
    Ok(())
}

/// The verify group: a small map improvement on cat0 → cat1.
pub(crate) fn flow_checks(shared: &Path, checks: &mut Vec<Check>) {
    let sizes = Sizes { k_M: 30, k_N: 15, n_eigen: 8, iterations: 6, n_eval: 200 };
    match map_improvement(shared, &sizes, 0.05, false) {
        Ok(rows) => {
            let (before, after) = (&rows[0], &rows[1]);
            checks.push(Check::measured(
                "flow cat0→cat1: geodesic error after / before",
                after.error_direct / before.error_direct,
                0.8,
                format!("{:.4} → {:.4}", before.error_direct, after.error_direct),
            ));
            checks.push(Check::measured(
                "flow cat0→cat1: flipped triangles after",
                after.flipped,
                0.0,
                format!("energy {:.4} → {:.4}", after.energy.0, after.energy.1),
            ));
        }
        Err(e) => checks.push(Check::failed("flow cat0→cat1 map improvement", &e)),
    }
}
