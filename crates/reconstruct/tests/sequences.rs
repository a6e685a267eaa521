//! Real data (`../shared/data/sequences`, fixed connectivity): (a) full-basis recovery of the
//! areas and lengths of poses from their operators relative to the reference pose; (b), only
//! with `RUN_SLOW_TESTS=1`, reconstruction from truncated operators, intrinsic vs offset
//! (`OPSURF_RECONSTRUCT_KS=50,100`, `OPSURF_RECONSTRUCT_CASE=lion` select k and the sequence).
//! Skipped (with a message) when the shared data is absent. `cargo xtask verify` runs (a) on
//! every pose.

#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

use opsurf_fem_operators::{MassKind, mass, stiffness};
use opsurf_reconstruct::{
    ConformalKind, FullOperator, GlobalOptions, LmOptions, LsqOptions, OperatorTerm, TermKind, Topology,
    offset_positions, procrustes, reconstruct, recover_areas, recover_lengths, truncated_operators,
};
use opsurf_shape_diff::OffsetRule;
use opsurf_shape_diff::offset::offset_collection;
use opsurf_spectral::{EigsOptions, laplacian_basis};
use opsurf_test_support::{SEQUENCES, Sequence, load_sequence, shared_dir};

/// The sequence in `folder` of the shared data, `None` (the test skips) without shared data.
fn load(folder: &str) -> Option<Sequence> {
    let shared = shared_dir()?;
    let &(_, reference) = SEQUENCES.iter().find(|s| s.0 == folder).unwrap();
    Some(load_sequence(&shared, folder, reference).unwrap())
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    let m = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / m
}

#[test]
fn full_basis_recovery_of_a_lion_and_a_horse_pose() {
    for (folder, pose) in [("lion_poses", "lion-03"), ("horse_gallop", "horse-gallop-0013")] {
        let Some(seq) = load(folder) else {
            eprintln!("skipping: no shared data for {folder}");
            return;
        };
        let (base, target) = (&seq.reference, seq.pose(pose).unwrap());
        let topo = Topology::new(base.n_vertices(), base.faces()).unwrap();
        let (A_N, W_N) = (mass(target, MassKind::Galerkin), stiffness(target));
        let ra = recover_areas(&topo, base, FullOperator::Numerator(A_N.as_ref()), &LsqOptions::default())
            .unwrap();
        let rl = recover_lengths(
            &topo,
            base,
            &ra.areas,
            FullOperator::Numerator(W_N.as_ref()),
            ConformalKind::L2,
            &LsqOptions::default(),
        )
        .unwrap();
        let ea = max_rel(&ra.areas, &topo.areas(target.positions()));
        let el = max_rel(&rl.squared_lengths, &topo.squared_lengths(target.positions()));
        assert!(ea <= 1e-9 && el <= 1e-9, "{folder}/{pose}: areas {ea:e}, lengths {el:e}");
    }
}

/// Every pose of the three sequences (with `RUN_SLOW_TESTS=1`; `cargo xtask verify` does the same).
#[test]
fn full_basis_recovery_of_every_pose() {
    if std::env::var("RUN_SLOW_TESTS").map_or(true, |v| v != "1") {
        eprintln!("skipping: set RUN_SLOW_TESTS=1");
        return;
    }
    let Some(shared) = shared_dir() else {
        eprintln!("skipping: no shared data");
        return;
    };
    for &(folder, reference) in SEQUENCES {
        let seq = load_sequence(&shared, folder, reference).unwrap();
        let base = &seq.reference;
        let topo = Topology::new(base.n_vertices(), base.faces()).unwrap();
        let (mut worst, mut count) = (0.0f64, 0);
        let t0 = std::time::Instant::now();
        for (name, target) in &seq.poses {
            let (A_N, W_N) = (mass(target, MassKind::Galerkin), stiffness(target));
            let ra =
                recover_areas(&topo, base, FullOperator::Numerator(A_N.as_ref()), &LsqOptions::default())
                    .unwrap();
            let rl = recover_lengths(
                &topo,
                base,
                &ra.areas,
                FullOperator::Numerator(W_N.as_ref()),
                ConformalKind::L2,
                &LsqOptions::default(),
            )
            .unwrap();
            let ea = max_rel(&ra.areas, &topo.areas(target.positions()));
            let el = max_rel(&rl.squared_lengths, &topo.squared_lengths(target.positions()));
            worst = worst.max(ea).max(el);
            count += 1;
            if ea.max(el) > 1e-10 {
                eprintln!(
                    "  {}: areas {ea:.2e} (null {}, ratio {:.1e}, {} steps) lengths {el:.2e} (null {}, ratio {:.1e}, {} steps, residual {:.1e})",
                    name,
                    ra.info.null_dim,
                    ra.info.sigma_ratio,
                    ra.info.refinements,
                    rl.info.null_dim,
                    rl.info.sigma_ratio,
                    rl.info.refinements,
                    rl.info.relative_residual
                );
            }
        }
        eprintln!(
            "{folder}: {count} poses, max relative error {worst:.2e} ({:.1} s)",
            t0.elapsed().as_secs_f64()
        );
        assert!(worst <= 1e-9, "{folder}: {worst:e}");
    }
}

