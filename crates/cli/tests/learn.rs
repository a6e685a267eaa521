//! End-to-end tests of `opsurf learn`: training pairs of perturbed ellipsoids sharing one
//! connectivity (the ground truth is the identity, written as 1-based `.vts` files), both pairs
//! file formats, the model it writes (against the library run on the same data), and malformed
//! inputs.

mod common;
use common::{opsurf, stderr};
use opsurf_learning::{
    Correspondences, DescriptorRecipe, LearnConfig, MatchOptions, Model, PairProblem, PreparedShape,
    TrainConfig, WeightedConfig, learn, match_with_model,
};
use opsurf_mesh_io::TriMesh;
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_spectral::EigsOptions;
use std::path::{Path, PathBuf};

const BASIS: usize = 24;
const K: usize = 12;

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("corres")).expect("scratch directory");
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A perturbed ellipsoid (icosphere level 2, 162 vertices, axes 1 : 0.8 : 0.6).
fn ellipsoid(seed: u64) -> TriMesh {
    let m = perturbed_icosphere(2, 0.08, seed);
    let positions = m.positions().iter().map(|p| [p[0], 0.8 * p[1], 0.6 * p[2]]).collect();
    TriMesh::new(positions, m.faces().to_vec()).expect("valid mesh")
}

/// Writes `name.off` and `corres/name.vts` (the 1-based identity) into `dir`.
fn write_shape(dir: &Path, name: &str, seed: u64) {
    let mesh = ellipsoid(seed);
    opsurf_mesh_io::write(dir.join(format!("{name}.off")), &mesh).expect("write mesh");
    let vts: String = (1..=mesh.n_vertices()).map(|i| format!("{i}\n")).collect();
    std::fs::write(dir.join("corres").join(format!("{name}.vts")), vts).expect("write vts");
}

fn learn_args<'a>(train: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "learn",
        "--train",
        train,
        "--out",
        out,
        "--basis",
        "24",
        "-k",
        "12",
        "--hks",
        "4",
        "--wks",
        "8",
        "--subspace",
        "6",
        "--iterations",
        "25",
        "--restarts",
        "2",
    ]
}

/// The library run the CLI should reproduce: the recipe from the first reference's spectrum,
/// the CLI's defaults otherwise.
fn library_model(dir: &Path, reference: &str, others: &[&str]) -> (Model, PreparedShape) {
    let opts = EigsOptions::default();
    let read = |name: &str| opsurf_mesh_io::read(dir.join(format!("{name}.off"))).expect("read mesh");
    let r_mesh = read(reference);
    let (b0, _) =
        opsurf_spectral::laplacian_basis(&r_mesh, BASIS, opsurf_fem_operators::MassKind::Lumped, &opts)
            .expect("basis");
    let area: f64 =
        opsurf_fem_operators::mass(&r_mesh, opsurf_fem_operators::MassKind::Lumped).val().iter().sum();
    let recipe = DescriptorRecipe::from_spectrum(&b0.Lambda, area, BASIS, 4, 8).expect("recipe");
    let r = PreparedShape::new(&r_mesh, BASIS, &recipe, &opts).expect("reference");
    let gt = Correspondences::identity(r.n_vertices()).expect("identity");
    let shapes: Vec<PreparedShape> =
        others.iter().map(|n| PreparedShape::new(&read(n), BASIS, &recipe, &opts).expect("shape")).collect();
    let pairs: Vec<PairProblem> =
        shapes.iter().map(|si| PairProblem::new(&r, si, K, K, Some(&gt)).expect("pair")).collect();
    let config = LearnConfig {
        train: TrainConfig {
            weighted: WeightedConfig { mu: 1e-3, ..WeightedConfig::default() },
            max_iterations: 25,
            restarts: 2,
            ..TrainConfig::default()
        },
        subspace_dim: Some(6),
    };
    let (model, _, _) = learn(&pairs, Some(&r), &recipe, BASIS, &config, &mut |_| {}).expect("learn");
    (model, r)
}

