//! Spec §9 item 6: full-basis recovery of areas and squared lengths, and the octahedron's rank.

#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

use faer::Mat;
use faer::linalg::solvers::Solve;
use opsurf_fem_operators::{MassKind, mass, stiffness};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::{grid, octahedron, perturbed_icosphere};
use opsurf_reconstruct::{
    ConformalKind, Error, FullOperator, LsqOptions, RankPolicy, Topology, recover_areas, recover_lengths,
};
use opsurf_test_support::assert_close;

/// A smooth non-rigid deformation of `mesh` (twist about z, anisotropic scaling, bump).
fn deform(mesh: &TriMesh) -> TriMesh {
    let p = mesh
        .positions()
        .iter()
        .map(|&[x, y, z]| {
            let th = 0.6 * z;
            let (c, s) = (th.cos(), th.sin());
            let r = 1.0 + 0.15 * (2.0 * x).sin() * y;
            [r * (1.1 * (c * x - s * y)), r * (0.9 * (s * x + c * y)), 1.25 * z + 0.1 * x * x]
        })
        .collect();
    mesh.with_positions(p).unwrap()
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    let m = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / m
}

/// Dense `A⁻¹ S` for small meshes.
fn dense_operator(
    A: &faer::sparse::SparseColMat<usize, f64>,
    S: &faer::sparse::SparseColMat<usize, f64>,
) -> Mat<f64> {
    let Ad = A.to_dense();
    let Sd = S.to_dense();
    Ad.partial_piv_lu().solve(&Sd)
}

#[test]
fn areas_and_lengths_exact_on_perturbed_icospheres() {
    for (level, seed) in [(1, 3u64), (2, 7)] {
        let M = perturbed_icosphere(level, 0.15, seed);
        let N = deform(&M);
        let topo = Topology::new(M.n_vertices(), M.faces()).unwrap();
        let (A_M, A_N) = (mass(&M, MassKind::Galerkin), mass(&N, MassKind::Galerkin));
        let (W_M, W_N) = (stiffness(&M), stiffness(&N));
        let a_true = topo.areas(N.positions());
        let x_true = topo.squared_lengths(N.positions());
        // Sparse numerators and dense operators give the same answer.
        let V = dense_operator(&A_M, &A_N);
        let R = dense_operator(&A_M, &W_N);
        for op in [FullOperator::Numerator(A_N.as_ref()), FullOperator::Dense(V.as_ref())] {
            let rec = recover_areas(&topo, &M, op, &LsqOptions::default()).unwrap();
            assert_eq!(rec.info.null_dim, 0, "level {level}");
            // Icospheres have degree-5 vertices: the local solve applies to exact data.
            assert!(rec.info.local, "level {level}: {:?}", rec.info);
            let err = max_rel(&rec.areas, &a_true);
            assert!(err <= 1e-11, "level {level}: area error {err:e}");
            assert!(rec.non_positive.is_empty());
        }
        let rec_a =
            recover_areas(&topo, &M, FullOperator::Dense(V.as_ref()), &LsqOptions::default()).unwrap();
        for op in [FullOperator::Numerator(W_N.as_ref()), FullOperator::Dense(R.as_ref())] {
            let rec = recover_lengths(&topo, &M, &rec_a.areas, op, ConformalKind::L2, &LsqOptions::default())
                .unwrap();
            let err = max_rel(&rec.squared_lengths, &x_true);
            assert!(err <= 1e-11, "level {level}: length error {err:e}");
            assert!(rec.triangle_violations.is_empty());
            assert!(rec.heron_deviation < 1e-10, "heron {:e}", rec.heron_deviation);
        }
        // Rustamov's D_C = W_M⁺ W_N carries the same information (W_M D_C = W_N).
        if level == 1 {
            let Wd = W_M.to_dense();
            let n = M.n_vertices();
            let reg = &Wd + Mat::<f64>::from_fn(n, n, |_, _| 1.0 / n as f64);
            let P0 = Mat::<f64>::from_fn(n, n, |i, j| f64::from(u8::from(i == j)) - 1.0 / n as f64);
            // W⁺ = (W + 11ᵀ/n)⁻¹ − 11ᵀ/n; D_C = W⁺ W_N.
            let inv = reg.partial_piv_lu().solve(&P0);
            let D_C = &inv * W_N.to_dense();
            let rec = recover_lengths(
                &topo,
                &M,
                &rec_a.areas,
                FullOperator::Dense(D_C.as_ref()),
                ConformalKind::Rustamov,
                &LsqOptions::default(),
            )
            .unwrap();
            let err = max_rel(&rec.squared_lengths, &x_true);
            assert!(err <= 1e-11, "rustamov length error {err:e}");
        }
    }
}

