//! The Laplace–Beltrami basis: `eigs_k100/<size>`, the 100 smallest eigenpairs of
//! `W φ = λ A φ` with the lumped mass (default options: shift-invert block Lanczos, one thread),
//! at 5k and 50k vertices (the tori of `benches/lib.rs`); 5k only in quick mode
//! (`OPSURF_BENCH_QUICK` set by `cargo xtask bench --quick`: ten 50k solves take minutes).
//! `eigs_k100_2threads/<size>` is the same solve with `Par::rayon(2)` (the solver must never be
//! slower with more threads). Operator assembly is not timed.
//!
//! `cargo xtask bench --peers` times scipy's `eigsh` (shift-invert, σ = −0.01, as pyFM) on the
//! same meshes next to it.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Par;
use opsurf_benches::bench_meshes;
use opsurf_fem_operators::{MassKind, mass, stiffness};
use opsurf_spectral::{EigsOptions, Mass, eigs};
use std::hint::black_box;

/// Sizes of the eigensolver benchmarks (200k is left to the peers' baselines: minutes per solve).
const SIZES: [&str; 2] = ["5k", "50k"];
const K: usize = 100;

fn spectral(c: &mut Criterion) {
    let mut group = c.benchmark_group(format!("eigs_k{K}"));
    group.sample_size(10);
    let quick = std::env::var_os("OPSURF_BENCH_QUICK").is_some();
    let sizes: &[&str] = if quick { &SIZES[..1] } else { &SIZES };
    let mut meshes = Vec::new();
    for (name, mesh) in bench_meshes().into_iter().filter(|(n, _)| sizes.contains(&n.as_str())) {
        let W = stiffness(&mesh);
        let A = mass(&mesh, MassKind::Lumped);
        let d: Vec<f64> = (0..mesh.n_vertices())
            .map(|j| {
                let A = A.as_ref();
                A.row_idx_of_col(j).zip(A.val_of_col(j)).filter(|&(i, _)| i == j).map(|(_, &v)| v).sum()
            })
            .collect();
        let options = EigsOptions::default();
        // Checksum, asserted once outside the timed loop: λ_1 ≈ 0 and ascending.
        let (basis, _) = eigs(W.as_ref(), Mass::Diagonal(&d), K, &options).expect("eigs converges");
        assert!(basis.Lambda[0].abs() < 1e-8 * basis.Lambda[K - 1], "{name}: λ_1 = {}", basis.Lambda[0]);
        assert!(basis.Lambda.windows(2).all(|w| w[0] <= w[1]), "{name}: not ascending");
        group.bench_function(BenchmarkId::from_parameter(&name), |b| {
            b.iter(|| {
                let (basis, _) = eigs(W.as_ref(), Mass::Diagonal(&d), K, &options).expect("eigs converges");
                black_box(basis.Lambda[K - 1])
            });
        });
        meshes.push((name, W, d));
    }
    group.finish();
    let mut group = c.benchmark_group(format!("eigs_k{K}_2threads"));
    group.sample_size(10);
    let options = EigsOptions { par: Par::rayon(2), ..EigsOptions::default() };
    for (name, W, d) in &meshes {
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| {
                let (basis, _) = eigs(W.as_ref(), Mass::Diagonal(d), K, &options).expect("eigs converges");
                black_box(basis.Lambda[K - 1])
            });
        });
    }
    group.finish();
}

criterion_group!(benches, spectral);
criterion_main!(benches);
