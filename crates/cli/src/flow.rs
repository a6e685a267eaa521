//! `opsurf flow SOURCE TARGET --fmap FILE [--init identity|symmetry|MAP.txt] --out DIR`: a
//! continuous map from SOURCE to TARGET whose pull-back approaches a functional map, by
//! vector-field flow on TARGET (thesis ch. 6, spec part 1 §6).
//!
//! The functional map `C*` is k_M × k_N (rows: SOURCE basis functions, columns: TARGET's; the
//! `C_12` of fmap with shape 1 = TARGET), as `.npy` or as text (one row per line). Writes into
//! DIR: `map.txt` (per source vertex: target face and three barycentric weights),
//! `map_vertices.txt` (the vertex rounding, 0-based), `info.json` (energy per iteration).

use crate::progress::Spinner;
use anyhow::{Context, Result, bail};
use clap::Args;
use faer::Mat;
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::{FunctionalMap, ShapeBasis};
use opsurf_spectral::{EigsOptions, laplacian_basis};
use opsurf_vector_flow::{
    FieldBasis, FieldBasisConfig, FlipGuard, FlowConfig, FlowMesh, StepModel, SurfaceMap, map_quality,
    optimize_flow_with_progress,
};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `opsurf flow`.
#[derive(Args, Debug)]
pub(crate) struct FlowArgs {
    /// The source mesh M (one image point per vertex).
    source: PathBuf,
    /// The target mesh N (where the points flow).
    target: PathBuf,
    /// The target functional map C* (k_M × k_N), .npy or text.
    #[arg(long, value_name = "FILE")]
    fmap: PathBuf,
    /// The initial map: `identity` (same vertex count), `symmetry` (needs --sym), or a file
    /// with one 0-based target vertex per source vertex.
    #[arg(long, default_value = "identity")]
    init: String,
    /// A `.sym` file (1-based mirror vertex per line) for `--init symmetry`.
    #[arg(long, value_name = "FILE")]
    sym: Option<PathBuf>,
    /// K: eigenfunctions generating the fields (2K fields: gradients and rotated gradients).
    #[arg(long, default_value_t = 20)]
    fields: usize,
    /// Largest number of Gauss–Newton iterations.
    #[arg(long, default_value_t = 30)]
    iterations: usize,
    /// Relative regularisation weight α.
    #[arg(long, default_value_t = 1e-3)]
    alpha: f64,
    /// Inner Gauss–Newton steps on the exact exponential model (0: linear model).
    #[arg(long, default_value_t = 0)]
    exp_steps: usize,
    /// Flip guard of the step control: `count` (a step may not increase the number of flipped
    /// image triangles), `faces` (a step may flip no new triangle) or `off`.
    #[arg(long, default_value = "count")]
    flip_guard: String,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

#[derive(Serialize)]
struct IterationRecord {
    energy_before: f64,
    energy: f64,
    tau: f64,
    accepted: bool,
    field_norm: f64,
    crossings: u64,
    sinks: usize,
    flipped: Option<usize>,
    refused_by_guard: usize,
    seconds: f64,
}

#[derive(Serialize)]
struct Report {
    source_vertices: usize,
    target_vertices: usize,
    k_M: usize,
    k_N: usize,
    n_fields: usize,
    initial_energy: f64,
    final_energy: f64,
    stop: String,
    flip_guard: String,
    initial_flipped_faces: Option<usize>,
    flipped_faces: usize,
    continuity: f64,
    iterations: Vec<IterationRecord>,
}

/// Reads C* from `.npy` or whitespace-separated text.
fn read_fmap(path: &Path) -> Result<FunctionalMap> {
    let C = if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy")) {
        let a =
            opsurf_mesh_io::npy::read_npy(path).with_context(|| format!("cannot read {}", path.display()))?;
        Mat::from_fn(a.n_rows(), a.n_cols(), |i, j| a.get(i, j).unwrap_or(f64::NAN))
    } else {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for (line_no, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let row = line
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|s| !s.is_empty())
                .map(|s| s.parse::<f64>())
                .collect::<Result<Vec<_>, _>>()
                .with_context(|| {
                    format!("{}: line {}: not a list of numbers", path.display(), line_no + 1)
                })?;
            if let Some(first) = rows.first()
                && first.len() != row.len()
            {
                bail!(
                    "{}: line {} has {} values, the first row {}",
                    path.display(),
                    line_no + 1,
                    row.len(),
                    first.len()
                );
            }
            rows.push(row);
        }
        if rows.is_empty() {
            bail!("{}: no matrix rows", path.display());
        }
        Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
    };
    FunctionalMap::new(C).with_context(|| format!("invalid functional map in {}", path.display()))
}

