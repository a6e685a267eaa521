//! Integration tests of the eigensolver: analytic spectra, invariants at scale, determinism and
//! error cases.

#![allow(clippy::unwrap_used, clippy::needless_range_loop)] // tests: a panic is the failure report

mod common;

use common::{bumpy_torus, clusters, diag, sparse, subspace_sine};
use faer::Par;
use opsurf_fem_operators::{MassKind, mass, stiffness};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::{grid, icosphere};
use opsurf_spectral::{EigsOptions, Error, Mass, Method, Shift, eigs, laplacian_basis};
use std::f64::consts::PI;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

fn krylov() -> EigsOptions {
    EigsOptions { dense_threshold: 0, ..Default::default() }
}

#[test]
fn unit_sphere_approaches_l_l_plus_1_with_multiplicity() {
    // l = 0..=5: 36 eigenpairs. Level 3 uses the dense path, levels 4 and 5 (2,562 and 10,242 vertices)
    // the block Lanczos.
    let k = 36;
    let mut previous = f64::INFINITY;
    for level in 3..=5 {
        let (basis, info) =
            laplacian_basis(&icosphere(level), k, MassKind::Lumped, &EigsOptions::default()).unwrap();
        assert_eq!(info.method, if level >= 4 { Method::BlockLanczos } else { Method::Dense });
        let mut worst = 0.0_f64;
        let mut i = 0;
        for l in 0..=5usize {
            let exact = (l * (l + 1)) as f64;
            for _ in 0..(2 * l + 1) {
                let err = (basis.Lambda[i] - exact).abs() / exact.max(1.0);
                worst = worst.max(err);
                i += 1;
            }
        }
        eprintln!("level {level}: max relative error {worst:e}, residual {:e}", info.max_residual);
        assert!(worst < 0.06, "level {level}: error {worst}");
        assert!(worst < 0.5 * previous, "level {level}: error {worst} did not decrease from {previous}");
        assert!(info.max_residual < 1e-10 && info.orthogonality_error < 1e-10, "{info:?}");
        previous = worst;
    }
}

/// Cotangent stiffness and lumped mass of the flat torus `[0, lx) × [0, ly)` sampled on an
/// `nx × ny` periodic grid split along one diagonal: right triangles, so the diagonal edges get
/// weight 0 and `W` is the 5-point stencil (weights `hy/hx`, `hx/hy`), and every vertex has
/// lumped mass `hx·hy`.
fn flat_torus(nx: usize, ny: usize, lx: f64, ly: f64) -> (faer::sparse::SparseColMat<usize, f64>, Vec<f64>) {
    let (hx, hy) = (lx / nx as f64, ly / ny as f64);
    let id = |i: usize, j: usize| (i % nx) * ny + (j % ny);
    let mut t = Vec::new();
    for i in 0..nx {
        for j in 0..ny {
            for (a, b, w) in [(id(i, j), id(i + 1, j), hy / hx), (id(i, j), id(i, j + 1), hx / hy)] {
                t.extend([(a, b, -w), (b, a, -w), (a, a, w), (b, b, w)]);
            }
        }
    }
    (sparse(nx * ny, &t), vec![hx * hy; nx * ny])
}

#[test]
fn flat_torus_matches_its_analytic_spectrum() {
    let (nx, ny, lx, ly) = (64, 40, 2.0, 1.0);
    let (W, d) = flat_torus(nx, ny, lx, ly);
    let k = 60;
    let (basis, info) = eigs(W.as_ref(), Mass::Diagonal(&d), k, &EigsOptions::default()).unwrap();
    assert_eq!(info.method, Method::BlockLanczos);
    let (hx, hy) = (lx / nx as f64, ly / ny as f64);
    let mut discrete = Vec::new();
    let mut continuum = Vec::new();
    for p in 0..nx {
        for q in 0..ny {
            let sp = (PI * p as f64 / nx as f64).sin();
            let sq = (PI * q as f64 / ny as f64).sin();
            discrete.push(4.0 * sp * sp / (hx * hx) + 4.0 * sq * sq / (hy * hy));
            let (pp, qq) = (p.min(nx - p) as f64, q.min(ny - q) as f64);
            continuum.push((2.0 * PI * pp / lx).powi(2) + (2.0 * PI * qq / ly).powi(2));
        }
    }
    discrete.sort_by(f64::total_cmp);
    continuum.sort_by(f64::total_cmp);
    for i in 1..k {
        let rel = (basis.Lambda[i] - discrete[i]).abs() / discrete[i];
        assert!(rel < 1e-10, "pair {i}: {} vs discrete {}", basis.Lambda[i], discrete[i]);
        // The continuum spectrum is approached to second order: within 3% for these modes.
        assert!((basis.Lambda[i] - continuum[i]).abs() / continuum[i] < 0.03, "pair {i} vs continuum");
    }
    assert!(basis.Lambda[0].abs() < 1e-9);
    assert!(info.max_residual < 1e-10 && info.orthogonality_error < 1e-10, "{info:?}");
}

