//! `opsurf eval MAP --source S --target T --gt GT`: the geodesic error of a vertex map against
//! ground truth (Kim, Lipman, Funkhouser 2011): for every ground-truth row (source vertex s,
//! true target vertex t*), `ε = d_T(MAP[s], t*) / √area(T)`, measured on the TARGET.
//!
//! `MAP` has one line per SOURCE vertex holding the 0-based index of its TARGET vertex (the
//! `map.txt` of `opsurf match`). In the library's convention the TARGET is shape 1 and the
//! SOURCE shape 2, so `MAP` is `T_21`.
//!
//! Ground truth (`--gt`): `identity` (same connectivity: vertex i ↔ vertex i), a dense 0-based
//! map file SOURCE → TARGET (line s holds the target vertex of source vertex s), or
//! `--gt-vts SOURCE.vts TARGET.vts` (1-based rows of corresponding points). With `--symmetry`
//! (a `.sym` file of the TARGET, 1-based) the error is symmetry-tolerant.
//! `--samples N` (default 1000) evaluates every ⌈rows/N⌉-th ground-truth row when there are
//! more than N (evenly strided, deterministic), since each distinct true vertex costs one
//! geodesic solve.

use crate::progress::Spinner;
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use opsurf_fmap::PointMap;
use opsurf_fmap::eval::{GeodesicErrors, GroundTruth, SurfaceDistances, map_geodesic_errors};
use opsurf_mesh_io::TriMesh;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Geodesic distance algorithm of the evaluation.
#[derive(Clone, Copy, Debug, ValueEnum, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub(crate) enum GeodesicArg {
    /// Exact polyhedral distances (window propagation): the reference.
    Exact,
    /// Heat method (a few percent, faster on large meshes).
    Heat,
}

/// Ground-truth options shared by `opsurf match` and `opsurf eval`.
#[derive(Args, Debug, Clone)]
pub(crate) struct GtArgs {
    /// Ground truth: `identity` or a dense 0-based map file SOURCE → TARGET (one line per
    /// source vertex).
    #[arg(long, value_name = "identity|FILE")]
    pub(crate) gt: Option<String>,
    /// Ground truth as two `.vts` files (1-based; row r of both is the same surface point).
    #[arg(long, num_args = 2, value_names = ["SOURCE.vts", "TARGET.vts"], conflicts_with = "gt")]
    pub(crate) gt_vts: Option<Vec<PathBuf>>,
    /// A `.sym` file of the TARGET (1-based mirror vertex per line): symmetry-tolerant errors.
    #[arg(long, value_name = "FILE.sym")]
    pub(crate) symmetry: Option<PathBuf>,
    /// Evaluate at most this many ground-truth rows (evenly strided).
    #[arg(long, default_value_t = 1000)]
    pub(crate) samples: usize,
    /// Geodesic distances of the evaluation.
    #[arg(long, value_enum, default_value_t = GeodesicArg::Exact)]
    pub(crate) geodesic: GeodesicArg,
}

impl GtArgs {
    /// Whether any ground truth was given.
    pub(crate) fn given(&self) -> bool {
        self.gt.is_some() || self.gt_vts.is_some()
    }
}

/// A loaded ground truth with the target's distance solver and symmetry.
pub(crate) struct Evaluator {
    truth: GroundTruth,
    distances: SurfaceDistances,
    symmetry: Option<Vec<u32>>,
    /// Rows in the ground-truth file before sub-sampling.
    pub(crate) rows_total: usize,
}

/// Summary of one evaluated map (what `report.json` and `opsurf eval --json` hold).
#[derive(Serialize, Debug, Clone)]
pub(crate) struct ErrorSummary {
    /// Mean √area-normalised geodesic error.
    pub(crate) mean: f64,
    /// Median.
    pub(crate) median: f64,
    /// Maximum.
    pub(crate) max: f64,
    /// Fraction of rows mapped exactly onto the true vertex.
    pub(crate) exact_fraction: f64,
    /// Rows evaluated.
    pub(crate) rows: usize,
    /// Rows with unreachable true vertex (other component).
    pub(crate) unreachable: usize,
    /// Distance method.
    pub(crate) geodesic: &'static str,
    /// Whether the symmetry-tolerant error was used.
    pub(crate) symmetric: bool,
    /// Thresholds of the cumulative curve (0 to 0.25 in 51 steps).
    pub(crate) curve_thresholds: Vec<f64>,
    /// Fraction of rows at or below each threshold.
    pub(crate) curve_fractions: Vec<f64>,
}

impl ErrorSummary {
    fn new(e: &GeodesicErrors) -> Self {
        let curve = e.uniform_curve(0.25, 50);
        Self {
            mean: e.mean,
            median: e.median,
            max: e.max,
            exact_fraction: e.exact_fraction(),
            rows: e.errors.len(),
            unreachable: e.n_unreachable,
            geodesic: e.method.name(),
            symmetric: e.symmetric,
            curve_thresholds: curve.thresholds,
            curve_fractions: curve.fractions,
        }
    }
}

