//! `opsurf make-pair --out DIR`: a matching problem with known answer, generated analytically,
//! so that `opsurf match` can be tried (and tested) on a fresh clone without any data.
//!
//! * `DIR/source.off`: a "blob", the icosphere of `--level` with every unit direction `u`
//!   pushed to radius `r(u) = 1 + Σ_b h_b exp(−|u − c_b|² / (2 σ_b²))` (five bumps of different
//!   heights and widths at directions chosen without symmetry), then scaled by (1.4, 1, 0.8):
//!   a smooth genus-0 surface with no isometric self-symmetry, so its correspondence with a
//!   deformed copy is unique;
//! * `DIR/target.off`: the same surface twisted about the x axis (the (y, z) coordinates of a
//!   point at abscissa x rotated by `--twist · x` radians: a smooth, nearly isometric
//!   deformation; 0 gives an exact copy), then rigidly moved (a rotation and a translation
//!   drawn from `--seed`) and with its vertices randomly permuted (from `--seed`);
//! * `DIR/gt.txt`: the ground truth, one line per SOURCE vertex s holding the 0-based TARGET
//!   vertex it became: the `--gt` file of `opsurf match` and `opsurf eval`.
//!
//! Everything is deterministic: the same arguments write the same files on every platform.

use anyhow::{Context, Result, bail};
use clap::Args;
use opsurf_mesh_io::TriMesh;
use std::io::Write as _;
use std::path::PathBuf;

/// Arguments of `opsurf make-pair`.
#[derive(Args, Debug)]
pub(crate) struct MakePairArgs {
    /// Output directory (created; must not exist unless --force).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Icosphere subdivisions of the blob (10·4^LEVEL + 2 vertices; 4 gives 2,562).
    #[arg(long, default_value_t = 4)]
    level: u32,
    /// Twist of the target about the x axis, in radians per unit of x (0: an isometric copy).
    #[arg(long, default_value_t = 0.1)]
    twist: f64,
    /// Seed of the target's rigid motion and vertex permutation.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Replace the files in DIR if it exists.
    #[arg(long)]
    force: bool,
}

/// The bumps of the blob: (unit-sphere centre before normalisation, height, width).
const BUMPS: [([f64; 3], f64, f64); 5] = [
    ([1.0, 0.2, 0.1], 0.45, 0.35),
    ([-0.3, 1.0, 0.4], 0.30, 0.45),
    ([0.2, -0.6, 1.0], 0.25, 0.30),
    ([-0.8, -0.5, -0.6], 0.55, 0.25),
    ([0.4, 0.7, -0.9], 0.15, 0.50),
];

/// The blob of the module docs (shape only; vertex order of the icosphere).
fn blob(level: u32) -> Result<TriMesh> {
    let sphere = opsurf_mesh_io::generate::icosphere(level);
    let positions = sphere
        .positions()
        .iter()
        .map(|u| {
            let mut r = 1.0;
            for (c, h, s) in BUMPS {
                let n = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
                let d2 = (0..3).map(|k| (u[k] - c[k] / n).powi(2)).sum::<f64>();
                r += h * (-d2 / (2.0 * s * s)).exp();
            }
            [1.4 * r * u[0], r * u[1], 0.8 * r * u[2]]
        })
        .collect();
    Ok(sphere.with_positions(positions)?)
}

/// A deterministic value in [0, 1) from (seed, i) (SplitMix64).
fn unit(seed: u64, i: u64) -> f64 {
    let mut z = seed.wrapping_add(i.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    #[allow(clippy::cast_precision_loss)]
    let v = (z >> 11) as f64 / (1u64 << 53) as f64;
    v
}

/// The rotation of a unit quaternion drawn from `seed` (Shoemake's uniform method).
fn rotation(seed: u64) -> [[f64; 3]; 3] {
    let (u1, u2, u3) = (unit(seed, 1 << 40), unit(seed, (1 << 40) + 1), unit(seed, (1 << 40) + 2));
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (w, x, y, z) =
        (a * (tau * u2).sin(), a * (tau * u2).cos(), b * (tau * u3).sin(), b * (tau * u3).cos());
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// The pair: (source, target, gt) with `gt[s]` the target vertex of source vertex s.
pub(crate) fn make_pair(level: u32, twist: f64, seed: u64) -> Result<(TriMesh, TriMesh, Vec<u32>)> {
    if level > 7 {
        bail!("--level {level} is too fine for a matching demo (at most 7, 163,842 vertices)");
    }
    if !twist.is_finite() {
        bail!("--twist must be a finite number, got {twist}");
    }
    let source = blob(level)?;
    let n = source.n_vertices();
    // Permutation: target vertex j is source vertex order[j] (Fisher–Yates).
    let mut order: Vec<u32> = (0..u32::try_from(n).context("too many vertices")?).collect();
    for i in (1..n).rev() {
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss, clippy::cast_precision_loss)]
        let j = ((unit(seed, i as u64) * (i + 1) as f64) as usize).min(i);
        order.swap(i, j);
    }
    let mut gt = vec![0u32; n];
    for (j, &s) in order.iter().enumerate() {
        gt[s as usize] = u32::try_from(j).context("too many vertices")?;
    }
    let R = rotation(seed);
    let shift = [
        3.0 * unit(seed, 1 << 41) - 1.5,
        3.0 * unit(seed, (1 << 41) + 1) - 1.5,
        3.0 * unit(seed, (1 << 41) + 2) - 1.5,
    ];
    let p = source.positions();
    let positions: Vec<[f64; 3]> = order
        .iter()
        .map(|&s| {
            let [x, y, z] = p[s as usize];
            let (sn, cs) = (twist * x).sin_cos();
            let q = [x, cs * y - sn * z, sn * y + cs * z];
            std::array::from_fn(|r| R[r][0] * q[0] + R[r][1] * q[1] + R[r][2] * q[2] + shift[r])
        })
        .collect();
    let faces: Vec<[u32; 3]> =
        source.faces().iter().map(|f| [gt[f[0] as usize], gt[f[1] as usize], gt[f[2] as usize]]).collect();
    let target = TriMesh::new(positions, faces)?;
    Ok((source, target, gt))
}

/// Writes DIR/source.off, DIR/target.off and DIR/gt.txt.
pub(crate) fn run(args: &MakePairArgs, quiet: bool) -> Result<()> {
    if args.out.exists() && !args.force {
        bail!("the output directory {} exists; pass --force to replace its files", args.out.display());
    }
    let (source, target, gt) = make_pair(args.level, args.twist, args.seed)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    opsurf_mesh_io::write(args.out.join("source.off"), &source).context("cannot write source.off")?;
    opsurf_mesh_io::write(args.out.join("target.off"), &target).context("cannot write target.off")?;
    let path = args.out.join("gt.txt");
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?,
    );
    for t in &gt {
        writeln!(w, "{t}")?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))?;
    if !quiet {
        eprintln!(
            "wrote {}/{{source.off, target.off, gt.txt}} ({} vertices, twist {}, seed {})",
            args.out.display(),
            source.n_vertices(),
            args.twist,
            args.seed
        );
    }
    Ok(())
}
