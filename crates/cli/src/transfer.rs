//! `opsurf transfer SOURCE_REST SOURCE_POSE TARGET_REST --out pose.ply [--map FILE]`:
//! deformation transfer without pointwise correspondence (thesis 8.7.1, spec part 2 §4.6).
//!
//! The source motion `U = X' − X` is split into T steps; each step's operator
//! `D_M = Φ_Mᵀ Δ_{U/T}(X_{s+½}) Φ_M` is carried to the target by the functional map
//! `C = Φ_Nᵀ A_N Π_NM Φ_M` (`C D_M C⁺`), and the target step is recovered as a full field by
//! matrix-free CG at the current target geometry. The vertex map (`--map`, one 0-based source
//! vertex per target vertex, e.g. `lion2cat.txt`) is used only to build C; with `--expected`
//! the result is compared (Procrustes RMS / √area) with a ground-truth pose, and `--render`
//! writes a side-by-side PNG (source pose, transferred, expected).

use crate::progress::Spinner;
use anyhow::{Context, Result, bail};
use clap::Args;
use faer::Mat;
use opsurf_fem_operators::MassKind;
use opsurf_mesh_io::TriMesh;
use opsurf_reconstruct::deform::{
    Conjugation, TransferOptions, TruncatedOptions, recover_truncated, transfer,
};
use opsurf_shape_diff::Deformable;
use opsurf_shape_diff::deform::project;
use opsurf_spectral::{EigsOptions, laplacian_basis};
use std::path::PathBuf;

/// Arguments of `opsurf transfer`.
#[derive(Args, Debug)]
pub(crate) struct TransferArgs {
    /// The source shape at rest (M).
    source_rest: PathBuf,
    /// The source shape in the pose to transfer (same connectivity as SOURCE_REST).
    source_pose: PathBuf,
    /// The target shape at rest (N).
    target_rest: PathBuf,
    /// Where to write the transferred target pose (.ply, .obj, .off).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Target → source vertex map: one 0-based source vertex index per target vertex (text).
    /// Without it, source and target must have the same vertex count (identity map).
    #[arg(long, value_name = "FILE")]
    map: Option<PathBuf>,
    /// Basis size on the source and on the target.
    #[arg(long, default_value_t = 60)]
    k: usize,
    /// Number of time steps the source motion is split into.
    #[arg(long, default_value_t = 8)]
    steps: usize,
    /// Smoothness weight of the target recovery (relative).
    #[arg(long, default_value_t = 1e-4)]
    smooth: f64,
    /// CG iterations per step.
    #[arg(long, default_value_t = 300)]
    iterations: usize,
    /// Use `C D Cᵀ` instead of `C D C⁺`.
    #[arg(long)]
    transpose: bool,
    /// A ground-truth target pose to compare with (same connectivity as TARGET_REST).
    #[arg(long, value_name = "FILE")]
    expected: Option<PathBuf>,
    /// Write a side-by-side PNG: source pose, transferred, expected (if given).
    #[arg(long, value_name = "FILE.png")]
    render: Option<PathBuf>,
    /// Write the report as JSON.
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
}

fn read(path: &PathBuf) -> Result<TriMesh> {
    opsurf_mesh_io::read(path).with_context(|| format!("reading {}", path.display()))
}

fn read_map(path: &PathBuf, n_target: usize, n_source: usize) -> Result<Vec<usize>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut map = Vec::with_capacity(n_target);
    for (line, s) in text.lines().enumerate() {
        let s = s.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        let v: usize = s
            .parse()
            .with_context(|| format!("{}: line {}: not an index: {s:?}", path.display(), line + 1))?;
        if v >= n_source {
            bail!(
                "{}: line {}: source vertex {v} out of range (the source has {n_source})",
                path.display(),
                line + 1
            );
        }
        map.push(v);
    }
    if map.len() != n_target {
        bail!("{}: {} entries, the target has {n_target} vertices", path.display(), map.len());
    }
    Ok(map)
}

/// The transfer itself, shared with the verify checks: returns the target pose.
pub(crate) struct Transferred {
    /// The transferred target positions.
    pub(crate) positions: Vec<[f64; 3]>,
    /// Per-step relative residuals of the target recovery.
    pub(crate) residuals: Vec<f64>,
}

