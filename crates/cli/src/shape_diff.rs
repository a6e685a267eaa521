//! `opsurf shape-diff BASE SHAPE... --k 100 --out DIR`: shape difference operators of every
//! shape relative to the base (fixed connectivity: vertex i of every shape is vertex i of the
//! base), and the PCA shape space of the collection.
//!
//! Written to DIR, for each shape `<stem>` (the file name without extension):
//! * `<stem>.area.npy` — `V = Φᵀ A_N Φ` (k × k, float64, row-major);
//! * `<stem>.conformal.npy` — Rustamov's `D_C = Λ⁺ Φᵀ W_N Φ`;
//! * `<stem>.conformal_l2.npy` — the L²-referenced `R = Φᵀ W_N Φ`;
//! * `<stem>.area_offset.npy`, `<stem>.conformal_l2_offset.npy` — the extrinsic `V^E`, `R^E`
//!   (unless `--no-offset`);
//!
//! and `basis.npy` (Φ, n × k), `basis.evals.npy` (Λ), `shape_space.csv`
//! (`shape,pc1,pc2[,pc1_extrinsic,pc2_extrinsic]`), `shape_space.npy` (N × 2, intrinsic),
//! `shape_space.png` / `.svg` (scatter plot of the intrinsic and, with offsets, extrinsic
//! coordinates). The mass is the Galerkin (FEM) mass. A JSON summary goes to stdout with
//! `--json`.

