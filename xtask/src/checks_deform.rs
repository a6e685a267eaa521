//! `cargo xtask verify` group of the deformation operators (issue 6, thesis ch. 8, spec part 2
//! §4.6–4.7) on the Sumner cat and lion (`data/sequences/{cat_poses, lion_poses}`, lion pose k
//! was made by transferring cat pose k; ground truth `nonisometric/sumner_lion_cat/lion2cat.txt`):
//!
//! * **map inference** (§4.7): the functional map cat → lion from WKS descriptors (descriptor +
//!   Laplacian terms, `opsurf_reconstruct::deform::fit_with_deformations` with β = 0, which is
//!   `opsurf_fmap::fit`) and the same energy with the deformation commutativity terms of the 9
//!   corresponding pose pairs (`deform::displacement_operators`: `Φᵀ Δ_U Φ` of each pose's
//!   rigidly aligned displacement field, unit-area shapes). The term must at least halve both
//!   the flip rate (lion vertices mapped closer to the mirror image of their true cat vertex,
//!   mirror = reflection x → −x of the cat reference) and the mean geodesic error (heat method,
//!   / √area of the cat), at the fit and after the same ZoomOut. The finite unified differences
//!   `Φᵀ (S(X_pose) − W) Φ` are reported beside them (they fail here; see
//!   `displacement_operators`), with the commutativity residual of the ground-truth map for both;
//! * **deformation transfer** (§4.6) of the 9 cat poses to the lion reference through the
//!   functional map of the opsurf pipeline (`opsurf transfer`'s default, the non-isometric
//!   preset, between the rest shapes) and, as a control, through the map induced by
//!   `lion2cat.txt`, with `transfer_pose`'s defaults (one linear transfer of the rigidly
//!   aligned displacement at the rest geometries, k = 100, reduced recovery q = 60): vertex RMS
//!   after Procrustes / √area against the matching lion pose, compared with the rest lion
//!   (doing nothing). Both maps must beat doing nothing by 30 % on average, the opsurf map by
//!   10 % on every pose, and a 1 % perturbation of the opsurf map must change the transferred
//!   pose by less than 5 % of the rest error (stability: the default conjugation through the
//!   polar factor of C and the reduced-basis recovery; `C D C⁺` with the full-field CG recovery
//!   turned the lion into spikes). PNG renders (source pose, transferred through each map,
//!   expected) go to `target/deform/`.
//!
//! `OPSURF_DEFORM_POSES` (a comma-separated list such as `01,05`; default all 9) selects the
//! poses transferred, `OPSURF_DEFORM_STEPS=T` the stepped integration in T steps instead of
//! the linear transfer. `cargo xtask deform-checks` runs this group alone.

use crate::verify::Check;
use anyhow::{Context, Result, anyhow};
use faer::Mat;
use faer::sparse::SparseColMat;
use opsurf_fem_operators::{MassKind, face_areas, mass};
use opsurf_fmap::eval::{GroundTruth, SurfaceDistances, map_geodesic_errors};
use opsurf_fmap::{
    FunctionalMap, NoProgress, P2pMethod, PipelineConfig, PointMap, ShapeBasis, ZoomOutConfig, fmap_to_p2p,
    match_shapes, p2p_to_fmap, zoomout,
};
use opsurf_mesh_io::TriMesh;
use opsurf_reconstruct::deform::{
    DeformationFitConfig, Integration, PoseTransferOptions, descriptor_coefficients, displacement_operators,
    fit_with_deformations, transfer_pose,
};
use opsurf_shape_diff::Deformable;
use opsurf_shape_diff::deform::project;
use opsurf_spectral::descriptors::{WksSampling, wks_auto};
use opsurf_spectral::geodesic::HeatOptions;
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};
use opsurf_test_support::{Sequence, load_sequence};
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// Basis functions of the map-inference experiment (bases, descriptors) and of the fit.
const K_BASIS: usize = 60;
/// Size of the fitted map.
const K_FIT: usize = 30;
/// Relative weight β of the deformation terms checked, the library default (scan in
/// `DeformationFitConfig`'s docs; β = 1 and 100 are reported beside it).
const BETA: f64 = 10.0;
/// β of the reported run with the unified operators (their best in the scan {0.1, 1, 10} of
/// 2026-12-17: flip 0.446, mean error 0.377 against 0.454, 0.421 without the term).
const BETA_UNIFIED: f64 = 0.1;
/// Basis size of the transfer (the pipeline's ZoomOut ends at 100; the field basis of the
/// recovery is the default q = 60 of `PoseTransferOptions`).
const K_TRANSFER: usize = 100;
/// Relative size `‖E‖_F / ‖C‖_F` of the perturbation of the opsurf map in the stability check.
const PERTURBATION: f64 = 0.01;

