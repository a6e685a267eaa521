"""Peer run of the functional-map pipeline with pyFM 1.3.1, run by `cargo xtask bench --peers`.

Settings matched to opsurf's `match_shapes` defaults (crates/fmap/src/pipeline.rs) and to
`opsurf match` (crates/cli/src/match_cmd.rs):

* mesh1 = TARGET, mesh2 = SOURCE, so pyFM's p2p_21 is the SOURCE -> TARGET vertex map
  (opsurf's map.txt = T_21 with the same roles);
* preprocess: k_process = 100 eigenpairs (lumped mass, sigma = -0.01), WKS with n_descr = 100
  energies from k_descr = 100 eigenpairs, subsample_step = 5 (20 descriptors), A-normalised columns;
* fit: K = (30, 30), w_descr = 0.1, w_lap = 1e-3, w_dcomm = 1, the squared-difference
  Laplacian mask (use_resolvent_laplacian = False) with the legacy weighting
  (normalize_weights = False: the mask divided by its sum), which is opsurf's energy up to a
  common factor; pyFM minimises it with L-BFGS-B, opsurf exactly. Two variants: `off`
  (w_orient = 0) and `on` (w_orient = 1, relative, orientation-preserving: opsurf's
  `opsurf match` default);
* init p2p: FM_to_p2p (standard, kd-tree); ICP: icp_refine(nit = 10); ZoomOut from the ICP map:
  zoomout_refine(FM_icp, nit = 14, step = 5): 30 -> 100 (dense, where opsurf samples 500
  points), then the p2p map at 100;
* the gorilla/human family (non-isometric) follows opsurf's `PipelineConfig::non_isometric`
  (`opsurf match --preset non-isometric`) instead: K = (50, 50) and ZoomOut from the fitted map,
  50 -> 100 (nit = 10, step = 5); ICP from the fit is still run and scored, but ZoomOut does not
  start from it.

Pairs (from --shared): TOSCA remeshed cat and centaur pairs of test_pairs.txt (the first
--pairs-per-family of each, default 2), TOSCA hires cat0 -> cat1 and michael11 -> michael12
(skipped with --no-hires), and the first --gorilla-pairs (default 2) gorilla/human non-isometric pairs.

Writes `<workdir>/fmap/pyfm.json` (per pair and variant: stage timings in seconds and the
paths of the point maps, one .npy of int64 per stage: init, icp, zoomout) and prints a JSON list of
{peer, variant, compare, size, median_ns, runs} on stdout for the opsurf benchmarks
`fmap_<stage>/<size>` (5k: remeshed cat0 -> cat1; 50k: hires michael11 -> michael12).
The geodesic errors of these maps are computed by opsurf's own evaluator (the same one for
both libraries): `cargo xtask fmap-record-pyfm` evaluates them and writes the small committed
file `xtask/peers/fmap_pyfm_results.json`, which `cargo xtask verify` (group fmap) compares
opsurf's errors with.
"""

import argparse
import json
import os
import sys
import time

THREADS = os.environ.get("OPSURF_PEER_THREADS", "2")
os.environ.setdefault("OPENBLAS_NUM_THREADS", THREADS)
os.environ.setdefault("OMP_NUM_THREADS", THREADS)

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from assembly import log  # noqa: E402

K_PROCESS = 100
K_FIT = 30
# Every 5th WKS column (pyFM's subsample_step): 20 descriptors in every term. With all 100 the
# commutativity and orientation operators make pyFM's L-BFGS fit take minutes at 5k vertices.
DESCR_STEP = 5
N_DESCR = 100
ZO_NIT, ZO_STEP = 14, 5
# (k_fit, ZoomOut starts from the ICP map) per family; the others use (K_FIT, True).
SCHEDULES = {"gorilla_human": (50, False)}
K_FINAL = K_FIT + ZO_NIT * ZO_STEP


def schedule(family):
    return SCHEDULES.get(family, (K_FIT, True))