/// Runs the pipeline on meshes already read.
#[allow(clippy::too_many_arguments)]
pub(crate) fn transfer_meshes(
    source_rest: &TriMesh,
    source_pose: &TriMesh,
    target_rest: &TriMesh,
    map: &[usize],
    k: usize,
    steps: usize,
    smooth: f64,
    iterations: usize,
    conjugation: Conjugation,
    mut on_step: impl FnMut(usize, f64),
) -> Result<Transferred> {
    if source_pose.faces() != source_rest.faces() {
        bail!("the source pose does not have the connectivity of the source rest shape");
    }
    let options = EigsOptions::default();
    let (bM, _) = laplacian_basis(source_rest, k, MassKind::Galerkin, &options).context("source basis")?;
    let (bN, _) = laplacian_basis(target_rest, k, MassKind::Galerkin, &options).context("target basis")?;
    let A_N = opsurf_fem_operators::mass(target_rest, MassKind::Galerkin);
    let APhi = A_N.as_ref() * bN.Phi();
    let (PhiM, PhiN) = (bM.Phi(), bN.Phi());
    let n_N = target_rest.n_vertices();
    let C = Mat::from_fn(k, k, |a, b| (0..n_N).map(|i| APhi[(i, a)] * PhiM[(map[i], b)]).sum::<f64>());
    let X = source_rest.positions();
    let Xp = source_pose.positions();
    let T = steps as f64;
    let U_step: Vec<[f64; 3]> = X.iter().zip(Xp).map(|(a, b)| [0, 1, 2].map(|d| (b[d] - a[d]) / T)).collect();
    let faces_M = source_rest.faces().to_vec();
    let faces_N = target_rest.faces().to_vec();
    let mut residuals = Vec::new();
    let (Y, _) = transfer::<anyhow::Error, _, _, _>(
        target_rest.positions(),
        C.as_ref(),
        |s| {
            let t = (s as f64 + 0.5) / T;
            let mid: Vec<[f64; 3]> =
                X.iter().zip(Xp).map(|(a, b)| [0, 1, 2].map(|d| a[d] + t * (b[d] - a[d]))).collect();
            let shape = Deformable::new(mid, faces_M.clone()).context("source step geometry")?;
            Ok(project(&shape.infinitesimal(&U_step)?, PhiM)?)
        },
        |Y, D_N| {
            let shape = Deformable::new(Y.to_vec(), faces_N.clone()).context("target step geometry")?;
            let W = shape.stiffness();
            let (U, info) = recover_truncated(
                shape.linear_map().as_ref(),
                W.symbolic(),
                PhiN,
                D_N,
                Some(W.as_ref()),
                &TruncatedOptions { mu_smooth: smooth, max_iterations: iterations, tol: 1e-10 },
            )?;
            Ok((U, info.relative_residual))
        },
        |s, step| {
            residuals.push(step.relative_residual);
            on_step(s, step.relative_residual);
        },
        &TransferOptions { steps, conjugation },
    )?;
    Ok(Transferred { positions: Y, residuals })
}

/// Procrustes RMS of `a` against `b`, divided by √area(b).
pub(crate) fn normalised_rms(a: &[[f64; 3]], b: &TriMesh) -> Result<f64> {
    let al = opsurf_reconstruct::procrustes(a, b.positions())?;
    let area: f64 = opsurf_fem_operators::face_areas(b).iter().sum();
    Ok(al.rms / area.sqrt())
}

/// Side-by-side render: source pose, transferred, expected.
pub(crate) fn render_side_by_side(
    path: &PathBuf,
    source_pose: &TriMesh,
    result: &TriMesh,
    expected: Option<&TriMesh>,
) -> Result<()> {
    use opsurf_viz::{Coloring, Image, RenderOptions, Rgb, Scene};
    let options = RenderOptions { width: 420, height: 420, ..RenderOptions::default() };
    let grey = Coloring::Uniform(Rgb([190, 190, 200]));
    let mut images = vec![
        Scene::new(source_pose, grey).render(&options)?.with_title("source pose", 2, Rgb::WHITE)?,
        Scene::new(result, Coloring::Uniform(Rgb([200, 170, 130]))).render(&options)?.with_title(
            "transferred",
            2,
            Rgb::WHITE,
        )?,
    ];
    if let Some(e) = expected {
        images.push(Scene::new(e, grey).render(&options)?.with_title("expected", 2, Rgb::WHITE)?);
    }
    Image::hstack(&images, 8, Rgb::WHITE)?.save_png(path)?;
    Ok(())
}

/// Runs `opsurf transfer`.
pub(crate) fn run(args: &TransferArgs, quiet: bool) -> Result<()> {
    let (m, mp, n) = (read(&args.source_rest)?, read(&args.source_pose)?, read(&args.target_rest)?);
    let map = match &args.map {
        Some(p) => read_map(p, n.n_vertices(), m.n_vertices())?,
        None if m.n_vertices() == n.n_vertices() => (0..n.n_vertices()).collect(),
        None => bail!(
            "source ({}) and target ({}) have different vertex counts: pass --map",
            m.n_vertices(),
            n.n_vertices()
        ),
    };
    if args.k == 0 || args.k > m.n_vertices().min(n.n_vertices()) {
        bail!("--k {} must be between 1 and the smaller vertex count", args.k);
    }
    let spinner = Spinner::new(quiet, format!("transfer: bases (k = {})", args.k));
    let started = std::time::Instant::now();
    let conj = if args.transpose { Conjugation::Transpose } else { Conjugation::PseudoInverse };
    let steps = args.steps;
    let out =
        transfer_meshes(&m, &mp, &n, &map, args.k, steps, args.smooth, args.iterations, conj, |s, r| {
            if let Some(h) = spinner.handle() {
                h.set_message(format!("transfer: step {}/{steps}, residual {r:.3e}", s + 1));
            }
        })?;
    spinner.finish();
    let result = n.with_positions(out.positions.clone())?;
    opsurf_mesh_io::write(&args.out, &result).with_context(|| format!("writing {}", args.out.display()))?;
    let expected = args.expected.as_ref().map(read).transpose()?;
    let mut report = serde_json::json!({
        "source_vertices": m.n_vertices(),
        "target_vertices": n.n_vertices(),
        "k": args.k,
        "steps": steps,
        "step_residuals": out.residuals,
        "seconds": started.elapsed().as_secs_f64(),
        "out": args.out.display().to_string(),
    });
    if let Some(e) = &expected {
        if e.n_vertices() != n.n_vertices() {
            bail!("--expected has {} vertices, the target {}", e.n_vertices(), n.n_vertices());
        }
        report["rms_over_sqrt_area"] = normalised_rms(&out.positions, e)?.into();
        report["rest_rms_over_sqrt_area"] = normalised_rms(n.positions(), e)?.into();
    }
    if let Some(p) = &args.render {
        render_side_by_side(p, &mp, &result, expected.as_ref())?;
    }
    let text = serde_json::to_string_pretty(&report)?;
    if let Some(p) = &args.report {
        std::fs::write(p, &text).with_context(|| format!("writing {}", p.display()))?;
    }
    #[allow(clippy::print_stdout)]
    {
        println!("{text}");
    }
    Ok(())
}
