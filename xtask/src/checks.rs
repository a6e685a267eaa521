//! The reference checks of `cargo xtask verify`, one group per kind of result.
//!
//! A group appends its [`Check`]s; a file that is missing or fails to load becomes a failed
//! check naming the file, so the table always shows what could not be verified.

use crate::verify::Check;
use anyhow::{Context, Result};
use faer::sparse::SparseColMat;
use opsurf_fem_operators::{MassKind, RobustOptions, mass, robust_operators, stiffness};
use opsurf_test_support::{OPERATOR_REFERENCES, OPERATOR_TOLERANCE, ReferenceOperator, sparse_max_rel_diff};
use std::path::{Path, PathBuf};

/// A named group of checks run against the shared directory.
pub(crate) struct Group {
    /// Shown while the group runs.
    pub(crate) name: &'static str,
    /// Appends the group's checks.
    pub(crate) run: fn(&Path, &mut Vec<Check>),
}

/// Every group, in pipeline order.
pub(crate) const GROUPS: &[Group] = &[
    Group { name: "every shared mesh loads with the counts of data/PROVENANCE.md", run: meshes_load },
    Group { name: "operators vs libigl (reference/*/*.mtx)", run: operators },
    Group { name: "eigenvalues vs LAPACK / ARPACK (reference/*/*.json)", run: eigenvalues },
    Group {
        name: "HKS / WKS vs pyFM, heat geodesics vs potpourri3d and exact (tosca_cat0_5k)",
        run: cat0_fields,
    },
    Group { name: "fmap pipeline: cat0 matched to itself", run: crate::checks_fmap::fmap_pipeline },
    Group {
        name: "learning: weights, stable subspace, held-out geodesic errors (ch. 5)",
        run: crate::checks_learning::learning,
    },
    Group {
        name: "vector-field flow: cat0→cat1 map improvement and remeshed comparison (§6.7b)",
        run: crate::checks_flow::flow_checks,
    },
    Group {
        name: "shape differences of the pose sequences (k = 100, intrinsic + offset)",
        run: crate::checks_shape_diff::sequences,
    },
    Group {
        name: "reconstruct: full-basis recovery on the sequences",
        run: crate::checks_reconstruct::full_basis,
    },
    Group {
        name: "deformations: cat/lion map inference (§4.7) and pose transfer (§4.6)",
        run: crate::checks_deform::deformation,
    },
];

/// Groups that run only with `OPSURF_VERIFY_EXTENDED=1`: they need well over the per-group time
/// budget of CI, or check results that do not yet meet their goal (their failures are findings
/// to report, not regressions).
pub(crate) const EXTENDED_GROUPS: &[Group] = &[Group {
    name: "fmap pipeline: TOSCA and gorilla pairs (thresholds, pyFM when recorded)",
    run: crate::checks_fmap::fmap_families,
}];

/// An inclusive range of counts.
type Range = (usize, usize);

/// Expected `(vertices, faces)` ranges of the shared meshes, transcribed from
/// `data/PROVENANCE.md`: `(folder, file-name prefix, vertex range, face range)`.
const PROVENANCE_COUNTS: &[(&str, &str, Range, Range)] = &[
    ("data/tosca/hires", "cat", (27_894, 27_894), (55_712, 55_712)),
    ("data/tosca/hires", "michael", (52_565, 52_565), (105_032, 105_032)),
    ("data/tosca/remeshed_5k", "", (4_999, 5_002), (9_994, 10_000)),
    ("data/nonisometric/tosca_gorilla_human_5k", "", (5_000, 5_000), (9_996, 9_996)),
    ("data/sequences/cat_poses", "", (7_207, 7_207), (14_410, 14_410)),
    ("data/sequences/lion_poses", "", (5_000, 5_000), (9_996, 9_996)),
    ("data/sequences/horse_gallop", "", (8_431, 8_431), (16_843, 16_843)),
    ("data/large", "igea", (134_345, 134_345), (268_686, 268_686)),
];

