//! Spec §9 item 7: source-truncated recovery is exact iff k(k+1)/2 ≥ m (areas) and
//! k(k−1)/2 ≥ |E| (lengths); §3.5: source-and-target truncation converges to it.

#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

use faer::Mat;
use opsurf_fem_operators::{MassKind, mass, stiffness};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_reconstruct::{
    Error, Topology, TruncatedOptions, operators_from_fmap, recover_areas_truncated,
    recover_lengths_truncated, rustamov_to_l2, truncated_area_matrix, truncated_length_matrix,
    truncated_operators,
};
use opsurf_spectral::{EigsOptions, laplacian_basis};

fn deform(mesh: &TriMesh) -> TriMesh {
    let p = mesh
        .positions()
        .iter()
        .map(|&[x, y, z]| {
            let th = 0.6 * z;
            let (c, s) = (th.cos(), th.sin());
            [1.1 * (c * x - s * y), 0.9 * (s * x + c * y), 1.25 * z + 0.1 * x * x]
        })
        .collect();
    mesh.with_positions(p).unwrap()
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    let m = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / m
}

fn numerical_rank(B: &Mat<f64>) -> usize {
    let s = B.singular_values().unwrap();
    let smax = s.iter().cloned().fold(0.0, f64::max);
    s.iter().filter(|&&v| v > 1e-9 * smax).count()
}

fn fixture() -> (TriMesh, TriMesh, Topology, Mat<f64>) {
    let M = perturbed_icosphere(1, 0.15, 3);
    let N = deform(&M);
    let topo = Topology::new(M.n_vertices(), M.faces()).unwrap();
    let (basis, _) =
        laplacian_basis(&M, M.n_vertices(), MassKind::Galerkin, &EigsOptions::default()).unwrap();
    (M, N, topo, basis.Phi)
}

#[test]
fn area_threshold_k_k_plus_1_over_2_at_least_m() {
    let (M, N, topo, Phi) = fixture();
    let m = topo.n_faces();
    assert_eq!(m, 80);
    let a_true = topo.areas(N.positions());
    let A_N = mass(&N, MassKind::Galerkin);
    // k = 13: 91 ≥ 80 equations; k = 12: 78 < 80.
    for (k, exact) in [(13, true), (12, false)] {
        let Y = Phi.subcols(0, k);
        let V = Y.transpose() * (&A_N * Y);
        let B = truncated_area_matrix(&topo, Y).unwrap();
        assert_eq!(numerical_rank(&B), (k * (k + 1) / 2).min(m), "k = {k}");
        let rec = recover_areas_truncated(&topo, &M, Y, V.as_ref(), &TruncatedOptions::default()).unwrap();
        assert_eq!(rec.info.determined, exact);
        let err = max_rel(&rec.values, &a_true);
        if exact {
            assert!(err < 1e-9, "k = {k}: area error {err:e}, {:?}", rec.info.lsqr);
            assert!(rec.info.operator_residual < 1e-10);
        } else {
            assert!(err > 1e-4, "k = {k}: under-determined recovery cannot be exact ({err:e})");
            // The regularised answer still fits the data well and stays positive.
            assert!(rec.info.operator_residual < 1e-2, "{:e}", rec.info.operator_residual);
            assert!(rec.values.iter().all(|&a| a > 0.0));
        }
    }
}

#[test]
fn length_threshold_k_k_minus_1_over_2_at_least_edges() {
    let (M, N, topo, Phi) = fixture();
    let ne = topo.n_edges();
    assert_eq!(ne, 120);
    let a_true = topo.areas(N.positions());
    let x_true = topo.squared_lengths(N.positions());
    let W_N = stiffness(&N);
    // k = 16: 120 ≥ 120 informative equations; k = 15: 105 < 120.
    for (k, exact) in [(17, true), (16, true), (15, false)] {
        let Y = Phi.subcols(0, k);
        let R = Y.transpose() * (&W_N * Y);
        let G = truncated_length_matrix(&topo, Y, &a_true).unwrap();
        assert_eq!(numerical_rank(&G), (k * (k - 1) / 2).min(ne), "k = {k}");
        let rec = recover_lengths_truncated(&topo, &M, Y, &a_true, R.as_ref(), &TruncatedOptions::default())
            .unwrap();
        let err = max_rel(&rec.values, &x_true);
        if exact {
            assert!(err < 1e-8, "k = {k}: length error {err:e}, {:?}", rec.info.lsqr);
            assert!(rec.info.triangle_violations.is_empty());
        } else {
            assert!(err > 1e-4, "k = {k}: {err:e}");
        }
    }
}

