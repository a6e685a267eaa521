//! Test helpers shared by the opsurf crates (a dev-dependency only; depends only on mesh-io).
//!
//! * [`shared_dir`] finds the shared benchmark data (`../shared` beside the repository, or the
//!   directory named by `OPSURF_SHARED`); tests that need it skip themselves with a message when
//!   it is absent, so the suite still runs on a fresh clone;
//! * [`assert_close`] compares slices with a scaled tolerance and reports the worst entry;
//! * [`sparse_max_rel_diff`] compares sparse matrices entry by entry, and
//!   [`OPERATOR_REFERENCES`] lists the peer operators stored in the shared data;
//! * [`load_sequence`] loads one of the pose sequences of the shared data ([`SEQUENCES`]:
//!   fixed connectivity, vertex i ↔ vertex i) as a reference pose and its other poses;
//! * [`rand_vec`] gives deterministic pseudo-random numbers for synthetic fixtures (fields,
//!   perturbations, permutations).

use opsurf_mesh_io::TriMesh;
use std::path::{Path, PathBuf};

/// The shared data directory (holding `data/`, `reference/`, `spec/`), if present.
///
/// Looks at `$OPSURF_SHARED` first, then at `../shared` next to the workspace root.
#[must_use]
pub fn shared_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("OPSURF_SHARED") {
        let dir = PathBuf::from(dir);
        return dir.is_dir().then_some(dir);
    }
    let dir = workspace_root().join("..").join("shared");
    dir.is_dir().then_some(dir)
}

/// The workspace root (the folder holding the top-level `Cargo.toml`).
#[must_use]
pub fn workspace_root() -> PathBuf {
    // This crate lives in <root>/crates/test-support.
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("..")
}

/// Asserts `max_i |a_i − b_i| ≤ rel · max(max_i |b_i|, tiny)` and names the worst entry.
///
/// # Panics
/// When the lengths differ or the tolerance is exceeded.
#[track_caller]
pub fn assert_close(a: &[f64], b: &[f64], rel: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    let scale = b.iter().fold(f64::MIN_POSITIVE, |m, x| m.max(x.abs()));
    let (worst, err) = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .enumerate()
        .fold((0, 0.0_f64), |(wi, we), (i, e)| if e > we || e.is_nan() { (i, e) } else { (wi, we) });
    assert!(
        err <= rel * scale,
        "{what}: entry {worst}: {} vs {} (error {err:e}, tolerance {:e})",
        a[worst],
        b[worst],
        rel * scale
    );
}

/// The largest entry-wise difference of two sparse matrices given as triplets, relative to the
/// largest magnitude in `reference`: `max_ij |a_ij − b_ij| / max_ij |b_ij|`.
///
/// Duplicate triplets are summed (as in Matrix Market files and faer assembly); an entry stored
/// in only one of the two counts as a difference against zero.
/// Returns `(relative difference, worst (i, j))`; `(NaN, (0, 0))` when `reference` is all zero
/// and `a` is not, and `(0, (0, 0))` when both are empty.
#[must_use]
pub fn sparse_max_rel_diff(
    a: impl IntoIterator<Item = (usize, usize, f64)>,
    reference: impl IntoIterator<Item = (usize, usize, f64)>,
) -> (f64, (usize, usize)) {
    use std::collections::HashMap;
    let mut diff: HashMap<(usize, usize), f64> = HashMap::new();
    let mut b_sum: HashMap<(usize, usize), f64> = HashMap::new();
    for (i, j, v) in reference {
        *b_sum.entry((i, j)).or_default() += v;
        *diff.entry((i, j)).or_default() -= v;
    }
    for (i, j, v) in a {
        *diff.entry((i, j)).or_default() += v;
    }
    let scale = b_sum.values().fold(0.0_f64, |m, v| m.max(v.abs()));
    let mut worst = ((0, 0), 0.0_f64);
    let mut keys: Vec<_> = diff.keys().copied().collect();
    keys.sort_unstable();
    for key in keys {
        let d = diff[&key].abs();
        if d > worst.1 || d.is_nan() {
            worst = (key, d);
        }
    }
    if scale == 0.0 {
        return (if worst.1 == 0.0 { 0.0 } else { f64::NAN }, worst.0);
    }
    (worst.1 / scale, worst.0)
}

/// Which operator a stored reference matrix holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceOperator {
    /// The cotangent stiffness W (PSD, `W = −cotmatrix`).
    Stiffness,
    /// The barycentric lumped mass.
    MassLumped,
    /// The mixed Voronoi lumped mass (Meyer et al. 2003, libigl VORONOI).
    MassVoronoi,
    /// The Galerkin (consistent, libigl FULL) mass.
    MassGalerkin,
    /// The robust stiffness (intrinsic mollification 1e-5 + intrinsic Delaunay;
    /// robust-laplacian's `mesh_laplacian`).
    RobustStiffness,
    /// The barycentric lumped mass of the intrinsic Delaunay triangulation (robust-laplacian).
    RobustMass,
}

