//! Evaluation: geodesic errors against analytic distances (flat grid, sphere), symmetry
//! tolerance, ground-truth construction and files, coverage, continuity, grouping by source.
#![allow(clippy::unwrap_used)]

use opsurf_fmap::eval::{
    GeodesicMethod, GroundTruth, SurfaceDistances, continuity, coverage, geodesic_errors,
    geodesic_errors_symmetric, map_geodesic_errors, precise_map_geodesic_errors, vertex_areas,
};
use opsurf_fmap::{Error, PointMap, PrecisePointMap};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::{grid, icosphere};
use opsurf_spectral::geodesic::HeatOptions;

/// Vertex index of grid node (i, j) in `grid(nx, ny, ..)` (row-major, x fastest).
fn grid_index(nx: usize, i: usize, j: usize) -> u32 {
    (j * (nx + 1) + i) as u32
}

/// A flat grid on [0, 2] × [0, 1] with 20 × 10 cells (h = 0.1), centred on x = 0.
fn flat() -> (TriMesh, usize, usize) {
    let (nx, ny) = (20, 10);
    let g = grid(nx, ny, 2.0, 1.0, false);
    let p: Vec<[f64; 3]> = g.positions().iter().map(|q| [q[0] - 1.0, q[1], q[2]]).collect();
    (g.with_positions(p).unwrap(), nx, ny)
}

#[test]
fn grid_layout_is_row_major() {
    let (mesh, nx, ny) = flat();
    assert_eq!(mesh.n_vertices(), (nx + 1) * (ny + 1));
    let p = mesh.positions()[grid_index(nx, 3, 2) as usize];
    assert!((p[0] - (-1.0 + 0.3)).abs() < 1e-12 && (p[1] - 0.2).abs() < 1e-12, "{p:?}");
}

#[test]
fn identity_map_has_zero_error_full_coverage_and_unit_continuity() {
    let mesh = icosphere(2);
    let n = mesh.n_vertices();
    let d = SurfaceDistances::exact(&mesh).unwrap();
    let id = PointMap::identity(n).unwrap();
    let gt = GroundTruth::identity(n).unwrap();
    let e = map_geodesic_errors(&id, &gt, &d, None).unwrap();
    assert_eq!(e.method, GeodesicMethod::Exact);
    assert_eq!(e.mean, 0.0);
    assert_eq!(e.max, 0.0);
    assert_eq!(e.exact_fraction(), 1.0);
    let curve = e.uniform_curve(0.25, 10);
    assert!(curve.fractions.iter().all(|&f| f == 1.0));
    assert!((curve.area_under_curve() - 1.0).abs() < 1e-15);
    let c = coverage(&id, d.vertex_areas()).unwrap();
    assert_eq!(c.n_hit, n);
    assert!((c.fraction_area - 1.0).abs() < 1e-15);
    let cont = continuity(&id, &mesh, &d).unwrap();
    assert!((cont.mean_ratio - 1.0).abs() < 1e-12, "{cont:?}");
    assert!(cont.mean_distortion < 1e-12);
    assert_eq!(cont.n_collapsed, 0);
}

