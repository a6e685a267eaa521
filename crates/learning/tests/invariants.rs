//! The invariants of spec part 1 §4.7 and the contracts of the learning crate, on small
//! generated meshes (perturbed icospheres sharing one connectivity, so the ground truth is the
//! identity).

use faer::Mat;
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::{FitConfig, ShapeBasis, fit};
use opsurf_learning::{
    Correspondences, DescriptorRecipe, Error, LearnConfig, MatchOptions, Model, Optimizer, PairProblem,
    PreparedShape, TrainConfig, WeightedConfig, learn, loss_and_gradient, match_with_model, point_confidence,
    project_simplex, stable_subspace, surrogate_minimiser, train, weighted_fmap,
};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_spectral::EigsOptions;

const K: usize = 24;
const KF: usize = 12;

fn recipe() -> DescriptorRecipe {
    let m = perturbed_icosphere(2, 0.1, 0);
    let (b, _) = opsurf_spectral::laplacian_basis(&m, K, MassKind::Lumped, &EigsOptions::default()).unwrap();
    let area: f64 = mass(&m, MassKind::Lumped).val().iter().sum();
    DescriptorRecipe::from_spectrum(&b.Lambda, area, K, 8, 16).unwrap()
}

fn shape(mesh: &TriMesh, recipe: &DescriptorRecipe) -> PreparedShape {
    PreparedShape::new(mesh, K, recipe, &EigsOptions::default()).unwrap()
}

/// Reference (seed 0) and `n` training shapes (seeds 1..=n), identity ground truth.
fn setup(n: usize) -> (DescriptorRecipe, PreparedShape, Vec<PairProblem>) {
    let recipe = recipe();
    let r = shape(&perturbed_icosphere(2, 0.1, 0), &recipe);
    let gt = Correspondences::identity(r.n_vertices()).unwrap();
    let pairs = (1..=n as u64)
        .map(|s| {
            let si = shape(&perturbed_icosphere(2, 0.1, s), &recipe);
            PairProblem::new(&r, &si, KF, KF, Some(&gt)).unwrap()
        })
        .collect();
    (recipe, r, pairs)
}

fn interior_weights(p: usize) -> Vec<f64> {
    let raw: Vec<f64> = (0..p).map(|q| 1.0 + 0.7 * ((q as f64) * 1.37).sin()).collect();
    let s: f64 = raw.iter().sum();
    raw.iter().map(|x| x / s).collect()
}

#[test]
fn gradient_equals_central_differences() {
    let (_, _, pairs) = setup(2);
    let p = pairs[0].n_descriptors();
    let w = interior_weights(p);
    for (mu, rho) in [(1e-3, 0.0), (1e-2, 0.1), (0.0, 0.0)] {
        let config = WeightedConfig { mu, ridge: 1e-6 };
        let eval = loss_and_gradient(&pairs, &w, &config, rho).unwrap();
        let gmax = eval.gradient.iter().fold(0.0_f64, |m, g| m.max(g.abs()));
        assert!(gmax > 0.0);
        for q in 0..p {
            // Central differences with h = 1e-3 w_q: the truncation error O(h²) is ~1e-7
            // relative here, while smaller steps drown in the rounding of the solves.
            let h = 1e-3 * w[q];
            let (mut wp, mut wm) = (w.clone(), w.clone());
            wp[q] += h;
            wm[q] -= h;
            let lp = loss_and_gradient(&pairs, &wp, &config, rho).unwrap().loss;
            let lm = loss_and_gradient(&pairs, &wm, &config, rho).unwrap().loss;
            let fd = (lp - lm) / (2.0 * h);
            let rel = (fd - eval.gradient[q]).abs() / gmax;
            assert!(
                rel < 1e-5,
                "mu {mu}, rho {rho}, q {q}: adjoint {} vs fd {fd} (rel {rel:e})",
                eval.gradient[q]
            );
        }
    }
}

