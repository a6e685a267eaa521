//! The Gauss–Newton flow (spec part 1 §6.5, §6.8): fixed point at `C* = C_T0`, recovery of a
//! known flow, and symmetry blending on a reflection-symmetric ellipsoid (§6.7a in miniature).

#![allow(clippy::unwrap_used)]

use faer::Mat;
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::{FunctionalMap, ShapeBasis};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::icosphere;
use opsurf_spectral::{EigsOptions, laplacian_basis};
use opsurf_vector_flow::{
    AdvectConfig, FaceOrientation, FieldBasis, FieldBasisConfig, FieldKinds, FlipGuard, FlowConfig, FlowMesh,
    StepModel, StopReason, SurfaceMap, advect_map, face_orientations, map_quality, optimize_flow,
    optimize_flow_guarded, smooth_random_coefficients, surface_map_fmap,
};

struct Setup {
    tri: TriMesh,
    mesh: FlowMesh,
    Phi: Mat<f64>,
    Lambda: Vec<f64>,
    A: faer::sparse::SparseColMat<usize, f64>,
    fields: FieldBasis,
}

/// An ellipsoid with `k_M` eigenpairs and a field basis with operators of size `k_N ≤ k_M`.
fn ellipsoid(level: u32, k_M: usize, k_N: usize, n_eigen: usize) -> Setup {
    let sphere = icosphere(level);
    let positions = sphere.positions().iter().map(|p| [p[0], 0.8 * p[1], 0.6 * p[2]]).collect();
    let tri = sphere.with_positions(positions).unwrap();
    let mesh = FlowMesh::new(&tri).unwrap();
    let (basis, _) = laplacian_basis(&tri, k_M, MassKind::Lumped, &EigsOptions::default()).unwrap();
    let A = mass(&tri, MassKind::Lumped);
    let config = FieldBasisConfig { n_eigen, ..FieldBasisConfig::default() };
    let fields = FieldBasis::new(&mesh, basis.Phi(), &basis.Lambda, k_N, &config).unwrap();
    Setup { tri, mesh, Phi: basis.Phi, Lambda: basis.Lambda, A, fields }
}

impl Setup {
    fn basis(&self) -> ShapeBasis<'_> {
        ShapeBasis::new(self.Phi.as_ref(), &self.Lambda, self.A.as_ref()).unwrap()
    }

    fn fmap(&self, map: &SurfaceMap) -> FunctionalMap {
        let b = self.basis();
        surface_map_fmap(map, &self.mesh, &b, &b, b.k(), self.fields.k()).unwrap()
    }

    /// The mirror x ↦ −x as a vertex map (exact on the icosphere's vertex set).
    fn mirror(&self) -> Vec<u32> {
        let p = self.tri.positions();
        (0..p.len())
            .map(|i| {
                let want = [-p[i][0], p[i][1], p[i][2]];
                let j = (0..p.len()).min_by(|&a, &b| d2(p[a], want).total_cmp(&d2(p[b], want))).unwrap();
                assert!(d2(p[j], want) < 1e-20);
                j as u32
            })
            .collect()
    }

    /// Mean distance between the images of two maps.
    fn mean_distance(&self, a: &SurfaceMap, b: &SurfaceMap) -> f64 {
        let (x, y) = (a.positions(&self.mesh), b.positions(&self.mesh));
        x.iter().zip(&y).map(|(p, q)| d2(*p, *q).sqrt()).sum::<f64>() / x.len() as f64
    }
}

fn d2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

#[test]
fn target_equal_to_the_initial_map_is_a_fixed_point() {
    let s = ellipsoid(2, 12, 12, 5);
    let id = SurfaceMap::identity(&s.mesh).unwrap();
    let C = s.fmap(&id);
    let b = s.basis();
    let (out, info) = optimize_flow(&s.mesh, &s.fields, &b, &b, &C, &id, &FlowConfig::default()).unwrap();
    assert!(info.initial_energy < 1e-20);
    // The fmap crate's precise-map conversion gives the same functional map.
    let precise = id.to_precise(&s.mesh).unwrap();
    let C2 = opsurf_fmap::p2p_to_fmap_precise(&precise, &b, &b, s.fields.k(), b.k()).unwrap();
    assert!((C2.C_12() - C.C_12()).norm_max() < 1e-12);
    assert_eq!(info.stop, StopReason::NoDecrease);
    assert!(info.iterations[0].field_norm < 1e-8, "optimal field is zero: {:?}", info.iterations[0]);
    assert_eq!(out, id);
}

