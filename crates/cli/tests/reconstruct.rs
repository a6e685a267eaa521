//! End-to-end tests of `opsurf reconstruct`: the operators of a deformed icosphere written by
//! `opsurf shape-diff` are turned back into the shape (thesis ch. 7, spec §3.10), and bad
//! operator directories give clear errors without writing a mesh.

mod common;
use common::{opsurf, scratch, stderr};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::icosphere;
use std::path::Path;

/// Basis size of the operators.
const K: usize = 20;

/// A smooth non-rigid deformation of the unit sphere: anisotropic stretch plus two bends.
fn deform(p: [f64; 3]) -> [f64; 3] {
    [1.3 * p[0] + 0.1 * p[1] * p[1], p[1] / 1.1, p[2] + 0.15 * p[0] * p[0]]
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 scratch path")
}

/// Writes `base.off` (icosphere, 162 vertices) and `target.off` (its deformation) to `dir`,
/// runs `opsurf shape-diff` into `dir/ops` and returns (base, target, offset t of the summary).
fn operators(dir: &Path) -> (TriMesh, TriMesh, f64) {
    let base = icosphere(2);
    let target = base.with_positions(base.positions().iter().map(|&p| deform(p)).collect()).expect("finite");
    opsurf_mesh_io::write(dir.join("base.off"), &base).expect("write base");
    opsurf_mesh_io::write(dir.join("target.off"), &target).expect("write target");
    let k = K.to_string();
    let out = opsurf(&[
        "-q",
        "shape-diff",
        path_str(&dir.join("base.off")),
        path_str(&dir.join("target.off")),
        "--k",
        &k,
        "--json",
        "--out",
        path_str(&dir.join("ops")),
    ]);
    assert!(out.status.success(), "shape-diff failed: {}", stderr(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("shape-diff json");
    let t = summary["offset_t"].as_f64().expect("offset_t in the shape-diff summary");
    (base, target, t)
}

/// `sqrt(mean_i |x_i − y_i|²)` after the best rigid alignment of x onto y, over sqrt(area of y).
fn rigid_rms(x: &[[f64; 3]], y: &TriMesh) -> f64 {
    let area: f64 = opsurf_fem_operators::face_areas(y).iter().sum();
    opsurf_reconstruct::procrustes(x, y.positions()).expect("procrustes").rms / area.sqrt()
}

#[test]
fn reconstruct_recovers_a_deformed_sphere_from_its_operators() {
    let dir = scratch("reconstruct_ok");
    let (base, target, t) = operators(&dir);
    let rec_path = dir.join("rec.ply");
    let t_arg = format!("{t:e}");
    let out = opsurf(&[
        "-q",
        "reconstruct",
        path_str(&dir.join("base.off")),
        "--operators",
        path_str(&dir.join("ops")),
        "--offset-t",
        &t_arg,
        "--out",
        path_str(&rec_path),
        "--json",
    ]);
    assert!(out.status.success(), "reconstruct failed: {}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json report");
    assert_eq!(report["shape"], "target");
    assert_eq!(report["k"], K);
    assert_eq!(report["n_vertices"], base.n_vertices());
    assert!((report["offset_t"].as_f64().expect("offset_t") - t).abs() <= 1e-12 * t);
    // Default schedule k/4, k/2, k; every level matches the four terms and lowers the energy.
    let levels = report["levels"].as_array().expect("levels");
    let ks: Vec<u64> = levels.iter().map(|l| l["k"].as_u64().expect("k")).collect();
    assert_eq!(ks, [5, 10, 20]);
    for l in levels {
        let (e0, e1) = (l["initial_cost"].as_f64().expect("cost"), l["final_cost"].as_f64().expect("cost"));
        let names: Vec<&str> = l["term_residuals"]
            .as_array()
            .expect("residuals")
            .iter()
            .map(|r| r[0].as_str().expect("name"))
            .collect();
        assert_eq!(names, ["area", "conformal", "area_offset", "conformal_offset"]);
        assert!(e1.is_finite() && e1 <= 1e-2 * e0, "level k = {}: energy {e0:e} -> {e1:e}", l["k"]);
    }
    // The first level starts at the base, far from the target.
    assert!(levels[0]["initial_cost"].as_f64().expect("cost") > 1e-3);
    // The written mesh: the base's connectivity, finite positions, much closer to the target
    // (modulo rigid motion, which the operators do not see) than the base is.
    let rec = opsurf_mesh_io::read(&rec_path).expect("the output mesh reads back");
    assert_eq!(rec.n_vertices(), base.n_vertices());
    assert_eq!(rec.faces(), base.faces());
    let (e_base, e_rec) = (rigid_rms(base.positions(), &target), rigid_rms(rec.positions(), &target));
    eprintln!("rigid-aligned rms / sqrt(area): base {e_base:.3e}, reconstruction {e_rec:.3e}");
    assert!(e_base > 0.03, "the deformation is not small: {e_base}");
    assert!(e_rec <= 0.1 * e_base, "reconstruction rms {e_rec:.3e} vs base {e_base:.3e}");
}

#[test]
fn reconstruct_bad_operators_give_clear_errors_and_no_output() {
    let dir = scratch("reconstruct_bad");
    operators(&dir);
    let ops = dir.join("ops");
    let run = |base: &Path, ops: &Path, out: &Path| {
        opsurf(&["-q", "reconstruct", path_str(base), "--operators", path_str(ops), "--out", path_str(out)])
    };
    // Operators of another base: the basis does not fit the mesh.
    let other = dir.join("other.off");
    opsurf_mesh_io::write(&other, &icosphere(1)).expect("write");
    let out_path = dir.join("wrong_base.ply");
    let res = run(&other, &ops, &out_path);
    assert!(!res.status.success());
    assert!(stderr(&res).contains("basis.npy has 162 rows but the base has 42 vertices"), "{}", stderr(&res));
    assert!(!out_path.exists(), "a mesh was written despite the error");
    // A truncated operator file names the file.
    let area = ops.join("target.area.npy");
    let bytes = std::fs::read(&area).expect("area operator");
    std::fs::write(&area, &bytes[..bytes.len() / 2]).expect("truncate");
    let out_path = dir.join("truncated.ply");
    let res = run(&dir.join("base.off"), &ops, &out_path);
    assert!(!res.status.success());
    assert!(stderr(&res).contains("target.area.npy"), "{}", stderr(&res));
    assert!(!out_path.exists(), "a mesh was written despite the error");
    // No operators at all.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).expect("mkdir");
    let out_path = dir.join("empty.ply");
    let res = run(&dir.join("base.off"), &empty, &out_path);
    assert!(!res.status.success());
    assert!(stderr(&res).contains("no <shape>.area.npy"), "{}", stderr(&res));
    assert!(!out_path.exists());
    // Nothing but the inputs and the operators is left in the scratch directory.
    let mut left: Vec<String> = std::fs::read_dir(&dir)
        .expect("scratch")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["base.off", "empty", "ops", "other.off", "target.off"]);
}
