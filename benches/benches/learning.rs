//! Supervised descriptor learning (opsurf-learning): `learning_loss_grad/<k>_<p>_<m>`, one
//! evaluation of the loss and its adjoint gradient over m pairs of k × k maps with p
//! descriptors, and `learning_train/<k>_<p>_<m>`, a training run (one restart, 50 projected
//! gradient iterations, no surrogate), and `learning_loss_grad_threads/<t>`, the evaluation of
//! `k30_p64_m8` (the verify sizes) in a rayon pool of t = 1 and 2 threads (the pairs, and the
//! rows within a pair, run in parallel). Reduced data are synthetic and deterministic
//! (`P1` pseudo-random, `X` a perturbed signed permutation-free diagonal, `P2 = X P1` plus
//! noise, Laplacian mask from `λ_i = i`), so no mesh is needed. Quick mode
//! (`OPSURF_BENCH_QUICK`) runs the smallest case of each.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use opsurf_learning::{Optimizer, PairProblem, TrainConfig, WeightedConfig, loss_and_gradient, train};
use std::hint::black_box;

fn hash(a: usize, b: usize, c: usize) -> f64 {
    let mut z = (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9)
        ^ (c as u64).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    z = z.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    z ^= z >> 32;
    (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

fn pairs(k: usize, p: usize, m: usize) -> Vec<PairProblem> {
    (0..m)
        .map(|s| {
            let P1 = Mat::from_fn(k, p, |i, q| hash(i, q, 1000 + s) / (1.0 + i as f64).sqrt());
            let X = Mat::from_fn(k, k, |i, j| {
                if i == j { if (i + s) % 3 == 0 { -1.0 } else { 1.0 } } else { 0.05 * hash(i, j, 2000 + s) }
            });
            let P2 = &X * &P1 + Mat::from_fn(k, p, |i, q| 0.02 * hash(i, q, 3000 + s));
            let mask = Mat::from_fn(k, k, |i, j| ((i as f64) - (j as f64)).powi(2) / (k * k * k) as f64);
            PairProblem { P1, P2, mask, first_entry: 1.0, X: Some(X) }
        })
        .collect()
}

fn learning(c: &mut Criterion) {
    let quick = std::env::var_os("OPSURF_BENCH_QUICK").is_some();
    let eval_cases: &[(usize, usize, usize)] = if quick {
        &[(30, 64, 4)]
    } else {
        &[(30, 64, 4), (50, 64, 4), (50, 256, 4), (50, 64, 16), (50, 256, 16)]
    };
    let mut group = c.benchmark_group("learning_loss_grad");
    group.sample_size(10);
    for &(k, p, m) in eval_cases {
        let data = pairs(k, p, m);
        let w = vec![1.0 / p as f64; p];
        let config = WeightedConfig::default();
        let check = loss_and_gradient(&data, &w, &config, 0.0).expect("loss");
        assert!(check.loss.is_finite() && check.gradient.iter().all(|g| g.is_finite()));
        group.bench_function(BenchmarkId::from_parameter(format!("k{k}_p{p}_m{m}")), |b| {
            b.iter(|| black_box(loss_and_gradient(&data, &w, &config, 0.0).expect("loss").loss));
        });
    }
    group.finish();
    let train_cases: &[(usize, usize, usize)] =
        if quick { &[(20, 32, 2)] } else { &[(20, 32, 2), (30, 64, 2), (30, 64, 8), (30, 128, 8)] };
    let mut group = c.benchmark_group("learning_train");
    group.sample_size(10);
    for &(k, p, m) in train_cases {
        let data = pairs(k, p, m);
        let config = TrainConfig {
            optimizer: Optimizer::ProjectedGradient,
            max_iterations: 50,
            restarts: 1,
            surrogate_init: false,
            tol: 0.0,
            ..TrainConfig::default()
        };
        group.bench_function(BenchmarkId::from_parameter(format!("k{k}_p{p}_m{m}")), |b| {
            b.iter(|| black_box(train(&data, &config).expect("train").1.final_loss));
        });
    }
    group.finish();
    let mut group = c.benchmark_group("learning_loss_grad_threads");
    group.sample_size(10);
    let data = pairs(30, 64, 8);
    let w = vec![1.0 / 64.0; 64];
    let config = WeightedConfig::default();
    let reference = loss_and_gradient(&data, &w, &config, 0.0).expect("loss");
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
        // Same result whatever the thread count (fixed-order sums).
        assert_eq!(pool.install(|| loss_and_gradient(&data, &w, &config, 0.0).expect("loss")), reference);
        group.bench_function(BenchmarkId::from_parameter(threads), |b| {
            b.iter(|| {
                pool.install(|| black_box(loss_and_gradient(&data, &w, &config, 0.0).expect("loss").loss))
            });
        });
    }
    group.finish();
}

criterion_group!(benches, learning);
criterion_main!(benches);
