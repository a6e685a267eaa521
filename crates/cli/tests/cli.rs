//! End-to-end tests of the `opsurf` binary: real processes, real files, exit codes and messages.

mod common;
use common::{opsurf, scratch, stderr};
use std::path::PathBuf;

#[test]
fn generate_writes_readable_meshes_in_every_format() {
    let dir = scratch("generate");
    for (shape, args, n_vertices, n_faces) in [
        ("icosphere", vec!["--level", "2"], 162, 320),
        ("torus", vec!["--n-major", "12", "--n-minor", "8"], 96, 192),
        ("grid", vec!["--nx", "3", "--ny", "2", "--zigzag"], 12, 12),
    ] {
        for ext in ["off", "obj", "ply", "gltf", "glb"] {
            let path = dir.join(format!("{shape}.{ext}"));
            let path_str = path.to_str().expect("utf-8 path");
            let mut full = vec!["generate", shape];
            full.extend(args.iter().copied());
            full.extend(["--out", path_str]);
            let out = opsurf(&full);
            assert!(out.status.success(), "{shape}.{ext}: {}", stderr(&out));
            assert!(
                stderr(&out).contains(&format!("{n_vertices} vertices, {n_faces} faces")),
                "{}",
                stderr(&out)
            );
            let mesh = opsurf_mesh_io::read(&path).expect("the written mesh reads back");
            assert_eq!((mesh.n_vertices(), mesh.n_faces()), (n_vertices, n_faces), "{shape}.{ext}");
        }
    }
}

