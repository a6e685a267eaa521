//! End-to-end tests of `opsurf shape-diff`: files written, their contents, and errors.

mod common;
use common::{opsurf, scratch};
use opsurf_mesh_io::generate::perturbed_icosphere;

#[test]
fn shape_diff_writes_operators_shape_space_and_plot() {
    let dir = scratch("shape_diff");
    let base = perturbed_icosphere(2, 0.05, 3);
    let mut paths = Vec::new();
    for (i, s) in [1.0, 1.1, 1.3].iter().enumerate() {
        let m = base
            .with_positions(base.positions().iter().map(|p| [s * p[0], p[1] / s, p[2]]).collect())
            .expect("finite");
        let path = dir.join(format!("pose-{i}.off"));
        opsurf_mesh_io::write(&path, &m).expect("write");
        paths.push(path.to_str().expect("utf-8").to_owned());
    }
    let out_dir = dir.join("out");
    let mut args = vec!["shape-diff", paths[0].as_str()];
    args.extend(paths.iter().map(String::as_str));
    args.extend(["--k", "12", "--json", "--out", out_dir.to_str().expect("utf-8")]);
    let out = opsurf(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json summary");
    assert_eq!(json["k"], 12);
    assert_eq!(json["pca_intrinsic"].as_array().map(Vec::len), Some(3));
    // The base against itself: V = I.
    let V = opsurf_mesh_io::npy::read_npy(out_dir.join("pose-0.area.npy")).expect("V");
    assert_eq!((V.n_rows(), V.n_cols()), (12, 12));
    for i in 0..12 {
        for j in 0..12 {
            let e = if i == j { 1.0 } else { 0.0 };
            assert!((V.get(i, j).expect("entry") - e).abs() < 1e-9);
        }
    }
    for f in [
        "pose-2.conformal.npy",
        "pose-2.conformal_l2_offset.npy",
        "basis.npy",
        "shape_space.csv",
        "shape_space.png",
    ] {
        assert!(out_dir.join(f).is_file(), "{f} missing");
    }
    let png = std::fs::read(out_dir.join("shape_space.png")).expect("png");
    assert_eq!(&png[1..4], b"PNG");
    // Errors: different connectivity, k too large.
    let other = dir.join("other.off");
    opsurf_mesh_io::write(&other, &perturbed_icosphere(1, 0.05, 3)).expect("write");
    let bad = opsurf(&[
        "shape-diff",
        &paths[0],
        other.to_str().expect("utf-8"),
        &paths[1],
        "--out",
        out_dir.to_str().expect("utf-8"),
    ]);
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("fixed connectivity"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
    let big = opsurf(&[
        "shape-diff",
        &paths[0],
        &paths[1],
        &paths[2],
        "--k",
        "100000",
        "--out",
        out_dir.to_str().expect("utf-8"),
    ]);
    assert!(!big.status.success());
    assert!(String::from_utf8_lossy(&big.stderr).contains("basis functions k"));
}