#[test]
fn recovers_a_known_flow() {
    let s = ellipsoid(3, 20, 20, 8);
    let id = SurfaceMap::identity(&s.mesh).unwrap();
    let v0 = smooth_random_coefficients(&s.fields, 0.02, 42);
    let field = s.fields.field(&s.mesh, &v0).unwrap();
    let (moved, _) = advect_map(&s.mesh, &field, &id, 1.0, &AdvectConfig::default()).unwrap();
    let C_star = s.fmap(&moved);
    let b = s.basis();
    let d0 = s.mean_distance(&id, &moved);
    assert!(d0 > 0.02, "the perturbation must be visible: {d0}");
    for model in [StepModel::Linear, StepModel::Exponential { inner: 2 }] {
        let config = FlowConfig { max_iterations: 15, alpha: 1e-4, model, ..FlowConfig::default() };
        let (out, info) = optimize_flow(&s.mesh, &s.fields, &b, &b, &C_star, &id, &config).unwrap();
        let d1 = s.mean_distance(&out, &moved);
        assert!(info.final_energy < 0.02 * info.initial_energy, "{model:?}: {info:?}");
        assert!(d1 < 0.25 * d0, "{model:?}: distance to the true flow {d1} vs initial {d0}");
        // Energies are monotone along accepted iterations.
        for it in info.iterations.iter().filter(|i| i.accepted) {
            assert!(it.energy < it.energy_before);
        }
        let q = map_quality(s.tri.positions(), s.tri.faces(), &s.mesh, &out).unwrap();
        assert_eq!(q.flipped_faces, 0);
    }
}

#[test]
fn symmetry_blending_keeps_the_orientation_class() {
    // C* is k_M × k_N with k_M = 2 k_N: the pull-backs of the k_N target functions stay inside
    // the source basis, so a map cannot lower the energy by leaking them out of it.
    let s = ellipsoid(3, 40, 20, 8);
    let id = SurfaceMap::identity(&s.mesh).unwrap();
    let sym = SurfaceMap::from_vertices(&s.mirror(), &s.mesh).unwrap();
    let (C_id, C_sym) = (s.fmap(&id), s.fmap(&sym));
    let C_star = FunctionalMap::new((C_id.C_12() + C_sym.C_12()) * faer::Scale(0.5)).unwrap();
    let energy = |m: &SurfaceMap| (s.fmap(m).C_12() - C_star.C_12()).norm_l2().powi(2);
    let e_sym = energy(&sym);
    let b = s.basis();
    let config = FlowConfig { max_iterations: 10, ..FlowConfig::default() };
    let nf = s.tri.n_faces();
    // Area-preserving flows (rotated gradients) keep C_T orthogonal; among orthogonal maps the
    // identity and the symmetry both minimise ‖C − ½(C_id + C_sym)‖.
    let rotated =
        FieldBasisConfig { n_eigen: 8, kinds: FieldKinds::RotatedGradients, ..FieldBasisConfig::default() };
    let area_preserving =
        FieldBasis::new(&s.mesh, s.Phi.as_ref(), &s.Lambda, s.fields.k(), &rotated).unwrap();

    // From the identity: stays orientation-preserving and near the identity.
    let (out, _) = optimize_flow(&s.mesh, &area_preserving, &b, &b, &C_star, &id, &config).unwrap();
    let q = map_quality(s.tri.positions(), s.tri.faces(), &s.mesh, &out).unwrap();
    assert_eq!(q.flipped_faces, 0);
    assert!(s.mean_distance(&out, &id) < 0.2 * s.mean_distance(&out, &sym));

    // From a perturbed symmetry: converges towards the symmetry and stays reversing.
    let v0 = smooth_random_coefficients(&area_preserving, 0.012, 7);
    let field = area_preserving.field(&s.mesh, &v0).unwrap();
    let (start, _) = advect_map(&s.mesh, &field, &sym, 1.0, &AdvectConfig::default()).unwrap();
    let d0 = s.mean_distance(&start, &sym);
    assert!(d0 > 0.02, "visible perturbation: {d0}");
    let (out, info) = optimize_flow(&s.mesh, &area_preserving, &b, &b, &C_star, &start, &config).unwrap();
    let d1 = s.mean_distance(&out, &sym);
    assert!(info.final_energy < info.initial_energy);
    // It moves towards the symmetry but does not reach it: barycentric images (off vertices)
    // blur the odd functions, which lowers their part of the energy (C* kills them), so the
    // exact symmetry is not a minimiser of the blended energy (spec §6.5 expected it to be).
    assert!(d1 < 0.9 * d0, "distance to the symmetry {d1} vs initial {d0}");
    assert!(d1 < 0.1 * s.mean_distance(&out, &id));
    assert!(info.final_energy < e_sym);
    let q = map_quality(s.tri.positions(), s.tri.faces(), &s.mesh, &out).unwrap();
    assert!(q.flipped_faces > nf * 95 / 100, "orientation-reversing: {} of {nf} flipped", q.flipped_faces);

    // With gradient fields too, the energy falls further below that of the symmetry itself
    // (compressing towards the symmetry plane also shrinks the odd functions' pull-backs).
    let (_, full) = optimize_flow(&s.mesh, &s.fields, &b, &b, &C_star, &start, &config).unwrap();
    assert!(full.final_energy < info.final_energy, "{} vs {}", full.final_energy, info.final_energy);

    // Why it stops short: the exact symmetry is not even a stationary point of the blended
    // energy (the flow started there lowers it and moves away), whereas towards C_sym itself
    // the same flow from the same perturbed start converges to the symmetry.
    let (away, from_exact) = optimize_flow(&s.mesh, &s.fields, &b, &b, &C_star, &sym, &config).unwrap();
    assert!(from_exact.iterations[0].accepted, "{:?}", from_exact.iterations[0]);
    assert!(from_exact.final_energy < 0.98 * e_sym, "{} vs {e_sym}", from_exact.final_energy);
    assert!(s.mean_distance(&away, &sym) > 0.01, "moved away: {}", s.mean_distance(&away, &sym));
    let (to_sym, _) = optimize_flow(&s.mesh, &area_preserving, &b, &b, &C_sym, &start, &config).unwrap();
    let d_sym = s.mean_distance(&to_sym, &sym);
    assert!(d_sym < 0.05 * d0, "towards C_sym: {d_sym} vs initial {d0}");
    assert!(d_sym < 0.1 * d1, "towards C_sym: {d_sym} vs the blend's {d1}");
}

