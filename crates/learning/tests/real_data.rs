//! Held-out matching on real data (TOSCA cat, remeshed 5k; needs the shared data, skipped with
//! a message otherwise): weights learned on cat0–cat{1,2,3} must beat uniform weights on the
//! held-out poses cat0–cat{6,7}, measured by the mean geodesic error (heat-method distances on
//! the reference, divided by √area) over every 10th ground-truth row.
//! The larger protocol (both families, ZoomOut, confidence correlation) runs in
//! `cargo xtask verify`.

use opsurf_fem_operators::{MassKind, mass};
use opsurf_learning::{
    Correspondences, DescriptorRecipe, LearnConfig, PairProblem, PreparedShape, TrainConfig, WeightedConfig,
    learn, point_confidence, reduced_point_map, weighted_fmap,
};
use opsurf_spectral::EigsOptions;
use opsurf_spectral::geodesic::{HeatGeodesics, HeatOptions};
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
    let sources: Vec<usize> = rows.iter().map(|&r| ref_vts[r] as usize).collect();
    let D = HeatGeodesics::new(&ref_mesh, &HeatOptions::default()).unwrap().distances(&sources).unwrap();
    let sqrt_area = reference.area.sqrt();
    let confidence = point_confidence(reference.basis.Phi(), sub.Y.as_ref()).unwrap();
    let (mut err_u, mut err_l, mut err_s, mut conf) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for name in ["cat6", "cat7"] {
        let (m, vts) = load(name);
        let s = PreparedShape::new(&m, BASIS, &recipe, &opts).unwrap();
        let pair = PairProblem::new(&reference, &s, KF, KF, None).unwrap();
        let eval = |C: &faer::Mat<f64>, Y: Option<faer::MatRef<'_, f64>>, out: &mut Vec<f64>| {
            let T = reduced_point_map(C.as_ref(), reference.basis.Phi(), s.basis.Phi(), Y).unwrap();
            out.extend(
                rows.iter().enumerate().map(|(j, &r)| D[(T.T_21()[vts[r] as usize] as usize, j)] / sqrt_area),
            );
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
}
