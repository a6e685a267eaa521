//! Precise (barycentric) maps, the general quadratic fit (operator terms, dense vs CG), the
//! orientation term on a mirror-symmetric shape, fast (sub-sampled) and rectangular ZoomOut,
//! farthest-point sampling.
#![allow(clippy::unwrap_used)]

use faer::sparse::SparseColMat;
use faer::{Mat, MatRef};
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::operators::{multiplication_operators, orientation_operators};
use opsurf_fmap::{
    Error, FitConfig, FitSolver, FpsMetric, FunctionalMap, LaplacianMask, Orientation, P2pMethod, PointMap,
    PreciseConfig, PrecisePointMap, RectangularZoomOut, ShapeBasis, ZoomOutConfig, farthest_point_sampling,
    fit, fit_with_meshes, fmap_to_p2p, fmap_to_p2p_precise, p2p_to_fmap, p2p_to_fmap_precise, zoomout,
    zoomout_rectangular, zoomout_sampled,
};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::{grid, icosphere, perturbed_icosphere};
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};

struct Shape {
    basis: Basis,
    A: SparseColMat<usize, f64>,
}

impl Shape {
    fn new(mesh: &TriMesh, k: usize) -> Self {
        let (basis, _) = laplacian_basis(mesh, k, MassKind::Lumped, &EigsOptions::default()).unwrap();
        Self { basis, A: mass(mesh, MassKind::Lumped) }
    }
    fn view(&self) -> ShapeBasis<'_> {
        ShapeBasis::from_basis(&self.basis, self.A.as_ref()).unwrap()
    }
}

fn lcg(state: &mut u64) -> f64 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

/// A rotation about an oblique axis (Rodrigues).
fn rotation(angle: f64) -> [[f64; 3]; 3] {
    let (a, b, c) = (0.3_f64, -0.5_f64, 0.8_f64);
    let norm = (a * a + b * b + c * c).sqrt();
    let (ux, uy, uz) = (a / norm, b / norm, c / norm);
    let (st, ct) = (angle.sin(), angle.cos());
    [
        [ct + ux * ux * (1.0 - ct), ux * uy * (1.0 - ct) - uz * st, ux * uz * (1.0 - ct) + uy * st],
        [uy * ux * (1.0 - ct) + uz * st, ct + uy * uy * (1.0 - ct), uy * uz * (1.0 - ct) - ux * st],
        [uz * ux * (1.0 - ct) - uy * st, uz * uy * (1.0 - ct) + ux * st, ct + uz * uz * (1.0 - ct)],
    ]
}

fn rotate(R: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| R[r][0] * p[0] + R[r][1] * p[1] + R[r][2] * p[2])
}

/// A copy of `mesh` with vertices shuffled, rotated and translated. Returns the copy and the
/// ground truth `T_21` (copy vertex y ↦ original vertex).
fn permuted_rigid_copy(mesh: &TriMesh, seed: u64) -> (TriMesh, Vec<u32>) {
    let n = mesh.n_vertices();
    let mut s = seed;
    let mut perm: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        let j = (lcg(&mut s) * (i + 1) as f64) as usize;
        perm.swap(i, j);
    }
    let mut inv = vec![0u32; n];
    for (y, &x) in perm.iter().enumerate() {
        inv[x as usize] = y as u32;
    }
    let R = rotation(1.1);
    let positions = perm
        .iter()
        .map(|&x| {
            let q = rotate(&R, mesh.positions()[x as usize]);
            [q[0] + 2.0, q[1] - 1.0, q[2] + 0.5]
        })
        .collect();
    let faces = mesh.faces().iter().map(|f| f.map(|v| inv[v as usize])).collect();
    (TriMesh::new(positions, faces).unwrap(), perm)
}

fn max_abs(M: MatRef<'_, f64>) -> f64 {
    let mut m = 0.0_f64;
    for j in 0..M.ncols() {
        for i in 0..M.nrows() {
            m = m.max(M[(i, j)].abs());
        }
    }
    m
}

fn norm(p: [f64; 3]) -> f64 {
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
}

fn angle(p: [f64; 3], q: [f64; 3]) -> f64 {
    let c = (p[0] * q[0] + p[1] * q[1] + p[2] * q[2]) / (norm(p) * norm(q));
    c.clamp(-1.0, 1.0).acos()
}