#[test]
fn flip_guard_refuses_steps_that_flip_triangles() {
    // C* is the functional map of a large exact flow of the identity (amplitude 0.2: its own
    // image triangles are partly flipped). Flowing the identity towards it, the unguarded
    // iteration flips triangles on the way; with the guard no accepted step flips any.
    let s = ellipsoid(3, 20, 20, 8);
    let id = SurfaceMap::identity(&s.mesh).unwrap();
    let v0 = smooth_random_coefficients(&s.fields, 0.2, 3);
    let field = s.fields.field(&s.mesh, &v0).unwrap();
    let (moved, _) = advect_map(&s.mesh, &field, &id, 1.0, &AdvectConfig::default()).unwrap();
    let C_star = s.fmap(&moved);
    let b = s.basis();
    let faces = s.tri.faces();
    let flipped = |m: &SurfaceMap| {
        face_orientations(faces, &s.mesh, m)
            .unwrap()
            .iter()
            .filter(|&&o| o == FaceOrientation::Flipped)
            .count()
    };
    let off = FlowConfig { max_iterations: 10, flip_guard: FlipGuard::Off, ..FlowConfig::default() };
    let (free, info_free) =
        optimize_flow_guarded(&s.mesh, &s.fields, &b, &b, &C_star, &id, faces, &off).unwrap();
    assert!(info_free.final_energy < 0.1 * info_free.initial_energy);
    assert!(flipped(&free) > 0, "the unguarded flow flips triangles");
    assert_eq!(info_free.initial_flipped, Some(0));
    for guard in [FlipGuard::Count, FlipGuard::Faces] {
        let config = FlowConfig { flip_guard: guard, ..off.clone() };
        let (out, info) =
            optimize_flow_guarded(&s.mesh, &s.fields, &b, &b, &C_star, &id, faces, &config).unwrap();
        assert_eq!(flipped(&out), 0, "{guard:?}");
        assert!(info.final_energy < 0.5 * info.initial_energy, "{guard:?}: {info:?}");
        assert!(info.iterations.iter().any(|it| it.refused_by_guard > 0), "{guard:?}: the guard acted");
        for it in &info.iterations {
            assert_eq!(it.flipped, Some(0), "{guard:?}: {it:?}");
        }
        let q = map_quality(s.tri.positions(), faces, &s.mesh, &out).unwrap();
        assert_eq!(q.flipped_faces, 0);
    }
    // Without the source faces (optimize_flow) the guard cannot apply.
    let (_, plain) = optimize_flow(&s.mesh, &s.fields, &b, &b, &C_star, &id, &off).unwrap();
    assert_eq!(plain.initial_flipped, None);
    assert_eq!(plain.final_energy, info_free.final_energy);
}

#[test]
fn bad_sizes_are_errors() {
    let s = ellipsoid(1, 8, 8, 3);
    let id = SurfaceMap::identity(&s.mesh).unwrap();
    let b = s.basis();
    let wrong = FunctionalMap::identity(5).unwrap();
    assert!(matches!(
        optimize_flow(&s.mesh, &s.fields, &b, &b, &wrong, &id, &FlowConfig::default()),
        Err(opsurf_vector_flow::Error::SizeMismatch { .. })
    ));
    let C = s.fmap(&id);
    let config = FlowConfig { alpha: f64::NAN, ..FlowConfig::default() };
    assert!(matches!(
        optimize_flow(&s.mesh, &s.fields, &b, &b, &C, &id, &config),
        Err(opsurf_vector_flow::Error::InvalidParameter { name: "alpha", .. })
    ));
    let too_many = FieldBasisConfig { n_eigen: 8, ..FieldBasisConfig::default() };
    assert!(matches!(
        FieldBasis::new(&s.mesh, s.Phi.as_ref(), &s.Lambda, 8, &too_many),
        Err(opsurf_vector_flow::Error::BasisTooSmall { needed: 9, available: 8, .. })
    ));
    assert!(matches!(
        SurfaceMap::from_vertices(&[0, 999], &s.mesh),
        Err(opsurf_vector_flow::Error::VertexOutOfRange { entry: 1, vertex: 999, .. })
    ));
}
