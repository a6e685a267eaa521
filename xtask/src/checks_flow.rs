//! Vector-field flow (thesis ch. 6, spec part 1 §6.7): the experiments of `cargo xtask
//! flow-experiments` and the small version run by `cargo xtask verify`.
//!
//! * **Symmetry blending** (§6.7a): self-maps of the TOSCA hires cat and michael with
//!   `C* = ½(C_id + C_sym)`, flowed from the identity and from a perturbed symmetry; geodesic
//!   errors (heat method, √area-normalised, vertex rounding, sampled rows) to the direct and the
//!   symmetric ground truth, and the fraction of flipped triangles (orientation class).
//! * **Map improvement** (§6.7b) on pairs with shared connectivity (TOSCA hires cat0 → cat1,
//!   michael11 → michael12, horse-gallop frames; ground truth = identity): from the ground truth
//!   moved on the target by a random smooth flow, towards the ground-truth functional map and
//!   towards the functional map of the matching pipeline (`opsurf match`'s `match_shapes`, fast
//!   ZoomOut on 500 samples), truncated to `k_M × k_N`, without and with the flip guard
//!   ([`FlipGuard::Count`], and [`FlipGuard::Faces`] towards the pipeline's map); geodesic
//!   error, Euclidean continuity, triangle flips before and after, and the flips a flow added
//!   (triangles flipped after that were not flipped in the start). The perturbation's
//!   amplitude is `OPSURF_FLOW_AMPLITUDE` (default 0.05; the verify group uses 0.2).
//! * **Remeshed pairs** (§6.7b): TOSCA remeshed 5k cat pairs (independent connectivity,
//!   `.vts` ground truth) with the same `C*` (the pipeline's fitted map, WKS + Laplacian
//!   commutativity): its nearest-neighbour conversion, ICP, ZoomOut, and the flow from a
//!   continuous initial map built from ZoomOut (its precise projection, smoothed by 10 or
//!   [`LONG_SMOOTHING`] projected Laplacian steps, [`opsurf_vector_flow::smooth_map`]; the flow
//!   from the longer-smoothed start runs with and without the flip guard, [`FlipGuard::Count`]);
//!   geodesic error (precise maps:
//!   barycentric interpolation of the distance fields) and continuity (Euclidean on the
//!   continuous maps; geodesic with heat-method distances, approximate at the scale of an edge,
//!   on the vertex maps and the vertex rounding).
//!
//! Figures go to `target/flow/`, the tables to `target/flow/results.json`.

use crate::verify::Check;
use anyhow::{Context, Result};
use faer::Mat;
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::eval::{
    GroundTruth, SurfaceDistances, continuity, geodesic_errors, map_geodesic_errors,
    precise_map_geodesic_errors,
};
use opsurf_fmap::{
    FunctionalMap, IcpConfig, NoProgress, P2pMethod, PipelineConfig, PointMap, PreciseConfig, ShapeBasis,
    ZoomOutConfig, fmap_to_p2p, fmap_to_p2p_precise, icp, match_shapes, zoomout,
};
use opsurf_mesh_io::TriMesh;
use opsurf_spectral::geodesic::HeatOptions;
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};
use opsurf_vector_flow::{
    AdvectConfig, FaceOrientation, FieldBasis, FieldBasisConfig, FieldKinds, FlipGuard, FlowConfig, FlowInfo,
    FlowMesh, SmoothConfig, SurfaceMap, advect_map, face_orientations, map_quality, optimize_flow_guarded,
    smooth_map, smooth_random_coefficients, surface_map_fmap,
};
use opsurf_viz::{
    Axis, Camera, Coloring, Colormap, Image, RenderOptions, Rgb, Scene, position_colors, scalar_colors,
};
use serde::Serialize;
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
    /// Size of the fitted map of the remeshed comparison (k_fit × k_fit).
    pub(crate) k_fit: usize,
    /// ZoomOut's final size (and the pipeline's basis size).
    pub(crate) k_zoomout: usize,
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
    fn read(path: &Path) -> Result<TriMesh> {
        opsurf_mesh_io::read(path).with_context(|| format!("reading {}", path.display()))
    }

    fn load(path: &Path, k: usize) -> Result<Self> {
        let tri = Self::read(path)?;
        let (basis, _) = laplacian_basis(&tri, k, MassKind::Lumped, &EigsOptions::default())?;
        Self::with_basis(tri, basis)
    }

    fn with_basis(tri: TriMesh, basis: Basis) -> Result<Self> {
        let mesh = FlowMesh::new(&tri)?;
        let A = mass(&tri, MassKind::Lumped);
        Ok(Self { tri, mesh, Phi: basis.Phi, Lambda: basis.Lambda, A })
    }

    fn basis(&self) -> Result<ShapeBasis<'_>> {
        Ok(ShapeBasis::new(self.Phi.as_ref(), &self.Lambda, self.A.as_ref())?)
    }

    fn fields(&self, n_eigen: usize, k_N: usize, kinds: FieldKinds) -> Result<FieldBasis> {
        let config = FieldBasisConfig { n_eigen, kinds, ..FieldBasisConfig::default() };
        Ok(FieldBasis::new(&self.mesh, self.Phi.as_ref(), &self.Lambda, k_N, &config)?)
    }
}

/// Mean geodesic error (√area-normalised) of the vertex rounding of `map` against `truth`
/// (target vertices per source vertex), on `n_eval` evenly spaced rows.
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

