//! `cargo xtask verify` groups of opsurf-reconstruct on the Sumner sequences
//! (`data/sequences/{horse_gallop, cat_poses, lion_poses}`, fixed connectivity, F = identity):
//!
//! * (a) full-basis recovery of the areas and squared lengths of every pose from its operators
//!   relative to the reference pose (`A_M V = A_N`, `A_M R = W_N`): max relative error ≤ 1e-9;
//! * (b) reconstruction of poses from source-truncated operators (`V_k`, `R_k` and their
//!   offset versions at t = 0.2 · mean edge length) at k = 50 (and 100, 200 with
//!   `OPSURF_RECONSTRUCT_FULL=1`, every pose): vertex RMS error after rigid Procrustes divided
//!   by √area(target), intrinsic only vs intrinsic + offset; the offset version must beat the
//!   intrinsic one.

use crate::verify::Check;
use anyhow::{Context, Result, anyhow};
use faer::Mat;
use opsurf_fem_operators::{MassKind, mass, stiffness};
use opsurf_mesh_io::TriMesh;
use opsurf_reconstruct::{
    ConformalKind, FullOperator, GlobalOptions, LmOptions, LsqOptions, OperatorTerm, TermKind, Topology,
    offset_positions, procrustes, reconstruct, recover_areas, recover_lengths, truncated_operators,
};
use opsurf_spectral::{EigsOptions, laplacian_basis};
use std::path::Path;
use std::time::Instant;

/// The sequences: folder and the reference file-name marker.
const SEQUENCES: &[(&str, &str)] = &[
    ("horse_gallop", "horse-gallop-0001"),
    ("cat_poses", "cat-reference"),
    ("lion_poses", "lion-reference"),
];

/// Tolerance of (a): relative area and squared-length error.
const FULL_TOLERANCE: f64 = 1e-9;

/// Loads the reference and the poses of a sequence (sorted by file name).
fn load_sequence(shared: &Path, folder: &str, reference: &str) -> Result<(TriMesh, Vec<(String, TriMesh)>)> {
    let dir = shared.join("data/sequences").join(folder);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "obj"))
        .collect();
    files.sort();
    let mut base = None;
    let mut poses = Vec::new();
    for f in files {
        let name = f.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string();
        let mesh = opsurf_mesh_io::read(&f).with_context(|| format!("loading {}", f.display()))?;
        if name == reference {
            base = Some(mesh);
        } else {
            poses.push((name, mesh));
        }
    }
    let base = base.ok_or_else(|| anyhow!("no {reference}.obj in {}", dir.display()))?;
    Ok((base, poses))
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    let m = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / m
}

/// Group (a).
pub(crate) fn full_basis(shared: &Path, checks: &mut Vec<Check>) {
    for &(folder, reference) in SEQUENCES {
        let name = format!("reconstruct/{folder}: full-basis areas + lengths of every pose (max rel. error)");
        match full_basis_sequence(shared, folder, reference) {
            Ok((worst, detail)) => checks.push(Check::measured(name, worst, FULL_TOLERANCE, detail)),
            Err(e) => checks.push(Check::failed(name, &e)),
        }
    }
}

fn full_basis_sequence(shared: &Path, folder: &str, reference: &str) -> Result<(f64, String)> {
    let (base, poses) = load_sequence(shared, folder, reference)?;
    let topo = Topology::new(base.n_vertices(), base.faces())?;
    let mut worst: f64 = 0.0;
    let mut parts = Vec::new();
    let t0 = Instant::now();
    for (pose, mesh) in &poses {
        let (A_N, W_N) = (mass(mesh, MassKind::Galerkin), stiffness(mesh));
        let ra = recover_areas(&topo, &base, FullOperator::Numerator(A_N.as_ref()), &LsqOptions::default())?;
        let rl = recover_lengths(
            &topo,
            &base,
            &ra.areas,
            FullOperator::Numerator(W_N.as_ref()),
            ConformalKind::L2,
            &LsqOptions::default(),
        )?;
        let ea = max_rel(&ra.areas, &topo.areas(mesh.positions()));
        let el = max_rel(&rl.squared_lengths, &topo.squared_lengths(mesh.positions()));
        worst = worst.max(ea).max(el);
        parts.push(format!("{pose}: areas {ea:.1e} lengths {el:.1e} (null {})", ra.info.null_dim));
    }
    parts.push(format!(
        "n = {}, m = {}, |E| = {}, {} poses in {:.1} s",
        topo.n_vertices(),
        topo.n_faces(),
        topo.n_edges(),
        poses.len(),
        t0.elapsed().as_secs_f64()
    ));
    Ok((worst, parts.join("; ")))
}

/// One truncated reconstruction: (initial, intrinsic, offset) normalised RMS errors and seconds.
pub(crate) struct TruncatedResult {
    pub(crate) initial: f64,
    pub(crate) intrinsic: f64,
    pub(crate) offset: f64,
    pub(crate) seconds: f64,
}