/// Mesh files (by extension) under `dir`, recursively, sorted.
fn mesh_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else if path
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| opsurf_mesh_io::Format::from_extension(e).is_some())
            {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

fn distance(x: usize, (lo, hi): Range) -> usize {
    if x < lo { lo - x } else { x.saturating_sub(hi) }
}

fn meshes_load(shared: &Path, checks: &mut Vec<Check>) {
    let files = mesh_files(&shared.join("data"));
    if files.is_empty() {
        checks.push(Check::failed(
            "load data/**",
            &anyhow::anyhow!("no mesh files under {}", shared.join("data").display()),
        ));
    }
    for path in files {
        let rel = path.strip_prefix(shared).unwrap_or(&path);
        let name = format!("load {}", rel.display());
        let folder = rel.parent().map(|p| p.to_string_lossy().replace('\\', "/")).unwrap_or_default();
        let file = rel.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        let expected =
            PROVENANCE_COUNTS.iter().find(|(dir, prefix, _, _)| *dir == folder && file.starts_with(prefix));
        match opsurf_mesh_io::read(&path) {
            Err(e) => checks.push(Check::failed(name, &anyhow::Error::new(e))),
            Ok(mesh) => {
                let (nv, nf) = (mesh.n_vertices(), mesh.n_faces());
                match expected {
                    Some(&(_, _, v_range, f_range)) => {
                        let off = distance(nv, v_range) + distance(nf, f_range);
                        #[allow(clippy::cast_precision_loss)]
                        checks.push(Check::measured(
                            name,
                            off as f64,
                            0.0,
                            format!("{nv} vertices, {nf} faces"),
                        ));
                    }
                    None => checks.push(Check::failed(
                        name,
                        &anyhow::anyhow!(
                            "{nv} vertices, {nf} faces, but no counts listed for it in PROVENANCE.md"
                        ),
                    )),
                }
            }
        }
    }
}

/// All stored entries of a sparse matrix as `(row, column, value)`.
pub(crate) fn triplets(M: &SparseColMat<usize, f64>) -> Vec<(usize, usize, f64)> {
    let M = M.as_ref();
    let mut out = Vec::with_capacity(M.compute_nnz());
    for j in 0..M.ncols() {
        for (i, &v) in M.row_idx_of_col(j).zip(M.val_of_col(j)) {
            out.push((i, j, v));
        }
    }
    out
}

fn operator_check(shared: &Path, mesh: &str, matrix: &str, operator: ReferenceOperator) -> Result<Check> {
    let mesh_path = shared.join(mesh);
    let mesh =
        opsurf_mesh_io::read(&mesh_path).with_context(|| format!("loading {}", mesh_path.display()))?;
    let reference =
        opsurf_mesh_io::mtx::read_mtx(shared.join(matrix)).with_context(|| format!("loading {matrix}"))?;
    let n = mesh.n_vertices();
    if (reference.n_rows, reference.n_cols) != (n, n) {
        anyhow::bail!("{matrix} is {} × {}, the mesh has {n} vertices", reference.n_rows, reference.n_cols);
    }
    let ours = match operator {
        ReferenceOperator::Stiffness => stiffness(&mesh),
        ReferenceOperator::MassLumped => mass(&mesh, MassKind::Lumped),
        ReferenceOperator::MassVoronoi => mass(&mesh, MassKind::Voronoi),
        ReferenceOperator::MassGalerkin => mass(&mesh, MassKind::Galerkin),
        ReferenceOperator::RobustStiffness => robust(&mesh)?.0,
        ReferenceOperator::RobustMass => robust(&mesh)?.1,
    };
    let (diff, (i, j)) = sparse_max_rel_diff(triplets(&ours), reference.full_triplets());
    Ok(Check::measured(
        operator_name(operator, matrix),
        diff,
        OPERATOR_TOLERANCE,
        format!("max |ours − ref| / max |ref|, worst entry ({i}, {j})"),
    ))
}

/// robust-laplacian's `mesh_laplacian` with its defaults: mollification 1e-5, lumped mass.
fn robust(mesh: &opsurf_mesh_io::TriMesh) -> Result<(SparseColMat<usize, f64>, SparseColMat<usize, f64>)> {
    let (W, A, _) = robust_operators(mesh, MassKind::Lumped, &RobustOptions::default())?;
    Ok((W, A))
}

fn operator_name(operator: ReferenceOperator, matrix: &str) -> String {
    let ours = match operator {
        ReferenceOperator::Stiffness => "W",
        ReferenceOperator::MassLumped => "A lumped",
        ReferenceOperator::MassVoronoi => "A voronoi",
        ReferenceOperator::MassGalerkin => "A galerkin",
        ReferenceOperator::RobustStiffness => "robust W",
        ReferenceOperator::RobustMass => "robust A",
    };
    format!("{ours} vs {}", matrix.trim_start_matches("reference/"))
}

fn operators(shared: &Path, checks: &mut Vec<Check>) {
    for r in OPERATOR_REFERENCES {
        match operator_check(shared, r.mesh, r.matrix, r.operator) {
            Ok(check) => checks.push(check),
            Err(e) => checks.push(Check::failed(operator_name(r.operator, r.matrix), &e)),
        }
    }
}

/// Stored eigenvalue sets: `(mesh, json file, JSON pointer, mass)`. The tolerance is
/// [`EIGENVALUE_TOLERANCE`] for all of them (the references are LAPACK, or ARPACK at tol = 0).
const EIGENVALUE_REFERENCES: &[(&str, &str, &str, MassKind)] = &[
    (
        "reference/torus_5k/mesh_5k.off",
        "reference/torus_5k/eigenvalues.json",
        "/eigenvalues/cotan_lumped_dense",
        MassKind::Lumped,
    ),
    (
        "reference/torus_5k/mesh_5k.off",
        "reference/torus_5k/eigenvalues.json",
        "/eigenvalues/cotan_lumped_arpack",
        MassKind::Lumped,
    ),
    (
        "reference/torus_5k/mesh_5k.off",
        "reference/torus_5k/eigenvalues.json",
        "/eigenvalues/cotan_fem_arpack",
        MassKind::Galerkin,
    ),
    (
        "reference/torus_5k/mesh_5k.off",
        "reference/torus_5k/eigenvalues.json",
        "/eigenvalues/cotan_voronoi_arpack",
        MassKind::Voronoi,
    ),
    (
        "data/tosca/remeshed_5k/cat0.off",
        "reference/tosca_cat0_5k/reference.json",
        "/eigen/barycentric/eigenvalues",
        MassKind::Lumped,
    ),
    (
        "data/tosca/remeshed_5k/cat0.off",
        "reference/tosca_cat0_5k/reference.json",
        "/eigen/full/eigenvalues",
        MassKind::Galerkin,
    ),
];

/// Relative tolerance of the eigenvalue checks.
const EIGENVALUE_TOLERANCE: f64 = 1e-9;

/// `max(|λ_1| / λ_2^ref, max_{i ≥ 2} |λ_i − λ_i^ref| / |λ_i^ref|)`: relative agreement of the
/// non-null eigenvalues, and the null one measured against the first non-null reference.
fn eigenvalue_error(ours: &[f64], reference: &[f64]) -> (f64, usize) {
    let mut worst = (ours[0].abs() / reference[1].abs(), 0);
    for i in 1..reference.len() {
        let e = (ours[i] - reference[i]).abs() / reference[i].abs();
        if e > worst.0 || e.is_nan() {
            worst = (e, i);
        }
    }
    worst
}

fn eigenvalue_check(shared: &Path, mesh: &str, file: &str, pointer: &str, kind: MassKind) -> Result<Check> {
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(shared.join(file)).with_context(|| format!("reading {file}"))?,
    )
    .with_context(|| format!("parsing {file}"))?;
    let reference: Vec<f64> = json
        .pointer(pointer)
        .and_then(serde_json::Value::as_array)
        .with_context(|| format!("{file} has no array at {pointer}"))?
        .iter()
        .map(|v| v.as_f64().context("non-numeric eigenvalue"))
        .collect::<Result<_>>()?;
    if reference.len() < 2 {
        anyhow::bail!("{file}{pointer} holds {} eigenvalues, need at least 2", reference.len());
    }
    let mesh_path = shared.join(mesh);
    let mesh =
        opsurf_mesh_io::read(&mesh_path).with_context(|| format!("loading {}", mesh_path.display()))?;
    let (basis, info) = opsurf_spectral::laplacian_basis(
        &mesh,
        reference.len(),
        kind,
        &opsurf_spectral::EigsOptions::default(),
    )
    .context("eigensolver")?;
    let (e, i) = eigenvalue_error(&basis.Lambda, &reference);
    Ok(Check::measured(
        eigen_name(file, pointer),
        e,
        EIGENVALUE_TOLERANCE,
        format!(
            "k = {}, worst pair {i}: {:.12e} vs {:.12e}; {:.2} s",
            reference.len(),
            basis.Lambda[i],
            reference[i],
            info.timings.total
        ),
    ))
}