fn area(mesh: &TriMesh) -> f64 {
    face_areas(mesh).iter().sum()
}

/// The mesh scaled by `s` about the origin.
fn scaled(mesh: &TriMesh, s: f64) -> Result<TriMesh> {
    Ok(mesh.with_positions(mesh.positions().iter().map(|p| p.map(|c| c * s)).collect())?)
}

/// The vertex nearest to the mirror image (x → −x) of every vertex.
fn mirror_map(mesh: &TriMesh) -> Vec<u32> {
    let p = mesh.positions();
    p.iter()
        .map(|q| {
            let r = [-q[0], q[1], q[2]];
            let mut best = (f64::INFINITY, 0u32);
            for (j, x) in p.iter().enumerate() {
                let d = (x[0] - r[0]).powi(2) + (x[1] - r[1]).powi(2) + (x[2] - r[2]).powi(2);
                if d < best.0 {
                    best = (d, j as u32);
                }
            }
            best.1
        })
        .collect()
}

/// The cat and lion sequences and `lion2cat`.
fn load_all(shared: &Path) -> Result<(Sequence, Sequence, Vec<u32>)> {
    let cat = load_sequence(shared, "cat_poses", "cat-reference")?;
    let lion = load_sequence(shared, "lion_poses", "lion-reference")?;
    let path = shared.join("data/nonisometric/sumner_lion_cat/lion2cat.txt");
    let map = opsurf_mesh_io::corres::read_dense_map(&path).with_context(|| format!("{}", path.display()))?;
    if map.len() != lion.reference.n_vertices() || cat.poses.len() != lion.poses.len() {
        return Err(anyhow!("lion2cat / pose counts do not fit the meshes"));
    }
    Ok((cat, lion, map))
}

/// `cargo xtask deform-checks`: this group alone, printed as `name  value  tolerance  pass  detail`.
pub(crate) fn run_alone() -> Result<()> {
    let shared =
        crate::shared::shared_dir().ok_or_else(|| anyhow!("no shared data (OPSURF_SHARED or ../shared)"))?;
    let t0 = Instant::now();
    let mut checks = Vec::new();
    deformation(&shared, &mut checks);
    let mut failed = 0;
    for c in &checks {
        failed += usize::from(!c.pass);
        #[allow(clippy::print_stdout)]
        {
            println!(
                "{}  {:.4e}  {:.1e}  {}  {}",
                c.name,
                c.value,
                c.tolerance,
                if c.pass { "ok" } else { "FAIL" },
                c.detail
            );
        }
    }
    eprintln!("deform-checks: {} checks, {failed} failed, {:.0} s", checks.len(), t0.elapsed().as_secs_f64());
    if failed > 0 {
        return Err(anyhow!("{failed} deformation checks failed"));
    }
    Ok(())
}

