//! `cargo xtask verify` groups of opsurf-reconstruct on the Sumner sequences
//! (`data/sequences/{horse_gallop, cat_poses, lion_poses}`, fixed connectivity, F = identity):
//!
//! * (a) full-basis recovery of the areas and squared lengths of every pose from its operators
//!   relative to the reference pose (`A_M V = A_N`, `A_M R = W_N`): max relative error ≤ 1e-9;
//!
//! Issue 5 (b) (reconstruction from truncated operators on these poses) is not a verify group
//! yet: the global solver improves on the base but does not reach the poses (see the slow test
//! `crates/reconstruct/tests/sequences.rs`).

use crate::verify::Check;
use anyhow::Result;
use opsurf_fem_operators::{MassKind, mass, stiffness};
use opsurf_reconstruct::{ConformalKind, FullOperator, LsqOptions, Topology, recover_areas, recover_lengths};
use opsurf_test_support::{SEQUENCES, load_sequence};
use std::path::Path;
use std::time::Instant;

/// Tolerance of (a) on the relative area error (the 1e-9).
const FULL_TOLERANCE: f64 = 1e-9;
/// Tolerance of (a) on the relative squared-length error (the 1e-9; the length system
/// stacked with the Heron equations of the recovered areas reaches ≤ 1e-13 on every pose,
/// lion-03 included, where G alone stalls at 1e-7).
const LENGTH_TOLERANCE: f64 = 1e-9;

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    let m = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / m
}

/// Group (a).
pub(crate) fn full_basis(shared: &Path, checks: &mut Vec<Check>) {
    for &(folder, reference) in SEQUENCES {
        let name = format!("reconstruct/{folder}: full-basis areas + lengths of every pose (max rel. error)");
        match full_basis_sequence(shared, folder, reference) {
            Ok((worst_areas, worst_lengths, detail)) => {
                checks.push(Check::measured(
                    format!("{name}: areas"),
                    worst_areas,
                    FULL_TOLERANCE,
                    detail.clone(),
                ));
                checks.push(Check::measured(
                    format!("{name}: lengths"),
                    worst_lengths,
                    LENGTH_TOLERANCE,
                    detail,
                ));
            }
            Err(e) => checks.push(Check::failed(name, &e)),
        }
    }
}

fn full_basis_sequence(shared: &Path, folder: &str, reference: &str) -> Result<(f64, f64, String)> {
    let seq = load_sequence(shared, folder, reference)?;
    let (base, poses) = (seq.reference, seq.poses);
    let topo = Topology::new(base.n_vertices(), base.faces())?;
    let (mut worst_areas, mut worst_lengths) = (0.0_f64, 0.0_f64);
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
        worst_areas = worst_areas.max(ea);
        worst_lengths = worst_lengths.max(el);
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
    Ok((worst_areas, worst_lengths, parts.join("; ")))
}