/// §4.7.1: descriptors exactly preserved by the ground truth (a vertex-permuted copy) give
/// L(w) = 0 and ∇L = 0 for every w > 0.
#[test]
fn preserved_descriptors_give_zero_loss_and_gradient() {
    let recipe = recipe();
    let m = perturbed_icosphere(2, 0.1, 3);
    let n = m.n_vertices();
    // Permutation y -> perm[y]: vertex y of the copy is vertex perm[y] of the original.
    let perm: Vec<u32> = (0..n as u32).map(|y| (y * 37 + 11) % n as u32).collect();
    assert_eq!(
        {
            let mut s = perm.clone();
            s.sort();
            s.dedup();
            s.len()
        },
        n
    );
    let mut inv = vec![0u32; n];
    for (y, &x) in perm.iter().enumerate() {
        inv[x as usize] = y as u32;
    }
    let positions: Vec<[f64; 3]> = perm.iter().map(|&x| m.positions()[x as usize]).collect();
    let faces: Vec<[u32; 3]> = m.faces().iter().map(|f| f.map(|v| inv[v as usize])).collect();
    let copy = TriMesh::new(positions, faces).unwrap();
    let (s1, s2) = (shape(&m, &recipe), shape(&copy, &recipe));
    let gt = Correspondences::from_rows(&perm, &(0..n as u32).collect::<Vec<_>>()).unwrap();
    let pair = PairProblem::new(&s1, &s2, KF, KF, Some(&gt)).unwrap();
    let p = pair.n_descriptors();
    let config = WeightedConfig { mu: 1e-3, ridge: 0.0 };
    for w in [vec![1.0 / p as f64; p], interior_weights(p)] {
        let eval = loss_and_gradient(std::slice::from_ref(&pair), &w, &config, 0.0).unwrap();
        assert!(eval.loss < 1e-16, "loss {}", eval.loss);
        let gmax = eval.gradient.iter().fold(0.0_f64, |m, g| m.max(g.abs()));
        assert!(gmax < 1e-8, "gradient {gmax}");
    }
}

/// §4.7.2: uniform weights give the unweighted closed-form map of the fmap crate.
#[test]
fn uniform_weights_give_the_unweighted_fit() {
    let recipe = recipe();
    let (m1, m2) = (perturbed_icosphere(2, 0.1, 0), perturbed_icosphere(2, 0.1, 5));
    let (s1, s2) = (shape(&m1, &recipe), shape(&m2, &recipe));
    let pair = PairProblem::new(&s1, &s2, KF, KF, None).unwrap();
    let p = pair.n_descriptors();
    let mu = 2e-3;
    let config = WeightedConfig { mu, ridge: 1e-8 };
    let C = weighted_fmap(&pair, &vec![1.0 / p as f64; p], &config).unwrap();
    let F1 = recipe.evaluate(&s1.basis.Lambda, s1.basis.Phi(), s1.area).unwrap();
    let F2 = recipe.evaluate(&s2.basis.Lambda, s2.basis.Phi(), s2.area).unwrap();
    let (b1, b2) = (
        ShapeBasis::from_basis(&s1.basis, s1.A.as_ref()).unwrap(),
        ShapeBasis::from_basis(&s2.basis, s2.A.as_ref()).unwrap(),
    );
    let fc = FitConfig {
        k1: KF,
        k2: KF,
        descriptor_weight: 1.0 / p as f64,
        laplacian_weight: mu,
        ridge: 1e-8,
        normalize_descriptors: true,
    };
    let (reference, _) = fit(&b1, &b2, F1.as_ref(), F2.as_ref(), &fc).unwrap();
    let R = reference.C_12();
    let scale =
        (0..KF).flat_map(|j| (0..KF).map(move |i| (i, j))).fold(0.0_f64, |m, (i, j)| m.max(R[(i, j)].abs()));
    for j in 0..KF {
        for i in 0..KF {
            assert!(
                (C[(i, j)] - R[(i, j)]).abs() < 1e-9 * scale,
                "({i},{j}): {} vs {}",
                C[(i, j)],
                R[(i, j)]
            );
        }
    }
}

