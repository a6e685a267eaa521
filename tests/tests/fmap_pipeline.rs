//! The matching pipeline end to end ([`opsurf_fmap::match_shapes`]; the `opsurf match` binary is
//! tested in `crates/cli/tests/match_cmd.rs`):
//!
//! * a mesh matched to itself gives `C_12 = I` (up to the solver) and the identity point map;
//! * a mesh matched to a randomly permuted, rigidly moved copy gives `C_12 ≈ diag(±1)` (a
//!   generic mesh has a simple spectrum, so eigenvectors agree up to sign) and exactly the
//!   permutation as point map, in both directions.

use faer::Mat;
use opsurf_fmap::{FitConfig, MatchResult, NoProgress, PipelineConfig, Stage, ZoomOutConfig, match_shapes};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::perturbed_icosphere;

/// Small sizes so that the test runs in well under a second per pipeline (dense eigensolver).
fn config() -> PipelineConfig {
    PipelineConfig {
        k_basis: 30,
        descriptor_k: 30,
        n_descriptors: 50,
        fit: FitConfig { k1: 20, k2: 20, ..FitConfig::default() },
        zoomout: Some(ZoomOutConfig { k_max: 30, step: 5, ..ZoomOutConfig::default() }),
        // Dense ZoomOut: its C is exactly diag(±1) for a permuted copy (the sampled fit is not).
        zoomout_samples: None,
        reverse_map: true,
        ..PipelineConfig::default()
    }
}

fn mesh() -> TriMesh {
    perturbed_icosphere(3, 0.2, 7) // 642 vertices, generic
}

/// `max |C − diag(s)|` where `s_i = sign(C_ii)`, and the smallest `|C_ii|`.
fn distance_to_signed_identity(C: faer::MatRef<'_, f64>) -> (f64, f64) {
    let mut worst = 0.0_f64;
    let mut min_diag = f64::INFINITY;
    for j in 0..C.ncols() {
        for i in 0..C.nrows() {
            let target = if i == j { C[(i, i)].signum() } else { 0.0 };
            worst = worst.max((C[(i, j)] - target).abs());
        }
        min_diag = min_diag.min(C[(j, j)].abs());
    }
    (worst, min_diag)
}

/// A deterministic pseudo-random permutation of 0..n (a xorshift Fisher–Yates shuffle).
fn permutation(n: usize, seed: u64) -> Vec<u32> {
    let mut p: Vec<u32> = (0..n as u32).collect();
    let mut s = seed;
    for i in (1..n).rev() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        let j = (s % (i as u64 + 1)) as usize;
        p.swap(i, j);
    }
    p
}

/// The inverse permutation.
fn inverse(perm: &[u32]) -> Vec<u32> {
    let mut inverse = vec![0u32; perm.len()];
    for (i, &p) in perm.iter().enumerate() {
        inverse[p as usize] = i as u32;
    }
    inverse
}

/// The copy of `mesh` whose vertex `i` is vertex `perm[i]` of `mesh`, rotated and translated.
fn permuted_moved_copy(mesh: &TriMesh, perm: &[u32]) -> TriMesh {
    let inverse = inverse(perm);
    let (c, s) = (0.8_f64.cos(), 0.8_f64.sin());
    let positions: Vec<[f64; 3]> = perm
        .iter()
        .map(|&p| {
            let [x, y, z] = mesh.positions()[p as usize];
            // rotation about the axis (1, 1, 0)/√2 composed with one about z, then a shift
            let (x, y) = (c * x - s * y, s * x + c * y);
            let (y, z) = (c * y - s * z, s * y + c * z);
            [x + 3.0, y - 1.0, z + 0.5]
        })
        .collect();
    let faces: Vec<[u32; 3]> = mesh.faces().iter().map(|f| f.map(|v| inverse[v as usize])).collect();
    TriMesh::new(positions, faces).expect("a valid permuted copy")
}

fn run(mesh1: &TriMesh, mesh2: &TriMesh) -> MatchResult {
    let mut stages = Vec::new();
    let mut progress = |e: opsurf_fmap::Event| stages.push(e);
    let result = match_shapes(mesh1, mesh2, &config(), &mut progress).expect("the pipeline runs");
    let started: Vec<Stage> = stages
        .iter()
        .filter_map(|e| if let opsurf_fmap::Event::Started(s) = e { Some(*s) } else { None })
        .collect();
    assert_eq!(
        started,
        [
            Stage::Bases,
            Stage::Descriptors,
            Stage::Fit,
            Stage::InitialPointMap,
            Stage::Icp,
            Stage::ZoomOut,
            Stage::ReversePointMap
        ]
    );
    result
}

