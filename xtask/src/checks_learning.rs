//! `cargo xtask verify` checks of the learning crate (spec part 1 §4, thesis ch. 5) on real
//! data, with a train/test split whose test shapes are never training shapes:
//!
//! * TOSCA cat (remeshed 5k): reference `cat0`; train on `cat1`–`cat5`, test on `cat6`–`cat10`
//!   (the `test_pairs.txt` pairs `cat0`–`catX` of the held-out poses);
//! * gorilla / human (non-isometric): reference `8_gorilla_01`; train on `8_man_01`,
//!   `8_woman_01`, test on `8_man_02`, `8_woman_02` (the `test_pairs.txt` pairs of the
//!   reference).
//!
//! For each held-out pair the point map `T_21` (test shape → reference) is computed by
//! (a) uniform weights, (b) learned weights, (c) learned weights in the stable subspace, and
//! (d) each followed by ZoomOut; the error of a ground-truth row r is
//! `d_R(T_21(y_r), x_r) / √area(R)` with heat-method geodesics on R (every `ROW_STEP`-th row).
//! The report (means, cumulative curves, learned weights, confidence correlation) goes to
//! `target/learning/report.json`.

use crate::verify::Check;
use anyhow::{Context, Result};
use opsurf_learning::{
    Correspondences, DescriptorRecipe, LearnConfig, PairProblem, PreparedShape, Refinement, TrainConfig,
    WeightedConfig, learn, loss_and_gradient, point_confidence, reduced_point_map, refine, weighted_fmap,
};
use opsurf_spectral::EigsOptions;
use opsurf_spectral::geodesic::{HeatGeodesics, HeatOptions};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// Eigenpairs per shape (descriptors and ZoomOut).
const BASIS: usize = 60;
/// Size of the learned maps (k1 = k2).
const K_FMAP: usize = 30;
/// Stable subspace dimension.
const SUBSPACE: usize = 20;
/// HKS and WKS counts of the recipe.
const N_HKS: usize = 16;
const N_WKS: usize = 48;
/// Evaluate every ROW_STEP-th ground-truth row.
const ROW_STEP: usize = 5;

struct Family {
    name: &'static str,
    dir: &'static str,
    reference: &'static str,
    train: &'static [&'static str],
    test: &'static [&'static str],
}

const FAMILIES: &[Family] = &[
    Family {
        name: "tosca cat 5k",
        dir: "data/tosca/remeshed_5k",
        reference: "cat0",
        train: &["cat1", "cat2", "cat3", "cat4", "cat5"],
        test: &["cat6", "cat7", "cat8", "cat9", "cat10"],
    },
    Family {
        name: "gorilla/human 5k",
        dir: "data/nonisometric/tosca_gorilla_human_5k",
        reference: "8_gorilla_01",
        train: &["8_man_01", "8_woman_01"],
        test: &["8_man_02", "8_woman_02"],
    },
];

/// The methods compared, in report order.
const METHODS: [&str; 7] = [
    "uniform",
    "learned",
    "learned+subspace",
    "uniform+zoomout",
    "learned+zoomout",
    "learned+subspace+zoomout",
    "oracle-X",
];

#[derive(Serialize)]
struct FamilyReport {
    family: String,
    reference: String,
    train: Vec<String>,
    test: Vec<String>,
    descriptor_names: Vec<String>,
    learned_weights: Vec<f64>,
    uniform_loss: f64,
    learned_loss: f64,
    loss_curve: Vec<f64>,
    error_spectrum: Vec<f64>,
    /// Mean geodesic error per method over all evaluated rows of all test pairs.
    mean_errors: Vec<(String, f64)>,
    /// Per test pair and method.
    pair_errors: Vec<(String, Vec<f64>)>,
    /// Cumulative curves: thresholds and, per method, the fraction of rows below.
    curve_thresholds: Vec<f64>,
    curves: Vec<(String, Vec<f64>)>,
    /// Pearson and Spearman correlation of the confidence at x_r with the error of method (c).
    confidence_pearson: f64,
    confidence_spearman: f64,
    seconds: f64,
}

