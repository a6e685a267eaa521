//! Project automation for opsurf, run as `cargo xtask <command>` (an alias in `.cargo/config.toml`).
//!
//! * `cargo xtask verify` — reference checks against the peer outputs in `../shared/reference`
//!   (or `$OPSURF_SHARED/reference`), printed as a table and written to `target/verify.json`;
//!   exits non-zero when a check fails;
//! * `cargo xtask bench [--quick] [--peers] [--save-baseline]` — runs the criterion benchmarks,
//!   writes `target/bench/<git-rev>.json` and compares with the newest baseline committed under
//!   `benches/history/`;
//! * `cargo xtask fmap-record-pyfm` — evaluates the pyFM maps of the last `bench --peers` run
//!   with opsurf's evaluator and writes the committed `xtask/peers/fmap_pyfm_results.json`;
//! * `cargo xtask flow-experiments [--quick]` — the vector-field flow experiments (symmetry
//!   blending, map improvement) with figures under `target/flow/`;
//! * `cargo xtask learning-report` — the learning checks of `verify` alone, with the report and
//!   figures under `target/learning/`.

mod bench;
mod checks;
mod checks_deform;
mod checks_flow;
mod checks_fmap;
mod checks_learning;
mod checks_reconstruct;
mod checks_shape_diff;
mod shared;
mod verify;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// opsurf project automation.
#[derive(Parser)]
#[command(name = "cargo xtask", bin_name = "cargo xtask")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check opsurf against the stored peer outputs (needs ../shared or $OPSURF_SHARED).
    Verify,
    /// Run the criterion benchmarks and compare with the committed baseline.
    Bench(bench::Args),
    /// Evaluate the pyFM maps of the last `bench --peers` run and write xtask/peers/fmap_pyfm_results.json.
    FmapRecordPyfm,
    /// The deformation checks alone (cat/lion map inference and pose transfer; renders in
    /// target/deform), also a group of `verify`.
    DeformChecks,
    /// Vector-field flow experiments (symmetry blending, map improvement) with figures in target/flow.
    FlowExperiments {
        /// Small sizes (a few minutes).
        #[arg(long)]
        quick: bool,
    },
    /// The learning group of verify alone, with its report and figures in target/learning.
    LearningReport,
}

fn main() {
    let cli = Cli::parse();
    let result: Result<()> = match cli.command {
        Command::Verify => verify::run(),
        Command::Bench(args) => bench::run(&args),
        Command::FmapRecordPyfm => checks_fmap::record_pyfm(),
        Command::DeformChecks => checks_deform::run_alone(),
        Command::FlowExperiments { quick } => checks_flow::experiments(quick),
        Command::LearningReport => checks_learning::report(),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
