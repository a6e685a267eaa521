//! The matching pipeline on real pairs, side by side with pyFM 1.3.1: the `cargo xtask verify`
//! group `fmap` and `cargo xtask fmap-record-pyfm`.
//!
//! # Pairs and evaluation
//!
//! Families (the same lists as `xtask/peers/fmap.py`): TOSCA remeshed `cat` and `centaur` pairs
//! of `test_pairs.txt` (the first [`VERIFY_PER_FAMILY`] of each in verify), TOSCA hires
//! `cat0 → cat1` (27,894 vertices) and `michael11 → michael12` (52,565), and the gorilla/human
//! non-isometric pairs (the first [`VERIFY_GORILLA`]). Directions as `opsurf match`: shape 1 =
//! TARGET (the second name), shape 2 = SOURCE, `T_21` = SOURCE → TARGET.
//!
//! Errors: mean √area-normalised geodesic error on the TARGET (heat-method distances from one
//! prefactored solver per target, far cheaper per source than exact polyhedral distances on
//! the hires meshes; the method's bias, a few per cent, is the same for both libraries' maps)
//! over evenly strided ground-truth rows ([`EVAL_ROWS`] `.vts` rows, or [`EVAL_ROWS_HIRES`] vertices of the identity
//! on hires). Flip rate: the fraction of rows whose image is closer (Euclidean, on the TARGET)
//! to the mirrored truth (`.sym.vts`, or `.sym` on hires) than to the truth; none for gorilla.
//! Both libraries' maps go through this same evaluator.
//!
//! # The pyFM numbers
//!
//! `cargo xtask bench --peers` (or `xtask/peers/fmap.py` directly) runs pyFM on every pair and
//! writes its point maps under `target/bench/peers/fmap/`; `cargo xtask fmap-record-pyfm`
//! evaluates them here and writes the small committed file [`RESULTS_FILE`] (names, errors,
//! flip rates, timings; no paths). Verify compares opsurf's errors with it when it exists.
//!
//! # Checks (verify)
//!
//! * TOSCA remeshed `cat0` matched to itself: the identity point map and `C_12 = I`;
//! * per family, opsurf's default pipeline (WKS, descriptor + Laplacian + commutativity +
//!   orientation fit at 30 × 30, fast ICP, fast ZoomOut 30 → 100; on the gorilla/human pairs
//!   `PipelineConfig::non_isometric`: fit at 50 × 50, ZoomOut 50 → 100 from it, no ICP, and pyFM
//!   with the same schedule): mean ZoomOut error below a threshold, ZoomOut no
//!   worse than its initialisation, flip rate of the final map below a threshold on the
//!   symmetric families; and, when recorded, the family's mean ZoomOut error at most that of
//!   pyFM's better variant on the family (orientation term on or off, the other settings the
//!   same; pyFM's orientation term often flips the TOSCA maps) times [`PYFM_MARGIN`];
//! * the flip rate of the fit without the orientation term is reported on the first pair of
//!   every TOSCA family (a measurement, no bound).

use crate::verify::Check;
use anyhow::{Context, Result, bail};
use opsurf_fem_operators::{MassKind, mass};
use opsurf_fmap::eval::{GroundTruth, SurfaceDistances, map_geodesic_errors};
use opsurf_fmap::{
    FitConfig, IcpConfig, NoProgress, P2pMethod, PipelineConfig, PointMap, ShapeBasis, fmap_to_p2p, icp,
    match_shapes,
};
use opsurf_mesh_io::TriMesh;
use opsurf_spectral::geodesic::HeatOptions;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `.vts` ground-truth rows evaluated per pair.
const EVAL_ROWS: usize = 500;
/// Identity rows evaluated per hires pair.
const EVAL_ROWS_HIRES: usize = 300;
/// TOSCA remeshed pairs per family in verify.
const VERIFY_PER_FAMILY: usize = 2;
/// Gorilla/human pairs in verify.
const VERIFY_GORILLA: usize = 2;
/// The committed pyFM results, relative to the workspace root.
pub(crate) const RESULTS_FILE: &str = "xtask/peers/fmap_pyfm_results.json";
/// opsurf's family mean ZoomOut error may exceed pyFM's by this factor.
const PYFM_MARGIN: f64 = 1.02;