#[test]
fn neumann_rectangle_matches_its_discrete_and_continuum_spectrum() {
    // On a right-triangle grid the Voronoi mass gives exact half and quarter cells at the
    // boundary, so the discrete Neumann spectrum is 4 sin²(πp/2nx)/hx² + 4 sin²(πq/2ny)/hy².
    let (nx, ny, lx, ly) = (48, 30, 1.6, 1.0);
    let mesh = grid(nx, ny, lx, ly, false);
    let k = 40;
    for options in [EigsOptions::default(), krylov()] {
        let (basis, info) = laplacian_basis(&mesh, k, MassKind::Voronoi, &options).unwrap();
        let (hx, hy) = (lx / nx as f64, ly / ny as f64);
        let mut discrete = Vec::new();
        let mut continuum = Vec::new();
        for p in 0..=nx {
            for q in 0..=ny {
                let sp = (PI * p as f64 / (2 * nx) as f64).sin();
                let sq = (PI * q as f64 / (2 * ny) as f64).sin();
                discrete.push(4.0 * sp * sp / (hx * hx) + 4.0 * sq * sq / (hy * hy));
                continuum.push(PI * PI * ((p as f64 / lx).powi(2) + (q as f64 / ly).powi(2)));
            }
        }
        discrete.sort_by(f64::total_cmp);
        continuum.sort_by(f64::total_cmp);
        for i in 1..k {
            assert!((basis.Lambda[i] - discrete[i]).abs() < 1e-9 * discrete[i], "{:?} pair {i}", info.method);
            assert!((basis.Lambda[i] - continuum[i]).abs() < 0.03 * continuum[i], "pair {i} vs continuum");
        }
        assert!(basis.Lambda[0].abs() < 1e-9);
        assert!(info.max_residual < 1e-10 && info.orthogonality_error < 1e-10, "{info:?}");
    }
}

fn union(a: &TriMesh, b: &TriMesh, scale: f64, offset: f64) -> TriMesh {
    let mut p = a.positions().to_vec();
    let n = p.len() as u32;
    p.extend(b.positions().iter().map(|x| [scale * x[0] + offset, scale * x[1], scale * x[2]]));
    let mut f = a.faces().to_vec();
    f.extend(b.faces().iter().map(|t| t.map(|i| i + n)));
    TriMesh::new(p, f).unwrap()
}

#[test]
fn disconnected_mesh_has_one_null_mode_per_component() {
    let s = icosphere(3);
    let mesh = union(&s, &s, 2.0, 5.0);
    let k = 24;
    let (basis, info) = laplacian_basis(&mesh, k, MassKind::Lumped, &krylov()).unwrap();
    let (dense, _) = laplacian_basis(&mesh, k, MassKind::Lumped, &EigsOptions::default()).unwrap();
    assert!(basis.Lambda[0].abs() < 1e-9 && basis.Lambda[1].abs() < 1e-9, "{:?}", &basis.Lambda[..3]);
    assert!(basis.Lambda[2] > 0.4);
    // The union's spectrum is the sorted union of the spectra (the sphere of radius 2 has λ/4).
    let (one, _) = laplacian_basis(&s, k, MassKind::Lumped, &EigsOptions::default()).unwrap();
    let mut expected: Vec<f64> = one
        .Lambda
        .iter()
        .chain(one.Lambda.iter().map(|l| l / 4.0).collect::<Vec<_>>().iter())
        .copied()
        .collect();
    expected.sort_by(f64::total_cmp);
    for i in 2..k {
        assert!((basis.Lambda[i] - expected[i]).abs() < 1e-9 * expected[i], "pair {i}");
        assert!((basis.Lambda[i] - dense.Lambda[i]).abs() < 1e-9 * expected[i], "pair {i}");
    }
    // The normwise backward error follows the Lanczos tolerance (1e-10 relative to θ):
    // measured 7e-12 here, 3.5e-12 at tol = 1e-11, below 1e-12 at 1e-13.
    assert!(
        info.max_residual < 1e-10 && info.max_backward_error < 1e-11 && info.orthogonality_error < 1e-10,
        "{info:?}"
    );
}

