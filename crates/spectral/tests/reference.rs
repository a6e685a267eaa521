//! Agreement with stored peer outputs (scipy `eigsh` / ARPACK shift-invert, LAPACK dense) on the
//! shared 5k reference meshes. Skipped with a message when the shared data is absent.

#![allow(clippy::unwrap_used, clippy::needless_range_loop)] // tests: a panic is the failure report

mod common;

use common::{clusters, diag, sparse, subspace_sine};
use faer::Mat;
use faer::sparse::SparseColMat;
use opsurf_mesh_io::mtx::read_mtx;
use opsurf_mesh_io::npy::read_npy;
use opsurf_spectral::{EigsOptions, Mass, eigs};
use opsurf_test_support::shared_dir;
use std::path::Path;

fn load(path: &Path) -> SparseColMat<usize, f64> {
    let m = read_mtx(path).unwrap();
    sparse(m.n_rows, &m.full_triplets())
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// Relative agreement of the non-null eigenvalues, absolute (relative to λ_2) for the null one.
fn assert_evals(ours: &[f64], reference: &[f64], rel: f64, what: &str) {
    assert!(ours[0].abs() < 1e-9 * reference[1], "{what}: null eigenvalue {}", ours[0]);
    let mut worst = 0.0_f64;
    for i in 1..reference.len() {
        let e = (ours[i] - reference[i]).abs() / reference[i].abs();
        assert!(e <= rel, "{what}: pair {i}: {} vs {} (relative error {e:e})", ours[i], reference[i]);
        worst = worst.max(e);
    }
    eprintln!("{what}: max relative eigenvalue error {worst:e}");
}

#[test]
fn torus_5k_matches_arpack_and_lapack() {
    let Some(shared) = shared_dir() else {
        eprintln!("skipped: shared data not found (set OPSURF_SHARED)");
        return;
    };
    let dir = shared.join("reference/torus_5k");
    let reference = json(&dir.join("eigenvalues.json"));
    let e = &reference["eigenvalues"];
    let W = load(&dir.join("stiffness_cotan.mtx"));
    let opts = EigsOptions::default();
    for (mass_file, key, diagonal) in [
        ("mass_lumped.mtx", "cotan_lumped_dense", true),
        ("mass_lumped.mtx", "cotan_lumped_arpack", true),
        ("mass_voronoi_libigl.mtx", "cotan_voronoi_arpack", true),
        ("mass_fem.mtx", "cotan_fem_arpack", false),
    ] {
        let A = load(&dir.join(mass_file));
        let d = diag(A.as_ref());
        let m = if diagonal { Mass::Diagonal(&d) } else { Mass::Sparse(A.as_ref()) };
        let (basis, info) = eigs(W.as_ref(), m, 50, &opts).unwrap();
        assert_evals(&basis.Lambda, &floats(&e[key]), 1e-9, key);
        assert!(info.max_residual <= 1e-10 && info.orthogonality_error <= 1e-10, "{key}: {info:?}");
    }
    // The robust Laplacian pair (intrinsic Delaunay, mollified) from the same mesh.
    let (Wr, Ar) = (load(&dir.join("stiffness_robust.mtx")), load(&dir.join("mass_robust.mtx")));
    let d = diag(Ar.as_ref());
    let (basis, _) = eigs(Wr.as_ref(), Mass::Diagonal(&d), 50, &opts).unwrap();
    assert_evals(&basis.Lambda, &floats(&e["robust_arpack"]), 1e-9, "robust_arpack");
    // k = 200 (scipy's default tolerance there, so compare at 1e-8).
    let A = load(&dir.join("mass_lumped.mtx"));
    let d = diag(A.as_ref());
    let (basis, info) = eigs(W.as_ref(), Mass::Diagonal(&d), 200, &opts).unwrap();
    assert_evals(&basis.Lambda, &floats(&e["cotan_lumped_arpack_k200_all"]), 1e-8, "k200");
    assert!(info.max_residual <= 1e-10 && info.orthogonality_error <= 1e-10, "k200: {info:?}");
}

#[test]
fn tosca_cat0_matches_scipy_values_and_subspaces() {
    let Some(shared) = shared_dir() else {
        eprintln!("skipped: shared data not found (set OPSURF_SHARED)");
        return;
    };
    let dir = shared.join("reference/tosca_cat0_5k");
    let reference = json(&dir.join("reference.json"));
    let W = load(&dir.join("stiffness_cotan.mtx"));
    let A = load(&dir.join("mass_barycentric.mtx"));
    let d = diag(A.as_ref());
    let k = 100;
    let (basis, info) = eigs(W.as_ref(), Mass::Diagonal(&d), k, &EigsOptions::default()).unwrap();
    let ref_vals = floats(&reference["eigen"]["barycentric"]["eigenvalues"]);
    assert_evals(&basis.Lambda, &ref_vals, 1e-9, "cat0 barycentric");
    assert!(info.max_residual <= 1e-10 && info.orthogonality_error <= 1e-10, "{info:?}");
    // Eigenvectors: compare subspaces per eigenvalue cluster (principal angles), never entries.
    let npy = read_npy(dir.join("eigenvectors_barycentric_k100.npy")).unwrap();
    let (n, kk) = (npy.n_rows(), npy.n_cols());
    assert_eq!((n, kk), (5000, 100));
    let Phi_ref = Mat::from_fn(n, kk, |i, j| npy.data[i * kk + j]);
    let mut worst = 0.0_f64;
    for c in clusters(&ref_vals, 1e-6) {
        if c.end == k {
            continue; // a cluster cut by k is not a complete subspace
        }
        let s = subspace_sine(
            A.as_ref(),
            basis.Phi.as_ref().subcols(c.start, c.len()),
            Phi_ref.as_ref().subcols(c.start, c.len()),
        );
        // sin θ ≲ residual / gap; the gaps here are ≥ 1e-3 relative.
        assert!(s < 1e-7, "cluster {c:?}: sin θ = {s:e}");
        worst = worst.max(s);
    }
    eprintln!("cat0: max subspace sine {worst:e}");
    // The full (Galerkin) mass.
    let Af = load(&dir.join("mass_full.mtx"));
    let (basis, info) = eigs(W.as_ref(), Mass::Sparse(Af.as_ref()), k, &EigsOptions::default()).unwrap();
    assert_evals(&basis.Lambda, &floats(&reference["eigen"]["full"]["eigenvalues"]), 1e-9, "cat0 full");
    assert!(info.max_residual <= 1e-10 && info.orthogonality_error <= 1e-10, "{info:?}");
}
