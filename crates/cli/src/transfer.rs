//! `opsurf transfer SOURCE_REST SOURCE_POSE TARGET_REST --out pose.ply [--map FILE]`:
//! deformation transfer without pointwise correspondence (thesis 8.7.1, spec part 2 §4.6).
//!
//! The source pose is rigidly aligned onto the source rest shape, and the operator of the
//! motion `U = X' − X` at the rest geometry, `D_M = Φ_Mᵀ Δ_U(X) Φ_M`, is carried to the target
//! by the functional map C (by default through its orthogonal polar factor Q, `Q D_M Qᵀ`,
//! which is stable under perturbations of C; `--conjugation pseudo-inverse` gives `C D_M C⁺`),
//! and the target motion is recovered on the target rest shape (`--steps T` splits U into T
//! steps instead, with the operators at each step's midpoint geometry and each target step
//! recovered at the current target geometry) in the first q eigenfunctions per coordinate
//! (default; `--recovery field` recovers the full field by matrix-free CG instead). C is either computed by the opsurf functional-map pipeline between
//! the rest shapes (`opsurf match --preset non-isometric` by default, `--preset`; the default when the vertex
//! counts differ, or with `--fmap`), or induced by a vertex map (`--map`, one 0-based source vertex per target vertex,
//! e.g. `lion2cat.txt`: `C = Φ_Nᵀ A_N Π_NM Φ_M`), which is used only to build C; with `--expected`
//! the result is compared (Procrustes RMS / √area) with a ground-truth pose, and `--render`
//! writes a side-by-side PNG (source pose, transferred, expected).

use crate::match_cmd::Preset;
use crate::progress::Spinner;
use anyhow::{Context, Result, bail};
use clap::Args;
use faer::Mat;
use opsurf_fem_operators::MassKind;
use opsurf_fmap::{NoProgress, PipelineConfig, match_shapes};
use opsurf_mesh_io::TriMesh;
use opsurf_reconstruct::deform::{
    Conjugation, Integration, PoseTransfer, PoseTransferOptions, ReducedOptions, TargetRecovery,
    TransferStep, TruncatedOptions, transfer_pose,
};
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
    /// Target → source vertex map: one 0-based source vertex index per target vertex (text),
    /// used only to build the functional map. Without it: the identity when the vertex counts
    /// agree (unless --fmap), else the opsurf functional-map pipeline between the rest shapes.
    #[arg(long, value_name = "FILE")]
    map: Option<PathBuf>,
    /// Compute the functional map with the opsurf pipeline even when the vertex counts agree.
    #[arg(long, conflicts_with = "map")]
    fmap: bool,
    /// The pipeline settings of that map (as `opsurf match --preset`). Default
    /// `non-isometric`: transfer is usually between different shapes, and on the Sumner
    /// cat → lion pair its map has half the geodesic error of the isometric settings' (0.188
    /// against 0.383).
    #[arg(long, value_enum, default_value_t = Preset::NonIsometric)]
    preset: Preset,
    /// Basis size on the source and on the target (the operators are k × k).
    #[arg(long, default_value_t = 100)]
    k: usize,
    /// Split the source motion into this many steps (operators at each step's midpoint
    /// geometry, forward Euler); without it, one linear transfer of the whole displacement at
    /// the rest geometries (the default, more accurate on real poses).
    #[arg(long)]
    steps: Option<usize>,
    /// How the target steps are recovered: `reduced` (U in q eigenfunctions per coordinate) or
    /// `field` (the full field by CG).
    #[arg(long, value_enum, default_value_t = RecoveryArg::Reduced)]
    recovery: RecoveryArg,
    /// Field basis size q of the reduced recovery (at most --k; default min(60, k)).
    #[arg(long)]
    q: Option<usize>,
    /// Tikhonov weight μ_1 of the reduced recovery (relative to the Gram scale).
    #[arg(long, default_value_t = 1e-2)]
    reg: f64,
    /// Smoothness weight of the target recovery (relative; for `field` 1e-4 is a usual value).
    #[arg(long, default_value_t = 0.0)]
    smooth: f64,
    /// CG iterations per step (`--recovery field`).
    #[arg(long, default_value_t = 300)]
    iterations: usize,
    /// How operators are carried by C: `polar` (`Q D Qᵀ`, Q the orthogonal polar factor of C),
    /// `pseudo-inverse` (`C D C⁺`) or `transpose` (`C D Cᵀ`).
    #[arg(long, value_enum, default_value_t = ConjugationArg::Polar)]
    conjugation: ConjugationArg,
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

