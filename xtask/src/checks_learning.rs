//! `cargo xtask verify` checks of the learning crate (spec part 1 §4, thesis ch. 5) on real
//! data, with a train/test split whose test shapes are never training shapes, and the figures
//! of the issue (also produced alone by `cargo xtask learning-report`):
//!
//! * TOSCA cat (remeshed 5k): reference `cat0`; train on `cat1`–`cat5`, test on `cat6`–`cat10`
//!   (the `test_pairs.txt` pairs `cat0`–`catX` of the held-out poses);
//! * gorilla / human (non-isometric): reference `8_gorilla_01`; train on `8_man_01`,
//!   `8_woman_01`, test on `8_man_02`, `8_woman_02` (the `test_pairs.txt` pairs of the
//!   reference).
//!
//! For each held-out pair the point map `T_21` (test shape → reference) is computed by
//! (a) uniform weights, (b) learned weights, (c) learned weights in the stable subspace, and
//! (d) each followed by ZoomOut; the error of ground-truth row r is
//! `d_R(T_21(y_r), x_r) / √area(R)` (every row; heat-method distances on the reference through
//! `opsurf_fmap::eval`, each source solved once for all maps).
//!
//! **Confidence against error.** The spec's confidence (§4.4 \[D\]) of a reference point x is
//! `‖Φ_R(x) Y‖² / ‖Φ_R(x)‖²`; it is compared, per row, with the error of the row whose true
//! image is x (x = x_r, the same alignment as the error), by Spearman's rank correlation
//! (a reliable confidence gives a negative value). Other per-point scores are compared the same
//! way (a reliable predicted error gives a positive value):
//!
//! * `predicted error (H)`: `Φ_R(x) H Φ_R(x)ᵀ / ‖Φ_R(x)‖²`, the mean squared training residual
//!   `‖E_i Φ_R(x)ᵀ‖²` of the normalised spectral delta at x, i.e. the error spectrum `σ_j²`
//!   weighted by the delta's energy in each direction (the spec's "eigenvalues measure how
//!   unreliable each direction is");
//! * `predicted error (H, in Y)`: the same restricted to the d stable directions;
//! * `predicted query error`: `(1/m) Σ_i ‖Φ_R(x) X_iᵀ E_i Y‖² / ‖Φ_R(x)‖²`, our derivation of
//!   the error of the nearest-neighbour query `Φ_S(y) C Y` at the point y whose image is x
//!   (`Φ_S(y) ≈ Φ_R(x) X_iᵀ` for a near-orthogonal X_i); the residual acts on the left here,
//!   while H (and so Y) measures it on the right;
//! * `training error at x`: the mean error of method (c) at the same row on the training
//!   pairs (an empirical score: if it does not predict the held-out error, no score on R can);
//! * `model confidence (measured)`: the confidence the model carries
//!   ([`opsurf_learning::confidence`]: the same training errors, heat-kernel averaged on R,
//!   `ē / (ē + e(x))`), as `opsurf learn` stores it and `opsurf match --model` reports it.
//!
//! The spec's confidence does not predict the error on these data (see the learning crate's
//! limitations), so the check is on the model's measured confidence (Spearman ≤ −0.2), and the
//! other scores are reported in its detail. `OPSURF_CONFIDENCE_SMOOTHING=τ` overrides the
//! smoothing of the measured confidence (for experiments).
//!
//! The report (means, curves, weights, correlations) goes to `target/learning/report.json`, the
//! figures (SVG and PNG) to `target/learning/<family>_{weights,curves,confidence,loss}.*`.

use crate::verify::Check;
use anyhow::{Context, Result};
use faer::{Mat, MatRef};
use opsurf_fmap::eval::{SurfaceDistances, geodesic_errors};
use opsurf_learning::{
    ConfidenceOptions, Correspondences, DescriptorRecipe, LearnConfig, PairProblem, PointConfidence,
    PreparedShape, Refinement, TrainConfig, WeightedConfig, learn, loss_and_gradient, point_confidence,
    reduced_point_map, refine, stable_subspace, training_residuals, weighted_fmap,
};
use opsurf_spectral::EigsOptions;
use opsurf_spectral::geodesic::HeatOptions;
use opsurf_viz::{Plot, Series};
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

