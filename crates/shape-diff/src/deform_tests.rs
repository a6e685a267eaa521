//! Tests of the deformation operators: spec part 2 §9 items 10–12 (finite differences, edge
//! form, rigid motions, scaling identities, kernel dimensions) and the basis operators.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use crate::deform::{Deformable, DeformableSolid, DeformableSurface, flatten, project};
use crate::deform_basis::BasisOperators;
use crate::error::Error;
use faer::Mat;
use faer::sparse::SparseColMat;
use opsurf_mesh_io::TetMesh;
use opsurf_mesh_io::generate::{grid, perturbed_icosphere, tet_cube};
use opsurf_test_support::{rand_points, rand_vec};

fn dense(S: &SparseColMat<usize, f64>) -> Mat<f64> {
    S.as_ref().to_dense()
}

fn fro(M: &Mat<f64>) -> f64 {
    M.norm_l2()
}

fn rel(A: &SparseColMat<usize, f64>, B: &SparseColMat<usize, f64>) -> f64 {
    let (a, b) = (dense(A), dense(B));
    fro(&(&a - &b)) / fro(&b).max(f64::MIN_POSITIVE)
}

fn surface() -> DeformableSurface {
    Deformable::from_mesh(&perturbed_icosphere(1, 0.15, 3)).unwrap()
}

fn solid() -> DeformableSolid {
    let (p, t) = tet_cube(2).into_parts();
    let r = rand_vec(3 * p.len(), 11);
    let p = p.iter().enumerate().map(|(v, x)| [0, 1, 2].map(|d| x[d] + 0.08 * r[3 * v + d])).collect();
    Deformable::from_tet_mesh(&TetMesh::new(p, t).unwrap()).unwrap()
}

fn add(X: &[[f64; 3]], U: &[[f64; 3]], h: f64) -> Vec<[f64; 3]> {
    X.iter().zip(U).map(|(x, u)| [0, 1, 2].map(|d| x[d] + h * u[d])).collect()
}

fn central_difference<const V: usize>(s: &Deformable<V>, U: &[[f64; 3]], h: f64) -> Mat<f64> {
    let X = s.positions();
    let plus = dense(&s.unified(&add(X, U, h)).unwrap());
    let minus = dense(&s.unified(&add(X, U, -h)).unwrap());
    Mat::from_fn(plus.nrows(), plus.ncols(), |i, j| (plus[(i, j)] - minus[(i, j)]) / (2.0 * h))
}

fn rigid(X: &[[f64; 3]], w: [f64; 3], b: [f64; 3]) -> Vec<[f64; 3]> {
    X.iter()
        .map(|x| {
            [
                w[1] * x[2] - w[2] * x[1] + b[0],
                w[2] * x[0] - w[0] * x[2] + b[1],
                w[0] * x[1] - w[1] * x[0] + b[2],
            ]
        })
        .collect()
}

#[test]
fn infinitesimal_matches_central_differences_surface_and_solid() {
    let s = surface();
    let U = rand_points(s.n_vertices(), 5);
    let fd = central_difference(&s, &U, 1e-6);
    let d = dense(&s.infinitesimal(&U).unwrap());
    let e = fro(&(&d - &fd)) / fro(&d);
    assert!(e <= 1e-8, "surface FD relative error {e}");

    let t = solid();
    let U = rand_points(t.n_vertices(), 6);
    let fd = central_difference(&t, &U, 1e-6);
    let d = dense(&t.infinitesimal(&U).unwrap());
    let e = fro(&(&d - &fd)) / fro(&d);
    assert!(e <= 1e-8, "solid FD relative error {e}");
}

