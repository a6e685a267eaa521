//! Spec part 2 §9 items 1–3: the parametrised operators and the identity / rigid / scaling
//! invariants of the shape differences, in the full basis and in reduced bases.
#![allow(clippy::unwrap_used)]

mod common;

use common::{deform, dense, fixtures, max_diff, rand01, rigid};
use faer::Mat;
use opsurf_fem_operators::{MassKind, face_areas, mass, stiffness};
use opsurf_fmap::{PointMap, ShapeBasis, p2p_to_fmap};
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_shape_diff::{
    Error, FullShapeDifference, SdKind, SurfaceOperators, Topology, full_basis, identity_expectation,
    reduced, source_truncated,
};
use opsurf_spectral::{EigsOptions, laplacian_basis};

fn triplets(S: &faer::sparse::SparseColMat<usize, f64>) -> Vec<(usize, usize, f64)> {
    S.triplet_iter().map(|t| (t.row, t.col, *t.val)).collect()
}

/// §9.1: W(x(X), a(X)) is the cotangent W, A(a(X)) the Galerkin mass; W·1 = 0, 1ᵀA1 = area.
#[test]
fn parametrised_operators_match_fem_operators() {
    for (name, mesh) in fixtures() {
        let top = Topology::from_mesh(&mesh);
        let x = top.squared_lengths(mesh.positions()).unwrap();
        let a = top.areas(mesh.positions()).unwrap();
        let W = top.stiffness(&x, &a).unwrap();
        let A = top.mass(&a).unwrap();
        let (dw, _) = opsurf_test_support::sparse_max_rel_diff(triplets(&W), triplets(&stiffness(&mesh)));
        let (da, _) = opsurf_test_support::sparse_max_rel_diff(
            triplets(&A),
            triplets(&mass(&mesh, MassKind::Galerkin)),
        );
        assert!(dw <= 1e-12, "{name}: W differs by {dw:e}");
        assert!(da <= 1e-12, "{name}: A differs by {da:e}");
        let n = mesh.n_vertices();
        let ones = faer::Col::<f64>::ones(n);
        let w1 = (&W * &ones).norm_max();
        let scale = W.val().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(w1 <= 1e-13 * scale, "{name}: |W 1| = {w1:e}");
        let total: f64 = face_areas(&mesh).iter().sum();
        let area = ones.transpose() * (&A * &ones);
        assert!((area - total).abs() <= 1e-13 * total, "{name}: 1ᵀA1 = {area} vs {total}");
        // Heron areas of the squared lengths are the cross-product areas.
        opsurf_test_support::assert_close(&top.heron_areas(&x).unwrap(), &a, 1e-12, name);
        // The edge list: every face edge is found, FE is opposite the corner.
        for (f, fe) in mesh.faces().iter().zip(top.face_edges()) {
            for c in 0..3 {
                let e = top.edges()[fe[c] as usize];
                let (p, q) = (f[(c + 1) % 3], f[(c + 2) % 3]);
                assert_eq!(e, [p.min(q), p.max(q)]);
                assert_eq!(top.edge_index(q, p), Some(fe[c] as usize));
            }
        }
        assert_eq!(top.edge_index(u32::MAX - 1, u32::MAX), None);
    }
}

/// §9.2: A(αa + βb) = αA(a) + βA(b) and W(αx + βy; a) = αW(x; a) + βW(y; a).
#[test]
fn operators_are_linear_in_their_arguments() {
    let mesh = perturbed_icosphere(2, 0.1, 11);
    let top = Topology::from_mesh(&mesh);
    let (m, e) = (top.n_faces(), top.n_edges());
    assert_eq!((m, e), (320, 480));
    let a = top.areas(mesh.positions()).unwrap();
    let b: Vec<f64> = (0..m).map(|t| rand01(1, t as u64) - 0.3).collect();
    let x: Vec<f64> = (0..e).map(|i| rand01(2, i as u64)).collect();
    let y: Vec<f64> = (0..e).map(|i| rand01(3, i as u64) - 0.5).collect();
    let (al, be) = (0.7, -1.9);
    let ab: Vec<f64> = a.iter().zip(&b).map(|(u, v)| al * u + be * v).collect();
    let xy: Vec<f64> = x.iter().zip(&y).map(|(u, v)| al * u + be * v).collect();
    let lhs = dense(&top.mass(&ab).unwrap());
    let rhs = dense(&top.mass(&a).unwrap()) * al + dense(&top.mass(&b).unwrap()) * be;
    assert!(max_diff(lhs.as_ref(), rhs.as_ref()) <= 1e-12);
    let lhs = dense(&top.stiffness(&xy, &a).unwrap());
    let rhs = dense(&top.stiffness(&x, &a).unwrap()) * al + dense(&top.stiffness(&y, &a).unwrap()) * be;
    let rel = max_diff(lhs.as_ref(), rhs.as_ref());
    assert!(rel <= 1e-12, "W linearity {rel:e}");
}