#[test]
fn octahedron_area_system_has_rank_m_minus_one() {
    let M = octahedron();
    let topo = Topology::new(M.n_vertices(), M.faces()).unwrap();
    let N = deform(&M);
    let A_N = mass(&N, MassKind::Galerkin);
    let rec =
        recover_areas(&topo, &M, FullOperator::Numerator(A_N.as_ref()), &LsqOptions::default()).unwrap();
    assert_eq!(rec.info.null_dim, 1);
    // Every vertex has degree 4: no seed, so the local solve finds the 2-colouring's null
    // direction combinatorially and completes it by the prior.
    assert!(rec.info.local, "{:?}", rec.info);
    assert_eq!(topo.n_faces() - rec.info.null_dim, 7);
    // The null vector is the alternating face 2-colouring: |v_T| = 1/sqrt(8), B v = 0.
    let v = &rec.info.null_vectors[0];
    for &vt in v {
        assert!((vt.abs() - 1.0 / 8f64.sqrt()).abs() < 1e-8, "{v:?}");
    }
    // The regularised answer reproduces the operator exactly (residual ≈ 0) ...
    assert!(rec.info.relative_residual < 1e-13, "{:e}", rec.info.relative_residual);
    // ... and agrees with the truth up to the null direction.
    let a_true = topo.areas(N.positions());
    let d: Vec<f64> = rec.areas.iter().zip(&a_true).map(|(a, b)| a - b).collect();
    let c: f64 = d.iter().zip(v).map(|(a, b)| a * b).sum();
    let rest = d.iter().zip(v).map(|(a, b)| (a - c * b).abs()).fold(0.0, f64::max);
    assert!(rest < 1e-12, "{rest:e}");
    // With the error policy the rank deficiency is an error naming the system.
    let opts = LsqOptions { rank_policy: RankPolicy::Error, ..LsqOptions::default() };
    match recover_areas(&topo, &M, FullOperator::Numerator(A_N.as_ref()), &opts) {
        Err(Error::RankDeficient { system: "area", null_dim: 1, unknowns: 8, .. }) => {}
        other => panic!("expected a rank-deficiency error, got {other:?}"),
    }
}

#[test]
fn regular_grid_is_full_rank_despite_bipartite_dual() {
    for zigzag in [false, true] {
        let M = grid(4, 4, 1.0, 1.0, zigzag);
        let N = deform(&M);
        let topo = Topology::new(M.n_vertices(), M.faces()).unwrap();
        let A_N = mass(&N, MassKind::Galerkin);
        let rec =
            recover_areas(&topo, &M, FullOperator::Numerator(A_N.as_ref()), &LsqOptions::default()).unwrap();
        assert_eq!(rec.info.null_dim, 0, "zigzag {zigzag}");
        let err = max_rel(&rec.areas, &topo.areas(N.positions()));
        assert!(err < 1e-11, "{err:e}");
        let W_N = stiffness(&N);
        let rl = recover_lengths(
            &topo,
            &M,
            &rec.areas,
            FullOperator::Numerator(W_N.as_ref()),
            ConformalKind::L2,
            &LsqOptions::default(),
        )
        .unwrap();
        let err = max_rel(&rl.squared_lengths, &topo.squared_lengths(N.positions()));
        assert!(
            err < 1e-10,
            "grid zigzag {zigzag}: length error {err:e} {:?}",
            (rl.info.null_dim, rl.info.sigma_ratio, rl.info.relative_residual)
        );
    }
}

#[test]
fn bad_inputs_are_errors() {
    let M = perturbed_icosphere(1, 0.1, 1);
    let topo = Topology::new(M.n_vertices(), M.faces()).unwrap();
    let small = Mat::<f64>::zeros(3, 3);
    assert!(matches!(
        recover_areas(&topo, &M, FullOperator::Dense(small.as_ref()), &LsqOptions::default()),
        Err(Error::DimensionMismatch { .. })
    ));
    let n = M.n_vertices();
    let mut V = Mat::<f64>::identity(n, n);
    V[(2, 5)] = f64::NAN;
    assert!(matches!(
        recover_areas(&topo, &M, FullOperator::Dense(V.as_ref()), &LsqOptions::default()),
        Err(Error::NonFinite { index, .. }) if index == 2 * n + 5
    ));
    assert!(matches!(
        recover_lengths(
            &topo,
            &M,
            &[1.0; 3],
            FullOperator::Dense(V.as_ref()),
            ConformalKind::L2,
            &LsqOptions::default()
        ),
        Err(Error::DimensionMismatch { .. })
    ));
    // A non-manifold edge is named.
    let bad = [[0u32, 1, 2], [1, 0, 3], [0, 1, 4]];
    assert!(matches!(Topology::new(5, &bad), Err(Error::NonManifoldEdge { i: 0, j: 1, count: 3 })));
}

/// This crate's [`Topology`] and `opsurf_shape_diff::Topology` number edges, face edges and
/// geometry alike (closed and open meshes), so vectors indexed by one are indexed by the other.
#[test]
fn topology_agrees_with_shape_diffs() {
    for mesh in [perturbed_icosphere(2, 0.1, 4), grid(5, 3, 1.0, 0.6, true)] {
        let p = mesh.positions();
        let ours = Topology::new(mesh.n_vertices(), mesh.faces()).unwrap();
        let theirs = opsurf_shape_diff::Topology::new(mesh.n_vertices(), mesh.faces().to_vec()).unwrap();
        assert_eq!(ours.edges(), theirs.edges());
        assert_eq!(ours.face_edges(), theirs.face_edges());
        let x = ours.squared_lengths(p);
        assert_close(&x, &theirs.squared_lengths(p).unwrap(), 1e-14, "squared lengths");
        assert_close(&ours.areas(p), &theirs.areas(p).unwrap(), 1e-14, "areas");
        let heron: Vec<f64> = ours.heron_areas(&x).into_iter().map(Option::unwrap).collect();
        assert_close(&heron, &theirs.heron_areas(&x).unwrap(), 1e-12, "Heron areas");
    }
}

