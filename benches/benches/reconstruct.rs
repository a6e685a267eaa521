//! opsurf-reconstruct: the linear recovery solves and the global reconstruction.
//!
//! * `recover_areas/<size>` and `recover_lengths/<size>`: full-basis recovery (spec §3.3, sparse
//!   factorisation + rank detection) of a smoothly deformed torus of the benchmark sizes
//!   (5k, 50k; 200k and igea in full mode) — the near-linear scaling in m is the point;
//! * `recover_areas_truncated_k<k>/5k`: source-truncated, matrix-free LSQR (k = 20, 40);
//! * `reconstruct_k<k>/<n>`: the global Gauss–Newton reconstruction (4 terms, intrinsic +
//!   offset, fixed 3 LM iterations per level) on a perturbed icosphere (642 vertices; 2562 and
//!   40962 in full mode) for k = 10, 20 (40 in full mode; k = 20 only at 40962).
//!
//! `OPSURF_BENCH_QUICK=1`: 5k only for the full-basis solves, no truncated solves, 642
//! vertices, k ≤ 20. The basis
//! computation and the operators are set up outside the timed loop.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use opsurf_benches::bench_meshes;
use opsurf_fem_operators::{MassKind, mass, stiffness};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_reconstruct::{
    ConformalKind, FullOperator, GlobalOptions, LmOptions, LsqOptions, OperatorTerm, TermKind, Topology,
    TruncatedOptions, offset_positions, reconstruct, recover_areas, recover_areas_truncated, recover_lengths,
    truncated_operators,
};
use opsurf_spectral::{EigsOptions, laplacian_basis};
use std::hint::black_box;

fn deform(mesh: &TriMesh) -> TriMesh {
    let p = mesh
        .positions()
        .iter()
        .map(|&[x, y, z]| {
            let th = 0.5 * z;
            let (c, s) = (th.cos(), th.sin());
            [1.1 * (c * x - s * y), 0.9 * (s * x + c * y), 1.2 * z + 0.05 * x * x]
        })
        .collect();
    mesh.with_positions(p).expect("finite positions")
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    let m = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / m
}

fn full_basis(c: &mut Criterion) {
    let quick = std::env::var_os("OPSURF_BENCH_QUICK").is_some();
    let sizes: &[&str] = if quick { &["5k"] } else { &["5k", "50k", "200k", "igea"] };
    let mut group = c.benchmark_group("reconstruct");
    group.sample_size(10);
    for (name, mesh) in bench_meshes().into_iter().filter(|(n, _)| sizes.contains(&n.as_str())) {
        let target = deform(&mesh);
        let topo = Topology::new(mesh.n_vertices(), mesh.faces()).expect("manifold benchmark mesh");
        let (A_N, W_N) = (mass(&target, MassKind::Galerkin), stiffness(&target));
        let opts = LsqOptions::default();
        // Checksums, asserted once outside the timed loop: exact recovery.
        let ra = recover_areas(&topo, &mesh, FullOperator::Numerator(A_N.as_ref()), &opts).expect("areas");
        let rl = recover_lengths(
            &topo,
            &mesh,
            &ra.areas,
            FullOperator::Numerator(W_N.as_ref()),
            ConformalKind::L2,
            &opts,
        )
        .expect("lengths");
        let ea = max_rel(&ra.areas, &topo.areas(target.positions()));
        let el = max_rel(&rl.squared_lengths, &topo.squared_lengths(target.positions()));
        // The regular benchmark torus (every vertex degree 6, faces 2-colourable) has one null
        // direction of the area system, completed by the prior: its areas are off by 7.3e-5 at
        // 5k (and its lengths, built on them, by 3.1e-6), against ≤ 1e-9 on the pose
        // sequences. The bench guards against gross breakage only.
        assert!(ea < 1e-3 && el < 1e-3, "{name}: recovery errors {ea:e} {el:e}");
        eprintln!(
            "benches/reconstruct {name}: area error {ea:.1e} (local solve: {}, null directions {}), length error {el:.1e}",
            ra.info.local, ra.info.null_dim
        );
        group.bench_with_input(BenchmarkId::new("recover_areas", &name), &(), |b, ()| {
            b.iter(|| {
                let r =
                    recover_areas(&topo, &mesh, FullOperator::Numerator(A_N.as_ref()), &opts).expect("areas");
                black_box(r.areas[0])
            });
        });
        group.bench_with_input(BenchmarkId::new("recover_lengths", &name), &(), |b, ()| {
            b.iter(|| {
                let r = recover_lengths(
                    &topo,
                    &mesh,
                    &ra.areas,
                    FullOperator::Numerator(W_N.as_ref()),
                    ConformalKind::L2,
                    &opts,
                )
                .expect("lengths");
                black_box(r.squared_lengths[0])
            });
        });
        // The truncated solves take tens of seconds per iteration at 5k (LSQR iterations in the
        // thousands): full mode only.
        if name == "5k" && !quick {
            let (basis, _) =
                laplacian_basis(&mesh, 40, MassKind::Galerkin, &EigsOptions::default()).expect("basis");
            for k in [20, 40] {
                let Y = basis.Phi.subcols(0, k);
                let (V, _) = truncated_operators(&topo, target.positions(), 0.0, Y).expect("operators");
                group.bench_with_input(
                    BenchmarkId::new(format!("recover_areas_truncated_k{k}"), &name),
                    &(),
                    |b, ()| {
                        b.iter(|| {
                            let r = recover_areas_truncated(
                                &topo,
                                &mesh,
                                Y,
                                V.as_ref(),
                                &TruncatedOptions::default(),
                            )
                            .expect("truncated");
                            black_box(r.values[0])
                        });
                    },
                );
            }
        }
    }
    group.finish();
}