#[test]
fn learn_writes_the_model_of_the_library() {
    let dir = scratch("learn_ok");
    for (name, seed) in [("ref", 0), ("s1", 1), ("s2", 2), ("s3", 3)] {
        write_shape(&dir, name, seed);
    }
    let pairs = dir.join("train.txt");
    std::fs::write(&pairs, "# reference first\nref s1\n\nref s2   # second pose\n").expect("pairs file");
    let model_path = dir.join("model.json");
    let out = opsurf(&learn_args(s(&pairs), s(&model_path)));
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains("2 pairs, 12 descriptors") && err.contains("with stable subspace"), "{err}");

    let model = Model::load(&model_path).expect("the written model loads");
    assert_eq!((model.basis_size, model.k1, model.k2, model.training.n_pairs), (BASIS, K, K, 2));
    assert_eq!(model.weights.len(), 12);
    assert!((model.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert!(model.weights.iter().all(|&w| w >= 0.0));
    assert!(model.training.final_loss <= model.training.uniform_loss);
    let sub = model.subspace.as_ref().expect("the pairs share shape 1: a subspace");
    assert_eq!(sub.Y.len(), 6);
    let e = sub.expected_error.as_ref().expect("the confidence measured on the training pairs");
    assert_eq!(e.len(), 162);
    assert!(e.iter().all(|&v| v.is_finite() && v >= 0.0));
    assert!(err.contains("and confidence (mean training error"), "{err}");

    // The CLI adds no numerics: the library on the same files gives the same model.
    let (reference_model, r) = library_model(&dir, "ref", &["s1", "s2"]);
    assert_eq!(model.recipe, reference_model.recipe);
    for (a, b) in model.weights.iter().zip(&reference_model.weights) {
        assert!((a - b).abs() < 1e-12, "weights {a} vs {b}");
    }
    assert!(
        (model.training.final_loss - reference_model.training.final_loss).abs()
            <= 1e-12 * reference_model.training.final_loss.abs().max(1e-300)
    );

    // The model matches a held-out shape to the reference in its subspace.
    let s3 = model
        .prepare(&opsurf_mesh_io::read(dir.join("s3.off")).expect("read"), &EigsOptions::default())
        .expect("prepare");
    let (T_21, info) = match_with_model(&model, &r, &s3, &MatchOptions::default()).expect("match");
    assert!(info.subspace_used, "{:?}", info.subspace_fallback);
    assert_eq!((T_21.n2(), T_21.n1()), (162, 162));
    let confidence = info.confidence.expect("a model with a measured confidence reports it");
    assert_eq!(confidence.len(), 162);
    assert!(confidence.iter().all(|&c| c > 0.0 && c <= 1.0));

    // Deterministic: a second run writes the same file.
    let again = dir.join("again.json");
    assert!(opsurf(&learn_args(s(&pairs), s(&again))).status.success());
    assert_eq!(
        std::fs::read_to_string(&model_path).expect("model"),
        std::fs::read_to_string(&again).expect("model")
    );
}

#[test]
fn learn_with_explicit_paths_and_no_common_reference() {
    let dir = scratch("learn_paths");
    for (name, seed) in [("a", 4), ("b", 5), ("c", 6)] {
        write_shape(&dir, name, seed);
    }
    let pairs = dir.join("pairs.txt");
    std::fs::write(&pairs, "a.off corres/a.vts b.off corres/b.vts\nb.off corres/b.vts c.off corres/c.vts\n")
        .expect("pairs file");
    let model_path = dir.join("m.json");
    let out = opsurf(&learn_args(s(&pairs), s(&model_path)));
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("no subspace (pairs do not share shape 1)"), "{}", stderr(&out));
    let model = Model::load(&model_path).expect("model");
    assert!(model.subspace.is_none());
    assert_eq!(model.training.n_pairs, 2);
    // --quiet prints nothing on success.
    let out = opsurf(&[&["--quiet"][..], &learn_args(s(&pairs), s(&model_path))[..]].concat());
    assert!(out.status.success() && out.stderr.is_empty(), "{}", stderr(&out));
}

#[test]
fn learn_rejects_bad_inputs() {
    let dir = scratch("learn_bad");
    for (name, seed) in [("ref", 0), ("s1", 1)] {
        write_shape(&dir, name, seed);
    }
    let model = dir.join("model.json");
    let fails = |args: &[&str], needle: &str| {
        let out = opsurf(args);
        assert_eq!(out.status.code(), Some(1), "{args:?} should fail");
        let err = stderr(&out);
        assert!(err.starts_with("error: ") && err.contains(needle), "{args:?}: expected {needle:?} in {err}");
    };
    let pairs = dir.join("train.txt");
    std::fs::write(&pairs, "ref s1\nref s1 extra\n").expect("write");
    fails(
        &learn_args(s(&pairs), s(&model)),
        "line 2: expected `A B` or `A.off A.vts B.off B.vts`, found 3 fields",
    );
    std::fs::write(&pairs, "# only a comment\n").expect("write");
    fails(&learn_args(s(&pairs), s(&model)), "no training pair");
    fails(&learn_args(s(&dir.join("missing.txt")), s(&model)), "cannot read");
    std::fs::write(&pairs, "ref nothere\n").expect("write");
    fails(&learn_args(s(&pairs), s(&model)), "nothere.off");
    std::fs::write(&pairs, "ref s1\n").expect("write");
    fails(&learn_args(s(&pairs), s(&dir.join("model.txt"))), "must end in .json");
    let mut args = learn_args(s(&pairs), s(&model));
    args[6] = "10"; // --basis 10 < -k 12
    fails(&args, "-k 12 exceeds --basis 10");
    // A 1-based .vts naming vertex 163 of a 162-vertex mesh.
    std::fs::write(
        dir.join("corres").join("s1.vts"),
        (2..=163).map(|i| format!("{i}\n")).collect::<String>(),
    )
    .expect("write");
    fails(&learn_args(s(&pairs), s(&model)), "vertex 162");
    assert!(!model.exists(), "no model is written on failure");
}
