//! `cargo xtask verify` group for opsurf-shape-diff: shape differences of the Sumner–Popović
//! pose sequences (horse gallop, cat and lion poses; fixed connectivity, identity maps),
//! k = 100 source-truncated operators relative to the reference pose (the horse's first frame),
//! intrinsic and offset (extrinsic), and the 2-D PCA shape spaces, plotted to
//! `target/shape_diff/<sequence>_shape_space.{svg,png}` when the plot succeeds.
//!
//! Exact invariants checked on real data (each pose, with the base itself and a rigidly moved
//! copy of the first pose appended to the collection):
//! * base vs itself: `V = I`, `D_C = diag(0, 1, …, 1)`, `V^E = I` (≤ 1e-9);
//! * `V_11 = area(N)/area(M)` for every pose (φ_1 is the constant; ≤ 1e-9 relative);
//! * `R = Λ D_C` (spec §3.1; ≤ 1e-12 relative);
//! * rigid invariance: the moved copy's five operators and both PCA coordinates equal those of
//!   the first pose (≤ 1e-9 relative).
//!
//! The offset distance t (τ = 0.2 mean edge lengths, halved while a face inverts) is part of
//! each check's label.

use crate::verify::Check;
use anyhow::{Context, Result};
use faer::Mat;
use opsurf_mesh_io::TriMesh;
use opsurf_shape_diff::collection::{CollectionAnalysis, CollectionOptions, analyse};
use opsurf_shape_diff::dense::relative_frobenius;
use opsurf_test_support::{SEQUENCES, load_sequence};
use opsurf_viz::{Mark, Plot, Series};
use std::path::{Path, PathBuf};

/// Basis size of the checks.
const K: usize = 100;

/// The group: every sequence of [`SEQUENCES`] (reference pose as the base).
pub(crate) fn sequences(shared: &Path, checks: &mut Vec<Check>) {
    for &(folder, base) in SEQUENCES {
        if let Err(e) = sequence(shared, folder, base, checks) {
            checks.push(Check::failed(format!("shape-diff {folder}"), &e));
        }
    }
}

fn rigid(p: [f64; 3]) -> [f64; 3] {
    let (c, s) = (0.6f64.cos(), 0.6f64.sin());
    [c * p[0] - s * p[2] + 0.5, p[1] - 0.25, s * p[0] + c * p[2] + 1.0]
}

/// Loads the base and the poses (sorted file names), analyses them, appends the checks.
fn sequence(shared: &Path, folder: &str, base_name: &str, checks: &mut Vec<Check>) -> Result<()> {
    let seq = load_sequence(shared, folder, base_name)?;
    let base = seq.reference;
    let mut shapes: Vec<TriMesh> = Vec::with_capacity(seq.poses.len() + 2);
    let mut names: Vec<String> = Vec::new();
    for (name, mesh) in seq.poses {
        shapes.push(mesh);
        names.push(name);
    }
    let n_poses = shapes.len();
    let moved = shapes[0].with_positions(shapes[0].positions().iter().map(|&p| rigid(p)).collect())?;
    shapes.push(base.clone());
    shapes.push(moved);
    let start = std::time::Instant::now();
    let options = CollectionOptions { k: K, ..CollectionOptions::default() };
    let out = analyse(&base, &shapes, &options, &|_| {}).with_context(|| format!("{folder}: analyse"))?;
    let seconds = start.elapsed().as_secs_f64();
    let t = out.offset.as_ref().map_or(String::from("no offset"), |o| format!("t = {:.1e}", o.t));
    let label = format!(
        "shape-diff {folder} (n = {}, k = {K}, {n_poses} poses, {t}, {seconds:.1} s)",
        base.n_vertices()
    );
    push_checks(&label, &base, &shapes, n_poses, &out, checks);
    let base_label = base_name.rsplit('-').next().unwrap_or(base_name).to_owned();
    match plot(folder, base_label, &names, n_poses, &out) {
        Ok(path) => eprintln!("verify: shape space plot {}", path.display()),
        Err(e) => checks.push(Check::failed(format!("{label}: shape-space plot"), &e)),
    }
    Ok(())
}

