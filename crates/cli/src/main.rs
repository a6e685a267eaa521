//! `opsurf`: the command-line tool of the opsurf workspace.
//!
//! Subcommands:
//! * `opsurf info MESH [--json]` prints the mesh report (counts, area, bounding box, components,
//!   boundaries, genus, manifoldness, orientation, degenerate faces);
//! * `opsurf generate icosphere|torus|grid … --out FILE` writes an analytic mesh;
//! * `opsurf render MESH --out FILE.png [--field FILE.npy]` draws a PNG picture of a mesh;
//! * `opsurf basis MESH -k K [--mass lumped|voronoi|galerkin] [--out FILE.npy] [--json]`
//!   computes the Laplace–Beltrami basis and writes Φ and Λ as `.npy`;
//! * `opsurf descriptors MESH --kind hks|wks [-k K] [-n N] --out FILE.npy` writes HKS or WKS;
//! * `opsurf geodesic MESH --source I [--out FILE.npy] [--colored FILE.ply]` computes
//!   geodesic distances by the heat method;
//! * `opsurf match SOURCE TARGET --out DIR [--k K] [--gt …]` computes a dense correspondence
//!   (functional maps: WKS fit, ZoomOut) and writes the map, the functional map, a report and
//!   coloured meshes to DIR;
//! * `opsurf eval MAP --source S --target T --gt GT` computes the geodesic error of a map;
//! * `opsurf make-pair --out DIR` writes an analytic source, a twisted, moved and permuted
//!   target, and the ground-truth map between them (a matching demo with known answer);
//! * `opsurf learn --train PAIRS_FILE --out model.json` learns descriptor weights and a stable
//!   subspace from pairs with ground truth (thesis ch. 5);
//! * `opsurf flow SOURCE TARGET --fmap FILE [--init identity|symmetry|MAP.txt] --out DIR` flows a
//!   continuous map along vector fields towards a functional map (thesis ch. 6);
//! * `opsurf shape-diff BASE SHAPE... --k K --out DIR` writes the shape difference operators of
//!   every shape relative to the base and the PCA shape space of the collection;
//! * `opsurf reconstruct BASE --operators DIR --out FILE` reconstructs a shape from the
//!   truncated shape differences written by `opsurf shape-diff`, with a residual report;
//! * `opsurf transfer SOURCE_REST SOURCE_POSE TARGET_REST --out pose.ply [--map FILE]` transfers
//!   a deformation through a functional map (no pointwise correspondence in the solve).
//!
//! Errors are printed to stderr as `error: …` and the exit status is 1.
//! Messages about progress go to stderr (silenced by `--quiet`); results go to stdout or files.

mod basis;
mod descriptors;
mod eval;
mod flow;
mod generate;
mod geodesic;
mod info;
mod learn;
mod make_pair;
mod match_cmd;
mod progress;
mod reconstruct;
mod render;
mod shape_diff;
mod transfer;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// mimalloc instead of the system allocator. The pipeline allocates and frees buffers of
/// megabytes many times (embeddings, product tiles, Krylov bases); glibc returns them to the
/// system and the next call faults them in again. Measured on `opsurf match` of the 5k TOSCA
/// cat0 → cat1 on two threads: pipeline 0.53 s → 0.46 s (medians of 5 runs, three rounds
/// interleaved with the system allocator). The price is memory kept for reuse: peak resident
/// size 84 → 135 MB on that pair, 860 → 930 MB on the 52k michael11 → michael12.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Functional representations of surfaces: meshes, operators, bases, descriptors, geodesics.
#[derive(Parser, Debug)]
#[command(name = "opsurf", version, about, long_about = None)]
struct Cli {
    /// No progress messages or bars on stderr.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the mesh report: counts, area, bounding box, components, boundaries, genus,
    /// manifoldness, orientation, degenerate and duplicate faces.
    Info(info::InfoArgs),
    /// Compute the k smallest eigenpairs of W φ = λ A φ and write Φ and Λ as .npy files.
    Basis(basis::BasisArgs),
    /// Compute heat or wave kernel signatures per vertex and write them as .npy.
    Descriptors(descriptors::DescriptorArgs),
    /// Geodesic distances from source vertices (heat method), as .npy or text.
    Geodesic(geodesic::GeodesicArgs),
    /// Flow a continuous map along tangent vector fields until its functional map approaches
    /// a given one (thesis ch. 6); writes barycentric and vertex maps.
    Flow(flow::FlowArgs),
    /// Write an analytic mesh (icosphere, torus, grid); the format follows the extension.
    Generate(generate::GenerateArgs),
    /// Shape difference operators (area, conformal, offset) of shapes relative to a base, and
    /// their PCA shape space.
    ShapeDiff(shape_diff::ShapeDiffArgs),
    /// Draw a mesh to PNG, coloured by position or by a per-vertex scalar field (.npy).
    Render(render::RenderArgs),
    /// Match SOURCE to TARGET (functional maps + ZoomOut) and write the maps, a report and
    /// coloured meshes to a directory.
    Match(match_cmd::MatchArgs),
    /// Geodesic error of a SOURCE → TARGET vertex map against ground truth.
    Eval(eval::EvalArgs),
    /// Write an analytic SOURCE, a deformed, moved and permuted TARGET and the ground truth.
    MakePair(make_pair::MakePairArgs),
    /// Learn descriptor weights and a stable subspace from training pairs with ground truth.
    Learn(learn::LearnArgs),
    /// Reconstruct a shape from its truncated (intrinsic + offset) shape differences.
    Reconstruct(reconstruct::ReconstructArgs),
    /// Transfer a deformation of a source shape to a target through a functional map.
    Transfer(transfer::TransferArgs),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with status 0; usage errors are errors like any other.
            let _ = e.print();
            return if e.use_stderr() { ExitCode::FAILURE } else { ExitCode::SUCCESS };
        }
    };
    let result = match &cli.command {
        Command::Info(args) => info::run(args),
        Command::Basis(args) => basis::run(args, cli.quiet),
        Command::Descriptors(args) => descriptors::run(args, cli.quiet),
        Command::Geodesic(args) => geodesic::run(args, cli.quiet),
        Command::Generate(args) => generate::run(args, cli.quiet),
        Command::Flow(args) => flow::run(args, cli.quiet),
        Command::ShapeDiff(args) => shape_diff::run(args, cli.quiet),
        Command::Render(args) => render::run(args),
        Command::Match(args) => match_cmd::run(args, cli.quiet),
        Command::Eval(args) => eval::run(args, cli.quiet),
        Command::MakePair(args) => make_pair::run(args, cli.quiet),
        Command::Learn(args) => learn::run(args, cli.quiet),
        Command::Reconstruct(args) => reconstruct::run(args, cli.quiet),
        Command::Transfer(args) => transfer::run(args, cli.quiet),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes joined by `: `, skipping a cause whose text the message already
/// contains (library errors often repeat their source in their own message).
fn message(e: &anyhow::Error) -> String {
    let mut s = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if s.contains(&text) {
            continue;
        }
        if !s.is_empty() {
            s.push_str(": ");
        }
        s.push_str(&text);
    }
    s
}