fn full(kind: SdKind, m: &SurfaceOperators, n: &SurfaceOperators) -> Mat<f64> {
    let id = PointMap::identity(m.n_vertices()).unwrap();
    full_basis(kind, m, n, &id).unwrap().to_dense().unwrap()
}

/// §9.3: identity map, rigid motion and uniform scaling in the full basis.
#[test]
fn identity_rigid_and_scaling_invariants_full_basis() {
    for (name, mesh) in fixtures() {
        let M = SurfaceOperators::from_mesh(&mesh).unwrap();
        let moved = SurfaceOperators::from_mesh(&deform(&mesh, rigid)).unwrap();
        let s = 1.7;
        let scaled = SurfaceOperators::from_mesh(&deform(&mesh, |p| p.map(|c| s * c))).unwrap();
        for kind in SdKind::ALL {
            let expect = identity_expectation(kind, &M).unwrap();
            for (what, N) in [("identity", &M), ("rigid", &moved)] {
                let D = full(kind, &M, N);
                let err = max_diff(D.as_ref(), expect.as_ref());
                assert!(err <= 1e-12, "{name} {what} {kind:?}: {err:e}");
            }
            let D = full(kind, &M, &scaled);
            let expect = match kind {
                SdKind::Area => expect * (s * s),
                SdKind::ConformalRustamov => expect,
                _ => continue,
            };
            let err = max_diff(D.as_ref(), expect.as_ref());
            assert!(err <= 1e-12, "{name} scale {kind:?}: {err:e}");
        }
    }
}