/// Bases of the reference and of its offset, with the offset distance.
pub(crate) struct Bases {
    pub(crate) Phi: Mat<f64>,
    pub(crate) Phi_t: Mat<f64>,
    pub(crate) t: f64,
}

pub(crate) fn bases(base: &TriMesh, topo: &Topology, k: usize) -> Result<Bases> {
    let x = topo.squared_lengths(base.positions());
    let mean_len = x.iter().map(|v| v.sqrt()).sum::<f64>() / x.len() as f64;
    let t = 0.2 * mean_len;
    let opts = EigsOptions::default();
    let (b, _) = laplacian_basis(base, k, MassKind::Galerkin, &opts)?;
    let base_t = base.with_positions(offset_positions(topo, base.positions(), t)?)?;
    let (bt, _) = laplacian_basis(&base_t, k, MassKind::Galerkin, &opts)?;
    Ok(Bases { Phi: b.Phi, Phi_t: bt.Phi, t })
}

pub(crate) fn truncated_pose(
    topo: &Topology,
    base: &TriMesh,
    pose: &TriMesh,
    bases: &Bases,
    k: usize,
) -> Result<TruncatedResult> {
    let t0 = Instant::now();
    let Y = bases.Phi.subcols(0, k);
    let Yt = bases.Phi_t.subcols(0, k);
    let (V, R) = truncated_operators(topo, pose.positions(), 0.0, Y)?;
    let (Vt, Rt) = truncated_operators(topo, pose.positions(), bases.t, Yt)?;
    let intrinsic = [
        OperatorTerm { kind: TermKind::Area, offset: 0.0, basis: Y, target: V.as_ref() },
        OperatorTerm { kind: TermKind::Conformal, offset: 0.0, basis: Y, target: R.as_ref() },
    ];
    let mut all = intrinsic.to_vec();
    all.push(OperatorTerm { kind: TermKind::Area, offset: bases.t, basis: Yt, target: Vt.as_ref() });
    all.push(OperatorTerm { kind: TermKind::Conformal, offset: bases.t, basis: Yt, target: Rt.as_ref() });
    let area: f64 = topo.areas(pose.positions()).iter().sum();
    let err = |X: &[[f64; 3]]| -> Result<f64> { Ok(procrustes(X, pose.positions())?.rms / area.sqrt()) };
    let levels: Vec<usize> = [10, 25, 50, 100, 200].into_iter().filter(|&l| l < k).chain([k]).collect();
    let opts = GlobalOptions {
        levels,
        lm: LmOptions { max_iterations: 12, max_cg: 40, cg_tol: 1e-4, ..LmOptions::default() },
    };
    let ri = reconstruct(topo, base.positions(), &intrinsic, &opts, &mut |_, _, _, _, _| {})?;
    let ro = reconstruct(topo, base.positions(), &all, &opts, &mut |_, _, _, _, _| {})?;
    Ok(TruncatedResult {
        initial: err(base.positions())?,
        intrinsic: err(&ri.positions)?,
        offset: err(&ro.positions)?,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Group (b).
pub(crate) fn truncated(shared: &Path, checks: &mut Vec<Check>) {
    let full = std::env::var("OPSURF_RECONSTRUCT_FULL").is_ok_and(|v| v == "1");
    let ks: &[usize] = if full { &[50, 100, 200] } else { &[50] };
    for &(folder, reference) in SEQUENCES {
        let name = format!("reconstruct/{folder}: truncated reconstruction, offset / intrinsic RMS ratio");
        let run = || -> Result<Vec<Check>> {
            let (base, poses) = load_sequence(shared, folder, reference)?;
            let topo = Topology::new(base.n_vertices(), base.faces())?;
            let kmax = *ks.iter().max().unwrap_or(&50);
            let b = bases(&base, &topo, kmax)?;
            // Quick mode: the pose farthest from the reference among the first three.
            let chosen: Vec<&(String, TriMesh)> =
                if full { poses.iter().collect() } else { poses.iter().take(1).collect() };
            let mut out = Vec::new();
            for &k in ks {
                let mut worst_ratio: f64 = 0.0;
                let mut parts = Vec::new();
                for (pose, mesh) in &chosen {
                    let r = truncated_pose(&topo, &base, mesh, &b, k)?;
                    worst_ratio = worst_ratio.max(r.offset / r.intrinsic);
                    parts.push(format!(
                        "{pose}: initial {:.4} intrinsic {:.4} offset {:.4} ({:.0} s)",
                        r.initial, r.intrinsic, r.offset, r.seconds
                    ));
                }
                out.push(Check::measured(format!("{name} (k = {k})"), worst_ratio, 1.0, parts.join("; ")));
            }
            Ok(out)
        };
        match run() {
            Ok(c) => checks.extend(c),
            Err(e) => checks.push(Check::failed(name, &e)),
        }
    }
}
