//! `opsurf match SOURCE TARGET --out DIR`: a dense correspondence between two meshes with the
//! functional-map pipeline of [`opsurf_fmap::match_shapes`]: Laplace–Beltrami bases (k = 100),
//! WKS (100 energies), the fit at `--k-fit` (30) with descriptor preservation, Laplacian
//! commutativity, descriptor commutativity and the orientation-preserving term (without it,
//! left/right-symmetric shapes are often matched to their mirror image), 10 fast ICP iterations
//! (2000 farthest-point samples of SOURCE against every TARGET vertex; `--icp-samples 0`: dense,
//! `--no-icp` skips them), and fast
//! ZoomOut to `--k` (100) on 500 samples (`--zoomout-samples 0`: dense). These are the
//! `isometric` settings; `--preset non-isometric` (shapes of different species) fits at 50 × 50
//! and runs ZoomOut without ICP.
//! Every stage runs on unit-area copies of the shapes, so the result does not depend on the
//! units of the files; `fmap.txt` is expressed in the bases of the meshes as given.
//!
//! With `--model model.json` (written by `opsurf learn`) the map is instead the learned
//! weighted map of [`opsurf_learning::match_with_model`], read in the model's stable subspace
//! when the TARGET is the model's reference shape, then refined by dense ZoomOut from its
//! leading `--zoomout-k0` (default 20) block to `--k` (at most the model's basis size). When
//! the stable subspace is used and the model carries a measured confidence (`opsurf learn`
//! stores one), `confidence.txt` holds one value in (0, 1] per SOURCE vertex: the model's
//! confidence at its matched TARGET vertex (½ at an average point; [`opsurf_learning::confidence`]).
//!
//! # Directions
//!
//! The library's convention is used with **shape 1 = TARGET, shape 2 = SOURCE**, so that the
//! point map it optimises, `T_21`, is the SOURCE → TARGET vertex map:
//!
//! * `map.txt`: one line per SOURCE vertex (line s, 0-based), the 0-based index of its TARGET
//!   vertex: `map.txt = T_21`;
//! * `fmap.txt` / `fmap.npy`: `C_12` (k_source × k_target: rows index SOURCE basis functions,
//!   columns TARGET ones), which transfers the coefficients of a function on the TARGET to the
//!   coefficients of its pull-back `f ∘ T_21` on the SOURCE;
//! * `map_target_to_source.txt`: the reverse map `T_12` (one line per TARGET vertex), used to
//!   colour the target.
//!
//! # Files written to DIR
//!
//! `map.txt`, `map_target_to_source.txt`, `fmap.txt` (a `#` header line with direction and
//! sizes, then one row of C per line), `fmap.npy`, `report.json` (settings, timings per stage,
//! energies, and with ground truth the geodesic errors and curves of every stage),
//! `source_colored.ply` / `.glb` (the source coloured by its normalised coordinates),
//! `target_colored.ply` / `.glb` (the target coloured through the map), PNG renders from a fixed
//! viewpoint (`source.png`, `target.png`, and both side by side in `match.png`), and with
//! ground truth the cumulative error curves `error_curve.svg` / `.png`. Everything is written
//! to a temporary directory beside DIR and renamed at the end, so nothing partial is left
//! behind on error.

