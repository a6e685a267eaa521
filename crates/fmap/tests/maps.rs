//! End-to-end properties of the functional-map core: identity, permuted rigid copies,
//! standard vs adjoint conversion, closed form vs the full quadratic, ICP and ZoomOut fixed
//! points, and input errors.
#![allow(clippy::unwrap_used)]

use faer::linalg::solvers::Solve;
use faer::sparse::SparseColMat;
use faer::{Mat, MatRef};
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::{
    Error, FitConfig, FpsMetric, FunctionalMap, IcpConfig, P2pMethod, PointMap, ShapeBasis, ZoomOutConfig,
    farthest_point_sampling, fit, fmap_to_p2p, icp, icp_sampled, p2p_to_fmap, p2p_to_fmap_lstsq, zoomout,
};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};

struct Shape {
    basis: Basis,
    A: SparseColMat<usize, f64>,
}

impl Shape {
    fn new(mesh: &TriMesh, k: usize, kind: MassKind) -> Self {
        let (basis, _) = laplacian_basis(mesh, k, kind, &EigsOptions::default()).unwrap();
        Self { basis, A: mass(mesh, kind) }
    }
    fn view(&self) -> ShapeBasis<'_> {
        ShapeBasis::from_basis(&self.basis, self.A.as_ref()).unwrap()
    }
}

fn lcg(state: &mut u64) -> f64 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

/// A copy of `mesh` with vertices shuffled, rotated, translated and scaled by `scale`.
/// Returns the copy and the ground truth `T_21` (copy vertex y ↦ original vertex).
fn permuted_rigid_copy(mesh: &TriMesh, seed: u64, scale: f64) -> (TriMesh, Vec<u32>) {
    let n = mesh.n_vertices();
    let mut s = seed;
    let mut perm: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        let j = (lcg(&mut s) * (i + 1) as f64) as usize;
        perm.swap(i, j);
    }
    let mut inv = vec![0u32; n];
    for (y, &x) in perm.iter().enumerate() {
        inv[x as usize] = y as u32;
    }
    // A rotation about an oblique axis (Rodrigues), then a translation.
    let (a, b, c) = (0.3_f64, -0.5_f64, 0.8_f64);
    let norm = (a * a + b * b + c * c).sqrt();
    let (ux, uy, uz) = (a / norm, b / norm, c / norm);
    let (st, ct) = (1.1_f64.sin(), 1.1_f64.cos());
    let R = [
        [ct + ux * ux * (1.0 - ct), ux * uy * (1.0 - ct) - uz * st, ux * uz * (1.0 - ct) + uy * st],
        [uy * ux * (1.0 - ct) + uz * st, ct + uy * uy * (1.0 - ct), uy * uz * (1.0 - ct) - ux * st],
        [uz * ux * (1.0 - ct) - uy * st, uz * uy * (1.0 - ct) + ux * st, ct + uz * uz * (1.0 - ct)],
    ];
    let t = [2.0, -1.0, 0.5];
    let positions = perm
        .iter()
        .map(|&x| {
            let p = mesh.positions()[x as usize];
            let mut q = [0.0; 3];
            for r in 0..3 {
                q[r] = scale * (R[r][0] * p[0] + R[r][1] * p[1] + R[r][2] * p[2]) + t[r];
            }
            q
        })
        .collect();
    let faces = mesh.faces().iter().rev().map(|f| f.map(|v| inv[v as usize])).collect();
    (TriMesh::new(positions, faces).unwrap(), perm)
}

/// The smallest relative gap between consecutive eigenvalues 2..k.
fn min_relative_gap(Lambda: &[f64]) -> f64 {
    Lambda.windows(2).skip(1).map(|w| (w[1] - w[0]) / w[1]).fold(f64::INFINITY, f64::min)
}

