//! Spec part 2 §9 item 8 (offset surfaces, extrinsic operators) and the shape space of §2.5.
#![allow(clippy::unwrap_used)]

mod common;

use common::{deform, max_diff, rigid};
use faer::Mat;
use opsurf_fmap::PointMap;
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::{grid, icosphere, perturbed_icosphere};
use opsurf_shape_diff::offset::{extrinsic, offset_collection, offset_mesh};
use opsurf_shape_diff::shape_space::{features, mds, pca, synthesize};
use opsurf_shape_diff::{
    Error, OffsetRule, SdKind, SurfaceOperators, Topology, full_basis, identity_expectation,
};

/// §9.8: offsetting a sphere of radius r by t scales areas by (1 + t/r)² (within 1e-3).
#[test]
fn sphere_offset_area_ratio() {
    let r = 2.0;
    let sphere = deform(&icosphere(3), |p| p.map(|c| r * c));
    let t = 0.05;
    let off = offset_mesh(&sphere, t).unwrap();
    let top = Topology::from_mesh(&sphere);
    let (a0, a1) = (top.areas(sphere.positions()).unwrap(), top.areas(off.mesh.positions()).unwrap());
    let mean: f64 = a0.iter().zip(&a1).map(|(a, b)| b / a).sum::<f64>() / a0.len() as f64;
    let expect = (1.0 + t / r).powi(2);
    assert!((mean - expect).abs() <= 1e-3, "mean ratio {mean} vs {expect}");
    assert!(off.min_normal_cosine > 0.99);
    // The rule: t = τ · mean edge length.
    let rule = OffsetRule { tau: 0.25, max_halvings: 0 };
    let (v, info) = offset_collection(&[&sphere], &rule).unwrap();
    assert_eq!(info.halvings, 0);
    assert!((v[0].t - info.t_initial).abs() == 0.0 && info.t > 0.0);
    assert!(matches!(offset_mesh(&sphere, f64::NAN), Err(Error::BadOffset { name: "t", .. })));
    assert!(matches!(
        offset_collection(&[&sphere], &OffsetRule { tau: -1.0, max_halvings: 2 }),
        Err(Error::BadOffset { name: "tau", .. })
    ));
}

/// A 6×6 unit grid folded isometrically about the line x = 1/2 by the angle θ.
fn folded(theta: f64) -> (TriMesh, TriMesh) {
    let flat = grid(6, 6, 1.0, 1.0, true);
    let fold = deform(&flat, |p| {
        if p[0] > 0.5 {
            let d = p[0] - 0.5;
            [0.5 + d * theta.cos(), p[1], d * theta.sin()]
        } else {
            p
        }
    });
    (flat, fold)
}

/// §9.8: an exact isometric fold is invisible to intrinsic V and D_C, visible to V^E.
#[test]
fn isometric_fold_is_seen_only_extrinsically() {
    let (flat, fold) = folded(0.6);
    let n = flat.n_vertices();
    let id = PointMap::identity(n).unwrap();
    let (oF, oG) = (SurfaceOperators::from_mesh(&flat).unwrap(), SurfaceOperators::from_mesh(&fold).unwrap());
    for kind in [SdKind::Area, SdKind::ConformalRustamov] {
        let D = full_basis(kind, &oF, &oG, &id).unwrap().to_dense().unwrap();
        let e = identity_expectation(kind, &oF).unwrap();
        let err = max_diff(D.as_ref(), e.as_ref());
        assert!(err <= 1e-12, "intrinsic {kind:?} {err:e}");
    }
    let rule = OffsetRule { tau: 0.1, max_halvings: 0 };
    let (offs, info) = offset_collection(&[&flat, &fold], &rule).unwrap();
    assert!((info.t - rule.distance(&flat).unwrap()).abs() <= 1e-15);
    let VE = extrinsic(SdKind::Area, &offs[0], &offs[1], &id).unwrap().to_dense().unwrap();
    let dev = max_diff(VE.as_ref(), Mat::<f64>::identity(n, n).as_ref());
    assert!(dev > 1e-3, "V^E − I = {dev:e}");
    let RE = extrinsic(SdKind::ConformalL2, &offs[0], &offs[1], &id).unwrap().to_dense().unwrap();
    let RE0 = extrinsic(SdKind::ConformalL2, &offs[0], &offs[0], &id).unwrap().to_dense().unwrap();
    assert!(max_diff(RE.as_ref(), RE0.as_ref()) > 1e-3);
    // Different t between source and target is refused.
    let other = offset_mesh(&fold, 2.0 * info.t).unwrap();
    assert!(matches!(extrinsic(SdKind::Area, &offs[0], &other, &id), Err(Error::BadOffset { .. })));
}

