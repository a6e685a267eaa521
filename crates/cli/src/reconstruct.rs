//! `opsurf reconstruct BASE --operators DIR --out shape.ply`: the embedding of a shape from its
//! truncated shape differences relative to BASE (thesis ch. 7, spec §3.10), as written by
//! `opsurf shape-diff BASE SHAPE... --out DIR`.
//!
//! Read from DIR (fixed connectivity with BASE):
//! * `basis.npy` — Φ (n × k), the base's A_M-orthonormal Galerkin eigenbasis;
//! * `<stem>.area.npy` — `V = Φᵀ A_N Φ` (k × k);
//! * `<stem>.conformal_l2.npy` — `R = Φᵀ W_N Φ` (or `<stem>.conformal.npy`, Rustamov's
//!   `D_C = Λ⁺ Φᵀ W_N Φ`, converted with `basis.evals.npy` by `R = Λ D_C`);
//! * optionally `<stem>.area_offset.npy`, `<stem>.conformal_l2_offset.npy` — the extrinsic
//!   `V^E = G_t⁻¹ Φᵀ A_{N_t} Φ`, `R^E = G_t⁻¹ Φᵀ W_{N_t} Φ` with `G_t = Φᵀ A_{M_t} Φ` (the base
//!   basis is not A_{M_t}-orthonormal); the targets matched are `G_t V^E`, `G_t R^E`. The offset
//!   distance is `--offset-t` (the `offset_t` of `opsurf shape-diff --json`), by default
//!   `τ · mean edge length` of BASE with `--tau` (default 0.2, shape-diff's rule before any
//!   halving).
//!
//! `--shape STEM` picks the shape when DIR holds several. The reconstruction starts from BASE,
//! multi-resolution in k (`--levels`, default k/4, k/2, k). Progress goes to stderr; the
//! residual report (per level: k, iterations, relative operator residuals) to stdout, as text or
//! JSON (`--json`).

use crate::progress::Spinner;
use anyhow::{Context, Result, bail};
use clap::Args;
use faer::Mat;
use opsurf_mesh_io::npy::read_npy;
use opsurf_reconstruct::{
    GlobalOptions, LmOptions, OperatorTerm, TermKind, Topology, offset_positions, reconstruct,
    truncated_operators,
};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `opsurf reconstruct`.
#[derive(Args, Debug)]
pub(crate) struct ReconstructArgs {
    /// The base mesh (the shape the operators are relative to).
    base: PathBuf,
    /// Directory written by `opsurf shape-diff`.
    #[arg(long)]
    operators: PathBuf,
    /// The shape to reconstruct (file stem in DIR); needed when DIR holds several.
    #[arg(long)]
    shape: Option<String>,
    /// Output mesh (format from the extension: .ply, .obj, .off, ...).
    #[arg(long)]
    out: PathBuf,
    /// k schedule, comma separated (each at most the operators' k).
    #[arg(long, value_delimiter = ',')]
    levels: Vec<usize>,
    /// Levenberg–Marquardt iterations per level.
    #[arg(long, default_value_t = 15)]
    iterations: usize,
    /// Offset distance t of the extrinsic operators (default: τ · mean edge length of BASE).
    #[arg(long)]
    offset_t: Option<f64>,
    /// τ of the default offset distance.
    #[arg(long, default_value_t = 0.2)]
    tau: f64,
    /// Ignore the offset operators even when present.
    #[arg(long)]
    intrinsic_only: bool,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Level {
    k: usize,
    iterations: usize,
    cg_iterations: usize,
    initial_cost: f64,
    final_cost: f64,
    term_residuals: Vec<(String, f64)>,
}

#[derive(Serialize)]
struct Report {
    base: String,
    shape: String,
    n_vertices: usize,
    k: usize,
    offset_t: Option<f64>,
    levels: Vec<Level>,
    out: String,
    seconds: f64,
}

fn read_matrix(path: &Path) -> Result<Mat<f64>> {
    let a = read_npy(path).with_context(|| format!("cannot read {}", path.display()))?;
    if a.shape.len() != 2 {
        bail!("{}: expected a 2-d array, got shape {:?}", path.display(), a.shape);
    }
    let (r, c) = (a.n_rows(), a.n_cols());
    Ok(Mat::from_fn(r, c, |i, j| a.data[i * c + j]))
}

/// The shape stem: given, or the only `<stem>.area.npy` in DIR.
fn pick_shape(dir: &Path, given: Option<&str>) -> Result<String> {
    if let Some(s) = given {
        return Ok(s.to_owned());
    }
    let mut stems: Vec<String> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read {}", dir.display()))?
        .flatten()
        .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_suffix(".area.npy")).map(str::to_owned))
        .collect();
    stems.sort();
    match stems.len() {
        1 => Ok(stems.remove(0)),
        0 => bail!("no <shape>.area.npy in {}", dir.display()),
        _ => bail!("{} holds several shapes ({}): choose one with --shape", dir.display(), stems.join(", ")),
    }
}