#[test]
fn the_automatic_block_holds_every_null_mode() {
    // Six separate spheres: six zero eigenvalues, more than the automatic base block of 4 for
    // k ≤ 128, so the block is raised to the number of components.
    let s = icosphere(2);
    let mut mesh = s.clone();
    for c in 1..6 {
        mesh = union(&mesh, &s, 1.0, 3.0 * f64::from(c));
    }
    let k = 12;
    let (basis, info) = laplacian_basis(&mesh, k, MassKind::Lumped, &krylov()).unwrap();
    assert_eq!(info.block_size, 6, "{info:?}");
    assert!(basis.Lambda[..6].iter().all(|l| l.abs() < 1e-9), "{:?}", &basis.Lambda[..7]);
    // Then the six copies of l = 1 (λ ≈ 2 on the unit icosphere), multiplicity 18.
    assert!(basis.Lambda[6..].iter().all(|l| (l - 2.0).abs() < 0.05), "{:?}", &basis.Lambda[6..]);
    assert!(info.max_residual < 1e-10 && info.orthogonality_error < 1e-10, "{info:?}");
    // A fixed block is kept as given; the default otherwise depends on k and n.
    let (_, fixed) =
        laplacian_basis(&s, k, MassKind::Lumped, &EigsOptions { block_size: Some(8), ..krylov() }).unwrap();
    assert_eq!(fixed.block_size, 8);
    let (_, large_k) = laplacian_basis(&mesh, 130, MassKind::Lumped, &krylov()).unwrap();
    assert_eq!(large_k.block_size, 8);
}

#[test]
fn galerkin_krylov_matches_dense_as_subspaces() {
    let mesh = icosphere(3);
    let k = 40;
    let W = stiffness(&mesh);
    let A = mass(&mesh, MassKind::Galerkin);
    let (dense, di) = eigs(W.as_ref(), Mass::Sparse(A.as_ref()), k, &EigsOptions::default()).unwrap();
    let (lz, li) = eigs(W.as_ref(), Mass::Sparse(A.as_ref()), k, &krylov()).unwrap();
    assert_eq!((di.method, li.method), (Method::Dense, Method::BlockLanczos));
    for i in 0..k {
        assert!((dense.Lambda[i] - lz.Lambda[i]).abs() <= 1e-9 * dense.Lambda[i].abs().max(1.0), "pair {i}");
    }
    // The last cluster may be cut by k: compare complete clusters only.
    for c in clusters(&dense.Lambda, 1e-6) {
        if c.end == k {
            continue;
        }
        let s = subspace_sine(
            A.as_ref(),
            dense.Phi.as_ref().subcols(c.start, c.len()),
            lz.Phi.as_ref().subcols(c.start, c.len()),
        );
        assert!(s < 1e-7, "cluster {c:?}: sin θ = {s:e}");
    }
    assert!(li.max_residual < 1e-10 && li.orthogonality_error < 1e-10, "{li:?}");
    assert!(di.max_residual < 1e-10 && di.orthogonality_error < 1e-10, "{di:?}");
}

#[test]
fn residual_and_orthogonality_at_5k() {
    let mesh = bumpy_torus(100, 50);
    assert_eq!(mesh.n_vertices(), 5000);
    for (k, kind) in
        [(50, MassKind::Lumped), (100, MassKind::Lumped), (200, MassKind::Lumped), (100, MassKind::Galerkin)]
    {
        let (basis, info) = laplacian_basis(&mesh, k, kind, &EigsOptions::default()).unwrap();
        eprintln!("5k k={k} {kind:?}: {info:?}");
        assert_eq!(basis.k(), k);
        assert!(info.max_residual <= 1e-10, "k={k} {kind:?}: {info:?}");
        assert!(info.orthogonality_error <= 1e-10, "k={k} {kind:?}: {info:?}");
        // Measured 1.1e-12 at most (the default tol = 1e-10; below 1e-12 with 1e-13).
        assert!(info.max_backward_error <= 1e-11, "k={k} {kind:?}: {info:?}");
        assert!(basis.Lambda.windows(2).all(|w| w[0] <= w[1]));
    }
}