def families(shared, per_family, hires, gorilla_pairs=8):
    """(family, source name, target name, source path, target path) for every pair."""
    out = []
    rem = os.path.join(shared, "data", "tosca", "remeshed_5k")
    pairs_file = os.path.join(rem, "test_pairs.txt")
    if os.path.exists(pairs_file):
        with open(pairs_file) as f:
            pairs = [line.split() for line in f if line.strip()]
        for fam in ("cat", "centaur"):
            sel = [p for p in pairs if p[0].rstrip("0123456789") == fam][:per_family]
            for s, t in sel:
                out.append((f"tosca_{fam}", s, t, os.path.join(rem, s + ".off"), os.path.join(rem, t + ".off")))
    if hires:
        hd = os.path.join(shared, "data", "tosca", "hires")
        for s, t in (("cat0", "cat1"), ("michael11", "michael12")):
            if os.path.exists(os.path.join(hd, s + ".off")):
                out.append(("tosca_hires_" + s.rstrip("0123456789"), s, t,
                            os.path.join(hd, s + ".off"), os.path.join(hd, t + ".off")))
    gd = os.path.join(shared, "data", "nonisometric", "tosca_gorilla_human_5k")
    gp = os.path.join(gd, "test_pairs.txt")
    if os.path.exists(gp):
        with open(gp) as f:
            for line in [line for line in f if line.strip()][:gorilla_pairs]:
                if line.strip():
                    s, t = line.split()
                    out.append(("gorilla_human", s, t, os.path.join(gd, s + ".off"), os.path.join(gd, t + ".off")))
    return out


VARIANTS = {"off": 0.0, "on": 1.0}  # w_orient


