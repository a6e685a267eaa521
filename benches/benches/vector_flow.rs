//! Vector-field flow (crate `opsurf-vector-flow`): one Gauss–Newton step of the optimal-flow
//! iteration (reduced step, exact advection of every image point, exact functional map of the
//! advected map), the advection of all points alone, and the precomputation of the reduced
//! operators `G_m`, versus the basis size k, the number of fields 2K and the mesh size.
//!
//! Meshes: the `5k` and `50k` benchmark tori (`OPSURF_BENCH_SIZES` restricts them); with
//! `OPSURF_BENCH_QUICK=1` only `5k` and the smallest (k, K). Setup (bases, fields, the
//! perturbed initial map) is not timed. The map is the identity of the torus moved by a smooth
//! random flow of the field basis; `C*` is the identity's functional map.
//!
//! `advect_threads/<mesh>/<n>` advects every point in a rayon pool of n = 1 and 2 threads
//! (points are independent; the result does not depend on the thread count, which is
//! asserted): the ratio of the two is the parallel speed-up.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use opsurf_benches::bench_meshes;
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::ShapeBasis;
use opsurf_spectral::{EigsOptions, laplacian_basis};
use opsurf_vector_flow::{
    AdvectConfig, FieldBasis, FieldBasisConfig, FlowConfig, FlowMesh, SurfaceMap, advect, advect_map,
    optimize_flow, smooth_random_coefficients, surface_map_fmap,
};
use std::hint::black_box;

fn vector_flow(c: &mut Criterion) {
    let quick = std::env::var("OPSURF_BENCH_QUICK").is_ok_and(|v| v == "1");
    let params: &[(usize, usize)] = if quick { &[(20, 10)] } else { &[(20, 10), (50, 10), (50, 25)] };
    let k_max = params.iter().map(|p| p.0.max(p.1 + 1)).max().unwrap_or(20);
    let mut group = c.benchmark_group("vector_flow");
    group.sample_size(10);
    for (name, tri) in bench_meshes() {
        if name != "5k" && (quick || name != "50k") {
            continue;
        }
        let mesh = FlowMesh::new(&tri).expect("torus is manifold");
        let (basis, _) =
            laplacian_basis(&tri, k_max, MassKind::Lumped, &EigsOptions::default()).expect("basis");
        let A = mass(&tri, MassKind::Lumped);
        let b = ShapeBasis::from_basis(&basis, A.as_ref()).expect("basis");
        let id = SurfaceMap::identity(&mesh).expect("identity");
        for &(k, K) in params {
            let config = FieldBasisConfig { n_eigen: K, ..FieldBasisConfig::default() };
            let label = format!("{name}/k{k}_K{K}");
            group.bench_function(BenchmarkId::new("field_basis", &label), |bench| {
                bench.iter(|| {
                    let f = FieldBasis::new(&mesh, basis.Phi(), &basis.Lambda, k, &config).expect("fields");
                    black_box(f.G(0)[(1, 1)])
                });
            });
            let fields = FieldBasis::new(&mesh, basis.Phi(), &basis.Lambda, k, &config).expect("fields");
            let field = fields.field(&mesh, &smooth_random_coefficients(&fields, 0.05, 3)).expect("field");
            let (start, info) =
                advect_map(&mesh, &field, &id, 1.0, &AdvectConfig::default()).expect("advect");
            assert!(info.total_crossings > 0, "{label}: the perturbation must move points");
            let C_star = surface_map_fmap(&id, &mesh, &b, &b, k, k).expect("fmap");
            let one_step = FlowConfig { max_iterations: 1, ..FlowConfig::default() };
            group.bench_function(BenchmarkId::new("gauss_newton_step", &label), |bench| {
                bench.iter(|| {
                    let (_, info) =
                        optimize_flow(&mesh, &fields, &b, &b, &C_star, &start, &one_step).expect("flow");
                    black_box(info.final_energy)
                });
            });
            group.bench_function(BenchmarkId::new("advect_all", &label), |bench| {
                bench.iter(|| {
                    let mut points = start.points().to_vec();
                    let info =
                        advect(&mesh, &field, &mut points, -1.0, &AdvectConfig::default()).expect("advect");
                    black_box(info.total_crossings)
                });
            });
        }
        // Parallel advection: the same field and points in pools of 1 and 2 threads.
        let config = FieldBasisConfig { n_eigen: 10, ..FieldBasisConfig::default() };
        let fields = FieldBasis::new(&mesh, basis.Phi(), &basis.Lambda, 20, &config).expect("fields");
        let field = fields.field(&mesh, &smooth_random_coefficients(&fields, 0.05, 3)).expect("field");
        let mut reference = None;
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
            let moved = pool
                .install(|| advect_map(&mesh, &field, &id, 1.0, &AdvectConfig::default()))
                .expect("advect");
            match &reference {
                None => reference = Some(moved.0),
                Some(r) => assert_eq!(r, &moved.0, "advection must not depend on the thread count"),
            }
            group.bench_function(BenchmarkId::new("advect_threads", format!("{name}/{threads}")), |bench| {
                bench.iter(|| {
                    pool.install(|| {
                        let mut points = id.points().to_vec();
                        let info = advect(&mesh, &field, &mut points, 1.0, &AdvectConfig::default())
                            .expect("advect");
                        black_box(info.total_crossings)
                    })
                });
            });
        }
    }
    group.finish();
}

criterion_group!(benches, vector_flow);
criterion_main!(benches);