#[test]
fn shifted_map_on_a_flat_grid_has_the_analytic_error() {
    // On a plane the exact geodesic distance is the Euclidean one. The map shifting every
    // vertex by 3 columns (k = 3, h = 0.1) has error 0.3 / √2 on every shifted vertex.
    let (mesh, nx, ny) = flat();
    let d = SurfaceDistances::exact(&mesh).unwrap();
    assert!((d.area() - 2.0).abs() < 1e-12);
    let mut T = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            T.push(grid_index(nx, (i + 3).min(nx), j));
        }
    }
    let map = PointMap::new(T, mesh.n_vertices()).unwrap();
    let gt = GroundTruth::identity(mesh.n_vertices()).unwrap();
    let e = map_geodesic_errors(&map, &gt, &d, None).unwrap();
    for j in 0..=ny {
        for i in 0..=nx {
            let expected = ((i + 3).min(nx) - i) as f64 * 0.1 / 2f64.sqrt();
            let got = e.errors[grid_index(nx, i, j) as usize];
            assert!((got - expected).abs() < 1e-12, "({i}, {j}): {got} vs {expected}");
        }
    }
    assert!((e.sqrt_area - 2f64.sqrt()).abs() < 1e-12);
    // Curve: at a threshold just below 0.3/√2 only the unshifted last column (and the partly
    // shifted ones) are counted.
    let curve = e.curve(&[0.0, 0.29 / 2f64.sqrt(), 0.31 / 2f64.sqrt()]);
    let n = mesh.n_vertices() as f64;
    assert!((curve.fractions[0] - 11.0 / n).abs() < 1e-15);
    assert!((curve.fractions[1] - 3.0 * 11.0 / n).abs() < 1e-15);
    assert_eq!(curve.fractions[2], 1.0);
    // Coverage: the first three columns are never hit.
    let c = coverage(&map, &vertex_areas(&mesh)).unwrap();
    assert_eq!(c.n_hit, (nx + 1 - 3) * (ny + 1));
    // Continuity: horizontal edges ending in the clamped columns collapse.
    let cont = continuity(&map, &mesh, &d).unwrap();
    assert_eq!(cont.n_collapsed, 3 * (ny + 1));
}

#[test]
fn heat_and_exact_agree_on_the_antipodal_map_of_a_sphere() {
    // The icosphere is centrally symmetric; the antipodal map has error ≈ π / √(4π) on the
    // unit sphere (slightly less on the inscribed polyhedron).
    let mesh = icosphere(2);
    let n = mesh.n_vertices();
    let p = mesh.positions();
    let antipode: Vec<u32> = (0..n)
        .map(|v| {
            let q = p[v];
            (0..n)
                .min_by(|&a, &b| {
                    let da = (p[a][0] + q[0]).powi(2) + (p[a][1] + q[1]).powi(2) + (p[a][2] + q[2]).powi(2);
                    let db = (p[b][0] + q[0]).powi(2) + (p[b][1] + q[1]).powi(2) + (p[b][2] + q[2]).powi(2);
                    da.total_cmp(&db)
                })
                .unwrap() as u32
        })
        .collect();
    let map = PointMap::new(antipode.clone(), n).unwrap();
    let gt = GroundTruth::identity(n).unwrap();
    let exact = SurfaceDistances::exact(&mesh).unwrap();
    let heat = SurfaceDistances::heat(&mesh, &HeatOptions::default()).unwrap();
    let ee = map_geodesic_errors(&map, &gt, &exact, None).unwrap();
    let eh = map_geodesic_errors(&map, &gt, &heat, None).unwrap();
    assert_eq!(eh.method, GeodesicMethod::Heat);
    let analytic = std::f64::consts::PI / (4.0 * std::f64::consts::PI).sqrt();
    eprintln!("antipodal error: exact {}, heat {}, analytic {analytic}", ee.mean, eh.mean);
    assert!((ee.mean - analytic).abs() < 0.03 * analytic, "exact {} vs {analytic}", ee.mean);
    assert!((eh.mean - ee.mean).abs() < 0.05 * ee.mean, "heat {} vs exact {}", eh.mean, ee.mean);
    // With the antipodal map as the symmetry, the symmetric error vanishes.
    let (computed, truth) = gt.compare(&map).unwrap();
    let es = geodesic_errors_symmetric(&computed, &truth, &antipode, &exact).unwrap();
    assert!(es.symmetric);
    assert_eq!(es.max, 0.0);
    assert_eq!(es.n_mirror_closer, n);
}