/// The group.
pub(crate) fn deformation(shared: &Path, checks: &mut Vec<Check>) {
    let (cat, lion, map) = match load_all(shared) {
        Ok(d) => d,
        Err(e) => {
            checks.push(Check::failed("deform: load cat / lion sequences", &e));
            return;
        }
    };
    let out_dir = match crate::shared::target_dir().map(|t| t.join("deform")) {
        Ok(d) => d,
        Err(e) => {
            checks.push(Check::failed("deform: target directory", &e));
            return;
        }
    };
    if let Err(e) = std::fs::create_dir_all(&out_dir) {
        checks.push(Check::failed("deform: create target/deform", &e.into()));
        return;
    }
    match inference(&cat, &lion, &map) {
        Ok(r) => {
            let detail = r.detail;
            for (stage, i) in [("fit", 0), ("after ZoomOut", 1)] {
                checks.push(Check::measured(
                    format!("deform/§4.7: flip rate with / without the deformation term, {stage} (ratio)"),
                    r.flip[i][1] / r.flip[i][0].max(1e-12),
                    0.5,
                    if i == 0 {
                        format!("flip {:.4} → {:.4}; {detail}", r.flip[i][0], r.flip[i][1])
                    } else {
                        format!("flip {:.4} → {:.4}", r.flip[i][0], r.flip[i][1])
                    },
                ));
                checks.push(Check::measured(
                    format!("deform/§4.7: mean geodesic error with / without the deformation term, {stage} (ratio)"),
                    r.error[i][1] / r.error[i][0].max(1e-12),
                    0.5,
                    format!("mean error {:.4} → {:.4}", r.error[i][0], r.error[i][1]),
                ));
            }
        }
        Err(e) => checks.push(Check::failed("deform/§4.7: map inference cat → lion", &e)),
    }
    match transfers(&cat, &lion, &map, &out_dir) {
        Ok(t) => {
            checks.push(Check::measured(
                "deform/§4.6: cat → lion transfer, induced map: mean RMS(transferred)/RMS(rest) over poses",
                t.induced,
                0.7,
                t.detail.clone(),
            ));
            checks.push(Check::measured(
                "deform/§4.6: cat → lion transfer, opsurf map: mean RMS(transferred)/RMS(rest) over poses",
                t.opsurf,
                0.7,
                t.detail,
            ));
            checks.push(Check::measured(
                "deform/§4.6: cat → lion transfer, opsurf map: worst RMS(transferred)/RMS(rest) of a pose",
                t.opsurf_worst,
                0.9,
                "every pose must come at least 10 % closer to the lion pose than the rest lion".to_string(),
            ));
            checks.push(Check::measured(
                "deform/§4.6: opsurf-map transfer, change under a 1 % perturbation of C / RMS(rest)",
                t.stability,
                0.05,
                format!("first pose; ‖E‖_F = {PERTURBATION} ‖C‖_F, pseudo-random"),
            ));
        }
        Err(e) => checks.push(Check::failed("deform/§4.6: cat → lion transfer", &e)),
    }
}

/// Results of the map-inference experiment: `[fit, after ZoomOut][without, with]` the
/// deformation term.
struct Inference {
    flip: [[f64; 2]; 2],
    error: [[f64; 2]; 2],
    detail: String,
}

/// `S − W` for two operators of one `Deformable` (same sparsity pattern).
fn difference(S: &SparseColMat<usize, f64>, W: &SparseColMat<usize, f64>) -> SparseColMat<usize, f64> {
    let vals = S.val().iter().zip(W.val()).map(|(a, b)| a - b).collect();
    SparseColMat::new(S.symbolic().to_owned().expect("pattern copy"), vals)
}

fn basis(mesh: &TriMesh, k: usize) -> Result<Basis> {
    Ok(laplacian_basis(mesh, k, MassKind::Galerkin, &EigsOptions::default())?.0)
}

fn slices(p: &[Vec<[f64; 3]>]) -> Vec<&[[f64; 3]]> {
    p.iter().map(Vec::as_slice).collect()
}

/// `Σ_p ‖C Y_p − X_p C‖²_F / Σ_p ‖X_p C‖²_F`.
fn commutativity(C: faer::MatRef<'_, f64>, ops: &[(Mat<f64>, Mat<f64>)]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (Y, X) in ops {
        num += (C * Y - X * C).squared_norm_l2();
        den += (X * C).squared_norm_l2();
    }
    num / den.max(f64::MIN_POSITIVE)
}

