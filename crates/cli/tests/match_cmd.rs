//! End-to-end tests of `opsurf make-pair`, `opsurf match` and `opsurf eval` on generated pairs:
//! a mesh matched to itself, a randomly permuted and rigidly moved copy (exact permutation
//! and C = diag(±1) expected), a twisted copy (small error, eval agrees with the report),
//! matching with a learned model, and malformed inputs.

mod common;
use common::{opsurf, scratch, stderr};
use serde_json::Value;
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn read_indices(path: &Path) -> Vec<u32> {
    std::fs::read_to_string(path)
        .expect("read index file")
        .lines()
        .map(|l| l.trim().parse().expect("an index per line"))
        .collect()
}

/// The functional map of fmap.txt (after its header line).
fn read_fmap(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("read fmap.txt");
    let mut lines = text.lines();
    let header = lines.next().expect("header").to_owned();
    let rows = lines.map(|l| l.split_whitespace().map(|v| v.parse().expect("a number")).collect()).collect();
    (header, rows)
}

fn report(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report.json"))
        .expect("JSON")
}

/// The stage names of the report's error statistics, in order.
fn stage_names(r: &Value) -> Vec<&str> {
    r["errors"]["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .map(|s| s["stage"].as_str().expect("name"))
        .collect()
}

fn make_pair(dir: &Path, level: &str, twist: &str, seed: &str) {
    let out = opsurf(&["make-pair", "--out", s(dir), "--level", level, "--twist", twist, "--seed", seed]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// Largest |C_ij − δ_ij s_i| with s_i = sign(C_ii): distance to the nearest diag(±1).
fn off_signed_diagonal(C: &[Vec<f64>]) -> f64 {
    let mut worst = 0.0_f64;
    for (i, row) in C.iter().enumerate() {
        for (j, &v) in row.iter().enumerate() {
            let expected = if i == j { v.signum() } else { 0.0 };
            worst = worst.max((v - expected).abs());
        }
    }
    worst
}

#[test]
fn permuted_rigid_copy_gives_the_exact_permutation_and_a_signed_identity_fmap() {
    let dir = scratch("match_permuted");
    let pair = dir.join("pair");
    make_pair(&pair, "3", "0", "5");
    let res = dir.join("res");
    // Dense ZoomOut: the fit and ICP are exact here, and fast ZoomOut's sampled least squares
    // (500 samples) from the 30 × 30 fit leaves 5 of the 642 vertices at a neighbour (mean
    // error 0.00025; it was exact from a 50 × 50 fit).
    let out = opsurf(&[
        "match",
        s(&pair.join("source.off")),
        s(&pair.join("target.off")),
        "--out",
        s(&res),
        "--gt",
        s(&pair.join("gt.txt")),
        "--zoomout-samples",
        "0",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let gt = read_indices(&pair.join("gt.txt"));
    assert_eq!(read_indices(&res.join("map.txt")), gt, "map.txt is not the permutation");
    // The reverse map is the inverse permutation.
    let reverse = read_indices(&res.join("map_target_to_source.txt"));
    for (s_vertex, &t) in gt.iter().enumerate() {
        assert_eq!(reverse[t as usize] as usize, s_vertex);
    }
    let (header, C) = read_fmap(&res.join("fmap.txt"));
    assert!(header.starts_with("# C_12: 100 x 100") && header.contains("SOURCE"), "{header}");
    assert_eq!((C.len(), C[0].len()), (100, 100));
    let off = off_signed_diagonal(&C);
    assert!(off < 1e-6, "C is {off} away from diag(±1)");
    let r = report(&res);
    assert_eq!(r["errors"]["final_map"]["mean"].as_f64(), Some(0.0));
    assert_eq!(r["errors"]["final_map"]["exact_fraction"].as_f64(), Some(1.0));
    assert_eq!(stage_names(&r), ["init", "icp", "zoomout"]);
    assert_eq!(r["settings"]["orientation_weight"].as_f64(), Some(1.0));
    assert_eq!(r["settings"]["k_fit"].as_u64(), Some(30));
    assert!(r["settings"]["zoomout_samples"].is_null());
    assert_eq!(r["settings"]["icp_samples"].as_u64(), Some(2000));
    assert_eq!(r["settings"]["unit_area_normalization"].as_bool(), Some(true));
    for stage in ["bases", "descriptors", "fit", "icp", "zoomout", "pipeline_total"] {
        assert!(r["timings_seconds"][stage].as_f64().is_some_and(|t| t >= 0.0), "timing {stage}");
    }
    for file in [
        "fmap.npy",
        "source_colored.ply",
        "source_colored.glb",
        "target_colored.ply",
        "target_colored.glb",
        "source.png",
        "target.png",
        "match.png",
        "error_curve.svg",
        "error_curve.png",
    ] {
        let bytes = std::fs::read(res.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(bytes.len() > 64, "{file} is nearly empty");
    }
    assert_eq!(&std::fs::read(res.join("fmap.npy")).expect("npy")[..6], b"\x93NUMPY");
    assert_eq!(&std::fs::read(res.join("source.png")).expect("png")[..4], b"\x89PNG");
}

#[test]
fn mesh_matched_to_itself_gives_the_identity() {
    let dir = scratch("match_self");
    let pair = dir.join("pair");
    make_pair(&pair, "3", "0.3", "1");
    let mesh = pair.join("source.off");
    let res = dir.join("res");
    let out = opsurf(&["--quiet", "match", s(&mesh), s(&mesh), "--out", s(&res), "--gt", "identity"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(out.stderr.is_empty(), "--quiet printed: {}", stderr(&out));
    let map = read_indices(&res.join("map.txt"));
    assert!(map.iter().enumerate().all(|(i, &t)| t as usize == i), "not the identity");
    let (_, C) = read_fmap(&res.join("fmap.txt"));
    for (i, row) in C.iter().enumerate() {
        for (j, &v) in row.iter().enumerate() {
            let expected = if i == j { 1.0 } else { 0.0 };
            assert!((v - expected).abs() < 1e-6, "C[{i},{j}] = {v}");
        }
    }
}

#[test]
fn the_non_isometric_preset_fits_at_50_without_icp_and_options_override_it() {
    let dir = scratch("match_preset");
    let pair = dir.join("pair");
    make_pair(&pair, "3", "0.3", "2");
    let mesh = pair.join("source.off");
    for (extra, k_fit) in [(&[][..], 50), (&["--k-fit", "40"][..], 40)] {
        let res = dir.join(format!("res{k_fit}"));
        let mut args = vec!["--quiet", "match", s(&mesh), s(&mesh), "--out", s(&res), "--gt", "identity"];
        args.extend_from_slice(&["--preset", "non-isometric"]);
        args.extend_from_slice(extra);
        let out = opsurf(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        let map = read_indices(&res.join("map.txt"));
        assert!(map.iter().enumerate().all(|(i, &t)| t as usize == i), "not the identity");
        let r = report(&res);
        assert_eq!(r["settings"]["preset"].as_str(), Some("NonIsometric"));
        assert_eq!(r["settings"]["k_fit"].as_u64(), Some(k_fit));
        assert_eq!(r["settings"]["icp"].as_bool(), Some(false));
        assert_eq!(stage_names(&r), ["init", "zoomout"]);
    }
}

#[test]
fn twisted_copy_is_matched_and_eval_agrees_with_the_report() {
    let dir = scratch("match_twisted");
    let pair = dir.join("pair");
    make_pair(&pair, "4", "0.1", "2");
    let res = dir.join("res");
    let out = opsurf(&[
        "match",
        s(&pair.join("source.off")),
        s(&pair.join("target.off")),
        "--out",
        s(&res),
        "--gt",
        s(&pair.join("gt.txt")),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    // --json: the report on stdout, nothing on stderr.
    let printed: Value = serde_json::from_slice(&out.stdout).expect("stdout is the JSON report");
    assert!(out.stderr.is_empty(), "--json printed to stderr: {}", stderr(&out));
    let r = report(&res);
    assert_eq!(printed, r);
    let stages = r["errors"]["stages"].as_array().expect("stages");
    assert_eq!(stages.len(), 3, "init, icp, zoomout");
    // Measured: init 0.0199, ICP 0.0197, fast ZoomOut 0.0239 (ZoomOut does not improve this
    // small, smooth pair; it does on the TOSCA pairs, see `cargo xtask verify`).
    let mean = r["errors"]["final_map"]["mean"].as_f64().expect("mean");
    assert!(mean < 0.03, "mean geodesic error {mean} on a mildly twisted copy");
    for stage in stages {
        assert!(stage["mean"].as_f64().is_some_and(|m| m < 0.03), "stage {}", stage["stage"]);
    }
    assert!(r["energies"]["zoomout"].as_array().is_some_and(|z| !z.is_empty()));

    let out = opsurf(&[
        "eval",
        s(&res.join("map.txt")),
        "--source",
        s(&pair.join("source.off")),
        "--target",
        s(&pair.join("target.off")),
        "--gt",
        s(&pair.join("gt.txt")),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let e: Value = serde_json::from_slice(&out.stdout).expect("eval JSON");
    let eval_mean = e["mean"].as_f64().expect("mean");
    assert!((eval_mean - mean).abs() < 1e-12, "eval {eval_mean} vs report {mean}");

    // The ground truth itself has zero error; a constant map has a large one.
    let out = opsurf(&[
        "eval",
        s(&pair.join("gt.txt")),
        "--source",
        s(&pair.join("source.off")),
        "--target",
        s(&pair.join("target.off")),
        "--gt",
        s(&pair.join("gt.txt")),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let e: Value = serde_json::from_slice(&out.stdout).expect("eval JSON");
    assert_eq!(e["mean"].as_f64(), Some(0.0));
    let constant = dir.join("constant.txt");
    std::fs::write(&constant, "0\n".repeat(read_indices(&pair.join("gt.txt")).len())).expect("write");
    let out = opsurf(&[
        "eval",
        s(&constant),
        "--source",
        s(&pair.join("source.off")),
        "--target",
        s(&pair.join("target.off")),
        "--gt",
        s(&pair.join("gt.txt")),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let e: Value = serde_json::from_slice(&out.stdout).expect("eval JSON");
    assert!(e["mean"].as_f64().is_some_and(|m| m > 0.3), "constant map error {}", e["mean"]);
}

#[test]
fn match_with_a_learned_model() {
    let dir = scratch("match_model");
    // Reference R = the blob (every pair's `source.off`), training shapes = twisted copies.
    let mut lines = String::new();
    for seed in ["1", "2"] {
        let p = dir.join(format!("train{seed}"));
        make_pair(&p, "3", "0.1", seed);
        let gt = read_indices(&p.join("gt.txt"));
        let r_vts: String = (1..=gt.len()).map(|i| format!("{i}\n")).collect();
        let s_vts: String = gt.iter().map(|t| format!("{}\n", t + 1)).collect();
        std::fs::write(p.join("R.vts"), r_vts).expect("write");
        std::fs::write(p.join("S.vts"), s_vts).expect("write");
        // Every pair has the same shape 1 (one file), so a stable subspace is learned.
        lines += &format!("train1/source.off train1/R.vts train{seed}/target.off train{seed}/S.vts\n");
    }
    std::fs::write(dir.join("pairs.txt"), lines).expect("write");
    let model = dir.join("model.json");
    let out = opsurf(&[
        "--quiet",
        "learn",
        "--train",
        s(&dir.join("pairs.txt")),
        "--out",
        s(&model),
        "--basis",
        "40",
        "-k",
        "20",
        "--subspace",
        "10",
        "--iterations",
        "50",
        "--restarts",
        "1",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    // Test: a new twisted copy (seed 3) matched to the reference.
    let test = dir.join("test");
    make_pair(&test, "3", "0.1", "3");
    let gt = read_indices(&test.join("gt.txt"));
    let r_vts: String = (1..=gt.len()).map(|i| format!("{i}\n")).collect();
    let s_vts: String = gt.iter().map(|t| format!("{}\n", t + 1)).collect();
    std::fs::write(test.join("R.vts"), r_vts).expect("write");
    std::fs::write(test.join("S.vts"), s_vts).expect("write");
    let res = dir.join("res");
    let out = opsurf(&[
        "match",
        s(&test.join("target.off")),
        s(&test.join("source.off")),
        "--out",
        s(&res),
        "--model",
        s(&model),
        "--k",
        "40",
        "--gt-vts",
        s(&test.join("S.vts")),
        s(&test.join("R.vts")),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let r = report(&res);
    assert!(r["method"].as_str().is_some_and(|m| m.starts_with("learned model")), "{}", r["method"]);
    assert_eq!(r["settings"]["subspace_used"].as_bool(), Some(true));
    let (header, C) = read_fmap(&res.join("fmap.txt"));
    assert!(header.starts_with("# C_12: 40 x 40"), "{header}");
    assert_eq!(C.len(), 40);
    let mean = r["errors"]["final_map"]["mean"].as_f64().expect("mean");
    assert!(mean < 0.05, "learned-model map error {mean}");
    assert_eq!(read_indices(&res.join("map.txt")).len(), gt.len());
    // The model carries the confidence measured on its training pairs: one value in (0, 1] per
    // SOURCE vertex.
    assert_eq!(r["settings"]["confidence"].as_bool(), Some(true));
    let confidence: Vec<f64> = std::fs::read_to_string(res.join("confidence.txt"))
        .expect("confidence.txt")
        .lines()
        .map(|l| l.parse().expect("a number per line"))
        .collect();
    assert_eq!(confidence.len(), gt.len());
    assert!(confidence.iter().all(|&c| c > 0.0 && c <= 1.0), "confidence outside (0, 1]");
}

#[test]
fn bad_inputs_are_reported_without_panicking() {
    let dir = scratch("match_bad");
    let pair = dir.join("pair");
    make_pair(&pair, "2", "0.3", "1");
    let (src, tgt) = (pair.join("source.off"), pair.join("target.off"));
    let missing = dir.join("missing.off");
    // `opsurf match SOURCE TARGET --out DIR EXTRA...`.
    let matching = |source: &Path, out: &Path, extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> =
            ["match", s(source), s(&tgt), "--out", s(out)].iter().map(|v| (*v).to_owned()).collect();
        a.extend(extra.iter().map(|v| (*v).to_owned()));
        a
    };
    let eval: Vec<String> = ["eval", s(&src), "--source", s(&src), "--target", s(&tgt), "--gt", "identity"]
        .iter()
        .map(|v| (*v).to_owned())
        .collect();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (matching(&missing, &dir.join("o1"), &[]), "source mesh"),
        (matching(&src, &pair, &[]), "exists"),
        (matching(&src, &dir.join("o2"), &["--k", "10"]), "--k-fit"),
        (matching(&src, &dir.join("o3"), &["--orientation-weight=-1"]), "orientation-weight"),
        (matching(&src, &dir.join("o4"), &["--model", s(&tgt)]), "model"),
        // 162 vertices: 100 eigenpairs are too many for the default k.
        (matching(&src, &dir.join("o5"), &["--k", "200"]), "matching failed"),
        (eval, "map"),
    ];
    for (args, needle) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = opsurf(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: expected {needle:?} in {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // Nothing half-written is left behind.
    for o in ["o1", "o2", "o3", "o4", "o5"] {
        assert!(!dir.join(o).exists(), "{o} exists after an error");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("read dir")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporary directories left: {leftovers:?}");
}