#[test]
fn refinement_reaches_a_stricter_residual_target() {
    // The Lanczos test bounds the shift-inverted residual; a target below what it delivers
    // makes the solver refine the pairs that miss it (shift-inverted subspace iteration and
    // Rayleigh–Ritz on the pencil), without changing the eigenvalues or the subspaces.
    let mesh = bumpy_torus(100, 50);
    let W = stiffness(&mesh);
    for kind in [MassKind::Lumped, MassKind::Galerkin] {
        let A = mass(&mesh, kind);
        let d = diag(A.as_ref());
        let m = || if kind == MassKind::Lumped { Mass::Diagonal(&d) } else { Mass::Sparse(A.as_ref()) };
        // Block 8 at the default tolerance leaves residuals of ~1e-11, well above the rounding
        // floor, to refine (the automatic block 4 converges further, to 2.5e-12, and a target
        // 20× below that is at the floor).
        let tol = 1e-10;
        let off = EigsOptions { residual_target: f64::INFINITY, tol, block_size: Some(8), ..krylov() };
        let (plain, pi) = eigs(W.as_ref(), m(), 60, &off).unwrap();
        assert_eq!(pi.refinements, 0);
        let target = pi.max_residual / 20.0;
        let strict = EigsOptions { residual_target: target, tol, block_size: Some(8), ..krylov() };
        let (refined, ri) = eigs(W.as_ref(), m(), 60, &strict).unwrap();
        eprintln!(
            "{kind:?}: residual {:e} -> {:e} (target {target:e}), {ri:?}",
            pi.max_residual, ri.max_residual
        );
        assert!(ri.refinements >= 1, "{ri:?}");
        assert!(ri.solves > pi.solves && ri.solves <= pi.solves + 2 * 60, "{ri:?}");
        assert!(ri.max_residual <= target, "{ri:?}");
        assert!(ri.orthogonality_error <= pi.orthogonality_error.max(1e-13), "{ri:?}");
        for (a, b) in plain.Lambda.iter().zip(&refined.Lambda) {
            assert!((a - b).abs() <= 1e-11 * b.abs().max(1.0), "{a} vs {b}");
        }
        for c in clusters(&plain.Lambda, 1e-6) {
            let s = subspace_sine(
                A.as_ref(),
                plain.Phi.as_ref().subcols(c.start, c.len()),
                refined.Phi.as_ref().subcols(c.start, c.len()),
            );
            assert!(s < 1e-8, "{kind:?} cluster {c:?}: sin θ = {s:e}");
        }
    }
}

#[test]
fn residual_and_orthogonality_at_50k() {
    let mesh = bumpy_torus(316, 158);
    assert_eq!(mesh.n_vertices(), 49_928);
    for k in [50, 100, 200] {
        let (basis, info) = laplacian_basis(&mesh, k, MassKind::Lumped, &EigsOptions::default()).unwrap();
        eprintln!("50k k={k}: {info:?}");
        assert!(info.max_residual <= 1e-10, "k={k}: {info:?}");
        assert!(info.orthogonality_error <= 1e-10, "k={k}: {info:?}");
        assert!(basis.Lambda[0].abs() < 1e-8 && basis.Lambda[1] > 0.0);
    }
}

#[test]
fn constant_mode_sign_and_scaling() {
    let mesh = icosphere(3);
    let (basis, _) = laplacian_basis(&mesh, 10, MassKind::Lumped, &krylov()).unwrap();
    let area: f64 = diag(mass(&mesh, MassKind::Lumped).as_ref()).iter().sum();
    let c = 1.0 / area.sqrt();
    for i in 0..mesh.n_vertices() {
        assert!((basis.Phi[(i, 0)] - c).abs() < 1e-10 * c);
    }
    // Sign rule on every column: the first entry with |φ_i| ≥ max|φ|/2 is positive.
    for j in 0..basis.k() {
        let col: Vec<f64> = (0..mesh.n_vertices()).map(|i| basis.Phi[(i, j)]).collect();
        let max = col.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        assert!(*col.iter().find(|x| x.abs() >= 0.5 * max).unwrap() > 0.0);
    }
    // Scaling the mesh by s leaves W unchanged, scales A by s², Λ by 1/s², Φ by 1/s.
    let s = 3.0;
    let big = mesh.with_positions(mesh.positions().iter().map(|p| p.map(|x| s * x)).collect()).unwrap();
    let (scaled, _) = laplacian_basis(&big, 10, MassKind::Lumped, &krylov()).unwrap();
    for i in 1..10 {
        assert!((scaled.Lambda[i] * s * s - basis.Lambda[i]).abs() < 1e-9 * basis.Lambda[i]);
    }
}