#[test]
fn the_shipped_torus_is_what_generate_writes() {
    let dir = scratch("shipped");
    let path = dir.join("torus.off");
    let out = opsurf(&["generate", "torus", "--quiet", "--out", path.to_str().expect("utf-8 path")]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(out.stderr.is_empty(), "--quiet prints nothing: {}", stderr(&out));
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/meshes/torus.off");
    assert_eq!(std::fs::read(&path).expect("generated"), std::fs::read(shipped).expect("shipped"));
}

#[test]
fn bad_input_is_an_error_with_exit_code_1() {
    let dir = scratch("errors");
    let off = dir.join("x.off");
    let off = off.to_str().expect("utf-8 path");
    for (args, message) in [
        (vec!["generate", "torus", "--n-major", "2", "--out", off], "at least 3, got 2 × 24"),
        (vec!["generate", "torus", "--minor=-1", "--out", off], "--minor must be a positive finite number"),
        (
            vec!["generate", "torus", "--major", "NaN", "--out", off],
            "--major must be a positive finite number",
        ),
        (vec!["generate", "icosphere", "--level", "12", "--out", off], "--level 12 is too fine"),
        (vec!["generate", "grid", "--nx", "0", "--out", off], "at least 1, got 0 × 16"),
        (vec!["generate", "icosphere"], "missing --out FILE"),
        (vec!["generate", "icosphere", "--out", "sphere.xyz"], "unknown mesh format"),
        (vec!["generate", "cube", "--out", off], "unrecognized subcommand"),
        (vec!["frobnicate"], "unrecognized subcommand"),
    ] {
        let out = opsurf(&args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = stderr(&out);
        assert!(err.starts_with("error: "), "{args:?}: {err}");
        assert!(err.contains(message), "{args:?}: {err}");
    }
}

fn repo(path: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(path)
        .to_str()
        .expect("utf-8 path")
        .to_owned()
}

/// The value of `key` in `opsurf info`'s text output.
fn field(text: &str, key: &str) -> String {
    text.lines()
        .find_map(|l| {
            l.strip_prefix(key).filter(|rest| rest.starts_with(' ')).map(|rest| rest.trim().to_owned())
        })
        .unwrap_or_else(|| panic!("no field {key:?} in\n{text}"))
}

#[test]
fn info_reports_the_shipped_torus() {
    let out = opsurf(&["info", &repo("data/meshes/torus.off")]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).expect("utf-8");
    assert_eq!(field(&text, "vertices"), "1152");
    assert_eq!(field(&text, "faces"), "2304");
    assert_eq!(field(&text, "edges"), "3456");
    assert_eq!(field(&text, "components"), "1");
    assert_eq!(field(&text, "closed"), "yes");
    assert_eq!(field(&text, "genus"), "1");
    assert_eq!(field(&text, "euler char."), "0");
    assert_eq!(field(&text, "manifold"), "yes");
    assert_eq!(field(&text, "oriented"), "yes");
    // The inscribed polyhedron's area is a little below the smooth torus' 4π²Rr.
    let area: f64 = field(&text, "area").parse().expect("area is a number");
    let smooth = 4.0 * std::f64::consts::PI.powi(2) * 1.0 * 0.4;
    assert!(area < smooth && area > 0.99 * smooth, "area {area} vs {smooth}");
}

#[test]
fn info_json_is_the_report() {
    let dir = scratch("info_json");
    let grid = dir.join("grid.obj");
    let grid = grid.to_str().expect("utf-8 path");
    let out = opsurf(&["generate", "grid", "--nx", "4", "--ny", "3", "--width", "2", "--out", grid]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = opsurf(&["info", grid, "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    assert_eq!(json["file"], grid);
    let r = &json["report"];
    assert_eq!(r["n_vertices"], 20);
    assert_eq!(r["n_faces"], 24);
    assert_eq!(r["n_boundary_edges"], 14);
    assert_eq!(r["boundary_loops"].as_array().map(Vec::len), Some(1));
    assert_eq!(r["genus"], serde_json::Value::Null, "a disk with boundary has no closed genus");
    assert_eq!(r["euler_characteristic"], 1);
    assert!((r["total_area"].as_f64().expect("area") - 2.0).abs() < 1e-12);
    assert_eq!(r["bounding_box"], serde_json::json!([[0.0, 0.0, 0.0], [2.0, 1.0, 0.0]]));
    // The text report of the same mesh agrees.
    let text = String::from_utf8(opsurf(&["info", grid]).stdout).expect("utf-8");
    assert_eq!(field(&text, "boundaries"), "1 loop(s), 14 boundary edge(s)");
    assert!(field(&text, "genus").starts_with('-'));
}

#[test]
fn info_names_the_problem_in_broken_files() {
    for (file, message) in [
        ("data/broken/index_out_of_range.off", "face 0 refers to vertex 3"),
        ("data/broken/nan_coordinate.obj", "non-finite coordinate"),
        ("data/broken/truncated.ply", "end of file"),
        ("data/broken/no_such_file.off", "no_such_file.off"),
    ] {
        let out = opsurf(&["info", &repo(file)]);
        assert_eq!(out.status.code(), Some(1), "{file}");
        let err = stderr(&out);
        assert!(err.starts_with("error: cannot read the mesh: "), "{file}: {err}");
        assert!(err.contains(message), "{file}: {err}");
        assert!(out.stdout.is_empty(), "{file}: nothing on stdout");
    }
}

#[test]
fn basis_of_the_unit_sphere_has_the_spherical_harmonics_spectrum() {
    let dir = scratch("basis");
    let sphere = dir.join("sphere.ply");
    let sphere = sphere.to_str().expect("utf-8 path");
    let phi = dir.join("sphere.npy");
    let phi = phi.to_str().expect("utf-8 path");
    assert!(opsurf(&["generate", "icosphere", "--level", "3", "--out", sphere]).status.success());
    let out = opsurf(&["basis", sphere, "-k", "9", "--mass", "galerkin", "--out", phi, "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    assert_eq!((json["k"].as_u64(), json["n_vertices"].as_u64()), (Some(9), Some(642)));
    assert_eq!(json["mass"], "galerkin");
    let evals: Vec<f64> =
        json["evals"].as_array().expect("evals").iter().map(|v| v.as_f64().expect("f64")).collect();
    // l(l+1) with multiplicity 2l+1: 0, 2 (×3), 6 (×5), within the discretisation error.
    assert!(evals[0].abs() < 1e-8, "{evals:?}");
    for (i, expected) in [(1, 2.0), (2, 2.0), (3, 2.0), (4, 6.0), (5, 6.0), (6, 6.0), (7, 6.0), (8, 6.0)] {
        assert!((evals[i] - expected).abs() < 0.02 * expected, "λ_{i} = {} vs {expected}", evals[i]);
    }
    // The files hold the same Λ and an A-orthonormal Φ.
    let evals_file = opsurf_mesh_io::npy::read_npy(dir.join("sphere.evals.npy")).expect("Λ file");
    // (serde_json's default float parsing may differ from the file in the last bit.)
    assert_eq!(evals_file.data.len(), evals.len());
    for (a, b) in evals_file.data.iter().zip(&evals) {
        assert!((a - b).abs() <= 1e-15 * b.abs(), "{a} vs {b}");
    }
    let Phi = opsurf_mesh_io::npy::read_npy(phi).expect("Φ file");
    assert_eq!(Phi.shape, vec![642, 9]);
    let mesh = opsurf_mesh_io::read(sphere).expect("sphere");
    let A = opsurf_fem_operators::mass(&mesh, opsurf_fem_operators::MassKind::Galerkin);
    let A = A.as_ref();
    for a in 0..9 {
        for b in 0..9 {
            let mut dot = 0.0;
            for j in 0..642 {
                for (i, &v) in A.row_idx_of_col(j).zip(A.val_of_col(j)) {
                    dot += Phi.data[i * 9 + a] * v * Phi.data[j * 9 + b];
                }
            }
            let expected = if a == b { 1.0 } else { 0.0 };
            assert!((dot - expected).abs() < 1e-9, "(ΦᵀAΦ)_{a}{b} = {dot}");
        }
    }
}

#[test]
fn basis_rejects_bad_requests() {
    let torus = repo("data/meshes/torus.off");
    for (args, message) in [
        (
            vec!["basis", &torus, "-k", "2000"],
            "k = 2000 eigenpairs requested but the problem has only n = 1152",
        ),
        (vec!["basis", &torus, "-k", "0"], "eigensolver failed"),
        (vec!["basis", &torus, "-k", "3", "--out", "phi.txt"], "must end in .npy"),
        (vec!["basis", &torus, "--mass", "robust"], "invalid value 'robust'"),
        (vec!["basis", &torus, "--threads", "0"], "--threads must be at least 1"),
    ] {
        let out = opsurf(&args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = stderr(&out);
        assert!(err.starts_with("error: ") && err.contains(message), "{args:?}: {err}");
    }
}

#[test]
fn descriptors_and_geodesics_on_the_unit_sphere() {
    let dir = scratch("fields");
    let sphere = dir.join("sphere.off");
    let sphere = sphere.to_str().expect("utf-8 path");
    assert!(opsurf(&["generate", "icosphere", "--level", "3", "--out", sphere]).status.success());
    // HKS is constant over the vertices of the (nearly) symmetric sphere, one column per time.
    let hks = dir.join("hks.npy");
    let out = opsurf(&[
        "descriptors",
        sphere,
        "--kind",
        "hks",
        "-k",
        "16",
        "-n",
        "5",
        "--out",
        hks.to_str().expect("path"),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let H = opsurf_mesh_io::npy::read_npy(&hks).expect("HKS file");
    assert_eq!(H.shape, vec![642, 5]);
    for s in 0..5 {
        let col: Vec<f64> = (0..642).map(|i| H.data[i * 5 + s]).collect();
        let (lo, hi) = col.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        assert!(lo > 0.0 && (hi - lo) < 0.05 * hi, "time {s}: HKS from {lo} to {hi}");
    }
    let wks = dir.join("wks.npy");
    let out = opsurf(&[
        "descriptors",
        sphere,
        "--kind",
        "wks",
        "-k",
        "16",
        "-n",
        "4",
        "--out",
        wks.to_str().expect("path"),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(opsurf_mesh_io::npy::read_npy(&wks).expect("WKS file").shape, vec![642, 4]);

    // From the north pole, the distance to the south pole is π (within the heat method's bias),
    // and the text output has one line per vertex.
    let mesh = opsurf_mesh_io::read(sphere).expect("sphere");
    let p = mesh.positions();
    let north = (0..p.len()).max_by(|&a, &b| p[a][2].total_cmp(&p[b][2])).expect("vertex");
    let south = (0..p.len()).min_by(|&a, &b| p[a][2].total_cmp(&p[b][2])).expect("vertex");
    let colored = dir.join("distance.ply");
    let out = opsurf(&[
        "geodesic",
        sphere,
        "--source",
        &north.to_string(),
        "--colored",
        colored.to_str().expect("path"),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let d: Vec<f64> = String::from_utf8(out.stdout)
        .expect("utf-8")
        .lines()
        .map(|l| l.parse().expect("a number per line"))
        .collect();
    assert_eq!(d.len(), 642);
    assert_eq!(d[north], 0.0);
    assert!((d[south] - std::f64::consts::PI).abs() < 0.05 * std::f64::consts::PI, "d(south) = {}", d[south]);
    // Exact polyhedral distances: below π (chords of the inscribed polyhedron), and close.
    let exact = opsurf(&["geodesic", sphere, "--method", "exact", "--source", &north.to_string()]);
    assert!(exact.status.success(), "{}", stderr(&exact));
    let e: Vec<f64> = String::from_utf8(exact.stdout)
        .expect("utf-8")
        .lines()
        .map(|l| l.parse().expect("a number"))
        .collect();
    assert!(e[south] < std::f64::consts::PI && e[south] > 0.99 * std::f64::consts::PI, "{}", e[south]);
    let written = opsurf_mesh_io::ply::read_with_attributes(&colored).expect("coloured PLY");
    assert_eq!(written.mesh.n_vertices(), 642);
    // Errors name the problem.
    let out = opsurf(&["geodesic", sphere, "--source", "642"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("source vertex 642 out of range for 642 vertices"), "{}", stderr(&out));
    let out = opsurf(&["descriptors", sphere, "--kind", "hks", "--out", "hks.csv"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("must end in .npy"), "{}", stderr(&out));
}

#[test]
fn render_writes_a_png_and_rejects_mismatched_fields() {
    let dir = scratch("render");
    let torus = repo("data/meshes/torus.off");
    let png = dir.join("torus.png");
    let out = opsurf(&["render", &torus, "--out", png.to_str().expect("path"), "--size", "96", "--up", "z"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let bytes = std::fs::read(&png).expect("PNG written");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR holds the requested size.
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().expect("4 bytes")), 96);
    // A field of the wrong length is an error naming both counts, and no picture is written.
    let field = dir.join("short.npy");
    opsurf_mesh_io::npy::write_npy(&field, &opsurf_mesh_io::npy::NpyArray::vector(vec![1.0, 2.0]))
        .expect("npy written");
    let bad = dir.join("bad.png");
    let out = opsurf(&[
        "render",
        &torus,
        "--field",
        field.to_str().expect("path"),
        "--out",
        bad.to_str().expect("path"),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("2 rows, but the mesh has"), "{}", stderr(&out));
    assert!(!bad.exists());
}