fn push_checks(
    label: &str,
    base: &TriMesh,
    shapes: &[TriMesh],
    n_poses: usize,
    out: &CollectionAnalysis,
    checks: &mut Vec<Check>,
) {
    let lam = &out.basis.Lambda;
    let eye = Mat::<f64>::identity(K, K);
    let self_ops = &out.operators[n_poses];
    let p0 = Mat::from_fn(K, K, |i, j| if i == j && i > 0 { 1.0 } else { 0.0 });
    let max_abs = |A: &Mat<f64>, B: &Mat<f64>| {
        let mut m = 0.0f64;
        for j in 0..K {
            for i in 0..K {
                m = m.max((A[(i, j)] - B[(i, j)]).abs());
            }
        }
        m
    };
    checks.push(Check::measured(
        format!("{label}: V(base, base) = I"),
        max_abs(&self_ops.area, &eye),
        1e-9,
        "max |V − I|",
    ));
    checks.push(Check::measured(
        format!("{label}: D_C(base, base) = diag(0, 1, …)"),
        max_abs(&self_ops.conformal, &p0),
        1e-9,
        "max |D_C − P_0|",
    ));
    if let Some(ve) = &self_ops.area_offset {
        checks.push(Check::measured(
            format!("{label}: V^E(base, base) = I"),
            max_abs(ve, &eye),
            1e-9,
            "max |V^E − I|",
        ));
    }
    // V_11 = area ratio.
    let area = |m: &TriMesh| opsurf_fem_operators::face_areas(m).iter().sum::<f64>();
    let a0 = area(base);
    let (mut worst, mut arg) = (0.0f64, 0);
    for (i, s) in shapes.iter().enumerate().take(n_poses) {
        let ratio = area(s) / a0;
        let e = (out.operators[i].area[(0, 0)] - ratio).abs() / ratio;
        if e > worst {
            (worst, arg) = (e, i);
        }
    }
    checks.push(Check::measured(
        format!("{label}: V_11 = area(N)/area(M)"),
        worst,
        1e-9,
        format!("max relative error over poses (worst pose {arg})"),
    ));
    // R = Λ D_C.
    let mut worst = 0.0f64;
    for o in &out.operators[..n_poses] {
        let LD = Mat::from_fn(K, K, |i, j| lam[i] * o.conformal[(i, j)]);
        let R = Mat::from_fn(K, K, |i, j| if i == 0 { 0.0 } else { o.conformal_l2[(i, j)] });
        worst = worst.max(relative_frobenius(LD.as_ref(), R.as_ref()));
    }
    checks.push(Check::measured(
        format!("{label}: R = Λ D_C"),
        worst,
        1e-12,
        "max relative Frobenius over poses (rows ≥ 2)",
    ));
    // Rigid invariance.
    let (a, b) = (&out.operators[0], &out.operators[n_poses + 1]);
    let mut worst = 0.0f64;
    for (x, y) in [(&a.area, &b.area), (&a.conformal, &b.conformal), (&a.conformal_l2, &b.conformal_l2)] {
        worst = worst.max(relative_frobenius(y.as_ref(), x.as_ref()));
    }
    if let (Some(x), Some(y), Some(u), Some(v)) =
        (&a.area_offset, &b.area_offset, &a.conformal_l2_offset, &b.conformal_l2_offset)
    {
        worst = worst
            .max(relative_frobenius(y.as_ref(), x.as_ref()))
            .max(relative_frobenius(v.as_ref(), u.as_ref()));
    }
    checks.push(Check::measured(
        format!("{label}: rigidly moved pose, same operators"),
        worst,
        1e-9,
        "max relative Frobenius, 5 operators",
    ));
    let mut worst = 0.0f64;
    for p in [Some(&out.pca_intrinsic), out.pca_extrinsic.as_ref()].into_iter().flatten() {
        let scale = (0..p.coords.nrows()).fold(0.0f64, |m, i| m.max(p.coords[(i, 0)].abs()));
        for c in 0..p.coords.ncols() {
            worst = worst.max((p.coords[(0, c)] - p.coords[(n_poses + 1, c)]).abs() / scale);
        }
    }
    checks.push(Check::measured(
        format!("{label}: rigidly moved pose, same PCA coordinates"),
        worst,
        1e-9,
        "relative to the largest |pc1|",
    ));
}

/// Writes the shape-space scatter plot of the poses; returns the PNG path.
fn plot(
    folder: &str,
    base_label: String,
    names: &[String],
    n_poses: usize,
    out: &CollectionAnalysis,
) -> Result<PathBuf> {
    let dir = crate::shared::target_dir()?.join("shape_diff");
    std::fs::create_dir_all(&dir)?;
    let mut csv = String::from("pose,pc1,pc2,pc1_extrinsic,pc2_extrinsic\n");
    for i in 0..n_poses {
        let p = &out.pca_intrinsic.coords;
        csv.push_str(&format!("{},{:.10e},{:.10e}", names[i], p[(i, 0)], p[(i, 1)]));
        if let Some(e) = &out.pca_extrinsic {
            csv.push_str(&format!(",{:.10e},{:.10e}", e.coords[(i, 0)], e.coords[(i, 1)]));
        }
        csv.push('\n');
    }
    std::fs::write(dir.join(format!("{folder}_shape_space.csv")), csv)?;
    // Plotted: the base (index n_poses of the collection) first, then the poses in file order.
    let order: Vec<usize> = std::iter::once(n_poses).chain(0..n_poses).collect();
    let points = |p: &opsurf_shape_diff::shape_space::Pca| -> Vec<[f64; 2]> {
        let mut v: Vec<[f64; 2]> = order.iter().map(|&i| [p.coords[(i, 0)], p.coords[(i, 1)]]).collect();
        if folder == "horse_gallop" {
            v.push(v[0]); // the gallop is a cycle
        }
        v
    };
    let mark = if folder == "horse_gallop" { Mark::LineAndMarkers } else { Mark::Scatter };
    let mut series = Vec::new();
    let labels: Vec<String> = std::iter::once(base_label)
        .chain(names.iter().map(|n| n.rsplit('-').next().unwrap_or(n).to_owned()))
        .collect();
    let mut s = Series::scatter("intrinsic (V, D_C)", points(&out.pca_intrinsic)).with_labels(labels.clone());
    s.mark = mark;
    series.push(s);
    if let Some(e) = &out.pca_extrinsic {
        let mut s = Series::scatter("intrinsic + offset (V, D_C, offset V, R)", points(e));
        s.mark = mark;
        series.push(s);
    }
    let (a, b) = (out.pca_intrinsic.explained_ratio[0], out.pca_intrinsic.explained_ratio[1]);
    let plot = Plot {
        title: format!("{folder} shape space, k = {K}"),
        x_label: format!("PC 1 ({:.0}% of the intrinsic variance)", 100.0 * a),
        y_label: format!("PC 2 ({:.0}%)", 100.0 * b),
        series,
        ..Plot::default()
    };
    let png = dir.join(format!("{folder}_shape_space.png"));
    plot.save(&png, 800, 600)?;
    plot.save(dir.join(format!("{folder}_shape_space.svg")), 800, 600)?;
    Ok(png)
}