#[test]
fn mirrored_map_is_recognised_with_the_symmetry() {
    // x ↦ −x on the centred grid: direct error |2x| / √2, symmetry-tolerant error 0.
    let (mesh, nx, ny) = flat();
    let mut sym = vec![0u32; mesh.n_vertices()];
    for j in 0..=ny {
        for i in 0..=nx {
            sym[grid_index(nx, i, j) as usize] = grid_index(nx, nx - i, j);
        }
    }
    let d = SurfaceDistances::exact(&mesh).unwrap();
    let map = PointMap::new(sym.clone(), mesh.n_vertices()).unwrap();
    let gt = GroundTruth::identity(mesh.n_vertices()).unwrap();
    let direct = map_geodesic_errors(&map, &gt, &d, None).unwrap();
    let tolerant = map_geodesic_errors(&map, &gt, &d, Some(&sym)).unwrap();
    // mean |2x| over x = -1, -0.9, ..., 1 is 2 · (110 / 21) / 10 = 22/21.
    let expected = 22.0 / 21.0 / 2f64.sqrt();
    assert!((direct.mean - expected).abs() < 1e-12, "{} vs {expected}", direct.mean);
    assert_eq!(tolerant.max, 0.0);
    assert_eq!(tolerant.n_mirror_closer, mesh.n_vertices() - (ny + 1));
    // The mirrored ground truth makes the mirror map exact.
    let mirrored = gt.with_symmetry_1(&sym).unwrap();
    assert_eq!(map_geodesic_errors(&map, &mirrored, &d, None).unwrap().max, 0.0);
}

#[test]
fn grouped_queries_equal_single_queries_and_do_not_depend_on_order() {
    let mesh = icosphere(2);
    let n = mesh.n_vertices() as u32;
    let pairs: Vec<(u32, u32)> = (0..300u32).map(|r| ((r * 7) % 13, (r * 31 + 5) % n)).collect();
    for d in [
        SurfaceDistances::exact(&mesh).unwrap(),
        SurfaceDistances::heat(&mesh, &HeatOptions::default()).unwrap(),
    ] {
        let (grouped, info) = d.pair_distances(&pairs).unwrap();
        assert_eq!(info.n_sources, 13);
        let mut reversed = pairs.clone();
        reversed.reverse();
        let (rev, _) = d.pair_distances(&reversed).unwrap();
        for (r, &(s, t)) in pairs.iter().enumerate() {
            let (single, _) = d.pair_distances(&[(s, t)]).unwrap();
            assert_eq!(grouped[r], single[0], "{:?} pair {r}", d.method());
            assert_eq!(grouped[r], rev[pairs.len() - 1 - r]);
        }
    }
}

#[test]
fn exact_bounded_pass_reruns_far_queries() {
    // Far pairs exceed the first-pass radius only when the Euclidean chord underestimates
    // the geodesic a lot; on a sphere the radius (2 × chord) always suffices, so compare to
    // an independent unbounded query.
    let mesh = icosphere(2);
    let d = SurfaceDistances::exact(&mesh).unwrap();
    let full = opsurf_spectral::geodesic::exact::exact_geodesic_distances(&mesh, &[0], None).unwrap().0;
    let pairs: Vec<(u32, u32)> = (0..mesh.n_vertices() as u32).map(|t| (0, t)).collect();
    let (got, _) = d.pair_distances(&pairs).unwrap();
    for (t, &g) in got.iter().enumerate() {
        assert!((g - full[t]).abs() <= 1e-12 * full[t].max(1.0), "vertex {t}: {g} vs {}", full[t]);
    }
}