fn global(c: &mut Criterion) {
    let quick = std::env::var_os("OPSURF_BENCH_QUICK").is_some();
    let levels: &[u32] = if quick { &[3] } else { &[3, 4, 6] };
    let mut group = c.benchmark_group("reconstruct");
    group.sample_size(10);
    for &level in levels {
        // 642 and 2562 vertices at k = 10, 20 (40 in full mode); 40962 (full mode) at k = 20 only.
        let ks: &[usize] = match (quick, level) {
            (true, _) => &[10, 20],
            (false, 6) => &[20],
            (false, _) => &[10, 20, 40],
        };
        let M = perturbed_icosphere(level, 0.05, 11);
        let n = M.n_vertices();
        let topo = Topology::new(n, M.faces()).expect("icosphere");
        let target: Vec<[f64; 3]> = M
            .positions()
            .iter()
            .map(|&[x, y, z]| {
                let th = 0.8 * z;
                [th.cos() * x - th.sin() * y, th.sin() * x + th.cos() * y, 1.2 * z]
            })
            .collect();
        let kmax = *ks.iter().max().unwrap_or(&10);
        let t = 0.1;
        let (bM, _) = laplacian_basis(&M, kmax, MassKind::Galerkin, &EigsOptions::default()).expect("basis");
        let Mt =
            M.with_positions(offset_positions(&topo, M.positions(), t).expect("offset")).expect("finite");
        let (bMt, _) =
            laplacian_basis(&Mt, kmax, MassKind::Galerkin, &EigsOptions::default()).expect("basis");
        for &k in ks {
            let (Y, Yt): (Mat<f64>, Mat<f64>) =
                (bM.Phi.subcols(0, k).to_owned(), bMt.Phi.subcols(0, k).to_owned());
            let (V, R) = truncated_operators(&topo, &target, 0.0, Y.as_ref()).expect("operators");
            let (Vt, Rt) = truncated_operators(&topo, &target, t, Yt.as_ref()).expect("operators");
            let terms = [
                OperatorTerm { kind: TermKind::Area, offset: 0.0, basis: Y.as_ref(), target: V.as_ref() },
                OperatorTerm {
                    kind: TermKind::Conformal,
                    offset: 0.0,
                    basis: Y.as_ref(),
                    target: R.as_ref(),
                },
                OperatorTerm { kind: TermKind::Area, offset: t, basis: Yt.as_ref(), target: Vt.as_ref() },
                OperatorTerm {
                    kind: TermKind::Conformal,
                    offset: t,
                    basis: Yt.as_ref(),
                    target: Rt.as_ref(),
                },
            ];
            let opts = GlobalOptions {
                levels: vec![k],
                lm: LmOptions { max_iterations: 3, max_cg: 30, ..GlobalOptions::default().lm },
                ..GlobalOptions::default()
            };
            // Checksum outside the timed loop: the energy decreases within 12 iterations (the
            // first steps can all be rejected: at k = 40 on 2562 vertices the first 3 are,
            // and 12 take the cost from 0.094 to 6e-5).
            let checked = GlobalOptions { lm: LmOptions { max_iterations: 12, ..opts.lm }, ..opts.clone() };
            let r = reconstruct(&topo, M.positions(), &terms, &checked, &mut |_, _, _, _, _| {})
                .expect("reconstruct");
            assert!(
                r.levels[0].lm.final_cost < r.levels[0].lm.initial_cost,
                "reconstruct_k{k}/{n}: the energy did not decrease: {:?}",
                r.levels[0].lm
            );
            group.bench_with_input(BenchmarkId::new(format!("reconstruct_k{k}"), n), &(), |b, ()| {
                b.iter(|| {
                    let r = reconstruct(&topo, M.positions(), &terms, &opts, &mut |_, _, _, _, _| {})
                        .expect("reconstruct");
                    black_box(r.positions[0][0])
                });
            });
        }
    }
    group.finish();
}

criterion_group!(benches, full_basis, global);
criterion_main!(benches);