struct Family {
    name: &'static str,
    slug: &'static str,
    dir: &'static str,
    reference: &'static str,
    train: &'static [&'static str],
    test: &'static [&'static str],
}

const FAMILIES: &[Family] = &[
    Family {
        name: "tosca cat 5k",
        slug: "cat",
        dir: "data/tosca/remeshed_5k",
        reference: "cat0",
        train: &["cat1", "cat2", "cat3", "cat4", "cat5"],
        test: &["cat6", "cat7", "cat8", "cat9", "cat10"],
    },
    Family {
        name: "gorilla/human 5k",
        slug: "gorilla_human",
        dir: "data/nonisometric/tosca_gorilla_human_5k",
        reference: "8_gorilla_01",
        train: &["8_man_01", "8_woman_01"],
        test: &["8_man_02", "8_woman_02"],
    },
];

/// The methods compared, in report order ((a), (b), (c), (d) and the ground-truth map read the
/// same way).
const METHODS: [&str; 7] = [
    "uniform",
    "learned",
    "learned+subspace",
    "uniform+zoomout",
    "learned+zoomout",
    "learned+subspace+zoomout",
    "oracle-X",
];

/// The per-point scores compared with the per-point error (module docs), and the sign of the
/// correlation a reliable score gives.
const SCORES: [(&str, f64); 6] = [
    ("confidence (fraction in Y, spec)", -1.0),
    ("predicted error (H)", 1.0),
    ("predicted error (H, in Y)", 1.0),
    ("predicted query error", 1.0),
    ("training error at x", 1.0),
    ("model confidence (measured)", -1.0),
];

/// Methods whose per-point errors are correlated with the scores.
const CORRELATED: [usize; 3] = [1, 2, 5];

#[derive(Serialize)]
struct ScoreCorrelation {
    score: String,
    /// The sign a reliable score gives (−1: confidence, +1: predicted error).
    expected_sign: f64,
    /// Spearman's ρ with the per-row error of each method in `CORRELATED` order.
    spearman: Vec<(String, f64)>,
    /// Pearson's r with the error of learned+subspace.
    pearson_subspace: f64,
}