fn max_abs(M: MatRef<'_, f64>, f: impl Fn(usize, usize, f64) -> f64) -> f64 {
    let mut m = 0.0_f64;
    for j in 0..M.ncols() {
        for i in 0..M.nrows() {
            m = m.max(f(i, j, M[(i, j)]).abs());
        }
    }
    m
}

/// `max |C − diag(sign(C_ii))|` and `max |CᵀC − I|`.
fn signed_identity_errors(C: MatRef<'_, f64>) -> (f64, f64) {
    let diag = max_abs(C, |i, j, v| if i == j { v.abs() - 1.0 } else { v });
    let CtC = C.transpose() * C;
    let orth = max_abs(CtC.as_ref(), |i, j, v| if i == j { v - 1.0 } else { v });
    (diag, orth)
}

#[test]
fn identity_map_round_trip() {
    let mesh = perturbed_icosphere(3, 0.2, 5);
    for kind in [MassKind::Lumped, MassKind::Galerkin] {
        let shape = Shape::new(&mesh, 30, kind);
        let b = shape.view();
        let id = PointMap::identity(mesh.n_vertices()).unwrap();
        let C = p2p_to_fmap(&id, &b, &b, 30, 30).unwrap();
        let err = max_abs(C.C_12(), |i, j, v| if i == j { v - 1.0 } else { v });
        assert!(err < 1e-10, "{kind:?}: C = Φᵀ A Φ differs from I by {err:e}");
        for method in [P2pMethod::Standard, P2pMethod::Adjoint] {
            let T = fmap_to_p2p(&FunctionalMap::identity(30).unwrap(), &b, &b, method).unwrap();
            assert_eq!(T, id, "{kind:?} {method:?}");
        }
        // The unweighted least squares on all vertices is exact for the identity as well, when
        // the target basis contains the source one (k2 ≥ k1): C = I_{k2 × k1}.
        let C = p2p_to_fmap_lstsq(&id, &b, &b, 25, 30, None).unwrap();
        assert_eq!((C.k2(), C.k1()), (30, 25));
        let err = max_abs(C.C_12(), |i, j, v| if i == j { v - 1.0 } else { v });
        assert!(err < 1e-10, "{kind:?}: least squares identity error {err:e}");
    }
}

#[test]
fn permuted_rigid_copy_gives_signed_identity_and_the_permutation() {
    let mesh = perturbed_icosphere(3, 0.3, 11);
    let (copy, gt) = permuted_rigid_copy(&mesh, 42, 1.0);
    let k = 30;
    let (s1, s2) = (Shape::new(&mesh, k, MassKind::Lumped), Shape::new(&copy, k, MassKind::Lumped));
    let gap = min_relative_gap(&s1.basis.Lambda);
    assert!(gap > 1e-3, "the test needs a simple spectrum; smallest relative gap {gap:e}");
    let (b1, b2) = (s1.view(), s2.view());
    let T_gt = PointMap::new(gt.clone(), mesh.n_vertices()).unwrap();
    let C = p2p_to_fmap(&T_gt, &b1, &b2, k, k).unwrap();
    let (diag, orth) = signed_identity_errors(C.C_12());
    assert!(diag < 1e-6 && orth < 1e-6, "C vs diag(±1): {diag:e}, CᵀC vs I: {orth:e}");
    for method in [P2pMethod::Standard, P2pMethod::Adjoint] {
        let T = fmap_to_p2p(&C, &b1, &b2, method).unwrap();
        assert_eq!(T.T_21(), &gt[..], "{method:?}: {} vertices differ", T.count_differences(&T_gt));
    }
    // The sub-sampled least squares on every 3rd vertex also recovers diag(±1).
    let samples: Vec<u32> = (0..copy.n_vertices() as u32).step_by(3).collect();
    let C_ls = p2p_to_fmap_lstsq(&T_gt, &b1, &b2, k, k, Some(&samples)).unwrap();
    let (diag, _) = signed_identity_errors(C_ls.C_12());
    assert!(diag < 1e-6, "least-squares C vs diag(±1): {diag:e}");
}