/// `--recovery`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RecoveryArg {
    /// U = Ψ_q α per coordinate (Gram solve).
    Reduced,
    /// The full 3n field (matrix-free CG).
    Field,
}

/// `--conjugation`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ConjugationArg {
    /// `Q D Qᵀ` with the orthogonal polar factor Q of C.
    Polar,
    /// `C D C⁺`.
    PseudoInverse,
    /// `C D Cᵀ`.
    Transpose,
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

/// Where the functional map C_MN of a transfer comes from.
pub(crate) enum MapSource<'a> {
    /// Induced by a target → source vertex map: `C = Φ_Nᵀ A_N Π_NM Φ_M` (Galerkin bases).
    Vertices(&'a [usize]),
    /// Computed by the opsurf functional-map pipeline (`opsurf match` with this preset: WKS,
    /// fit, ZoomOut to `k_basis`) between the rest shapes; no pointwise input.
    Pipeline(Preset),
}

/// The bases and the functional map a transfer runs on.
pub(crate) struct MapAndBases {
    /// Φ_M (n_M × k).
    pub(crate) Phi_M: Mat<f64>,
    /// Φ_N (n_N × k).
    pub(crate) Phi_N: Mat<f64>,
    /// C_MN (k × k).
    pub(crate) C: Mat<f64>,
    /// What was used, for the report.
    pub(crate) description: String,
}

/// Builds the bases and C for `k` functions.
pub(crate) fn map_and_bases(
    source_rest: &TriMesh,
    target_rest: &TriMesh,
    source: &MapSource<'_>,
    k: usize,
) -> Result<MapAndBases> {
    match source {
        MapSource::Vertices(map) => {
            let options = EigsOptions::default();
            let (bM, _) =
                laplacian_basis(source_rest, k, MassKind::Galerkin, &options).context("source basis")?;
            let (bN, _) =
                laplacian_basis(target_rest, k, MassKind::Galerkin, &options).context("target basis")?;
            let A_N = opsurf_fem_operators::mass(target_rest, MassKind::Galerkin);
            let APhi = A_N.as_ref() * bN.Phi();
            let PhiM = bM.Phi();
            let n_N = target_rest.n_vertices();
            let C =
                Mat::from_fn(k, k, |a, b| (0..n_N).map(|i| APhi[(i, a)] * PhiM[(map[i], b)]).sum::<f64>());
            Ok(MapAndBases {
                Phi_M: PhiM.to_owned(),
                Phi_N: bN.Phi().to_owned(),
                C,
                description: "induced by the vertex map".into(),
            })
        }
        MapSource::Pipeline(preset) => {
            let config = PipelineConfig {
                k_basis: k.max(100).min(source_rest.n_vertices().min(target_rest.n_vertices()) - 1),
                ..preset.config()
            };
            let res = match_shapes(source_rest, target_rest, &config, &mut NoProgress)
                .context("functional map between the rest shapes")?;
            let C = res.C_12.C_12();
            if C.nrows() < k || C.ncols() < k {
                bail!("the functional map has {} × {} entries, fewer than --k {k}", C.nrows(), C.ncols());
            }
            Ok(MapAndBases {
                Phi_M: res.basis1.Phi().subcols(0, k).to_owned(),
                Phi_N: res.basis2.Phi().subcols(0, k).to_owned(),
                C: C.submatrix(0, 0, k, k).to_owned(),
                description: format!("opsurf fmap pipeline ({preset:?} preset, ZoomOut to {})", C.nrows()),
            })
        }
    }
}

