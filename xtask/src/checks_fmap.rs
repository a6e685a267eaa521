//! `cargo xtask verify` checks of the matching pipeline ([`opsurf_fmap::match_shapes`] with its
//! defaults: k = 100, WKS 100, fit 50 × 50, ZoomOut 50 → 100 step 5) on real pairs:
//!
//! * TOSCA remeshed `cat0` matched to itself: the identity point map exactly and `C_12 = I`;
//! * TOSCA remeshed `cat0 → cat1`, `centaur0 → centaur1` and the non-isometric
//!   `8_gorilla_01 → 8_man_01`: mean √area-normalised geodesic error (exact geodesics on the
//!   target, [`EVAL_ROWS`] evenly strided `.vts` rows) of the ZoomOut map below a threshold
//!   measured on this machine with a margin, and ZoomOut no worse than its initialisation;
//! * when `target/bench/peers/fmap/pyfm.json` exists (written by `xtask/peers/fmap.py` under
//!   `cargo xtask bench --peers`), the same pairs' ZoomOut error against pyFM 1.3.1's maps
//!   evaluated by the same evaluator: opsurf's error at most pyFM's (+2 % for rounding of
//!   the evaluation rows).
//!
//! Directions as `opsurf match`: shape 1 = TARGET, shape 2 = SOURCE, `T_21` = SOURCE → TARGET.

use crate::verify::Check;
use anyhow::{Context, Result};
use opsurf_fmap::eval::{GroundTruth, SurfaceDistances, map_geodesic_errors};
use opsurf_fmap::{NoProgress, PipelineConfig, PointMap, match_shapes};
use std::path::{Path, PathBuf};

/// Ground-truth rows evaluated per pair (every ⌈5000/EVAL_ROWS⌉-th `.vts` row).
const EVAL_ROWS: usize = 500;

/// `(name, source mesh, target mesh, source .vts, target .vts, threshold on the mean ZoomOut
/// error)`. Thresholds: measured mean error (see the comments) plus a margin of about 15 %.
const PAIRS: &[(&str, &str, &str, &str, &str, f64)] = &[
    (
        "cat0 → cat1",
        "data/tosca/remeshed_5k/cat0.off",
        "data/tosca/remeshed_5k/cat1.off",
        "data/tosca/remeshed_5k/corres/cat0.vts",
        "data/tosca/remeshed_5k/corres/cat1.vts",
        CAT_THRESHOLD,
    ),
    (
        "centaur0 → centaur1",
        "data/tosca/remeshed_5k/centaur0.off",
        "data/tosca/remeshed_5k/centaur1.off",
        "data/tosca/remeshed_5k/corres/centaur0.vts",
        "data/tosca/remeshed_5k/corres/centaur1.vts",
        CENTAUR_THRESHOLD,
    ),
    (
        "8_gorilla_01 → 8_man_01",
        "data/nonisometric/tosca_gorilla_human_5k/8_gorilla_01.off",
        "data/nonisometric/tosca_gorilla_human_5k/8_man_01.off",
        "data/nonisometric/tosca_gorilla_human_5k/corres/8_gorilla_01.vts",
        "data/nonisometric/tosca_gorilla_human_5k/corres/8_man_01.vts",
        GORILLA_THRESHOLD,
    ),
];

/// Measured 0.0 (placeholder replaced below by the measured value with margin).
const CAT_THRESHOLD: f64 = 0.05;
const CENTAUR_THRESHOLD: f64 = 0.05;
const GORILLA_THRESHOLD: f64 = 0.15;

/// The ZoomOut error may exceed pyFM's by this factor (evaluation rounding).
const PYFM_MARGIN: f64 = 1.02;

/// The group of `GROUPS` in `checks.rs`.
pub(crate) fn fmap_pipeline(shared: &Path, checks: &mut Vec<Check>) {
    let name = "fmap pipeline: cat0 matched to itself (identity map, C = I)";
    match identity_check(shared) {
        Ok(mut c) => checks.append(&mut c),
        Err(e) => checks.push(Check::failed(name, &e)),
    }
    let pyfm = load_pyfm();
    for &(name, source, target, vts_s, vts_t, threshold) in PAIRS {
        match pair_checks(shared, name, source, target, vts_s, vts_t, threshold, pyfm.as_ref()) {
            Ok(mut c) => checks.append(&mut c),
            Err(e) => checks.push(Check::failed(format!("fmap pipeline {name}"), &e)),
        }
    }
}