#[test]
fn rates_match_central_differences() {
    let s = surface();
    let U = rand_points(s.n_vertices(), 8);
    let h = 1e-6;
    let X = s.positions().to_vec();
    let op = |p: &[[f64; 3]]| {
        let d = Deformable::from_mesh(&opsurf_mesh_io::TriMesh::new(p.to_vec(), s.cells().to_vec()).unwrap())
            .unwrap();
        (dense(&d.mass()), dense(&d.stiffness()))
    };
    let (Ap, Wp) = op(&add(&X, &U, h));
    let (Am, Wm) = op(&add(&X, &U, -h));
    let Ad = dense(&s.mass_rate(&U).unwrap());
    let Wd = dense(&s.stiffness_rate(&U).unwrap());
    let fdA = Mat::from_fn(Ad.nrows(), Ad.ncols(), |i, j| (Ap[(i, j)] - Am[(i, j)]) / (2.0 * h));
    let fdW = Mat::from_fn(Wd.nrows(), Wd.ncols(), |i, j| (Wp[(i, j)] - Wm[(i, j)]) / (2.0 * h));
    assert!(fro(&(&Ad - &fdA)) / fro(&Ad) <= 1e-8);
    assert!(fro(&(&Wd - &fdW)) / fro(&Wd) <= 1e-8);
}

#[test]
fn edge_form_equals_jacobian_form() {
    let s = surface();
    for seed in 0..3 {
        let U = rand_points(s.n_vertices(), 100 + seed);
        let e = rel(&s.infinitesimal_edge(&U).unwrap(), &s.infinitesimal(&U).unwrap());
        assert!(e <= 1e-12, "edge vs Jacobian {e}");
    }
}

#[test]
fn linear_in_U_and_zero_on_rigid_motions() {
    for (name, X, W, ops) in [
        ("surface", surface().positions().to_vec(), surface().stiffness(), 0),
        ("solid", solid().positions().to_vec(), solid().stiffness(), 1),
    ] {
        let inf = |U: &[[f64; 3]]| {
            if ops == 0 { surface().infinitesimal(U).unwrap() } else { solid().infinitesimal(U).unwrap() }
        };
        let n = X.len();
        let (U, V) = (rand_points(n, 1), rand_points(n, 2));
        let comb: Vec<[f64; 3]> =
            U.iter().zip(&V).map(|(u, v)| [0, 1, 2].map(|d| 2.0 * u[d] - 3.0 * v[d])).collect();
        let lhs = dense(&inf(&comb));
        let rhs = Mat::from_fn(n, n, |i, j| 2.0 * dense(&inf(&U))[(i, j)] - 3.0 * dense(&inf(&V))[(i, j)]);
        assert!(fro(&(&lhs - &rhs)) / fro(&rhs) <= 1e-13, "{name}: linearity");
        let R = rigid(&X, [0.3, -1.2, 0.7], [2.0, -1.0, 0.5]);
        let d = fro(&dense(&inf(&R))) / fro(&dense(&W));
        assert!(d <= 1e-12, "{name}: rigid motion gives {d}");
        // Δ_X = −2W (infinitesimal scaling).
        let dx = dense(&inf(&X));
        let w2 = Mat::from_fn(n, n, |i, j| -2.0 * dense(&W)[(i, j)]);
        assert!(fro(&(&dx - &w2)) / fro(&w2) <= 1e-12, "{name}: Δ_X = −2W");
    }
}

#[test]
fn scaling_rates() {
    let s = surface();
    let X = s.positions().to_vec();
    let A = dense(&s.mass());
    let Ad = dense(&s.mass_rate(&X).unwrap());
    assert!(fro(&(&Ad - &(faer::Scale(2.0) * &A))) / fro(&A) <= 1e-12, "Ȧ(X) = 2A");
    let Wd = dense(&s.stiffness_rate(&X).unwrap());
    assert!(fro(&Wd) / fro(&dense(&s.stiffness())) <= 1e-12, "Ẇ(X) = 0");
    // Solids: A ∝ s³ and W ∝ s, so Ȧ(X) = 3A and Ẇ(X) = W.
    let t = solid();
    let X = t.positions().to_vec();
    let A = dense(&t.mass());
    let W = dense(&t.stiffness());
    assert!(fro(&(&dense(&t.mass_rate(&X).unwrap()) - &(faer::Scale(3.0) * &A))) / fro(&A) <= 1e-12);
    assert!(fro(&(&dense(&t.stiffness_rate(&X).unwrap()) - &W)) / fro(&W) <= 1e-12);
}