/// One stored peer operator: the mesh it was computed on and the Matrix Market file, both
/// relative to the shared directory.
#[derive(Clone, Copy, Debug)]
pub struct OperatorReference {
    /// The mesh, relative to the shared directory.
    pub mesh: &'static str,
    /// The Matrix Market file, relative to the shared directory.
    pub matrix: &'static str,
    /// The operator it holds.
    pub operator: ReferenceOperator,
}

/// Every operator stored under `reference/` (libigl 2.6.3 and robust-laplacian 1.1.0 via the
/// shared data's scripts).
/// The tolerance for all of them is 1e-10 relative to the largest entry.
pub const OPERATOR_REFERENCES: &[OperatorReference] = &[
    OperatorReference {
        mesh: "reference/torus_5k/mesh_5k.off",
        matrix: "reference/torus_5k/stiffness_cotan.mtx",
        operator: ReferenceOperator::Stiffness,
    },
    OperatorReference {
        mesh: "reference/torus_5k/mesh_5k.off",
        matrix: "reference/torus_5k/mass_lumped.mtx",
        operator: ReferenceOperator::MassLumped,
    },
    OperatorReference {
        mesh: "reference/torus_5k/mesh_5k.off",
        matrix: "reference/torus_5k/mass_voronoi_libigl.mtx",
        operator: ReferenceOperator::MassVoronoi,
    },
    OperatorReference {
        mesh: "reference/torus_5k/mesh_5k.off",
        matrix: "reference/torus_5k/mass_fem.mtx",
        operator: ReferenceOperator::MassGalerkin,
    },
    OperatorReference {
        mesh: "reference/torus_5k/mesh_5k.off",
        matrix: "reference/torus_5k/stiffness_robust.mtx",
        operator: ReferenceOperator::RobustStiffness,
    },
    OperatorReference {
        mesh: "reference/torus_5k/mesh_5k.off",
        matrix: "reference/torus_5k/mass_robust.mtx",
        operator: ReferenceOperator::RobustMass,
    },
    OperatorReference {
        mesh: "data/tosca/remeshed_5k/cat0.off",
        matrix: "reference/tosca_cat0_5k/stiffness_cotan.mtx",
        operator: ReferenceOperator::Stiffness,
    },
    OperatorReference {
        mesh: "data/tosca/remeshed_5k/cat0.off",
        matrix: "reference/tosca_cat0_5k/mass_barycentric.mtx",
        operator: ReferenceOperator::MassLumped,
    },
    OperatorReference {
        mesh: "data/tosca/remeshed_5k/cat0.off",
        matrix: "reference/tosca_cat0_5k/mass_voronoi.mtx",
        operator: ReferenceOperator::MassVoronoi,
    },
    OperatorReference {
        mesh: "data/tosca/remeshed_5k/cat0.off",
        matrix: "reference/tosca_cat0_5k/mass_full.mtx",
        operator: ReferenceOperator::MassGalerkin,
    },
];

/// Relative tolerance of the operator checks (of the largest reference entry).
pub const OPERATOR_TOLERANCE: f64 = 1e-10;

/// The pose sequences of the shared data: `(folder under data/sequences, file stem of the
/// reference pose)`. Every file of one folder has the same face list.
pub const SEQUENCES: &[(&str, &str)] = &[
    ("horse_gallop", "horse-gallop-0001"),
    ("cat_poses", "cat-reference"),
    ("lion_poses", "lion-reference"),
];

/// A pose sequence: the reference pose and every other pose, sorted by file name.
#[derive(Clone, Debug)]
pub struct Sequence {
    /// The reference pose (the base shape of the sequence's operators).
    pub reference: TriMesh,
    /// `(file stem, mesh)` of every other pose, sorted by file name.
    pub poses: Vec<(String, TriMesh)>,
}

impl Sequence {
    /// The pose with file stem `name` (the reference included).
    #[must_use]
    pub fn pose(&self, name: &str) -> Option<&TriMesh> {
        self.poses.iter().find(|(n, _)| n == name).map(|(_, m)| m)
    }
}

/// Why [`load_sequence`] failed.
#[derive(Debug, thiserror::Error)]
pub enum SequenceError {
    /// The sequence folder cannot be listed.
    #[error("reading {}: {source}", dir.display())]
    Folder {
        /// The folder.
        dir: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A pose file does not load.
    #[error("loading {}: {source}", file.display())]
    Mesh {
        /// The file.
        file: PathBuf,
        /// The cause.
        source: opsurf_mesh_io::Error,
    },
    /// The folder has no `<reference>.obj`.
    #[error("no {reference}.obj in {}", dir.display())]
    NoReference {
        /// The folder.
        dir: PathBuf,
        /// The reference's file stem.
        reference: String,
    },
}

/// Loads every `.obj` of `shared/data/sequences/<folder>`: the one with file stem `reference`
/// as [`Sequence::reference`], the others, sorted by file name, as [`Sequence::poses`].
///
/// # Errors
/// [`SequenceError`] naming the folder or file that failed.
pub fn load_sequence(shared: &Path, folder: &str, reference: &str) -> Result<Sequence, SequenceError> {
    let dir = shared.join("data").join("sequences").join(folder);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|source| SequenceError::Folder { dir: dir.clone(), source })?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "obj"))
        .collect();
    files.sort();
    let (mut base, mut poses) = (None, Vec::new());
    for file in files {
        let name = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let mesh = opsurf_mesh_io::read(&file).map_err(|source| SequenceError::Mesh { file, source })?;
        if name == reference {
            base = Some(mesh);
        } else {
            poses.push((name, mesh));
        }
    }
    let reference =
        base.ok_or_else(|| SequenceError::NoReference { dir, reference: reference.to_owned() })?;
    Ok(Sequence { reference, poses })
}

