//! Deformation fields as operators (issue 6, spec part 2 §4.2–4.5): building Δ_U and its basis
//! representation, and the recovery solves, versus n and the basis sizes.
//!
//! * `deform/delta_U/<size>`: the sparse Δ_U (Jacobian form) of a smooth field on the benchmark
//!   tori (5k, 50k; 200k in full mode);
//! * `deform/project_k<k>/<size>`: `Φ_kᵀ Δ_U Φ_k` from the sparse Δ_U (k = 30, 60);
//! * `deform/basis_ops_k<k>_q<q>/5k`: the 3q basis operators `B_ic` (k, q) = (20, 10), (40, 20)
//!   (and (60, 30) in full mode), `O(q k² m)`;
//! * `deform/recover_reduced_q<q>/5k`: the reduced recovery of α from `Φ_kᵀ Δ_U Φ_k` (the 3q ×
//!   3q Gram system, k = 2q);
//! * `deform/recover_full/<n>`: full-basis recovery (CG on `LᵀL` preconditioned by the sparse
//!   Cholesky of `LᵀL + εI`) on perturbed icospheres n = 642, 2562 (10242 in full mode);
//! * `deform/recover_truncated_k<k>/5k`: 50 CG iterations of the matrix-free truncated recovery
//!   (k = 30, 60).
//!
//! `OPSURF_BENCH_QUICK=1` keeps the smaller sizes. Bases and operators are set up outside the
//! timed loops.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use opsurf_benches::bench_meshes;
use opsurf_fem_operators::MassKind;
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_reconstruct::deform::{
    FullOptions, ReducedOptions, TruncatedOptions, recover_full, recover_reduced, recover_truncated,
};
use opsurf_shape_diff::deform::project;
use opsurf_shape_diff::{BasisOperators, Deformable};
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};
use std::hint::black_box;

/// A smooth non-rigid field.
fn field(mesh: &TriMesh) -> Vec<[f64; 3]> {
    mesh.positions()
        .iter()
        .map(|&[x, y, z]| [0.1 * y * z, 0.2 * x * x - 0.1 * z, 0.05 * x * y + 0.1 * z * z])
        .collect()
}

fn basis(mesh: &TriMesh, k: usize) -> Basis {
    laplacian_basis(mesh, k, MassKind::Galerkin, &EigsOptions::default()).expect("basis").0
}

fn building(c: &mut Criterion) {
    let quick = std::env::var_os("OPSURF_BENCH_QUICK").is_some();
    let sizes: &[&str] = if quick { &["5k", "50k"] } else { &["5k", "50k", "200k"] };
    let mut group = c.benchmark_group("deform");
    group.sample_size(10);
    for (name, mesh) in bench_meshes().into_iter().filter(|(n, _)| sizes.contains(&n.as_str())) {
        let s = Deformable::from_mesh(&mesh).expect("benchmark mesh");
        let U = field(&mesh);
        group.bench_with_input(BenchmarkId::new("delta_U", &name), &(), |b, ()| {
            b.iter(|| black_box(s.infinitesimal(&U).expect("Δ_U").val()[0]));
        });
        if name == "5k" || !quick {
            let D = s.infinitesimal(&U).expect("Δ_U");
            let b60 = basis(&mesh, 60);
            for k in [30, 60] {
                let Phi = b60.Phi().subcols(0, k);
                group.bench_with_input(BenchmarkId::new(format!("project_k{k}"), &name), &(), |b, ()| {
                    b.iter(|| black_box(project(&D, Phi).expect("projection")[(1, 1)]));
                });
            }
        }
    }
    group.finish();
}

