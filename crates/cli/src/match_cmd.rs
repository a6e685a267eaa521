//! `opsurf match SOURCE TARGET --out DIR`: a dense correspondence between two meshes with the
//! functional-map pipeline of [`opsurf_fmap::match_shapes`] (Laplace–Beltrami bases, WKS,
//! descriptor + Laplacian-commutativity fit at `--k-fit`, optional ICP, ZoomOut to `--k`).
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
//! `target_colored.ply` / `.glb` (the target coloured through the map). Everything is written
//! to a temporary directory beside DIR and renamed at the end, so nothing partial is left
//! behind on error.

use crate::eval::{ErrorSummary, Evaluator, GtArgs};
use crate::progress::Spinner;
use anyhow::{Context, Result, bail};
use clap::Args;
use opsurf_fmap::{
    Event, FitConfig, IcpConfig, MatchResult, P2pMethod, PipelineConfig, PointMap, ZoomOutConfig, match_shapes,
};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::npy::{NpyArray, write_npy};
use opsurf_mesh_io::ply::{PlyEncoding, VertexData};
use serde::Serialize;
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
    /// Size of the estimated map (k-fit × k-fit).
    #[arg(long, default_value_t = 50)]
    k_fit: usize,
    /// ZoomOut growth per iteration.
    #[arg(long, default_value_t = 5)]
    zoomout_step: usize,
    /// ZoomOut starts from the leading k0 × k0 block of the fitted map (default: all of it).
    #[arg(long)]
    zoomout_k0: Option<usize>,
    /// Skip ZoomOut (the final map is the fitted or ICP one, at k-fit).
    #[arg(long)]
    no_zoomout: bool,
    /// Run 10 ICP iterations after the fit (before ZoomOut).
    #[arg(long)]
    icp: bool,
    /// Number of WKS descriptors.
    #[arg(long, default_value_t = 100)]
    n_descriptors: usize,
    /// Descriptor-preservation weight w_d.
    #[arg(long, default_value_t = 0.1)]
    descriptor_weight: f64,
    /// Laplacian-commutativity weight w_l.
    #[arg(long, default_value_t = 1e-3)]
    laplacian_weight: f64,
    /// Worker threads (results are deterministic for a given thread count).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    #[command(flatten)]
    gt: GtArgs,
    /// Print report.json to stdout as well.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Settings {
    k_basis: usize,
    k_fit: usize,
    k_final: usize,
    zoomout: bool,
    zoomout_step: usize,
    zoomout_k0: Option<usize>,
    icp: bool,
    descriptors: String,
    n_descriptors: usize,
    descriptor_weight: f64,
    laplacian_weight: f64,
    mass: &'static str,
    threads: usize,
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
struct Timings {
    bases: f64,
    descriptors: f64,
    fit: f64,
    initial_point_map: f64,
    icp: f64,
    zoomout: f64,
    reverse_point_map: f64,
    pipeline_total: f64,
    evaluation: f64,
    writing: f64,
}

#[derive(Serialize)]
struct Energies {
    fit_descriptor: f64,
    fit_laplacian: f64,
    fit_ridge: f64,
    initial_nn_energy: f64,
    icp: Vec<(f64, f64)>,
    zoomout: Vec<ZoomOutStep>,
    final_nn_energy: f64,
}

#[derive(Serialize)]
struct ZoomOutStep {
    k: usize,
    nn_energy: f64,
    orthogonality_defect: f64,
    changed_vertices: usize,
}

#[derive(Serialize)]
struct Errors {
    ground_truth_rows: usize,
    ground_truth_rows_total: usize,
    init: ErrorSummary,
    icp: Option<ErrorSummary>,
    zoomout: Option<ErrorSummary>,
    final_map: ErrorSummary,
}

#[derive(Serialize)]
struct Report {
    command: &'static str,
    conventions: &'static str,
    shapes: Shapes,
    settings: Settings,
    timings_seconds: Timings,
    energies: Energies,
    eigensolver_max_residual: [f64; 2],
    errors: Option<Errors>,
    files: Vec<String>,
}

const CONVENTIONS: &str = "shape 1 = TARGET, shape 2 = SOURCE; map.txt = T_21 (line s: 0-based target vertex of \
     source vertex s); fmap = C_12 (k_source x k_target) transfers coefficients of target functions to their \
     pull-back on the source; map_target_to_source.txt = T_12; errors are sqrt(area)-normalised geodesic \
     distances on the target";