// ---------------------------------------------------------------------------------------------
// Precise maps

#[test]
fn precise_map_of_the_identity_hits_the_vertices_exactly() {
    let mesh = perturbed_icosphere(2, 0.2, 4);
    let s = Shape::new(&mesh, 20);
    let b = s.view();
    let C = FunctionalMap::identity(20).unwrap();
    for method in [P2pMethod::Standard, P2pMethod::Adjoint] {
        let (T, info) =
            fmap_to_p2p_precise(&C, &b, &b, &mesh, &PreciseConfig { method, n_candidates: 8 }).unwrap();
        assert_eq!(T.to_point_map().unwrap(), PointMap::identity(mesh.n_vertices()).unwrap());
        assert!(info.sq_dist.iter().all(|&d| d < 1e-24), "{method:?}: residual {:e}", info.sq_dist[0]);
        for (y, (t, w)) in T.triangles().iter().zip(T.weights()).enumerate() {
            let own: f64 = (0..3).filter(|&i| t[i] as usize == y).map(|i| w[i]).sum();
            assert!(own > 1.0 - 1e-9, "vertex {y}: weight on itself {own}");
        }
    }
    // The precise conversion of a vertex map equals the vertex conversion.
    let (copy, gt) = permuted_rigid_copy(&mesh, 3);
    let s2 = Shape::new(&copy, 20);
    let T = PointMap::new(gt, mesh.n_vertices()).unwrap();
    let C1 = p2p_to_fmap(&T, &b, &s2.view(), 12, 15).unwrap();
    let C2 = p2p_to_fmap_precise(&PrecisePointMap::from_point_map(&T), &b, &s2.view(), 12, 15).unwrap();
    assert!(max_abs((C1.C_12() - C2.C_12()).as_ref()) < 1e-13);
}

/// Barycentric coordinates of the radial projection of `q` onto the star-shaped `mesh`.
fn radial_projection(mesh: &TriMesh, q: [f64; 3]) -> ([u32; 3], [f64; 3]) {
    let p = mesh.positions();
    for f in mesh.faces() {
        let [a, b, c] = f.map(|v| p[v as usize]);
        // Solve [a b c] λ = q by Cramer's rule; inside the cone iff λ ≥ 0.
        let det = |u: [f64; 3], v: [f64; 3], w: [f64; 3]| {
            u[0] * (v[1] * w[2] - v[2] * w[1]) - v[0] * (u[1] * w[2] - u[2] * w[1])
                + w[0] * (u[1] * v[2] - u[2] * v[1])
        };
        let d = det(a, b, c);
        let l = [det(q, b, c) / d, det(a, q, c) / d, det(a, b, q) / d];
        if l.iter().all(|&x| x >= -1e-12) {
            let s: f64 = l.iter().sum();
            return (*f, l.map(|x| x.max(0.0) / s));
        }
    }
    panic!("no face found");
}

#[test]
fn precise_map_refines_the_vertex_map_on_a_rotated_sphere() {
    // Shape 1: the unit icosphere; shape 2: the same tessellation rotated (vertices R x), and
    // the map is the identity of the sphere, so the true images R x_y fall inside triangles of
    // shape 1. The ground-truth precise map gives C_12;
    // converting it back, the precise map is closer to the truth than the vertex map.
    let mesh1 = icosphere(3);
    let R = rotation(0.37);
    let mesh2 = mesh1.with_positions(mesh1.positions().iter().map(|&p| rotate(&R, p)).collect()).unwrap();
    let k = 16; // eigenspaces of degree 0..3 of the sphere, complete
    let (s1, s2) = (Shape::new(&mesh1, 25), Shape::new(&mesh2, 25));
    let (b1, b2) = (s1.view(), s2.view());
    // The true image of vertex y is the same point of the sphere, R x_y, inside a triangle of
    // shape 1.
    let truth: Vec<[f64; 3]> = mesh2.positions().to_vec();
    let (tris, weights): (Vec<_>, Vec<_>) = truth.iter().map(|&q| radial_projection(&mesh1, q)).unzip();
    let T_gt = PrecisePointMap::new(tris, weights, mesh1.n_vertices()).unwrap();
    let C = p2p_to_fmap_precise(&T_gt, &b1, &b2, k, k).unwrap();
    let vertex_map = fmap_to_p2p(&C, &b1, &b2, P2pMethod::Standard).unwrap();
    let (precise, info) = fmap_to_p2p_precise(&C, &b1, &b2, &mesh1, &PreciseConfig::default()).unwrap();
    assert!(info.sq_dist.iter().zip(&info.vertex_sq_dist).all(|(p, v)| p <= v));
    let p1 = mesh1.positions();
    let vertex_err: f64 =
        vertex_map.T_21().iter().zip(&truth).map(|(&x, &t)| angle(p1[x as usize], t)).sum::<f64>()
            / truth.len() as f64;
    let points = precise.positions(&mesh1).unwrap();
    let precise_err: f64 =
        points.iter().zip(&truth).map(|(&x, &t)| angle(x, t)).sum::<f64>() / truth.len() as f64;
    eprintln!(
        "rotated sphere: mean angular error vertex map {vertex_err:.4}, precise map {precise_err:.4}, {} of {} off-vertex",
        info.n_off_vertex,
        truth.len()
    );
    assert!(precise_err < 0.7 * vertex_err, "precise {precise_err} vs vertex {vertex_err}");
    assert!(info.n_off_vertex > truth.len() / 2);
}