impl Evaluator {
    /// Loads the ground truth between `source` (shape 2) and `target` (shape 1).
    pub(crate) fn load(args: &GtArgs, source: &TriMesh, target: &TriMesh) -> Result<Self> {
        if args.samples == 0 {
            bail!("--samples must be at least 1");
        }
        let (n2, n1) = (source.n_vertices(), target.n_vertices());
        let truth = match (&args.gt, &args.gt_vts) {
            (Some(spec), None) if spec == "identity" => {
                if n1 != n2 {
                    bail!(
                        "--gt identity needs meshes of the same size, but the source has {n2} vertices and the target {n1}"
                    );
                }
                GroundTruth::identity(n2)?
            }
            (Some(file), None) => GroundTruth::read_dense_map_21(file, n2, n1)
                .with_context(|| format!("cannot read the ground-truth map {file}"))?,
            (None, Some(vts)) => {
                let [s, t] = vts.as_slice() else { bail!("--gt-vts takes two files") };
                GroundTruth::read_vts(s, t, n2, n1).with_context(|| {
                    format!("cannot read the .vts files {} and {}", s.display(), t.display())
                })?
            }
            _ => bail!("no ground truth given (--gt or --gt-vts)"),
        };
        let rows_total = truth.len();
        let truth = stride(truth, args.samples)?;
        let symmetry = match &args.symmetry {
            Some(path) => {
                let sym = opsurf_mesh_io::corres::read_sym(path)
                    .with_context(|| format!("cannot read the symmetry file {}", path.display()))?;
                if sym.len() != n1 {
                    bail!(
                        "the symmetry file {} has {} lines but the target has {n1} vertices",
                        path.display(),
                        sym.len()
                    );
                }
                Some(sym)
            }
            None => None,
        };
        let distances = match args.geodesic {
            GeodesicArg::Exact => SurfaceDistances::exact(target),
            GeodesicArg::Heat => {
                SurfaceDistances::heat(target, &opsurf_spectral::geodesic::HeatOptions::default())
            }
        }
        .context("cannot prepare geodesic distances on the target")?;
        Ok(Self { truth, distances, symmetry, rows_total })
    }

    /// The errors of `T_21` (SOURCE → TARGET).
    pub(crate) fn errors(&self, T_21: &PointMap) -> Result<GeodesicErrors> {
        Ok(map_geodesic_errors(T_21, &self.truth, &self.distances, self.symmetry.as_deref())?)
    }

    /// [`Self::errors`] summarised.
    pub(crate) fn summary(&self, T_21: &PointMap) -> Result<ErrorSummary> {
        Ok(ErrorSummary::new(&self.errors(T_21)?))
    }
}

/// Every ⌈len/max⌉-th row of `truth` when it has more than `max` rows.
fn stride(truth: GroundTruth, max: usize) -> Result<GroundTruth> {
    if truth.len() <= max {
        return Ok(truth);
    }
    let step = truth.len().div_ceil(max);
    let (n2, n1) = truth.sizes();
    let v2 = truth.vertices2().iter().step_by(step).copied().collect();
    let v1 = truth.vertices1().iter().step_by(step).copied().collect();
    Ok(GroundTruth::new(v2, v1, n2, n1)?)
}

/// Reads a map file: one 0-based TARGET vertex per SOURCE vertex.
pub(crate) fn read_map(path: &Path, n_source: usize, n_target: usize) -> Result<PointMap> {
    let map = opsurf_mesh_io::corres::read_dense_map(path)
        .with_context(|| format!("cannot read the map {}", path.display()))?;
    if map.len() != n_source {
        bail!("the map {} has {} lines but the source has {n_source} vertices", path.display(), map.len());
    }
    PointMap::new(map, n_target).with_context(|| format!("invalid map {}", path.display()))
}

/// Arguments of `opsurf eval`.
#[derive(Args, Debug)]
pub(crate) struct EvalArgs {
    /// The map: one line per SOURCE vertex, the 0-based index of its TARGET vertex.
    map: PathBuf,
    /// The source mesh.
    #[arg(long)]
    source: PathBuf,
    /// The target mesh.
    #[arg(long)]
    target: PathBuf,
    #[command(flatten)]
    gt: GtArgs,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

/// Evaluates a map file and prints the mean error and the cumulative curve.
#[allow(clippy::print_stdout)]
pub(crate) fn run(args: &EvalArgs, quiet: bool) -> Result<()> {
    if !args.gt.given() {
        bail!("opsurf eval needs ground truth: --gt identity|FILE or --gt-vts SOURCE.vts TARGET.vts");
    }
    let source = opsurf_mesh_io::read(&args.source)
        .with_context(|| format!("cannot read the source mesh {}", args.source.display()))?;
    let target = opsurf_mesh_io::read(&args.target)
        .with_context(|| format!("cannot read the target mesh {}", args.target.display()))?;
    let map = read_map(&args.map, source.n_vertices(), target.n_vertices())?;
    let spinner = Spinner::new(quiet, "geodesic errors".to_owned());
    let result =
        Evaluator::load(&args.gt, &source, &target).and_then(|e| Ok((e.summary(&map)?, e.rows_total)));
    spinner.finish();
    let (summary, rows_total) = result?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!("map           {}", args.map.display());
    println!(
        "rows          {} of {rows_total} ground-truth rows ({} geodesics{})",
        summary.rows,
        summary.geodesic,
        if summary.symmetric { ", symmetry-tolerant" } else { "" }
    );
    println!(
        "mean error    {:.6} (× 10⁻³: {:.2}; normalised by √area of the target)",
        summary.mean,
        summary.mean * 1e3
    );
    println!("median error  {:.6}", summary.median);
    println!("max error     {:.6}", summary.max);
    println!("exact hits    {:.2} %", 100.0 * summary.exact_fraction);
    println!("curve         threshold  fraction");
    for (t, f) in summary.curve_thresholds.iter().zip(&summary.curve_fractions).step_by(5) {
        println!("              {t:9.3}  {f:8.4}");
    }
    Ok(())
}