#[test]
fn areas_then_lengths_from_recovered_areas() {
    let (M, N, topo, Phi) = fixture();
    let k = 20;
    let Y = Phi.subcols(0, k);
    let (V, R) = truncated_operators(&topo, N.positions(), 0.0, Y).unwrap();
    let ra = recover_areas_truncated(&topo, &M, Y, V.as_ref(), &TruncatedOptions::default()).unwrap();
    let rl = recover_lengths_truncated(&topo, &M, Y, &ra.values, R.as_ref(), &TruncatedOptions::default())
        .unwrap();
    assert!(max_rel(&ra.values, &topo.areas(N.positions())) < 1e-9);
    assert!(max_rel(&rl.values, &topo.squared_lengths(N.positions())) < 1e-8);
    // The scale s = area(N)/area(M) (φ₁ constant).
    let s = topo.areas(N.positions()).iter().sum::<f64>() / topo.areas(M.positions()).iter().sum::<f64>();
    assert!((ra.info.scale - s).abs() < 1e-10 * s);
}

#[test]
fn target_truncation_converges_to_source_truncation() {
    let (M, N, topo, Phi_M) = fixture();
    let n = M.n_vertices();
    let (bN, _) = laplacian_basis(&N, n, MassKind::Galerkin, &EigsOptions::default()).unwrap();
    let A_N = mass(&N, MassKind::Galerkin);
    let k_M = 13;
    let Y = Phi_M.subcols(0, k_M);
    let V_src = Y.transpose() * (&A_N * Y);
    let mut last = f64::INFINITY;
    for k_N in [13, 20, 30, n] {
        let PhiN = bN.Phi.subcols(0, k_N);
        let C = PhiN.transpose() * (&A_N * Y);
        let (V, R) = operators_from_fmap(C.as_ref(), &bN.Lambda[..k_N]).unwrap();
        let err = (&V - &V_src).norm_l2() / V_src.norm_l2();
        assert!(err <= last + 1e-14, "k_N = {k_N}: {err:e} after {last:e}");
        last = err;
        if k_N == n {
            assert!(err < 1e-12, "{err:e}");
            let rec =
                recover_areas_truncated(&topo, &M, Y, V.as_ref(), &TruncatedOptions::default()).unwrap();
            assert!(max_rel(&rec.values, &topo.areas(N.positions())) < 1e-9);
            // R = Cᵀ Λ_N C equals Yᵀ W_N Y at k_N = n.
            let R_src = Y.transpose() * (&stiffness(&N) * Y);
            assert!((&R - &R_src).norm_l2() < 1e-9 * R_src.norm_l2());
        }
    }
    // Rustamov's D_C = Λ_M⁺ R converts back to R row by row.
    let (bM, _) = laplacian_basis(&M, k_M, MassKind::Galerkin, &EigsOptions::default()).unwrap();
    let R_src = Y.transpose() * (&stiffness(&N) * Y);
    let D_C = Mat::from_fn(k_M, k_M, |i, j| if i == 0 { 0.0 } else { R_src[(i, j)] / bM.Lambda[i] });
    let back = rustamov_to_l2(D_C.as_ref(), &bM.Lambda).unwrap();
    assert!(
        (back.submatrix(1, 0, k_M - 1, k_M) - R_src.submatrix(1, 0, k_M - 1, k_M)).norm_l2()
            < 1e-10 * R_src.norm_l2()
    );
}

#[test]
fn truncated_input_errors() {
    let (M, _, topo, Phi) = fixture();
    let Y = Phi.subcols(0, 5);
    let bad = Mat::<f64>::zeros(4, 4);
    assert!(matches!(
        recover_areas_truncated(&topo, &M, Y, bad.as_ref(), &TruncatedOptions::default()),
        Err(Error::DimensionMismatch { .. })
    ));
    let mut V = Mat::<f64>::identity(5, 5);
    V[(1, 2)] = f64::INFINITY;
    assert!(matches!(
        recover_areas_truncated(&topo, &M, Y, V.as_ref(), &TruncatedOptions::default()),
        Err(Error::NonFinite { .. })
    ));
    let opts = TruncatedOptions { mu: Some(-1.0), ..TruncatedOptions::default() };
    assert!(matches!(
        recover_areas_truncated(&topo, &M, Y, Mat::<f64>::identity(5, 5).as_ref(), &opts),
        Err(Error::InvalidParameter { name: "mu", .. })
    ));
}