#[test]
fn deterministic_for_a_given_thread_count() {
    let mesh = bumpy_torus(60, 40);
    for par in [Par::Seq, Par::rayon(2)] {
        let opts = EigsOptions { par, dense_threshold: 0, ..Default::default() };
        let (a, _) = laplacian_basis(&mesh, 30, MassKind::Lumped, &opts).unwrap();
        let (b, _) = laplacian_basis(&mesh, 30, MassKind::Lumped, &opts).unwrap();
        assert!(a.Lambda.iter().zip(&b.Lambda).all(|(x, y)| x.to_bits() == y.to_bits()));
        for j in 0..30 {
            for i in 0..mesh.n_vertices() {
                assert_eq!(a.Phi[(i, j)].to_bits(), b.Phi[(i, j)].to_bits());
            }
        }
    }
}

#[test]
fn progress_callback_and_absolute_shift() {
    let calls = Arc::new(AtomicUsize::new(0));
    let c = calls.clone();
    let opts = EigsOptions {
        shift: Shift::Absolute(-0.01),
        progress: Some(Arc::new(move |p| {
            assert_eq!(p.wanted, 20);
            c.fetch_add(1, Ordering::Relaxed);
        })),
        ..krylov()
    };
    let (_, info) = laplacian_basis(&icosphere(3), 20, MassKind::Lumped, &opts).unwrap();
    assert_eq!(info.sigma, -0.01);
    assert!(calls.load(Ordering::Relaxed) > info.restarts);
}

#[test]
fn clear_errors_on_bad_input() {
    let mesh = icosphere(1);
    let n = mesh.n_vertices();
    let W = stiffness(&mesh);
    let d = diag(mass(&mesh, MassKind::Lumped).as_ref());
    let o = EigsOptions::default();
    assert_eq!(
        eigs(W.as_ref(), Mass::Diagonal(&d), n + 1, &o).unwrap_err(),
        Error::TooManyEigenpairs { k: n + 1, n }
    );
    assert_eq!(eigs(W.as_ref(), Mass::Diagonal(&d), 0, &o).unwrap_err(), Error::ZeroK);
    let empty = sparse(0, &[]);
    assert_eq!(eigs(empty.as_ref(), Mass::Diagonal(&[]), 1, &o).unwrap_err(), Error::Empty);
    assert!(matches!(eigs(W.as_ref(), Mass::Diagonal(&d[1..]), 3, &o), Err(Error::ShapeMismatch { .. })));
    let mut bad = d.clone();
    bad[7] = f64::NAN;
    assert!(matches!(
        eigs(W.as_ref(), Mass::Diagonal(&bad), 3, &o),
        Err(Error::NonFinite { matrix: "A", row: 7, .. })
    ));
    bad[7] = 0.0;
    assert_eq!(
        eigs(W.as_ref(), Mass::Diagonal(&bad), 3, &o).unwrap_err(),
        Error::MassNotPositive { vertex: 7, mass: 0.0 }
    );
    let nan_w = sparse(n, &[(0, 0, f64::NAN), (1, 1, 1.0)]);
    assert!(matches!(
        eigs(nan_w.as_ref(), Mass::Diagonal(&d), 3, &o),
        Err(Error::NonFinite { matrix: "W", row: 0, col: 0, .. })
    ));
    let pos = EigsOptions { shift: Shift::Absolute(0.5), ..krylov() };
    assert_eq!(
        eigs(W.as_ref(), Mass::Diagonal(&d), 3, &pos).unwrap_err(),
        Error::InvalidShift { sigma: 0.5 }
    );
    let tol = EigsOptions { tol: 0.0, ..o.clone() };
    assert!(matches!(
        eigs(W.as_ref(), Mass::Diagonal(&d), 3, &tol),
        Err(Error::InvalidOption { name: "tol", .. })
    ));
    for bad in [0.0, -1.0, f64::NAN] {
        let target = EigsOptions { residual_target: bad, ..o.clone() };
        assert!(matches!(
            eigs(W.as_ref(), Mass::Diagonal(&d), 3, &target),
            Err(Error::InvalidOption { name: "residual_target", .. })
        ));
    }
    // No restart allowed and a basis too small to converge at once: an error, never a partial result.
    let big = icosphere(4);
    let tight = EigsOptions { max_restarts: 0, block_size: Some(2), basis_size: Some(30), ..krylov() };
    assert!(matches!(
        laplacian_basis(&big, 20, MassKind::Lumped, &tight),
        Err(Error::NotConverged { k: 20, restarts: 0, .. })
    ));
    // An indefinite "stiffness": W − σA is not positive definite.
    let neg = sparse(n, &(0..n).map(|i| (i, i, -1.0)).collect::<Vec<_>>());
    assert!(matches!(eigs(neg.as_ref(), Mass::Diagonal(&d), 3, &krylov()), Err(Error::Factorization { .. })));
    // Messages are lower-case without a final period.
    let msg = Error::TooManyEigenpairs { k: 5, n: 3 }.to_string();
    assert_eq!(msg, "k = 5 eigenpairs requested but the problem has only n = 3");
}