/// `(family, threshold on the family's mean ZoomOut error, threshold on its mean flip rate)`.
/// Thresholds: the errors measured on this machine (in the comments) plus about 25 %.
const THRESHOLDS: &[(&str, f64, Option<f64>)] = &[
    ("tosca_cat", 0.06, Some(0.10)),
    ("tosca_centaur", 0.06, Some(0.10)),
    ("tosca_hires_cat", 0.06, Some(0.10)),
    ("tosca_hires_michael", 0.08, Some(0.15)),
    ("gorilla_human", 0.30, None),
];

/// The ground truth of a pair.
#[derive(Clone, Debug)]
enum Truth {
    /// `.vts` rows (source file, target file) and the mirrored target rows when they exist.
    Vts { source: PathBuf, target: PathBuf, target_sym: Option<PathBuf> },
    /// Same connectivity (vertex i ↔ vertex i), with the class's `.sym` file.
    Identity { sym: Option<PathBuf> },
}

/// One pair of a family.
#[derive(Clone, Debug)]
pub(crate) struct Pair {
    pub(crate) family: String,
    pub(crate) source: String,
    pub(crate) target: String,
    source_path: PathBuf,
    target_path: PathBuf,
    truth: Truth,
}

fn read_pairs(path: &Path) -> Result<Vec<(String, String)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(text
        .lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            Some((it.next()?.to_owned(), it.next()?.to_owned()))
        })
        .collect())
}

/// The pairs of every family (at most `per_family` TOSCA remeshed pairs per class, `hires`
/// pairs, at most `gorilla` gorilla/human pairs), as `xtask/peers/fmap.py` lists them.
pub(crate) fn pairs(shared: &Path, per_family: usize, hires: bool, gorilla: usize) -> Result<Vec<Pair>> {
    let mut out = Vec::new();
    let rem = shared.join("data/tosca/remeshed_5k");
    let all = read_pairs(&rem.join("test_pairs.txt"))?;
    for fam in ["cat", "centaur"] {
        let sel = all.iter().filter(|(s, _)| s.trim_end_matches(|c: char| c.is_ascii_digit()) == fam);
        for (s, t) in sel.take(per_family) {
            let sym = rem.join(format!("corres/{t}.sym.vts"));
            out.push(Pair {
                family: format!("tosca_{fam}"),
                source: s.clone(),
                target: t.clone(),
                source_path: rem.join(format!("{s}.off")),
                target_path: rem.join(format!("{t}.off")),
                truth: Truth::Vts {
                    source: rem.join(format!("corres/{s}.vts")),
                    target: rem.join(format!("corres/{t}.vts")),
                    target_sym: sym.exists().then_some(sym),
                },
            });
        }
    }
    if hires {
        let hd = shared.join("data/tosca/hires");
        for (s, t, class) in [("cat0", "cat1", "cat"), ("michael11", "michael12", "michael")] {
            let sym = hd.join(format!("symmetry/{class}.sym"));
            out.push(Pair {
                family: format!("tosca_hires_{class}"),
                source: s.to_owned(),
                target: t.to_owned(),
                source_path: hd.join(format!("{s}.off")),
                target_path: hd.join(format!("{t}.off")),
                truth: Truth::Identity { sym: sym.exists().then_some(sym) },
            });
        }
    }
    let gd = shared.join("data/nonisometric/tosca_gorilla_human_5k");
    for (s, t) in read_pairs(&gd.join("test_pairs.txt"))?.into_iter().take(gorilla) {
        out.push(Pair {
            family: "gorilla_human".to_owned(),
            source_path: gd.join(format!("{s}.off")),
            target_path: gd.join(format!("{t}.off")),
            truth: Truth::Vts {
                source: gd.join(format!("corres/{s}.vts")),
                target: gd.join(format!("corres/{t}.vts")),
                target_sym: None,
            },
            source: s,
            target: t,
        });
    }
    Ok(out)
}

/// Every ⌈len/max⌉-th row of `truth`.
fn stride(truth: &GroundTruth, max: usize) -> Result<GroundTruth> {
    let step = truth.len().div_ceil(max).max(1);
    let (n2, n1) = truth.sizes();
    let v2 = truth.vertices2().iter().step_by(step).copied().collect();
    let v1 = truth.vertices1().iter().step_by(step).copied().collect();
    Ok(GroundTruth::new(v2, v1, n2, n1)?)
}