fn eigen_name(file: &str, pointer: &str) -> String {
    let case = file.trim_start_matches("reference/").split('/').next().unwrap_or(file);
    format!("eigenvalues {case}{pointer}")
}

fn eigenvalues(shared: &Path, checks: &mut Vec<Check>) {
    for &(mesh, file, pointer, kind) in EIGENVALUE_REFERENCES {
        match eigenvalue_check(shared, mesh, file, pointer, kind) {
            Ok(check) => checks.push(check),
            Err(e) => checks.push(Check::failed(eigen_name(file, pointer), &e)),
        }
    }
}

/// `max |ours − ref| / max |ref|` over row-major arrays of the same shape, and the worst index.
fn max_rel_diff(ours: &[f64], reference: &[f64]) -> (f64, usize) {
    let scale = reference.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let (worst, e) = ours
        .iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .enumerate()
        .fold((0, 0.0_f64), |(wi, we), (i, e)| if e > we || e.is_nan() { (i, e) } else { (wi, we) });
    (e / scale, worst)
}

/// Per-vertex fields on TOSCA cat0 (5k) against the stored peer outputs.
fn cat0_field_checks(shared: &Path, checks: &mut Vec<Check>) -> Result<()> {
    use opsurf_spectral::descriptors::{WksSampling, hks_auto, wks_auto};
    use opsurf_spectral::geodesic::{HeatGeodesics, HeatOptions};
    let dir = shared.join("reference").join("tosca_cat0_5k");
    let mesh_path = shared.join("data/tosca/remeshed_5k/cat0.off");
    let mesh =
        opsurf_mesh_io::read(&mesh_path).with_context(|| format!("loading {}", mesh_path.display()))?;
    let load =
        |name: &str| opsurf_mesh_io::npy::read_npy(dir.join(name)).with_context(|| format!("loading {name}"));
    let row_major = |M: faer::MatRef<'_, f64>| -> Vec<f64> {
        (0..M.nrows()).flat_map(|i| (0..M.ncols()).map(move |j| M[(i, j)])).collect()
    };
    let (basis, _) = opsurf_spectral::laplacian_basis(
        &mesh,
        100,
        MassKind::Lumped,
        &opsurf_spectral::EigsOptions::default(),
    )
    .context("eigensolver")?;
    for (name, file, D) in [
        (
            "HKS (100 times, k = 100) vs pyFM mesh_HKS",
            "pyfm_hks_T100_k100.npy",
            hks_auto(&basis.Lambda, basis.Phi(), 100),
        ),
        (
            "WKS (100 energies, k = 100) vs pyFM mesh_WKS",
            "pyfm_wks_E100_k100.npy",
            wks_auto(&basis.Lambda, basis.Phi(), 100, WksSampling::PyFm),
        ),
    ] {
        let check = (|| -> Result<Check> {
            let D = D.context("descriptors")?;
            let reference = load(file)?;
            if reference.shape != [D.nrows(), D.ncols()] {
                anyhow::bail!("{file} is {:?}, ours {} × {}", reference.shape, D.nrows(), D.ncols());
            }
            let (e, at) = max_rel_diff(&row_major(D.as_ref()), &reference.data);
            Ok(Check::measured(
                name,
                e,
                1e-6,
                format!("max |ours − ref| / max |ref|, worst at vertex {}", at / D.ncols()),
            ))
        })();
        checks.push(check.unwrap_or_else(|e| Check::failed(name, &e)));
    }
    let name = "heat geodesics from v0 (potpourri3d settings) vs potpourri3d";
    let check = (|| -> Result<Check> {
        let d = HeatGeodesics::new(&mesh, &HeatOptions::potpourri3d(1.0, true))?.distance(&[0])?;
        let (e, at) = max_rel_diff(&d, &load("geodesic_heat_from_v0.npy")?.data);
        Ok(Check::measured(name, e, 1e-6, format!("max |ours − ref| / max |ref|, worst vertex {at}")))
    })();
    checks.push(check.unwrap_or_else(|e| Check::failed(name, &e)));
    // The heat method is a smoothed distance: against exact polyhedral distances (MMP) it is
    // accurate to a few percent of the largest distance, and potpourri3d itself is at 2.6%.
    let name = "heat geodesics from v0 (defaults) vs exact MMP (method bias)";
    let check = (|| -> Result<Check> {
        let d = HeatGeodesics::new(&mesh, &HeatOptions::default())?.distance(&[0])?;
        let (e, at) = max_rel_diff(&d, &load("geodesic_exact_from_v0.npy")?.data);
        Ok(Check::measured(name, e, 0.03, format!("max |ours − exact| / max exact, worst vertex {at}")))
    })();
    checks.push(check.unwrap_or_else(|e| Check::failed(name, &e)));
    let name = "exact geodesics from v0 (MMP) vs pygeodesic";
    let check = (|| -> Result<Check> {
        let (d, _) = opsurf_spectral::geodesic::exact::exact_geodesic_distances(&mesh, &[0], None)?;
        let (e, at) = max_rel_diff(&d, &load("geodesic_exact_from_v0.npy")?.data);
        Ok(Check::measured(
            name,
            e,
            EXACT_GEODESIC_TOLERANCE,
            format!("max |ours − ref| / max |ref|, worst vertex {at}"),
        ))
    })();
    checks.push(check.unwrap_or_else(|e| Check::failed(name, &e)));
    Ok(())
}

/// Exact polyhedral distances agree up to rounding (both are exact algorithms).
const EXACT_GEODESIC_TOLERANCE: f64 = 1e-9;

fn cat0_fields(shared: &Path, checks: &mut Vec<Check>) {
    if let Err(e) = cat0_field_checks(shared, checks) {
        checks.push(Check::failed("tosca_cat0_5k fields", &e));
    }
}
