"""Peer timing of the Laplace-Beltrami eigensolve, run by `cargo xtask bench --peers`.

scipy.sparse.linalg.eigsh(W, k=100, M=A, sigma=-0.01) (shift-invert ARPACK with SuperLU, as
pyFM does), with W = -libigl cotmatrix and A the barycentric lumped mass, on the 5k and 50k
tori of benches/lib.rs  <->  opsurf eigs_k100/<size>.

Prints a JSON list of {peer, variant, compare, size, median_ns, runs} on stdout.

Single-problem mode (next to `cargo run --release -p opsurf-benches --example eigs_timing`):
`python xtask/peers/eigs.py --mesh MESH|torus:50k|torus:200k -k 100 [--out-evals FILE]` times one
eigsh call (no warm-up) on that mesh and prints one JSON object (wall time, peak resident memory
of the process before and after the solve, in MiB).
"""

import argparse
import json
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from assembly import RADII, TORI, log, median_time, torus  # noqa: E402

SIZES = ("5k", "50k")
K = 100


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default=None)
    ap.add_argument("--shared", default=None)
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--mesh", default=None, help="single-problem mode: a mesh file or torus:<size>")
    ap.add_argument("-k", type=int, default=K)
    ap.add_argument("--out-evals", default=None)
    args = ap.parse_args()
    if args.mesh is not None:
        single(args)
        return
    wanted = None if args.sizes is None else {s.strip() for s in args.sizes.split(",")}
    out = []
    try:
        import igl
        import scipy.sparse.linalg as sla
    except ImportError as e:
        log(f"peers: skipping scipy eigsh (not importable: {e})")
        json.dump(out, sys.stdout)
        return
    for label, nu, nv in TORI:
        if label not in SIZES or (wanted is not None and label not in wanted):
            continue
        V, F = torus(RADII[0], RADII[1], nu, nv)
        W = (-igl.cotmatrix(V, F)).tocsc()
        A = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC).tocsc()
        median, runs = median_time(lambda: sla.eigsh(W, k=K, M=A, sigma=-0.01), min_runs=3, min_seconds=0.0)
        log(f"peers: scipy eigsh k={K} {label}: {median:.3f} s ({runs} runs)")
        out.append(dict(peer="scipy", variant=f"eigsh k={K} sigma=-0.01 lumped", compare=f"eigs_k{K}",
                        size=label, median_ns=median * 1e9, runs=runs))
    json.dump(out, sys.stdout, indent=1)
    print()


def single(args):
    """Times one eigsh call on one mesh (lumped barycentric mass, sigma = -0.01)."""
    import time

    import igl
    import numpy as np
    import scipy.sparse.linalg as sla

    if args.mesh.startswith("torus:"):
        label = args.mesh.split(":", 1)[1]
        (nu, nv), = [(a, b) for (lab, a, b) in TORI if lab == label]
        V, F = torus(RADII[0], RADII[1], nu, nv)
    else:
        V, F = igl.read_triangle_mesh(args.mesh)
    W = (-igl.cotmatrix(V, F)).tocsc()
    A = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC).tocsc()
    import resource

    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t0 = time.perf_counter()
    evals, _ = sla.eigsh(W, k=args.k, M=A, sigma=-0.01)
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    evals = np.sort(evals)
    if args.out_evals:
        np.savetxt(args.out_evals, evals, fmt="%.17e")
    print(json.dumps(dict(peer="scipy eigsh", source=args.mesh, n=len(V), k=args.k, wall_s=round(wall, 3),
                          lambda_k=float(evals[-1]), peak_rss_before_mib=round(rss_before),
                          peak_rss_mib=round(rss))))


if __name__ == "__main__":
    main()