/// A sharp fold (θ = 2.6) inverts the concave-side offset for large τ; the rule halves t.
#[test]
fn offset_rule_halves_t_against_inverted_faces() {
    let (_, fold) = folded(2.6);
    let too_big = OffsetRule { tau: 4.0, max_halvings: 0 };
    assert!(matches!(offset_collection(&[&fold], &too_big), Err(Error::InvertedOffsetFace { .. })));
    let rule = OffsetRule { tau: 4.0, max_halvings: 8 };
    let (offs, info) = offset_collection(&[&fold], &rule).unwrap();
    assert!(info.halvings >= 1, "{info:?}");
    assert!((info.t - info.t_initial / 2f64.powi(info.halvings as i32)).abs() < 1e-15);
    assert!(offs[0].min_normal_cosine > 0.0);
}

/// §2.5: isometric copies get identical coordinates; a one-parameter family (scalings) is one
/// principal direction with coordinates monotone in s²; MDS agrees with PCA up to signs.
#[test]
fn shape_space_of_scalings_and_isometric_copies() {
    let base = perturbed_icosphere(1, 0.1, 8);
    let id = PointMap::identity(base.n_vertices()).unwrap();
    let oM = SurfaceOperators::from_mesh(&base).unwrap();
    let scales = [0.8, 0.9, 1.1, 1.25, 1.4];
    let mut shapes: Vec<TriMesh> = scales.iter().map(|&s| deform(&base, |p| p.map(|c| s * c))).collect();
    shapes.push(deform(&shapes[3], rigid)); // isometric copy of shape 3
    // Reduced (source-truncated) operators in a small basis: the first 6 coordinate-like
    // functions of the vertex basis are enough to test the algebra; use dense full operators
    // projected on a random orthonormal-ish basis via project_general.
    let k = 8;
    let Psi = Mat::from_fn(base.n_vertices(), k, |i, j| common::rand01(j as u64 + 1, i as u64) - 0.5);
    let mut area = Vec::new();
    let mut conf = Vec::new();
    for s in &shapes {
        let oN = SurfaceOperators::from_mesh(s).unwrap();
        area.push(full_basis(SdKind::Area, &oM, &oN, &id).unwrap().project_general(Psi.as_ref()).unwrap());
        conf.push(
            full_basis(SdKind::ConformalRustamov, &oM, &oN, &id)
                .unwrap()
                .project_general(Psi.as_ref())
                .unwrap(),
        );
    }
    let id_area = full_basis(SdKind::Area, &oM, &oM, &id).unwrap().project_general(Psi.as_ref()).unwrap();
    let id_conf =
        full_basis(SdKind::ConformalRustamov, &oM, &oM, &id).unwrap().project_general(Psi.as_ref()).unwrap();
    let (F, scales_used) = features(&[area, conf], &[id_area, id_conf]).unwrap();
    assert_eq!(F.shape(), (6, 2 * k * k));
    // The conformal block is zero up to rounding for scalings: left unscaled, not amplified.
    assert_eq!(scales_used[1], 1.0, "conformal block is zero up to rounding for scalings");
    let p = pca(F.as_ref(), 2).unwrap();
    assert!(p.explained_ratio[0] > 1.0 - 1e-9, "{:?}", p.explained_ratio);
    // Coordinates are an affine function of s²: check monotonicity and the isometric copy.
    let c: Vec<f64> = (0..6).map(|i| p.coords[(i, 0)]).collect();
    let sign = (c[4] - c[0]).signum();
    for i in 1..5 {
        assert!(sign * (c[i] - c[i - 1]) > 0.0, "{c:?}");
    }
    assert!((c[5] - c[3]).abs() <= 1e-10 * c[3].abs().max(1.0), "isometric copy: {c:?}");
    let m = mds(F.as_ref(), 1).unwrap();
    for i in 0..6 {
        assert!((m[(i, 0)].abs() - c[i].abs()).abs() <= 1e-8 * c.iter().fold(0.0f64, |a, b| a.max(b.abs())));
    }
    assert!(matches!(pca(F.as_ref(), 7), Err(Error::BadSize { .. })));
}

/// Synthesis: a rank-one direction v vᵀ gives the function Φ v with eigenvalue 1.
#[test]
fn synthesised_direction_is_the_top_eigenfunction() {
    let n = 30;
    let k = 5;
    let Phi = Mat::from_fn(n, k, |i, j| common::rand01(40 + j as u64, i as u64));
    let v = [0.6, 0.0, -0.8, 0.0, 0.0];
    let D = Mat::from_fn(k, k, |i, j| v[i] * v[j]);
    let (f, vals) = synthesize(D.as_ref(), Phi.as_ref(), 2).unwrap();
    assert!((vals[0] - 1.0).abs() < 1e-12 && vals[1].abs() < 1e-12);
    let expect = Phi.as_ref() * Mat::from_fn(k, 1, |i, _| v[i]);
    let s = if f[(0, 0)] * expect[(0, 0)] < 0.0 { -1.0 } else { 1.0 };
    for i in 0..n {
        assert!((s * f[(i, 0)] - expect[(i, 0)]).abs() < 1e-12);
    }
    assert!(matches!(synthesize(D.as_ref(), Phi.as_ref(), 9), Err(Error::BadSize { .. })));
}