#[test]
fn standard_and_adjoint_agree_for_square_orthogonal_maps() {
    let mesh1 = perturbed_icosphere(3, 0.3, 1);
    let mesh2 = perturbed_icosphere(3, 0.25, 2);
    let k = 20;
    let (s1, s2) = (Shape::new(&mesh1, k, MassKind::Lumped), Shape::new(&mesh2, k, MassKind::Lumped));
    let mut s = 9;
    for _ in 0..3 {
        let X = Mat::from_fn(k, k, |_, _| lcg(&mut s) - 0.5);
        let Q = X.qr().compute_Q();
        let C = FunctionalMap::new(Q).unwrap();
        let T_std = fmap_to_p2p(&C, &s1.view(), &s2.view(), P2pMethod::Standard).unwrap();
        let T_adj = fmap_to_p2p(&C, &s1.view(), &s2.view(), P2pMethod::Adjoint).unwrap();
        assert_eq!(T_std, T_adj, "{} vertices differ", T_std.count_differences(&T_adj));
    }
}

/// Rebuilds `P = Φᵀ A normalize_A(F)` independently of the crate.
fn coefficients(shape: &Shape, k: usize, F: &Mat<f64>) -> Mat<f64> {
    let mut F = F.clone();
    opsurf_spectral::descriptors::normalize_columns(F.as_mut(), shape.A.as_ref()).unwrap();
    opsurf_spectral::projection::project(shape.basis.Phi.as_ref().subcols(0, k), shape.A.as_ref(), F.as_ref())
        .unwrap()
}