/// `len` deterministic pseudo-random numbers, uniform in [−1, 1) (SplitMix64 from `seed`; 52-bit
/// resolution).
#[must_use]
pub fn rand_vec(len: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..len)
        .map(|_| {
            s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        })
        .collect()
}

/// `n` pseudo-random 3-vectors with coordinates in [−1, 1): [`rand_vec`]`(3 n, seed)` in
/// triples.
#[must_use]
pub fn rand_points(n: usize, seed: u64) -> Vec<[f64; 3]> {
    rand_vec(3 * n, seed).chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // test code: a panic is the failure report
mod tests {
    use super::*;

    #[test]
    fn sparse_diff_sums_duplicates_and_finds_the_worst_entry() {
        let reference = [(0, 0, 2.0), (1, 0, -1.0), (0, 1, -1.0), (1, 1, 1.0), (1, 1, 1.0)];
        let same = [(1, 1, 2.0), (0, 0, 2.0), (0, 1, -1.0), (1, 0, -1.0)];
        assert_eq!(sparse_max_rel_diff(same, reference), (0.0, (0, 0)));
        // An entry missing from `a` and an extra one.
        let off = [(0, 0, 2.0), (1, 0, -1.0), (1, 1, 2.0), (2, 2, 0.5)];
        let (d, at) = sparse_max_rel_diff(off, reference);
        assert_eq!((d, at), (0.5, (0, 1)));
        assert!(sparse_max_rel_diff([(0, 0, 1.0)], []).0.is_nan());
    }

    #[test]
    fn rand_vec_is_deterministic_uniform_and_in_range() {
        let a = rand_vec(10_000, 7);
        assert_eq!(a, rand_vec(10_000, 7));
        assert_ne!(a[..10], rand_vec(10, 8)[..]);
        assert!(a.iter().all(|v| (-1.0..1.0).contains(v)));
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        let var = a.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / a.len() as f64;
        // Uniform on [−1, 1): mean 0 (σ/√n ≈ 0.006), variance 1/3.
        assert!(mean.abs() < 0.03 && (var - 1.0 / 3.0).abs() < 0.02, "mean {mean}, variance {var}");
        let p = rand_points(4, 7);
        assert_eq!(p[1], [a[3], a[4], a[5]]);
    }

    #[test]
    fn load_sequence_splits_reference_and_sorted_poses_and_names_failures() {
        let dir = std::env::temp_dir().join(format!("opsurf-test-support-seq-{}", std::process::id()));
        let seq = dir.join("data").join("sequences").join("toy");
        std::fs::create_dir_all(&seq).unwrap();
        let faces = vec![[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]];
        let tet = |s: f64| vec![[0.0, 0.0, 0.0], [s, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s]];
        for (name, s) in [("toy-b", 2.0), ("toy-ref", 1.0), ("toy-a", 3.0)] {
            let mesh = TriMesh::new(tet(s), faces.clone()).unwrap();
            opsurf_mesh_io::write(seq.join(format!("{name}.obj")), &mesh).unwrap();
        }
        std::fs::write(seq.join("notes.txt"), "not a mesh").unwrap();
        let loaded = load_sequence(&dir, "toy", "toy-ref").unwrap();
        assert_eq!(loaded.reference.positions()[1][0], 1.0);
        let names: Vec<&str> = loaded.poses.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["toy-a", "toy-b"]);
        assert_eq!(loaded.pose("toy-b").unwrap().positions()[1][0], 2.0);
        assert!(loaded.pose("toy-ref").is_none() && loaded.pose("toy-c").is_none());
        let missing = load_sequence(&dir, "toy", "toy-c").unwrap_err().to_string();
        assert!(missing.contains("no toy-c.obj"), "{missing}");
        let no_dir = load_sequence(&dir, "nothing", "x").unwrap_err().to_string();
        assert!(no_dir.contains("nothing"), "{no_dir}");
        std::fs::write(seq.join("toy-broken.obj"), "f 1 2 3\n").unwrap();
        let broken = load_sequence(&dir, "toy", "toy-ref").unwrap_err().to_string();
        assert!(broken.contains("toy-broken.obj"), "{broken}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
