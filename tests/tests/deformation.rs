//! Deformation fields as operators across crates (spec part 2 §9 items 13–14): recovery of U
//! from Δ_U in the full and reduced bases, and transfer to an isometric relabelled copy through
//! its exact functional map.

use faer::Mat;
use opsurf_fem_operators::MassKind;
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_reconstruct::deform::{
    Conjugation, FullOptions, ReducedOptions, RigidPart, TruncatedOptions, conjugate, recover_full,
    recover_reduced, recover_truncated, remove_rigid, synthesize_field,
};
use opsurf_shape_diff::deform::project;
use opsurf_shape_diff::{BasisOperators, Deformable};
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};

fn rand_vec(len: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..len)
        .map(|_| {
            s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        })
        .collect()
}

fn basis(mesh: &TriMesh, k: usize) -> Basis {
    laplacian_basis(mesh, k, MassKind::Galerkin, &EigsOptions::default()).unwrap().0
}

/// `max_i |a_i − b_i| / max_i |b_i|` after removing the rigid part of a − b.
fn rel_mod_rigid(X: &[[f64; 3]], a: &[[f64; 3]], b: &[[f64; 3]], part: RigidPart) -> f64 {
    let d: Vec<[f64; 3]> = a.iter().zip(b).map(|(x, y)| [x[0] - y[0], x[1] - y[1], x[2] - y[2]]).collect();
    let (r, _) = remove_rigid(X, &d, None, part).unwrap();
    let num = r.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let den = b.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    num / den
}

#[test]
fn full_basis_recovery_is_exact_modulo_rigid_motion() {
    let mesh = perturbed_icosphere(1, 0.15, 3);
    let s = Deformable::from_mesh(&mesh).unwrap();
    let U: Vec<[f64; 3]> = rand_vec(3 * s.n_vertices(), 7).chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let D = s.infinitesimal(&U).unwrap();
    let (R, info) =
        recover_full(s.linear_map().as_ref(), &s.values(&D).unwrap(), None, &FullOptions::default()).unwrap();
    let e = rel_mod_rigid(s.positions(), &R, &U, RigidPart::Full);
    assert!(e <= 1e-8, "full-basis recovery error {e} ({info:?})");
    assert!(info.relative_residual <= 1e-10);
    // The minimum-norm solution carries no rigid part of its own, the truth does: they differ.
    let raw = R.iter().zip(&U).map(|(a, b)| (a[0] - b[0]).abs()).fold(0.0, f64::max);
    let (_, motion) = remove_rigid(s.positions(), &U, None, RigidPart::Full).unwrap();
    assert!(raw > 1e-6 || motion.omega.iter().all(|w| w.abs() < 1e-6));
}

#[test]
fn reduced_recovery_is_exact_modulo_translations() {
    let mesh = perturbed_icosphere(2, 0.1, 5);
    let s = Deformable::from_mesh(&mesh).unwrap();
    let (k, q) = (24, 12);
    let b = basis(&mesh, k);
    let Phi = b.Phi();
    let Psi = Phi.subcols(0, q);
    let B = BasisOperators::new(&s, Phi, Psi).unwrap();
    let a = rand_vec(3 * q, 9);
    let alpha = Mat::from_fn(q, 3, |i, c| a[3 * i + c]);
    let U = synthesize_field(Psi, alpha.as_ref()).unwrap();
    let D = project(&s.infinitesimal(&U).unwrap(), Phi).unwrap();
    let rec = recover_reduced(B.all(), D.as_ref(), &b.evals()[..q], &ReducedOptions::default()).unwrap();
    assert_eq!(rec.null_dim, 3, "the kernel in span(Ψ_q) is the translations");
    let R = synthesize_field(Psi, rec.alpha.as_ref()).unwrap();
    let e = rel_mod_rigid(s.positions(), &R, &U, RigidPart::Translations);
    assert!(e <= 1e-9, "reduced recovery error {e}");
    assert!(rec.relative_residual <= 1e-10);
    // Truncated full-field recovery from the same operator fits it too.
    let (_, info) = recover_truncated(
        s.linear_map().as_ref(),
        s.stiffness().symbolic(),
        Phi,
        D.as_ref(),
        Some(s.stiffness().as_ref()),
        &TruncatedOptions { mu_smooth: 0.0, max_iterations: 2000, tol: 1e-12 },
    )
    .unwrap();
    // CG on the normal equations converges slowly (cond ~ cond(L_k)²): a looser bound.
    assert!(info.relative_residual <= 1e-4, "{info:?}");
}