fn basis_operators(c: &mut Criterion) {
    let quick = std::env::var_os("OPSURF_BENCH_QUICK").is_some();
    let Some((_, mesh)) = bench_meshes().into_iter().find(|(n, _)| n == "5k") else { return };
    let s = Deformable::from_mesh(&mesh).expect("benchmark mesh");
    let b = basis(&mesh, 60);
    let mut group = c.benchmark_group("deform");
    group.sample_size(10);
    let pairs: &[(usize, usize)] =
        if quick { &[(20, 10), (40, 20)] } else { &[(20, 10), (40, 20), (60, 30)] };
    for &(k, q) in pairs {
        let (Phi, Psi) = (b.Phi().subcols(0, k), b.Phi().subcols(0, q));
        group.bench_with_input(BenchmarkId::new(format!("basis_ops_k{k}_q{q}"), "5k"), &(), |bch, ()| {
            bch.iter(|| black_box(BasisOperators::new(&s, Phi, Psi).expect("B_ic").all().len()));
        });
        // The reduced recovery from an exact operator of a field in span(Ψ).
        let B = BasisOperators::new(&s, Phi, Psi).expect("B_ic");
        let alpha = Mat::from_fn(q, 3, |i, c| ((i * 3 + c) as f64 * 0.37).sin());
        let D = B.apply(alpha.as_ref()).expect("Σ α B");
        let lambda = &b.evals()[..q];
        let rec = recover_reduced(B.all(), D.as_ref(), lambda, &ReducedOptions::default()).expect("recovery");
        assert!(rec.relative_residual < 1e-8, "checksum: residual {}", rec.relative_residual);
        group.bench_with_input(BenchmarkId::new(format!("recover_reduced_q{q}"), "5k"), &(), |bch, ()| {
            bch.iter(|| {
                black_box(
                    recover_reduced(B.all(), D.as_ref(), lambda, &ReducedOptions::default())
                        .expect("recovery")
                        .alpha[(0, 0)],
                )
            });
        });
    }
    // Truncated full-field recovery: 50 CG iterations (a fixed amount of work).
    let U = field(&mesh);
    let L = s.linear_map();
    let W = s.stiffness();
    for k in [30, 60] {
        let Phi = b.Phi().subcols(0, k);
        let D = project(&s.infinitesimal(&U).expect("Δ_U"), Phi).expect("projection");
        let options = TruncatedOptions { mu_smooth: 1e-4, max_iterations: 50, tol: 1e-300 };
        group.bench_with_input(BenchmarkId::new(format!("recover_truncated_k{k}"), "5k"), &(), |bch, ()| {
            bch.iter(|| {
                let (u, _) =
                    recover_truncated(L.as_ref(), W.symbolic(), Phi, D.as_ref(), Some(W.as_ref()), &options)
                        .expect("recovery");
                black_box(u[0][0])
            });
        });
    }
    group.finish();
}

fn full_recovery(c: &mut Criterion) {
    let quick = std::env::var_os("OPSURF_BENCH_QUICK").is_some();
    let levels: &[u32] = if quick { &[3, 4] } else { &[3, 4, 5] };
    let mut group = c.benchmark_group("deform");
    group.sample_size(10);
    for &level in levels {
        let mesh = perturbed_icosphere(level, 0.1, 3);
        let s = Deformable::from_mesh(&mesh).expect("mesh");
        let U = field(&mesh);
        let L = s.linear_map();
        let delta = s.values(&s.infinitesimal(&U).expect("Δ_U")).expect("values");
        let (_, info) =
            recover_full(L.as_ref(), s.positions(), &delta, None, &FullOptions::default()).expect("recovery");
        assert!(info.relative_residual < 1e-8, "checksum: residual {}", info.relative_residual);
        group.bench_with_input(BenchmarkId::new("recover_full", mesh.n_vertices()), &(), |b, ()| {
            b.iter(|| {
                let (u, _) = recover_full(L.as_ref(), s.positions(), &delta, None, &FullOptions::default())
                    .expect("recovery");
                black_box(u[0][0])
            });
        });
    }
    group.finish();
}

criterion_group!(benches, building, basis_operators, full_recovery);
criterion_main!(benches);
