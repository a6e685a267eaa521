//! The functional-map pipeline ([`opsurf_fmap::match_shapes`], default settings: k = 100 bases,
//! WKS 100, fit 50 × 50, ZoomOut 50 → 100 step 5) and its stages on real pairs:
//!
//! | size | pair |
//! |---|---|
//! | `5k` | TOSCA remeshed `cat0` → `cat1` (about 5,000 vertices each) |
//! | `50k` | TOSCA hires `michael11` → `michael12` (52,565 vertices) |
//!
//! Benchmarks: `fmap_pipeline/<size>` (everything, bases included), `fmap_fit/<size>` (the
//! estimation from given bases and descriptors), `fmap_zoomout/<size>` (ZoomOut 50 → 100 from the
//! fitted map, its final point map included). In quick mode (`OPSURF_BENCH_QUICK`) only the 5k
//! fit and ZoomOut run. The meshes come from `../shared/data`; without it nothing runs.
//!
//! `cargo xtask bench --peers` runs pyFM 1.3.1 on the same pairs with the same settings
//! (`xtask/peers/fmap.py`) and reports `fmap_<stage>` ratios.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::{NoProgress, PipelineConfig, ShapeBasis, fit, match_shapes, zoomout};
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
        if (quick && size != "5k") || wanted.as_deref().is_some_and(|w| !w.split(',').any(|s| s.trim() == size)) {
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
        let (b1, _) = laplacian_basis(&mesh_target, config.k_basis, MassKind::Lumped, &eigs).expect("basis 1");
        let (b2, _) = laplacian_basis(&mesh_source, config.k_basis, MassKind::Lumped, &eigs).expect("basis 2");
        let (A1, A2) = (mass(&mesh_target, MassKind::Lumped), mass(&mesh_source, MassKind::Lumped));
        let s1 = ShapeBasis::from_basis(&b1, A1.as_ref()).expect("shape basis 1");
        let s2 = ShapeBasis::from_basis(&b2, A2.as_ref()).expect("shape basis 2");
        let F1 = wks_auto(&b1.Lambda, b1.Phi(), 100, WksSampling::PyFm).expect("wks 1");
        let F2 = wks_auto(&b2.Lambda, b2.Phi(), 100, WksSampling::PyFm).expect("wks 2");
        let (C_fit, _) = fit(&s1, &s2, F1.as_ref(), F2.as_ref(), &config.fit).expect("fit");
        let zo = config.zoomout.expect("default ZoomOut");
        // Checksum outside the timed loops: ZoomOut reaches 100 × 100 and maps every vertex.
        let (C, T, _) = zoomout(&C_fit, &s1, &s2, &zo).expect("zoomout");
        assert_eq!((C.k1(), C.k2(), T.n2()), (100, 100, mesh_source.n_vertices()));

        let mut group = c.benchmark_group("fmap_fit");
        group.sample_size(10);
        group.bench_function(BenchmarkId::from_parameter(size), |b| {
            b.iter(|| black_box(fit(&s1, &s2, F1.as_ref(), F2.as_ref(), &config.fit).expect("fit").1.descriptor_energy));
        });
        group.finish();
        let mut group = c.benchmark_group("fmap_zoomout");
        group.sample_size(10);
        group.bench_function(BenchmarkId::from_parameter(size), |b| {
            b.iter(|| black_box(zoomout(&C_fit, &s1, &s2, &zo).expect("zoomout").2.final_energy));
        });
        group.finish();
        if !quick {
            let mut group = c.benchmark_group("fmap_pipeline");
            group.sample_size(10);
            group.bench_function(BenchmarkId::from_parameter(size), |b| {
                b.iter(|| {
                    let r = match_shapes(&mesh_target, &mesh_source, &config, &mut NoProgress).expect("pipeline");
                    black_box(r.info.timings.total)
                });
            });
            group.finish();
        }
    }
}

criterion_group!(benches, fmap);
criterion_main!(benches);
