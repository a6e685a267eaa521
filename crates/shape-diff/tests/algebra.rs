//! Spec part 2 §9 items 4–5: composition / inverse / relative identities of §2.4 in the full
//! basis with random vertex permutations, and the convergence of target truncation.
#![allow(clippy::unwrap_used)]

mod common;

use common::{deform, max_diff, permutation, relabel, stretch};
use faer::Mat;
use opsurf_fem_operators::MassKind;
use opsurf_fmap::{PointMap, ShapeBasis, p2p_to_fmap};
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_shape_diff::algebra::{compose, inverse, map_inverse, point_map_matrix, relative, transport};
use opsurf_shape_diff::{SdKind, SurfaceOperators, full_basis, reduced, source_truncated};
use opsurf_spectral::{EigsOptions, laplacian_basis};

/// §9.4: D_MP = D_MN (F⁻¹ D_NP F), D_NM = F D_MN⁻¹ F⁻¹, F⁻¹ D_NP F = D_MN⁻¹ D_MP, with random
/// relabellings of N and P (≤ 1e-11).
#[test]
fn composition_inverse_relative_full_basis() {
    let base = perturbed_icosphere(1, 0.15, 9);
    let n = base.n_vertices();
    // N and P: deformations of M, relabelled by random permutations.
    let (N, T_NM) = relabel(&deform(&base, stretch), &permutation(n, 1));
    let p_shape = deform(&base, |p| [p[0] + 0.3 * p[1] * p[1], 0.8 * p[1], p[2] * (1.0 + 0.2 * p[0])]);
    let (P, T_PM) = relabel(&p_shape, &permutation(n, 2));
    // T_PN: vertex of P → vertex of N, consistent with T_PM and T_NM.
    let mut inv_NM = vec![0u32; n];
    for (y, &x) in T_NM.iter().enumerate() {
        inv_NM[x as usize] = y as u32;
    }
    let T_PN: Vec<u32> = T_PM.iter().map(|&x| inv_NM[x as usize]).collect();
    let (oM, oN, oP) = (
        SurfaceOperators::from_mesh(&base).unwrap(),
        SurfaceOperators::from_mesh(&N).unwrap(),
        SurfaceOperators::from_mesh(&P).unwrap(),
    );
    let map = |t: &[u32]| PointMap::new(t.to_vec(), n).unwrap();
    let (mNM, mPN, mPM) = (map(&T_NM), map(&T_PN), map(&T_PM));
    let F_MN = point_map_matrix(&mNM);
    let F_MN_inv = F_MN.transpose().to_owned();
    // F_MP = F_NP F_MN.
    let F_MP = point_map_matrix(&mPN) * &F_MN;
    assert!(max_diff(F_MP.as_ref(), point_map_matrix(&mPM).as_ref()) == 0.0);
    assert!(max_diff(map_inverse(F_MN.as_ref()).unwrap().as_ref(), F_MN_inv.as_ref()) <= 1e-14);
    for kind in SdKind::ALL {
        let D_MN = full_basis(kind, &oM, &oN, &mNM).unwrap().to_dense().unwrap();
        let D_NP = full_basis(kind, &oN, &oP, &mPN).unwrap().to_dense().unwrap();
        let D_MP = full_basis(kind, &oM, &oP, &mPM).unwrap().to_dense().unwrap();
        if kind == SdKind::ConformalL2 {
            // R is not a shape difference of a single inner product pair: R_MP = A_M⁻¹ F_MPᵀ
            // W_P F_MP = V_MN · (F⁻¹ R_NP F): the area difference composes with R.
            let V_MN = full_basis(SdKind::Area, &oM, &oN, &mNM).unwrap().to_dense().unwrap();
            let c = compose(V_MN.as_ref(), D_NP.as_ref(), F_MN.as_ref(), F_MN_inv.as_ref()).unwrap();
            let err = max_diff(c.as_ref(), D_MP.as_ref());
            assert!(err <= 1e-11, "R composition {err:e}");
            continue;
        }
        let c = compose(D_MN.as_ref(), D_NP.as_ref(), F_MN.as_ref(), F_MN_inv.as_ref()).unwrap();
        let err = max_diff(c.as_ref(), D_MP.as_ref());
        assert!(err <= 1e-11, "{kind:?} composition {err:e}");
        // Inverse: D_NM computed directly from N to M through T_MN = T_NM⁻¹.
        let mMN = PointMap::new(inv_NM.clone(), n).unwrap();
        let D_NM = full_basis(kind, &oN, &oM, &mMN).unwrap().to_dense().unwrap();
        let inv = inverse(D_MN.as_ref(), F_MN.as_ref(), F_MN_inv.as_ref()).unwrap();
        let err = max_diff(inv.as_ref(), D_NM.as_ref());
        assert!(err <= 1e-11, "{kind:?} inverse {err:e}");
        // Relative difference = transported difference.
        let rel = relative(D_MN.as_ref(), D_MP.as_ref()).unwrap();
        let tr = transport(D_NP.as_ref(), F_MN.as_ref(), F_MN_inv.as_ref()).unwrap();
        let err = max_diff(rel.as_ref(), tr.as_ref());
        assert!(err <= 1e-11, "{kind:?} relative {err:e}");
    }
    // Size errors are reported, not panics.
    let small = Mat::<f64>::identity(3, 3);
    assert!(compose(small.as_ref(), small.as_ref(), F_MN.as_ref(), F_MN_inv.as_ref()).is_err());
}