#[test]
fn closed_form_equals_the_minimiser_of_the_full_quadratic() {
    let mesh = perturbed_icosphere(2, 0.3, 3);
    let (copy, _) = permuted_rigid_copy(&mesh, 5, 1.5);
    let (k1, k2, p) = (9, 7, 12);
    let (s1, s2) = (Shape::new(&mesh, 12, MassKind::Lumped), Shape::new(&copy, 12, MassKind::Galerkin));
    let mut s = 77;
    let F1 = Mat::from_fn(mesh.n_vertices(), p, |_, _| lcg(&mut s));
    let F2 = Mat::from_fn(copy.n_vertices(), p, |_, _| lcg(&mut s));
    for (w_d, w_l, ridge) in [(1.0, 0.0, 0.0), (0.1, 1e-3, 0.0), (0.1, 0.5, 1e-6)] {
        let config = FitConfig {
            k1,
            k2,
            descriptor_weight: w_d,
            laplacian_weight: w_l,
            ridge,
            normalize_descriptors: true,
            ..FitConfig::default()
        };
        let (C, info) = fit(&s1.view(), &s2.view(), F1.as_ref(), F2.as_ref(), &config).unwrap();
        let C = C.C_12();
        // Fixed first column: C e_1 = s √(area2/area1) e_1, here s √(1.5²) = ±1.5.
        let a = (s2.view().area() / s1.view().area()).sqrt();
        assert!((a - 1.5).abs() < 1e-12);
        assert!((C[(0, 0)].abs() - a).abs() < 1e-14 && (1..k2).all(|i| C[(i, 0)] == 0.0));
        // Dense normal equations over the k2 (k1 − 1) free entries, column-major in (i, j ≥ 1).
        let P1 = coefficients(&s1, k1, &F1);
        let P2 = coefficients(&s2, k2, &F2);
        let mut M = Mat::from_fn(k2, k1, |i, j| (s2.basis.Lambda[i] - s1.basis.Lambda[j]).powi(2));
        let total: f64 = (0..k1).map(|j| M.col(j).iter().sum::<f64>()).sum();
        M = Mat::from_fn(k2, k1, |i, j| M[(i, j)] / total);
        let eps = info.ridge;
        let n_free = k2 * (k1 - 1);
        let idx = |i: usize, j: usize| (j - 1) * k2 + i;
        // Gradient of the quadratic part at unit matrices E_ab gives the Hessian's columns.
        let PP = &P1 * P1.transpose();
        let mut H = Mat::<f64>::zeros(n_free, n_free);
        for b in 1..k1 {
            for a_ in 0..k2 {
                // grad(E_ab) = w_d E_ab P1 P1ᵀ + w_l M ∘ E_ab + ε E_ab: row a_, entries (a_, j).
                for j in 1..k1 {
                    H[(idx(a_, j), idx(a_, b))] += w_d * PP[(b, j)];
                }
                H[(idx(a_, b), idx(a_, b))] += w_l * M[(a_, b)] + eps;
            }
        }
        // rhs = −grad of the energy at C0 (first column only, free entries zero).
        let mut C0 = Mat::<f64>::zeros(k2, k1);
        C0[(0, 0)] = C[(0, 0)];
        let R0 = &C0 * &P1 - &P2;
        let G0 = (&R0 * P1.transpose()) * w_d;
        let rhs = Mat::from_fn(n_free, 1, |r, _| {
            let (i, j) = (r % k2, r / k2 + 1);
            -G0[(i, j)]
        });
        let x = H.partial_piv_lu().solve(&rhs);
        let scale = max_abs(C, |_, _, v| v);
        let err = max_abs(C.submatrix(0, 1, k2, k1 - 1), |i, j, v| v - x[(idx(i, j + 1), 0)]);
        assert!(err < 1e-9 * scale, "w = ({w_d}, {w_l}, {ridge}): closed form vs dense solve {err:e}");
        // And the gradient vanishes at the closed form.
        let R = C * &P1 - &P2;
        let G = (&R * P1.transpose()) * w_d;
        let grad =
            max_abs(C.submatrix(0, 1, k2, k1 - 1), |i, j, v| G[(i, j + 1)] + (w_l * M[(i, j + 1)] + eps) * v);
        let gscale = max_abs(G0.as_ref(), |_, _, v| v);
        assert!(grad < 1e-10 * gscale, "gradient at the closed form {grad:e} (scale {gscale:e})");
        assert!(info.descriptor_energy >= 0.0 && info.laplacian_energy >= 0.0);
    }
}

#[test]
fn fit_recovers_an_isometric_copy_from_transported_descriptors() {
    let mesh = perturbed_icosphere(3, 0.3, 11);
    let (copy, gt) = permuted_rigid_copy(&mesh, 8, 1.0);
    let (k, p) = (20, 40);
    let (s1, s2) = (Shape::new(&mesh, k, MassKind::Lumped), Shape::new(&copy, k, MassKind::Lumped));
    let (b1, b2) = (s1.view(), s2.view());
    // Band-limited descriptors on shape 1, F1 = Φ1 R (plus a constant so no column is zero),
    // transported to shape 2 by the ground truth: F2 = Π_21 F1.
    let mut s = 31;
    let R = Mat::from_fn(k, p, |_, _| lcg(&mut s) - 0.5);
    let F1 = Mat::from_fn(mesh.n_vertices(), p, |x, c| {
        (0..k).map(|i| s1.basis.Phi[(x, i)] * R[(i, c)]).sum::<f64>()
    });
    let F2 = Mat::from_fn(copy.n_vertices(), p, |y, c| F1[(gt[y] as usize, c)]);
    let config = FitConfig { k1: k, k2: k, ..FitConfig::default() };
    let (C, info) = fit(&b1, &b2, F1.as_ref(), F2.as_ref(), &config).unwrap();
    assert!(info.constant_mode_deviation < 1e-8);
    let T_gt = PointMap::new(gt.clone(), mesh.n_vertices()).unwrap();
    let C_gt = p2p_to_fmap(&T_gt, &b1, &b2, k, k).unwrap();
    let err = max_abs(C.C_12(), |i, j, v| v - C_gt.C_12()[(i, j)]);
    assert!(err < 1e-5, "fitted C vs ground-truth C: {err:e}");
    let T = fmap_to_p2p(&C, &b1, &b2, P2pMethod::Standard).unwrap();
    assert_eq!(T.T_21(), &gt[..], "{} vertices differ", T.count_differences(&T_gt));
}

