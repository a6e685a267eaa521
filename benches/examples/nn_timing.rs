//! Timings of the spectral nearest-neighbour conversions of one functional map, printed as
//! one JSON line: the standard conversion `T_21` alone, the reverse map `T_12` alone, and both
//! from one product (`nn::nearest_neighbors_two_way`), each the median of `--runs` runs.
//!
//! ```text
//! cargo run --release -p opsurf-benches --example nn_timing -- SOURCE TARGET [-k 100] [--threads 1] [--runs 15]
//! ```
//!
//! The map is the one `match_shapes` computes with its defaults (shape 1 = TARGET, shape 2 =
//! SOURCE, as `opsurf match`), truncated to k × k; the line also says whether the two-way
//! result equals the two separate conversions.

#![allow(clippy::print_stdout, clippy::print_stderr)]

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use opsurf_benches::option_value;
use opsurf_fmap::nn::{nearest_neighbors, nearest_neighbors_two_way};
use opsurf_fmap::{NoProgress, PipelineConfig, match_shapes};
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    opsurf_benches::example_main("nn_timing", run)
}

fn median(mut t: Vec<f64>) -> f64 {
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn run() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let (mut k, mut threads, mut runs) = (100usize, 1usize, 15usize);
    let mut paths = Vec::new();
    while let Some(a) = args.next() {
        match a.as_str() {
            "-k" => k = option_value(&mut args, "-k")?,
            "--threads" => threads = option_value(&mut args, "--threads")?,
            "--runs" => runs = option_value::<usize>(&mut args, "--runs")?.max(1),
            _ => paths.push(a),
        }
    }
    let [source, target] = paths.as_slice() else {
        return Err("usage: nn_timing SOURCE TARGET [-k K] [--threads T] [--runs R]".into());
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| e.to_string())?;
    let load = |p: &str| opsurf_mesh_io::read(p).map_err(|e| format!("{p}: {e}"));
    let (mesh2, mesh1) = (load(source)?, load(target)?);
    pool.install(|| {
        faer::set_global_parallelism(if threads > 1 { Par::rayon(threads) } else { Par::Seq });
        let config = PipelineConfig { k_basis: k.max(100), ..PipelineConfig::default() };
        let result = match_shapes(&mesh1, &mesh2, &config, &mut NoProgress).map_err(|e| e.to_string())?;
        let kk = k.min(result.C_12.k1()).min(result.C_12.k2());
        let C = result.C_12.C_12().submatrix(0, 0, kk, kk);
        let Phi1 = result.basis1.Phi.as_ref().subcols(0, kk);
        let Phi2 = result.basis2.Phi.as_ref().subcols(0, kk);
        let mut emb1 = Mat::<f64>::zeros(Phi1.nrows(), kk);
        matmul(emb1.as_mut(), Accum::Replace, Phi1, C.transpose(), 1.0, Par::Seq);
        let mut emb2 = Mat::<f64>::zeros(Phi2.nrows(), kk);
        matmul(emb2.as_mut(), Accum::Replace, Phi2, C, 1.0, Par::Seq);
        let gamma = 2.0 * (2 * kk + 4) as f64 * f64::EPSILON * C.norm_l2();
        let time = |f: &mut dyn FnMut()| {
            median(
                (0..runs)
                    .map(|_| {
                        let t = Instant::now();
                        f();
                        t.elapsed().as_secs_f64()
                    })
                    .collect(),
            )
        };
        let (mut fwd, mut rev, mut both) = (None, None, None);
        let t_fwd = time(&mut || fwd = Some(nearest_neighbors(Phi2, emb1.as_ref()).map(|n| n.index)));
        let t_rev = time(&mut || rev = Some(nearest_neighbors(Phi1, emb2.as_ref()).map(|n| n.index)));
        let t_both = time(&mut || {
            both = Some(
                nearest_neighbors_two_way(Phi2, emb1.as_ref(), Phi1, emb2.as_ref(), gamma)
                    .map(|(f, r)| (f.index, r.index)),
            )
        });
        let unwrap = |r: Option<opsurf_fmap::Result<Vec<u32>>>| r.ok_or("not run".to_string())?.map_err(|e| e.to_string());
        let (fwd, rev) = (unwrap(fwd)?, unwrap(rev)?);
        let (bf, br) = both.ok_or("not run")?.map_err(|e| e.to_string())?;
        println!(
            "{{\"n1\":{},\"n2\":{},\"k\":{kk},\"threads\":{threads},\"runs\":{runs},\"forward_s\":{t_fwd:.4},\
             \"reverse_s\":{t_rev:.4},\"two_way_s\":{t_both:.4},\"two_way_over_forward\":{:.3},\"equal\":{}}}",
            Phi1.nrows(),
            Phi2.nrows(),
            t_both / t_fwd,
            bf == fwd && br == rev
        );
        Ok(())
    })
}