#[allow(clippy::too_many_lines)]
fn inference(cat: &Sequence, lion: &Sequence, map: &[u32]) -> Result<Inference> {
    let t0 = Instant::now();
    // Unit-area shapes: the operators scale like 1/area.
    let (s1, s2) = (1.0 / area(&cat.reference).sqrt(), 1.0 / area(&lion.reference).sqrt());
    let (m1, m2) = (scaled(&cat.reference, s1)?, scaled(&lion.reference, s2)?);
    let (b1, b2) = (basis(&m1, K_BASIS)?, basis(&m2, K_BASIS)?);
    let (A1, A2) = (mass(&m1, MassKind::Galerkin), mass(&m2, MassKind::Galerkin));
    let F1 = wks_auto(b1.evals(), b1.Phi(), 100, WksSampling::PyFm)?;
    let F2 = wks_auto(b2.evals(), b2.Phi(), 100, WksSampling::PyFm)?;
    let (Phi1, Phi2) = (b1.Phi().subcols(0, K_FIT), b2.Phi().subcols(0, K_FIT));
    let P1 = descriptor_coefficients(Phi1, A1.as_ref(), F1.as_ref())?;
    let P2 = descriptor_coefficients(Phi2, A2.as_ref(), F2.as_ref())?;
    let (d1, d2) = (Deformable::from_mesh(&m1)?, Deformable::from_mesh(&m2)?);
    let poses = |seq: &Sequence, s: f64| -> Vec<Vec<[f64; 3]>> {
        seq.poses.iter().map(|(_, m)| m.positions().iter().map(|p| p.map(|v| v * s)).collect()).collect()
    };
    let (pc, pl) = (poses(cat, s1), poses(lion, s2));
    let ops: Vec<(Mat<f64>, Mat<f64>)> = displacement_operators(&d1, Phi1, &slices(&pc))?
        .into_iter()
        .zip(displacement_operators(&d2, Phi2, &slices(&pl))?)
        .collect();
    let (W1, W2) = (d1.stiffness(), d2.stiffness());
    let mut unified = Vec::new();
    for (c, l) in pc.iter().zip(&pl) {
        let Y = project(&difference(&d1.unified(c)?, &W1), Phi1)?;
        let X = project(&difference(&d2.unified(l)?, &W2), Phi2)?;
        unified.push((Y, X));
    }
    let first = (b1.Phi()[(0, 0)] * b2.Phi()[(0, 0)]).signum();
    let sb1 = ShapeBasis::from_basis(&b1, A1.as_ref())?;
    let sb2 = ShapeBasis::from_basis(&b2, A2.as_ref())?;
    // How well the ground-truth map commutes with each kind of operator.
    let C_gt = p2p_to_fmap(&PointMap::new(map.to_vec(), m1.n_vertices())?, &sb1, &sb2, K_FIT, K_FIT)?;
    let mut parts = vec![format!(
        "ground-truth C commutativity: displacement Δ_U {:.3}, unified S − W {:.3}",
        commutativity(C_gt.C_12(), &ops),
        commutativity(C_gt.C_12(), &unified)
    )];
    eprintln!("deform: {}", parts[0]);
    let gt =
        GroundTruth::new((0..map.len() as u32).collect(), map.to_vec(), m2.n_vertices(), m1.n_vertices())?;
    let dist = SurfaceDistances::heat(&m1, &HeatOptions::default())?;
    let mirror = mirror_map(&m1);
    let mut flip = [[0.0; 2]; 2];
    let mut error = [[0.0; 2]; 2];
    // β = 0 and BETA with the displacement operators are checked; the others are reported.
    let runs = [
        ("Δ_U", 0.0, &ops),
        ("Δ_U", BETA, &ops),
        ("Δ_U", 1.0, &ops),
        ("Δ_U", 100.0, &ops),
        ("S − W", BETA_UNIFIED, &unified),
    ];
    for (slot, (kind, beta, set)) in runs.into_iter().enumerate() {
        let config = DeformationFitConfig { deformation_weight: beta, ..DeformationFitConfig::default() };
        let op_refs: Vec<_> = set.iter().map(|(Y, X)| (Y.as_ref(), X.as_ref())).collect();
        let (C, info) = fit_with_deformations(
            P1.as_ref(),
            P2.as_ref(),
            &b1.evals()[..K_FIT],
            &b2.evals()[..K_FIT],
            first,
            &op_refs,
            &config,
        )?;
        let fm = FunctionalMap::new(C)?;
        let T = fmap_to_p2p(&fm, &sb1, &sb2, P2pMethod::Standard)?;
        // The same ZoomOut after every fit.
        let zo = ZoomOutConfig { k_max: K_BASIS, step: 5, ..ZoomOutConfig::default() };
        let (_, Tz, _) = zoomout(&fm, &sb1, &sb2, &zo)?;
        let mut measured = [[0.0; 2]; 2];
        for (stage, map) in [&T, &Tz].into_iter().enumerate() {
            let sym = map_geodesic_errors(map, &gt, &dist, Some(mirror.as_slice()))?;
            let plain = map_geodesic_errors(map, &gt, &dist, None)?;
            measured[stage] = [sym.n_mirror_closer as f64 / sym.errors.len().max(1) as f64, plain.mean];
        }
        if slot < 2 {
            for stage in 0..2 {
                flip[stage][slot] = measured[stage][0];
                error[stage][slot] = measured[stage][1];
            }
        }
        parts.push(format!(
            "{kind}, β = {beta}: flip {:.4}, mean {:.4}, commutativity {:.3}; after ZoomOut {K_FIT}→{K_BASIS}: flip {:.4}, mean {:.4}",
            measured[0][0], measured[0][1], info.relative_commutativity, measured[1][0], measured[1][1]
        ));
        eprintln!("deform: {}", parts[parts.len() - 1]);
    }
    parts.push(format!("k = {K_FIT}, {} pose pairs, {:.1} s", ops.len(), t0.elapsed().as_secs_f64()));
    Ok(Inference { flip, error, detail: parts.join("; ") })
}