#[test]
fn a_mesh_matched_to_itself_gives_the_identity() {
    let mesh = mesh();
    let result = run(&mesh, &mesh);
    let n = mesh.n_vertices();
    let identity: Vec<u32> = (0..n as u32).collect();
    assert_eq!(result.T_21_fit.T_21(), identity.as_slice(), "initial map");
    assert_eq!(result.T_21.T_21(), identity.as_slice(), "final map");
    assert_eq!(result.T_12.as_ref().expect("reverse map").T_21(), identity.as_slice(), "reverse map");
    let (fit_off, fit_diag) = distance_to_signed_identity(result.C_12_fit.C_12());
    // The fit's ridge (1e-10 relative) pulls ill-conditioned descriptor directions slightly
    // towards 0: measured 5e-6 here.
    assert!(fit_off < 1e-4 && fit_diag > 0.999, "fitted C is not I: max |C − I| = {fit_off:.3e}");
    for j in 0..result.C_12_fit.k1() {
        assert!(result.C_12_fit.C_12()[(j, j)] > 0.0, "C_12 = +I on identical bases");
    }
    let (off, _) = distance_to_signed_identity(result.C_12.C_12());
    assert!(off < 1e-9, "ZoomOut C is not I: {off:.3e}");
    assert_eq!(result.C_12.k1(), 30);
    let t = &result.info.timings;
    assert!(t.total >= t.bases + t.fit && t.bases > 0.0);
    assert!(result.info.fit.descriptor_energy < 1e-12, "P1 = P2, so C = I has zero energy");
}

#[test]
fn a_permuted_rigidly_moved_copy_gives_diag_pm1_and_the_permutation() {
    let mesh = mesh();
    let perm = permutation(mesh.n_vertices(), 0x9e3779b97f4a7c15);
    let copy = permuted_moved_copy(&mesh, &perm);
    // Shape 1 = the original, shape 2 = the copy: T_21[y] = perm[y].
    let result = run(&mesh, &copy);
    assert_eq!(result.T_21.T_21(), perm.as_slice(), "final T_21 is the permutation");
    assert_eq!(result.T_21_fit.T_21(), perm.as_slice(), "initial T_21 is the permutation");
    let inverse = inverse(&perm);
    assert_eq!(result.T_12.as_ref().expect("reverse map").T_21(), inverse.as_slice(), "T_12 = perm⁻¹");
    let (off, min_diag) = distance_to_signed_identity(result.C_12.C_12());
    assert!(off < 1e-6 && min_diag > 0.999_999, "C_12 is not diag(±1): {off:.3e}, min |C_ii| {min_diag}");
    let (off_fit, _) = distance_to_signed_identity(result.C_12_fit.C_12());
    assert!(off_fit < 1e-4, "fitted C is not diag(±1): {off_fit:.3e}");
    // C is orthogonal: Cᵀ C = I.
    let C = result.C_12.C_12();
    let CtC: Mat<f64> = C.transpose() * C;
    for i in 0..CtC.nrows() {
        for j in 0..CtC.ncols() {
            let e = if i == j { 1.0 } else { 0.0 };
            assert!((CtC[(i, j)] - e).abs() < 1e-9);
        }
    }
}

/// Fast ZoomOut ends with the dense step (`final_projection`): the final map is the
/// A-weighted projection of ZoomOut's point map, exactly diag(±1) for a permuted copy, and both
/// point maps (one shared product) are exactly the permutation and its inverse. Without the
/// step, the final map is the sampled least-squares fit.
#[test]
fn fast_zoomout_ends_with_the_projected_map_and_exact_point_maps() {
    let mesh = mesh();
    let perm = permutation(mesh.n_vertices(), 0x51ed_2701);
    let copy = permuted_moved_copy(&mesh, &perm);
    let fast = PipelineConfig { zoomout_samples: Some(120), ..config() };
    let mut started = Vec::new();
    let mut progress = |e: opsurf_fmap::Event| {
        if let opsurf_fmap::Event::Started(s) = e {
            started.push(s);
        }
    };
    let result = match_shapes(&mesh, &copy, &fast, &mut progress).expect("the pipeline runs");
    assert_eq!(started[started.len() - 2..], [Stage::ZoomOut, Stage::FinalMap], "{started:?}");
    assert!(result.info.timings.final_map > 0.0 && result.info.timings.reverse_point_map == 0.0);
    assert_eq!(result.T_21.T_21(), perm.as_slice(), "T_21 is the permutation");
    let inverse = inverse(&perm);
    assert_eq!(result.T_12.as_ref().expect("reverse map").T_21(), inverse.as_slice(), "T_12 = perm⁻¹");
    let (off, min_diag) = distance_to_signed_identity(result.C_12.C_12());
    assert!(off < 1e-9 && min_diag > 0.999_999_999, "C_12 is not diag(±1): {off:.3e}");
    let sampled = PipelineConfig { final_projection: false, ..fast };
    let plain = match_shapes(&mesh, &copy, &sampled, &mut NoProgress).expect("the pipeline runs");
    let (off_sampled, _) = distance_to_signed_identity(plain.C_12.C_12());
    assert!(off_sampled > 1e3 * off.max(1e-15), "the sampled fit is approximate: {off_sampled:.3e}");
}

