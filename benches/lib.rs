//! Shared fixtures of the opsurf criterion benchmarks (the benchmarks themselves live in this
//! package's `benches/` folder, one file per crate).
//!
//! Benchmark names follow `<op>/<size>`; sizes are the peer baselines' vertex counts:
//!
//! | size | mesh | vertices |
//! |---|---|---|
//! | `5k` | `torus(1.0, 0.4, 100, 50)` | 5,000 |
//! | `50k` | `torus(1.0, 0.4, 316, 158)` | 49,928 |
//! | `200k` | `torus(1.0, 0.4, 633, 316)` | 200,028 |
//! | `igea` | `../shared/data/large/igea.ply`, when present | 134,345 |
//!
//! `OPSURF_BENCH_SIZES` (comma-separated, e.g. `5k,50k`) restricts the set.

use faer::sparse::SparseColMat;

/// The benchmarks (and the timing examples) run with the allocator of the `opsurf` binary,
/// mimalloc, so that their timings are those of the command users run. (With glibc's
/// allocator the large per-call buffers of the conversions are returned to the system and
/// faulted in again on every call: 12–17 % of a 5k point-map conversion here.)
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

use opsurf_mesh_io::{TriMesh, generate};
use opsurf_test_support::shared_dir;

/// The regular tori of the benchmarks: `(size label, n_major, n_minor)`.
///
/// `xtask/peers/*.py` rebuilds the same meshes (same formula, same vertex and face order).
pub const TORI: [(&str, usize, usize); 3] = [("5k", 100, 50), ("50k", 316, 158), ("200k", 633, 316)];

/// Major and minor radii of the benchmark tori.
pub const TORUS_RADII: (f64, f64) = (1.0, 0.4);

/// The benchmark meshes, `(size label, mesh)`, in increasing size, restricted by
/// `OPSURF_BENCH_SIZES` when it is set.
#[must_use]
pub fn bench_meshes() -> Vec<(String, TriMesh)> {
    let wanted = std::env::var("OPSURF_BENCH_SIZES").ok();
    let keep = |label: &str| wanted.as_deref().is_none_or(|w| w.split(',').any(|s| s.trim() == label));
    let mut meshes = Vec::new();
    for (label, n_major, n_minor) in TORI {
        if keep(label) {
            meshes.push((label.to_owned(), generate::torus(TORUS_RADII.0, TORUS_RADII.1, n_major, n_minor)));
        }
    }
    if keep("igea")
        && let Some(path) = shared_dir().map(|d| d.join("data").join("large").join("igea.ply"))
    {
        match opsurf_mesh_io::read(&path) {
            Ok(mesh) => meshes.push(("igea".to_owned(), mesh)),
            Err(e) => eprintln!("benches: skipping igea: {e}"),
        }
    }
    meshes
}

/// Total area of the mesh, Σ_T |T| (a checksum of the mass matrices).
#[must_use]
pub fn surface_area(mesh: &TriMesh) -> f64 {
    let p = mesh.positions();
    mesh.faces()
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| p[i as usize]);
            let (u, v) = ([b[0] - a[0], b[1] - a[1], b[2] - a[2]], [c[0] - a[0], c[1] - a[1], c[2] - a[2]]);
            let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
            0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
        })
        .sum()
}

/// Sum of the stored entries of a sparse matrix (a cheap checksum).
#[must_use]
pub fn checksum(M: &SparseColMat<usize, f64>) -> f64 {
    M.val().iter().sum()
}

/// The entry point of a timing example: runs `run` and turns its error into `NAME: message`
/// on stderr and a failure status.
pub fn example_main(name: &str, run: impl FnOnce() -> Result<(), String>) -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            #[allow(clippy::print_stderr)]
            {
                eprintln!("{name}: {e}");
            }
            std::process::ExitCode::FAILURE
        }
    }
}

/// The value after option `name` in a timing example's arguments, parsed.
///
/// # Errors
/// A message naming the option when the value is missing or does not parse.
pub fn option_value<T: std::str::FromStr>(
    args: &mut impl Iterator<Item = String>,
    name: &str,
) -> Result<T, String> {
    let v = args.next().ok_or_else(|| format!("{name} needs a value"))?;
    v.parse().map_err(|_| format!("{name}: cannot parse {v:?}"))
}
