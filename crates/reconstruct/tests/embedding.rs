//! Spec §9 item 9 (embedding from lengths and offset lengths; the documented negative test),
//! §3.10 (global reconstruction from truncated operators), Jacobians vs finite differences,
//! and Procrustes.

#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

use opsurf_fem_operators::MassKind;
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::{grid, perturbed_icosphere};
use opsurf_reconstruct::{
    Error, GlobalOptions, LmOptions, OperatorTerm, TermKind, Topology, embed_from_lengths, offset_positions,
    procrustes, reconstruct, truncated_operators,
};
use opsurf_spectral::{EigsOptions, laplacian_basis};

/// A 6 × 6-quad grid of the unit square with a bump, folded by `theta` about the grid line
/// x = 0.5 (an exact discrete isometry: no edge crosses the fold line).
fn folded_grid(theta: f64) -> (TriMesh, TriMesh) {
    let g = grid(6, 6, 1.0, 1.0, true);
    // Compactly supported (radius 0.2 around (0.25, 0.5)), so the fold line stays straight.
    let bump =
        |x: f64, y: f64| 0.15 * (1.0 - ((x - 0.25).powi(2) + (y - 0.5).powi(2)) / 0.04).max(0.0).powi(2);
    let flat: Vec<[f64; 3]> = g.positions().iter().map(|&[x, y, _]| [x, y, bump(x, y)]).collect();
    let folded: Vec<[f64; 3]> = flat
        .iter()
        .map(|&[x, y, z]| {
            if x > 0.5 + 1e-12 {
                let (c, s) = (theta.cos(), theta.sin());
                let dx = x - 0.5;
                [0.5 + c * dx - s * z, y, s * dx + c * z]
            } else {
                [x, y, z]
            }
        })
        .collect();
    (g.with_positions(flat).unwrap(), g.with_positions(folded).unwrap())
}

#[test]
fn folded_grid_needs_offset_lengths() {
    let (base, target) = folded_grid(0.8);
    let topo = Topology::new(base.n_vertices(), base.faces()).unwrap();
    let x = topo.squared_lengths(target.positions());
    // The fold is an isometry: the base already has the target's lengths.
    let x0 = topo.squared_lengths(base.positions());
    assert!(x.iter().zip(&x0).all(|(a, b)| (a - b).abs() < 1e-14));
    let opts = LmOptions { max_iterations: 100, max_cg: 2000, cg_tol: 1e-13, ..LmOptions::default() };
    // Lengths alone: residual ≈ 0, wrong shape (documented negative test).
    let only = embed_from_lengths(&topo, base.positions(), &x, None, &opts).unwrap();
    assert!(only.length_residual < 1e-12, "{:e}", only.length_residual);
    let err_only = procrustes(&only.positions, target.positions()).unwrap().max;
    assert!(err_only > 0.05, "lengths alone recovered the fold ({err_only})");
    // With the offset lengths (t = 0.2): exact after Procrustes.
    let t = 0.2;
    let xt = topo.squared_lengths(&offset_positions(&topo, target.positions(), t).unwrap());
    let with = embed_from_lengths(&topo, base.positions(), &x, Some((t, &xt)), &opts).unwrap();
    let err = procrustes(&with.positions, target.positions()).unwrap().max;
    assert!(err <= 1e-9, "offset embedding error {err:e} ({:?})", with.info);
    assert!(with.offset_residual < 1e-12);
}

#[test]
fn embedding_input_errors() {
    let (base, _) = folded_grid(0.3);
    let topo = Topology::new(base.n_vertices(), base.faces()).unwrap();
    let x = topo.squared_lengths(base.positions());
    let opts = LmOptions::default();
    assert!(matches!(
        embed_from_lengths(&topo, base.positions(), &x[1..], None, &opts),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        embed_from_lengths(&topo, base.positions(), &x, Some((f64::NAN, &x)), &opts),
        Err(Error::InvalidParameter { name: "t", .. })
    ));
    let mut bad = x.clone();
    bad[3] = f64::NAN;
    assert!(matches!(
        embed_from_lengths(&topo, base.positions(), &bad, None, &opts),
        Err(Error::NonFinite { index: 3, .. })
    ));
}