/// §4.7.4: with μ = 0, L(s w) = L(w).
#[test]
fn loss_is_scale_invariant_without_laplacian_term() {
    let (_, _, pairs) = setup(2);
    let p = pairs[0].n_descriptors();
    let w = interior_weights(p);
    let config = WeightedConfig { mu: 0.0, ridge: 1e-6 };
    let l = loss_and_gradient(&pairs, &w, &config, 0.0).unwrap().loss;
    for s in [0.01, 3.7, 250.0] {
        let ws: Vec<f64> = w.iter().map(|x| x * s).collect();
        let ls = loss_and_gradient(&pairs, &ws, &config, 0.0).unwrap().loss;
        // Exact in exact arithmetic; the μ = 0 systems are ill-conditioned (p = 24 similar
        // descriptors), which amplifies rounding to ~1e-9 relative.
        assert!((ls - l).abs() <= 1e-8 * l, "s = {s}: {ls} vs {l}");
    }
    // With μ > 0 scaling matters (scaling w is rescaling μ).
    let config = WeightedConfig { mu: 1e-2, ridge: 1e-6 };
    let l = loss_and_gradient(&pairs, &w, &config, 0.0).unwrap().loss;
    let ws: Vec<f64> = w.iter().map(|x| x * 10.0).collect();
    let ls = loss_and_gradient(&pairs, &ws, &config, 0.0).unwrap().loss;
    assert!((ls - l).abs() > 1e-8 * l);
}

/// §4.7.5: Y orthonormal, ascending non-negative spectrum, and an exact null space is found.
/// A deterministic pseudo-random value in [−0.5, 0.5).
fn hash(a: usize, b: usize, c: usize) -> f64 {
    let mut z = (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9)
        ^ (c as u64 + 1).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    z = z.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    z ^= z >> 32;
    (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

#[test]
fn stable_subspace_contains_the_exact_null_space() {
    let k1 = 10;
    // Y0: 3 orthonormal directions (from a QR of a fixed matrix); residuals vanish on them.
    let B =
        Mat::from_fn(k1, 3, |i, j| ((i * 7 + j * 3) as f64 * 0.91).sin() + if i == j { 2.0 } else { 0.0 });
    let qr = B.qr();
    let Y0 = qr.compute_thin_Q();
    let proj = Mat::<f64>::identity(k1, k1) - &Y0 * Y0.transpose();
    let residuals: Vec<Mat<f64>> =
        (0..4).map(|s| Mat::from_fn(8, k1, |i, j| hash(i, j, s)) * &proj).collect();
    for d in [3, 5, 10] {
        let sub = stable_subspace(&residuals, d).unwrap();
        let YtY = sub.Y.transpose() * &sub.Y;
        for i in 0..d {
            for j in 0..d {
                let e = if i == j { 1.0 } else { 0.0 };
                assert!((YtY[(i, j)] - e).abs() < 1e-12);
            }
        }
        assert!(sub.error_spectrum.windows(2).all(|w| w[0] <= w[1]));
        assert!(sub.error_spectrum.iter().all(|&s| s >= 0.0));
        assert!(sub.error_spectrum[..3].iter().all(|&s| s < 1e-12));
        assert!(sub.error_spectrum[3] > 1e-3);
        // span Y0 ⊆ span Y: (I − Y Yᵀ) Y0 = 0.
        let out = &Y0 - &sub.Y * (sub.Y.transpose() * &Y0);
        let worst = (0..3)
            .flat_map(|j| (0..k1).map(move |i| (i, j)))
            .fold(0.0_f64, |m, (i, j)| m.max(out[(i, j)].abs()));
        assert!(worst < 1e-10, "d = {d}: {worst}");
    }
    assert!(matches!(stable_subspace(&residuals, 0), Err(Error::InvalidParameter { .. })));
    assert!(matches!(stable_subspace(&residuals, 11), Err(Error::InvalidParameter { .. })));
    assert!(matches!(stable_subspace(&[], 2), Err(Error::Empty { .. })));
}

#[test]
fn simplex_projection() {
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-15);
    assert!(close(&project_simplex(&[2.0, 0.0]), &[1.0, 0.0]));
    assert!(close(&project_simplex(&[0.5, 0.5, 0.5]), &[1.0 / 3.0; 3]));
    assert!(close(&project_simplex(&[0.2, 0.3, 0.5]), &[0.2, 0.3, 0.5]));
    assert!(close(&project_simplex(&[1.0, 0.5, -3.0]), &[0.75, 0.25, 0.0]));
    // KKT on a generic point: the result is the closest point among random simplex points.
    let v = [0.9, -0.2, 0.4, 0.35, 1.3];
    let w = project_simplex(&v);
    assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-14 && w.iter().all(|&x| x >= 0.0));
    let dist = |u: &[f64]| u.iter().zip(&v).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
    for t in 0..200 {
        let raw: Vec<f64> = (0..5).map(|q| (((t * 5 + q) as f64) * 2.39).sin().abs() + 1e-3).collect();
        let s: f64 = raw.iter().sum();
        let u: Vec<f64> = raw.iter().map(|x| x / s).collect();
        assert!(dist(&w) <= dist(&u) + 1e-15);
    }
}