use crate::eval::{ErrorSummary, Evaluator, GtArgs};
use crate::progress::Spinner;
use anyhow::{Context, Result, bail};
use clap::Args;
use faer::Mat;
use opsurf_fmap::{
    Event, FitConfig, FunctionalMap, MatchResult, P2pMethod, PipelineConfig, PointMap, ShapeBasis,
    ZoomOutConfig, match_shapes, reverse_point_map,
};
use opsurf_learning::{MatchOptions, Model, Refinement, match_with_model};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::npy::{NpyArray, write_npy};
use opsurf_mesh_io::ply::{PlyEncoding, VertexData};
use serde::Serialize;
use serde_json::{Value, json};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `opsurf match`.
#[derive(Args, Debug)]
pub(crate) struct MatchArgs {
    /// The source mesh (map.txt has one line per source vertex).
    source: PathBuf,
    /// The target mesh.
    target: PathBuf,
    /// Output directory (must not exist unless --force).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Replace DIR if it exists.
    #[arg(long)]
    force: bool,
    /// Final size of the functional map (ZoomOut's k_max); the bases have max(k, k-fit)
    /// functions.
    #[arg(short, long, default_value_t = 100)]
    k: usize,
    /// The settings to start from: `isometric` (the default: fit 30 × 30, ICP, ZoomOut) or
    /// `non-isometric` (shapes of different species, e.g. gorilla ↔ human: fit 50 × 50 and
    /// ZoomOut without ICP; see `PipelineConfig::non_isometric`). The options below override it.
    #[arg(long, value_enum, default_value_t = Preset::Isometric)]
    preset: Preset,
    /// Size of the estimated map (k-fit × k-fit; default from --preset: 30 or 50).
    #[arg(long)]
    k_fit: Option<usize>,
    /// ZoomOut growth per iteration.
    #[arg(long, default_value_t = 5)]
    zoomout_step: usize,
    /// ZoomOut starts from the leading k0 × k0 block of the fitted map (default: all of it;
    /// with --model: 20).
    #[arg(long)]
    zoomout_k0: Option<usize>,
    /// Skip ZoomOut (the final map is the fitted or ICP one, at k-fit).
    #[arg(long)]
    no_zoomout: bool,
    /// Fast ZoomOut on N Euclidean farthest-point samples per shape, with one dense
    /// conversion at the end (0: dense ZoomOut on every vertex).
    #[arg(long, value_name = "N", default_value_t = 500)]
    zoomout_samples: usize,
    /// Skip the 10 ICP iterations between the fit and ZoomOut.
    #[arg(long)]
    no_icp: bool,
    /// Fast ICP with N Euclidean farthest-point samples of SOURCE as queries against every
    /// TARGET vertex (0: dense ICP on every vertex of both; see `PipelineConfig::icp_samples`).
    #[arg(long, value_name = "N", default_value_t = 2000)]
    icp_samples: usize,
    /// Number of WKS descriptors.
    #[arg(long, default_value_t = 100)]
    n_descriptors: usize,
    /// Descriptor-preservation weight w_d.
    #[arg(long, default_value_t = 0.1)]
    descriptor_weight: f64,
    /// Laplacian-commutativity weight w_l.
    #[arg(long, default_value_t = 1e-3)]
    laplacian_weight: f64,
    /// Descriptor-commutativity weight w_dc (Nogneng & Ovsjanikov 2017; 0 = off).
    #[arg(long, default_value_t = 1.0)]
    commutativity_weight: f64,
    /// Orientation-preserving term weight (Ren et al. 2018; relative: 1 makes it as large as
    /// the other terms at C = I; 0 = off).
    #[arg(long, default_value_t = 1.0)]
    orientation_weight: f64,
    /// Use every N-th descriptor in the commutativity and orientation terms.
    #[arg(long, value_name = "N", default_value_t = 5)]
    operator_stride: usize,
    /// A model written by `opsurf learn`: match with the learned descriptor weights (and its
    /// stable subspace when TARGET is the model's reference) instead of the WKS fit.
    #[arg(long, value_name = "model.json")]
    model: Option<PathBuf>,
    /// Up axis of the PNG renders.
    #[arg(long, value_enum, default_value_t = UpArg::Y)]
    up: UpArg,
    /// Worker threads (results are deterministic for a given thread count).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    #[command(flatten)]
    gt: GtArgs,
    /// Print report.json to stdout (and nothing else).
    #[arg(long)]
    json: bool,
}

/// The pipeline presets of `--preset`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Preset {
    /// [`PipelineConfig::default`].
    Isometric,
    /// [`PipelineConfig::non_isometric`].
    NonIsometric,
}

impl Preset {
    /// The library configuration of the preset.
    pub(crate) fn config(self) -> PipelineConfig {
        match self {
            Self::Isometric => PipelineConfig::default(),
            Self::NonIsometric => PipelineConfig::non_isometric(),
        }
    }
}

impl MatchArgs {
    /// `--k-fit`, or the preset's fit size.
    fn k_fit(&self) -> usize {
        self.k_fit.unwrap_or(self.preset.config().fit.k1)
    }
}

/// Up axis of the renders.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum UpArg {
    X,
    Y,
    Z,
}