#[test]
fn precise_map_errors() {
    assert!(matches!(
        PrecisePointMap::new(vec![[0, 1, 2]], vec![[0.5, 0.5, 0.5]], 3),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        PrecisePointMap::new(vec![[0, 1, 3]], vec![[1.0, 0.0, 0.0]], 3),
        Err(Error::VertexOutOfRange { .. })
    ));
    assert!(matches!(
        PrecisePointMap::new(vec![[0, 1, 2]], vec![], 3),
        Err(Error::CorrespondenceLength { .. })
    ));
    let mesh = icosphere(1);
    let s = Shape::new(&mesh, 6);
    let other = icosphere(2);
    let C = FunctionalMap::identity(6).unwrap();
    assert!(matches!(
        fmap_to_p2p_precise(&C, &s.view(), &s.view(), &other, &PreciseConfig::default()),
        Err(Error::ShapeMismatch { .. })
    ));
    let zero = PreciseConfig { n_candidates: 0, ..PreciseConfig::default() };
    assert!(matches!(
        fmap_to_p2p_precise(&C, &s.view(), &s.view(), &mesh, &zero),
        Err(Error::InvalidParameter { .. })
    ));
}

// ---------------------------------------------------------------------------------------------
// Operators and the general quadratic fit

#[test]
fn operator_invariants() {
    let mesh = perturbed_icosphere(2, 0.3, 8);
    let s = Shape::new(&mesh, 15);
    let b = s.view();
    let n = mesh.n_vertices();
    let mut st = 5;
    let F = Mat::from_fn(n, 3, |i, j| if j == 0 { 1.0 } else { lcg(&mut st) + mesh.positions()[i][j - 1] });
    // Multiplication by 1 is the identity (Φᵀ A Φ = I); multiplication operators are symmetric.
    let D = multiplication_operators(&b, 15, F.as_ref()).unwrap();
    assert!(max_abs((&D[0] - Mat::<f64>::identity(15, 15)).as_ref()) < 1e-10);
    assert!(max_abs((&D[1] - D[1].transpose()).as_ref()) < 1e-12 * max_abs(D[1].as_ref()));
    // Orientation operators are antisymmetric on a closed mesh, and zero for a constant.
    let O = orientation_operators(&mesh, &b, 15, F.as_ref()).unwrap();
    assert!(max_abs(O[0].as_ref()) < 1e-12);
    for Op in &O[1..] {
        let scale = max_abs(Op.as_ref());
        assert!(scale > 0.0);
        assert!(max_abs((Op + Op.transpose()).as_ref()) < 1e-10 * scale);
    }
}