#[test]
fn icp_returns_to_the_ground_truth_from_a_perturbed_map() {
    let mesh = perturbed_icosphere(3, 0.3, 11);
    let (copy, gt) = permuted_rigid_copy(&mesh, 21, 1.0);
    let k = 20;
    let (s1, s2) = (Shape::new(&mesh, k, MassKind::Lumped), Shape::new(&copy, k, MassKind::Lumped));
    let (b1, b2) = (s1.view(), s2.view());
    let T_gt = PointMap::new(gt.clone(), mesh.n_vertices()).unwrap();
    let C_gt = p2p_to_fmap(&T_gt, &b1, &b2, k, k).unwrap();
    let mut s = 4;
    let noisy = Mat::from_fn(k, k, |i, j| C_gt.C_12()[(i, j)] + 0.05 * (lcg(&mut s) - 0.5));
    let (C, T, info) = icp(&FunctionalMap::new(noisy).unwrap(), &b1, &b2, &IcpConfig::default()).unwrap();
    assert_eq!(T.T_21(), &gt[..], "{} vertices differ", T.count_differences(&T_gt));
    let (diag, orth) = signed_identity_errors(C.C_12());
    assert!(diag < 1e-6 && orth < 1e-10, "{diag:e} {orth:e}");
    assert!(info.converged, "ICP did not converge: {:?}", info.iterations);
    assert!(info.final_energy <= info.iterations[0].energy);
}

/// Fast ICP on corresponding sample sets (every third vertex of the copy and their ground-truth
/// images) returns to the ground truth as dense ICP does; too few samples for k2, or a sample
/// that is not a vertex, are errors.
#[test]
fn sampled_icp_returns_to_the_ground_truth_from_a_perturbed_map() {
    let mesh = perturbed_icosphere(3, 0.3, 11);
    let (copy, gt) = permuted_rigid_copy(&mesh, 21, 1.0);
    let k = 20;
    let (s1, s2) = (Shape::new(&mesh, k, MassKind::Lumped), Shape::new(&copy, k, MassKind::Lumped));
    let (b1, b2) = (s1.view(), s2.view());
    let T_gt = PointMap::new(gt.clone(), mesh.n_vertices()).unwrap();
    let C_gt = p2p_to_fmap(&T_gt, &b1, &b2, k, k).unwrap();
    let mut s = 4;
    let noisy =
        FunctionalMap::new(Mat::from_fn(k, k, |i, j| C_gt.C_12()[(i, j)] + 0.05 * (lcg(&mut s) - 0.5)))
            .unwrap();
    let samples2: Vec<u32> = (0..copy.n_vertices() as u32).step_by(3).collect();
    let samples1: Vec<u32> = samples2.iter().map(|&y| gt[y as usize]).collect();
    let (C, T, info) = icp_sampled(&noisy, &b1, &b2, &samples1, &samples2, &IcpConfig::default()).unwrap();
    assert_eq!(T.T_21(), &gt[..], "{} vertices differ", T.count_differences(&T_gt));
    let (diag, orth) = signed_identity_errors(C.C_12());
    assert!(diag < 1e-6 && orth < 1e-10, "{diag:e} {orth:e}");
    assert!(info.converged, "sampled ICP did not converge: {:?}", info.iterations);
    assert!(info.iterations.last().unwrap().energy <= info.iterations[0].energy);
    let few = &samples2[..k - 1];
    assert!(matches!(
        icp_sampled(&noisy, &b1, &b2, &samples1, few, &IcpConfig::default()),
        Err(Error::TooFewSamples { .. })
    ));
    let outside = [mesh.n_vertices() as u32];
    assert!(matches!(
        icp_sampled(&noisy, &b1, &b2, &outside, &samples2, &IcpConfig::default()),
        Err(Error::SampleOutOfRange { .. })
    ));
}