/// Procrustes RMS of `a` against `b` over √area(b).
fn normalised_rms(a: &[[f64; 3]], b: &TriMesh) -> Result<f64> {
    Ok(opsurf_reconstruct::procrustes(a, b.positions())?.rms / area(b).sqrt())
}

fn render(path: &Path, panels: &[(&str, &TriMesh)]) -> Result<()> {
    use opsurf_viz::{Camera, Coloring, Image, RenderOptions, Rgb, Scene};
    let options = RenderOptions {
        width: 360,
        height: 360,
        camera: Camera { azimuth_deg: 60.0, ..Camera::default() },
        ..RenderOptions::default()
    };
    let mut images = Vec::new();
    for (i, (title, mesh)) in panels.iter().enumerate() {
        let colour =
            if i == 0 || i + 1 == panels.len() { Rgb([190, 190, 200]) } else { Rgb([200, 170, 130]) };
        images.push(Scene::new(mesh, Coloring::Uniform(colour)).render(&options)?.with_title(
            title,
            2,
            Rgb::WHITE,
        )?);
    }
    Image::hstack(&images, 8, Rgb::WHITE)?.save_png(path)?;
    Ok(())
}

/// Results of the transfer experiment.
struct Transfers {
    /// Mean RMS(transferred) / RMS(rest) through the induced map.
    induced: f64,
    /// The same through the opsurf pipeline map.
    opsurf: f64,
    /// The largest per-pose ratio through the opsurf pipeline map.
    opsurf_worst: f64,
    /// Procrustes RMS between the transfers through C and C + E, over RMS(rest) (first pose).
    stability: f64,
    detail: String,
}

/// `C + E` with a deterministic pseudo-random E of `‖E‖_F = rel ‖C‖_F`.
fn perturbed(C: &Mat<f64>, rel: f64) -> Mat<f64> {
    let v = opsurf_test_support::rand_vec(C.nrows() * C.ncols(), 11);
    let E = Mat::from_fn(C.nrows(), C.ncols(), |i, j| v[i * C.ncols() + j]);
    C + faer::Scale(rel * C.norm_l2() / E.norm_l2().max(f64::MIN_POSITIVE)) * &E
}