/// `Φᵀ W_{N × ∇f} Φ` through the assembled sparse `W_V` of fem-operators.
fn orientation_operator_sparse(mesh: &TriMesh, Phi: MatRef<'_, f64>, f: &[f64]) -> Mat<f64> {
    let grads = opsurf_fem_operators::hat_gradients(mesh);
    let normals = opsurf_fem_operators::face_normals(mesh);
    let field: Vec<[f64; 3]> = mesh
        .faces()
        .iter()
        .zip(&grads)
        .zip(&normals)
        .map(|((t, g), n)| {
            let mut gf = [0.0; 3];
            for c in 0..3 {
                for d in 0..3 {
                    gf[d] += f[t[c] as usize] * g[c][d];
                }
            }
            [n[1] * gf[2] - n[2] * gf[1], n[2] * gf[0] - n[0] * gf[2], n[0] * gf[1] - n[1] * gf[0]]
        })
        .collect();
    let W = opsurf_fem_operators::derivation(mesh, &field).unwrap();
    let WPhi = W.as_ref() * Phi;
    Phi.transpose() * WPhi
}

#[test]
fn orientation_operators_match_the_assembled_derivation_operator() {
    // A closed mesh and one with boundary (where O_f is not antisymmetric).
    for (mesh, k) in [(perturbed_icosphere(2, 0.3, 12), 14), (grid(9, 7, 1.3, 0.8, false), 12)] {
        let s = Shape::new(&mesh, k);
        let b = s.view();
        let n = mesh.n_vertices();
        let mut st = 17;
        let F = Mat::from_fn(n, 4, |i, j| lcg(&mut st) + 0.3 * j as f64 * mesh.positions()[i][j % 3]);
        let O = orientation_operators(&mesh, &b, k, F.as_ref()).unwrap();
        for (p, Op) in O.iter().enumerate() {
            let f: Vec<f64> = (0..n).map(|i| F[(i, p)]).collect();
            let reference = orientation_operator_sparse(&mesh, b.Phi().subcols(0, k), &f);
            let scale = max_abs(reference.as_ref());
            assert!(scale > 0.0);
            let diff = max_abs((Op - &reference).as_ref());
            assert!(diff < 1e-12 * scale, "descriptor {p}: {diff:e} (scale {scale:e})");
        }
    }
}

fn random_problem(seed: u64) -> (TriMesh, TriMesh, Shape, Shape, Mat<f64>, Mat<f64>) {
    let mesh1 = perturbed_icosphere(2, 0.3, seed);
    let (mesh2, _) = permuted_rigid_copy(&perturbed_icosphere(2, 0.3, seed + 1), seed + 2);
    let (s1, s2) = (Shape::new(&mesh1, 14), Shape::new(&mesh2, 14));
    let p = 6;
    let mut st = seed;
    let F1 = Mat::from_fn(mesh1.n_vertices(), p, |_, _| lcg(&mut st) + 0.5);
    let F2 = Mat::from_fn(mesh2.n_vertices(), p, |_, _| lcg(&mut st) + 0.5);
    (mesh1, mesh2, s1, s2, F1, F2)
}

#[test]
fn closed_form_dense_and_cg_agree_on_descriptor_and_laplacian_terms() {
    let (_, _, s1, s2, F1, F2) = random_problem(21);
    let (b1, b2) = (s1.view(), s2.view());
    for mask in [LaplacianMask::SquaredDifference, LaplacianMask::Resolvent { gamma: 0.5 }] {
        let base = FitConfig {
            k1: 11,
            k2: 9,
            laplacian_weight: 0.5,
            ridge: 1e-6,
            laplacian_mask: mask,
            ..FitConfig::default()
        };
        let solve = |solver| fit(&b1, &b2, F1.as_ref(), F2.as_ref(), &FitConfig { solver, ..base }).unwrap();
        let (C_cf, info_cf) = solve(FitSolver::ClosedForm);
        let (C_d, info_d) = solve(FitSolver::Dense);
        let (C_cg, info_cg) = solve(FitSolver::Cg);
        assert_eq!(
            (info_cf.solver, info_d.solver, info_cg.solver),
            (FitSolver::ClosedForm, FitSolver::Dense, FitSolver::Cg)
        );
        let scale = max_abs(C_cf.C_12());
        assert!(
            max_abs((C_d.C_12() - C_cf.C_12()).as_ref()) < 1e-9 * scale,
            "{mask:?}: dense vs closed form"
        );
        assert!(max_abs((C_cg.C_12() - C_cf.C_12()).as_ref()) < 1e-8 * scale, "{mask:?}: CG vs closed form");
        assert!(info_cg.converged);
        assert!(
            (info_d.descriptor_energy - info_cf.descriptor_energy).abs()
                <= 1e-9 * info_cf.descriptor_energy.max(1e-300)
        );
    }
}