fn load(dir: &Path, name: &str) -> Result<(opsurf_mesh_io::TriMesh, Vec<u32>)> {
    let mesh = opsurf_mesh_io::read(dir.join(format!("{name}.off")))
        .with_context(|| format!("cannot read {name}.off"))?;
    let vts = opsurf_mesh_io::corres::read_vts(dir.join("corres").join(format!("{name}.vts")))
        .with_context(|| format!("cannot read corres/{name}.vts"))?;
    Ok((mesh, vts))
}

fn cumulative(errors: &[f64], thresholds: &[f64]) -> Vec<f64> {
    thresholds
        .iter()
        .map(|&t| errors.iter().filter(|&&e| e <= t).count() as f64 / errors.len().max(1) as f64)
        .collect()
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        for &k in &idx[i..=j] {
            r[k] = (i + j) as f64 / 2.0;
        }
        i = j + 1;
    }
    r
}

fn run_family(shared: &Path, family: &Family) -> Result<FamilyReport> {
    let start = Instant::now();
    let dir = shared.join(family.dir);
    let opts = EigsOptions::default();
    let (ref_mesh, ref_vts) = load(&dir, family.reference)?;
    let (b0, _) =
        opsurf_spectral::laplacian_basis(&ref_mesh, BASIS, opsurf_fem_operators::MassKind::Lumped, &opts)?;
    let area0: f64 =
        opsurf_fem_operators::mass(&ref_mesh, opsurf_fem_operators::MassKind::Lumped).val().iter().sum();
    let recipe = DescriptorRecipe::from_spectrum(&b0.Lambda, area0, BASIS, N_HKS, N_WKS)?;
    let reference = PreparedShape::from_parts(
        b0,
        opsurf_fem_operators::mass(&ref_mesh, opsurf_fem_operators::MassKind::Lumped),
        &recipe,
    )?;
    let prepare = |name: &str| -> Result<(PreparedShape, Vec<u32>)> {
        let (mesh, vts) = load(&dir, name)?;
        Ok((PreparedShape::new(&mesh, BASIS, &recipe, &opts)?, vts))
    };
    let mut train_pairs = Vec::new();
    for name in family.train {
        let (s, vts) = prepare(name)?;
        let gt = Correspondences::from_rows(&ref_vts, &vts)?;
        train_pairs.push(PairProblem::new(&reference, &s, K_FMAP, K_FMAP, Some(&gt))?);
    }
    let weighted = WeightedConfig::default();
    let config = LearnConfig {
        train: TrainConfig { weighted, max_iterations: 200, restarts: 3, ..TrainConfig::default() },
        subspace_dim: Some(SUBSPACE),
    };
    let (model, info, subspace) =
        learn(&train_pairs, Some(&reference), &recipe, BASIS, &config, &mut |_| {})?;
    let subspace = subspace.context("no subspace")?;
    let p = recipe.n_descriptors();
    let uniform = vec![1.0 / p as f64; p];

    // Geodesic distances on the reference from the evaluated ground-truth rows.
    let rows: Vec<usize> = (0..ref_vts.len()).step_by(ROW_STEP).collect();
    let sources: Vec<usize> = rows.iter().map(|&r| ref_vts[r] as usize).collect();
    let heat = HeatGeodesics::new(&ref_mesh, &HeatOptions::default())?;
    let D = heat.distances(&sources)?;
    let sqrt_area = reference.area.sqrt();
    let confidence = point_confidence(reference.basis.Phi(), subspace.Y.as_ref())?;

    let refinement = Refinement {
        k0: 20,
        zoomout: opsurf_fmap::ZoomOutConfig {
            k_max: BASIS,
            step: 5,
            ..opsurf_fmap::ZoomOutConfig::default()
        },
    };
    let mut all: Vec<Vec<f64>> = vec![Vec::new(); METHODS.len()];
    let mut pair_errors = Vec::new();
    let mut conf_at_rows = Vec::new();
    for name in family.test {
        let (s, vts) = prepare(name)?;
        let gt = Correspondences::from_rows(&ref_vts, &vts)?;
        let pair = PairProblem::new(&reference, &s, K_FMAP, K_FMAP, Some(&gt))?;
        let Cu = weighted_fmap(&pair, &uniform, &weighted)?;
        let Cl = weighted_fmap(&pair, &model.weights, &weighted)?;
        let (P1, P2) = (reference.basis.Phi(), s.basis.Phi());
        let maps_a = reduced_point_map(Cu.as_ref(), P1, P2, None)?;
        let maps_b = reduced_point_map(Cl.as_ref(), P1, P2, None)?;
        let maps_c = reduced_point_map(Cl.as_ref(), P1, P2, Some(subspace.Y.as_ref()))?;
        let mut maps = vec![maps_a, maps_b, maps_c];
        for i in 0..3 {
            let (_, T) = refine(&maps[i], &reference, &s, &refinement)?;
            maps.push(T);
        }
        let X = pair.X.as_ref().context("ground truth")?;
        maps.push(reduced_point_map(X.as_ref(), P1, P2, None)?);
        let mut means = Vec::new();
        for (m, T) in maps.iter().enumerate() {
            let errs: Vec<f64> = rows
                .iter()
                .enumerate()
                .map(|(j, &r)| D[(T.T_21()[vts[r] as usize] as usize, j)] / sqrt_area)
                .collect();
            means.push(errs.iter().sum::<f64>() / errs.len() as f64);
            all[m].extend(errs);
        }
        conf_at_rows.extend(rows.iter().map(|&r| confidence[ref_vts[r] as usize]));
        pair_errors.push((format!("{}-{}", family.reference, name), means));
    }
    let thresholds: Vec<f64> = (0..=50).map(|i| 0.005 * i as f64).collect();
    let mean_errors: Vec<(String, f64)> = METHODS
        .iter()
        .zip(&all)
        .map(|(m, e)| (m.to_string(), e.iter().sum::<f64>() / e.len() as f64))
        .collect();
    let curves = METHODS.iter().zip(&all).map(|(m, e)| (m.to_string(), cumulative(e, &thresholds))).collect();
    let confidence_pearson = pearson(&conf_at_rows, &all[2]);
    let confidence_spearman = pearson(&ranks(&conf_at_rows), &ranks(&all[2]));
    Ok(FamilyReport {
        family: family.name.to_string(),
        reference: family.reference.to_string(),
        train: family.train.iter().map(|s| s.to_string()).collect(),
        test: family.test.iter().map(|s| s.to_string()).collect(),
        descriptor_names: model.descriptor_names.clone(),
        learned_weights: model.weights.clone(),
        uniform_loss: info.uniform_loss,
        learned_loss: info.final_loss,
        loss_curve: info.restarts[info.best].loss_curve.clone(),
        error_spectrum: subspace.error_spectrum.clone(),
        mean_errors,
        pair_errors,
        curve_thresholds: thresholds,
        curves,
        confidence_pearson,
        confidence_spearman,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The gradient of the real training loss against central differences (a few components).
fn gradient_check(shared: &Path, checks: &mut Vec<Check>) -> Result<()> {
    let family = &FAMILIES[0];
    let dir = shared.join(family.dir);
    let opts = EigsOptions::default();
    let (ref_mesh, ref_vts) = load(&dir, family.reference)?;
    let (b0, _) =
        opsurf_spectral::laplacian_basis(&ref_mesh, 30, opsurf_fem_operators::MassKind::Lumped, &opts)?;
    let area0: f64 =
        opsurf_fem_operators::mass(&ref_mesh, opsurf_fem_operators::MassKind::Lumped).val().iter().sum();
    let recipe = DescriptorRecipe::from_spectrum(&b0.Lambda, area0, 30, 8, 24)?;
    let reference = PreparedShape::from_parts(
        b0,
        opsurf_fem_operators::mass(&ref_mesh, opsurf_fem_operators::MassKind::Lumped),
        &recipe,
    )?;
    let (mesh, vts) = load(&dir, family.train[0])?;
    let s = PreparedShape::new(&mesh, 30, &recipe, &opts)?;
    let pair = PairProblem::new(&reference, &s, 20, 20, Some(&Correspondences::from_rows(&ref_vts, &vts)?))?;
    let p = recipe.n_descriptors();
    let w: Vec<f64> = (0..p).map(|q| (1.0 + 0.5 * (q as f64).sin()) / p as f64).collect();
    let config = WeightedConfig::default();
    let pairs = std::slice::from_ref(&pair);
    let eval = loss_and_gradient(pairs, &w, &config, 0.0)?;
    let gmax = eval.gradient.iter().fold(0.0_f64, |m, g| m.max(g.abs()));
    let mut worst = 0.0_f64;
    for q in (0..p).step_by(4) {
        // h = 1e-3 w_q: O(h²) truncation stays ~1e-7; smaller steps drown in rounding.
        let h = 1e-3 * w[q];
        let (mut wp, mut wm) = (w.clone(), w.clone());
        wp[q] += h;
        wm[q] -= h;
        let fd = (loss_and_gradient(pairs, &wp, &config, 0.0)?.loss
            - loss_and_gradient(pairs, &wm, &config, 0.0)?.loss)
            / (2.0 * h);
        worst = worst.max((fd - eval.gradient[q]).abs() / gmax);
    }
    checks.push(Check::measured(
        "learning: adjoint gradient vs central differences (cat0-cat1, k = 20, p = 32), rel. to max |∇L|",
        worst,
        1e-5,
        format!("max |∇L| = {gmax:.3e}, L = {:.4e}", eval.loss),
    ));
    Ok(())
}

/// The learning group: gradient check, then both families.
pub(crate) fn learning(shared: &Path, checks: &mut Vec<Check>) {
    if let Err(e) = gradient_check(shared, checks) {
        checks.push(Check::failed("learning: adjoint gradient vs central differences", &e));
    }
    let mut reports = Vec::new();
    for family in FAMILIES {
        match run_family(shared, family) {
            Ok(r) => {
                let mean = |m: &str| r.mean_errors.iter().find(|(n, _)| n == m).map_or(f64::NAN, |(_, v)| *v);
                let summary = r
                    .mean_errors
                    .iter()
                    .map(|(m, v)| format!("{m} {:.1}", 1e3 * v))
                    .collect::<Vec<_>>()
                    .join(", ");
                checks.push(Check::measured(
                    format!("learning {}: mean geo. error learned / uniform (held-out pairs)", r.family),
                    mean("learned") / mean("uniform"),
                    1.0,
                    format!("×1e-3 of √area: {summary}; {:.0} s (oracle-X: the ground-truth map read the same way)", r.seconds),
                ));
                checks.push(Check::measured(
                    format!("learning {}: Spearman(confidence, error of learned+subspace)", r.family),
                    r.confidence_spearman,
                    0.0,
                    format!("Pearson {:.3}", r.confidence_pearson),
                ));
                reports.push(r);
            }
            Err(e) => checks.push(Check::failed(format!("learning {}", family.name), &e)),
        }
    }
    if let Ok(target) = crate::shared::target_dir() {
        let out = target.join("learning");
        if std::fs::create_dir_all(&out).is_ok()
            && let Ok(json) = serde_json::to_string_pretty(&reports)
        {
            let _ = std::fs::write(out.join("report.json"), json);
        }
    }
}
