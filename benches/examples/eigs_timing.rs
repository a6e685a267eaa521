//! One timed eigensolve, printed as one JSON line (for side-by-side runs with
//! `xtask/peers/eigs.py --mesh ...`, which times scipy's `eigsh` on the same mesh).
//!
//! ```text
//! cargo run --release -p opsurf-benches --example eigs_timing -- MESH|torus:50k|torus:200k \
//!     [-k 100] [--threads 1] [--block 8] [--basis COLS] [--sigma S] [--tol T] [--target R] [--galerkin]
//! ```
//!
//! The mesh is a file (OFF/OBJ/PLY) or one of the benchmark tori (`torus(1.0, 0.4, …)`, the
//! same as `benches/lib.rs`). The line holds the wall time, the time split of [`EigsInfo`], the
//! solver counters, the accuracy and the peak resident memory of the process (`VmHWM`).

#![allow(clippy::print_stdout, clippy::print_stderr)]

use faer::Par;
use opsurf_benches::{TORI, TORUS_RADII, option_value};
use opsurf_fem_operators::{MassKind, mass, stiffness};
use opsurf_spectral::{EigsInfo, EigsOptions, Mass, Shift, eigs};
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    opsurf_benches::example_main("eigs_timing", run)
}

fn run() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let (mut source, mut k, mut threads) = (None, 100usize, 1usize);
    let mut options = EigsOptions::default();
    let mut galerkin = false;
    while let Some(a) = args.next() {
        match a.as_str() {
            "-k" => k = option_value(&mut args, "-k")?,
            "--threads" => threads = option_value(&mut args, "--threads")?,
            "--block" => options.block_size = Some(option_value(&mut args, "--block")?),
            "--basis" => options.basis_size = Some(option_value(&mut args, "--basis")?),
            "--tol" => options.tol = option_value(&mut args, "--tol")?,
            "--target" => options.residual_target = option_value(&mut args, "--target")?,
            "--sigma" => options.shift = Shift::Absolute(option_value(&mut args, "--sigma")?),
            "--galerkin" => galerkin = true,
            _ if source.is_none() => source = Some(a),
            _ => return Err(format!("unexpected argument {a:?}")),
        }
    }
    let source = source.ok_or("usage: eigs_timing MESH|torus:<5k|50k|200k> [-k K] [--threads T] ...")?;
    let mesh = if let Some(label) = source.strip_prefix("torus:") {
        let &(_, nu, nv) =
            TORI.iter().find(|t| t.0 == label).ok_or_else(|| format!("unknown torus size {label:?}"))?;
        opsurf_mesh_io::generate::torus(TORUS_RADII.0, TORUS_RADII.1, nu, nv)
    } else {
        opsurf_mesh_io::read(std::path::Path::new(&source)).map_err(|e| e.to_string())?
    };
    options.par = if threads > 1 { Par::rayon(threads) } else { Par::Seq };
    let W = stiffness(&mesh);
    let kind = if galerkin { MassKind::Galerkin } else { MassKind::Lumped };
    let A = mass(&mesh, kind);
    let d: Vec<f64> = (0..mesh.n_vertices())
        .map(|j| {
            let A = A.as_ref();
            A.row_idx_of_col(j).zip(A.val_of_col(j)).filter(|&(i, _)| i == j).map(|(_, &v)| v).sum()
        })
        .collect();
    let mass_arg = if galerkin { Mass::Sparse(A.as_ref()) } else { Mass::Diagonal(&d) };
    let rss_before = peak_rss_mib();
    let t0 = Instant::now();
    let (basis, info) = eigs(W.as_ref(), mass_arg, k, &options).map_err(|e| e.to_string())?;
    let wall = t0.elapsed().as_secs_f64();
    print_line(
        &source,
        mesh.n_vertices(),
        k,
        threads,
        &options,
        wall,
        &info,
        basis.Lambda[k - 1],
        rss_before,
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn print_line(
    source: &str,
    n: usize,
    k: usize,
    threads: usize,
    options: &EigsOptions,
    wall: f64,
    info: &EigsInfo,
    lambda_k: f64,
    rss_before: Option<f64>,
) {
    let t = &info.timings;
    let mib = |m: Option<f64>| m.map_or_else(|| "null".to_owned(), |m| format!("{m:.0}"));
    println!(
        "{{\"solver\":\"opsurf\",\"source\":\"{source}\",\"n\":{n},\"k\":{k},\"threads\":{threads},\
         \"block\":{},\"basis\":{},\"wall_s\":{wall:.3},\"factorization_s\":{:.3},\"solves_s\":{:.3},\
         \"orthogonalization_s\":{:.3},\"rayleigh_ritz_s\":{:.3},\"refinement_s\":{:.3},\"other_s\":{:.3},\"factor_nnz\":{},\
         \"iterations\":{},\"restarts\":{},\"solves\":{},\"extra_passes\":{},\"refinements\":{},\"max_residual\":{:.2e},\
         \"orthogonality_error\":{:.2e},\"lambda_k\":{lambda_k:.10e},\"peak_rss_before_mib\":{},\
         \"peak_rss_mib\":{}}}",
        info.block_size,
        options.basis_size.map_or_else(|| "null".to_owned(), |b| b.to_string()),
        t.factorization,
        t.solves,
        t.orthogonalization,
        t.rayleigh_ritz,
        t.refinement,
        t.total - t.factorization - t.solves - t.orthogonalization - t.rayleigh_ritz - t.refinement,
        info.factor_nnz,
        info.iterations,
        info.restarts,
        info.solves,
        info.extra_reorthogonalizations,
        info.refinements,
        info.max_residual,
        info.orthogonality_error,
        mib(rss_before),
        mib(peak_rss_mib()),
    );
}

/// The peak resident set size of this process in MiB (`VmHWM` of `/proc/self/status`, Linux).
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}