#[test]
fn local_area_solve_matches_the_least_squares_and_noise_falls_back() {
    let M = perturbed_icosphere(3, 0.2, 5);
    let N = deform(&M);
    let topo = Topology::new(M.n_vertices(), M.faces()).unwrap();
    let A_N = mass(&N, MassKind::Galerkin);
    let a_true = topo.areas(N.positions());
    let local =
        recover_areas(&topo, &M, FullOperator::Numerator(A_N.as_ref()), &LsqOptions::default()).unwrap();
    assert!(local.info.local && local.info.refinements == 0);
    assert!(local.info.relative_residual < 1e-14, "{:e}", local.info.relative_residual);
    assert!(max_rel(&local.areas, &a_true) < 1e-13, "{:e}", max_rel(&local.areas, &a_true));
    // A perturbation of one off-diagonal pair makes the data inconsistent: the sparse least
    // squares take over and return the least-squares answer, close to the truth.
    let mut noisy = A_N.to_dense();
    let (i, j) = (topo.edges()[17][0] as usize, topo.edges()[17][1] as usize);
    noisy[(i, j)] *= 1.0 + 1e-6;
    noisy[(j, i)] *= 1.0 + 1e-6;
    let A_noisy = faer::sparse::SparseColMat::<usize, f64>::try_new_from_triplets(
        M.n_vertices(),
        M.n_vertices(),
        &(0..M.n_vertices())
            .flat_map(|c| (0..M.n_vertices()).map(move |r| (r, c)))
            .filter(|&(r, c)| noisy[(r, c)] != 0.0)
            .map(|(r, c)| faer::sparse::Triplet::new(r, c, noisy[(r, c)]))
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let lsq =
        recover_areas(&topo, &M, FullOperator::Numerator(A_noisy.as_ref()), &LsqOptions::default()).unwrap();
    assert!(!lsq.info.local, "{:?}", lsq.info);
    assert!(lsq.info.relative_residual > 1e-12 && lsq.info.relative_residual < 1e-6);
    assert!(max_rel(&lsq.areas, &a_true) < 1e-5, "{:e}", max_rel(&lsq.areas, &a_true));
}

#[test]
fn regular_torus_has_the_two_colouring_null_direction() {
    // Every vertex of the regular torus has degree 6 and its faces are 2-colourable: the area
    // system has one null direction (the benchmark torus' 7e-5 area error is that direction,
    // completed by the prior).
    let M = opsurf_mesh_io::generate::torus(1.0, 0.4, 12, 8);
    let N = deform(&M);
    let topo = Topology::new(M.n_vertices(), M.faces()).unwrap();
    let A_N = mass(&N, MassKind::Galerkin);
    let rec =
        recover_areas(&topo, &M, FullOperator::Numerator(A_N.as_ref()), &LsqOptions::default()).unwrap();
    assert!(rec.info.local && rec.info.null_dim == 1, "{:?}", rec.info.null_dim);
    assert!(rec.info.relative_residual < 1e-14, "{:e}", rec.info.relative_residual);
    let z = &rec.info.null_vectors[0];
    let a_true = topo.areas(N.positions());
    let d: Vec<f64> = rec.areas.iter().zip(&a_true).map(|(a, b)| a - b).collect();
    let c: f64 = d.iter().zip(z).map(|(a, b)| a * b).sum();
    let rest = d.iter().zip(z).map(|(a, b)| (a - c * b).abs()).fold(0.0, f64::max);
    assert!(rest < 1e-14, "{rest:e}");
    // z is a null vector of the whole system: the mass of the areas a + z equals that of a.
    let shifted: Vec<f64> = rec.areas.iter().zip(z).map(|(a, b)| a + 0.1 * b).collect();
    let (A1, A2) = (mass_of(&topo, &rec.areas), mass_of(&topo, &shifted));
    assert!(A1.iter().zip(&A2).all(|(x, y)| (x - y).abs() < 1e-15), "not a null direction");
}

/// The FEM mass entries (diagonal, then edges) of per-face areas.
fn mass_of(topo: &Topology, a: &[f64]) -> Vec<f64> {
    let mut diag = vec![0.0; topo.n_vertices()];
    for (t, f) in topo.faces().iter().enumerate() {
        for &v in f {
            diag[v as usize] += a[t] / 6.0;
        }
    }
    let off = topo.edge_faces().iter().map(|ef| {
        ef.iter().filter(|&&t| t != opsurf_reconstruct::NO_FACE).map(|&t| a[t as usize] / 12.0).sum::<f64>()
    });
    diag.into_iter().chain(off).collect()
}