#[test]
fn training_decreases_the_loss_deterministically() {
    let (_, _, pairs) = setup(2);
    for optimizer in [Optimizer::ProjectedGradient, Optimizer::MirrorDescent] {
        let config = TrainConfig { optimizer, max_iterations: 40, restarts: 2, ..TrainConfig::default() };
        let (w, info) = train(&pairs, &config).unwrap();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12 && w.iter().all(|&x| x >= 0.0));
        assert!(
            info.final_loss < info.uniform_loss,
            "{optimizer:?}: {} vs {}",
            info.final_loss,
            info.uniform_loss
        );
        for r in &info.restarts {
            assert!(r.loss_curve.windows(2).all(|c| c[1] <= c[0]), "loss curve not monotone");
        }
        let (w2, info2) = train(&pairs, &config).unwrap();
        assert_eq!(w, w2);
        assert_eq!(info, info2);
    }
    let s = surrogate_minimiser(&pairs, &WeightedConfig::default()).unwrap();
    assert!((s.iter().sum::<f64>() - 1.0).abs() < 1e-12 && s.iter().all(|&x| x >= 0.0));
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let (_, _, pairs) = setup(3);
    let w = interior_weights(pairs[0].n_descriptors());
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| loss_and_gradient(&pairs, &w, &WeightedConfig::default(), 0.0).unwrap())
    };
    assert_eq!(run(1), run(3));
}