#[test]
fn procrustes_recovers_rigid_motions() {
    let m = perturbed_icosphere(1, 0.2, 5);
    let (c, s) = (0.3f64.cos(), 0.3f64.sin());
    let moved: Vec<[f64; 3]> =
        m.positions().iter().map(|&[x, y, z]| [c * x - s * z + 1.0, y - 2.0, s * x + c * z + 0.5]).collect();
    let al = procrustes(m.positions(), &moved).unwrap();
    assert!(al.max < 1e-13, "{:e}", al.max);
    // A reflection is not a rotation: the mirror image keeps a positive error.
    let mirror: Vec<[f64; 3]> = m.positions().iter().map(|&[x, y, z]| [-x, y, z]).collect();
    assert!(procrustes(m.positions(), &mirror).unwrap().rms > 1e-2);
    assert!(matches!(procrustes(&moved[1..], &moved), Err(Error::DimensionMismatch { .. })));
}

/// Spec §3.10 setting: 162-vertex sphere, target = twist + 1.2 z-scaling.
#[test]
fn global_reconstruction_offsets_beat_intrinsic() {
    let M = perturbed_icosphere(2, 0.05, 11);
    let topo = Topology::new(M.n_vertices(), M.faces()).unwrap();
    let target: Vec<[f64; 3]> = M
        .positions()
        .iter()
        .map(|&[x, y, z]| {
            let th = 0.8 * z;
            let (c, s) = (th.cos(), th.sin());
            [c * x - s * y, s * x + c * y, 1.2 * z]
        })
        .collect();
    let area: f64 = topo.areas(&target).iter().sum();
    let t = 0.1;
    let k = 20;
    let (bM, _) = laplacian_basis(&M, k, MassKind::Galerkin, &EigsOptions::default()).unwrap();
    let Mt = M.with_positions(offset_positions(&topo, M.positions(), t).unwrap()).unwrap();
    let (bMt, _) = laplacian_basis(&Mt, k, MassKind::Galerkin, &EigsOptions::default()).unwrap();
    let (V, R) = truncated_operators(&topo, &target, 0.0, bM.Phi.as_ref()).unwrap();
    let (Vt, Rt) = truncated_operators(&topo, &target, t, bMt.Phi.as_ref()).unwrap();
    let intrinsic = [
        OperatorTerm { kind: TermKind::Area, offset: 0.0, basis: bM.Phi.as_ref(), target: V.as_ref() },
        OperatorTerm { kind: TermKind::Conformal, offset: 0.0, basis: bM.Phi.as_ref(), target: R.as_ref() },
    ];
    let mut all = intrinsic.to_vec();
    all.push(OperatorTerm { kind: TermKind::Area, offset: t, basis: bMt.Phi.as_ref(), target: Vt.as_ref() });
    all.push(OperatorTerm {
        kind: TermKind::Conformal,
        offset: t,
        basis: bMt.Phi.as_ref(),
        target: Rt.as_ref(),
    });
    let err = |X: &[[f64; 3]]| procrustes(X, &target).unwrap().rms / area.sqrt();
    let e0 = err(M.positions());
    let opts = GlobalOptions { levels: vec![10, 20], ..GlobalOptions::default() };
    let mut calls = 0;
    let ri = reconstruct(&topo, M.positions(), &intrinsic, &opts, &mut |_, _, _, _, _| calls += 1).unwrap();
    let ro = reconstruct(&topo, M.positions(), &all, &opts, &mut |_, _, _, _, _| {}).unwrap();
    let (ei, eo) = (err(&ri.positions), err(&ro.positions));
    assert!(calls > 0);
    assert!(ei < e0 && eo < e0, "initial {e0}, intrinsic {ei}, offset {eo}");
    assert!(eo < 0.5 * ei, "offsets must beat intrinsic: initial {e0}, intrinsic {ei}, offset {eo}");
    // The energy decreased at every level.
    for l in &ro.levels {
        assert!(l.lm.final_cost <= l.lm.initial_cost);
    }
    assert!(matches!(
        reconstruct(
            &topo,
            M.positions(),
            &all,
            &GlobalOptions { levels: vec![30], ..opts.clone() },
            &mut |_, _, _, _, _| {}
        ),
        Err(Error::KTooLarge { k: 30, available: 20 })
    ));
}