/// Runs the matching job and writes DIR.
#[allow(clippy::print_stdout)]
pub(crate) fn run(args: &MatchArgs, quiet: bool) -> Result<()> {
    check_args(args)?;
    let source = opsurf_mesh_io::read(&args.source)
        .with_context(|| format!("cannot read the source mesh {}", args.source.display()))?;
    let target = opsurf_mesh_io::read(&args.target)
        .with_context(|| format!("cannot read the target mesh {}", args.target.display()))?;
    let evaluator = if args.gt.given() {
        Some(Evaluator::load(&args.gt, &source, &target)?)
    } else {
        None
    };
    let config = pipeline_config(args);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("cannot start the worker threads")?;

    let spinner = Spinner::new(quiet, "matching".to_owned());
    let bar = spinner.handle();
    let (n1, n2) = (target.n_vertices(), source.n_vertices());
    let mut on_event = |event: Event| {
        if let (Some(bar), Event::Started(stage)) = (&bar, event) {
            bar.set_message(format!("{} (target n = {n1}, source n = {n2})", stage.name()));
        }
    };
    let result = pool.install(|| {
        faer::set_global_parallelism(faer::Par::rayon(args.threads));
        match_shapes(&target, &source, &config, &mut on_event)
    });
    spinner.finish();
    let result = result.context("matching failed")?;

    let t_eval = std::time::Instant::now();
    let errors = match &evaluator {
        Some(ev) => {
            let spinner = Spinner::new(quiet, "geodesic errors".to_owned());
            let errors = pool.install(|| evaluate(ev, &result));
            spinner.finish();
            Some(errors?)
        }
        None => None,
    };
    let evaluation = t_eval.elapsed().as_secs_f64();

    let t_write = std::time::Instant::now();
    let tmp = temp_dir(&args.out)?;
    let written = write_outputs(&tmp, args, &source, &target, &result, errors, evaluation, t_write);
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
        let t = &result.info.timings;
        eprintln!(
            "matched {} source vertices to {} target vertices in {:.2} s (bases {:.2}, descriptors {:.2}, fit {:.2}, icp {:.2}, zoomout {:.2})",
            n2, n1, t.total, t.bases, t.descriptors, t.fit, t.icp, t.zoomout
        );
        eprintln!("wrote {}", args.out.display());
    }
    Ok(())
}

fn check_args(args: &MatchArgs) -> Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if args.k_fit < 2 {
        bail!("--k-fit must be at least 2");
    }
    if !args.no_zoomout && args.k < args.k_fit {
        bail!("--k {} must be at least --k-fit {} (ZoomOut grows the map)", args.k, args.k_fit);
    }
    if args.zoomout_step == 0 {
        bail!("--zoomout-step must be at least 1");
    }
    if args.out.exists() && !args.force {
        bail!("the output directory {} exists; pass --force to replace it", args.out.display());
    }
    Ok(())
}

fn pipeline_config(args: &MatchArgs) -> PipelineConfig {
    let k_final = if args.no_zoomout { args.k_fit } else { args.k };
    let k_basis = k_final.max(args.k_fit);
    PipelineConfig {
        k_basis,
        n_descriptors: args.n_descriptors,
        descriptor_k: k_basis,
        fit: FitConfig {
            k1: args.k_fit,
            k2: args.k_fit,
            descriptor_weight: args.descriptor_weight,
            laplacian_weight: args.laplacian_weight,
            ..FitConfig::default()
        },
        icp: args.icp.then(IcpConfig::default),
        zoomout: (!args.no_zoomout).then_some(ZoomOutConfig {
            k_max: args.k,
            step: args.zoomout_step,
            method: P2pMethod::Standard,
        }),
        zoomout_k0: args.zoomout_k0,
        reverse_map: true,
        ..PipelineConfig::default()
    }
}

fn evaluate(ev: &Evaluator, result: &MatchResult) -> Result<Errors> {
    let init = ev.summary(&result.T_21_fit)?;
    let icp = result.icp.as_ref().map(|(_, T)| ev.summary(T)).transpose()?;
    let zoomout = if result.info.zoomout.is_some() { Some(ev.summary(&result.T_21)?) } else { None };
    let final_map = match (&zoomout, &icp) {
        (Some(z), _) => z.clone(),
        (None, Some(i)) => i.clone(),
        (None, None) => init.clone(),
    };
    Ok(Errors {
        ground_truth_rows: init.rows,
        ground_truth_rows_total: ev.rows_total,
        init,
        icp,
        zoomout,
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
            bail!("the output directory {} appeared while matching; pass --force to replace it", out.display());
        }
        std::fs::remove_dir_all(out).with_context(|| format!("cannot remove the old {}", out.display()))?;
    }
    std::fs::rename(tmp, out).with_context(|| format!("cannot move the results to {}", out.display()))
}