/// The loaded pair with its evaluator.
pub(crate) struct Loaded {
    pub(crate) source: TriMesh,
    pub(crate) target: TriMesh,
    truth: GroundTruth,
    mirror: Option<GroundTruth>,
    distances: SurfaceDistances,
}

/// Errors of one map.
#[derive(Serialize, Deserialize, Clone, Copy, Debug)]
pub(crate) struct MapScore {
    pub(crate) mean_error: f64,
    pub(crate) flip_rate: Option<f64>,
}

impl Loaded {
    pub(crate) fn new(pair: &Pair) -> Result<Self> {
        let read = |p: &Path| opsurf_mesh_io::read(p).with_context(|| format!("loading {}", p.display()));
        let (source, target) = (read(&pair.source_path)?, read(&pair.target_path)?);
        let (n2, n1) = (source.n_vertices(), target.n_vertices());
        let (truth, mirror) = match &pair.truth {
            Truth::Vts { source: vs, target: vt, target_sym } => {
                let truth = stride(&GroundTruth::read_vts(vs, vt, n2, n1)?, EVAL_ROWS)?;
                let mirror = match target_sym {
                    Some(sym) => Some(stride(&GroundTruth::read_vts(vs, sym, n2, n1)?, EVAL_ROWS)?),
                    None => None,
                };
                (truth, mirror)
            }
            Truth::Identity { sym } => {
                if n1 != n2 {
                    bail!("{} and {} differ in size", pair.source, pair.target);
                }
                let truth = stride(&GroundTruth::identity(n1)?, EVAL_ROWS_HIRES)?;
                let mirror = match sym {
                    Some(path) => {
                        let sym = opsurf_mesh_io::corres::read_sym(path)?;
                        if sym.len() != n1 {
                            bail!("{} has {} lines, the mesh {n1} vertices", path.display(), sym.len());
                        }
                        let v1 = truth.vertices2().iter().map(|&s| sym[s as usize]).collect();
                        Some(GroundTruth::new(truth.vertices2().to_vec(), v1, n2, n1)?)
                    }
                    None => None,
                };
                (truth, mirror)
            }
        };
        let distances = SurfaceDistances::heat(&target, &HeatOptions::default())?;
        Ok(Self { source, target, truth, mirror, distances })
    }

    /// Mean geodesic error and flip rate of `T_21`.
    pub(crate) fn score(&self, T_21: &PointMap) -> Result<MapScore> {
        let e = map_geodesic_errors(T_21, &self.truth, &self.distances, None)?;
        Ok(MapScore { mean_error: e.mean, flip_rate: self.flip_rate(T_21) })
    }