def run_pair(TriMesh, FunctionalMapping, path_s, path_t, variants, k_fit=K_FIT, zoomout_from_icp=True):
    """The pipeline on one pair, one preprocessing shared by the variants; returns
    {variant: (timings, maps)} (each variant's timings include the shared preprocessing)."""
    t0 = time.perf_counter()
    mesh_s = TriMesh.load(path_s)
    mesh_t = TriMesh.load(path_t)
    t_load = time.perf_counter() - t0
    model = FunctionalMapping(mesh_t, mesh_s)  # mesh1 = TARGET, mesh2 = SOURCE
    t0 = time.perf_counter()
    model.preprocess(n_descr=N_DESCR, descr_type="WKS", k_process=K_PROCESS, k_descr=K_PROCESS,
                     subsample_step=DESCR_STEP)
    t_pre = time.perf_counter() - t0
    out = {}
    for var in variants:
        t = {"load": t_load, "preprocess": t_pre}
        t0 = time.perf_counter()
        model.fit(K=(k_fit, k_fit), w_descr=1e-1, w_lap=1e-3, w_dcomm=1, w_orient=VARIANTS[var],
                  use_resolvent_laplacian=False, normalize_weights=False)
        t["fit"] = time.perf_counter() - t0
        FM_init = model.FM_12.copy()
        t0 = time.perf_counter()
        p2p_init = model.get_p2p(FM_init)
        t["initial_point_map"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        FM_icp = model.icp_refine(FM_init, nit=10)
        p2p_icp = model.get_p2p(FM_icp)
        t["icp"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        start = FM_icp if zoomout_from_icp else FM_init
        FM_zo = model.zoomout_refine(start, nit=(K_FINAL - k_fit) // ZO_STEP, step=ZO_STEP)
        p2p_zo = model.get_p2p(FM_zo)
        t["zoomout"] = time.perf_counter() - t0
        # The pipeline opsurf runs by default: preprocess, fit, init p2p, ICP, ZoomOut.
        t["pipeline"] = t["preprocess"] + t["fit"] + t["initial_point_map"] + t["icp"] + t["zoomout"]
        out[var] = (t, {"init": p2p_init, "icp": p2p_icp, "zoomout": p2p_zo})
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default=None)
    ap.add_argument("--shared", default=None)
    ap.add_argument("--workdir", default="target/bench/peers")
    ap.add_argument("--pairs-per-family", type=int, default=int(os.environ.get("OPSURF_FMAP_PAIRS", "2")))
    ap.add_argument("--no-hires", action="store_true", default=os.environ.get("OPSURF_FMAP_NO_HIRES") == "1")
    ap.add_argument("--no-real", action="store_true", help="only the benchmark pairs' timings")
    ap.add_argument("--no-bench", action="store_true", default=os.environ.get("OPSURF_FMAP_NO_BENCH") == "1",
                    help="only the real pairs (no timing of the benchmark pairs)")
    ap.add_argument("--gorilla-pairs", type=int, default=int(os.environ.get("OPSURF_FMAP_GORILLA_PAIRS", "2")))
    ap.add_argument("--variants", default=os.environ.get("OPSURF_FMAP_VARIANTS", "on,off"))
    args = ap.parse_args()
    out = []
    try:
        from pyFM.functional import FunctionalMapping
        from pyFM.mesh import TriMesh
    except ImportError as e:
        log(f"peers: skipping pyFM (not importable: {e})")
        json.dump(out, sys.stdout)
        return
    wanted = None if args.sizes is None else {s.strip() for s in args.sizes.split(",")}

    # Benchmark pairs (benches/benches/fmap.rs): "5k" = TOSCA remeshed cat0 -> cat1 (about 5k
    # vertices), "50k" = TOSCA hires michael11 -> michael12 (52,565 vertices).
    bench_pairs = []
    if args.shared and not args.no_bench:
        bench_pairs = [
            ("5k", os.path.join(args.shared, "data", "tosca", "remeshed_5k", "cat0.off"),
             os.path.join(args.shared, "data", "tosca", "remeshed_5k", "cat1.off")),
            ("50k", os.path.join(args.shared, "data", "tosca", "hires", "michael11.off"),
             os.path.join(args.shared, "data", "tosca", "hires", "michael12.off")),
        ]
    timed = {}
    for label, ps, pt in bench_pairs:
        if (wanted is not None and label not in wanted) or not os.path.exists(ps):
            continue
        timed[(ps, pt)] = run_pair(TriMesh, FunctionalMapping, ps, pt, ["on"])
        t = timed[(ps, pt)]["on"][0]
        log(f"peers: pyFM pipeline {label}: " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
        for stage in ("pipeline", "preprocess", "fit", "initial_point_map", "icp", "zoomout"):
            out.append(dict(peer="pyFM", variant=f"{stage} (K={K_FIT}, WKS 100, dcomm 1, orient 1, ICP 10, ZoomOut {K_FIT}->100 step 5)",
                            compare=f"fmap_{stage}", size=label, median_ns=t[stage] * 1e9, runs=1))

    if args.shared and not args.no_real:
        workdir = os.path.join(args.workdir, "fmap")
        os.makedirs(workdir, exist_ok=True)
        record = dict(peer="pyFM", version=_version(), threads=THREADS,
                      settings=dict(k_process=K_PROCESS, k_fit=K_FIT, n_descr=N_DESCR, subsample_step=DESCR_STEP, w_descr=0.1, w_lap=1e-3,
                                    w_dcomm=1, w_orient=VARIANTS, laplacian_mask="squared difference",
                                    normalize_weights=False,
                                    zoomout=f"{K_FIT}->{K_FINAL} step {ZO_STEP} from the ICP map", icp_nit=10,
                                    schedules={f: dict(k_fit=k, zoomout=f"{k}->{K_FINAL} step {ZO_STEP} from the "
                                                       + ("ICP map" if i else "fitted map"))
                                               for f, (k, i) in SCHEDULES.items()}),
                      pairs=[])
        variants = [v.strip() for v in args.variants.split(",") if v.strip() in VARIANTS]
        for fam, s, tname, ps, pt in families(args.shared, args.pairs_per_family, not args.no_hires, args.gorilla_pairs):
            k_fit, from_icp = schedule(fam)
            runs = run_pair(TriMesh, FunctionalMapping, ps, pt, variants, k_fit, from_icp)
            for var in variants:
                t, maps = runs[var]
                files = {}
                for stage, p2p in maps.items():
                    path = os.path.join(workdir, f"{fam}__{s}__{tname}.{var}.{stage}.npy")
                    np.save(path, np.asarray(p2p, dtype=np.int64))
                    files[stage] = os.path.abspath(path)
                log(f"peers: pyFM {fam} {s} -> {tname} (orientation {var}): "
                    + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
                record["pairs"].append(dict(family=fam, source=s, target=tname, variant=var, source_path=ps,
                                            target_path=pt, timings=t, maps=files, k_fit=k_fit,
                                            zoomout_from="icp" if from_icp else "fit"))
                with open(os.path.join(workdir, "pyfm.json"), "w") as f:
                    json.dump(record, f, indent=1)
    json.dump(out, sys.stdout, indent=1)
    print()


def _version():
    try:
        import pyFM._version as v

        return getattr(v, "__version__", "unknown")
    except ImportError:
        return "unknown"


if __name__ == "__main__":
    main()
