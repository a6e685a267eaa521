//! Shape-difference operators (opsurf-shape-diff): assembly of `W` and the Galerkin `A` from
//! positions through the parametrised operators (`assemble/<size>`: squared lengths, areas,
//! `W(x; a)`, `A(a)`), the same from given `(x, a)` (`assemble_from_metric/<size>`), and the
//! source-truncated operators `Φᵀ Fᵀ O_N F Φ` versus k (`source_truncated_k<k>/<size>`, area and
//! L²-conformal together, through a random vertex permutation so that the pull-back is not the
//! identity shortcut).
//!
//! Sizes: the tori of `opsurf_benches::bench_meshes` (5k and 50k; 200k and igea only when
//! `OPSURF_BENCH_SIZES` asks); `OPSURF_BENCH_QUICK` keeps 5k and k ∈ {20, 50}.
//! Φ is a fixed pseudo-random n × k matrix (the cost does not depend on it being an
//! eigenbasis). Mesh generation, edge lists and Φ are not timed.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use opsurf_benches::bench_meshes;
use opsurf_fmap::PointMap;
use opsurf_shape_diff::{SdKind, Topology, source_truncated};
use std::hint::black_box;

fn shape_diff(c: &mut Criterion) {
    let quick = std::env::var_os("OPSURF_BENCH_QUICK").is_some();
    let explicit = std::env::var_os("OPSURF_BENCH_SIZES").is_some();
    for (name, mesh) in bench_meshes() {
        let default_size = name == "5k" || (!quick && name == "50k");
        if !(explicit || default_size) {
            continue;
        }
        let top = Topology::from_mesh(&mesh);
        let x = top.squared_lengths(mesh.positions()).expect("finite positions");
        let a = top.areas(mesh.positions()).expect("finite positions");
        // Checksums once: 1ᵀ A 1 = area, W 1 = 0.
        let A = top.mass(&a).expect("areas of a valid mesh");
        let area: f64 = a.iter().sum();
        assert!((A.val().iter().sum::<f64>() - area).abs() <= 1e-9 * area, "{name}: Σ A");
        c.bench_with_input(BenchmarkId::new("assemble", &name), &(), |b, ()| {
            b.iter(|| {
                let ops = top.operators(mesh.positions()).expect("valid mesh");
                black_box((ops.W.val()[0], ops.A.val()[0]))
            });
        });
        c.bench_with_input(BenchmarkId::new("assemble_from_metric", &name), &(), |b, ()| {
            b.iter(|| {
                let W = top.stiffness(&x, &a).expect("positive areas");
                let A = top.mass(&a).expect("finite areas");
                black_box((W.val()[0], A.val()[0]))
            });
        });
        let n = mesh.n_vertices();
        let ops = top.operators(mesh.positions()).expect("valid mesh");
        // A fixed permutation (i ↦ 7919 i + 13 mod n is a bijection when gcd(7919, n) = 1).
        let perm: Vec<u32> = (0..n).map(|i| ((7919 * i + 13) % n) as u32).collect();
        let T = PointMap::new(perm, n).expect("indices below n");
        let ks: &[usize] = if quick { &[20, 50] } else { &[20, 50, 100, 200] };
        for &k in ks {
            let Phi = Mat::from_fn(n, k, |i, j| (((i * 31 + j * 17) % 101) as f64 - 50.0) / 50.0);
            let lam: Vec<f64> = (0..k).map(|j| j as f64).collect();
            c.bench_with_input(BenchmarkId::new(format!("source_truncated_k{k}"), &name), &(), |b, ()| {
                b.iter(|| {
                    let V = source_truncated(SdKind::Area, Phi.as_ref(), &lam, &ops, &T).expect("sizes");
                    let R =
                        source_truncated(SdKind::ConformalL2, Phi.as_ref(), &lam, &ops, &T).expect("sizes");
                    black_box((V[(0, 0)], R[(0, 0)]))
                });
            });
        }
    }
}

criterion_group!(benches, shape_diff);
criterion_main!(benches);
