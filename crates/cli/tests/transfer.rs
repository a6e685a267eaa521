//! End-to-end tests of `opsurf transfer`: a pose transferred to a relabelled copy through a
//! vertex map, the report and render, the pipeline map, and errors.

mod common;
use common::{opsurf, scratch};
use opsurf_mesh_io::generate::perturbed_icosphere;
use std::path::{Path, PathBuf};

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8")
}

/// Rest, pose (bend + stretch), a relabelled copy of the rest, its expected pose, and the map.
fn fixture(dir: &Path) -> [PathBuf; 5] {
    let rest = perturbed_icosphere(2, 0.1, 5);
    let n = rest.n_vertices();
    let pose_pos: Vec<[f64; 3]> =
        rest.positions().iter().map(|x| [x[0] + 0.15 * x[1] * x[1], 1.2 * x[1], x[2]]).collect();
    let pose = rest.with_positions(pose_pos.clone()).expect("finite");
    // Target vertex i is source vertex perm[i] = (7 i) mod n (n = 162 is coprime with 7).
    let perm: Vec<usize> = (0..n).map(|i| (7 * i) % n).collect();
    let mut inv = vec![0usize; n];
    for (i, &p) in perm.iter().enumerate() {
        inv[p] = i;
    }
    let faces: Vec<[u32; 3]> = rest.faces().iter().map(|f| f.map(|v| inv[v as usize] as u32)).collect();
    let target =
        opsurf_mesh_io::TriMesh::new(perm.iter().map(|&p| rest.positions()[p]).collect(), faces.clone())
            .expect("valid");
    let expected = target.with_positions(perm.iter().map(|&p| pose_pos[p]).collect()).expect("finite");
    let paths = ["rest.off", "pose.off", "target.off", "expected.off", "map.txt"].map(|f| dir.join(f));
    opsurf_mesh_io::write(&paths[0], &rest).expect("write");
    opsurf_mesh_io::write(&paths[1], &pose).expect("write");
    opsurf_mesh_io::write(&paths[2], &target).expect("write");
    opsurf_mesh_io::write(&paths[3], &expected).expect("write");
    let text: String = perm.iter().map(|p| format!("{p}\n")).collect();
    std::fs::write(&paths[4], text).expect("write map");
    paths
}

#[test]
fn transfer_through_a_vertex_map_reaches_the_expected_pose() {
    let dir = scratch("transfer_map");
    let [rest, pose, target, expected, map] = fixture(&dir);
    let (out, png, report) = (dir.join("out.ply"), dir.join("side.png"), dir.join("report.json"));
    let o = opsurf(&[
        "--quiet",
        "transfer",
        s(&rest),
        s(&pose),
        s(&target),
        "--out",
        s(&out),
        "--map",
        s(&map),
        "--k",
        "60",
        "--steps",
        "8",
        "--smooth",
        "1e-5",
        "--iterations",
        "400",
        "--expected",
        s(&expected),
        "--render",
        s(&png),
        "--report",
        s(&report),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json report on stdout");
    let rms = json["rms_over_sqrt_area"].as_f64().expect("rms");
    let rest_rms = json["rest_rms_over_sqrt_area"].as_f64().expect("rest rms");
    assert!(rms < 0.2 * rest_rms, "transferred {rms} vs rest {rest_rms}");
    assert_eq!(json["step_residuals"].as_array().map(Vec::len), Some(8));
    assert_eq!(json["integration"], "Stepped { steps: 8 }");
    assert_eq!(json["map"], "induced by the vertex map");
    let result = opsurf_mesh_io::read(&out).expect("the result reads back");
    assert_eq!(result.n_vertices(), 162);
    let png = std::fs::read(&png).expect("png");
    assert_eq!(&png[1..4], b"PNG");
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report file")).expect("json");
    assert_eq!(saved["rms_over_sqrt_area"], json["rms_over_sqrt_area"]);
}

#[test]
fn transfer_with_the_pipeline_map_runs_and_reports_it() {
    let dir = scratch("transfer_fmap");
    let [rest, pose, target, _, _] = fixture(&dir);
    let out = dir.join("out.off");
    let o = opsurf(&[
        "--quiet",
        "transfer",
        s(&rest),
        s(&pose),
        s(&target),
        "--out",
        s(&out),
        "--fmap",
        "--k",
        "20",
        "--iterations",
        "50",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json report");
    assert!(json["map"].as_str().is_some_and(|m| m.starts_with("opsurf fmap pipeline")), "{json}");
    // Without --steps: one linear transfer at the rest geometries.
    assert_eq!(json["integration"], "Linear");
    assert_eq!(json["step_residuals"].as_array().map(Vec::len), Some(1));
    assert!(out.is_file());
}

#[test]
fn transfer_errors_name_the_problem() {
    let dir = scratch("transfer_errors");
    let [rest, pose, target, _, map] = fixture(&dir);
    let out = dir.join("out.ply");
    // A pose with another connectivity.
    let o = opsurf(&["transfer", s(&rest), s(&target), s(&target), "--out", s(&out)]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("connectivity"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // A map entry out of range.
    let bad = dir.join("bad_map.txt");
    std::fs::write(&bad, std::fs::read_to_string(&map).expect("map").replacen("0\n", "999\n", 1))
        .expect("write");
    let o = opsurf(&["transfer", s(&rest), s(&pose), s(&target), "--out", s(&out), "--map", s(&bad)]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("out of range"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // k too large, zero steps, missing file.
    let o = opsurf(&["transfer", s(&rest), s(&pose), s(&target), "--out", s(&out), "--k", "500"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--k"));
    let o = opsurf(&["transfer", s(&rest), s(&pose), s(&target), "--out", s(&out), "--steps", "0"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--steps"));
    let o = opsurf(&["transfer", s(&rest), s(&dir.join("none.off")), s(&target), "--out", s(&out)]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("none.off"));
    assert!(!out.exists(), "nothing written on error");
}