/// Reconstructs the shape from its operators, writes it and prints the report.
#[allow(clippy::print_stdout)]
pub(crate) fn run(args: &ReconstructArgs, quiet: bool) -> Result<()> {
    let start = Instant::now();
    let base =
        opsurf_mesh_io::read(&args.base).with_context(|| format!("cannot read {}", args.base.display()))?;
    let topo = Topology::new(base.n_vertices(), base.faces()).context("base mesh topology")?;
    let dir = &args.operators;
    let stem = pick_shape(dir, args.shape.as_deref())?;
    let Phi = read_matrix(&dir.join("basis.npy"))?;
    if Phi.nrows() != base.n_vertices() {
        bail!("basis.npy has {} rows but the base has {} vertices", Phi.nrows(), base.n_vertices());
    }
    let k = Phi.ncols();
    let check = |M: &Mat<f64>, name: &str| -> Result<()> {
        if M.nrows() != k || M.ncols() != k {
            bail!("{name}: expected {k} × {k} (the basis size), got {} × {}", M.nrows(), M.ncols());
        }
        Ok(())
    };
    let V = read_matrix(&dir.join(format!("{stem}.area.npy")))?;
    check(&V, "area operator")?;
    let l2 = dir.join(format!("{stem}.conformal_l2.npy"));
    let R = if l2.exists() {
        read_matrix(&l2)?
    } else {
        let D_C = read_matrix(&dir.join(format!("{stem}.conformal.npy")))?;
        let ev = read_npy(dir.join("basis.evals.npy")).context("cannot read basis.evals.npy")?;
        opsurf_reconstruct::rustamov_to_l2(D_C.as_ref(), &ev.data)?
    };
    check(&R, "conformal operator")?;
    let (va, ra) =
        (dir.join(format!("{stem}.area_offset.npy")), dir.join(format!("{stem}.conformal_l2_offset.npy")));
    let use_offset = !args.intrinsic_only && va.exists() && ra.exists();
    let t = match args.offset_t {
        Some(t) => t,
        None => {
            let p = base.positions();
            let (mut sum, mut count) = (0.0, 0usize);
            for f in base.faces() {
                for c in 0..3 {
                    let (a, b) = (p[f[c] as usize], p[f[(c + 1) % 3] as usize]);
                    sum += ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
                    count += 1;
                }
            }
            args.tau * sum / count.max(1) as f64
        }
    };
    if use_offset && !(t.is_finite() && t != 0.0) {
        bail!("offset distance must be finite and non-zero, got {t}");
    }
    let mut targets: Vec<(TermKind, f64, Mat<f64>, &str)> =
        vec![(TermKind::Area, 0.0, V, "area"), (TermKind::Conformal, 0.0, R, "conformal")];
    if use_offset {
        // Targets Φᵀ O_{N_t} Φ = G_t · (operator in the base basis).
        let G_t = truncated_operators(&topo, base.positions(), t, Phi.as_ref())?.0;
        let (VE, RE) = (read_matrix(&va)?, read_matrix(&ra)?);
        check(&VE, "area offset operator")?;
        check(&RE, "conformal offset operator")?;
        targets.push((TermKind::Area, t, &G_t * &VE, "area_offset"));
        targets.push((TermKind::Conformal, t, &G_t * &RE, "conformal_offset"));
        // The base must be a valid offset surface too.
        offset_positions(&topo, base.positions(), t)?;
    }
    let terms: Vec<OperatorTerm<'_>> = targets
        .iter()
        .map(|(kind, offset, T, _)| OperatorTerm {
            kind: *kind,
            offset: *offset,
            basis: Phi.as_ref(),
            target: T.as_ref(),
        })
        .collect();
    let options = GlobalOptions {
        levels: args.levels.clone(),
        lm: LmOptions {
            max_iterations: args.iterations,
            max_cg: 50,
            cg_tol: 1e-5,
            ..GlobalOptions::default().lm
        },
        ..GlobalOptions::default()
    };
    let spinner = Spinner::new(quiet, format!("reconstructing {stem}: n = {}, k = {k}", base.n_vertices()));
    let handle = spinner.handle();
    let result =
        reconstruct(&topo, base.positions(), &terms, &options, &mut |level, n_levels, kk, it, cost| {
            if let Some(h) = &handle {
                h.set_message(format!(
                    "level {}/{n_levels} (k = {kk}): iteration {it}, energy {cost:.3e}",
                    level + 1
                ));
            }
        });
    spinner.finish();
    let rec = result.context("reconstruction failed")?;
    let mesh = base.with_positions(rec.positions.clone())?;
    opsurf_mesh_io::write(&args.out, &mesh)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let report = Report {
        base: args.base.display().to_string(),
        shape: stem,
        n_vertices: base.n_vertices(),
        k,
        offset_t: use_offset.then_some(t),
        levels: rec
            .levels
            .iter()
            .map(|l| Level {
                k: l.k,
                iterations: l.lm.iterations,
                cg_iterations: l.lm.cg_iterations,
                initial_cost: l.lm.initial_cost,
                final_cost: l.lm.final_cost,
                term_residuals: targets
                    .iter()
                    .map(|x| x.3.to_owned())
                    .zip(l.term_residuals.iter().copied())
                    .collect(),
            })
            .collect(),
        out: args.out.display().to_string(),
        seconds: start.elapsed().as_secs_f64(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("base      {} (n = {}, k = {k})", report.base, report.n_vertices);
    println!("shape     {}", report.shape);
    match report.offset_t {
        Some(t) => println!("offsets   t = {t:.6e}"),
        None => println!("offsets   none (intrinsic only)"),
    }
    for l in &report.levels {
        let res: Vec<String> = l.term_residuals.iter().map(|(n, v)| format!("{n} {v:.3e}")).collect();
        println!(
            "k = {:<4} {:>3} iterations ({} CG), energy {:.3e} -> {:.3e}; residuals {}",
            l.k,
            l.iterations,
            l.cg_iterations,
            l.initial_cost,
            l.final_cost,
            res.join(", ")
        );
    }
    println!("wrote     {} ({:.1} s)", report.out, report.seconds);
    Ok(())
}