/// A row of the results table. Errors are mean √area-normalised geodesic errors; NaN where
/// a quantity does not apply.
#[derive(Clone, Debug, Serialize)]
struct Row {
    experiment: String,
    method: String,
    /// Error of the map (precise for continuous maps on the remeshed pairs, vertex rounding
    /// otherwise) to the direct ground truth.
    error: f64,
    /// Error of the vertex rounding (remeshed pairs).
    error_rounded: f64,
    /// Error to the symmetric ground truth (symmetry blending).
    error_symmetric: f64,
    /// Flipped image triangles (smooth-normal test) and the number of source faces.
    flipped: usize,
    /// Flipped image triangles that were not flipped in the map-improvement start (0 elsewhere).
    new_flipped: usize,
    n_faces: usize,
    /// Euclidean continuity: mean edge-length ratio and mean |ratio − 1|.
    continuity: f64,
    distortion: f64,
    /// Geodesic continuity (heat-method distances) of the vertex map / rounding: mean ratio and
    /// mean |ratio − 1| (remeshed pairs).
    geo_continuity: f64,
    geo_distortion: f64,
    energy_before: f64,
    energy_after: f64,
    iterations: usize,
    seconds: f64,
}

impl Row {
    fn new(experiment: &str, method: &str) -> Self {
        Self {
            experiment: experiment.to_owned(),
            method: method.to_owned(),
            error: f64::NAN,
            error_rounded: f64::NAN,
            error_symmetric: f64::NAN,
            flipped: 0,
            new_flipped: 0,
            n_faces: 0,
            continuity: f64::NAN,
            distortion: f64::NAN,
            geo_continuity: f64::NAN,
            geo_distortion: f64::NAN,
            energy_before: f64::NAN,
            energy_after: f64::NAN,
            iterations: 0,
            seconds: 0.0,
        }
    }

    fn quality(mut self, source: &TriMesh, target: &FlowMesh, map: &SurfaceMap) -> Result<Self> {
        let q = map_quality(source.positions(), source.faces(), target, map)?;
        self.flipped = q.flipped_faces;
        self.n_faces = q.n_faces;
        self.continuity = q.continuity;
        self.distortion = q.mean_distortion;
        Ok(self)
    }

    fn flow(mut self, info: &FlowInfo, seconds: f64) -> Self {
        self.energy_before = info.initial_energy;
        self.energy_after = info.final_energy;
        self.iterations = info.iterations.len();
        self.seconds = seconds;
        self
    }
}

/// Source faces whose image triangle is flipped under `after` but not in `before` (the
/// orientations of the reference map, computed once by the caller).
fn new_flips(
    source: &TriMesh,
    target: &FlowMesh,
    before: &[FaceOrientation],
    after: &SurfaceMap,
) -> Result<usize> {
    let flipped = FaceOrientation::Flipped;
    let a = face_orientations(source.faces(), target, after)?;
    Ok(a.iter().zip(before).filter(|&(x, y)| *x == flipped && *y != flipped).count())
}