#[allow(clippy::too_many_lines)]
fn transfers(cat: &Sequence, lion: &Sequence, map: &[u32], out_dir: &Path) -> Result<Transfers> {
    let t0 = Instant::now();
    let wanted: Option<Vec<String>> = match std::env::var("OPSURF_DEFORM_POSES") {
        Ok(s) if s.trim() == "all" => None,
        Ok(s) => Some(s.split(',').map(|p| p.trim().to_string()).collect()),
        Err(_) => None,
    };
    let k = K_TRANSFER;
    // Control: C induced by lion2cat, Galerkin bases.
    let (bM, bN) = (basis(&cat.reference, k)?, basis(&lion.reference, k)?);
    let A_N = mass(&lion.reference, MassKind::Galerkin);
    let APhi = A_N.as_ref() * bN.Phi();
    let PhiM = bM.Phi();
    let C_induced = Mat::from_fn(k, k, |a, b| {
        (0..map.len()).map(|i| APhi[(i, a)] * PhiM[(map[i] as usize, b)]).sum::<f64>()
    });
    // opsurf: the pipeline between the rest shapes (cat = shape 1, lion = shape 2: C_12 = C_MN),
    // with the settings for shapes of different species (`opsurf transfer`'s default).
    let res =
        match_shapes(&cat.reference, &lion.reference, &PipelineConfig::non_isometric(), &mut NoProgress)?;
    let C_pipe = res.C_12.C_12().submatrix(0, 0, k, k).to_owned();
    let maps = [
        ("induced", PhiM.to_owned(), bN.Phi().to_owned(), C_induced),
        (
            "opsurf",
            res.basis1.Phi().subcols(0, k).to_owned(),
            res.basis2.Phi().subcols(0, k).to_owned(),
            C_pipe,
        ),
    ];
    let options = PoseTransferOptions {
        integration: match std::env::var("OPSURF_DEFORM_STEPS").ok().and_then(|v| v.parse().ok()) {
            Some(steps) => Integration::Stepped { steps },
            None => Integration::Linear,
        },
        ..PoseTransferOptions::default()
    };
    let mut parts = Vec::new();
    let (mut ratios, mut ratios_opsurf) = (Vec::new(), Vec::new());
    let mut stability = None;
    for ((name_c, pose_c), (name_l, pose_l)) in cat.poses.iter().zip(&lion.poses) {
        let tag = name_c.trim_start_matches("cat-");
        if wanted.as_ref().is_some_and(|w| !w.iter().any(|p| p == tag)) {
            continue;
        }
        let rest_rms = normalised_rms(lion.reference.positions(), pose_l)?;
        let mut results = Vec::new();
        let mut line = format!("{name_l}: rest {rest_rms:.4}");
        for (label, PM, PN, C) in &maps {
            let t = Instant::now();
            let out = transfer_pose(
                &cat.reference,
                pose_c,
                &lion.reference,
                PM.as_ref(),
                PN.as_ref(),
                C.as_ref(),
                &options,
                |_, _| {},
            )?;
            let rms = normalised_rms(&out.positions, pose_l)?;
            if *label == "induced" {
                ratios.push(rms / rest_rms);
            } else {
                ratios_opsurf.push(rms / rest_rms);
            }
            let residuals: Vec<String> =
                out.steps.iter().map(|s| format!("{:.2}", s.relative_residual)).collect();
            let _ = write!(
                line,
                ", {label} {rms:.4} ({:.0} s; σ(C) ∈ [{:.1e}, {:.2}]; step residuals {})",
                t.elapsed().as_secs_f64(),
                out.map.sigma_min,
                out.map.sigma_max,
                residuals.join(" ")
            );
            if *label == "opsurf" && stability.is_none() {
                let Cp = perturbed(C, PERTURBATION);
                let outp = transfer_pose(
                    &cat.reference,
                    pose_c,
                    &lion.reference,
                    PM.as_ref(),
                    PN.as_ref(),
                    Cp.as_ref(),
                    &options,
                    |_, _| {},
                )?;
                let change = opsurf_reconstruct::procrustes(&outp.positions, &out.positions)?.rms
                    / area(pose_l).sqrt();
                let _ = write!(
                    line,
                    ", opsurf with C + E {:.4} (change {change:.2e})",
                    normalised_rms(&outp.positions, pose_l)?
                );
                stability = Some(change / rest_rms);
            }
            results.push((label, lion.reference.with_positions(out.positions)?));
        }
        let panels: Vec<(&str, &TriMesh)> = std::iter::once(("cat pose", pose_c))
            .chain(
                results
                    .iter()
                    .map(|(l, m)| (if **l == "induced" { "via lion2cat" } else { "via opsurf fmap" }, m)),
            )
            .chain(std::iter::once(("expected lion", pose_l)))
            .collect();
        render(&out_dir.join(format!("transfer_{tag}.png")), &panels)?;
        eprintln!("deform: {line}");
        parts.push(line);
    }
    if ratios.is_empty() {
        return Err(anyhow!("no pose selected (OPSURF_DEFORM_POSES)"));
    }
    let mean = |r: &[f64]| r.iter().sum::<f64>() / r.len().max(1) as f64;
    parts.push(format!(
        "k = {k}, {:?}, {:?}, {:?}, {:.0} s; renders in {}",
        options.integration,
        options.conjugation,
        options.recovery,
        t0.elapsed().as_secs_f64(),
        out_dir.display()
    ));
    Ok(Transfers {
        induced: mean(&ratios),
        opsurf: mean(&ratios_opsurf),
        opsurf_worst: ratios_opsurf.iter().copied().fold(0.0, f64::max),
        stability: stability.unwrap_or(f64::NAN),
        detail: parts.join("; "),
    })
}
