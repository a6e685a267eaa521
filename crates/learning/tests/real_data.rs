//! Held-out matching on real data (TOSCA cat, remeshed 5k; needs the shared data, skipped with
//! a message otherwise): weights learned on cat0–cat{1,2,3} must beat uniform weights on the
//! held-out poses cat0–cat{6,7}, measured by the mean geodesic error (heat-method distances on
//! the reference through `opsurf_fmap::eval`, divided by √area) over every 10th ground-truth
//! row.
//! The larger protocol (both families, ZoomOut, confidence correlation) runs in
//! `cargo xtask verify`.

#![allow(clippy::unwrap_used)]

use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::eval::{SurfaceDistances, geodesic_errors};
use opsurf_learning::{
    Correspondences, DescriptorRecipe, LearnConfig, MatchOptions, Model, PairProblem, PreparedShape,
    Refinement, TrainConfig, WeightedConfig, learn, match_with_model, point_confidence, reduced_point_map,
    weighted_fmap,
};
use opsurf_spectral::EigsOptions;
use opsurf_spectral::geodesic::HeatOptions;
use opsurf_test_support::shared_dir;

const BASIS: usize = 40;
const KF: usize = 25;

#[test]
fn learned_weights_beat_uniform_on_held_out_cats() {
    let Some(shared) = shared_dir() else {
        eprintln!("skipped: no shared data directory");
        return;
    };
    let dir = shared.join("data/tosca/remeshed_5k");
    let load = |name: &str| {
        let mesh = opsurf_mesh_io::read(dir.join(format!("{name}.off"))).unwrap();
        let vts = opsurf_mesh_io::corres::read_vts(dir.join("corres").join(format!("{name}.vts"))).unwrap();
        (mesh, vts)
    };
    let opts = EigsOptions::default();
    let (ref_mesh, ref_vts) = load("cat0");
    let (b0, _) = opsurf_spectral::laplacian_basis(&ref_mesh, BASIS, MassKind::Lumped, &opts).unwrap();
    let area0: f64 = mass(&ref_mesh, MassKind::Lumped).val().iter().sum();
    let recipe = DescriptorRecipe::from_spectrum(&b0.Lambda, area0, BASIS, 8, 32).unwrap();
    let reference = PreparedShape::from_parts(b0, mass(&ref_mesh, MassKind::Lumped), &recipe).unwrap();
    let pairs: Vec<PairProblem> = ["cat1", "cat2", "cat3"]
        .iter()
        .map(|name| {
            let (m, vts) = load(name);
            let s = PreparedShape::new(&m, BASIS, &recipe, &opts).unwrap();
            PairProblem::new(
                &reference,
                &s,
                KF,
                KF,
                Some(&Correspondences::from_rows(&ref_vts, &vts).unwrap()),
            )
            .unwrap()
        })
        .collect();
    let weighted = WeightedConfig::default();
    let config = LearnConfig {
        train: TrainConfig { weighted, max_iterations: 100, restarts: 2, ..TrainConfig::default() },
        subspace_dim: Some(15),
    };
    let (model, info, sub) = learn(&pairs, Some(&reference), &recipe, BASIS, &config, &mut |_| {}).unwrap();
    let sub = sub.unwrap();
    assert!(info.final_loss < info.uniform_loss);
    let p = recipe.n_descriptors();
    let uniform = vec![1.0 / p as f64; p];

    let rows: Vec<usize> = (0..ref_vts.len()).step_by(10).collect();
    let truth: Vec<u32> = rows.iter().map(|&r| ref_vts[r]).collect();
    let distances = SurfaceDistances::heat(&ref_mesh, &HeatOptions::default()).unwrap();
    let confidence = point_confidence(reference.basis.Phi(), sub.Y.as_ref()).unwrap();
    let (mut err_u, mut err_l, mut err_s, mut conf) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for name in ["cat6", "cat7"] {
        let (m, vts) = load(name);
        let s = PreparedShape::new(&m, BASIS, &recipe, &opts).unwrap();
        let pair = PairProblem::new(&reference, &s, KF, KF, None).unwrap();
        let eval = |C: &faer::Mat<f64>, Y: Option<faer::MatRef<'_, f64>>, out: &mut Vec<f64>| {
            let T = reduced_point_map(C.as_ref(), reference.basis.Phi(), s.basis.Phi(), Y).unwrap();
            let computed: Vec<u32> = rows.iter().map(|&r| T.T_21()[vts[r] as usize]).collect();
            let errors = geodesic_errors(&computed, &truth, &distances).unwrap();
            assert!((errors.sqrt_area - reference.area.sqrt()).abs() < 1e-9 * errors.sqrt_area);
            out.extend(errors.errors);
        };
        eval(&weighted_fmap(&pair, &uniform, &weighted).unwrap(), None, &mut err_u);
        let Cl = weighted_fmap(&pair, &model.weights, &weighted).unwrap();
        eval(&Cl, None, &mut err_l);
        eval(&Cl, Some(sub.Y.as_ref()), &mut err_s);
        conf.extend(rows.iter().map(|&r| confidence[ref_vts[r] as usize]));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mu, ml, ms) = (mean(&err_u), mean(&err_l), mean(&err_s));
    eprintln!("cat held-out mean geodesic error: uniform {mu:.4}, learned {ml:.4}, learned+subspace {ms:.4}");
    eprintln!("loss uniform {:.4e} learned {:.4e}", info.uniform_loss, info.final_loss);
    let mc = mean(&conf);
    let cov: f64 = conf.iter().zip(&err_s).map(|(c, e)| (c - mc) * (e - ms)).sum();
    let corr = cov
        / (conf.iter().map(|c| (c - mc).powi(2)).sum::<f64>()
            * err_s.iter().map(|e| (e - ms).powi(2)).sum::<f64>())
        .sqrt();
    eprintln!("pearson(confidence, error) = {corr:.3}");
    assert!(ml < mu, "learned {ml} vs uniform {mu}");

    // The saved-model path (what `opsurf match --model` runs): load, prepare, match in the
    // subspace, refine by ZoomOut; the refinement must reduce the held-out error.
    let model = Model::from_json(&model.to_json().unwrap()).unwrap();
    let (m, vts) = load("cat6");
    let s = model.prepare(&m, &opts).unwrap();
    let refinement = Refinement {
        k0: 20,
        zoomout: opsurf_fmap::ZoomOutConfig {
            k_max: BASIS,
            step: 4,
            ..opsurf_fmap::ZoomOutConfig::default()
        },
    };
    let options = MatchOptions { use_subspace: true, refinement: Some(refinement) };
    let (T, info) = match_with_model(&model, &reference, &s, &options).unwrap();
    assert!(info.subspace_used);
    assert_eq!(info.refined_fmap.as_ref().unwrap().C_12().shape(), (BASIS, BASIS));
    let map_error = |T: &opsurf_fmap::PointMap| {
        let computed: Vec<u32> = rows.iter().map(|&r| T.T_21()[vts[r] as usize]).collect();
        geodesic_errors(&computed, &truth, &distances).unwrap().mean
    };
    let (before, after) = (map_error(&info.unrefined), map_error(&T));
    eprintln!("cat6 with the saved model: {before:.4} before ZoomOut, {after:.4} after");
    assert!((before - mean(&err_s[..rows.len()])).abs() < 1e-12, "the model reproduces the in-memory map");
    assert!(after < before, "ZoomOut {after} vs {before}");
}