fn print_rows(title: &str, rows: &[Row]) {
    eprintln!("\n{title}");
    eprintln!(
        "{:<40} {:>8} {:>8} {:>8} {:>14} {:>5} {:>7} {:>7} {:>7} {:>7} {:>21} {:>4} {:>7}",
        "method",
        "err",
        "err rnd",
        "err sym",
        "flipped",
        "new",
        "cont",
        "dist",
        "g-cont",
        "g-dist",
        "energy before→after",
        "it",
        "s"
    );
    for r in rows {
        eprintln!(
            "{:<40} {:>8.4} {:>8.4} {:>8.4} {:>6} ({:>5.2}%) {:>5} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>9.4} → {:>9.4} {:>4} {:>7.1}",
            r.method,
            r.error,
            r.error_rounded,
            r.error_symmetric,
            r.flipped,
            100.0 * r.flipped as f64 / r.n_faces.max(1) as f64,
            r.new_flipped,
            r.continuity,
            r.distortion,
            r.geo_continuity,
            r.geo_distortion,
            r.energy_before,
            r.energy_after,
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

fn render_colors(tri: &TriMesh, colors: &[Rgb], title: &str, up: Axis) -> Result<Image> {
    let options = RenderOptions {
        width: 420,
        height: 420,
        camera: Camera { up, azimuth_deg: 60.0, elevation_deg: 20.0 },
        ..RenderOptions::default()
    };
    let image = Scene::new(tri, Coloring::PerVertex(colors)).render(&options)?;
    Ok(image.with_title(title, 2, Rgb::WHITE)?)
}

fn save_panels(panels: &[Image], name: &str) -> Result<()> {
    let path = out_dir()?.join(name);
    Image::hstack(panels, 8, Rgb::WHITE)?.save_png(&path)?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// The colour a source vertex gets from the target's position colouring, pulled back by `map`.
fn pulled_back_colors(map: &SurfaceMap, target: &Shape) -> Vec<Rgb> {
    let (lo, hi) = opsurf_viz::bounds(target.tri.positions());
    let normalised: Vec<[f64; 3]> = map
        .positions(&target.mesh)
        .iter()
        .map(|p| std::array::from_fn(|d| (p[d] - lo[d]) / (hi[d] - lo[d]).max(f64::MIN_POSITIVE)))
        .collect();
    // position_colors normalises by the bounding box of its input: add the corners of the
    // target's box so that every map is coloured on the same scale.
    let mut with_box = normalised;
    with_box.push([0.0; 3]);
    with_box.push([1.0; 3]);
    let mut colors = position_colors(&with_box);
    colors.truncate(map.len());
    colors
}

/// The flow without the flip guard (as the experiments of sessions 3–5 ran it).
#[allow(clippy::too_many_arguments)]
fn run_flow(
    name: &str,
    source: &Shape,
    target: &Shape,
    fields: &FieldBasis,
    C_star: &FunctionalMap,
    init: &SurfaceMap,
    iterations: usize,
) -> Result<(SurfaceMap, FlowInfo, f64)> {
    run_flow_guarded(name, source, target, fields, C_star, init, iterations, FlipGuard::Off)
}

/// The flow with a flip guard ([`FlipGuard::Off`]: none) on the source's faces.
#[allow(clippy::too_many_arguments)]
fn run_flow_guarded(
    name: &str,
    source: &Shape,
    target: &Shape,
    fields: &FieldBasis,
    C_star: &FunctionalMap,
    init: &SurfaceMap,
    iterations: usize,
    flip_guard: FlipGuard,
) -> Result<(SurfaceMap, FlowInfo, f64)> {
    let start = Instant::now();
    let config = FlowConfig { max_iterations: iterations, flip_guard, ..FlowConfig::default() };
    let (out, info) = optimize_flow_guarded(
        &target.mesh,
        fields,
        &source.basis()?,
        &target.basis()?,
        C_star,
        init,
        source.tri.faces(),
        &config,
    )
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
    let experiment = format!("symmetry blending {file}");
    let row = |name: &str, m: &SurfaceMap| -> Result<Row> {
        let mut r = Row::new(&experiment, name).quality(&shape.tri, &shape.mesh, m)?;
        r.error = mean_error(m, &shape, &identity, &distances, sizes.n_eval)?;
        r.error_symmetric = mean_error(m, &shape, &sym, &distances, sizes.n_eval)?;
        let e = energy(m)?;
        (r.energy_before, r.energy_after) = (e, e);
        Ok(r)
    };
    let mut rows = Vec::new();
    rows.push(row("identity", &id_map)?);
    rows.push(row("ground-truth symmetry", &sym_map)?);
    // Nearest-neighbour conversion of the blend (square part, shape 1 = shape 2).
    let square = C_star.truncated(sizes.k_N, sizes.k_N)?;
    let nn = fmap_to_p2p(&square, &b, &b, P2pMethod::Standard)?;
    let nn_map = SurfaceMap::from_vertices(nn.T_21(), &shape.mesh)?;
    rows.push(row("NN conversion of C*", &nn_map)?);
    let rotated = shape.fields(sizes.n_eigen, sizes.k_N, FieldKinds::RotatedGradients)?;
    let both = shape.fields(sizes.n_eigen, sizes.k_N, FieldKinds::Both)?;
    let (from_id, info, secs) =
        run_flow("from identity", &shape, &shape, &rotated, &C_star, &id_map, sizes.iterations)?;
    rows.push(row("flow J∇ from identity", &from_id)?.flow(&info, secs));
    let (from_id_both, info, secs) =
        run_flow("from identity (∇ and J∇)", &shape, &shape, &both, &C_star, &id_map, sizes.iterations)?;
    rows.push(row("flow ∇+J∇ from identity", &from_id_both)?.flow(&info, secs));
    let v0 = smooth_random_coefficients(&both, 0.02, 11);
    let field = both.field(&shape.mesh, &v0)?;
    let (perturbed, _) = advect_map(&shape.mesh, &field, &sym_map, 1.0, &AdvectConfig::default())?;
    rows.push(row("perturbed symmetry (start)", &perturbed)?);
    let (from_sym, info, secs) =
        run_flow("from perturbed symmetry", &shape, &shape, &rotated, &C_star, &perturbed, sizes.iterations)?;
    rows.push(row("flow J∇ from perturbed symmetry", &from_sym)?.flow(&info, secs));
    let (from_sym_both, info, secs) = run_flow(
        "from perturbed symmetry (∇ and J∇)",
        &shape,
        &shape,
        &both,
        &C_star,
        &perturbed,
        sizes.iterations,
    )?;
    rows.push(row("flow ∇+J∇ from perturbed symmetry", &from_sym_both)?.flow(&info, secs));
    // Diagnosis: from the exact symmetry (is it a fixed point of the blended energy?), and
    // from the perturbed symmetry towards C_sym itself (does the flow converge when C* is the
    // symmetry's own map?).
    let (from_exact, info, secs) =
        run_flow("from the exact symmetry", &shape, &shape, &both, &C_star, &sym_map, sizes.iterations)?;
    rows.push(row("flow ∇+J∇ from the exact symmetry", &from_exact)?.flow(&info, secs));
    let (to_sym, info, secs) =
        run_flow("towards C_sym", &shape, &shape, &both, &C_sym, &perturbed, sizes.iterations)?;
    let mut r = row("flow ∇+J∇ from perturbed symmetry towards C_sym", &to_sym)?.flow(&info, secs);
    let e_sym = |m: &SurfaceMap| -> Result<f64> {
        let C = surface_map_fmap(m, &shape.mesh, &b, &b, sizes.k_M, sizes.k_N)?;
        Ok((C.C_12() - C_sym.C_12()).norm_l2().powi(2))
    };
    (r.energy_before, r.energy_after) = (e_sym(&perturbed)?, e_sym(&to_sym)?);
    rows.push(r);
    if figures {
        let up = Axis::Z;
        let panels = [
            render_colors(&shape.tri, &pulled_back_colors(&id_map, &shape), "identity", up)?,
            render_colors(&shape.tri, &pulled_back_colors(&nn_map, &shape), "NN of C*", up)?,
            render_colors(&shape.tri, &pulled_back_colors(&from_id, &shape), "flow from id", up)?,
            render_colors(&shape.tri, &pulled_back_colors(&perturbed, &shape), "perturbed sym", up)?,
            render_colors(&shape.tri, &pulled_back_colors(&from_sym, &shape), "flow from sym", up)?,
        ];
        save_panels(&panels, &format!("symmetry_{file}.png"))?;
    }
    Ok(rows)
}

/// A pair with shared connectivity (ground truth = identity).
struct SharedPair<'a> {
    name: &'a str,
    source: PathBuf,
    target: PathBuf,
    up: Axis,
}

/// The functional map of the matching pipeline (`opsurf match`'s defaults: the 30 × 30 fit
/// with the orientation and descriptor-commutativity terms, ICP, fast ZoomOut, here up to
/// `sizes.k_zoomout` on `samples` samples) between `source` (shape 2) and `target` (shape 1):
/// `C_12` (k_source × k_target) and both bases.
fn pipeline_map(
    source: &TriMesh,
    target: &TriMesh,
    sizes: &Sizes,
    samples: Option<usize>,
) -> Result<(FunctionalMap, PointMap, Basis, Basis, FunctionalMap, PointMap)> {
    let config = PipelineConfig {
        k_basis: sizes.k_zoomout,
        descriptor_k: sizes.k_zoomout,
        zoomout: Some(ZoomOutConfig { k_max: sizes.k_zoomout, step: 5, ..ZoomOutConfig::default() }),
        zoomout_samples: samples,
        ..PipelineConfig::default()
    };
    let r = match_shapes(target, source, &config, &mut NoProgress)?;
    Ok((r.C_12, r.T_21, r.basis1, r.basis2, r.C_12_fit, r.T_21_fit))
}

/// §6.7b on a pair with shared connectivity: returns the rows and writes a figure.
fn map_improvement(
    pair: &SharedPair<'_>,
    sizes: &Sizes,
    amplitude: f64,
    with_pipeline: bool,
    figures: bool,
) -> Result<Vec<Row>> {
    let (source_tri, target_tri) = (Shape::read(&pair.source)?, Shape::read(&pair.target)?);
    let t0 = Instant::now();
    let (source, target, matched) = if with_pipeline {
        let (C, T, basis_t, basis_s, _, _) = pipeline_map(&source_tri, &target_tri, sizes, Some(500))?;
        let seconds = t0.elapsed().as_secs_f64();
        (
            Shape::with_basis(source_tri, basis_s)?,
            Shape::with_basis(target_tri, basis_t)?,
            Some((C, T, seconds)),
        )
    } else {
        let (bs, _) = laplacian_basis(&source_tri, sizes.k_M, MassKind::Lumped, &EigsOptions::default())?;
        let (bt, _) = laplacian_basis(&target_tri, sizes.k_M, MassKind::Lumped, &EigsOptions::default())?;
        (Shape::with_basis(source_tri, bs)?, Shape::with_basis(target_tri, bt)?, None)
    };
    let n = source.tri.n_vertices();
    let truth: Vec<u32> = (0..n as u32).collect();
    let distances = SurfaceDistances::heat(&target.tri, &HeatOptions::default())?;
    let (bs, bt) = (source.basis()?, target.basis()?);
    let gt = SurfaceMap::from_vertices(&truth, &target.mesh)?;
    let C_gt = surface_map_fmap(&gt, &target.mesh, &bs, &bt, sizes.k_M, sizes.k_N)?;
    let both = target.fields(sizes.n_eigen, sizes.k_N, FieldKinds::Both)?;
    let rotated = target.fields(sizes.n_eigen, sizes.k_N, FieldKinds::RotatedGradients)?;
    // The perturbation is a divergence-free flow (rotated gradients): its trajectories never
    // merge, so the start is as free of flips as the ground truth.
    let v0 = smooth_random_coefficients(&rotated, amplitude, 5);
    let field = rotated.field(&target.mesh, &v0)?;
    let (start, _) = advect_map(&target.mesh, &field, &gt, 1.0, &AdvectConfig::default())?;
    let start_orientations = face_orientations(source.tri.faces(), &target.mesh, &start)?;
    let row = |name: &str, m: &SurfaceMap| -> Result<Row> {
        let mut r = Row::new(pair.name, name).quality(&source.tri, &target.mesh, m)?;
        r.error = mean_error(m, &target, &truth, &distances, sizes.n_eval)?;
        r.new_flipped = new_flips(&source.tri, &target.mesh, &start_orientations, m)?;
        Ok(r)
    };
    let mut rows =
        vec![row("perturbed ground truth (start)", &start)?, row("ground truth (reference)", &gt)?];
    let (out_gt, info, secs) = run_flow(pair.name, &source, &target, &both, &C_gt, &start, sizes.iterations)?;
    rows.push(row("flow ∇+J∇ towards C_gt", &out_gt)?.flow(&info, secs));
    let (out_gt_rot, info, secs) =
        run_flow(pair.name, &source, &target, &rotated, &C_gt, &start, sizes.iterations)?;
    rows.push(row("flow J∇ towards C_gt", &out_gt_rot)?.flow(&info, secs));
    for (fields, kind) in [(&both, "∇+J∇"), (&rotated, "J∇")] {
        let (out, info, secs) = run_flow_guarded(
            pair.name,
            &source,
            &target,
            fields,
            &C_gt,
            &start,
            sizes.iterations,
            FlipGuard::Count,
        )?;
        rows.push(row(&format!("flow {kind} towards C_gt, flip guard"), &out)?.flow(&info, secs));
    }
    let mut out_match = None;
    if let Some((C, T, seconds)) = &matched {
        let nn = SurfaceMap::from_vertices(T.T_21(), &target.mesh)?;
        let mut r = row(&format!("pipeline point map (k = {})", C.k1()), &nn)?;
        r.seconds = *seconds;
        rows.push(r);
        let C_star = C.truncated(sizes.k_M, sizes.k_N)?;
        let (out, info, secs) =
            run_flow(pair.name, &source, &target, &both, &C_star, &start, sizes.iterations)?;
        rows.push(row("flow ∇+J∇ towards C_match", &out)?.flow(&info, secs));
        let (out_rot, info, secs) =
            run_flow(pair.name, &source, &target, &rotated, &C_star, &start, sizes.iterations)?;
        rows.push(row("flow J∇ towards C_match", &out_rot)?.flow(&info, secs));
        for (guard, label) in [(FlipGuard::Count, "flip guard"), (FlipGuard::Faces, "no new flip")] {
            let (out, info, secs) = run_flow_guarded(
                pair.name,
                &source,
                &target,
                &rotated,
                &C_star,
                &start,
                sizes.iterations,
                guard,
            )?;
            rows.push(row(&format!("flow J∇ towards C_match, {label}"), &out)?.flow(&info, secs));
        }
        out_match = Some(out_rot);
    }
    if figures {
        let gt_pos = gt.positions(&target.mesh);
        let err = |m: &SurfaceMap| -> Vec<f64> {
            m.positions(&target.mesh)
                .iter()
                .zip(&gt_pos)
                .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
                .collect()
        };
        let e_start = err(&start);
        let hi = e_start.iter().fold(0.0f64, |a, &b| a.max(b));
        let colors = |m: &SurfaceMap| scalar_colors(&err(m), Colormap::Viridis, Some((0.0, hi)));
        let up = pair.up;
        let mut panels = vec![
            render_colors(&source.tri, &colors(&start)?, "error before", up)?,
            render_colors(&source.tri, &colors(&out_gt)?, "after (C_gt)", up)?,
        ];
        if let Some(out) = &out_match {
            panels.push(render_colors(&source.tri, &colors(out)?, "after J (C_match)", up)?);
        }
        panels.push(render_colors(&source.tri, &pulled_back_colors(&start, &target), "colours before", up)?);
        let last = out_match.as_ref().unwrap_or(&out_gt);
        panels.push(render_colors(&source.tri, &pulled_back_colors(last, &target), "colours after", up)?);
        save_panels(&panels, &format!("improvement_{}.png", pair.name.replace(['→', ' '], "_")))?;
    }
    Ok(rows)
}

/// Projected Laplacian steps of the smoother flow start on the remeshed pairs. Measured on
/// cat0 → cat1, cat2, cat3 (full sizes; geodesic continuity of the guarded flow from this start
/// against the best of NN, ICP and ZoomOut; error of the guarded flow against ZoomOut's):
/// 40 steps: 1.5517 / 1.6871, 1.4738 / 1.4084, 1.3267 / 1.3272 (not the best on cat2);
/// 120 steps: 1.3439 / 1.6871, 1.2763 / 1.4084, 1.1106 / 1.3272, but the guard accepted no
/// step on cat1 and cat3; 300 steps: 1.2286 / 1.6871, 1.1003 / 1.4084, 0.9156 / 1.3272, the
/// guarded flow lowering its start's error on every pair (0.1061 → 0.0985, 0.0719 → 0.0705,
/// 0.0754 → 0.0744; ZoomOut 0.0972, 0.0658, 0.0742).
const LONG_SMOOTHING: usize = 300;

/// §6.7b on a remeshed pair: NN, ICP, ZoomOut and the flow for the same C*. With
/// `experiments` (`cargo xtask flow-experiments`) every row and the figure; without (verify),
/// only the rows [`remeshed_checks`] reads: NN, ICP, ZoomOut, the smoother start and the
/// guarded flow from it.
fn remeshed_comparison(
    shared: &Path,
    from: &str,
    to: &str,
    sizes: &Sizes,
    experiments: bool,
) -> Result<Vec<Row>> {
    let dir = shared.join("data/tosca/remeshed_5k");
    let (source_tri, target_tri) =
        (Shape::read(&dir.join(format!("{from}.off")))?, Shape::read(&dir.join(format!("{to}.off")))?);
    let (ns, nt) = (source_tri.n_vertices(), target_tri.n_vertices());
    let experiment = format!("remeshed {from}→{to}");
    let t0 = Instant::now();
    let config = PipelineConfig {
        k_basis: sizes.k_zoomout,
        descriptor_k: sizes.k_zoomout,
        // WKS + Laplacian commutativity + the orientation term (relative weight 0.1, as
        // BCICP): without it the fitted map of these symmetric cats is left–right flipped.
        fit: opsurf_fmap::FitConfig {
            k1: sizes.k_fit,
            k2: sizes.k_fit,
            orientation_weight: 0.1,
            ..opsurf_fmap::FitConfig::default()
        },
        zoomout: None,
        ..PipelineConfig::default()
    };
    let r = match_shapes(&target_tri, &source_tri, &config, &mut NoProgress)?;
    let fit_seconds = t0.elapsed().as_secs_f64();
    let source = Shape::with_basis(source_tri, r.basis2)?;
    let target = Shape::with_basis(target_tri, r.basis1)?;
    let (bs, bt) = (source.basis()?, target.basis()?);
    let C_star = r.C_12_fit;
    let corres = dir.join("corres");
    // Every 5th of the 5000 ground-truth rows (the evaluation dominates the run time).
    let read = |name: &str| -> Result<Vec<u32>> {
        let v = opsurf_mesh_io::corres::read_vts(corres.join(format!("{name}.vts")))?;
        Ok(v.into_iter().step_by(5).collect())
    };
    let gt = GroundTruth::new(read(from)?, read(to)?, ns, nt)?;
    let heat = SurfaceDistances::heat(&target.tri, &HeatOptions::default())?;
    // Rows for vertex maps and continuous maps.
    let vertex_row = |name: &str, T: &PointMap, seconds: f64| -> Result<Row> {
        let map = SurfaceMap::from_vertices(T.T_21(), &target.mesh)?;
        let mut row = Row::new(&experiment, name).quality(&source.tri, &target.mesh, &map)?;
        row.error = map_geodesic_errors(T, &gt, &heat, None)?.mean;
        row.error_rounded = row.error;
        let c = continuity(T, &source.tri, &heat)?;
        (row.geo_continuity, row.geo_distortion) = (c.mean_ratio, c.mean_distortion);
        row.seconds = seconds;
        Ok(row)
    };
    let surface_row = |name: &str, map: &SurfaceMap| -> Result<Row> {
        let mut row = Row::new(&experiment, name).quality(&source.tri, &target.mesh, map)?;
        row.error = precise_map_geodesic_errors(&map.to_precise(&target.mesh)?, &gt, &heat)?.mean;
        let T = map.to_point_map(&target.mesh)?;
        row.error_rounded = map_geodesic_errors(&T, &gt, &heat, None)?.mean;
        let c = continuity(&T, &source.tri, &heat)?;
        (row.geo_continuity, row.geo_distortion) = (c.mean_ratio, c.mean_distortion);
        Ok(row)
    };
    let mut rows =
        vec![vertex_row(&format!("NN of C* (fit {0}×{0})", sizes.k_fit), &r.T_21_fit, fit_seconds)?];
    let t = Instant::now();
    let (_, T_icp, _) = icp(&C_star, &bt, &bs, &IcpConfig::default())?;
    rows.push(vertex_row("ICP", &T_icp, t.elapsed().as_secs_f64())?);
    let t = Instant::now();
    let zo = ZoomOutConfig { k_max: sizes.k_zoomout, step: 5, ..ZoomOutConfig::default() };
    let (C_zo, T_zo, _) = zoomout(&C_star, &bt, &bs, &zo)?;
    rows.push(vertex_row(&format!("ZoomOut → {}", sizes.k_zoomout), &T_zo, t.elapsed().as_secs_f64())?);
    // The continuous initial map: ZoomOut's precise projection, smoothed.
    let t = Instant::now();
    let (precise, _) = fmap_to_p2p_precise(&C_zo, &bt, &bs, &target.tri, &PreciseConfig::default())?;
    let projected = SurfaceMap::from_precise(&precise, &target.mesh)?;
    let mut row = surface_row("ZoomOut precise", &projected)?;
    row.seconds = t.elapsed().as_secs_f64();
    rows.push(row);
    let both = target.fields(sizes.n_eigen, sizes.k_N, FieldKinds::Both)?;
    let C_zo_t = C_zo.truncated(sizes.k_M, sizes.k_N)?;
    // The default start (10 smoothing steps) and the flows from it: experiments only.
    if experiments {
        let t = Instant::now();
        let init = smooth_map(&projected, source.tri.faces(), &target.mesh, &SmoothConfig::default())?;
        let mut row = surface_row("ZoomOut precise + smoothing (flow init)", &init)?;
        row.seconds = t.elapsed().as_secs_f64();
        rows.push(row);
        let k_M = sizes.k_M.min(sizes.k_fit);
        let k_N = sizes.k_N.min(k_M);
        let C_fit = C_star.truncated(k_M, k_N)?;
        let fields_fit = target.fields(sizes.n_eigen.min(k_N - 1), k_N, FieldKinds::Both)?;
        let (out_fit, info, secs) =
            run_flow(&experiment, &source, &target, &fields_fit, &C_fit, &init, sizes.iterations)?;
        rows.push(surface_row(&format!("flow towards C* ({k_M}×{k_N})"), &out_fit)?.flow(&info, secs));
        let (out_zo, info, secs) =
            run_flow(&experiment, &source, &target, &both, &C_zo_t, &init, sizes.iterations)?;
        rows.push(
            surface_row(&format!("flow towards C_zoomout ({}×{})", sizes.k_M, sizes.k_N), &out_zo)?
                .flow(&info, secs),
        );
        let (out_zo_g, info, secs) = run_flow_guarded(
            &experiment,
            &source,
            &target,
            &both,
            &C_zo_t,
            &init,
            sizes.iterations,
            FlipGuard::Count,
        )?;
        rows.push(
            surface_row(
                &format!("flow towards C_zoomout ({}×{}), flip guard", sizes.k_M, sizes.k_N),
                &out_zo_g,
            )?
            .flow(&info, secs),
        );
    }
    // A much smoother start ([`LONG_SMOOTHING`] steps instead of 10).
    let t = Instant::now();
    let long = SmoothConfig { iterations: LONG_SMOOTHING, ..SmoothConfig::default() };
    let init_long = smooth_map(&projected, source.tri.faces(), &target.mesh, &long)?;
    let mut row = surface_row(&format!("ZoomOut precise + {LONG_SMOOTHING} smoothing steps"), &init_long)?;
    row.seconds = t.elapsed().as_secs_f64();
    rows.push(row);
    let (out_long, info, secs) = run_flow_guarded(
        &experiment,
        &source,
        &target,
        &both,
        &C_zo_t,
        &init_long,
        sizes.iterations,
        FlipGuard::Count,
    )?;
    rows.push(
        surface_row(
            &format!("flow towards C_zoomout from the {LONG_SMOOTHING}-step start, flip guard"),
            &out_long,
        )?
        .flow(&info, secs),
    );
    if experiments {
        let (out_long_free, info, secs) =
            run_flow(&experiment, &source, &target, &both, &C_zo_t, &init_long, sizes.iterations)?;
        rows.push(
            surface_row(
                &format!("flow towards C_zoomout from the {LONG_SMOOTHING}-step start"),
                &out_long_free,
            )?
            .flow(&info, secs),
        );
        let up = Axis::Z;
        let nn = SurfaceMap::from_vertices(r.T_21_fit.T_21(), &target.mesh)?;
        let zo_map = SurfaceMap::from_vertices(T_zo.T_21(), &target.mesh)?;
        let icp_map = SurfaceMap::from_vertices(T_icp.T_21(), &target.mesh)?;
        let panels = [
            render_colors(&target.tri, &position_colors_boxed(&target), &format!("target {to}"), up)?,
            render_colors(&source.tri, &pulled_back_colors(&nn, &target), "NN of C*", up)?,
            render_colors(&source.tri, &pulled_back_colors(&icp_map, &target), "ICP", up)?,
            render_colors(&source.tri, &pulled_back_colors(&zo_map, &target), "ZoomOut", up)?,
            render_colors(&source.tri, &pulled_back_colors(&init_long, &target), "flow init (long sm.)", up)?,
            render_colors(&source.tri, &pulled_back_colors(&out_long, &target), "flow (guard)", up)?,
        ];
        save_panels(&panels, &format!("remeshed_{from}_{to}.png"))?;
    }
    Ok(rows)
}

/// The target's own colouring, on the same scale as [`pulled_back_colors`].
fn position_colors_boxed(target: &Shape) -> Vec<Rgb> {
    let id = SurfaceMap::identity(&target.mesh).map(|m| pulled_back_colors(&m, target));
    id.unwrap_or_else(|_| position_colors(target.tri.positions()))
}

/// `cargo xtask flow-experiments`: every experiment, with figures and `results.json`.
/// The sizes of `flow-experiments --quick` (and of the verify group's remeshed comparison).
const QUICK: Sizes =
    Sizes { k_M: 30, k_N: 15, n_eigen: 8, iterations: 5, n_eval: 200, k_fit: 30, k_zoomout: 60 };

pub(crate) fn experiments(quick: bool) -> Result<()> {
    let shared = crate::shared::shared_dir()
        .context("the shared data directory was not found (set OPSURF_SHARED or place it at ../shared)")?;
    let sizes = if quick {
        QUICK
    } else {
        Sizes { k_M: 60, k_N: 30, n_eigen: 15, iterations: 20, n_eval: 1000, k_fit: 50, k_zoomout: 100 }
    };
    eprintln!("sizes: {sizes:?}");
    // OPSURF_FLOW_ONLY=name,name runs only the experiments whose names contain one of them;
    // OPSURF_FLOW_ONLY=verify runs the verify group alone and prints its checks and time.
    let only = std::env::var("OPSURF_FLOW_ONLY").unwrap_or_default();
    if only == "verify" {
        let t = Instant::now();
        let mut checks = Vec::new();
        flow_checks(&shared, &mut checks);
        for c in &checks {
            eprintln!(
                "{}: {:.4e} (tolerance {:.1e}, pass {}) {}",
                c.name, c.value, c.tolerance, c.pass, c.detail
            );
        }
        eprintln!("verify group: {:.0} s", t.elapsed().as_secs_f64());
        return Ok(());
    }
    let wanted = |name: &str| only.is_empty() || only.split(',').any(|w| name.contains(w));
    let mut all = Vec::new();
    let mut record = |title: &str, rows: Vec<Row>| -> Result<()> {
        print_rows(title, &rows);
        all.extend(rows);
        let path = out_dir()?.join("results.json");
        std::fs::write(&path, serde_json::to_string_pretty(&all)?)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(())
    };
    let hires = shared.join("data/tosca/hires");
    let gallop = shared.join("data/sequences/horse_gallop");
    let mut pairs = vec![
        SharedPair {
            name: "cat0→cat1",
            source: hires.join("cat0.off"),
            target: hires.join("cat1.off"),
            up: Axis::Z,
        },
        SharedPair {
            name: "horse gallop 1→10",
            source: gallop.join("horse-gallop-0001.obj"),
            target: gallop.join("horse-gallop-0010.obj"),
            up: Axis::Y,
        },
    ];
    if !quick {
        pairs.push(SharedPair {
            name: "michael11→michael12",
            source: hires.join("michael11.off"),
            target: hires.join("michael12.off"),
            up: Axis::Z,
        });
    }
    // OPSURF_FLOW_AMPLITUDE sets the perturbation's amplitude (default 0.05).
    let amplitude = match std::env::var("OPSURF_FLOW_AMPLITUDE") {
        Ok(a) => a.parse::<f64>().with_context(|| format!("OPSURF_FLOW_AMPLITUDE={a}"))?,
        Err(_) => 0.05,
    };
    for pair in &pairs {
        if wanted(pair.name) {
            let t = Instant::now();
            let rows = map_improvement(pair, &sizes, amplitude, true, true)?;
            record(
                &format!("map improvement (§6.7b), {} ({:.0} s)", pair.name, t.elapsed().as_secs_f64()),
                rows,
            )?;
        }
    }
    let remeshed: &[(&str, &str)] =
        if quick { &[("cat0", "cat1")] } else { &[("cat0", "cat1"), ("cat0", "cat2"), ("cat0", "cat3")] };
    for &(from, to) in remeshed {
        if wanted(&format!("remeshed {from}→{to}")) {
            let t = Instant::now();
            let rows = remeshed_comparison(&shared, from, to, &sizes, true)?;
            record(
                &format!("remeshed comparison (§6.7b), {from} → {to} ({:.0} s)", t.elapsed().as_secs_f64()),
                rows,
            )?;
        }
    }
    let classes: &[(&str, &str)] =
        if quick { &[("cat", "cat0")] } else { &[("cat", "cat0"), ("michael", "michael11")] };
    for &(class, file) in classes {
        if wanted(&format!("symmetry {file}")) {
            let t = Instant::now();
            let rows = symmetry_blending(&shared, class, file, &sizes, true)?;
            record(
                &format!(
                    "symmetry blending (§6.7a), {file}, C* = ½(C_id + C_sym) ({:.0} s)",
                    t.elapsed().as_secs_f64()
                ),
                rows,
            )?;
        }
    }
    Ok(())
}

/// The check "`name`: flipped triangles after − before ≤ 0" of a flow from `before` to `after`.
fn flip_growth(name: &str, before: &Row, after: &Row) -> Check {
    Check::measured(
        format!("{name}: flipped triangles after − before"),
        after.flipped as f64 - before.flipped as f64,
        0.0,
        format!(
            "flipped {} → {} ({} new); error {:.4} → {:.4}",
            before.flipped, after.flipped, after.new_flipped, before.error, after.error
        ),
    )
}

/// Amplitude of the verify group's perturbation (about 0.05 √area of mean error on the hires
/// cat, more than the pipeline's own point map at k = 30 so that "the flow improves on it" is
/// a real test).
const VERIFY_AMPLITUDE: f64 = 0.2;

/// The verify group: map improvement on cat0 → cat1 from a perturbed ground truth, towards the
/// ground-truth map and towards the matching pipeline's map, and the remeshed comparison on
/// the 5k cat0 → cat1 at the quick sizes ([`remeshed_checks`]).
pub(crate) fn flow_checks(shared: &Path, checks: &mut Vec<Check>) {
    let sizes = Sizes { k_M: 30, k_N: 15, n_eigen: 8, iterations: 6, n_eval: 200, k_fit: 30, k_zoomout: 30 };
    let hires = shared.join("data/tosca/hires");
    let pair = SharedPair {
        name: "cat0→cat1",
        source: hires.join("cat0.off"),
        target: hires.join("cat1.off"),
        up: Axis::Z,
    };
    match map_improvement(&pair, &sizes, VERIFY_AMPLITUDE, true, false) {
        Ok(rows) => {
            let (before, after) = (&rows[0], &rows[2]);
            let find = |m: &str| rows.iter().find(|r| r.method == m);
            match (
                find("flow J∇ towards C_match"),
                rows.iter().find(|r| r.method.starts_with("pipeline point map")),
            ) {
                (Some(flowed), Some(pipeline)) => {
                    checks.push(Check::measured(
                        "flow cat0→cat1 towards the pipeline's C: geodesic error after / before",
                        flowed.error / before.error,
                        0.7,
                        format!("{:.4} → {:.4}", before.error, flowed.error),
                    ));
                    checks.push(Check::measured(
                        "flow cat0→cat1 towards the pipeline's C: error / the pipeline point map's",
                        flowed.error / pipeline.error,
                        0.9,
                        format!(
                            "{:.4} against {:.4}; flipped {} against {}; continuity {:.3} against {:.3}",
                            flowed.error,
                            pipeline.error,
                            flowed.flipped,
                            pipeline.flipped,
                            flowed.continuity,
                            pipeline.continuity
                        ),
                    ));
                    checks.push(flip_growth("flow cat0→cat1 towards the pipeline's C", before, flowed));
                }
                _ => checks
                    .push(Check::failed("flow cat0→cat1 towards C_match", &anyhow::anyhow!("row missing"))),
            }
            if let Some(guarded) = find("flow J∇ towards C_gt, flip guard") {
                // The guard never accepts a step that increases the count.
                checks.push(flip_growth("flow cat0→cat1 with flip guard", before, guarded));
                checks.push(Check::measured(
                    "flow cat0→cat1 with flip guard: geodesic error after / before",
                    guarded.error / before.error,
                    0.8,
                    format!("{:.4} → {:.4}", before.error, guarded.error),
                ));
            } else {
                checks.push(Check::failed("flow cat0→cat1 flip guard", &anyhow::anyhow!("row missing")));
            }
            checks.push(Check::measured(
                "flow cat0→cat1: geodesic error after / before",
                after.error / before.error,
                0.8,
                format!("{:.4} → {:.4}", before.error, after.error),
            ));
            let frac = |r: &Row| r.flipped as f64 / r.n_faces.max(1) as f64;
            checks.push(Check::measured(
                "flow cat0→cat1: flipped-triangle fraction after − before",
                frac(after) - frac(before),
                // Deterministic −9.0e-3 here (the flow undoes most of the perturbation's
                // flips); a little room for other thread counts.
                0.002,
                format!(
                    "flipped {} → {} of {} (ground truth {}); energy {:.4} → {:.4}",
                    before.flipped,
                    after.flipped,
                    after.n_faces,
                    rows[1].flipped,
                    after.energy_before,
                    after.energy_after
                ),
            ));
        }
        Err(e) => checks.push(Check::failed("flow cat0→cat1 map improvement", &e)),
    }
    match remeshed_comparison(shared, "cat0", "cat1", &QUICK, false) {
        Ok(rows) => remeshed_checks(&rows, checks),
        Err(e) => checks.push(Check::failed("flow remeshed cat0→cat1", &e)),
    }
}

/// The verify checks of the remeshed comparison: the guarded flow from the smoother start has
/// the best continuity (Euclidean and geodesic) of all the maps, and improves on its start.
fn remeshed_checks(rows: &[Row], checks: &mut Vec<Check>) {
    let name = "flow remeshed cat0→cat1";
    let find = |prefix: &str| rows.iter().find(|r| r.method.starts_with(prefix));
    let vertex: Vec<&Row> = ["NN of C*", "ICP", "ZoomOut →"].iter().filter_map(|p| find(p)).collect();
    let start = find(&format!("ZoomOut precise + {LONG_SMOOTHING} smoothing steps"));
    let guarded = find(&format!("flow towards C_zoomout from the {LONG_SMOOTHING}-step start, flip guard"));
    let (Some(start), Some(guarded), 3) = (start, guarded, vertex.len()) else {
        checks.push(Check::failed(name, &anyhow::anyhow!("row missing")));
        return;
    };
    let best = |value: fn(&Row) -> f64| {
        vertex
            .iter()
            .map(|r| (value(r), r.method.as_str()))
            .fold((f64::INFINITY, ""), |a, b| if b.0 < a.0 { b } else { a })
    };
    for (what, value) in [
        ("geodesic continuity", (|r: &Row| r.geo_continuity) as fn(&Row) -> f64),
        ("Euclidean continuity", |r: &Row| r.continuity),
    ] {
        let (b, method) = best(value);
        checks.push(Check::measured(
            format!("{name}: {what} of the guarded flow / the best of NN, ICP, ZoomOut"),
            value(guarded) / b,
            1.0,
            format!("{:.4} against {b:.4} ({method}); its start {:.4}", value(guarded), value(start)),
        ));
    }
    let zoomout = vertex[2];
    checks.push(Check::measured(
        format!("{name}: geodesic error of the guarded flow / its start's"),
        guarded.error / start.error,
        // Below 1 by a margin a flow that does not move (ratio exactly 1) cannot pass.
        0.999,
        format!(
            "{:.4} → {:.4}; ZoomOut {:.4}, ICP {:.4}",
            start.error, guarded.error, zoomout.error, vertex[1].error
        ),
    ));
}