    /// The flip rate of `T_21` (module docs), when the mirrored truth is known.
    pub(crate) fn flip_rate(&self, T_21: &PointMap) -> Option<f64> {
        let mirror = self.mirror.as_ref()?;
        let p = self.target.positions();
        let d = |a: u32, b: u32| {
            let (a, b) = (p[a as usize], p[b as usize]);
            (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>()
        };
        let rows = self.truth.vertices2().iter().zip(self.truth.vertices1()).zip(mirror.vertices1());
        let flips = rows
            .filter(|&((&y, &x), &xm)| d(T_21.T_21()[y as usize], xm) < d(T_21.T_21()[y as usize], x))
            .count();
        #[allow(clippy::cast_precision_loss)]
        Some(flips as f64 / self.truth.len().max(1) as f64)
    }
}

/// opsurf's scores on one pair.
struct OpsurfPair {
    init: MapScore,
    icp: MapScore,
    zoomout: MapScore,
    seconds: f64,
    /// The flip rate of the fit without the orientation term (only when asked).
    flip_without_orientation: Option<f64>,
}

/// The pipeline settings of a family: [`PipelineConfig::non_isometric`] for the gorilla/human
/// pairs (shapes of different species), the defaults otherwise; `xtask/peers/fmap.py` runs
/// pyFM with the same schedules.
fn family_config(family: &str) -> PipelineConfig {
    if family == "gorilla_human" { PipelineConfig::non_isometric() } else { PipelineConfig::default() }
}

fn run_opsurf(pair: &Loaded, family: &str, without_orientation: bool) -> Result<OpsurfPair> {
    let config = family_config(family);
    let r = match_shapes(&pair.target, &pair.source, &config, &mut NoProgress)?;
    let (A1, A2) = (mass(&pair.target, MassKind::Lumped), mass(&pair.source, MassKind::Lumped));
    let b1 = ShapeBasis::from_basis(&r.basis1, A1.as_ref())?;
    let b2 = ShapeBasis::from_basis(&r.basis2, A2.as_ref())?;
    // The pipeline's own ICP stage when it ran, else ICP from the fit.
    let T_icp = match &r.icp {
        Some((_, T)) => T.clone(),
        None => icp(&r.C_12_fit, &b1, &b2, &IcpConfig::default())?.1,
    };
    let flip_without_orientation = if without_orientation {
        let descr = |b: &opsurf_spectral::Basis| {
            opsurf_spectral::descriptors::wks_auto(
                &b.Lambda,
                b.Phi(),
                config.n_descriptors,
                opsurf_spectral::descriptors::WksSampling::PyFm,
            )
        };
        let (F1, F2) = (descr(&r.basis1)?, descr(&r.basis2)?);
        let fit = FitConfig { orientation_weight: 0.0, ..config.fit };
        let (C, _) = opsurf_fmap::fit_with_meshes(
            &b1,
            &b2,
            &pair.target,
            &pair.source,
            F1.as_ref(),
            F2.as_ref(),
            &fit,
        )?;
        pair.flip_rate(&fmap_to_p2p(&C, &b1, &b2, P2pMethod::Standard)?)
    } else {
        None
    };
    Ok(OpsurfPair {
        init: pair.score(&r.T_21_fit)?,
        icp: pair.score(&T_icp)?,
        zoomout: pair.score(&r.T_21)?,
        seconds: r.info.timings.total,
        flip_without_orientation,
    })
}

/// The committed record of pyFM's results.
#[derive(Serialize, Deserialize, Debug)]
pub(crate) struct PyfmResults {
    peer: String,
    version: String,
    threads: String,
    settings: serde_json::Value,
    evaluation: String,
    pairs: Vec<PyfmPair>,
}

#[derive(Serialize, Deserialize, Debug, Clone)]
struct PyfmPair {
    family: String,
    source: String,
    target: String,
    /// `on` (w_orient = 1) or `off` (w_orient = 0); both with w_dcomm = 1.
    variant: String,
    init: MapScore,
    icp: MapScore,
    zoomout: MapScore,
    seconds: BTreeMap<String, f64>,
}

/// `cargo xtask fmap-record-pyfm`: evaluates the pyFM maps of the last peer run and merges them
/// into [`RESULTS_FILE`]: an evaluated pair replaces the recorded entry of the same family,
/// pair and variant; the other recorded entries stay (so one family can be re-run alone).
pub(crate) fn record_pyfm() -> Result<()> {
    let shared =
        crate::shared::shared_dir().context("no shared data directory (../shared or $OPSURF_SHARED)")?;
    // The peer run of `bench --peers` and, when it exists, a separate run on the hires pairs
    // (`fmap.py --workdir target/bench/peers/hires --pairs-per-family 0 --gorilla-pairs 0`).
    let bench = crate::shared::target_dir()?.join("bench/peers");
    let mut records = Vec::new();
    for run in [bench.join("fmap/pyfm.json"), bench.join("hires/fmap/pyfm.json")] {
        if let Ok(text) = std::fs::read_to_string(&run) {
            records.push(
                serde_json::from_str::<serde_json::Value>(&text)
                    .with_context(|| format!("parsing {}", run.display()))?,
            );
        }
    }
    let Some(record) = records.first().cloned() else {
        bail!("no {} (run `cargo xtask bench --peers` first)", bench.join("fmap/pyfm.json").display());
    };
    let entries: Vec<serde_json::Value> =
        records.iter().filter_map(|r| r["pairs"].as_array()).flatten().cloned().collect();
    let all = pairs(&shared, usize::MAX, true, usize::MAX)?;
    let mut out = Vec::new();
    let mut cache: Option<(String, Loaded)> = None;
    for entry in &entries {
        let field =
            |k: &str| entry[k].as_str().map(str::to_owned).with_context(|| format!("pyfm.json: no {k}"));
        let (family, s, t, variant) =
            (field("family")?, field("source")?, field("target")?, field("variant")?);
        // The family is part of the key: the hires and the remeshed TOSCA pairs share names.
        let Some(pair) = all.iter().find(|p| p.family == family && p.source == s && p.target == t) else {
            eprintln!("fmap-record-pyfm: {family} {s} → {t} is not a known pair, skipped");
            continue;
        };
        let key = format!("{family}/{s}/{t}");
        if cache.as_ref().is_none_or(|(k, _)| *k != key) {
            cache = Some((key, Loaded::new(pair)?));
        }
        let loaded = &cache.as_ref().context("cache")?.1;
        let score = |stage: &str| -> Result<MapScore> {
            let path = entry["maps"][stage].as_str().with_context(|| format!("pyfm.json: no {stage} map"))?;
            let map = opsurf_mesh_io::npy::read_npy(path)?.to_indices()?;
            loaded.score(&PointMap::new(map, loaded.target.n_vertices())?)
        };
        let seconds = entry["timings"]
            .as_object()
            .map(|m| m.iter().filter_map(|(k, v)| Some((k.clone(), v.as_f64()?))).collect())
            .unwrap_or_default();
        let p = PyfmPair {
            family: pair.family.clone(),
            source: s,
            target: t,
            variant,
            init: score("init")?,
            icp: score("icp")?,
            zoomout: score("zoomout")?,
            seconds,
        };
        eprintln!(
            "fmap-record-pyfm: {} {} → {} ({}): init {:.4}, ICP {:.4}, ZoomOut {:.4}, flip {:?}",
            p.family,
            p.source,
            p.target,
            p.variant,
            p.init.mean_error,
            p.icp.mean_error,
            p.zoomout.mean_error,
            p.zoomout.flip_rate
        );
        out.push(p);
    }
    let mut merged: Vec<PyfmPair> = load_results().map(|r| r.pairs).unwrap_or_default();
    merged.retain(|old| {
        !out.iter().any(|new| {
            (&new.family, &new.source, &new.target, &new.variant)
                == (&old.family, &old.source, &old.target, &old.variant)
        })
    });
    merged.extend(out);
    let results = PyfmResults {
        peer: "pyFM".to_owned(),
        version: record["version"].as_str().unwrap_or("unknown").to_owned(),
        threads: record["threads"].as_str().unwrap_or("?").to_owned(),
        settings: record["settings"].clone(),
        evaluation: format!(
            "opsurf's evaluator (xtask/src/checks_fmap.rs): heat-method geodesics on the target, sqrt(area)-normalised, \
             {EVAL_ROWS} strided .vts rows ({EVAL_ROWS_HIRES} identity rows on hires); flip rate against the mirrored truth"
        ),
        pairs: merged,
    };
    let path = crate::shared::workspace_root().join(RESULTS_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(&results)? + "\n")?;
    eprintln!("fmap-record-pyfm: wrote {}", path.display());
    Ok(())
}

fn load_results() -> Option<PyfmResults> {
    let text = std::fs::read_to_string(crate::shared::workspace_root().join(RESULTS_FILE)).ok()?;
    serde_json::from_str(&text).ok()
}

/// The group of `GROUPS` in `checks.rs`.
pub(crate) fn fmap_pipeline(shared: &Path, checks: &mut Vec<Check>) {
    let name = "fmap pipeline: cat0 matched to itself (identity map, C = I)";
    match identity_check(shared) {
        Ok(mut c) => checks.append(&mut c),
        Err(e) => checks.push(Check::failed(name, &e)),
    }
}

/// The pair families (TOSCA remeshed, hires, gorilla/human) against thresholds and the recorded
/// pyFM results: an extended group (`OPSURF_VERIFY_EXTENDED=1`), since it runs well over CI's
/// per-group budget on two cores.
pub(crate) fn fmap_families(shared: &Path, checks: &mut Vec<Check>) {
    match family_checks(shared) {
        Ok(mut c) => checks.append(&mut c),
        Err(e) => checks.push(Check::failed("fmap pipeline: pair families", &e)),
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
        Check::measured(
            "fmap pipeline cat0 → cat0: max |C_12 − I| (100 × 100)",
            off,
            1e-6,
            "fast ZoomOut output",
        ),
    ])
}