/// Runs the flow and writes the outputs.
pub(crate) fn run(args: &FlowArgs, quiet: bool) -> Result<()> {
    let source = opsurf_mesh_io::read(&args.source).context("cannot read the source mesh")?;
    let target = opsurf_mesh_io::read(&args.target).context("cannot read the target mesh")?;
    let C_star = read_fmap(&args.fmap)?;
    let (k_M, k_N) = (C_star.k2(), C_star.k1());
    if args.fields == 0 {
        bail!("--fields must be at least 1");
    }
    let flip_guard = match args.flip_guard.as_str() {
        "count" => FlipGuard::Count,
        "faces" => FlipGuard::Faces,
        "off" => FlipGuard::Off,
        other => bail!("--flip-guard must be count, faces or off (got {other:?})"),
    };
    let spinner = Spinner::new(quiet, format!("bases: k_M = {k_M}, k_N = {k_N}"));
    let options = EigsOptions::default();
    let (basis_M, _) = laplacian_basis(&source, k_M, MassKind::Lumped, &options).context("source basis")?;
    let k_target = k_N.max(args.fields + 1);
    let (basis_N, _) =
        laplacian_basis(&target, k_target, MassKind::Lumped, &options).context("target basis")?;
    let (A_M, A_N) = (mass(&source, MassKind::Lumped), mass(&target, MassKind::Lumped));
    let bM = ShapeBasis::from_basis(&basis_M, A_M.as_ref())?;
    let bN = ShapeBasis::from_basis(&basis_N, A_N.as_ref())?;
    let mesh = FlowMesh::new(&target).context("target mesh")?;
    let init = match args.init.as_str() {
        "identity" => {
            if source.n_vertices() != target.n_vertices() {
                bail!(
                    "--init identity needs meshes with the same vertex count ({} vs {})",
                    source.n_vertices(),
                    target.n_vertices()
                );
            }
            SurfaceMap::identity(&mesh)?
        }
        "symmetry" => {
            let Some(sym) = &args.sym else { bail!("--init symmetry needs --sym FILE") };
            let s = opsurf_mesh_io::corres::read_sym(sym)
                .with_context(|| format!("cannot read {}", sym.display()))?;
            if s.len() != source.n_vertices() {
                bail!(
                    "{} has {} entries but the source has {} vertices",
                    sym.display(),
                    s.len(),
                    source.n_vertices()
                );
            }
            SurfaceMap::from_vertices(&s, &mesh).with_context(|| format!("in {}", sym.display()))?
        }
        file => {
            let v = opsurf_mesh_io::corres::read_dense_map(file)
                .with_context(|| format!("cannot read {file}"))?;
            if v.len() != source.n_vertices() {
                bail!("{file} has {} entries but the source has {} vertices", v.len(), source.n_vertices());
            }
            SurfaceMap::from_vertices(&v, &mesh).with_context(|| format!("in {file}"))?
        }
    };
    if let Some(h) = spinner.handle() {
        h.set_message(format!("field basis: {} fields", 2 * args.fields));
    }
    let config = FieldBasisConfig { n_eigen: args.fields, ..FieldBasisConfig::default() };
    let fields = FieldBasis::new(&mesh, basis_N.Phi(), &basis_N.Lambda, k_N, &config)?;
    let flow = FlowConfig {
        max_iterations: args.iterations,
        alpha: args.alpha,
        model: if args.exp_steps > 0 {
            StepModel::Exponential { inner: args.exp_steps }
        } else {
            StepModel::Linear
        },
        flip_guard,
        ..FlowConfig::default()
    };
    let handle = spinner.handle();
    let mut count = 0;
    let (map, info) = optimize_flow_with_progress(
        &mesh,
        &fields,
        &bM,
        &bN,
        &C_star,
        &init,
        Some(source.faces()),
        &flow,
        &mut |it| {
            count += 1;
            if let Some(h) = &handle {
                h.set_message(format!(
                    "iteration {count}/{}: energy {:.6} → {:.6} (τ = {})",
                    args.iterations, it.energy_before, it.energy, it.tau
                ));
            }
        },
    )?;
    spinner.finish();
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut text = String::new();
    for p in map.points() {
        let _ = writeln!(text, "{} {:.17e} {:.17e} {:.17e}", p.face, p.bary[0], p.bary[1], p.bary[2]);
    }
    let path = args.out.join("map.txt");
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    let mut text = String::new();
    for v in map.vertex_rounding(&mesh) {
        let _ = writeln!(text, "{v}");
    }
    let path = args.out.join("map_vertices.txt");
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    let q = map_quality(source.positions(), source.faces(), &mesh, &map)?;
    let report = Report {
        source_vertices: source.n_vertices(),
        target_vertices: target.n_vertices(),
        k_M,
        k_N,
        n_fields: fields.len(),
        initial_energy: info.initial_energy,
        final_energy: info.final_energy,
        stop: format!("{:?}", info.stop),
        flip_guard: args.flip_guard.clone(),
        initial_flipped_faces: info.initial_flipped,
        flipped_faces: q.flipped_faces,
        continuity: q.continuity,
        iterations: info
            .iterations
            .iter()
            .map(|it| IterationRecord {
                energy_before: it.energy_before,
                energy: it.energy,
                tau: it.tau,
                accepted: it.accepted,
                field_norm: it.field_norm,
                crossings: it.advection.total_crossings,
                sinks: it.advection.n_sink,
                flipped: it.flipped,
                refused_by_guard: it.refused_by_guard,
                seconds: it.seconds,
            })
            .collect(),
    };
    let path = args.out.join("info.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    if !quiet {
        eprintln!(
            "energy {:.6} → {:.6} in {} iterations ({:?}); {} flipped faces; wrote {}",
            info.initial_energy,
            info.final_energy,
            info.iterations.len(),
            info.stop,
            q.flipped_faces,
            args.out.display()
        );
    }
    Ok(())
}