#[test]
fn ground_truth_from_files_and_its_errors() {
    let dir = std::env::temp_dir().join(format!("opsurf-fmap-eval-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let a = dir.join("a.vts");
    let b = dir.join("b.vts");
    std::fs::write(&a, "1\n2\n3\n3\n").unwrap();
    std::fs::write(&b, "4\n1\n2\n2\n").unwrap();
    let gt = GroundTruth::read_vts(&a, &b, 3, 4).unwrap();
    assert_eq!(gt.vertices2(), &[0, 1, 2, 2]);
    assert_eq!(gt.vertices1(), &[3, 0, 1, 1]);
    assert_eq!(gt.reversed().vertices2(), &[3, 0, 1, 1]);
    // Shape 1 has only 3 vertices: row 0 of b.vts (vertex 3) is out of range.
    assert!(matches!(
        GroundTruth::read_vts(&a, &b, 3, 3),
        Err(Error::VertexOutOfRange { row: 0, vertex: 3, n: 3, .. })
    ));
    std::fs::write(&b, "4\n1\n2\n").unwrap();
    assert!(matches!(
        GroundTruth::read_vts(&a, &b, 3, 4),
        Err(Error::CorrespondenceLength { left: 4, right: 3, .. })
    ));
    std::fs::write(&b, "4\nx\n2\n").unwrap();
    let err = GroundTruth::read_vts(&a, &b, 3, 4).unwrap_err();
    assert!(matches!(err, Error::GroundTruthFile { .. }));
    assert!(err.to_string().contains("b.vts:2"), "{err}");
    // A dense map shape 1 → shape 2 read as ground truth rows (T_12[x], x).
    let m = dir.join("map.txt");
    std::fs::write(&m, "2\n0\n0\n1\n").unwrap();
    let gt12 = GroundTruth::read_dense_map_12(&m, 3, 4).unwrap();
    assert_eq!(gt12.vertices2(), &[2, 0, 0, 1]);
    assert_eq!(gt12.vertices1(), &[0, 1, 2, 3]);
    let gt21 = GroundTruth::read_dense_map_21(&m, 4, 3).unwrap();
    assert_eq!(gt21.vertices1(), &[2, 0, 0, 1]);
    assert!(matches!(GroundTruth::read_dense_map_21(&m, 5, 3), Err(Error::CorrespondenceLength { .. })));
    std::fs::remove_dir_all(&dir).unwrap();
    // Comparison with a map of the wrong size, and bad symmetries.
    let map = PointMap::new(vec![0, 0], 4).unwrap();
    assert!(matches!(gt.compare(&map), Err(Error::ShapeMismatch { .. })));
    assert!(matches!(gt.with_symmetry_1(&[0, 1]), Err(Error::CorrespondenceLength { .. })));
    assert!(matches!(gt.with_symmetry_1(&[0, 1, 2, 9]), Err(Error::VertexOutOfRange { row: 3, .. })));
    assert!(matches!(GroundTruth::new(vec![], vec![], 1, 1), Err(Error::Empty { .. })));
}

#[test]
fn bad_queries_give_errors() {
    let mesh = icosphere(1);
    let d = SurfaceDistances::exact(&mesh).unwrap();
    assert!(matches!(d.pair_distances(&[(0, 99)]), Err(Error::VertexOutOfRange { row: 0, vertex: 99, .. })));
    assert!(matches!(geodesic_errors(&[0, 1], &[0], &d), Err(Error::CorrespondenceLength { .. })));
    assert!(matches!(geodesic_errors(&[], &[], &d), Err(Error::Empty { .. })));
    let map = PointMap::new(vec![0; 5], mesh.n_vertices()).unwrap();
    assert!(matches!(coverage(&map, &[1.0]), Err(Error::CorrespondenceLength { .. })));
    let mut areas = vertex_areas(&mesh);
    areas[2] = f64::NAN;
    assert!(matches!(coverage(&map, &areas), Err(Error::NonFinite { row: 2, .. })));
    // A mesh whose faces are all degenerate has no area.
    let flat = TriMesh::new(vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], vec![[0, 1, 2]]).unwrap();
    assert!(matches!(SurfaceDistances::heat(&flat, &HeatOptions::default()), Err(Error::Geodesic(_))));
}

#[test]
fn disconnected_pairs_are_unreachable_not_averaged() {
    // Two separate triangles: a pair across them has infinite distance.
    let mesh = TriMesh::new(
        vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [5.0, 0.0, 0.0], [6.0, 0.0, 0.0], [5.0, 1.0, 0.0]],
        vec![[0, 1, 2], [3, 4, 5]],
    )
    .unwrap();
    let d = SurfaceDistances::exact(&mesh).unwrap();
    let e = geodesic_errors(&[1, 4], &[0, 0], &d).unwrap();
    assert_eq!(e.n_unreachable, 1);
    assert!(e.errors[1].is_infinite());
    assert!((e.mean - 1.0 / 1.0f64.sqrt()).abs() < 1e-12, "{}", e.mean);
    assert_eq!(e.query.n_unbounded_reruns, 1);
}

