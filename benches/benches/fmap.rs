//! The functional-map pipeline ([`opsurf_fmap::match_shapes`], default settings, those of
//! `opsurf match`: k = 100 bases, WKS 100, fit 30 × 30 with descriptor commutativity and the
//! orientation term, 10 fast ICP iterations (2000 farthest-point samples of shape 2 against
//! every vertex of shape 1), fast ZoomOut 30 → 100 step 5 on 500 samples) and its stages on
//! real pairs:
//!
//! | size | pair |
//! |---|---|
//! | `5k` | TOSCA remeshed `cat0` → `cat1` (about 5,000 vertices each) |
//! | `50k` | TOSCA hires `michael11` → `michael12` (52,565 vertices) |
//!
//! Benchmarks: `fmap_pipeline/<size>` (everything, bases included, as `opsurf match` without
//! the reverse map), `fmap_preprocess/<size>` (both bases and WKS), `fmap_fit/<size>` (the
//! estimation from given bases and descriptors, operators included: the dense solver),
//! `fmap_fit_operators/<size>` (its multiplication and orientation operators of both shapes,
//! k = 30 on every 5th WKS column), `fmap_fit_cg/<size>` (the same fit by matrix-free CG to
//! `1e-10`, for comparison with the dense solver),
//! `fmap_initial_point_map/<size>` (the point map of the fitted map), `fmap_icp/<size>` (fast
//! ICP from the fitted map, sampling and final dense point map included), `fmap_zoomout/<size>`
//! (fast ZoomOut 30 → 100 from the ICP map, sampling and final dense point map included).
//! In quick mode (`OPSURF_BENCH_QUICK`) only the 5k stages run. The meshes come from
//! `../shared/data`; without it nothing runs.
//!
//! `cargo xtask bench --peers` runs pyFM 1.3.1 on the same pairs with the same settings
//! (`xtask/peers/fmap.py`: K = 30, `w_dcomm = 1`, `w_orient = 1`, dense ICP 10 iterations,
//! dense ZoomOut 30 → 100 step 5 from the ICP map) and reports `fmap_<stage>` ratios.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::operators::{multiplication_operators, orientation_operators};
use opsurf_fmap::{
    FitConfig, FitSolver, FpsMetric, NoProgress, P2pMethod, PipelineConfig, ShapeBasis,
    farthest_point_sampling, fit_with_meshes, fmap_to_p2p, icp_sampled, match_shapes, zoomout_sampled,
};
use opsurf_spectral::descriptors::{WksSampling, wks_auto};
use opsurf_spectral::{EigsOptions, laplacian_basis};
use opsurf_test_support::shared_dir;
use std::hint::black_box;

const PAIRS: [(&str, &str, &str); 2] = [
    ("5k", "data/tosca/remeshed_5k/cat0.off", "data/tosca/remeshed_5k/cat1.off"),
    ("50k", "data/tosca/hires/michael11.off", "data/tosca/hires/michael12.off"),
];