#[derive(Serialize)]
struct Shapes {
    source: String,
    target: String,
    n_source: usize,
    n_target: usize,
    shape_1: &'static str,
    shape_2: &'static str,
}

#[derive(Serialize)]
struct Errors {
    ground_truth_rows: usize,
    ground_truth_rows_total: usize,
    /// Per stage, in order (`init`, `icp`, `zoomout`).
    stages: Vec<StageErrors>,
    final_map: ErrorSummary,
}

#[derive(Serialize)]
struct StageErrors {
    stage: &'static str,
    #[serde(flatten)]
    summary: ErrorSummary,
}

#[derive(Serialize)]
struct Report {
    command: &'static str,
    conventions: &'static str,
    method: &'static str,
    shapes: Shapes,
    settings: Value,
    timings_seconds: Value,
    energies: Value,
    eigensolver_max_residual: Option<[f64; 2]>,
    errors: Option<Errors>,
    files: Vec<String>,
}

const CONVENTIONS: &str = "shape 1 = TARGET, shape 2 = SOURCE; map.txt = T_21 (line s: 0-based target vertex of \
     source vertex s); fmap = C_12 (k_source x k_target) transfers coefficients of target functions to their \
     pull-back on the source; map_target_to_source.txt = T_12; errors are sqrt(area)-normalised geodesic \
     distances on the target";