/// Runs the pipeline on meshes already read: returns the transferred target positions and the
/// per-step reports.
pub(crate) fn transfer_meshes(
    source_rest: &TriMesh,
    source_pose: &TriMesh,
    target_rest: &TriMesh,
    bases: &MapAndBases,
    options: &PoseTransferOptions,
    on_step: impl FnMut(usize, &TransferStep),
) -> Result<PoseTransfer> {
    if source_pose.faces() != source_rest.faces() {
        bail!("the source pose does not have the connectivity of the source rest shape");
    }
    Ok(transfer_pose(
        source_rest,
        source_pose,
        target_rest,
        bases.Phi_M.as_ref(),
        bases.Phi_N.as_ref(),
        bases.C.as_ref(),
        options,
        on_step,
    )?)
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
    use opsurf_viz::{Camera, Coloring, Image, RenderOptions, Rgb, Scene};
    let options = RenderOptions {
        width: 420,
        height: 420,
        camera: Camera { azimuth_deg: 60.0, ..Camera::default() },
        ..RenderOptions::default()
    };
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
    if mp.faces() != m.faces() {
        bail!(
            "{} does not have the connectivity of {} (same faces needed)",
            args.source_pose.display(),
            args.source_rest.display()
        );
    }
    let vertex_map = match &args.map {
        Some(p) => Some(read_map(p, n.n_vertices(), m.n_vertices())?),
        None if m.n_vertices() == n.n_vertices() && !args.fmap => Some((0..n.n_vertices()).collect()),
        None => None,
    };
    if args.k < 2 || args.k >= m.n_vertices().min(n.n_vertices()) {
        bail!("--k {} must be at least 2 and below the smaller vertex count", args.k);
    }
    if args.steps == Some(0) {
        bail!("--steps must be at least 1");
    }
    if !(args.smooth.is_finite() && args.smooth >= 0.0) {
        bail!("--smooth {} must be finite and non-negative", args.smooth);
    }
    if !(args.reg.is_finite() && args.reg >= 0.0) {
        bail!("--reg {} must be finite and non-negative", args.reg);
    }
    let q = args.q.unwrap_or(args.k.min(60));
    if args.recovery == RecoveryArg::Reduced && (q == 0 || q > args.k) {
        bail!("--q {q} must be between 1 and --k {}", args.k);
    }
    let expected = args.expected.as_ref().map(read).transpose()?;
    if let Some(e) = &expected
        && e.n_vertices() != n.n_vertices()
    {
        bail!("--expected has {} vertices, the target {}", e.n_vertices(), n.n_vertices());
    }
    let started = std::time::Instant::now();
    let source = match &vertex_map {
        Some(v) => MapSource::Vertices(v),
        None => MapSource::Pipeline(args.preset),
    };
    let spinner = Spinner::new(
        quiet,
        match source {
            MapSource::Vertices(_) => format!("transfer: bases (k = {})", args.k),
            MapSource::Pipeline(_) => format!("transfer: functional map (opsurf match, k = {})", args.k),
        },
    );
    let bases = map_and_bases(&m, &n, &source, args.k)?;
    let map_seconds = started.elapsed().as_secs_f64();
    let steps = args.steps.unwrap_or(1);
    let options = PoseTransferOptions {
        integration: match args.steps {
            None => Integration::Linear,
            Some(steps) => Integration::Stepped { steps },
        },
        conjugation: match args.conjugation {
            ConjugationArg::Polar => Conjugation::Polar,
            ConjugationArg::PseudoInverse => Conjugation::PseudoInverse,
            ConjugationArg::Transpose => Conjugation::Transpose,
        },
        recovery: match args.recovery {
            RecoveryArg::Reduced => TargetRecovery::Reduced {
                q,
                options: ReducedOptions { mu_l2: args.reg, mu_smooth: args.smooth, rank_tol: 1e-10 },
            },
            RecoveryArg::Field => TargetRecovery::Field(TruncatedOptions {
                mu_smooth: args.smooth,
                max_iterations: args.iterations,
                tol: 1e-10,
            }),
        },
    };
    let out = transfer_meshes(&m, &mp, &n, &bases, &options, |s, step| {
        if let Some(h) = spinner.handle() {
            h.set_message(format!(
                "transfer: step {}/{steps}, residual {:.3e}",
                s + 1,
                step.relative_residual
            ));
        }
    })?;
    spinner.finish();
    let result = n.with_positions(out.positions.clone())?;
    opsurf_mesh_io::write(&args.out, &result).with_context(|| format!("writing {}", args.out.display()))?;
    let residuals: Vec<f64> = out.steps.iter().map(|s| s.relative_residual).collect();
    let mut report = serde_json::json!({
        "source_vertices": m.n_vertices(),
        "target_vertices": n.n_vertices(),
        "map": bases.description,
        "k": args.k,
        "steps": steps,
        "integration": format!("{:?}", options.integration),
        "conjugation": format!("{:?}", options.conjugation),
        "recovery": format!("{:?}", options.recovery),
        "map_sigma_max": out.map.sigma_max,
        "map_sigma_min": out.map.sigma_min,
        "step_residuals": residuals,
        "step_rms": out.steps.iter().map(|s| s.step_rms).collect::<Vec<_>>(),
        "map_seconds": map_seconds,
        "seconds": started.elapsed().as_secs_f64(),
        "out": args.out.display().to_string(),
    });
    if let Some(e) = &expected {
        report["rms_over_sqrt_area"] = normalised_rms(&out.positions, e)?.into();
        report["rest_rms_over_sqrt_area"] = normalised_rms(n.positions(), e)?.into();
    }
    if let Some(p) = &args.render {
        render_side_by_side(p, &mp, &result, expected.as_ref())?;
        report["render"] = p.display().to_string().into();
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