#[test]
fn tosca_cat_remeshed_ground_truth_and_its_mirror() {
    // Real data: cat0 ↔ cat1, independently remeshed (~5k vertices each), .vts ground truth.
    let Some(shared) = opsurf_test_support::shared_dir() else {
        eprintln!("skipped: shared data not found");
        return;
    };
    let dir = shared.join("data/tosca/remeshed_5k");
    let mesh1 = opsurf_mesh_io::off::read(dir.join("cat0.off")).unwrap();
    let mesh2 = opsurf_mesh_io::off::read(dir.join("cat1.off")).unwrap();
    let (n1, n2) = (mesh1.n_vertices(), mesh2.n_vertices());
    let gt = GroundTruth::read_vts(dir.join("corres/cat1.vts"), dir.join("corres/cat0.vts"), n2, n1).unwrap();
    let mirror =
        GroundTruth::read_vts(dir.join("corres/cat1.vts"), dir.join("corres/cat0.sym.vts"), n2, n1).unwrap();
    let t = std::time::Instant::now();
    let exact = SurfaceDistances::exact(&mesh1).unwrap();
    let heat = SurfaceDistances::heat(&mesh1, &HeatOptions::default()).unwrap();
    // The ground truth evaluated against itself is exact; the mirrored ground truth is far off.
    // Every 100th row (exact distances cost ~0.1 s per source on 5k vertices here).
    let rows = |v: &[u32]| v.iter().step_by(100).copied().collect::<Vec<u32>>();
    let (v1, v1_mirror) = (rows(gt.vertices1()), rows(mirror.vertices1()));
    let self_err = geodesic_errors(&v1, &v1, &heat).unwrap();
    assert_eq!(self_err.max, 0.0);
    let e_exact = geodesic_errors(&v1_mirror, &v1, &exact).unwrap();
    let t_exact = t.elapsed();
    let e_heat = geodesic_errors(&v1_mirror, &v1, &heat).unwrap();
    eprintln!(
        "cat0: mirrored ground truth, mean error exact {:.4} heat {:.4} ({} sources, exact in {:.2?}, total {:.2?})",
        e_exact.mean,
        e_heat.mean,
        e_exact.query.n_sources,
        t_exact,
        t.elapsed()
    );
    assert!(e_exact.mean > 0.05, "the mirror image is not close: {}", e_exact.mean);
    assert!((e_heat.mean - e_exact.mean).abs() < 0.03 * e_exact.mean);
    // Most rows of the mirrored ground truth are farther than 2% of √area from the truth.
    let curve = e_exact.curve(&[0.02]);
    assert!(curve.fractions[0] < 0.2, "{:?}", curve);
}

#[test]
fn precise_map_errors_interpolate_the_distance_field() {
    // On the flat grid, the midpoint of the edge from node (3, 2) to (4, 2) is at distance
    // 0.45 from node (8, 2).
    let (mesh, nx, _) = flat();
    let d = SurfaceDistances::exact(&mesh).unwrap();
    let n = mesh.n_vertices();
    // Every vertex maps to the midpoint of the horizontal edge (3, 2)–(4, 2); truth: node (8, 2).
    let (a, b, c) = (grid_index(nx, 3, 2), grid_index(nx, 4, 2), grid_index(nx, 4, 3));
    let map = PrecisePointMap::new(vec![[a, b, c]; n], vec![[0.5, 0.5, 0.0]; n], n).unwrap();
    let truth = vec![grid_index(nx, 8, 2); n];
    let gt = GroundTruth::new((0..n as u32).collect(), truth, n, n).unwrap();
    let e = precise_map_geodesic_errors(&map, &gt, &d).unwrap();
    // Along a straight line the distance field is linear: exactly 0.45 / √2.
    assert!((e.mean - 0.45 / 2f64.sqrt()).abs() < 1e-12, "{}", e.mean);
    assert_eq!(e.query.n_sources, 1);
    // A precise map made from a vertex map has the vertex map's errors.
    let T = PointMap::new((0..n as u32).rev().collect(), n).unwrap();
    let gt = GroundTruth::identity(n).unwrap();
    let e1 = map_geodesic_errors(&T, &gt, &d, None).unwrap();
    let e2 = precise_map_geodesic_errors(&PrecisePointMap::from_point_map(&T), &gt, &d).unwrap();
    assert_eq!(e1.errors, e2.errors);
}