/// §9.3 in reduced bases, the reduced forms of §2.2, and spec §3.1's equivalences
/// `R = A_M⁻¹ W_M D_C` (full) and `R = Λ_M D_C` (reduced).
#[test]
fn reduced_and_source_truncated_forms() {
    let mesh = perturbed_icosphere(2, 0.1, 5);
    let n = mesh.n_vertices();
    let k = 20;
    let (basis, _) = laplacian_basis(&mesh, 3 * k, MassKind::Galerkin, &EigsOptions::default()).unwrap();
    let M = SurfaceOperators::from_mesh(&mesh).unwrap();
    let sb = ShapeBasis::new(basis.Phi.as_ref(), &basis.Lambda, M.A.as_ref()).unwrap();
    let id = PointMap::identity(n).unwrap();
    let C = p2p_to_fmap(&id, &sb, &sb, k, 3 * k).unwrap();
    let Phi = basis.Phi.as_ref().subcols(0, k);
    let lam = &basis.Lambda[..k];
    // Identity: D_A = I, D_C = diag(0, 1, …, 1), R = Λ.
    let DA = reduced(SdKind::Area, &C, &basis.Lambda, &basis.Lambda).unwrap();
    let DC = reduced(SdKind::ConformalRustamov, &C, &basis.Lambda, &basis.Lambda).unwrap();
    let R = reduced(SdKind::ConformalL2, &C, &basis.Lambda, &basis.Lambda).unwrap();
    let P0 = Mat::from_fn(k, k, |i, j| if i == j && i > 0 { 1.0 } else { 0.0 });
    let Lam = Mat::from_fn(k, k, |i, j| if i == j { lam[i] } else { 0.0 });
    assert!(max_diff(DA.as_ref(), Mat::<f64>::identity(k, k).as_ref()) <= 1e-10);
    assert!(max_diff(DC.as_ref(), P0.as_ref()) <= 1e-10);
    assert!(max_diff(R.as_ref(), Lam.as_ref()) <= 1e-10);

    // A deformed target with the same connectivity: source-truncated forms agree with the
    // projection of the full operator, and with Φᵀ A_M D Φ.
    let target = deform(&mesh, common::stretch);
    let N = SurfaceOperators::from_mesh(&target).unwrap();
    for kind in SdKind::ALL {
        let st = source_truncated(kind, Phi, lam, &N, &id).unwrap();
        let fb: FullShapeDifference = full_basis(kind, &M, &N, &id).unwrap();
        let D = fb.to_dense().unwrap();
        let proj = if kind == SdKind::ConformalRustamov {
            // Φᵀ W_M D_C Φ = Λ Φᵀ A_M… no: Φᵀ (Fᵀ W_N F) Φ, then Λ⁺ row scaling.
            let P = Phi.transpose() * (dense(&M.W) * (&D * Phi));
            Mat::from_fn(k, k, |i, j| if lam[i] > 1e-8 { P[(i, j)] / lam[i] } else { 0.0 })
        } else {
            Phi.transpose() * (dense(&M.A) * (&D * Phi))
        };
        let err = max_diff(st.as_ref(), proj.as_ref());
        assert!(err <= 1e-10, "{kind:?}: source-truncated vs projected full {err:e}");
        assert!(max_diff(fb.project(Phi, lam).unwrap().as_ref(), st.as_ref()) <= 1e-14);
        // General-basis form with Ψ = Φ equals the orthonormal one up to the eigen residual.
        let g = fb.project_general(Phi).unwrap();
        let err = max_diff(g.as_ref(), st.as_ref());
        assert!(err <= 1e-8, "{kind:?}: general vs orthonormal {err:e}");
    }
    // R = A_M⁻¹ W_M D_C in the full basis; R = Λ D_C reduced.
    let DCf = full(SdKind::ConformalRustamov, &M, &N);
    let Rf = full(SdKind::ConformalL2, &M, &N);
    let AWD = opsurf_shape_diff::dense::pinv(dense(&M.A).as_ref()).unwrap() * (dense(&M.W) * &DCf);
    assert!(max_diff(Rf.as_ref(), AWD.as_ref()) <= 1e-11);
    let DCr = source_truncated(SdKind::ConformalRustamov, Phi, lam, &N, &id).unwrap();
    let Rr = source_truncated(SdKind::ConformalL2, Phi, lam, &N, &id).unwrap();
    let LD = &Lam * &DCr;
    // Only the constant row differs (zero in D_C, ≈ 0 in R since W_N 1 = 0).
    assert!(max_diff(Rr.as_ref(), LD.as_ref()) <= 1e-10);
}

#[test]
fn errors_name_the_problem() {
    let mesh = perturbed_icosphere(1, 0.1, 2);
    let top = Topology::from_mesh(&mesh);
    let a = top.areas(mesh.positions()).unwrap();
    let x = top.squared_lengths(mesh.positions()).unwrap();
    assert!(matches!(
        top.mass(&a[1..]),
        Err(Error::LengthMismatch { what: "areas a", expected: 80, got: 79 })
    ));
    let mut bad = a.clone();
    bad[7] = 0.0;
    assert!(matches!(top.stiffness(&x, &bad), Err(Error::NonPositiveArea { face: 7, .. })));
    let mut nan = x.clone();
    nan[3] = f64::NAN;
    assert!(matches!(top.stiffness(&nan, &a), Err(Error::NonFinite { index: 3, .. })));
    let mut tri = x.clone();
    let e = top.face_edges()[4][0] as usize;
    tri[e] = 100.0;
    assert!(matches!(top.heron_areas(&tri), Err(Error::TriangleInequality { .. })));
    assert!(matches!(Topology::new(3, vec![[0, 1, 3]]), Err(Error::Mesh(_))));
    assert!(matches!(Topology::new(3, vec![[0, 1, 1]]), Err(Error::Mesh(_))));
    let M = SurfaceOperators::from_mesh(&mesh).unwrap();
    let wrong = PointMap::identity(5).unwrap();
    assert!(matches!(full_basis(SdKind::Area, &M, &M, &wrong), Err(Error::ShapeMismatch { .. })));
    let big = SurfaceOperators::from_mesh(&opsurf_mesh_io::generate::icosphere(5)).unwrap();
    let id = PointMap::identity(big.n_vertices()).unwrap();
    let fb = full_basis(SdKind::Area, &big, &big, &id).unwrap();
    assert!(matches!(fb.to_dense(), Err(Error::TooLargeForDense { n: 10242, .. })));
}