#[test]
fn transfer_to_an_isometric_relabelled_copy_reproduces_the_field() {
    let mesh = perturbed_icosphere(1, 0.15, 4);
    let n = mesh.n_vertices();
    // N: vertex i of N is vertex perm[i] of M, rotated and translated.
    let r = rand_vec(n, 3);
    let mut perm: Vec<usize> = (0..n).collect();
    perm.sort_by(|&i, &j| r[i].total_cmp(&r[j]));
    let mut inv = vec![0usize; n];
    for (i, &p) in perm.iter().enumerate() {
        inv[p] = i;
    }
    let (c, si) = (0.8f64.cos(), 0.8f64.sin());
    let rot = |x: [f64; 3]| [c * x[0] - si * x[2], x[1], si * x[0] + c * x[2]];
    let pos_N: Vec<[f64; 3]> = perm.iter().map(|&p| rot(mesh.positions()[p])).collect();
    let faces_N: Vec<[u32; 3]> = mesh.faces().iter().map(|f| f.map(|v| inv[v as usize] as u32)).collect();
    let mesh_N = TriMesh::new(pos_N, faces_N).unwrap();
    let (sM, sN) = (Deformable::from_mesh(&mesh).unwrap(), Deformable::from_mesh(&mesh_N).unwrap());
    // Full bases (k = n): the exact functional map C = Φ_Nᵀ A_N Π_NM Φ_M is orthogonal.
    let (bM, bN) = (basis(&mesh, n), basis(&mesh_N, n));
    let A_N = sN.mass();
    let APhi = A_N.as_ref() * bN.Phi();
    let C = Mat::from_fn(n, n, |a, b| (0..n).map(|i| APhi[(i, a)] * bM.Phi()[(perm[i], b)]).sum::<f64>());
    let U: Vec<[f64; 3]> =
        sM.positions().iter().map(|x| [x[1] * x[2], 0.3 * x[0] * x[0], -x[1] + 0.2 * x[2] * x[0]]).collect();
    let D_M = project(&sM.infinitesimal(&U).unwrap(), bM.Phi()).unwrap();
    let D_N = conjugate(D_M.as_ref(), C.as_ref(), Conjugation::PseudoInverse).unwrap();
    let (U_N, info) = recover_truncated(
        sN.linear_map().as_ref(),
        sN.stiffness().symbolic(),
        bN.Phi(),
        D_N.as_ref(),
        None,
        &TruncatedOptions { mu_smooth: 0.0, max_iterations: 3000, tol: 1e-13 },
    )
    .unwrap();
    let expected: Vec<[f64; 3]> = perm.iter().map(|&p| rot(U[p])).collect();
    let e = rel_mod_rigid(sN.positions(), &U_N, &expected, RigidPart::Full);
    assert!(e <= 1e-6, "transfer error {e} ({info:?})");
    // The identity motion transfers to zero.
    let zero = vec![[0.0; 3]; n];
    let D0 = project(&sM.infinitesimal(&zero).unwrap(), bM.Phi()).unwrap();
    let D0N = conjugate(D0.as_ref(), C.as_ref(), Conjugation::Transpose).unwrap();
    let (U0, _) = recover_truncated(
        sN.linear_map().as_ref(),
        sN.stiffness().symbolic(),
        bN.Phi(),
        D0N.as_ref(),
        None,
        &TruncatedOptions::default(),
    )
    .unwrap();
    assert!(U0.iter().flatten().all(|v| *v == 0.0));
}