#[test]
fn unified_is_W_for_isometries_and_stiffness_matches_fem() {
    let mesh = perturbed_icosphere(1, 0.15, 3);
    let s = Deformable::from_mesh(&mesh).unwrap();
    let W = opsurf_fem_operators::stiffness(&mesh);
    assert!(rel(&s.stiffness(), &W) <= 1e-12);
    let A = opsurf_fem_operators::mass(&mesh, opsurf_fem_operators::MassKind::Galerkin);
    assert!(rel(&s.mass(), &A) <= 1e-12);
    // A rigid motion of X_N: S = W.
    let (c, si) = (0.6f64.cos(), 0.6f64.sin());
    let XN: Vec<[f64; 3]> = s
        .positions()
        .iter()
        .map(|x| [c * x[0] - si * x[1] + 1.0, si * x[0] + c * x[1], x[2] - 2.0])
        .collect();
    assert!(rel(&s.unified(&XN).unwrap(), &W) <= 1e-12);
    // A non-isometric deformation changes S.
    let XN: Vec<[f64; 3]> = s.positions().iter().map(|x| [1.5 * x[0], x[1], x[2]]).collect();
    assert!(rel(&s.unified(&XN).unwrap(), &W) > 1e-2);
}

/// Number of singular values ≤ tol · σ_max of a dense matrix.
fn kernel_dim(M: &Mat<f64>, tol: f64) -> usize {
    let sv = M.singular_values().unwrap();
    let smax = sv.iter().copied().fold(0.0, f64::max);
    // The kernel of an m × 3n map also counts missing rows when m < 3n.
    let missing = M.ncols().saturating_sub(M.nrows());
    missing + sv.iter().filter(|&&s| s <= tol * smax).count()
}

#[test]
fn kernel_is_rigid_on_closed_surfaces_and_solids() {
    let s = surface();
    let L = dense(&s.linear_map());
    assert_eq!(kernel_dim(&L, 1e-9), 6, "closed perturbed icosphere");
    let t = solid();
    let L = dense(&t.linear_map());
    assert_eq!(kernel_dim(&L, 1e-9), 6, "perturbed tet cube");
    // linear_map reproduces Δ_U.
    let U = rand_points(s.n_vertices(), 9);
    let v = s.linear_map().as_ref() * faer::ColRef::from_slice(&flatten(&U));
    let d = s.infinitesimal(&U).unwrap();
    let err: f64 = (0..v.nrows()).map(|r| (v[r] - d.val()[r]).abs()).fold(0.0, f64::max);
    assert!(err <= 1e-12 * d.val().iter().fold(0.0f64, |a, b| a.max(b.abs())));
}

/// The mesh of a curved open patch: a 5 × 5 grid bent on a cylinder and perturbed.
fn curved_patch() -> DeformableSurface {
    let g = grid(4, 4, 1.0, 1.0, true);
    let r = rand_vec(3 * g.n_vertices(), 21);
    let p = g
        .positions()
        .iter()
        .enumerate()
        .map(|(v, x)| {
            [
                x[0] + 0.03 * r[3 * v],
                x[1] + 0.03 * r[3 * v + 1],
                0.6 * x[0] * x[0] + 0.3 * x[1] * x[1] + 0.03 * r[3 * v + 2],
            ]
        })
        .collect();
    Deformable::from_mesh(&g.with_positions(p).unwrap()).unwrap()
}

#[test]
fn open_surfaces_flex_and_the_offset_term_removes_flexes() {
    let s = curved_patch();
    let n = s.n_vertices();
    let L = dense(&s.linear_map());
    let k_open = kernel_dim(&L, 1e-9);
    assert!(k_open > 6, "open patch kernel {k_open}");
    // Stack the offset term (t = 0.1): its map, column by column.
    let t = 0.1;
    let off = s.offset(t).unwrap();
    let rows = s.nnz();
    let mut stacked = Mat::zeros(2 * rows, 3 * n);
    for col in 0..3 * n {
        let mut e = vec![0.0; 3 * n];
        e[col] = 1.0;
        let U = crate::deform::unflatten(&e);
        let d = s.infinitesimal(&U).unwrap();
        let o = s.offset_infinitesimal(&off, t, &U).unwrap();
        for r in 0..rows {
            stacked[(r, col)] = d.val()[r];
            stacked[(rows + r, col)] = o.val()[r];
        }
    }
    assert_eq!(kernel_dim(&stacked, 1e-9), 6, "open patch kernel with offset term (was {k_open})");
}