use crate::progress::Spinner;
use anyhow::{Context, Result, bail};
use clap::Args;
use faer::Mat;
use opsurf_mesh_io::npy::{NpyArray, write_npy};
use opsurf_shape_diff::OffsetRule;
use opsurf_shape_diff::collection::{CollectionOptions, Stage, analyse};
use opsurf_viz::{Plot, Series};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Arguments of `opsurf shape-diff`.
#[derive(Args, Debug)]
pub(crate) struct ShapeDiffArgs {
    /// The base shape M (.off, .obj, .ply, .gltf, .glb).
    base: PathBuf,
    /// The shapes N_i, with the base's connectivity.
    #[arg(required = true)]
    shapes: Vec<PathBuf>,
    /// Number of basis functions on the base.
    #[arg(short, long, default_value_t = 100)]
    k: usize,
    /// Offset distance in mean edge lengths of the base (t = τ · mean edge length).
    #[arg(long, default_value_t = 0.2)]
    tau: f64,
    /// Intrinsic operators only (no offset surfaces).
    #[arg(long)]
    no_offset: bool,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Summary {
    base: String,
    n_vertices: usize,
    k: usize,
    shapes: Vec<String>,
    offset_t: Option<f64>,
    offset_halvings: Option<u32>,
    pca_intrinsic: Vec<[f64; 2]>,
    explained_intrinsic: Vec<f64>,
    pca_extrinsic: Option<Vec<[f64; 2]>>,
    explained_extrinsic: Option<Vec<f64>>,
    out: String,
    seconds: f64,
}

fn write_matrix(path: &Path, M: &Mat<f64>) -> Result<()> {
    let (r, c) = M.shape();
    let mut data = Vec::with_capacity(r * c);
    for i in 0..r {
        data.extend((0..c).map(|j| M[(i, j)]));
    }
    write_npy(path, &NpyArray::matrix(r, c, data)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Short labels of the shapes for the plot (the last `-`/`_` part of each file stem).
fn short_labels(paths: &[PathBuf]) -> Vec<String> {
    paths
        .iter()
        .map(|p| {
            let s = stem(p);
            s.rsplit(['-', '_']).next().unwrap_or(&s).to_owned()
        })
        .collect()
}

/// `shape_space.png` and `shape_space.svg`: the intrinsic (and extrinsic) PCA coordinates.
fn plot(dir: &Path, labels: &[String], intr: &[[f64; 2]], extr: Option<&[[f64; 2]]>, k: usize) -> Result<()> {
    let mut series = vec![Series::scatter("intrinsic (V, D_C)", intr.to_vec()).with_labels(labels.to_vec())];
    if let Some(e) = extr {
        series.push(Series::scatter("intrinsic + offset (V, D_C, offset V, R)", e.to_vec()));
    }
    let plot = Plot {
        title: format!("shape space (k = {k})"),
        x_label: "PC 1".to_owned(),
        y_label: "PC 2".to_owned(),
        series,
        ..Plot::default()
    };
    plot.save(dir.join("shape_space.png"), 800, 600).context("cannot write shape_space.png")?;
    plot.save(dir.join("shape_space.svg"), 800, 600).context("cannot write shape_space.svg")?;
    Ok(())
}

fn stem(path: &Path) -> String {
    path.file_stem().and_then(|s| s.to_str()).unwrap_or("shape").to_owned()
}

/// Runs the analysis, writes the files, prints the summary.
#[allow(clippy::print_stdout)]
pub(crate) fn run(args: &ShapeDiffArgs, quiet: bool) -> Result<()> {
    let start = std::time::Instant::now();
    let base =
        opsurf_mesh_io::read(&args.base).with_context(|| format!("cannot read {}", args.base.display()))?;
    let mut shapes = Vec::with_capacity(args.shapes.len());
    let mut names: Vec<String> = Vec::with_capacity(args.shapes.len());
    for p in &args.shapes {
        shapes.push(opsurf_mesh_io::read(p).with_context(|| format!("cannot read {}", p.display()))?);
        let mut name = stem(p);
        if names.contains(&name) {
            name = format!("{name}_{}", names.len());
        }
        names.push(name);
    }
    if !(args.tau.is_finite() && args.tau > 0.0) {
        bail!("--tau must be positive, got {}", args.tau);
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let options = CollectionOptions {
        k: args.k,
        offset: (!args.no_offset).then_some(OffsetRule { tau: args.tau, ..OffsetRule::default() }),
        dims: 2.min(shapes.len()),
        ..CollectionOptions::default()
    };
    let spinner =
        Spinner::new(quiet, format!("shape differences: n = {}, k = {}", base.n_vertices(), args.k));
    let bar = spinner.handle();
    let report = move |s: Stage| {
        if let Some(bar) = &bar {
            bar.set_message(match s {
                Stage::Basis => "eigenbasis of the base (Galerkin mass)".to_owned(),
                Stage::Shape { done, count } => format!("operators: {done}/{count} shapes"),
                _ => "shape space".to_owned(),
            });
        }
    };
    let result = analyse(&base, &shapes, &options, &report);
    spinner.finish();
    let analysis = result.context("shape differences failed")?;
    write_matrix(&args.out.join("basis.npy"), &analysis.basis.Phi)?;
    write_npy(args.out.join("basis.evals.npy"), &NpyArray::vector(analysis.basis.Lambda.clone()))
        .context("cannot write basis.evals.npy")?;
    for (name, ops) in names.iter().zip(&analysis.operators) {
        write_matrix(&args.out.join(format!("{name}.area.npy")), &ops.area)?;
        write_matrix(&args.out.join(format!("{name}.conformal.npy")), &ops.conformal)?;
        write_matrix(&args.out.join(format!("{name}.conformal_l2.npy")), &ops.conformal_l2)?;
        if let (Some(a), Some(r)) = (&ops.area_offset, &ops.conformal_l2_offset) {
            write_matrix(&args.out.join(format!("{name}.area_offset.npy")), a)?;
            write_matrix(&args.out.join(format!("{name}.conformal_l2_offset.npy")), r)?;
        }
    }
    let xy = |p: &opsurf_shape_diff::shape_space::Pca| -> Vec<[f64; 2]> {
        (0..p.coords.nrows())
            .map(|i| [p.coords[(i, 0)], if p.coords.ncols() > 1 { p.coords[(i, 1)] } else { 0.0 }])
            .collect()
    };
    let intr = xy(&analysis.pca_intrinsic);
    let extr = analysis.pca_extrinsic.as_ref().map(xy);
    let mut csv = String::from(if extr.is_some() {
        "shape,pc1,pc2,pc1_extrinsic,pc2_extrinsic\n"
    } else {
        "shape,pc1,pc2\n"
    });
    for (i, name) in names.iter().enumerate() {
        csv.push_str(&format!("{name},{:.17e},{:.17e}", intr[i][0], intr[i][1]));
        if let Some(e) = &extr {
            csv.push_str(&format!(",{:.17e},{:.17e}", e[i][0], e[i][1]));
        }
        csv.push('\n');
    }
    std::fs::write(args.out.join("shape_space.csv"), csv).context("cannot write shape_space.csv")?;
    write_matrix(&args.out.join("shape_space.npy"), &Mat::from_fn(intr.len(), 2, |i, j| intr[i][j]))?;
    plot(&args.out, &short_labels(&args.shapes), &intr, extr.as_deref(), args.k)?;
    let summary = Summary {
        base: args.base.display().to_string(),
        n_vertices: base.n_vertices(),
        k: args.k,
        shapes: names,
        offset_t: analysis.offset.as_ref().map(|o| o.t),
        offset_halvings: analysis.offset.as_ref().map(|o| o.halvings),
        pca_intrinsic: intr,
        explained_intrinsic: analysis.pca_intrinsic.explained_ratio.clone(),
        pca_extrinsic: extr,
        explained_extrinsic: analysis.pca_extrinsic.as_ref().map(|p| p.explained_ratio.clone()),
        out: args.out.display().to_string(),
        seconds: start.elapsed().as_secs_f64(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!("base          {} (n = {}, k = {}, Galerkin mass)", summary.base, summary.n_vertices, summary.k);
    if let (Some(t), Some(h)) = (summary.offset_t, summary.offset_halvings) {
        println!("offset        t = {t:.6e} ({h} halvings)");
    }
    println!("explained     intrinsic {:?}", summary.explained_intrinsic);
    if let Some(e) = &summary.explained_extrinsic {
        println!("              extrinsic {e:?}");
    }
    for (i, name) in summary.shapes.iter().enumerate() {
        let p = summary.pca_intrinsic[i];
        print!("{name:<24} pc = ({:+.4e}, {:+.4e})", p[0], p[1]);
        if let Some(e) = &summary.pca_extrinsic {
            print!("  extrinsic pc = ({:+.4e}, {:+.4e})", e[i][0], e[i][1]);
        }
        println!();
    }
    println!("written       operators, basis and shape space to {} ({:.2} s)", summary.out, summary.seconds);
    Ok(())
}