#[test]
fn model_round_trip_and_matching() {
    let (recipe, r, pairs) = setup(2);
    let config = LearnConfig {
        train: TrainConfig { max_iterations: 30, restarts: 1, ..TrainConfig::default() },
        subspace_dim: Some(6),
    };
    let (model, _, sub) = learn(&pairs, Some(&r), &recipe, K, &config, &mut |_| {}).unwrap();
    let sub = sub.unwrap();
    assert_eq!(sub.dim(), 6);
    let back = Model::from_json(&model.to_json().unwrap()).unwrap();
    assert_eq!(back, model);
    // Confidence is in [0, 1], and 1 everywhere for the full space.
    let conf = point_confidence(r.basis.Phi(), sub.Y.as_ref()).unwrap();
    assert!(conf.iter().all(|&c| (0.0..=1.0).contains(&c)));
    let full = point_confidence(r.basis.Phi(), Mat::<f64>::identity(KF, KF).as_ref()).unwrap();
    assert!(full.iter().all(|&c| (c - 1.0).abs() < 1e-12));

    // Matching a new shape to the reference uses the subspace; another shape 1 falls back.
    let s = shape(&perturbed_icosphere(2, 0.1, 9), &recipe);
    let (T, info) = match_with_model(&model, &r, &s, &MatchOptions::default()).unwrap();
    assert!(info.subspace_used && info.subspace_fallback.is_none());
    assert_eq!(T.n2(), s.n_vertices());
    let (_, info) = match_with_model(&model, &s, &r, &MatchOptions::default()).unwrap();
    assert!(!info.subspace_used && info.subspace_fallback.is_some());

    // Broken files are errors naming the problem.
    let mut bad = model.clone();
    bad.weights.pop();
    assert!(matches!(Model::from_json(&bad.to_json().unwrap()), Err(Error::ModelFormat { .. })));
    let mut bad = model.clone();
    bad.format = "something".into();
    assert!(matches!(Model::from_json(&bad.to_json().unwrap()), Err(Error::ModelFormat { .. })));
    assert!(matches!(Model::from_json("{ not json"), Err(Error::ModelFormat { .. })));
    assert!(matches!(Model::load("/nonexistent/model.json"), Err(Error::Io { .. })));
}

#[test]
fn bad_inputs_are_errors() {
    let (recipe, r, pairs) = setup(1);
    let p = pairs[0].n_descriptors();
    let config = WeightedConfig::default();
    let mut w = vec![1.0 / p as f64; p];
    w[0] = -0.1;
    assert!(matches!(weighted_fmap(&pairs[0], &w, &config), Err(Error::NonFinite { .. })));
    w[0] = f64::NAN;
    assert!(matches!(weighted_fmap(&pairs[0], &w, &config), Err(Error::NonFinite { .. })));
    assert!(matches!(weighted_fmap(&pairs[0], &vec![0.0; p], &config), Err(Error::InvalidParameter { .. })));
    assert!(matches!(weighted_fmap(&pairs[0], &w[1..], &config), Err(Error::SizeMismatch { .. })));
    let bad = WeightedConfig { mu: -1.0, ..config };
    assert!(matches!(
        weighted_fmap(&pairs[0], &vec![1.0 / p as f64; p], &bad),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(PairProblem::new(&r, &r, K + 1, KF, None), Err(Error::InvalidParameter { .. })));
    let gt = Correspondences::from_rows(&[0, 1, 500], &[0, 1, 2]).unwrap();
    assert!(matches!(
        PairProblem::new(&r, &r, KF, KF, Some(&gt)),
        Err(Error::CorrespondenceOutOfRange { row: 2, vertex: 500, shape: 1, .. })
    ));
    let gt = Correspondences::from_rows(&[0, 1, 2], &[0, 1, 2]).unwrap();
    assert!(matches!(PairProblem::new(&r, &r, KF, KF, Some(&gt)), Err(Error::TooFewCorrespondences { .. })));
    assert!(matches!(Correspondences::from_rows(&[0], &[0, 1]), Err(Error::SizeMismatch { .. })));
    let no_gt = PairProblem::new(&r, &r, KF, KF, None).unwrap();
    assert!(matches!(
        loss_and_gradient(&[no_gt], &vec![1.0 / p as f64; p], &config, 0.0),
        Err(Error::Empty { .. })
    ));
    assert!(matches!(train(&[], &TrainConfig::default()), Err(Error::Empty { .. })));
    let mut bad_recipe = recipe.clone();
    bad_recipe.wks_sigma = 0.0;
    assert!(matches!(
        PreparedShape::new(&perturbed_icosphere(2, 0.1, 0), K, &bad_recipe, &EigsOptions::default()),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        PreparedShape::new(&perturbed_icosphere(2, 0.1, 0), 5, &recipe, &EigsOptions::default()),
        Err(Error::InvalidParameter { .. })
    ));
}