#[derive(Serialize)]
struct FamilyReport {
    family: String,
    reference: String,
    train: Vec<String>,
    test: Vec<String>,
    descriptor_names: Vec<String>,
    learned_weights: Vec<f64>,
    surrogate_weights: Option<Vec<f64>>,
    uniform_loss: f64,
    learned_loss: f64,
    loss_curve: Vec<f64>,
    error_spectrum: Vec<f64>,
    /// Rows evaluated per test pair (every ground-truth row).
    rows_per_pair: usize,
    /// How the distances were computed.
    geodesics: String,
    /// Mean geodesic error per method over all evaluated rows of all test pairs.
    mean_errors: Vec<(String, f64)>,
    /// Per test pair and method.
    pair_errors: Vec<(String, Vec<f64>)>,
    /// Mean error of learned+subspace on the training pairs.
    training_error_subspace: f64,
    /// Cumulative curves: thresholds and, per method, the fraction of rows below.
    curve_thresholds: Vec<f64>,
    curves: Vec<(String, Vec<f64>)>,
    /// Per-point scores against the per-point error (module docs).
    correlations: Vec<ScoreCorrelation>,
    /// Spearman of the held-out error of learned+subspace between the test pairs, row by row
    /// (mean over pairs of pairs): how reproducible the per-point error is at all.
    test_pair_error_spearman: f64,
    /// The model's measured confidence: smoothing time t, vertices that fell back to the mean,
    /// mean training error of the subspace maps.
    confidence_t: f64,
    confidence_floored: usize,
    confidence_training_error: f64,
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
    let mut sorted = errors.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len().max(1) as f64;
    thresholds.iter().map(|&t| sorted.partition_point(|&e| e <= t) as f64 / n).collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let (ma, mb) = (mean(a), mean(b));
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// Ranks with ties averaged.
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

fn spearman(a: &[f64], b: &[f64]) -> f64 {
    pearson(&ranks(a), &ranks(b))
}

/// `Φ(x) G Φ(x)ᵀ / ‖Φ(x)‖²` over the first k = `G.nrows()` columns, per vertex.
fn rayleigh_per_vertex(Phi: MatRef<'_, f64>, G: MatRef<'_, f64>) -> Vec<f64> {
    let k = G.nrows();
    let P = Phi.subcols(0, k);
    let PG = P * G;
    (0..P.nrows())
        .map(|x| {
            let all: f64 = (0..k).map(|j| P[(x, j)].powi(2)).sum();
            let q: f64 = (0..k).map(|j| PG[(x, j)] * P[(x, j)]).sum();
            if all > 0.0 { q / all } else { 0.0 }
        })
        .collect()
}

/// The figures of one family under `out` (SVG and PNG each).
fn figures(out: &Path, slug: &str, r: &FamilyReport, conf: &[f64], err_subspace: &[f64]) -> Result<()> {
    let save = |plot: &Plot, name: &str, w: usize, h: usize| -> Result<()> {
        for ext in ["svg", "png"] {
            let path = out.join(format!("{slug}_{name}.{ext}"));
            plot.save(&path, w, h).with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    };
    // Learned weight per descriptor (h: HKS, w: WKS, by increasing time / energy).
    let bars = r
        .descriptor_names
        .iter()
        .zip(&r.learned_weights)
        .enumerate()
        .map(|(q, (name, &w))| {
            let (kind, i) = if q < N_HKS { ("h", q + 1) } else { ("w", q - N_HKS + 1) };
            let label = if (i - 1) % 8 == 0 { format!("{kind}{i}") } else { String::new() };
            debug_assert!(name.starts_with(if kind == "h" { "hks" } else { "wks" }));
            (label, w)
        })
        .collect();
    let weights = Plot {
        title: format!("{}: learned weights (h1-h{N_HKS} HKS by time, w1-w{N_WKS} WKS by energy)", r.family),
        x_label: "descriptor".into(),
        y_label: "weight".into(),
        bars,
        ..Plot::default()
    };
    save(&weights, "weights", 1400, 500)?;
    // Cumulative error curves (a)-(d).
    let series = r
        .curves
        .iter()
        .filter(|(m, _)| m != "oracle-X")
        .map(|(m, f)| {
            let mean = r.mean_errors.iter().find(|(n, _)| n == m).map_or(f64::NAN, |(_, v)| *v);
            Series::line(
                format!("{m} ({:.0})", 1e3 * mean),
                r.curve_thresholds.iter().zip(f).map(|(&t, &y)| [t, 100.0 * y]).collect(),
            )
        })
        .collect();
    let curves = Plot {
        title: format!("{}: held-out pairs (mean x1e-3)", r.family),
        x_label: "geodesic error / sqrt(area)".into(),
        y_label: "% correspondences".into(),
        x_range: Some((0.0, 0.25)),
        y_range: Some((0.0, 100.0)),
        series,
        ..Plot::default()
    };
    save(&curves, "curves", 900, 650)?;
    // Confidence against error (learned+subspace), one point per row.
    let scatter = Plot {
        title: format!("{}: confidence vs error, rho {:.2}", r.family, r.correlations[5].spearman[1].1),
        x_label: "model confidence at x (measured on the training pairs)".into(),
        y_label: "error of learned+subspace".into(),
        series: vec![Series::scatter("", conf.iter().zip(err_subspace).map(|(&c, &e)| [c, e]).collect())],
        ..Plot::default()
    };
    save(&scatter, "confidence", 1000, 650)?;
    let loss = Plot {
        title: format!("{}: training loss (best restart)", r.family),
        x_label: "iteration".into(),
        y_label: "L(w)".into(),
        series: vec![Series::line(
            "",
            r.loss_curve.iter().enumerate().map(|(i, &l)| [i as f64, l]).collect(),
        )],
        ..Plot::default()
    };
    save(&loss, "loss", 800, 500)?;
    Ok(())
}

/// The per-point data of one family that the figures need besides the report.
struct PointData {
    confidence: Vec<f64>,
    error_subspace: Vec<f64>,
}

fn run_family(shared: &Path, family: &Family) -> Result<(FamilyReport, PointData)> {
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
    let mut train_shapes = Vec::new();
    let mut train_pairs = Vec::new();
    for name in family.train {
        let (s, vts) = prepare(name)?;
        let gt = Correspondences::from_rows(&ref_vts, &vts)?;
        train_pairs.push(PairProblem::new(&reference, &s, K_FMAP, K_FMAP, Some(&gt))?);
        train_shapes.push((s, vts, gt));
    }
    let weighted = WeightedConfig::default();
    let config = LearnConfig {
        train: TrainConfig { weighted, max_iterations: 200, restarts: 3, ..TrainConfig::default() },
        subspace_dim: Some(SUBSPACE),
    };
    let (mut model, info, subspace) =
        learn(&train_pairs, Some(&reference), &recipe, BASIS, &config, &mut |_| {})?;
    let training: Vec<_> = train_shapes.iter().map(|(s, _, gt)| (s, gt)).collect();
    let confidence_options = ConfidenceOptions {
        smoothing: std::env::var("OPSURF_CONFIDENCE_SMOOTHING")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(ConfidenceOptions::default().smoothing),
        ..ConfidenceOptions::default()
    };
    let confidence_info = model.measure_confidence(&ref_mesh, &reference, &training, &confidence_options)?;
    let measured = PointConfidence::from_expected_error(
        model.subspace.as_ref().and_then(|s| s.expected_error.clone()).context("no expected error")?,
    );
    let subspace = subspace.context("no subspace")?;
    let p = recipe.n_descriptors();
    let uniform = vec![1.0 / p as f64; p];
    let Phi_R = reference.basis.Phi();

    // Per-point scores on the reference (module docs).
    let residuals = training_residuals(&train_pairs, &model.weights, &weighted)?;
    let full = stable_subspace(&residuals, K_FMAP)?;
    let sigma2 = &full.error_spectrum;
    let U = full.Y.as_ref();
    let H = Mat::from_fn(K_FMAP, K_FMAP, |i, j| (0..K_FMAP).map(|c| U[(i, c)] * sigma2[c] * U[(j, c)]).sum());
    let Y = subspace.Y.as_ref();
    let H_Y =
        Mat::from_fn(K_FMAP, K_FMAP, |i, j| (0..SUBSPACE).map(|c| Y[(i, c)] * sigma2[c] * Y[(j, c)]).sum());
    let mut G = Mat::<f64>::zeros(K_FMAP, K_FMAP);
    for (pair, E) in train_pairs.iter().zip(&residuals) {
        let X = pair.X.as_ref().context("ground truth")?;
        let B = X.transpose() * E * Y; // k1 × d
        G += &B * B.transpose();
    }
    G *= faer::Scale(1.0 / train_pairs.len() as f64);
    let confidence = point_confidence(Phi_R, Y)?;
    let pred_H = rayleigh_per_vertex(Phi_R, H.as_ref());
    let pred_HY = rayleigh_per_vertex(Phi_R, H_Y.as_ref());
    let pred_query = rayleigh_per_vertex(Phi_R, G.as_ref());

    let refinement = Refinement {
        k0: 20,
        zoomout: opsurf_fmap::ZoomOutConfig {
            k_max: BASIS,
            step: 5,
            ..opsurf_fmap::ZoomOutConfig::default()
        },
    };
    // Every (computed, true) vertex pair on the reference, test maps first, then the training
    // maps of method (c); one distance query for all.
    let n_rows = ref_vts.len();
    let (mut computed, mut truth) = (Vec::new(), Vec::new());
    let mut push = |T: &opsurf_fmap::PointMap, vts: &[u32]| {
        computed.extend(vts.iter().map(|&y| T.T_21()[y as usize]));
        truth.extend_from_slice(&ref_vts);
    };
    for name in family.test {
        let (s, vts) = prepare(name)?;
        let gt = Correspondences::from_rows(&ref_vts, &vts)?;
        let pair = PairProblem::new(&reference, &s, K_FMAP, K_FMAP, Some(&gt))?;
        let Cu = weighted_fmap(&pair, &uniform, &weighted)?;
        let Cl = weighted_fmap(&pair, &model.weights, &weighted)?;
        let P2 = s.basis.Phi();
        let mut maps = vec![
            reduced_point_map(Cu.as_ref(), Phi_R, P2, None)?,
            reduced_point_map(Cl.as_ref(), Phi_R, P2, None)?,
            reduced_point_map(Cl.as_ref(), Phi_R, P2, Some(Y))?,
        ];
        for i in 0..3 {
            let (_, T) = refine(&maps[i], &reference, &s, &refinement)?;
            maps.push(T);
        }
        let X = pair.X.as_ref().context("ground truth")?;
        maps.push(reduced_point_map(X.as_ref(), Phi_R, P2, None)?);
        for T in &maps {
            push(T, &vts);
        }
    }
    for ((s, vts, _), pair) in train_shapes.iter().zip(&train_pairs) {
        let Cl = weighted_fmap(pair, &model.weights, &weighted)?;
        push(&reduced_point_map(Cl.as_ref(), Phi_R, s.basis.Phi(), Some(Y))?, vts);
    }
    let distances = SurfaceDistances::heat(&ref_mesh, &HeatOptions::default())?;
    let errors = geodesic_errors(&computed, &truth, &distances)?;
    anyhow::ensure!(errors.n_unreachable == 0, "{} unreachable ground-truth rows", errors.n_unreachable);
    let e = &errors.errors;
    let n_test = family.test.len();
    let block = |pair: usize, method: usize| &e[(pair * METHODS.len() + method) * n_rows..][..n_rows];
    let per_method: Vec<Vec<f64>> =
        (0..METHODS.len()).map(|m| (0..n_test).flat_map(|t| block(t, m).iter().copied()).collect()).collect();
    let train_base = n_test * METHODS.len() * n_rows;
    let train_errors: Vec<&[f64]> =
        (0..family.train.len()).map(|i| &e[train_base + i * n_rows..][..n_rows]).collect();
    let train_mean_at_row: Vec<f64> =
        (0..n_rows).map(|r| mean(&train_errors.iter().map(|t| t[r]).collect::<Vec<_>>())).collect();

    let pair_errors = family
        .test
        .iter()
        .enumerate()
        .map(|(t, name)| {
            (
                format!("{}-{}", family.reference, name),
                (0..METHODS.len()).map(|m| mean(block(t, m))).collect(),
            )
        })
        .collect();
    let thresholds: Vec<f64> = (0..=50u32).map(|i| 0.005 * f64::from(i)).collect();
    let mean_errors: Vec<(String, f64)> =
        METHODS.iter().zip(&per_method).map(|(m, e)| ((*m).to_string(), mean(e))).collect();
    let curves = METHODS
        .iter()
        .zip(&per_method)
        .map(|(m, e)| ((*m).to_string(), cumulative(e, &thresholds)))
        .collect();

    // Scores at x_r, repeated for every test pair (the same order as the errors).
    let at_rows = |score: &[f64]| -> Vec<f64> {
        (0..n_test).flat_map(|_| ref_vts.iter().map(|&x| score[x as usize])).collect()
    };
    let train_score: Vec<f64> = (0..n_test).flat_map(|_| train_mean_at_row.iter().copied()).collect();
    let score_values = [
        at_rows(&confidence),
        at_rows(&pred_H),
        at_rows(&pred_HY),
        at_rows(&pred_query),
        train_score,
        at_rows(&measured.confidence),
    ];
    let correlations = SCORES
        .iter()
        .zip(&score_values)
        .map(|(&(name, sign), v)| ScoreCorrelation {
            score: name.to_string(),
            expected_sign: sign,
            spearman: CORRELATED
                .iter()
                .map(|&m| (METHODS[m].to_string(), spearman(v, &per_method[m])))
                .collect(),
            pearson_subspace: pearson(v, &per_method[2]),
        })
        .collect();
    let mut between = Vec::new();
    for a in 0..n_test {
        for b in a + 1..n_test {
            between.push(spearman(block(a, 2), block(b, 2)));
        }
    }
    let report = FamilyReport {
        family: family.name.to_string(),
        reference: family.reference.to_string(),
        train: family.train.iter().map(|s| (*s).to_string()).collect(),
        test: family.test.iter().map(|s| (*s).to_string()).collect(),
        descriptor_names: model.descriptor_names.clone(),
        learned_weights: model.weights.clone(),
        surrogate_weights: info.surrogate_weights.clone(),
        uniform_loss: info.uniform_loss,
        learned_loss: info.final_loss,
        loss_curve: info.restarts[info.best].loss_curve.clone(),
        error_spectrum: subspace.error_spectrum.clone(),
        rows_per_pair: n_rows,
        geodesics: errors.method.name().to_string(),
        mean_errors,
        pair_errors,
        training_error_subspace: mean(&train_errors.concat()),
        curve_thresholds: thresholds,
        curves,
        correlations,
        test_pair_error_spearman: mean(&between),
        confidence_t: confidence_info.t,
        confidence_floored: confidence_info.n_floored,
        confidence_training_error: confidence_info.mean_training_error,
        seconds: start.elapsed().as_secs_f64(),
    };
    let points = PointData { confidence: score_values[5].clone(), error_subspace: per_method[2].clone() };
    Ok((report, points))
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

/// The learning group: gradient check, then both families; the report and the figures go to
/// `target/learning/`.
pub(crate) fn learning(shared: &Path, checks: &mut Vec<Check>) {
    if let Err(e) = gradient_check(shared, checks) {
        checks.push(Check::failed("learning: adjoint gradient vs central differences", &e));
    }
    let out = crate::shared::target_dir().map(|t| t.join("learning"));
    let mut reports = Vec::new();
    for family in FAMILIES {
        let (r, points) = match run_family(shared, family) {
            Ok(x) => x,
            Err(e) => {
                checks.push(Check::failed(format!("learning {}", family.name), &e));
                continue;
            }
        };
        let mean = |m: &str| r.mean_errors.iter().find(|(n, _)| n == m).map_or(f64::NAN, |(_, v)| *v);
        let summary =
            r.mean_errors.iter().map(|(m, v)| format!("{m} {:.1}", 1e3 * v)).collect::<Vec<_>>().join(", ");
        checks.push(Check::measured(
            format!("learning {}: mean geo. error learned / uniform (held-out pairs)", r.family),
            mean("learned") / mean("uniform"),
            1.0,
            format!(
                "×1e-3 of √area ({} geodesics, {} rows per pair): {summary}; {:.0} s (oracle-X: the ground-truth map read the same way)",
                r.geodesics, r.rows_per_pair, r.seconds
            ),
        ));
        // The spec's confidence (§4.4 [D]) and the spectral scores are reported; the check is
        // on the model's measured confidence, the one that predicts the held-out error (module
        // docs).
        let others = r
            .correlations
            .iter()
            .take(5)
            .map(|c| format!("{} {:+.3}", c.score, c.spearman[1].1))
            .collect::<Vec<_>>()
            .join(", ");
        checks.push(Check::measured(
            format!("learning {}: Spearman(model confidence, held-out error of learned+subspace)", r.family),
            r.correlations[5].spearman[1].1,
            -0.2,
            format!(
                "other scores (confidences reliable if < 0, predicted errors if > 0): {others}; \
                 error between test pairs {:+.3}; smoothing t = {:.3e}, {} vertices at the mean",
                r.test_pair_error_spearman, r.confidence_t, r.confidence_floored
            ),
        ));
        if let Ok(out) = &out {
            let written = std::fs::create_dir_all(out)
                .context("creating target/learning")
                .and_then(|()| figures(out, family.slug, &r, &points.confidence, &points.error_subspace));
            if let Err(e) = written {
                checks.push(Check::failed(format!("learning {}: figures", r.family), &e));
            }
        }
        reports.push(r);
    }
    if let Ok(out) = &out
        && let Ok(json) = serde_json::to_string_pretty(&reports)
    {
        let _ = std::fs::write(out.join("report.json"), json);
    }
}

/// `cargo xtask learning-report`: the learning group alone (table on stderr, report and figures
/// in `target/learning/`).
pub(crate) fn report() -> Result<()> {
    let shared = crate::shared::shared_dir()
        .context("the shared data directory was not found (set OPSURF_SHARED or place it at ../shared)")?;
    let start = Instant::now();
    let mut checks = Vec::new();
    learning(&shared, &mut checks);
    for c in &checks {
        eprintln!(
            "{} {:<90} {:>11.4e} (tol {:.1e})  {}",
            if c.pass { "ok  " } else { "FAIL" },
            c.name,
            c.value,
            c.tolerance,
            c.detail
        );
    }
    eprintln!(
        "learning group: {:.0} s; report and figures in {}",
        start.elapsed().as_secs_f64(),
        crate::shared::target_dir()?.join("learning").display()
    );
    let failed = checks.iter().filter(|c| !c.pass).count();
    anyhow::ensure!(failed == 0, "{failed} of {} learning checks failed", checks.len());
    Ok(())
}