/// The pipeline takes fast ICP's and fast ZoomOut's samples as prefixes of one run: farthest-
/// point sampling is incremental, so the first n of m ≥ n samples are the n-sample run.
#[test]
fn farthest_point_samples_are_prefixes_of_longer_runs() {
    let mesh = perturbed_icosphere(3, 0.3, 11);
    for metric in [FpsMetric::Euclidean, FpsMetric::EdgeGraph] {
        let long = farthest_point_sampling(&mesh, 300, metric, 0).unwrap();
        let short = farthest_point_sampling(&mesh, 50, metric, 0).unwrap();
        assert_eq!(&long[..50], &short[..]);
    }
}

#[test]
fn zoomout_from_the_ground_truth_is_a_fixed_point() {
    let mesh = perturbed_icosphere(3, 0.3, 11);
    let (copy, gt) = permuted_rigid_copy(&mesh, 99, 1.0);
    let (k0, k_max) = (8, 40);
    let (s1, s2) = (Shape::new(&mesh, k_max, MassKind::Lumped), Shape::new(&copy, k_max, MassKind::Lumped));
    let gap = min_relative_gap(&s1.basis.Lambda);
    assert!(gap > 1e-4, "the test needs a simple spectrum; smallest relative gap {gap:e}");
    let (b1, b2) = (s1.view(), s2.view());
    let T_gt = PointMap::new(gt.clone(), mesh.n_vertices()).unwrap();
    let C0 = p2p_to_fmap(&T_gt, &b1, &b2, k0, k0).unwrap();
    let config = ZoomOutConfig { k_max, step: 4, method: P2pMethod::Standard };
    let (C, T, info) = zoomout(&C0, &b1, &b2, &config).unwrap();
    assert_eq!(T.T_21(), &gt[..], "{} vertices differ", T.count_differences(&T_gt));
    assert_eq!((C.k1(), C.k2()), (k_max, k_max));
    let C_gt = p2p_to_fmap(&T_gt, &b1, &b2, k_max, k_max).unwrap();
    assert!(max_abs(C.C_12(), |i, j, v| v - C_gt.C_12()[(i, j)]) < 1e-14);
    let ks: Vec<usize> = info.iterations.iter().map(|it| it.k).collect();
    assert_eq!(ks, (0..8).map(|t| k0 + 4 * t).collect::<Vec<_>>());
    for (t, it) in info.iterations.iter().enumerate() {
        assert!(it.orthogonality_defect < 1e-10, "step {t}: defect {:e}", it.orthogonality_defect);
        assert_eq!(it.changed_vertices, if t == 0 { mesh.n_vertices() } else { 0 });
    }
    // A schedule whose last step is shorter (8 → 12 → 15) and the adjoint conversion.
    let config = ZoomOutConfig { k_max: 15, step: 4, method: P2pMethod::Adjoint };
    let (C, T, info) = zoomout(&C0, &b1, &b2, &config).unwrap();
    assert_eq!(info.iterations.iter().map(|it| it.k).collect::<Vec<_>>(), vec![8, 12]);
    assert_eq!((C.k1(), C.k2()), (15, 15));
    assert_eq!(T, T_gt);
}

