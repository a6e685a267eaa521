//! `opsurf learn --train PAIRS_FILE --out model.json`: learns descriptor weights and a stable
//! subspace from training pairs with ground-truth correspondences (thesis ch. 5, spec part 1 §4)
//! and writes the model as JSON (format documented in `opsurf_learning::model`).
//!
//! `PAIRS_FILE` holds one pair per line (`#` starts a comment), shape 1 (the reference, source
//! of functions) first:
//! * `A B`: names, read as `A.off` and `corres/A.vts` next to the pairs file (the layout of the
//!   TOSCA data and of its `test_pairs.txt`);
//! * `A.off A.vts B.off B.vts`: explicit paths (relative to the pairs file), `.vts` files being
//!   1-based vertex lists whose rows r correspond.
//!
//! When every pair has the same shape 1, the stable subspace is learned on it (`--subspace D`),
//! and the confidence of the subspace maps is measured on the training pairs and stored with it
//! (`opsurf match --model` then writes `confidence.txt`).
//! The learned model is used by `opsurf_learning::match_with_model`.

use crate::progress::Spinner;
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use opsurf_learning::{
    ConfidenceOptions, Correspondences, DescriptorRecipe, LearnConfig, Optimizer, PairProblem, PreparedShape,
    TrainConfig, WeightedConfig, learn,
};
use opsurf_spectral::EigsOptions;
use std::path::{Path, PathBuf};

/// The optimisers.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum OptimizerArg {
    /// Projected gradient onto the simplex.
    Projected,
    /// Exponentiated gradient (mirror descent).
    Mirror,
}

/// Arguments of `opsurf learn`.
#[derive(Args, Debug)]
pub(crate) struct LearnArgs {
    /// The training pairs file (see `opsurf learn --help`).
    #[arg(long = "train", value_name = "PAIRS_FILE")]
    train: PathBuf,
    /// Where to write the model (.json).
    #[arg(long, value_name = "FILE.json")]
    out: PathBuf,
    /// Eigenpairs computed per shape.
    #[arg(long, default_value_t = 60)]
    basis: usize,
    /// Size k of the learned maps (k × k).
    #[arg(short, long, default_value_t = 30)]
    k: usize,
    /// HKS descriptors in the bank.
    #[arg(long, default_value_t = 16)]
    hks: usize,
    /// WKS descriptors in the bank.
    #[arg(long, default_value_t = 48)]
    wks: usize,
    /// Laplacian-commutativity weight μ.
    #[arg(long, default_value_t = 1e-3)]
    mu: f64,
    /// Stable subspace dimension (0: none).
    #[arg(long, default_value_t = 20)]
    subspace: usize,
    /// Optimiser.
    #[arg(long, value_enum, default_value_t = OptimizerArg::Projected)]
    optimizer: OptimizerArg,
    /// Iterations per restart.
    #[arg(long, default_value_t = 200)]
    iterations: usize,
    /// Restarts (the first from the convex surrogate).
    #[arg(long, default_value_t = 3)]
    restarts: usize,
}

struct PairSpec {
    mesh1: PathBuf,
    vts1: PathBuf,
    mesh2: PathBuf,
    vts2: PathBuf,
}

fn parse_pairs(path: &Path) -> Result<Vec<PairSpec>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            [a, b] => out.push(PairSpec {
                mesh1: dir.join(format!("{a}.off")),
                vts1: dir.join("corres").join(format!("{a}.vts")),
                mesh2: dir.join(format!("{b}.off")),
                vts2: dir.join("corres").join(format!("{b}.vts")),
            }),
            [m1, v1, m2, v2] => {
                out.push(PairSpec {
                    mesh1: dir.join(m1),
                    vts1: dir.join(v1),
                    mesh2: dir.join(m2),
                    vts2: dir.join(v2),
                });
            }
            _ => bail!(
                "{} line {}: expected `A B` or `A.off A.vts B.off B.vts`, found {} fields",
                path.display(),
                i + 1,
                t.len()
            ),
        }
    }
    if out.is_empty() {
        bail!("{}: no training pair", path.display());
    }
    Ok(out)
}