#[test]
fn inconsistent_sizes_are_errors_not_panics() {
    let mesh = mesh();
    let mut c = config();
    c.fit.k1 = 40; // above k_basis = 30
    c.fit.k2 = 40;
    let err = match_shapes(&mesh, &mesh, &c, &mut NoProgress).expect_err("k_fit > k_basis");
    assert!(err.to_string().contains("k_basis"), "{err}");
    let mut c = config();
    c.k_basis = 700; // more eigenpairs than the 642 vertices
    c.descriptor_k = 30;
    assert!(match_shapes(&mesh, &mesh, &c, &mut NoProgress).is_err());
}

fn scaled(mesh: &TriMesh, s: f64) -> TriMesh {
    mesh.with_positions(mesh.positions().iter().map(|p| p.map(|x| x * s)).collect()).expect("finite")
}

#[test]
fn the_maps_do_not_depend_on_the_units_of_the_meshes() {
    // Two different generic shapes; the second pair is the first with shape 1 scaled by α and
    // shape 2 by β. With the default unit-area normalisation every stage sees the same shapes,
    // so the point maps are equal and C_12 changes only by the factor of the bases (β/α).
    let (m1, m2) = (mesh(), perturbed_icosphere(3, 0.25, 11));
    let (alpha, beta) = (0.01, 30.0);
    let c = PipelineConfig { reverse_map: false, ..config() };
    let a = match_shapes(&m1, &m2, &c, &mut NoProgress).expect("the pipeline runs");
    let (s1, s2) = (scaled(&m1, alpha), scaled(&m2, beta));
    let b = match_shapes(&s1, &s2, &c, &mut NoProgress).expect("the pipeline runs");
    assert_eq!(a.T_21.T_21(), b.T_21.T_21());
    assert_eq!(a.T_21_fit.T_21(), b.T_21_fit.T_21());
    let (Ca, Cb) = (a.C_12.C_12(), b.C_12.C_12());
    let scale = Ca.norm_max();
    for j in 0..Ca.ncols() {
        for i in 0..Ca.nrows() {
            assert!(
                (Cb[(i, j)] - Ca[(i, j)] * beta / alpha).abs() <= 1e-9 * scale * beta / alpha,
                "C_12[{i},{j}]"
            );
        }
    }
    // The returned bases are those of the given meshes: Λ scales like 1/area, and
    // Φᵀ A Φ = I with the given mesh's own mass.
    for (l, m) in a.basis1.Lambda.iter().zip(&b.basis1.Lambda).skip(1) {
        assert!((m - l / (alpha * alpha)).abs() <= 1e-9 * m.abs(), "{l} vs {m}");
    }
    let A = opsurf_fem_operators::mass(&s2, opsurf_fem_operators::MassKind::Lumped);
    let P = b.basis2.Phi();
    let mut AP = Mat::<f64>::zeros(P.nrows(), P.ncols());
    faer::sparse::linalg::matmul::sparse_dense_matmul(
        AP.as_mut(),
        faer::Accum::Replace,
        A.as_ref(),
        P,
        1.0,
        faer::Par::Seq,
    );
    let G = P.transpose() * &AP;
    for j in 0..G.ncols() {
        for i in 0..G.nrows() {
            let e = G[(i, j)] - if i == j { 1.0 } else { 0.0 };
            assert!(e.abs() < 1e-9, "(Φᵀ A Φ − I)[{i},{j}] = {e:e}");
        }
    }
    // Without the normalisation the pipeline does see the units (pyFM's behaviour).
    let raw = PipelineConfig { normalize_area: false, ..c };
    let ra = match_shapes(&m1, &m2, &raw, &mut NoProgress).expect("the pipeline runs");
    let rb = match_shapes(&s1, &s2, &raw, &mut NoProgress).expect("the pipeline runs");
    let (Ra, Rb) = (ra.C_12_fit.C_12(), rb.C_12_fit.C_12());
    let mut diff = 0.0_f64;
    for j in 0..Ra.ncols() {
        for i in 0..Ra.nrows() {
            diff = diff.max((Rb[(i, j)] * alpha / beta - Ra[(i, j)]).abs());
        }
    }
    assert!(diff > 1e-6, "the unnormalised fit should depend on the units (difference {diff:e})");
}