/// What either method produced, in the library's directions (shape 1 = TARGET).
struct Outcome {
    method: &'static str,
    /// The final SOURCE → TARGET map.
    T_21: PointMap,
    /// The final functional map (k_source × k_target).
    C_12: Mat<f64>,
    /// The reverse map TARGET → SOURCE.
    T_12: PointMap,
    /// The point map after each stage, in order (the last is `T_21`).
    stages: Vec<(&'static str, PointMap)>,
    settings: Value,
    timings: Value,
    energies: Value,
    eigensolver_max_residual: Option<[f64; 2]>,
    total_seconds: f64,
    /// With a model that carries a measured confidence: one value in (0, 1] per SOURCE vertex.
    confidence: Option<Vec<f64>>,
}

/// Runs the matching job and writes DIR.
#[allow(clippy::print_stdout)]
pub(crate) fn run(args: &MatchArgs, quiet: bool) -> Result<()> {
    check_args(args)?;
    let quiet = quiet || args.json;
    let source = opsurf_mesh_io::read(&args.source)
        .with_context(|| format!("cannot read the source mesh {}", args.source.display()))?;
    let target = opsurf_mesh_io::read(&args.target)
        .with_context(|| format!("cannot read the target mesh {}", args.target.display()))?;
    let model = match &args.model {
        Some(path) => {
            Some(Model::load(path).with_context(|| format!("cannot load the model {}", path.display()))?)
        }
        None => None,
    };
    let evaluator = if args.gt.given() { Some(Evaluator::load(&args.gt, &source, &target)?) } else { None };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("cannot start the worker threads")?;

    let spinner = Spinner::new(quiet, "matching".to_owned());
    let bar = spinner.handle();
    let outcome = pool.install(|| {
        faer::set_global_parallelism(faer::Par::rayon(args.threads));
        match &model {
            None => run_pipeline(args, &source, &target, bar.as_ref()),
            Some(model) => run_model(args, model, &source, &target, bar.as_ref()),
        }
    });
    spinner.finish();
    let outcome = outcome?;

    let t_eval = std::time::Instant::now();
    let errors = match &evaluator {
        Some(ev) => {
            let spinner = Spinner::new(quiet, "geodesic errors".to_owned());
            let errors = pool.install(|| evaluate(ev, &outcome));
            spinner.finish();
            Some(errors?)
        }
        None => None,
    };
    let evaluation = t_eval.elapsed().as_secs_f64();

    let t_write = std::time::Instant::now();
    let tmp = temp_dir(&args.out)?;
    let written = write_outputs(&tmp, args, &source, &target, &outcome, errors, evaluation, t_write);
    let report = match written {
        Ok(report) => report,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    if let Err(e) = commit_dir(&tmp, &args.out, args.force) {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if args.json {
        println!("{report}");
    } else if !quiet {
        eprintln!(
            "matched {} source vertices to {} target vertices in {:.2} s ({})",
            source.n_vertices(),
            target.n_vertices(),
            outcome.total_seconds,
            outcome.method
        );
        eprintln!("wrote {}", args.out.display());
    }
    Ok(())
}

fn check_args(args: &MatchArgs) -> Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if args.k_fit() < 2 {
        bail!("--k-fit must be at least 2");
    }
    if args.k < 2 {
        bail!("--k must be at least 2");
    }
    if args.model.is_none() && !args.no_zoomout && args.k < args.k_fit() {
        bail!("--k {} must be at least --k-fit {} (ZoomOut grows the map)", args.k, args.k_fit());
    }
    if args.zoomout_step == 0 {
        bail!("--zoomout-step must be at least 1");
    }
    if args.operator_stride == 0 {
        bail!("--operator-stride must be at least 1");
    }
    if args.n_descriptors == 0 {
        bail!("--n-descriptors must be at least 1");
    }
    for (name, w) in [
        ("descriptor-weight", args.descriptor_weight),
        ("laplacian-weight", args.laplacian_weight),
        ("commutativity-weight", args.commutativity_weight),
        ("orientation-weight", args.orientation_weight),
    ] {
        if !(w.is_finite() && w >= 0.0) {
            bail!("--{name} must be a finite non-negative number, got {w}");
        }
    }
    if args.out.exists() && !args.force {
        bail!("the output directory {} exists; pass --force to replace it", args.out.display());
    }
    Ok(())
}

fn pipeline_config(args: &MatchArgs) -> PipelineConfig {
    let k_fit = args.k_fit();
    let k_final = if args.no_zoomout { k_fit } else { args.k };
    let k_basis = k_final.max(k_fit);
    let defaults = args.preset.config();
    PipelineConfig {
        k_basis,
        n_descriptors: args.n_descriptors,
        descriptor_k: k_basis,
        fit: FitConfig {
            k1: k_fit,
            k2: k_fit,
            descriptor_weight: args.descriptor_weight,
            laplacian_weight: args.laplacian_weight,
            descriptor_commutativity_weight: args.commutativity_weight,
            orientation_weight: args.orientation_weight,
            operator_stride: args.operator_stride,
            ..defaults.fit
        },
        icp: if args.no_icp { None } else { defaults.icp },
        zoomout: (!args.no_zoomout).then_some(ZoomOutConfig {
            k_max: args.k,
            step: args.zoomout_step,
            method: P2pMethod::Standard,
        }),
        zoomout_k0: args.zoomout_k0,
        zoomout_samples: (args.zoomout_samples > 0).then_some(args.zoomout_samples),
        icp_samples: (args.icp_samples > 0).then_some(args.icp_samples),
        reverse_map: true,
        ..defaults
    }
}

/// A stage counter for the spinner.
fn stage_message(bar: Option<&indicatif::ProgressBar>, text: String) {
    if let Some(bar) = bar {
        bar.set_message(text);
    }
}

fn run_pipeline(
    args: &MatchArgs,
    source: &TriMesh,
    target: &TriMesh,
    bar: Option<&indicatif::ProgressBar>,
) -> Result<Outcome> {
    let config = pipeline_config(args);
    let (n1, n2) = (target.n_vertices(), source.n_vertices());
    // Bases, descriptors, fit, initial map, [ICP], [ZoomOut], then the final step (after fast
    // ZoomOut) or the reverse map.
    let n_stages = 5 + usize::from(config.icp.is_some()) + usize::from(config.zoomout.is_some());
    let mut done = 0;
    let mut on_event = |event: Event| match event {
        Event::Started(stage) => {
            done += 1;
            stage_message(
                bar,
                format!("[{done}/{n_stages}] {} (target n = {n1}, source n = {n2})", stage.name()),
            );
        }
        Event::Finished { .. } => {}
    };
    let result = match_shapes(target, source, &config, &mut on_event).context("matching failed")?;
    pipeline_outcome(args, &config, result)
}

fn pipeline_outcome(args: &MatchArgs, config: &PipelineConfig, result: MatchResult) -> Result<Outcome> {
    // With fast ZoomOut the pipeline ends with its dense step (`final_projection`): map.txt is
    // the conversion of the projection of ZoomOut's point map, the reverse map comes from the
    // same product, and the written fmap is the projection of map.txt (diag(±1) exactly for a
    // permuted isometric copy).
    let fmap_from_final_map =
        config.final_projection && config.zoomout_samples.is_some() && result.info.zoomout.is_some();
    let info = &result.info;
    let t = &info.timings;
    let settings = json!({
        "k_basis": result.basis1.k(),
        "preset": format!("{:?}", args.preset),
        "k_fit": args.k_fit(),
        "k_final": result.C_12.k1(),
        "unit_area_normalization": config.normalize_area,
        "descriptors": "WKS (pyFM mesh_WKS sampling, band-sum scaled, A-normalised)",
        "n_descriptors": info.n_descriptors,
        "descriptor_weight": config.fit.descriptor_weight,
        "laplacian_weight": config.fit.laplacian_weight,
        "laplacian_mask": "squared difference",
        "commutativity_weight": config.fit.descriptor_commutativity_weight,
        "orientation_weight": config.fit.orientation_weight,
        "orientation_weight_relative": config.fit.orientation_relative,
        "operator_stride": config.fit.operator_stride,
        "fit_solver": format!("{:?}", info.fit.solver),
        "fit_converged": info.fit.converged,
        "fit_cg_iterations": info.fit.cg_iterations.len(),
        "fit_refinement_iterations": info.fit.refinement_iterations,
        "orientation_weight_used": info.fit.orientation_weight_used,
        "icp": info.icp.is_some(),
        "zoomout": info.zoomout.is_some(),
        "zoomout_k0": config.zoomout_k0.unwrap_or(args.k_fit()),
        "zoomout_step": args.zoomout_step,
        "zoomout_samples": config.zoomout_samples,
        "icp_samples": config.icp_samples,
        "fmap_written": if fmap_from_final_map {
            "A-weighted projection of the final point map (after fast ZoomOut, whose sample fit is approximate, and one dense step)"
        } else {
            "the pipeline's final functional map"
        },
        "mass": "lumped",
        "threads": args.threads,
    });
    let timings = json!({
        "bases": t.bases,
        "descriptors": t.descriptors,
        "fit": t.fit,
        "initial_point_map": t.initial_point_map,
        "icp": t.icp,
        "zoomout": t.zoomout,
        "final_map": t.final_map,
        "reverse_point_map": t.reverse_point_map,
        "pipeline_total": t.total,
    });
    let zoomout_steps: Vec<Value> = info
        .zoomout
        .as_ref()
        .map(|z| {
            z.iterations
                .iter()
                .map(|it| {
                    json!({"k": it.k, "nn_energy": it.nn_energy, "orthogonality_defect": it.orthogonality_defect,
                           "changed_vertices": it.changed_vertices})
                })
                .collect()
        })
        .unwrap_or_default();
    let icp_steps: Vec<Value> = info
        .icp
        .as_ref()
        .map(|i| i.iterations.iter().map(|it| json!({"energy": it.energy, "change": it.change})).collect())
        .unwrap_or_default();
    let energies = json!({
        "fit_descriptor": info.fit.descriptor_energy,
        "fit_laplacian": info.fit.laplacian_energy,
        "fit_commutativity": info.fit.descriptor_commutativity_energy,
        "fit_orientation": info.fit.orientation_energy,
        "fit_ridge": info.fit.ridge_energy,
        "initial_nn_energy": info.initial_nn_energy,
        "icp": icp_steps,
        "zoomout": zoomout_steps,
        "final_nn_energy": info.zoomout.as_ref().map(|z| z.final_energy)
            .or(info.icp.as_ref().map(|i| i.final_energy)).unwrap_or(info.initial_nn_energy),
    });
    let mut stages = vec![("init", result.T_21_fit.clone())];
    if let Some((_, T)) = &result.icp {
        stages.push(("icp", T.clone()));
    }
    if info.zoomout.is_some() {
        stages.push(("zoomout", result.T_21.clone()));
    }
    let T_12 = result.T_12.clone().context("the pipeline returned no reverse map")?;
    Ok(Outcome {
        method: "functional maps (WKS fit, ZoomOut)",
        C_12: result.C_12.C_12().to_owned(),
        T_21: result.T_21,
        T_12,
        stages,
        settings,
        timings,
        energies,
        eigensolver_max_residual: Some([info.eigs[0].max_residual, info.eigs[1].max_residual]),
        total_seconds: t.total,
        confidence: None,
    })
}

fn run_model(
    args: &MatchArgs,
    model: &Model,
    source: &TriMesh,
    target: &TriMesh,
    bar: Option<&indicatif::ProgressBar>,
) -> Result<Outcome> {
    let t_total = std::time::Instant::now();
    let n_stages = 3 + usize::from(!args.no_zoomout);
    stage_message(bar, format!("[1/{n_stages}] bases and learned descriptors (basis {})", model.basis_size));
    let t = std::time::Instant::now();
    let eigs = opsurf_spectral::EigsOptions::default();
    let (r1, r2) = rayon::join(|| model.prepare(target, &eigs), || model.prepare(source, &eigs));
    let shape1 = r1.context("cannot prepare the target with the model's recipe")?;
    let shape2 = r2.context("cannot prepare the source with the model's recipe")?;
    let t_prepare = t.elapsed().as_secs_f64();

    stage_message(
        bar,
        format!("[2/{n_stages}] learned map{}", if args.no_zoomout { "" } else { " and ZoomOut" }),
    );
    let k_max = args.k.min(model.basis_size);
    let k0 = args.zoomout_k0.unwrap_or(20).min(model.k1).min(model.k2).max(1);
    let refinement = (!args.no_zoomout).then_some(Refinement {
        k0,
        zoomout: ZoomOutConfig { k_max: k_max.max(k0), step: args.zoomout_step, method: P2pMethod::Standard },
    });
    let t = std::time::Instant::now();
    let (T_21, info) =
        match_with_model(model, &shape1, &shape2, &MatchOptions { use_subspace: true, refinement })
            .context("matching with the model failed")?;
    let t_match = t.elapsed().as_secs_f64();

    stage_message(bar, format!("[{n_stages}/{n_stages}] reverse point map"));
    let t = std::time::Instant::now();
    let C = match &info.refined_fmap {
        Some(C) => C.clone(),
        None => FunctionalMap::new(info.C_12.clone())?,
    };
    let (b1, b2) = (
        ShapeBasis::from_basis(&shape1.basis, shape1.A.as_ref())?,
        ShapeBasis::from_basis(&shape2.basis, shape2.A.as_ref())?,
    );
    let T_12 = reverse_point_map(&C, &b1, &b2)?;
    let t_reverse = t.elapsed().as_secs_f64();
    let mut stages = vec![("init", info.unrefined.clone())];
    if info.refined_fmap.is_some() {
        stages.push(("zoomout", T_21.clone()));
    }
    let settings = json!({
        "model": args.model.as_ref().map(|p| p.display().to_string()),
        "basis_size": model.basis_size,
        "k1": model.k1,
        "k2": model.k2,
        "n_descriptors": model.weights.len(),
        "subspace_used": info.subspace_used,
        "subspace_fallback": info.subspace_fallback,
        "confidence": info.confidence.is_some(),
        "zoomout": refinement.is_some(),
        "zoomout_k0": refinement.map(|r| r.k0),
        "zoomout_k_max": refinement.map(|r| r.zoomout.k_max),
        "zoomout_step": args.zoomout_step,
        "mass": "lumped",
        "threads": args.threads,
    });
    let total = t_total.elapsed().as_secs_f64();
    let timings = json!({
        "prepare": t_prepare,
        "match": t_match,
        "reverse_point_map": t_reverse,
        "pipeline_total": total,
    });
    Ok(Outcome {
        method: "learned model (weighted map, stable subspace, ZoomOut)",
        C_12: C.into_matrix(),
        T_21,
        T_12,
        stages,
        settings,
        timings,
        energies: json!({}),
        eigensolver_max_residual: None,
        total_seconds: total,
        confidence: info.confidence,
    })
}

fn evaluate(ev: &Evaluator, outcome: &Outcome) -> Result<Errors> {
    let mut stages = Vec::new();
    for (stage, T) in &outcome.stages {
        stages.push(StageErrors { stage, summary: ev.summary(T)? });
    }
    let final_map = match stages.last() {
        Some(s) => s.summary.clone(),
        None => ev.summary(&outcome.T_21)?,
    };
    Ok(Errors {
        ground_truth_rows: final_map.rows,
        ground_truth_rows_total: ev.rows_total,
        stages,
        final_map,
    })
}

/// A fresh temporary directory beside `out`.
fn temp_dir(out: &Path) -> Result<PathBuf> {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".to_owned());
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    Ok(tmp)
}

/// Moves the finished `tmp` to `out` (replacing `out` with `force`).
fn commit_dir(tmp: &Path, out: &Path, force: bool) -> Result<()> {
    if out.exists() {
        if !force {
            bail!(
                "the output directory {} appeared while matching; pass --force to replace it",
                out.display()
            );
        }
        std::fs::remove_dir_all(out).with_context(|| format!("cannot remove the old {}", out.display()))?;
    }
    std::fs::rename(tmp, out).with_context(|| format!("cannot move the results to {}", out.display()))
}

fn write_map(path: &Path, map: &PointMap) -> Result<()> {
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?,
    );
    for &t in map.T_21() {
        writeln!(w, "{t}")?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

#[allow(clippy::too_many_arguments)]
fn write_outputs(
    dir: &Path,
    args: &MatchArgs,
    source: &TriMesh,
    target: &TriMesh,
    outcome: &Outcome,
    errors: Option<Errors>,
    evaluation: f64,
    t_write: std::time::Instant,
) -> Result<String> {
    let mut files = Vec::new();
    write_map(&dir.join("map.txt"), &outcome.T_21)?;
    files.push("map.txt".to_owned());
    let T_12 = &outcome.T_12;
    write_map(&dir.join("map_target_to_source.txt"), T_12)?;
    files.push("map_target_to_source.txt".to_owned());
    if let Some(confidence) = &outcome.confidence {
        let mut w = std::io::BufWriter::new(std::fs::File::create(dir.join("confidence.txt"))?);
        for c in confidence {
            writeln!(w, "{c:.6}")?;
        }
        w.flush()?;
        files.push("confidence.txt".to_owned());
    }

    let C = outcome.C_12.as_ref();
    let (k2, k1) = C.shape();
    {
        let path = dir.join("fmap.txt");
        let mut w = std::io::BufWriter::new(std::fs::File::create(&path)?);
        writeln!(
            w,
            "# C_12: {k2} x {k1} (rows: SOURCE basis functions, columns: TARGET basis functions); \
             transfers target function coefficients a (k_target) to source coefficients C a (k_source), \
             the pull-back by map.txt"
        )?;
        for i in 0..k2 {
            let row: Vec<String> = (0..k1).map(|j| format!("{:.17e}", C[(i, j)])).collect();
            writeln!(w, "{}", row.join(" "))?;
        }
        w.flush()?;
        files.push("fmap.txt".to_owned());
    }
    let data: Vec<f64> = (0..k2).flat_map(|i| (0..k1).map(move |j| C[(i, j)])).collect();
    write_npy(dir.join("fmap.npy"), &NpyArray::matrix(k2, k1, data)?)?;
    files.push("fmap.npy".to_owned());

    let source_colors: Vec<[u8; 3]> =
        opsurf_viz::position_colors(source.positions()).into_iter().map(|c| c.0).collect();
    let target_colors: Vec<[u8; 3]> = T_12.T_21().iter().map(|&s| source_colors[s as usize]).collect();
    for (name, mesh, colors) in
        [("source_colored", source, &source_colors), ("target_colored", target, &target_colors)]
    {
        let data = VertexData { colors: Some(colors), scalars: Vec::new() };
        opsurf_mesh_io::ply::write(
            dir.join(format!("{name}.ply")),
            mesh,
            PlyEncoding::BinaryLittleEndian,
            &data,
        )
        .with_context(|| format!("cannot write {name}.ply"))?;
        opsurf_mesh_io::gltf::write_glb(dir.join(format!("{name}.glb")), mesh, Some(colors))
            .with_context(|| format!("cannot write {name}.glb"))?;
        files.push(format!("{name}.ply"));
        files.push(format!("{name}.glb"));
    }

    files.extend(render_pictures(dir, args, source, target, &source_colors, &target_colors)?);
    if let Some(errors) = &errors {
        files.extend(error_curves(dir, errors)?);
    }

    files.push("report.json".to_owned());
    let mut timings = outcome.timings.clone();
    if let Some(t) = timings.as_object_mut() {
        t.insert("evaluation".to_owned(), json!(evaluation));
        t.insert("writing".to_owned(), json!(t_write.elapsed().as_secs_f64()));
    }
    let report = Report {
        command: "opsurf match",
        conventions: CONVENTIONS,
        method: outcome.method,
        shapes: Shapes {
            source: args.source.display().to_string(),
            target: args.target.display().to_string(),
            n_source: source.n_vertices(),
            n_target: target.n_vertices(),
            shape_1: "target",
            shape_2: "source",
        },
        settings: outcome.settings.clone(),
        timings_seconds: timings,
        energies: outcome.energies.clone(),
        eigensolver_max_residual: outcome.eigensolver_max_residual,
        errors,
        files,
    };
    let text = serde_json::to_string_pretty(&report)?;
    std::fs::write(dir.join("report.json"), &text).context("cannot write report.json")?;
    Ok(text)
}

/// PNG renders of the source (coloured by position) and of the target (coloured through the
/// map), with one shared camera and each framed on its own bounding box.
fn render_pictures(
    dir: &Path,
    args: &MatchArgs,
    source: &TriMesh,
    target: &TriMesh,
    source_colors: &[[u8; 3]],
    target_colors: &[[u8; 3]],
) -> Result<Vec<String>> {
    use opsurf_viz::{Axis, Camera, Coloring, Image, RenderOptions, Rgb, Scene};
    let up = match args.up {
        UpArg::X => Axis::X,
        UpArg::Y => Axis::Y,
        UpArg::Z => Axis::Z,
    };
    let options = RenderOptions {
        width: 512,
        height: 512,
        camera: Camera { up, ..Camera::default() },
        ..RenderOptions::default()
    };
    let to_rgb = |c: &[[u8; 3]]| -> Vec<Rgb> { c.iter().map(|&c| Rgb(c)).collect() };
    let (sc, tc) = (to_rgb(source_colors), to_rgb(target_colors));
    let source_image =
        Scene::new(source, Coloring::PerVertex(&sc)).render(&options).context("cannot render the source")?;
    let target_image =
        Scene::new(target, Coloring::PerVertex(&tc)).render(&options).context("cannot render the target")?;
    source_image.save_png(dir.join("source.png")).context("cannot write source.png")?;
    target_image.save_png(dir.join("target.png")).context("cannot write target.png")?;
    let white = Rgb([255, 255, 255]);
    let both = Image::hstack(
        &[
            source_image.with_title("SOURCE", 2, white)?,
            target_image.with_title("TARGET THROUGH THE MAP", 2, white)?,
        ],
        16,
        white,
    )?;
    both.save_png(dir.join("match.png")).context("cannot write match.png")?;
    Ok(vec!["source.png".to_owned(), "target.png".to_owned(), "match.png".to_owned()])
}

/// The cumulative geodesic-error curves of every stage, as SVG and PNG.
fn error_curves(dir: &Path, errors: &Errors) -> Result<Vec<String>> {
    use opsurf_viz::{Plot, Series};
    let curve = |name: &str, e: &ErrorSummary| {
        Series::line(
            format!("{name} (mean {:.4})", e.mean),
            e.curve_thresholds.iter().zip(&e.curve_fractions).map(|(&t, &f)| [t, 100.0 * f]).collect(),
        )
    };
    let series = errors.stages.iter().map(|s| curve(s.stage, &s.summary)).collect();
    let plot = Plot {
        title: "cumulative geodesic error".to_owned(),
        x_label: "geodesic error / sqrt(area)".to_owned(),
        y_label: "% correspondences".to_owned(),
        x_range: Some((0.0, 0.25)),
        y_range: Some((0.0, 100.0)),
        series,
        ..Plot::default()
    };
    plot.save(dir.join("error_curve.svg"), 640, 480).context("cannot write error_curve.svg")?;
    plot.save(dir.join("error_curve.png"), 640, 480).context("cannot write error_curve.png")?;
    Ok(vec!["error_curve.svg".to_owned(), "error_curve.png".to_owned()])
}