#[test]
fn dense_and_cg_agree_with_operator_terms_and_minimise_the_energy() {
    let (mesh1, mesh2, s1, s2, F1, F2) = random_problem(31);
    let (b1, b2) = (s1.view(), s2.view());
    let base = FitConfig {
        k1: 12,
        k2: 10,
        descriptor_commutativity_weight: 1.0,
        orientation_weight: 0.3,
        laplacian_mask: LaplacianMask::Resolvent { gamma: 0.5 },
        cg_tolerance: 1e-12,
        ..FitConfig::default()
    };
    let solve = |solver| {
        fit_with_meshes(&b1, &b2, &mesh1, &mesh2, F1.as_ref(), F2.as_ref(), &FitConfig { solver, ..base })
            .unwrap()
    };
    let (C_d, info_d) = solve(FitSolver::Dense);
    let (C_cg, info_cg) = solve(FitSolver::Cg);
    let (_, info_auto) = solve(FitSolver::Auto);
    assert_eq!(info_auto.solver, FitSolver::Dense);
    let scale = max_abs(C_d.C_12());
    let diff = max_abs((C_cg.C_12() - C_d.C_12()).as_ref());
    assert!(diff < 1e-8 * scale, "CG vs dense {diff:e} (scale {scale:e})");
    assert!(info_cg.converged && !info_cg.cg_iterations.is_empty());
    // CG decreases the energy at every iteration, down to the dense minimum.
    let total = |i: &opsurf_fmap::FitInfo| {
        i.descriptor_energy
            + i.laplacian_energy
            + i.ridge_energy
            + i.descriptor_commutativity_energy
            + i.orientation_energy
    };
    let e_star = total(&info_d);
    for w in info_cg.cg_iterations.windows(2) {
        assert!(w[1].energy <= w[0].energy + 1e-12 * e_star.abs());
    }
    let last = info_cg.cg_iterations.last().unwrap().energy;
    assert!((last - e_star).abs() < 1e-8 * e_star, "CG energy {last} vs dense {e_star}");
    assert!(info_d.descriptor_commutativity_energy > 0.0 && info_d.orientation_energy > 0.0);
    // The relative orientation weight makes the orientation term equal to the others at C = I
    // (w_o = 1 here would; 0.3 gives 0.3 of them); the absolute one is used as given.
    assert!(info_d.orientation_weight_used > 0.0);
    let absolute = FitConfig { orientation_relative: false, solver: FitSolver::Dense, ..base };
    let (_, info_abs) =
        fit_with_meshes(&b1, &b2, &mesh1, &mesh2, F1.as_ref(), F2.as_ref(), &absolute).unwrap();
    assert_eq!(info_abs.orientation_weight_used, 0.3);
    // The first column stays fixed.
    assert!(C_d.C_12()[(1, 0)] == 0.0 && C_d.C_12()[(0, 0)] != 0.0);
}

#[test]
fn fit_option_errors() {
    let (mesh1, mesh2, s1, s2, F1, F2) = random_problem(41);
    let (b1, b2) = (s1.view(), s2.view());
    let orient = FitConfig { k1: 8, k2: 8, orientation_weight: 1.0, ..FitConfig::default() };
    assert!(matches!(
        fit(&b1, &b2, F1.as_ref(), F2.as_ref(), &orient),
        Err(Error::InvalidParameter { name: "orientation_weight", .. })
    ));
    let cf = FitConfig { descriptor_commutativity_weight: 1.0, solver: FitSolver::ClosedForm, ..orient };
    assert!(matches!(
        fit_with_meshes(&b1, &b2, &mesh1, &mesh2, F1.as_ref(), F2.as_ref(), &cf),
        Err(Error::InvalidParameter { name: "solver", .. })
    ));
    let gamma = FitConfig { laplacian_mask: LaplacianMask::Resolvent { gamma: 0.0 }, ..orient };
    assert!(matches!(
        fit_with_meshes(&b1, &b2, &mesh1, &mesh2, F1.as_ref(), F2.as_ref(), &gamma),
        Err(Error::InvalidParameter { name: "resolvent gamma", .. })
    ));
    let small = icosphere(1);
    assert!(matches!(
        fit_with_meshes(&b1, &b2, &small, &mesh2, F1.as_ref(), F2.as_ref(), &orient),
        Err(Error::ShapeMismatch { .. })
    ));
}