#[test]
fn k_equal_n_uses_the_dense_path() {
    let mesh = icosphere(1);
    let n = mesh.n_vertices();
    let (basis, info) = laplacian_basis(&mesh, n, MassKind::Galerkin, &krylov()).unwrap();
    assert_eq!((info.method, basis.k()), (Method::Dense, n));
    assert!(info.orthogonality_error < 1e-12 && info.max_residual < 1e-12, "{info:?}");
}

#[test]
fn thick_restarts_and_larger_blocks_keep_the_analytic_spectra() {
    // A basis only k + 4b wide forces several thick restarts; blocks of 4, 8 and 16 columns
    // exercise the narrow, one-group and multi-group row-major solves, on one and two threads.
    let sphere = icosphere(4);
    let (W, d) = flat_torus(64, 40, 2.0, 1.0);
    let (reference, _) = laplacian_basis(&sphere, 36, MassKind::Lumped, &EigsOptions::default()).unwrap();
    for (block_size, par) in [(4, Par::Seq), (8, Par::rayon(2)), (16, Par::Seq), (16, Par::rayon(2))] {
        let k = 36;
        let opts = EigsOptions {
            block_size: Some(block_size),
            basis_size: Some(k + 4 * block_size),
            par,
            ..krylov()
        };
        let (basis, info) = laplacian_basis(&sphere, k, MassKind::Lumped, &opts).unwrap();
        assert!(info.restarts >= 2, "b={block_size}: {info:?}");
        assert!(info.max_residual <= 1e-10 && info.orthogonality_error <= 1e-10, "b={block_size}: {info:?}");
        for i in 1..k {
            let rel = (basis.Lambda[i] - reference.Lambda[i]).abs() / reference.Lambda[i];
            assert!(
                rel < 1e-9,
                "sphere b={block_size} pair {i}: {} vs {}",
                basis.Lambda[i],
                reference.Lambda[i]
            );
        }
        // The multiplicities 2l + 1 of the sphere's spectrum survive the restarts.
        assert!((basis.Lambda[35] - basis.Lambda[25]).abs() < 0.01 * basis.Lambda[35]);
        let k = 60;
        let opts = EigsOptions {
            block_size: Some(block_size),
            basis_size: Some(k + 4 * block_size),
            par,
            ..krylov()
        };
        let (torus, info) = eigs(W.as_ref(), Mass::Diagonal(&d), k, &opts).unwrap();
        assert!(info.restarts >= 1, "torus b={block_size}: {info:?}");
        assert!(
            info.max_residual <= 1e-10 && info.orthogonality_error <= 1e-10,
            "torus b={block_size}: {info:?}"
        );
        let (hx, hy) = (2.0 / 64.0, 1.0 / 40.0);
        let mut discrete: Vec<f64> = (0..64)
            .flat_map(|p| (0..40).map(move |q| (p, q)))
            .map(|(p, q)| {
                let sp = (PI * p as f64 / 64.0).sin();
                let sq = (PI * q as f64 / 40.0).sin();
                4.0 * sp * sp / (hx * hx) + 4.0 * sq * sq / (hy * hy)
            })
            .collect();
        discrete.sort_by(f64::total_cmp);
        for i in 1..k {
            let rel = (torus.Lambda[i] - discrete[i]).abs() / discrete[i];
            assert!(rel < 1e-10, "torus b={block_size} pair {i}: {} vs {}", torus.Lambda[i], discrete[i]);
        }
    }
}