fn fmap(c: &mut Criterion) {
    let Some(shared) = shared_dir() else {
        eprintln!("benches/fmap: no shared data directory, skipping");
        return;
    };
    let quick = std::env::var_os("OPSURF_BENCH_QUICK").is_some();
    let wanted = std::env::var("OPSURF_BENCH_SIZES").ok();
    let config = PipelineConfig::default();
    for (size, source, target) in PAIRS {
        if (quick && size != "5k")
            || wanted.as_deref().is_some_and(|w| !w.split(',').any(|s| s.trim() == size))
        {
            continue;
        }
        let (Ok(mesh_source), Ok(mesh_target)) =
            (opsurf_mesh_io::read(shared.join(source)), opsurf_mesh_io::read(shared.join(target)))
        else {
            eprintln!("benches/fmap: cannot read the {size} pair, skipping");
            continue;
        };
        // Shape 1 = TARGET, shape 2 = SOURCE, as `opsurf match`.
        let eigs = EigsOptions::default();
        let (b1, _) =
            laplacian_basis(&mesh_target, config.k_basis, MassKind::Lumped, &eigs).expect("basis 1");
        let (b2, _) =
            laplacian_basis(&mesh_source, config.k_basis, MassKind::Lumped, &eigs).expect("basis 2");
        let (A1, A2) = (mass(&mesh_target, MassKind::Lumped), mass(&mesh_source, MassKind::Lumped));
        let s1 = ShapeBasis::from_basis(&b1, A1.as_ref()).expect("shape basis 1");
        let s2 = ShapeBasis::from_basis(&b2, A2.as_ref()).expect("shape basis 2");
        let F1 = wks_auto(&b1.Lambda, b1.Phi(), 100, WksSampling::PyFm).expect("wks 1");
        let F2 = wks_auto(&b2.Lambda, b2.Phi(), 100, WksSampling::PyFm).expect("wks 2");
        let fit = || {
            fit_with_meshes(&s1, &s2, &mesh_target, &mesh_source, F1.as_ref(), F2.as_ref(), &config.fit)
                .expect("fit")
        };
        let (C_fit, _) = fit();
        let icp_config = config.icp.expect("default ICP");
        let n_icp = config.icp_samples.expect("default fast ICP");
        let every1: Vec<u32> = (0..mesh_target.n_vertices()).map(|v| v as u32).collect();
        let fast_icp = || {
            let q2 = farthest_point_sampling(&mesh_source, n_icp, FpsMetric::Euclidean, 0).expect("fps 2");
            icp_sampled(&C_fit, &s1, &s2, &every1, &q2, &icp_config).expect("icp")
        };
        let (C_icp, _, _) = fast_icp();
        let zo = config.zoomout.expect("default ZoomOut");
        let n_samples = config.zoomout_samples.expect("default fast ZoomOut");
        let fast_zoomout = || {
            let s_1 =
                farthest_point_sampling(&mesh_target, n_samples, FpsMetric::Euclidean, 0).expect("fps 1");
            let s_2 =
                farthest_point_sampling(&mesh_source, n_samples, FpsMetric::Euclidean, 0).expect("fps 2");
            zoomout_sampled(&C_icp, &s1, &s2, &s_1, &s_2, &zo).expect("zoomout")
        };
        // Checksum outside the timed loops: ZoomOut reaches 100 × 100 and maps every vertex.
        let (C, T, _) = fast_zoomout();
        assert_eq!((C.k1(), C.k2(), T.n2()), (100, 100, mesh_source.n_vertices()));

        let mut group = c.benchmark_group("fmap_preprocess");
        group.sample_size(10);
        group.bench_function(BenchmarkId::from_parameter(size), |b| {
            b.iter(|| {
                let (r1, r2) = rayon::join(
                    || {
                        laplacian_basis(&mesh_target, config.k_basis, MassKind::Lumped, &eigs)
                            .expect("basis 1")
                    },
                    || {
                        laplacian_basis(&mesh_source, config.k_basis, MassKind::Lumped, &eigs)
                            .expect("basis 2")
                    },
                );
                let (F1, F2) = rayon::join(
                    || wks_auto(&r1.0.Lambda, r1.0.Phi(), 100, WksSampling::PyFm).expect("wks 1"),
                    || wks_auto(&r2.0.Lambda, r2.0.Phi(), 100, WksSampling::PyFm).expect("wks 2"),
                );
                black_box((F1.nrows(), F2.nrows()))
            });
        });
        group.finish();
        let mut group = c.benchmark_group("fmap_fit");
        group.sample_size(10);
        group.bench_function(BenchmarkId::from_parameter(size), |b| {
            b.iter(|| black_box(fit().1.descriptor_energy));
        });
        group.finish();
        let stride = config.fit.operator_stride;
        let (k1, k2) = (config.fit.k1, config.fit.k2);
        let every = |F: &faer::Mat<f64>| {
            faer::Mat::from_fn(F.nrows(), F.ncols().div_ceil(stride), |i, c| F[(i, c * stride)])
        };
        let (G1, G2) = (every(&F1), every(&F2));
        let mut group = c.benchmark_group("fmap_fit_operators");
        group.sample_size(10);
        group.bench_function(BenchmarkId::from_parameter(size), |b| {
            b.iter(|| {
                let D1 = multiplication_operators(&s1, k1, G1.as_ref()).expect("D1");
                let D2 = multiplication_operators(&s2, k2, G2.as_ref()).expect("D2");
                let O1 = orientation_operators(&mesh_target, &s1, k1, G1.as_ref()).expect("O1");
                let O2 = orientation_operators(&mesh_source, &s2, k2, G2.as_ref()).expect("O2");
                black_box(D1.len() + D2.len() + O1.len() + O2.len())
            });
        });
        group.finish();
        let cg = FitConfig { solver: FitSolver::Cg, ..config.fit };
        let mut group = c.benchmark_group("fmap_fit_cg");
        group.sample_size(10);
        group.bench_function(BenchmarkId::from_parameter(size), |b| {
            b.iter(|| {
                let (_, info) =
                    fit_with_meshes(&s1, &s2, &mesh_target, &mesh_source, F1.as_ref(), F2.as_ref(), &cg)
                        .expect("fit (CG)");
                black_box(info.descriptor_energy)
            });
        });
        group.finish();
        let mut group = c.benchmark_group("fmap_initial_point_map");
        group.sample_size(10);
        group.bench_function(BenchmarkId::from_parameter(size), |b| {
            b.iter(|| black_box(fmap_to_p2p(&C_fit, &s1, &s2, P2pMethod::Standard).expect("p2p").n2()));
        });
        group.finish();
        let mut group = c.benchmark_group("fmap_icp");
        group.sample_size(10);
        group.bench_function(BenchmarkId::from_parameter(size), |b| {
            b.iter(|| black_box(fast_icp().2.final_energy));
        });
        group.finish();
        let mut group = c.benchmark_group("fmap_zoomout");
        group.sample_size(10);
        group.bench_function(BenchmarkId::from_parameter(size), |b| {
            b.iter(|| black_box(fast_zoomout().2.final_energy));
        });
        group.finish();
        if !quick {
            let mut group = c.benchmark_group("fmap_pipeline");
            group.sample_size(10);
            group.bench_function(BenchmarkId::from_parameter(size), |b| {
                b.iter(|| {
                    let r =
                        match_shapes(&mesh_target, &mesh_source, &config, &mut NoProgress).expect("pipeline");
                    black_box(r.info.timings.total)
                });
            });
            group.finish();
        }
    }
}

criterion_group!(benches, fmap);
criterion_main!(benches);