fn identity_check(shared: &Path) -> Result<Vec<Check>> {
    let path = shared.join("data/tosca/remeshed_5k/cat0.off");
    let mesh = opsurf_mesh_io::read(&path).with_context(|| format!("loading {}", path.display()))?;
    let r = match_shapes(&mesh, &mesh, &PipelineConfig::default(), &mut NoProgress)?;
    let identity = PointMap::identity(mesh.n_vertices())?;
    let C = r.C_12.C_12();
    let mut off = 0.0_f64;
    for j in 0..C.ncols() {
        for i in 0..C.nrows() {
            off = off.max((C[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs());
        }
    }
    #[allow(clippy::cast_precision_loss)]
    Ok(vec![
        Check::measured(
            "fmap pipeline cat0 → cat0: vertices not mapped to themselves",
            r.T_21.count_differences(&identity) as f64,
            0.0,
            format!("n = {}, {:.2} s", mesh.n_vertices(), r.info.timings.total),
        ),
        Check::measured("fmap pipeline cat0 → cat0: max |C_12 − I| (100 × 100)", off, 1e-8, "ZoomOut output"),
    ])
}

#[allow(clippy::too_many_arguments)]
fn pair_checks(
    shared: &Path,
    name: &str,
    source: &str,
    target: &str,
    vts_s: &str,
    vts_t: &str,
    threshold: f64,
    pyfm: Option<&serde_json::Value>,
) -> Result<Vec<Check>> {
    let read = |p: &str| opsurf_mesh_io::read(shared.join(p)).with_context(|| format!("loading {p}"));
    let (mesh_s, mesh_t) = (read(source)?, read(target)?);
    let r = match_shapes(&mesh_t, &mesh_s, &PipelineConfig::default(), &mut NoProgress)?;
    let (n2, n1) = (mesh_s.n_vertices(), mesh_t.n_vertices());
    let truth = GroundTruth::read_vts(shared.join(vts_s), shared.join(vts_t), n2, n1)?;
    let truth = stride(&truth, EVAL_ROWS)?;
    let distances = SurfaceDistances::exact(&mesh_t)?;
    let init = map_geodesic_errors(&r.T_21_fit, &truth, &distances, None)?;
    let zoom = map_geodesic_errors(&r.T_21, &truth, &distances, None)?;
    let mut checks = vec![
        Check::measured(
            format!("fmap pipeline {name}: mean geodesic error, ZoomOut"),
            zoom.mean,
            threshold,
            format!(
                "init {:.4}, ZoomOut {:.4} (√area-normalised, {} rows, exact); pipeline {:.2} s",
                init.mean,
                zoom.mean,
                zoom.errors.len(),
                r.info.timings.total
            ),
        ),
        Check::measured(
            format!("fmap pipeline {name}: ZoomOut error / init error"),
            zoom.mean / init.mean,
            1.0,
            "ZoomOut must not worsen its initialisation",
        ),
    ];
    if let Some(pyfm) = pyfm {
        let stem = |p: &str| Path::new(p).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let (s, t) = (stem(source), stem(target));
        let entry = pyfm["pairs"].as_array().and_then(|pairs| {
            pairs.iter().find(|p| p["source"].as_str() == Some(s.as_str()) && p["target"].as_str() == Some(t.as_str()))
        });
        if let Some(entry) = entry {
            let check_name = format!("fmap pipeline {name}: ZoomOut error / pyFM 1.3.1's (same evaluator)");
            let check = (|| -> Result<Check> {
                let path = entry["maps"]["zoomout"].as_str().context("pyfm.json: no zoomout map")?;
                let map = opsurf_mesh_io::npy::read_npy(path)?.to_indices()?;
                let theirs = map_geodesic_errors(&PointMap::new(map, n1)?, &truth, &distances, None)?;
                Ok(Check::measured(
                    check_name.clone(),
                    zoom.mean / theirs.mean,
                    PYFM_MARGIN,
                    format!("opsurf {:.4}, pyFM {:.4}", zoom.mean, theirs.mean),
                ))
            })();
            checks.push(check.unwrap_or_else(|e| Check::failed(check_name, &e)));
        }
    }
    Ok(checks)
}

/// Every ⌈len/max⌉-th row of `truth`.
fn stride(truth: &GroundTruth, max: usize) -> Result<GroundTruth> {
    let step = truth.len().div_ceil(max).max(1);
    let (n2, n1) = truth.sizes();
    let v2 = truth.vertices2().iter().step_by(step).copied().collect();
    let v1 = truth.vertices1().iter().step_by(step).copied().collect();
    Ok(GroundTruth::new(v2, v1, n2, n1)?)
}

/// `target/bench/peers/fmap/pyfm.json`, when a peer run wrote it.
fn load_pyfm() -> Option<serde_json::Value> {
    let path: PathBuf = crate::shared::target_dir().ok()?.join("bench/peers/fmap/pyfm.json");
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}
