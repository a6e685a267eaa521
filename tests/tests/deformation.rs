//! Deformation fields as operators across crates (spec part 2 §9 items 13–14): recovery of U
//! from Δ_U in the full and reduced bases, transfer to an isometric relabelled copy through
//! its exact functional map (one infinitesimal step, and stepped for a finite motion), and
//! functional-map inference with the deformation commutativity terms (§4.7), whose β = 0 case
//! must agree with `opsurf_fmap::fit`.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use faer::Mat;
use opsurf_fem_operators::MassKind;
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_reconstruct::deform::{
    Conjugation, DeformationFitConfig, FullOptions, Integration, PoseTransferOptions, ReducedOptions,
    RigidPart, TargetRecovery, TruncatedOptions, conjugate, descriptor_coefficients, displacement_operators,
    fit_with_deformations, recover_full, recover_reduced, recover_truncated, remove_rigid, synthesize_field,
    transfer_pose,
};
use opsurf_shape_diff::deform::project;
use opsurf_shape_diff::{BasisOperators, Deformable};
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};
use opsurf_test_support::{rand_points, rand_vec};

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
    let U = rand_points(s.n_vertices(), 7);
    let D = s.infinitesimal(&U).unwrap();
    let (R, info) = recover_full(
        s.linear_map().as_ref(),
        s.positions(),
        &s.values(&D).unwrap(),
        None,
        &FullOptions::default(),
    )
    .unwrap();
    let e = rel_mod_rigid(s.positions(), &R, &U, RigidPart::Full);
    assert!(e <= 1e-8, "full-basis recovery error {e} ({info:?})");
    assert!(info.relative_residual <= 1e-10);
    // The minimum-norm solution carries no rigid part of its own, the truth does: they differ.
    let raw = R.iter().zip(&U).map(|(a, b)| (a[0] - b[0]).abs()).fold(0.0, f64::max);
    let (_, motion) = remove_rigid(s.positions(), &U, None, RigidPart::Full).unwrap();
    assert!(raw > 1e-6 || motion.omega.iter().all(|w| w.abs() < 1e-6));
}