/// §9.5: CᵀC → Φᵀ Fᵀ A_N F Φ as k_N → n (monotone decrease, equal at k_N = n to 1e-12).
/// And the reduced algebra holds up to truncation, improving with k_N.
#[test]
fn target_truncation_converges_to_source_truncated() {
    let base = perturbed_icosphere(2, 0.1, 4);
    let n = base.n_vertices();
    let target = deform(&base, stretch);
    let k_M = 20;
    let opts = EigsOptions::default();
    let (bM, _) = laplacian_basis(&base, k_M, MassKind::Galerkin, &opts).unwrap();
    let (bN, _) = laplacian_basis(&target, n, MassKind::Galerkin, &opts).unwrap();
    let (oM, oN) =
        (SurfaceOperators::from_mesh(&base).unwrap(), SurfaceOperators::from_mesh(&target).unwrap());
    let sM = ShapeBasis::new(bM.Phi.as_ref(), &bM.Lambda, oM.A.as_ref()).unwrap();
    let sN = ShapeBasis::new(bN.Phi.as_ref(), &bN.Lambda, oN.A.as_ref()).unwrap();
    let id = PointMap::identity(n).unwrap();
    let st = source_truncated(SdKind::Area, bM.Phi.as_ref(), &bM.Lambda, &oN, &id).unwrap();
    let mut last = f64::INFINITY;
    let mut errors = Vec::new();
    for k_N in [20, 40, 80, 160, n] {
        let C = p2p_to_fmap(&id, &sM, &sN, k_M, k_N).unwrap();
        let D = reduced(SdKind::Area, &C, &bM.Lambda, &bN.Lambda).unwrap();
        let err = opsurf_shape_diff::dense::relative_frobenius(D.as_ref(), st.as_ref());
        errors.push(err);
        assert!(err < last, "k_N = {k_N}: {err:e} not below {last:e} ({errors:?})");
        last = err;
    }
    assert!(last <= 1e-12, "k_N = n: {last:e}");
    assert!(errors[0] > 1e-3, "truncation must be visible at k_N = k_M: {errors:?}");
}

/// §2.4 in reduced bases: `D_MN · (C⁺ D_NP C)` approaches `D_MP` as the intermediate basis
/// grows, and is exact when it is complete (k_N = n). Measured: 0.13, 9.5e-3, 5.2e-4, 4e-15
/// at k_N = 12, 24, 48, n = 162 (k_M = 10).
#[test]
fn reduced_composition_up_to_truncation() {
    let base = perturbed_icosphere(2, 0.1, 6);
    let n = base.n_vertices();
    let N_mesh = deform(&base, stretch);
    let P_mesh = deform(&base, |p| [p[0] * (1.0 + 0.2 * p[2]), p[1] + 0.1 * p[0] * p[0], 0.9 * p[2]]);
    let opts = EigsOptions::default();
    let k_M = 10;
    let meshes = [&base, &N_mesh, &P_mesh];
    let ops: Vec<SurfaceOperators> = meshes.iter().map(|m| SurfaceOperators::from_mesh(m).unwrap()).collect();
    let bases: Vec<_> =
        meshes.iter().map(|m| laplacian_basis(m, n, MassKind::Galerkin, &opts).unwrap().0).collect();
    let sb: Vec<ShapeBasis<'_>> = bases
        .iter()
        .zip(&ops)
        .map(|(b, o)| ShapeBasis::new(b.Phi.as_ref(), &b.Lambda, o.A.as_ref()).unwrap())
        .collect();
    let id = PointMap::identity(n).unwrap();
    let C_MP = p2p_to_fmap(&id, &sb[0], &sb[2], k_M, n).unwrap();
    let D_MP = reduced(SdKind::Area, &C_MP, &bases[0].Lambda, &bases[2].Lambda).unwrap();
    let mut errors = Vec::new();
    for k_N in [12, 24, 48, n] {
        let C_MN = p2p_to_fmap(&id, &sb[0], &sb[1], k_M, k_N).unwrap();
        let C_NP = p2p_to_fmap(&id, &sb[1], &sb[2], k_N, n).unwrap();
        let D_MN = reduced(SdKind::Area, &C_MN, &bases[0].Lambda, &bases[1].Lambda).unwrap();
        let D_NP = reduced(SdKind::Area, &C_NP, &bases[1].Lambda, &bases[2].Lambda).unwrap();
        let F = C_MN.C_12();
        let F_inv = map_inverse(F).unwrap();
        let c = compose(D_MN.as_ref(), D_NP.as_ref(), F, F_inv.as_ref()).unwrap();
        errors.push(opsurf_shape_diff::dense::relative_frobenius(c.as_ref(), D_MP.as_ref()));
    }
    assert!(errors.windows(2).all(|w| w[1] < w[0]), "{errors:?}");
    assert!(errors[3] <= 1e-10, "{errors:?}");
    assert!(errors[0] > 1e-4, "truncation visible: {errors:?}");
}