/// A sphere deformed so that its only symmetry is the mirror x ↦ −x.
fn mirror_symmetric_shape() -> (TriMesh, Vec<u32>) {
    let base = icosphere(3);
    let p: Vec<[f64; 3]> = base
        .positions()
        .iter()
        .map(|&[x, y, z]| [1.2 * x, 0.8 * y + 0.3 * z * z, 0.6 * z + 0.25 * y * y + 0.1 * y])
        .collect();
    let mesh = base.with_positions(p.clone()).unwrap();
    let q = base.positions();
    let sym = (0..q.len())
        .map(|v| {
            let m = [-q[v][0], q[v][1], q[v][2]];
            (0..q.len())
                .min_by(|&a, &b| {
                    let da = (q[a][0] - m[0]).powi(2) + (q[a][1] - m[1]).powi(2) + (q[a][2] - m[2]).powi(2);
                    let db = (q[b][0] - m[0]).powi(2) + (q[b][1] - m[1]).powi(2) + (q[b][2] - m[2]).powi(2);
                    da.total_cmp(&db)
                })
                .unwrap() as u32
        })
        .collect();
    (mesh, sym)
}

#[test]
fn orientation_term_selects_the_direct_map_on_a_mirror_symmetric_shape() {
    let (mesh1, sym) = mirror_symmetric_shape();
    let (mesh2, gt) = permuted_rigid_copy(&mesh1, 17);
    let k = 20;
    let (s1, s2) = (Shape::new(&mesh1, k + 10), Shape::new(&mesh2, k + 10));
    let (b1, b2) = (s1.view(), s2.view());
    let hks = |s: &Shape| {
        opsurf_spectral::descriptors::hks_auto(&s.basis.Lambda, s.basis.Phi.as_ref(), 16).unwrap()
    };
    let (F1, F2) = (hks(&s1), hks(&s2));
    let p1 = mesh1.positions();
    // Flip rate: vertices (away from the symmetry plane) mapped closer to the mirror image of
    // their true image than to the true image.
    let flip_rate = |T: &PointMap| {
        let mut flips = 0;
        let mut counted = 0;
        for (y, &x) in T.T_21().iter().enumerate() {
            let (t, m) = (gt[y] as usize, sym[gt[y] as usize] as usize);
            if p1[t][0].abs() < 0.2 {
                continue;
            }
            counted += 1;
            let d = |a: usize| norm([0, 1, 2].map(|c| p1[x as usize][c] - p1[a][c]));
            if d(m) < d(t) {
                flips += 1;
            }
        }
        flips as f64 / counted as f64
    };
    let mut rates = Vec::new();
    for (w_o, orientation) in
        [(0.0, Orientation::Preserving), (1.0, Orientation::Preserving), (1.0, Orientation::Reversing)]
    {
        let config = FitConfig { k1: k, k2: k, orientation_weight: w_o, orientation, ..FitConfig::default() };
        let (C, _) = fit_with_meshes(&b1, &b2, &mesh1, &mesh2, F1.as_ref(), F2.as_ref(), &config).unwrap();
        let T = fmap_to_p2p(&C, &b1, &b2, P2pMethod::Standard).unwrap();
        rates.push(flip_rate(&T));
    }
    eprintln!(
        "mirror-symmetric shape, flip rate: orientation off {:.3}, preserving {:.3}, reversing {:.3}",
        rates[0], rates[1], rates[2]
    );
    assert!(rates[1] < 0.1, "orientation-preserving term: flip rate {}", rates[1]);
    assert!(rates[2] > 0.9, "orientation-reversing term: flip rate {}", rates[2]);
}

// ---------------------------------------------------------------------------------------------
// ZoomOut variants and sampling