#[test]
fn invalid_inputs_are_errors() {
    assert!(matches!(
        PointMap::new(vec![0, 5, 1], 3),
        Err(Error::IndexOutOfRange { vertex: 1, target: 5, n1: 3 })
    ));
    assert!(matches!(PointMap::new(vec![], 3), Err(Error::Empty { .. })));
    let mut C = Mat::<f64>::identity(3, 3);
    C[(2, 1)] = f64::NAN;
    assert!(matches!(FunctionalMap::new(C), Err(Error::NonFinite { what: "C_12", row: 2, col: 1, .. })));
    assert!(matches!(FunctionalMap::identity(0), Err(Error::Empty { .. })));

    let mesh = perturbed_icosphere(1, 0.2, 1);
    let shape = Shape::new(&mesh, 6, MassKind::Lumped);
    let b = shape.view();
    let n = mesh.n_vertices();
    let wrong = PointMap::identity(n - 1).unwrap();
    assert!(matches!(p2p_to_fmap(&wrong, &b, &b, 4, 4), Err(Error::ShapeMismatch { .. })));
    let id = PointMap::identity(n).unwrap();
    assert!(matches!(p2p_to_fmap(&id, &b, &b, 7, 4), Err(Error::BasisTooSmall { shape: 1, needed: 7, .. })));
    assert!(matches!(
        p2p_to_fmap_lstsq(&id, &b, &b, 4, 4, Some(&[0, 1])),
        Err(Error::TooFewSamples { samples: 2, k2: 4 })
    ));
    assert!(matches!(
        p2p_to_fmap_lstsq(&id, &b, &b, 4, 4, Some(&[0, 1, 2, 999])),
        Err(Error::SampleOutOfRange { sample: 999, .. })
    ));
    let rect = FunctionalMap::new(Mat::identity(4, 3)).unwrap();
    assert!(matches!(zoomout(&rect, &b, &b, &ZoomOutConfig::default()), Err(Error::BasisTooSmall { .. })));
    let shrink = ZoomOutConfig { k_max: 5, ..ZoomOutConfig::default() };
    let rows = opsurf_fmap::RectangularZoomOut { k2_max: 3, step2: 1 };
    assert!(matches!(
        opsurf_fmap::zoomout_rectangular(&rect, &b, &b, &shrink, &rows),
        Err(Error::InvalidParameter { name: "k2_max", .. })
    ));
    let sq = FunctionalMap::identity(4).unwrap();
    let config = ZoomOutConfig { k_max: 6, step: 0, ..ZoomOutConfig::default() };
    assert!(matches!(zoomout(&sq, &b, &b, &config), Err(Error::InvalidParameter { name: "step", .. })));
    let config = ZoomOutConfig { k_max: 8, step: 1, ..ZoomOutConfig::default() };
    assert!(matches!(zoomout(&sq, &b, &b, &config), Err(Error::BasisTooSmall { needed: 8, .. })));
    let F = Mat::<f64>::from_fn(n, 3, |i, j| (i * (j + 1)) as f64);
    let bad = FitConfig { k1: 4, k2: 4, descriptor_weight: -1.0, ..FitConfig::default() };
    assert!(matches!(
        fit(&b, &b, F.as_ref(), F.as_ref(), &bad),
        Err(Error::InvalidParameter { name: "descriptor_weight", .. })
    ));
    let zero = Mat::<f64>::zeros(n, 3);
    let config = FitConfig { k1: 4, k2: 4, ..FitConfig::default() };
    assert!(matches!(fit(&b, &b, zero.as_ref(), zero.as_ref(), &config), Err(Error::Descriptor(_))));
    let short = Mat::<f64>::zeros(n - 1, 3);
    assert!(matches!(fit(&b, &b, short.as_ref(), F.as_ref(), &config), Err(Error::ShapeMismatch { .. })));
    let mut nan_basis = shape.basis.Phi.clone();
    nan_basis[(3, 2)] = f64::INFINITY;
    assert!(matches!(
        ShapeBasis::new(nan_basis.as_ref(), &shape.basis.Lambda, shape.A.as_ref()),
        Err(Error::NonFinite { what: "Phi", row: 3, col: 2, .. })
    ));
}