#[test]
fn offset_term_matches_finite_differences() {
    let s = curved_patch();
    let t = 0.1;
    let off = s.offset(t).unwrap();
    let U = rand_points(s.n_vertices(), 31);
    let h = 1e-6;
    let offset_unified = |sign: f64| {
        let moved = Deformable::from_mesh(
            &opsurf_mesh_io::TriMesh::new(add(s.positions(), &U, sign * h), s.cells().to_vec()).unwrap(),
        )
        .unwrap();
        let nm = moved.normals().unwrap();
        let XN: Vec<[f64; 3]> =
            moved.positions().iter().zip(&nm).map(|(x, n)| [0, 1, 2].map(|d| x[d] + t * n[d])).collect();
        dense(&off.unified(&XN).unwrap())
    };
    let (p, m) = (offset_unified(1.0), offset_unified(-1.0));
    let fd = Mat::from_fn(p.nrows(), p.ncols(), |i, j| (p[(i, j)] - m[(i, j)]) / (2.0 * h));
    let d = dense(&s.offset_infinitesimal(&off, t, &U).unwrap());
    assert!(fro(&(&d - &fd)) / fro(&d) <= 1e-8);
}

#[test]
fn basis_operators_match_projected_fields() {
    let s = surface();
    let n = s.n_vertices();
    let (k, q) = (12, 5);
    let r = rand_vec(n * k, 41);
    let Phi = Mat::from_fn(n, k, |i, j| r[j * n + i]);
    let Psi = Phi.subcols(0, q).to_owned();
    let B = BasisOperators::new(&s, Phi.as_ref(), Psi.as_ref()).unwrap();
    for i in 0..q {
        for c in 0..3 {
            let U: Vec<[f64; 3]> =
                (0..n).map(|v| [0, 1, 2].map(|d| if d == c { Psi[(v, i)] } else { 0.0 })).collect();
            let P = project(&s.infinitesimal(&U).unwrap(), Phi.as_ref()).unwrap();
            let e = fro(&(&P - &B.B(i, c).to_owned())) / fro(&P);
            assert!(e <= 1e-12, "B_{i}{c}: {e}");
        }
    }
    let a = rand_vec(3 * q, 42);
    let alpha = Mat::from_fn(q, 3, |i, c| a[3 * i + c]);
    let U: Vec<[f64; 3]> =
        (0..n).map(|v| [0, 1, 2].map(|c| (0..q).map(|i| Psi[(v, i)] * alpha[(i, c)]).sum())).collect();
    let P = project(&s.infinitesimal(&U).unwrap(), Phi.as_ref()).unwrap();
    let D = B.apply(alpha.as_ref()).unwrap();
    assert!(fro(&(&P - &D)) / fro(&P) <= 1e-12);
}

#[test]
fn bad_inputs_give_errors() {
    let s = surface();
    let n = s.n_vertices();
    assert!(matches!(s.infinitesimal(&vec![[0.0; 3]; n - 1]), Err(Error::LengthMismatch { .. })));
    let mut U = vec![[0.0; 3]; n];
    U[4][1] = f64::NAN;
    assert!(matches!(s.infinitesimal(&U), Err(Error::NonFinite { index: 13, .. })));
    // A collapsed target face.
    let mut X = s.positions().to_vec();
    let f = s.cells()[7];
    X[f[1] as usize] = X[f[0] as usize];
    assert!(matches!(s.unified(&X), Err(Error::NonPositiveArea { .. })));
    let bad = Deformable::new(vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], vec![[0, 1, 2]]);
    assert!(matches!(bad, Err(Error::NonPositiveArea { face: 0, .. })));
    let out = Deformable::new(vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 3]]);
    assert!(matches!(out, Err(Error::BadSize { .. })));
    let Phi = Mat::<f64>::zeros(n + 1, 3);
    assert!(matches!(BasisOperators::new(&s, Phi.as_ref(), Phi.as_ref()), Err(Error::ShapeMismatch { .. })));
}