#[test]
fn sampled_and_rectangular_zoomout_keep_the_ground_truth() {
    let mesh = perturbed_icosphere(3, 0.3, 11);
    let (copy, gt) = permuted_rigid_copy(&mesh, 99);
    let k_max = 30;
    let (s1, s2) = (Shape::new(&mesh, k_max + 6), Shape::new(&copy, k_max + 6));
    let (b1, b2) = (s1.view(), s2.view());
    let T_gt = PointMap::new(gt.clone(), mesh.n_vertices()).unwrap();
    // Fast ZoomOut with corresponding samples (samples1 = T_gt(samples2)): an exact fixed point.
    let samples2 = farthest_point_sampling(&copy, 120, FpsMetric::EdgeGraph, 0).unwrap();
    let samples1: Vec<u32> = samples2.iter().map(|&y| gt[y as usize]).collect();
    let C0 = p2p_to_fmap(&T_gt, &b1, &b2, 8, 8).unwrap();
    let config = ZoomOutConfig { k_max, step: 2, ..ZoomOutConfig::default() };
    let (C, T, info) = zoomout_sampled(&C0, &b1, &b2, &samples1, &samples2, &config).unwrap();
    assert_eq!(T, T_gt, "{} vertices differ", T.count_differences(&T_gt));
    assert_eq!((C.k2(), C.k1()), (k_max, k_max));
    assert!(info.iterations.iter().skip(1).all(|it| it.changed_vertices == 0));
    // With independent Euclidean FPS samples on each shape the fast ZoomOut is approximate.
    let samples1 = farthest_point_sampling(&mesh, 150, FpsMetric::Euclidean, 0).unwrap();
    let (_, T, _) = zoomout_sampled(&C0, &b1, &b2, &samples1, &samples2, &config).unwrap();
    let wrong = T.count_differences(&T_gt);
    eprintln!(
        "fast ZoomOut with independent samples: {wrong} of {} vertices differ from the truth",
        mesh.n_vertices()
    );
    assert!(wrong < mesh.n_vertices() / 10);
    // Rectangular ZoomOut: k1 8 → 30 by 2, k2 10 → 36 by 3, from the rectangular ground truth.
    let C0 = p2p_to_fmap(&T_gt, &b1, &b2, 8, 10).unwrap();
    let config = ZoomOutConfig { k_max, step: 2, ..ZoomOutConfig::default() };
    let rows = RectangularZoomOut { k2_max: 36, step2: 3 };
    let (C, T, info) = zoomout_rectangular(&C0, &b1, &b2, &config, &rows).unwrap();
    assert_eq!(T, T_gt);
    assert_eq!((C.k2(), C.k1()), (36, 30));
    let C_gt = p2p_to_fmap(&T_gt, &b1, &b2, 30, 36).unwrap();
    assert!(max_abs((C.C_12() - C_gt.C_12()).as_ref()) < 1e-12);
    assert_eq!(info.iterations.len(), 11); // (30 − 8) / 2 steps; k2 reaches 36 after 9
    // Too few samples for the final size.
    assert!(matches!(
        zoomout_sampled(&C0, &b1, &b2, &samples1, &samples2[..20], &config),
        Err(Error::TooFewSamples { samples: 20, k2: 30 })
    ));
    // The square schedule also accepts a rectangular start (both sizes grow to k_max).
    let (C, T, _) = zoomout(&C0, &b1, &b2, &config).unwrap();
    assert_eq!((C.k2(), C.k1()), (k_max, k_max));
    assert_eq!(T, T_gt);
}

#[test]
fn farthest_point_sampling_spreads_samples() {
    // On a 10 × 10 unit grid the first samples are the corners, then the centre.
    let g = grid(10, 10, 1.0, 1.0, false);
    let s = farthest_point_sampling(&g, 5, FpsMetric::Euclidean, 0).unwrap();
    assert_eq!(s[..4], [0, 120, 10, 110]);
    assert_eq!(s[4], 60);
    let e = farthest_point_sampling(&g, 200, FpsMetric::EdgeGraph, 5).unwrap();
    assert_eq!(e.len(), 121);
    assert_eq!(e[0], 5);
    let mut sorted = e.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted.len(), 121, "every vertex exactly once");
    // Deterministic.
    assert_eq!(e, farthest_point_sampling(&g, 200, FpsMetric::EdgeGraph, 5).unwrap());
    assert!(matches!(
        farthest_point_sampling(&g, 3, FpsMetric::Euclidean, 500),
        Err(Error::SampleOutOfRange { .. })
    ));
    assert!(matches!(farthest_point_sampling(&g, 0, FpsMetric::Euclidean, 0), Err(Error::Empty { .. })));
}