/// Colours from normalised coordinates: each axis mapped to [0, 1] over the bounding box.
pub(crate) fn coordinate_colors(mesh: &TriMesh) -> Vec<[u8; 3]> {
    let p = mesh.positions();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for v in p {
        for a in 0..3 {
            lo[a] = lo[a].min(v[a]);
            hi[a] = hi[a].max(v[a]);
        }
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    p.iter()
        .map(|v| {
            let mut c = [0u8; 3];
            for a in 0..3 {
                let t = if hi[a] > lo[a] { (v[a] - lo[a]) / (hi[a] - lo[a]) } else { 0.5 };
                c[a] = (255.0 * (0.1 + 0.8 * t)).round() as u8;
            }
            c
        })
        .collect()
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
    result: &MatchResult,
    errors: Option<Errors>,
    evaluation: f64,
    t_write: std::time::Instant,
) -> Result<String> {
    let mut files = Vec::new();
    write_map(&dir.join("map.txt"), &result.T_21)?;
    files.push("map.txt".to_owned());
    let T_12 = result.T_12.as_ref().context("the pipeline returned no reverse map")?;
    write_map(&dir.join("map_target_to_source.txt"), T_12)?;
    files.push("map_target_to_source.txt".to_owned());

    let C = result.C_12.C_12();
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

    let source_colors = coordinate_colors(source);
    let target_colors: Vec<[u8; 3]> = T_12.T_21().iter().map(|&s| source_colors[s as usize]).collect();
    for (name, mesh, colors) in
        [("source_colored", source, &source_colors), ("target_colored", target, &target_colors)]
    {
        let data = VertexData { colors: Some(colors), scalars: Vec::new() };
        opsurf_mesh_io::ply::write(dir.join(format!("{name}.ply")), mesh, PlyEncoding::BinaryLittleEndian, &data)
            .with_context(|| format!("cannot write {name}.ply"))?;
        opsurf_mesh_io::gltf::write_glb(dir.join(format!("{name}.glb")), mesh, Some(colors))
            .with_context(|| format!("cannot write {name}.glb"))?;
        files.push(format!("{name}.ply"));
        files.push(format!("{name}.glb"));
    }

    let info = &result.info;
    let t = &info.timings;
    files.push("report.json".to_owned());
    let report = Report {
        command: "opsurf match",
        conventions: CONVENTIONS,
        shapes: Shapes {
            source: args.source.display().to_string(),
            target: args.target.display().to_string(),
            n_source: source.n_vertices(),
            n_target: target.n_vertices(),
            shape_1: "target",
            shape_2: "source",
        },
        settings: Settings {
            k_basis: result.basis1.k(),
            k_fit: args.k_fit,
            k_final: result.C_12.k1(),
            zoomout: info.zoomout.is_some(),
            zoomout_step: args.zoomout_step,
            zoomout_k0: args.zoomout_k0,
            icp: info.icp.is_some(),
            descriptors: "WKS (pyFM mesh_WKS sampling, band-sum scaled, A-normalised)".to_owned(),
            n_descriptors: info.n_descriptors,
            descriptor_weight: args.descriptor_weight,
            laplacian_weight: args.laplacian_weight,
            mass: "lumped",
            threads: args.threads,
        },
        timings_seconds: Timings {
            bases: t.bases,
            descriptors: t.descriptors,
            fit: t.fit,
            initial_point_map: t.initial_point_map,
            icp: t.icp,
            zoomout: t.zoomout,
            reverse_point_map: t.reverse_point_map,
            pipeline_total: t.total,
            evaluation,
            writing: t_write.elapsed().as_secs_f64(),
        },
        energies: Energies {
            fit_descriptor: info.fit.descriptor_energy,
            fit_laplacian: info.fit.laplacian_energy,
            fit_ridge: info.fit.ridge_energy,
            initial_nn_energy: info.initial_nn_energy,
            icp: info.icp.as_ref().map(|i| i.iterations.iter().map(|it| (it.energy, it.change)).collect()).unwrap_or_default(),
            zoomout: info
                .zoomout
                .as_ref()
                .map(|z| {
                    z.iterations
                        .iter()
                        .map(|it| ZoomOutStep {
                            k: it.k,
                            nn_energy: it.nn_energy,
                            orthogonality_defect: it.orthogonality_defect,
                            changed_vertices: it.changed_vertices,
                        })
                        .collect()
                })
                .unwrap_or_default(),
            final_nn_energy: info
                .zoomout
                .as_ref()
                .map(|z| z.final_energy)
                .or(info.icp.as_ref().map(|i| i.final_energy))
                .unwrap_or(info.initial_nn_energy),
        },
        eigensolver_max_residual: [info.eigs[0].max_residual, info.eigs[1].max_residual],
        errors,
        files,
    };
    let text = serde_json::to_string_pretty(&report)?;
    std::fs::write(dir.join("report.json"), &text).context("cannot write report.json")?;
    Ok(text)
}
