"""Peer timings of shape-difference operators, run by `cargo xtask bench --peers`.

On the tori of the opsurf benchmarks (benches/lib.rs, rebuilt with the same formula and order):

* libigl: cotmatrix + massmatrix(FULL) from positions  <->  opsurf assemble (W and Galerkin A
  from positions through W(x; a), A(a));
* pyFM: compute_SD(SD_type="semican") with k1 = k (area and conformal source-truncated
  operators FM.T @ A2 @ FM, pinv(diag(evals1)) @ FM.T @ W2 @ FM through a vertex permutation)
  <->  opsurf source_truncated_k<k> (area and L2-conformal).

The permutation is i -> (7919 i + 13) mod n and Phi a fixed pseudo-random n x k matrix, as in
benches/benches/shape_diff.rs. Sizes: 5k (and 50k without --quick-like size restrictions).
Prints a JSON list of {peer, variant, compare, size, median_ns, runs}; progress on stderr.
"""

import argparse
import json
import os
import sys
import types

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from assembly import RADII, TORI, log, median_time, torus  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default=None)
    ap.add_argument("--shared", default=None)
    ap.add_argument("--workdir", default=None)
    args = ap.parse_args()
    wanted = {"5k", "50k"} if args.sizes is None else {s.strip() for s in args.sizes.split(",")}
    try:
        import igl
    except ImportError as e:
        igl = None
        log(f"peers: skipping libigl (not importable: {e})")
    try:
        from pyFM.spectral.shape_difference import compute_SD
    except ImportError as e:
        compute_SD = None
        log(f"peers: skipping pyFM (not importable: {e})")
    out = []

    def record(peer, variant, compare, size, fn):
        median, runs = median_time(fn)
        log(f"peers: {peer} {variant} {size}: {median * 1e3:.3f} ms ({runs} runs)")
        out.append(dict(peer=peer, variant=variant, compare=compare, size=size, median_ns=median * 1e9, runs=runs))

    for label, nu, nv in TORI:
        if label not in wanted:
            continue
        V, F = torus(RADII[0], RADII[1], nu, nv)
        n = len(V)
        if igl is None:
            continue
        full = igl.MASSMATRIX_TYPE_FULL
        record("libigl", "cotmatrix+massmatrix(FULL)", "assemble", label,
               lambda: (igl.cotmatrix(V, F), igl.massmatrix(V, F, full)))
        if compute_SD is None:
            continue
        W = (-igl.cotmatrix(V, F)).tocsc()
        A = igl.massmatrix(V, F, full).tocsc()
        p2p = (7919 * np.arange(n) + 13) % n
        for k in (20, 50, 100, 200):
            i, j = np.meshgrid(np.arange(n), np.arange(k), indexing="ij")
            Phi = (((i * 31 + j * 17) % 101).astype(np.float64) - 50.0) / 50.0
            mesh1 = types.SimpleNamespace(eigenvectors=Phi, eigenvalues=np.arange(k, dtype=np.float64))
            mesh2 = types.SimpleNamespace(A=A, W=W, n_vertices=n)
            record("pyFM", f"compute_SD(semican, k1={k})", f"source_truncated_k{k}", label,
                   lambda: compute_SD(mesh1, mesh2, k1=k, p2p=p2p, SD_type="semican"))
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