/// Trains and writes the model.
pub(crate) fn run(args: &LearnArgs, quiet: bool) -> Result<()> {
    if args.out.extension().is_none_or(|e| e != "json") {
        bail!("--out {} must end in .json", args.out.display());
    }
    if args.k > args.basis {
        bail!("-k {} exceeds --basis {}", args.k, args.basis);
    }
    let specs = parse_pairs(&args.train)?;
    let opts = EigsOptions::default();
    let spinner = Spinner::new(quiet, format!("reading {} training pairs", specs.len()));
    let say = |m: String| {
        if let Some(bar) = spinner.handle() {
            bar.set_message(m);
        }
    };
    // The recipe is fixed once from the first reference's spectrum.
    let first = opsurf_mesh_io::read(&specs[0].mesh1)
        .with_context(|| format!("cannot read {}", specs[0].mesh1.display()))?;
    say(format!("basis of {}", specs[0].mesh1.display()));
    let (b0, _) =
        opsurf_spectral::laplacian_basis(&first, args.basis, opsurf_fem_operators::MassKind::Lumped, &opts)
            .with_context(|| format!("basis of {}", specs[0].mesh1.display()))?;
    let A0 = opsurf_fem_operators::mass(&first, opsurf_fem_operators::MassKind::Lumped);
    let area0: f64 = A0.val().iter().sum();
    let recipe = DescriptorRecipe::from_spectrum(&b0.Lambda, area0, args.basis, args.hks, args.wks)?;
    // The first reference's basis is reused for its prepared shape (no second eigensolve).
    let first_shape = PreparedShape::from_parts(b0, A0, &recipe)
        .with_context(|| format!("descriptors of {}", specs[0].mesh1.display()))?;
    let mut cache: Vec<(PathBuf, PreparedShape)> = vec![(specs[0].mesh1.clone(), first_shape)];
    let mut prepare = |path: &Path| -> Result<usize> {
        if let Some(i) = cache.iter().position(|(p, _)| p == path) {
            return Ok(i);
        }
        say(format!("preparing {}", path.display()));
        let mesh = opsurf_mesh_io::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        let shape = PreparedShape::new(&mesh, args.basis, &recipe, &opts)
            .with_context(|| format!("basis and descriptors of {}", path.display()))?;
        cache.push((path.to_path_buf(), shape));
        Ok(cache.len() - 1)
    };
    let mut index_pairs = Vec::new();
    for spec in &specs {
        let (i, j) = (prepare(&spec.mesh1)?, prepare(&spec.mesh2)?);
        let v1 = opsurf_mesh_io::corres::read_vts(&spec.vts1)?;
        let v2 = opsurf_mesh_io::corres::read_vts(&spec.vts2)?;
        let gt = Correspondences::from_rows(&v1, &v2)
            .with_context(|| format!("{} vs {}", spec.vts1.display(), spec.vts2.display()))?;
        index_pairs.push((i, j, gt));
    }
    let mut pairs = Vec::new();
    for (i, j, gt) in &index_pairs {
        pairs.push(
            PairProblem::new(&cache[*i].1, &cache[*j].1, args.k, args.k, Some(gt))
                .with_context(|| format!("pair {} / {}", cache[*i].0.display(), cache[*j].0.display()))?,
        );
    }
    let same_reference = index_pairs.iter().all(|(i, _, _)| *i == index_pairs[0].0);
    let reference = same_reference.then(|| &cache[index_pairs[0].0].1);
    let config = LearnConfig {
        train: TrainConfig {
            weighted: WeightedConfig { mu: args.mu, ..WeightedConfig::default() },
            optimizer: match args.optimizer {
                OptimizerArg::Projected => Optimizer::ProjectedGradient,
                OptimizerArg::Mirror => Optimizer::MirrorDescent,
            },
            max_iterations: args.iterations,
            restarts: args.restarts,
            ..TrainConfig::default()
        },
        subspace_dim: (args.subspace > 0).then_some(args.subspace),
    };
    let restarts = args.restarts;
    let (mut model, info, _) = learn(&pairs, reference, &recipe, args.basis, &config, &mut |p| {
        say(format!(
            "training: restart {}/{restarts}, iteration {}, loss {:.6e}",
            p.restart + 1,
            p.iteration + 1,
            p.loss
        ));
    })?;
    let confidence = match reference {
        Some(r) if model.subspace.is_some() => {
            // The shared reference is the first pair's shape 1, the mesh read above.
            say(format!("confidence on {}", specs[0].mesh1.display()));
            let training: Vec<(&PreparedShape, &Correspondences)> =
                index_pairs.iter().map(|(_, j, gt)| (&cache[*j].1, gt)).collect();
            Some(
                model
                    .measure_confidence(&first, r, &training, &ConfidenceOptions::default())
                    .context("measuring the confidence of the subspace maps")?,
            )
        }
        _ => None,
    };
    spinner.finish();
    model.save(&args.out)?;
    if !quiet {
        eprintln!(
            "{} pairs, {} descriptors: loss {:.6e} (uniform) -> {:.6e} (learned){}; wrote {}",
            pairs.len(),
            recipe.n_descriptors(),
            info.uniform_loss,
            info.final_loss,
            if let Some(c) = &confidence {
                format!(
                    ", with stable subspace and confidence (mean training error {:.4} of sqrt(area))",
                    c.mean_training_error
                )
            } else if model.subspace.is_some() {
                ", with stable subspace".to_owned()
            } else {
                ", no subspace (pairs do not share shape 1)".to_owned()
            },
            args.out.display()
        );
    }
    Ok(())
}
