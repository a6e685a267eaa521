//! Measures the energy terms, solvers, refinements and precise maps on a real pair: TOSCA cat0
//! (shape 1) and cat1 (shape 2), independently remeshed (~5k vertices), from the shared data.
//!
//! `cargo run --release -p opsurf-fmap --example tosca_terms [-- PAIR_DIR SHAPE1 SHAPE2]`
//!
//! Prints, per stage: time, mean geodesic error (heat method, √area-normalised, on every 4th
//! `.vts` row) and the flip rate (rows whose image is closer to the mirrored truth than to the
//! truth, by Euclidean distance on shape 1).
#![allow(clippy::unwrap_used, clippy::print_stdout)]

use std::time::Instant;

use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::eval::{GroundTruth, SurfaceDistances, map_geodesic_errors, precise_map_geodesic_errors};
use opsurf_fmap::{
    FitConfig, FitSolver, FpsMetric, FunctionalMap, LaplacianMask, P2pMethod, PointMap, PreciseConfig,
    ShapeBasis, ZoomOutConfig, farthest_point_sampling, fit_with_meshes, fmap_to_p2p, fmap_to_p2p_precise,
    zoomout, zoomout_sampled,
};
use opsurf_spectral::descriptors::{WksSampling, wks_auto};
use opsurf_spectral::geodesic::HeatOptions;
use opsurf_spectral::{EigsOptions, laplacian_basis};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = if args.len() > 1 {
        std::path::PathBuf::from(&args[1])
    } else {
        opsurf_test_support::shared_dir().expect("shared data").join("data/tosca/remeshed_5k")
    };
    let (a, b) =
        if args.len() > 3 { (args[2].clone(), args[3].clone()) } else { ("cat0".into(), "cat1".into()) };
    let mesh1 = opsurf_mesh_io::off::read(dir.join(format!("{a}.off"))).unwrap();
    let mesh2 = opsurf_mesh_io::off::read(dir.join(format!("{b}.off"))).unwrap();
    let (n1, n2) = (mesh1.n_vertices(), mesh2.n_vertices());
    println!("{a} ({n1} v) ← {b} ({n2} v)");
    let corres = dir.join("corres");
    let gt_all =
        GroundTruth::read_vts(corres.join(format!("{b}.vts")), corres.join(format!("{a}.vts")), n2, n1)
            .unwrap();
    let mirror_all =
        GroundTruth::read_vts(corres.join(format!("{b}.vts")), corres.join(format!("{a}.sym.vts")), n2, n1)
            .unwrap();
    let every = |g: &GroundTruth| {
        let v2: Vec<u32> = g.vertices2().iter().step_by(4).copied().collect();
        let v1: Vec<u32> = g.vertices1().iter().step_by(4).copied().collect();
        GroundTruth::new(v2, v1, n2, n1).unwrap()
    };
    let (gt, mirror) = (every(&gt_all), every(&mirror_all));

    let t = Instant::now();
    let k_basis = 100;
    let opts = EigsOptions::default();
    let (basis1, _) = laplacian_basis(&mesh1, k_basis, MassKind::Lumped, &opts).unwrap();
    let (basis2, _) = laplacian_basis(&mesh2, k_basis, MassKind::Lumped, &opts).unwrap();
    let (A1, A2) = (mass(&mesh1, MassKind::Lumped), mass(&mesh2, MassKind::Lumped));
    let (b1, b2) = (
        ShapeBasis::from_basis(&basis1, A1.as_ref()).unwrap(),
        ShapeBasis::from_basis(&basis2, A2.as_ref()).unwrap(),
    );
    println!("bases (k = {k_basis}): {:.2?}", t.elapsed());
    let t = Instant::now();
    let F1 = wks_auto(&basis1.Lambda, basis1.Phi.as_ref(), 100, WksSampling::PyFm).unwrap();
    let F2 = wks_auto(&basis2.Lambda, basis2.Phi.as_ref(), 100, WksSampling::PyFm).unwrap();
    println!("WKS (100 energies): {:.2?}", t.elapsed());
    let t = Instant::now();
    let dist1 = SurfaceDistances::heat(&mesh1, &HeatOptions::default()).unwrap();
    println!("heat geodesics prefactored: {:.2?}", t.elapsed());

    let p1 = mesh1.positions();
    let flip_rate = |T: &PointMap| {
        let mut flips = 0;
        for ((&y, &x), &xm) in gt_all.vertices2().iter().zip(gt_all.vertices1()).zip(mirror_all.vertices1()) {
            let z = p1[T.T_21()[y as usize] as usize];
            let d = |v: u32| {
                let q = p1[v as usize];
                (z[0] - q[0]).powi(2) + (z[1] - q[1]).powi(2) + (z[2] - q[2]).powi(2)
            };
            if d(xm) < d(x) {
                flips += 1;
            }
        }
        flips as f64 / gt_all.len() as f64
    };
    let report = |name: &str, T: &PointMap, secs: f64| {
        let e = map_geodesic_errors(T, &gt, &dist1, None).unwrap();
        let em = map_geodesic_errors(T, &mirror, &dist1, None).unwrap();
        println!(
            "{name:<44} {secs:>8.3} s   mean error {:.4} (vs mirror truth {:.4})   flip rate {:.3}",
            e.mean,
            em.mean,
            flip_rate(T)
        );
    };

    let k = 50;
    let base = FitConfig { k1: k, k2: k, ..FitConfig::default() };
    let configs: Vec<(&str, FitConfig)> = vec![
        ("fit: descriptors + Laplacian (closed form)", base),
        (
            "fit: + resolvent mask",
            FitConfig { laplacian_mask: LaplacianMask::Resolvent { gamma: 0.5 }, ..base },
        ),
        (
            "fit: + descriptor commutativity (dense)",
            FitConfig {
                descriptor_commutativity_weight: 1.0,
                operator_stride: 5,
                solver: FitSolver::Dense,
                ..base
            },
        ),
        (
            "fit: + commutativity + orientation 0.1 (dense)",
            FitConfig {
                descriptor_commutativity_weight: 1.0,
                orientation_weight: 0.1,
                operator_stride: 5,
                solver: FitSolver::Dense,
                ..base
            },
        ),
        (
            "fit: + commutativity + orientation 1 (dense)",
            FitConfig {
                descriptor_commutativity_weight: 1.0,
                orientation_weight: 1.0,
                operator_stride: 5,
                solver: FitSolver::Dense,
                ..base
            },
        ),
        (
            "fit: + commutativity + orientation 1 (CG)",
            FitConfig {
                descriptor_commutativity_weight: 1.0,
                orientation_weight: 1.0,
                operator_stride: 5,
                solver: FitSolver::Cg,
                ..base
            },
        ),
    ];
    let mut best: Option<FunctionalMap> = None;
    for (name, config) in &configs {
        let t = Instant::now();
        let (C, info) = fit_with_meshes(&b1, &b2, &mesh1, &mesh2, F1.as_ref(), F2.as_ref(), config).unwrap();
        let secs = t.elapsed().as_secs_f64();
        if !info.cg_iterations.is_empty() {
            println!(
                "    CG: {} iterations, final relative residual {:.1e}",
                info.cg_iterations.len(),
                info.cg_iterations.last().unwrap().relative_residual
            );
        }
        let T = fmap_to_p2p(&C, &b1, &b2, P2pMethod::Standard).unwrap();
        report(name, &T, secs);
        best = Some(C);
    }
    let C0 = best.unwrap();
    let C20 = C0.truncated(20, 20).unwrap();
    let t = Instant::now();
    let (C, T, _) =
        zoomout(&C20, &b1, &b2, &ZoomOutConfig { k_max: 100, step: 1, ..ZoomOutConfig::default() }).unwrap();
    report("ZoomOut 20 → 100 (step 1)", &T, t.elapsed().as_secs_f64());
    let t = Instant::now();
    let s1 = farthest_point_sampling(&mesh1, 500, FpsMetric::Euclidean, 0).unwrap();
    let s2 = farthest_point_sampling(&mesh2, 500, FpsMetric::Euclidean, 0).unwrap();
    let (_, Ts, _) = zoomout_sampled(
        &C20,
        &b1,
        &b2,
        &s1,
        &s2,
        &ZoomOutConfig { k_max: 100, step: 1, ..ZoomOutConfig::default() },
    )
    .unwrap();
    report("fast ZoomOut 20 → 100 (500 Euclidean FPS)", &Ts, t.elapsed().as_secs_f64());
    let t = Instant::now();
    let (P, _) = fmap_to_p2p_precise(&C, &b1, &b2, &mesh1, &PreciseConfig::default()).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let e = precise_map_geodesic_errors(&P, &gt, &dist1).unwrap();
    println!("{:<44} {secs:>8.3} s   mean error {:.4}", "precise map of the ZoomOut C (k = 100)", e.mean);
    let t = Instant::now();
    let T = fmap_to_p2p(&C, &b1, &b2, P2pMethod::Standard).unwrap();
    report("vertex map of the ZoomOut C (k = 100)", &T, t.elapsed().as_secs_f64());
}