#[derive(Default)]
struct FamilyStats {
    pairs: Vec<String>,
    init: Vec<f64>,
    icp: Vec<f64>,
    zoomout: Vec<f64>,
    flips: Vec<f64>,
    flip_off: Option<f64>,
    seconds: f64,
}

fn mean(v: &[f64]) -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let n = v.len().max(1) as f64;
    v.iter().sum::<f64>() / n
}

fn family_checks(shared: &Path) -> Result<Vec<Check>> {
    let pyfm = load_results();
    let mut families: BTreeMap<String, FamilyStats> = BTreeMap::new();
    for pair in pairs(shared, VERIFY_PER_FAMILY, true, VERIFY_GORILLA)? {
        let loaded = Loaded::new(&pair)?;
        let first = !families.contains_key(&pair.family);
        let r = run_opsurf(&loaded, &pair.family, first && pair.family != "gorilla_human")
            .with_context(|| format!("{} → {}", pair.source, pair.target))?;
        let f = families.entry(pair.family.clone()).or_default();
        f.pairs.push(format!("{}→{}", pair.source, pair.target));
        f.init.push(r.init.mean_error);
        f.icp.push(r.icp.mean_error);
        f.zoomout.push(r.zoomout.mean_error);
        f.flips.extend(r.zoomout.flip_rate);
        f.flip_off = f.flip_off.or(r.flip_without_orientation);
        f.seconds += r.seconds;
    }
    let mut checks = Vec::new();
    for (family, f) in &families {
        let (zo, init, icp) = (mean(&f.zoomout), mean(&f.init), mean(&f.icp));
        let Some(&(_, threshold, flip_threshold)) = THRESHOLDS.iter().find(|t| t.0 == family) else {
            bail!("no threshold for the family {family}");
        };
        checks.push(Check::measured(
            format!("fmap {family}: mean geodesic error after ZoomOut ({} pairs)", f.pairs.len()),
            zo,
            threshold,
            format!("init {init:.4}, ICP {icp:.4}, ZoomOut {zo:.4}; pipeline {:.1} s in all", f.seconds),
        ));
        checks.push(Check::measured(
            format!("fmap {family}: ZoomOut error / init error"),
            zo / init,
            1.0,
            "ZoomOut must not worsen its initialisation",
        ));
        if let Some(flip_threshold) = flip_threshold {
            checks.push(Check::measured(
                format!("fmap {family}: flip rate after ZoomOut (orientation term on)"),
                mean(&f.flips),
                flip_threshold,
                match f.flip_off {
                    Some(off) => {
                        format!("fit without the orientation term: flip rate {off:.3} on {}", f.pairs[0])
                    }
                    None => String::new(),
                },
            ));
        }
        if let Some(pyfm) = &pyfm {
            // pyFM's better variant on this family (orientation term on or off), by its mean
            // ZoomOut error over the same pairs.
            let variant_means: Vec<(&str, [f64; 3])> = ["on", "off"]
                .into_iter()
                .filter_map(|variant| {
                    let theirs: Vec<&PyfmPair> = pyfm
                        .pairs
                        .iter()
                        .filter(|p| {
                            p.variant == variant
                                && p.family == *family
                                && f.pairs.contains(&format!("{}→{}", p.source, p.target))
                        })
                        .collect();
                    (theirs.len() == f.pairs.len()).then(|| {
                        let get =
                            |g: fn(&PyfmPair) -> f64| mean(&theirs.iter().map(|p| g(p)).collect::<Vec<_>>());
                        (
                            variant,
                            [
                                get(|p| p.init.mean_error),
                                get(|p| p.icp.mean_error),
                                get(|p| p.zoomout.mean_error),
                            ],
                        )
                    })
                })
                .collect();
            if let Some((variant, [p_init, p_icp, p_zo])) =
                variant_means.iter().min_by(|a, b| a.1[2].total_cmp(&b.1[2]))
            {
                let others = variant_means
                    .iter()
                    .map(|(v, m)| format!("{v}: ZoomOut {:.4}", m[2]))
                    .collect::<Vec<_>>()
                    .join(", ");
                checks.push(Check::measured(
                    format!(
                        "fmap {family}: ZoomOut error / pyFM {}'s best variant (same pairs, settings, evaluator)",
                        pyfm.version
                    ),
                    zo / p_zo,
                    PYFM_MARGIN,
                    format!(
                        "opsurf init {init:.4} ICP {icp:.4} ZoomOut {zo:.4}; pyFM (orientation {variant}) init \
                         {p_init:.4} ICP {p_icp:.4} ZoomOut {p_zo:.4}; pyFM variants {others}"
                    ),
                ));
            }
        }
    }
    Ok(checks)
}
