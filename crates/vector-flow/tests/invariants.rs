//! Spec part 1 §6.8 invariants: reduced operators against fem-operators' W_V, antisymmetry and
//! orthogonal exponentials of rotated gradients, and exact advection (zero field, level sets,
//! reversibility, the analytic rotation of a sphere, edge sliding, vertex passage, boundaries).

#![allow(clippy::unwrap_used)]

use faer::Mat;
use opsurf_fem_operators::{MassKind, derivation};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::{grid, icosphere, perturbed_icosphere};
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};
use opsurf_vector_flow::{
    AdvectConfig, BoundaryRule, FieldBasis, FieldBasisConfig, FieldKinds, FlowMesh, SurfacePoint, advect,
    expm, gradient_field, smooth_random_coefficients,
};

fn basis(mesh: &TriMesh, k: usize) -> Basis {
    laplacian_basis(mesh, k, MassKind::Lumped, &EigsOptions::default()).unwrap().0
}

/// Deterministic interior points: face t·7 mod nf with a fixed barycentric pattern.
fn scattered_points(mesh: &FlowMesh, n: usize) -> Vec<SurfacePoint> {
    (0..n)
        .map(|i| {
            let face = ((i * 7919) % mesh.n_faces()) as u32;
            let a = 0.1 + 0.8 * ((i * 37) % 101) as f64 / 101.0;
            let b = (1.0 - a) * (0.05 + 0.9 * ((i * 53) % 97) as f64 / 97.0);
            SurfacePoint { face, bary: [a, b, 1.0 - a - b] }
        })
        .collect()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn reduced_operators_match_fem_derivation() {
    let tri = perturbed_icosphere(2, 0.1, 3);
    let mesh = FlowMesh::new(&tri).unwrap();
    let b = basis(&tri, 12);
    let config = FieldBasisConfig { n_eigen: 5, ..FieldBasisConfig::default() };
    let fields = FieldBasis::new(&mesh, b.Phi(), &b.Lambda, 12, &config).unwrap();
    assert_eq!(fields.len(), 10);
    for m in [0, 3, 5, 9] {
        let mut v = vec![0.0; fields.len()];
        v[m] = 1.0;
        let field = fields.field(&mesh, &v).unwrap();
        let W = derivation(&tri, &field).unwrap();
        let WPhi = &W * b.Phi();
        let G = b.Phi().transpose() * &WPhi;
        let diff = (&G - fields.G(m)).norm_max();
        assert!(diff < 1e-10 * G.norm_max(), "field {m}: {diff}");
        // I1: the constant is killed (first column zero).
        assert!(fields.G(m).col(0).norm_max() < 1e-10 * G.norm_max());
    }
}

#[test]
fn rotated_gradients_are_antisymmetric_and_exp_is_orthogonal() {
    let tri = perturbed_icosphere(3, 0.15, 9);
    let mesh = FlowMesh::new(&tri).unwrap();
    assert!(mesh.is_closed());
    let b = basis(&tri, 20);
    let config =
        FieldBasisConfig { n_eigen: 8, kinds: FieldKinds::RotatedGradients, ..FieldBasisConfig::default() };
    let fields = FieldBasis::new(&mesh, b.Phi(), &b.Lambda, 20, &config).unwrap();
    let v = smooth_random_coefficients(&fields, 0.25, 1);
    let X = fields.operator(&v).unwrap();
    let asym = (&X + X.transpose()).norm_max();
    assert!(asym < 1e-12 * X.norm_max(), "antisymmetry {asym}");
    let Q = expm(X.as_ref()).unwrap();
    let QtQ = Q.transpose() * &Q;
    let orth = (&QtQ - Mat::<f64>::identity(20, 20)).norm_max();
    assert!(orth < 1e-10, "orthogonality {orth}");
    // Gradient fields are not antisymmetric: the check above can fail.
    let config = FieldBasisConfig { n_eigen: 8, kinds: FieldKinds::Gradients, ..FieldBasisConfig::default() };
    let grads = FieldBasis::new(&mesh, b.Phi(), &b.Lambda, 20, &config).unwrap();
    let Y = grads.operator(&smooth_random_coefficients(&grads, 0.25, 1)).unwrap();
    assert!((&Y + Y.transpose()).norm_max() > 1e-3 * Y.norm_max());
    // Zero field: exp(0) = I.
    let Z = fields.operator(&vec![0.0; fields.len()]).unwrap();
    assert_eq!(expm(Z.as_ref()).unwrap(), Mat::<f64>::identity(20, 20));
}

#[test]
fn zero_field_leaves_points_unchanged() {
    let tri = perturbed_icosphere(2, 0.1, 1);
    let mesh = FlowMesh::new(&tri).unwrap();
    let mut points = scattered_points(&mesh, 200);
    points.push(mesh.vertex_point(5).unwrap());
    let start = points.clone();
    let field = vec![[0.0; 3]; mesh.n_faces()];
    let info = advect(&mesh, &field, &mut points, 3.0, &AdvectConfig::default()).unwrap();
    assert_eq!(points, start);
    assert_eq!((info.n_sink, info.total_crossings), (0, 0));
}

#[test]
fn rotated_gradient_flow_preserves_the_function() {
    let tri = perturbed_icosphere(3, 0.2, 4);
    let mesh = FlowMesh::new(&tri).unwrap();
    let f: Vec<f64> = tri.positions().iter().map(|p| p[0] * p[0] + 0.7 * p[1] * p[2] + 0.3 * p[2]).collect();
    let zero = vec![0.0; f.len()];
    let field = gradient_field(&mesh, &zero, &f);
    let mut points = scattered_points(&mesh, 300);
    let start = points.clone();
    let info = advect(&mesh, &field, &mut points, 2.0, &AdvectConfig::default()).unwrap();
    assert!(info.total_crossings > 300, "points must travel across faces: {info:?}");
    assert_eq!(info.n_slid, 0, "a divergence-free field never collides on an edge");
    let scale = f.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    for (p, q) in start.iter().zip(&points) {
        let (a, b) = (mesh.interpolate(&f, p), mesh.interpolate(&f, q));
        assert!((a - b).abs() < 1e-11 * scale, "f changed from {a} to {b}");
    }
    // Along the gradient, f increases.
    let grad = gradient_field(&mesh, &f, &zero);
    let mut up = start.clone();
    advect(&mesh, &grad, &mut up, 0.05, &AdvectConfig::default()).unwrap();
    for (p, q) in start.iter().zip(&up) {
        assert!(mesh.interpolate(&f, q) >= mesh.interpolate(&f, p) - 1e-12 * scale);
    }
}

#[test]
fn forward_then_backward_returns() {
    let tri = perturbed_icosphere(3, 0.1, 6);
    let mesh = FlowMesh::new(&tri).unwrap();
    let b = basis(&tri, 16);
    let config =
        FieldBasisConfig { n_eigen: 6, kinds: FieldKinds::RotatedGradients, ..FieldBasisConfig::default() };
    let fields = FieldBasis::new(&mesh, b.Phi(), &b.Lambda, 16, &config).unwrap();
    let field = fields.field(&mesh, &smooth_random_coefficients(&fields, 0.08, 5)).unwrap();
    let start = scattered_points(&mesh, 300);
    let mut points = start.clone();
    let fwd = advect(&mesh, &field, &mut points, 1.5, &AdvectConfig::default()).unwrap();
    assert!(fwd.total_crossings > 300);
    let moved: f64 = start.iter().zip(&points).map(|(p, q)| dist(mesh.position(p), mesh.position(q))).sum();
    assert!(moved / 300.0 > 0.05, "points must move: {moved}");
    advect(&mesh, &field, &mut points, -1.5, &AdvectConfig::default()).unwrap();
    for (p, q) in start.iter().zip(&points) {
        let d = dist(mesh.position(p), mesh.position(q));
        assert!(d < 1e-9, "returned {d} away");
    }
}

/// Mean error of the flow along J∇z on a level-`level` unit icosphere against the exact
/// rotation by −θ about the z axis, for points starting at the vertices.
fn rotation_error(level: u32, theta: f64) -> f64 {
    let tri = icosphere(level);
    let mesh = FlowMesh::new(&tri).unwrap();
    let z: Vec<f64> = tri.positions().iter().map(|p| p[2]).collect();
    let field = gradient_field(&mesh, &vec![0.0; z.len()], &z);
    let mut points: Vec<SurfacePoint> =
        (0..tri.n_vertices() as u32).map(|v| mesh.vertex_point(v).unwrap()).collect();
    let info = advect(&mesh, &field, &mut points, theta, &AdvectConfig::default()).unwrap();
    assert_eq!(info.n_crossing_limit, 0);
    let (c, s) = (theta.cos(), theta.sin());
    let mut sum = 0.0;
    let mut count = 0;
    for (v, p) in points.iter().enumerate() {
        let x0 = tri.positions()[v];
        // Skip the poles' neighbourhood, where the speed vanishes.
        if x0[2].abs() > 0.95 {
            continue;
        }
        let want = [c * x0[0] + s * x0[1], -s * x0[0] + c * x0[1], x0[2]];
        sum += dist(mesh.position(p), want);
        count += 1;
    }
    sum / count as f64
}

#[test]
fn rotation_field_rotates_by_the_analytic_angle() {
    let e: Vec<f64> = [2, 3, 4].iter().map(|&l| rotation_error(l, 1.0)).collect();
    assert!(e[1] < 0.6 * e[0] && e[2] < 0.6 * e[1], "errors must decrease with refinement: {e:?}");
    assert!(e[2] < 0.01, "level 4 error {}", e[2]);
}

/// Two triangles of the unit square split along the diagonal (0,0)–(1,1).
fn square() -> FlowMesh {
    let tri = TriMesh::new(
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
        vec![[0, 1, 2], [0, 2, 3]],
    )
    .unwrap();
    FlowMesh::new(&tri).unwrap()
}

#[test]
fn colliding_fields_slide_along_the_edge() {
    let mesh = square();
    // Face 0 (below the diagonal) pushes up-left, face 1 (above) pushes down-right, both
    // with a component along the diagonal towards (1,1).
    let field = vec![[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]];
    let mut p = [SurfacePoint { face: 0, bary: [0.5, 0.3, 0.2] }];
    let x0 = mesh.position(&p[0]);
    let info = advect(&mesh, &field, &mut p, 0.4, &AdvectConfig::default()).unwrap();
    assert_eq!(info.n_slid, 1);
    let x = mesh.position(&p[0]);
    // Reaches the diagonal at time 0.3 (x − y = 0.3, moving up at unit speed), then slides
    // with the Filippov velocity (½, ½) for the remaining 0.1.
    let hit = [x0[0], x0[0], 0.0];
    let want = [hit[0] + 0.05, hit[1] + 0.05, 0.0];
    assert!(dist(x, want) < 1e-12, "{x:?} vs {want:?}");
    // Long enough, it slides to the corner (1,1), which is a sink: it stops there.
    let mut q = [SurfacePoint { face: 0, bary: [0.5, 0.3, 0.2] }];
    let info = advect(
        &mesh,
        &field,
        &mut q,
        5.0,
        &AdvectConfig { boundary: BoundaryRule::Stop, ..AdvectConfig::default() },
    )
    .unwrap();
    assert!(dist(mesh.position(&q[0]), [1.0, 1.0, 0.0]) < 1e-12);
    assert_eq!(info.n_sink + info.n_boundary, 1);
}

#[test]
fn straight_lines_through_vertices_on_a_plane() {
    // A constant field on a flat grid has straight trajectories, also through vertices.
    let tri = grid(8, 8, 1.0, 1.0, true);
    let mesh = FlowMesh::new(&tri).unwrap();
    let field = vec![[1.0, 1.0, 0.0]; mesh.n_faces()];
    let starts: Vec<u32> = (0..tri.n_vertices() as u32)
        .filter(|&v| tri.positions()[v as usize].iter().take(2).all(|&c| c < 0.5))
        .collect();
    let mut points: Vec<SurfacePoint> = starts.iter().map(|&v| mesh.vertex_point(v).unwrap()).collect();
    let info = advect(&mesh, &field, &mut points, 0.3, &AdvectConfig::default()).unwrap();
    assert!(info.total_crossings > 0);
    for (&v, p) in starts.iter().zip(&points) {
        let x0 = tri.positions()[v as usize];
        let want = [x0[0] + 0.3, x0[1] + 0.3, x0[2]];
        assert!(dist(mesh.position(p), want) < 1e-12, "vertex {v}: {:?} vs {want:?}", mesh.position(p));
    }
    // Interior points too, with a generic direction.
    let field = vec![[0.37, 0.81, 0.0]; mesh.n_faces()];
    let mut p = [SurfacePoint { face: 3, bary: [0.2, 0.3, 0.5] }];
    let x0 = mesh.position(&p[0]);
    advect(&mesh, &field, &mut p, 0.4, &AdvectConfig::default()).unwrap();
    let want = [x0[0] + 0.4 * 0.37, x0[1] + 0.4 * 0.81, 0.0];
    assert!(dist(mesh.position(&p[0]), want) < 1e-12);
}

#[test]
fn boundaries_stop_or_slide_and_crossings_are_bounded() {
    let tri = grid(6, 6, 1.0, 1.0, false);
    let mesh = FlowMesh::new(&tri).unwrap();
    assert!(!mesh.is_closed());
    let field = vec![[1.0, 0.25, 0.0]; mesh.n_faces()];
    let start = scattered_points(&mesh, 40);
    let mut stop = start.clone();
    let info = advect(
        &mesh,
        &field,
        &mut stop,
        5.0,
        &AdvectConfig { boundary: BoundaryRule::Stop, ..AdvectConfig::default() },
    )
    .unwrap();
    assert_eq!(info.n_boundary, 40);
    for p in &stop {
        let x = mesh.position(p);
        assert!((x[0] - 1.0).abs() < 1e-12 || (x[1] - 1.0).abs() < 1e-12, "stopped on the boundary: {x:?}");
    }
    let mut slide = start.clone();
    let info = advect(&mesh, &field, &mut slide, 5.0, &AdvectConfig::default()).unwrap();
    assert_eq!(info.n_slid, 40);
    for p in &slide {
        assert!(dist(mesh.position(p), [1.0, 1.0, 0.0]) < 1e-12, "slid into the corner");
    }
    let mut few = start.clone();
    let info =
        advect(&mesh, &field, &mut few, 5.0, &AdvectConfig { max_crossings: 2, ..AdvectConfig::default() })
            .unwrap();
    assert!(info.n_crossing_limit > 0 && info.max_crossings <= 2);
}

#[test]
fn invalid_inputs_are_errors() {
    let mesh = square();
    let mut p = [SurfacePoint { face: 9, bary: [1.0, 0.0, 0.0] }];
    let field = vec![[0.0; 3]; 2];
    assert!(matches!(
        advect(&mesh, &field, &mut p, 1.0, &AdvectConfig::default()),
        Err(opsurf_vector_flow::Error::FaceOutOfRange { point: 0, face: 9, .. })
    ));
    let mut q = [SurfacePoint { face: 0, bary: [1.0, 0.0, 0.0] }];
    assert!(matches!(
        advect(&mesh, &[[0.0; 3]], &mut q, 1.0, &AdvectConfig::default()),
        Err(opsurf_vector_flow::Error::SizeMismatch { .. })
    ));
    assert!(matches!(
        advect(&mesh, &[[f64::NAN, 0.0, 0.0], [0.0; 3]], &mut q, 1.0, &AdvectConfig::default()),
        Err(opsurf_vector_flow::Error::NonFinite { index: 0, .. })
    ));
    let bad =
        opsurf_vector_flow::SurfaceMap::new(vec![SurfacePoint { face: 0, bary: [0.5, 0.6, -0.1] }], &mesh);
    assert!(matches!(bad, Err(opsurf_vector_flow::Error::InvalidBarycentric { point: 0, .. })));
    let nm = TriMesh::new(
        vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
        vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    )
    .unwrap();
    assert!(matches!(FlowMesh::new(&nm), Err(opsurf_vector_flow::Error::NonManifoldEdge { .. })));
}