#[test]
fn truncated_reconstruction_on_poses_lowers_energy() {
    if std::env::var("RUN_SLOW_TESTS").map_or(true, |v| v != "1") {
        eprintln!("skipping: set RUN_SLOW_TESTS=1");
        return;
    }
    let ks: Vec<usize> = std::env::var("OPSURF_RECONSTRUCT_KS")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![50]);
    let cases = [("horse_gallop", "horse-gallop-0010"), ("cat_poses", "cat-03"), ("lion_poses", "lion-03")];
    let only = std::env::var("OPSURF_RECONSTRUCT_CASE").unwrap_or_default();
    for (folder, pose) in cases.into_iter().filter(|c| only.is_empty() || c.0.starts_with(&only)) {
        let Some(seq) = load(folder) else {
            eprintln!("skipping: no shared data for {folder}");
            return;
        };
        let (base, target) = (&seq.reference, seq.pose(pose).unwrap());
        let topo = Topology::new(base.n_vertices(), base.faces()).unwrap();
        let kmax = *ks.iter().max().unwrap();
        // The offset distance of shape-diff's rule: 0.2 · mean edge length, halved until no
        // offset face of the base or the pose inverts (lion-03: 4 halvings). Without the
        // check, t = 0.2 · mean edge inverts faces of every Sumner base whose vertex normals
        // disagree strongly, whose offset cotangents then dominate the offset conformal term.
        let (_, oinfo) = offset_collection(&[base, target], &OffsetRule::default()).unwrap();
        let t = oinfo.t;
        let (b, _) = laplacian_basis(base, kmax, MassKind::Galerkin, &EigsOptions::default()).unwrap();
        let base_t = base.with_positions(offset_positions(&topo, base.positions(), t).unwrap()).unwrap();
        let (bt, _) = laplacian_basis(&base_t, kmax, MassKind::Galerkin, &EigsOptions::default()).unwrap();
        let area: f64 = topo.areas(target.positions()).iter().sum();
        let err = |X: &[[f64; 3]]| procrustes(X, target.positions()).unwrap().rms / area.sqrt();
        for &k in &ks {
            let (Y, Yt) = (b.Phi.subcols(0, k), bt.Phi.subcols(0, k));
            let (V, R) = truncated_operators(&topo, target.positions(), 0.0, Y).unwrap();
            let (Vt, Rt) = truncated_operators(&topo, target.positions(), t, Yt).unwrap();
            let intrinsic = [
                OperatorTerm { kind: TermKind::Area, offset: 0.0, basis: Y, target: V.as_ref() },
                OperatorTerm { kind: TermKind::Conformal, offset: 0.0, basis: Y, target: R.as_ref() },
            ];
            let mut all = intrinsic.to_vec();
            all.push(OperatorTerm { kind: TermKind::Area, offset: t, basis: Yt, target: Vt.as_ref() });
            all.push(OperatorTerm { kind: TermKind::Conformal, offset: t, basis: Yt, target: Rt.as_ref() });
            // One level at k: coarser levels first (k = 10, 25, ...) fit the few coarse equations
            // by distortions that the finer levels do not undo (lion-03, k = 50: 0.1142 with
            // levels 10, 25, 50 against 0.1064 with k = 50 alone).
            let opts = GlobalOptions {
                levels: vec![k],
                lm: LmOptions {
                    max_iterations: 15,
                    max_cg: 100,
                    cg_tol: 1e-4,
                    ..GlobalOptions::default().lm
                },
                ..GlobalOptions::default()
            };
            // Conventions: at the true pose every term vanishes (operators, bases and offsets
            // of the targets are those of the residual).
            let at_truth = reconstruct(
                &topo,
                target.positions(),
                &all,
                &GlobalOptions { lm: LmOptions { max_iterations: 1, ..opts.lm }, ..opts.clone() },
                &mut |_, _, _, _, _| {},
            )
            .unwrap();
            assert!(
                at_truth.levels[0].lm.initial_cost < 1e-24,
                "{folder}/{pose}: {:?}",
                at_truth.levels[0].lm
            );
            let t0 = std::time::Instant::now();
            let ri =
                reconstruct(&topo, base.positions(), &intrinsic, &opts, &mut |_, _, _, _, _| {}).unwrap();
            let ro = reconstruct(&topo, base.positions(), &all, &opts, &mut |_, _, _, _, _| {}).unwrap();
            let (e0, ei, eo) = (err(base.positions()), err(&ri.positions), err(&ro.positions));
            eprintln!(
                "{folder}/{pose} k = {k} (t = {t:.3e}, {} halvings): initial {e0:.4}, intrinsic {ei:.4}, offset {eo:.4} ({:.0} s)",
                oinfo.halvings,
                t0.elapsed().as_secs_f64()
            );
            for (name, r) in [("intrinsic", &ri), ("offset", &ro)] {
                for l in &r.levels {
                    eprintln!("  {name} k = {}: {:?} residuals {:?}", l.k, l.lm, l.term_residuals);
                }
            }
            // The operator energy must decrease at every level ...
            for r in [&ri, &ro] {
                for l in &r.levels {
                    assert!(l.lm.final_cost < l.lm.initial_cost, "{folder}/{pose} k = {}: {:?}", l.k, l.lm);
                }
            }
            // ... and the result must be closer to the pose than the base.
            assert!(ei < e0 && eo < e0, "{folder}/{pose} k = {k}: {e0} -> {ei}, {eo}");
            // Not asserted: "offset beats intrinsic" (issue 5 (b)): at k = 50 the two agree
            // within 1 % (lion-03 0.0995 / 0.0999, cat-03 0.1258 / 0.1249); see the
            // limitations in the crate docs.
        }
    }
}