/// The full-basis recovery on a 10,242-vertex icosphere, where the normal equations have
/// eigenvalues far below the preconditioner's shift: the former iterated-Tikhonov sweeps
/// stalled there at a relative residual of 1.3e-5 after their 60 sweeps (now 34 CG steps,
/// 2.6e-12, error 4.4e-9).
#[test]
fn full_basis_recovery_converges_on_a_fine_mesh() {
    let mesh = perturbed_icosphere(5, 0.1, 3);
    let s = Deformable::from_mesh(&mesh).unwrap();
    let U: Vec<[f64; 3]> = mesh
        .positions()
        .iter()
        .map(|&[x, y, z]| [0.1 * y * z, 0.2 * x * x - 0.1 * z, 0.05 * x * y + 0.1 * z * z])
        .collect();
    let D = s.infinitesimal(&U).unwrap();
    let (R, info) = recover_full(
        s.linear_map().as_ref(),
        s.positions(),
        &s.values(&D).unwrap(),
        None,
        &FullOptions::default(),
    )
    .unwrap();
    assert!(info.relative_residual <= 1e-10, "{info:?}");
    let e = rel_mod_rigid(s.positions(), &R, &U, RigidPart::Full);
    assert!(e <= 1e-7, "full-basis recovery error {e} ({info:?})");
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
    let (mesh_N, perm) = relabelled_copy(&mesh, 3);
    let (c, si) = (0.8f64.cos(), 0.8f64.sin());
    let rot = |x: [f64; 3]| [c * x[0] - si * x[2], x[1], si * x[0] + c * x[2]];
    let (sM, sN) = (Deformable::from_mesh(&mesh).unwrap(), Deformable::from_mesh(&mesh_N).unwrap());
    // Full bases (k = n): the exact functional map C = Φ_Nᵀ A_N Π_NM Φ_M is orthogonal.
    let (bM, bN) = (basis(&mesh, n), basis(&mesh_N, n));
    let C = induced_map(bM.Phi(), bN.Phi(), &mesh_N, &perm);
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

/// A rotated copy of `mesh` with vertices relabelled by a random permutation: vertex i of the
/// copy is vertex `perm[i]` of `mesh`.
fn relabelled_copy(mesh: &TriMesh, seed: u64) -> (TriMesh, Vec<usize>) {
    let n = mesh.n_vertices();
    let r = rand_vec(n, seed);
    let mut perm: Vec<usize> = (0..n).collect();
    perm.sort_by(|&i, &j| r[i].total_cmp(&r[j]));
    let mut inv = vec![0usize; n];
    for (i, &p) in perm.iter().enumerate() {
        inv[p] = i;
    }
    let (c, si) = (0.8f64.cos(), 0.8f64.sin());
    let pos: Vec<[f64; 3]> = perm
        .iter()
        .map(|&p| {
            let x = mesh.positions()[p];
            [c * x[0] - si * x[2] + 0.5, x[1], si * x[0] + c * x[2]]
        })
        .collect();
    let faces: Vec<[u32; 3]> = mesh.faces().iter().map(|f| f.map(|v| inv[v as usize] as u32)).collect();
    (TriMesh::new(pos, faces).unwrap(), perm)
}

/// `C = Φ_Nᵀ A_N Π_NM Φ_M` for the vertex map `perm` (vertex i of N ↦ `perm[i]` of M).
fn induced_map(
    Phi_M: faer::MatRef<'_, f64>,
    Phi_N: faer::MatRef<'_, f64>,
    mesh_N: &TriMesh,
    perm: &[usize],
) -> Mat<f64> {
    let A_N = opsurf_fem_operators::mass(mesh_N, MassKind::Galerkin);
    let APhi = A_N.as_ref() * Phi_N;
    Mat::from_fn(Phi_N.ncols(), Phi_M.ncols(), |a, b| {
        (0..perm.len()).map(|i| APhi[(i, a)] * Phi_M[(perm[i], b)]).sum::<f64>()
    })
}

#[test]
fn stepped_transfer_of_a_finite_motion_to_an_isometric_copy_converges_with_steps() {
    let mesh = perturbed_icosphere(2, 0.1, 8);
    let n = mesh.n_vertices();
    let (mesh_N, perm) = relabelled_copy(&mesh, 12);
    // A finite, smooth, non-rigid motion: a bend plus a stretch along y.
    let pose_pos: Vec<[f64; 3]> = mesh
        .positions()
        .iter()
        .map(|x| [x[0] + 0.15 * x[1] * x[1], 1.2 * x[1], x[2] - 0.1 * x[0] * x[1]])
        .collect();
    let pose = mesh.with_positions(pose_pos.clone()).unwrap();
    let k = 60;
    let (bM, bN) = (basis(&mesh, k), basis(&mesh_N, k));
    let C = induced_map(bM.Phi(), bN.Phi(), &mesh_N, &perm);
    let expected: Vec<[f64; 3]> = perm.iter().map(|&p| pose_pos[p]).collect();
    let expected_mesh = mesh_N.with_positions(expected.clone()).unwrap();
    let area: f64 = opsurf_fem_operators::face_areas(&expected_mesh).iter().sum();
    let rest_rms = opsurf_reconstruct::procrustes(mesh_N.positions(), &expected).unwrap().rms / area.sqrt();
    let mut errors = Vec::new();
    for steps in [1, 4, 16, 0] {
        let options = PoseTransferOptions {
            // 0: the default linear transfer at the rest geometries.
            integration: if steps == 0 { Integration::Linear } else { Integration::Stepped { steps } },
            recovery: TargetRecovery::Field(TruncatedOptions {
                mu_smooth: 1e-5,
                max_iterations: 400,
                tol: 1e-10,
            }),
            ..PoseTransferOptions::default()
        };
        let mut calls = 0;
        let out =
            transfer_pose(&mesh, &pose, &mesh_N, bM.Phi(), bN.Phi(), C.as_ref(), &options, |_, _| calls += 1)
                .unwrap();
        assert_eq!((calls, out.steps.len()), (steps.max(1), steps.max(1)));
        let rms = opsurf_reconstruct::procrustes(&out.positions, &expected).unwrap().rms / area.sqrt();
        errors.push(rms);
    }
    eprintln!(
        "n = {n}, k = {k}: rest RMS/√area {rest_rms:.4}, transferred (1, 4, 16 steps, linear) {errors:?}"
    );
    assert!(errors[2] < 0.1 * rest_rms, "16 steps: {} vs rest {rest_rms}", errors[2]);
    assert!(errors[2] < errors[0], "more steps must help: {errors:?}");
    assert!(errors[3] < 0.1 * rest_rms, "linear: {} vs rest {rest_rms}", errors[3]);
    // A source that does not move transfers to the rest target exactly.
    let out = transfer_pose(
        &mesh,
        &mesh,
        &mesh_N,
        bM.Phi(),
        bN.Phi(),
        C.as_ref(),
        &PoseTransferOptions::default(),
        |_, _| {},
    )
    .unwrap();
    let moved = out
        .positions
        .iter()
        .zip(mesh_N.positions())
        .flat_map(|(a, b)| (0..3).map(move |d| (a[d] - b[d]).abs()));
    assert!(moved.fold(0.0, f64::max) <= 1e-12, "a still source moved the target");
    // A pose with other connectivity is an error, not a panic.
    let other = perturbed_icosphere(1, 0.1, 8);
    assert!(
        transfer_pose(
            &mesh,
            &other,
            &mesh_N,
            bM.Phi(),
            bN.Phi(),
            C.as_ref(),
            &PoseTransferOptions::default(),
            |_, _| {}
        )
        .is_err()
    );
}

/// A deterministic pseudo-random k_N × k_M matrix with entries in [−1, 1].
fn noise(rows: usize, cols: usize, seed: u64) -> Mat<f64> {
    let v = rand_vec(rows * cols, seed);
    Mat::from_fn(rows, cols, |i, j| v[i * cols + j])
}

/// `‖conj(C + E) − conj(C)‖_F / ‖conj(C)‖_F` for a perturbation of relative size `eps`.
fn conjugation_sensitivity(D: &Mat<f64>, C: &Mat<f64>, how: Conjugation, eps: f64) -> f64 {
    let E = noise(C.nrows(), C.ncols(), 5);
    let Cp = C + faer::Scale(eps * C.norm_l2() / E.norm_l2()) * &E;
    let a = conjugate(D.as_ref(), C.as_ref(), how).unwrap();
    let b = conjugate(D.as_ref(), Cp.as_ref(), how).unwrap();
    (&b - &a).norm_l2() / a.norm_l2()
}

#[test]
fn polar_conjugation_keeps_the_operator_norm_where_the_pseudo_inverse_inflates_it() {
    // An ill-conditioned map as between non-isometric shapes: C = U Σ Vᵀ with σ from 1 down to
    // 10⁻³ (the cat → lion ground-truth map at k = 100 has σ_min / σ_max = 5·10⁻⁴).
    let k = 20;
    let U = noise(k, k, 1).qr().compute_Q();
    let V = noise(k, k, 2).qr().compute_Q();
    let sigma: Vec<f64> = (0..k).map(|i| 10f64.powf(-3.0 * i as f64 / (k - 1) as f64)).collect();
    let C = &U * Mat::from_fn(k, k, |i, j| if i == j { sigma[i] } else { 0.0 }) * V.transpose();
    let B = noise(k, k, 3);
    let D = &B + B.transpose();
    // The polar factor is U Vᵀ: Q D Qᵀ keeps the spectrum of D.
    let P = conjugate(D.as_ref(), C.as_ref(), Conjugation::Polar).unwrap();
    let Q = &U * V.transpose();
    let expected = &Q * &D * Q.transpose();
    assert!((&P - &expected).norm_l2() <= 1e-10 * expected.norm_l2());
    // ... and does not depend on the scale of C.
    let P2 = conjugate(D.as_ref(), (faer::Scale(7.0) * &C).as_ref(), Conjugation::Polar).unwrap();
    assert!((&P2 - &P).norm_l2() <= 1e-10 * P.norm_l2());
    // Q D Qᵀ has the norm of D; C D C⁺ rescales entry (a, b) by σ_a / σ_b and inflates it.
    let pinv = conjugate(D.as_ref(), C.as_ref(), Conjugation::PseudoInverse).unwrap();
    assert!((P.norm_l2() / D.norm_l2() - 1.0).abs() < 1e-10);
    assert!(pinv.norm_l2() > 10.0 * D.norm_l2(), "‖C D C⁺‖ = {} vs ‖D‖ = {}", pinv.norm_l2(), D.norm_l2());
    // A perturbation of C changes Q D Qᵀ to first order (2 ‖E‖ / (σ_{k−1} + σ_k) bounds the
    // change of Q; measured 34 ε here).
    let eps = 1e-4;
    let polar = conjugation_sensitivity(&D, &C, Conjugation::Polar, eps);
    let pinv_change = conjugation_sensitivity(&D, &C, Conjugation::PseudoInverse, eps);
    eprintln!(
        "relative change for a 1e-4 perturbation of C: polar {polar:.3e}, pseudo-inverse {pinv_change:.3e}"
    );
    assert!(polar < 100.0 * eps, "polar: {polar}");
    let cond = opsurf_reconstruct::deform::map_conditioning(C.as_ref()).unwrap();
    assert!((cond.sigma_max - 1.0).abs() < 1e-10 && (cond.sigma_min - 1e-3).abs() < 1e-12);
}

/// A smooth finite bend of the unit-ish icosphere (x-dependent rotation about the z axis).
fn bent(mesh: &TriMesh, angle: f64) -> TriMesh {
    let p = mesh
        .positions()
        .iter()
        .map(|x| {
            let a = angle * (x[0] + 1.0) / 2.0;
            let (c, s) = (a.cos(), a.sin());
            [c * x[0] - s * x[1], s * x[0] + c * x[1] + 0.2 * x[0] * x[0], 1.1 * x[2]]
        })
        .collect();
    mesh.with_positions(p).unwrap()
}

#[test]
fn default_transfer_through_the_identity_map_reproduces_the_source_pose_and_is_stable() {
    // Self-transfer (C = I): the pose must be reproduced much better than by the rest shape,
    // and a 1 % perturbation of C must change the result by a small fraction of the motion.
    let mesh = perturbed_icosphere(3, 0.05, 4);
    let pose = bent(&mesh, 0.6);
    let k = 40;
    let b = basis(&mesh, k);
    let area: f64 = opsurf_fem_operators::face_areas(&pose).iter().sum();
    let nrms =
        |p: &[[f64; 3]]| opsurf_reconstruct::procrustes(p, pose.positions()).unwrap().rms / area.sqrt();
    let rest = nrms(mesh.positions());
    let options = PoseTransferOptions {
        recovery: TargetRecovery::Reduced {
            q: 30,
            options: ReducedOptions { mu_l2: 1e-2, mu_smooth: 0.0, rank_tol: 1e-10 },
        },
        ..PoseTransferOptions::default()
    };
    let I = Mat::<f64>::identity(k, k);
    let out = transfer_pose(&mesh, &pose, &mesh, b.Phi(), b.Phi(), I.as_ref(), &options, |_, _| {}).unwrap();
    let err = nrms(&out.positions);
    let Cp = &I + faer::Scale(0.01 / k as f64) * noise(k, k, 9);
    let out_p =
        transfer_pose(&mesh, &pose, &mesh, b.Phi(), b.Phi(), Cp.as_ref(), &options, |_, _| {}).unwrap();
    let change = opsurf_reconstruct::procrustes(&out_p.positions, &out.positions).unwrap().rms / area.sqrt();
    eprintln!(
        "self-transfer: rest {rest:.4}, transferred {err:.4}, change under a 1 % perturbation {change:.2e}"
    );
    assert!(err < 0.25 * rest, "transferred {err} vs rest {rest}");
    assert!(change < 0.05 * rest, "perturbation changed the result by {change} (rest {rest})");
    // A map that only damps the coefficients (C = diag(σ), σ from 1 to 10⁻², as the high
    // frequencies of a map between non-isometric shapes are damped) has the polar factor I: the
    // default transfer is the self-transfer, while C D C⁺ distorts the operator by σ_a / σ_b.
    let damped =
        Mat::from_fn(k, k, |i, j| if i == j { 10f64.powf(-2.0 * i as f64 / (k - 1) as f64) } else { 0.0 });
    let out_d =
        transfer_pose(&mesh, &pose, &mesh, b.Phi(), b.Phi(), damped.as_ref(), &options, |_, _| {}).unwrap();
    let same = opsurf_reconstruct::procrustes(&out_d.positions, &out.positions).unwrap().rms / area.sqrt();
    assert!(same < 1e-9, "polar transfer through diag(σ) differs from the self-transfer by {same}");
    let pinv = PoseTransferOptions { conjugation: Conjugation::PseudoInverse, ..options };
    let out_pinv =
        transfer_pose(&mesh, &pose, &mesh, b.Phi(), b.Phi(), damped.as_ref(), &pinv, |_, _| {}).unwrap();
    let err_pinv = nrms(&out_pinv.positions);
    eprintln!("through diag(σ): polar {:.4}, pseudo-inverse {err_pinv:.4}", nrms(&out_d.positions));
    assert!(err_pinv > 2.0 * err, "pseudo-inverse {err_pinv} vs polar {err}");
    // q above the basis is an error.
    let bad = PoseTransferOptions {
        recovery: TargetRecovery::Reduced { q: k + 1, options: ReducedOptions::default() },
        ..options
    };
    assert!(transfer_pose(&mesh, &pose, &mesh, b.Phi(), b.Phi(), I.as_ref(), &bad, |_, _| {}).is_err());
}

/// Descriptor coefficients, eigenvalues and the fixed first entry of a pair of bases.
fn fit_inputs(
    bM: &Basis,
    bN: &Basis,
    mesh: &TriMesh,
    mesh_N: &TriMesh,
    k: usize,
    F1: &Mat<f64>,
    F2: &Mat<f64>,
) -> (Mat<f64>, Mat<f64>, f64) {
    let (A1, A2) = (
        opsurf_fem_operators::mass(mesh, MassKind::Galerkin),
        opsurf_fem_operators::mass(mesh_N, MassKind::Galerkin),
    );
    let P1 = descriptor_coefficients(bM.Phi().subcols(0, k), A1.as_ref(), F1.as_ref()).unwrap();
    let P2 = descriptor_coefficients(bN.Phi().subcols(0, k), A2.as_ref(), F2.as_ref()).unwrap();
    (P1, P2, (bM.Phi()[(0, 0)] * bN.Phi()[(0, 0)]).signum())
}

#[test]
fn deformation_fit_without_the_term_is_the_fmap_fit() {
    use opsurf_fmap::{FitConfig, ShapeBasis, fit};
    let mesh = perturbed_icosphere(2, 0.1, 21);
    let mesh_N = perturbed_icosphere(2, 0.12, 22);
    let (k, kb) = (15, 30);
    let (bM, bN) = (basis(&mesh, kb), basis(&mesh_N, kb));
    let F1 = opsurf_spectral::descriptors::hks_auto(bM.evals(), bM.Phi(), 12).unwrap();
    let F2 = opsurf_spectral::descriptors::hks_auto(bN.evals(), bN.Phi(), 12).unwrap();
    let (A1, A2) = (
        opsurf_fem_operators::mass(&mesh, MassKind::Galerkin),
        opsurf_fem_operators::mass(&mesh_N, MassKind::Galerkin),
    );
    let (s1, s2) = (
        ShapeBasis::from_basis(&bM, A1.as_ref()).unwrap(),
        ShapeBasis::from_basis(&bN, A2.as_ref()).unwrap(),
    );
    let (C_ref, _) =
        fit(&s1, &s2, F1.as_ref(), F2.as_ref(), &FitConfig { k1: k, k2: k, ..FitConfig::default() }).unwrap();
    let (P1, P2, sign) = fit_inputs(&bM, &bN, &mesh, &mesh_N, k, &F1, &F2);
    let first = sign * (s2.area() / s1.area()).sqrt();
    let config = DeformationFitConfig { deformation_weight: 0.0, ..DeformationFitConfig::default() };
    let (C, info) = fit_with_deformations(
        P1.as_ref(),
        P2.as_ref(),
        &bM.evals()[..k],
        &bN.evals()[..k],
        first,
        &[],
        &config,
    )
    .unwrap();
    let e = (&C - C_ref.C_12()).norm_l2() / C_ref.C_12().norm_l2();
    assert!(e <= 1e-8, "β = 0 vs opsurf_fmap::fit: {e}");
    assert_eq!(info.deformation_weight_used, 0.0);
    // Bad inputs are errors.
    let bad = DeformationFitConfig { deformation_weight: -1.0, ..config };
    assert!(
        fit_with_deformations(P1.as_ref(), P2.as_ref(), &bM.evals()[..k], &bN.evals()[..k], first, &[], &bad)
            .is_err()
    );
    assert!(
        fit_with_deformations(
            P1.as_ref(),
            P2.as_ref(),
            &bM.evals()[..k - 1],
            &bN.evals()[..k],
            first,
            &[],
            &config
        )
        .is_err()
    );
    let Y = Mat::<f64>::zeros(k + 1, k + 1);
    let X = Mat::<f64>::zeros(k, k);
    assert!(
        fit_with_deformations(
            P1.as_ref(),
            P2.as_ref(),
            &bM.evals()[..k],
            &bN.evals()[..k],
            first,
            &[(Y.as_ref(), X.as_ref())],
            &config
        )
        .is_err()
    );
}

#[test]
fn deformation_terms_determine_the_map_of_an_isometric_copy() {
    // With two descriptors the fit cannot determine C; the commutativity with the operators
    // of corresponding deformations (Δ_U on M and Δ_{U∘perm} on N) does.
    let mesh = perturbed_icosphere(2, 0.12, 31);
    let (mesh_N, perm) = relabelled_copy(&mesh, 32);
    let (k, kb) = (12, 20);
    let (bM, bN) = (basis(&mesh, kb), basis(&mesh_N, kb));
    let C_true = induced_map(bM.Phi().subcols(0, k), bN.Phi().subcols(0, k), &mesh_N, &perm);
    let F1 = opsurf_spectral::descriptors::hks_auto(bM.evals(), bM.Phi(), 2).unwrap();
    let F2 = opsurf_spectral::descriptors::hks_auto(bN.evals(), bN.Phi(), 2).unwrap();
    let (P1, P2, sign) = fit_inputs(&bM, &bN, &mesh, &mesh_N, k, &F1, &F2);
    let (sM, sN) = (Deformable::from_mesh(&mesh).unwrap(), Deformable::from_mesh(&mesh_N).unwrap());
    let (c, si) = (0.8f64.cos(), 0.8f64.sin());
    let rot = |x: [f64; 3]| [c * x[0] - si * x[2], x[1], si * x[0] + c * x[2]];
    let mut ops = Vec::new();
    for seed in 0..4u64 {
        let r = rand_vec(3 * mesh.n_vertices(), 50 + seed);
        // Smooth fields: random combinations of the first eigenfunctions per coordinate.
        let U: Vec<[f64; 3]> = (0..mesh.n_vertices())
            .map(|v| [0, 1, 2].map(|d| (1..8).map(|i| r[3 * i + d] * bM.Phi()[(v, i)]).sum::<f64>()))
            .collect();
        let U_N: Vec<[f64; 3]> = perm.iter().map(|&p| rot(U[p])).collect();
        let Y = project(&sM.infinitesimal(&U).unwrap(), bM.Phi().subcols(0, k)).unwrap();
        let X = project(&sN.infinitesimal(&U_N).unwrap(), bN.Phi().subcols(0, k)).unwrap();
        ops.push((Y, X));
    }
    let refs: Vec<_> = ops.iter().map(|(Y, X)| (Y.as_ref(), X.as_ref())).collect();
    let (l1, l2) = (&bM.evals()[..k], &bN.evals()[..k]);
    let err = |beta: f64| {
        // No Laplacian term: two descriptors leave each row of C underdetermined.
        let config = DeformationFitConfig {
            deformation_weight: beta,
            laplacian_weight: 0.0,
            ..DeformationFitConfig::default()
        };
        let (C, info) =
            fit_with_deformations(P1.as_ref(), P2.as_ref(), l1, l2, sign, &refs, &config).unwrap();
        ((&C - &C_true).norm_l2() / C_true.norm_l2(), info)
    };
    let (e0, _) = err(0.0);
    let (e1, info) = err(100.0);
    eprintln!("‖C − C_true‖/‖C_true‖: descriptors only {e0:.3e}, with deformation terms {e1:.3e} ({info:?})");
    assert!(e0 > 0.3, "two descriptors should not determine the map ({e0})");
    assert!(e1 < 1e-3, "the deformation terms should ({e1})");
}

#[test]
fn displacement_operators_ignore_where_a_pose_is_placed() {
    let mesh = perturbed_icosphere(2, 0.1, 41);
    let rest = Deformable::from_mesh(&mesh).unwrap();
    let k = 12;
    let b = basis(&mesh, k);
    let X = mesh.positions();
    // A rigid motion: rotation about a tilted axis and a translation.
    let (c, s) = (0.7f64.cos(), 0.7f64.sin());
    let rigid = |x: [f64; 3]| [c * x[0] - s * x[1] + 0.3, s * x[0] + c * x[1] - 1.2, x[2] + 2.0];
    // A smooth non-rigid pose: a bend about z plus a stretch.
    let posed: Vec<[f64; 3]> = X
        .iter()
        .map(|&[x, y, z]| {
            let th = 0.4 * z;
            [th.cos() * x - th.sin() * y, th.sin() * x + th.cos() * y, 1.1 * z]
        })
        .collect();
    let moved: Vec<[f64; 3]> = X.iter().map(|&x| rigid(x)).collect();
    let posed_moved: Vec<[f64; 3]> = posed.iter().map(|&x| rigid(x)).collect();
    let ops = displacement_operators(&rest, b.Phi(), &[&moved, &posed, &posed_moved]).unwrap();
    let scale = b.evals()[k - 1];
    // A rigidly moved copy has no deformation.
    assert!(ops[0].norm_max() <= 1e-12 * scale, "rigid pose: {:e}", ops[0].norm_max());
    // The operator of the bent pose is the projected Δ_U of its aligned displacement, which is
    // not zero, and the same wherever the pose is placed.
    let aligned = opsurf_reconstruct::procrustes(&posed, X).unwrap().aligned;
    let U: Vec<[f64; 3]> = aligned.iter().zip(X).map(|(p, x)| [0, 1, 2].map(|d| p[d] - x[d])).collect();
    let direct = project(&rest.infinitesimal(&U).unwrap(), b.Phi()).unwrap();
    let n1 = ops[1].norm_l2();
    assert!(n1 > 1e-2 * scale, "bent pose operator too small: {n1:e}");
    assert!((&ops[1] - &direct).norm_l2() <= 1e-12 * n1);
    assert!((&ops[2] - &ops[1]).norm_l2() <= 1e-9 * n1, "placement changed the operator");
    // Wrong sizes are errors.
    assert!(displacement_operators(&rest, b.Phi(), &[&posed[1..]]).is_err());
    assert!(displacement_operators(&rest, b.Phi().subrows(1, X.len() - 1), &[&posed]).is_err());
}
