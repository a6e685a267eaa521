"""Peer timings of the infinitesimal shape difference, run by `cargo xtask bench --peers`.

A vectorised NumPy/SciPy implementation of the same operator (spec part 2 §4.2, Jacobian form)
on the tori of the opsurf benchmarks (benches/lib.rs, same formula and order), with the field of
benches/benches/deform.rs:

* Delta_U = -sum_T a_T G_T^T (J_T + J_T^T) G_T assembled as a scipy CSC matrix
  <->  opsurf deform/delta_U/<size>;
* Phi^T Delta_U Phi for a dense n x k Phi (k = 30, 60)  <->  opsurf deform/project_k<k>/<size>
  (the cost does not depend on Phi's values; a fixed pseudo-random Phi is used).

Prints a JSON list of {peer, variant, compare, size, median_ns, runs}; progress on stderr.
"""

import argparse
import json
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from assembly import RADII, TORI, log, median_time, torus  # noqa: E402


def field(V):
    x, y, z = V[:, 0], V[:, 1], V[:, 2]
    return np.stack([0.1 * y * z, 0.2 * x * x - 0.1 * z, 0.05 * x * y + 0.1 * z * z], axis=1)


def delta_u(V, F, U, sparse):
    p = V[F]  # m x 3 x 3
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    n2 = np.cross(e1, e2)
    r2 = np.einsum("ij,ij->i", n2, n2)
    area = 0.5 * np.sqrt(r2)
    grads = np.empty_like(p)
    for c in range(3):
        e = p[:, (c + 2) % 3] - p[:, (c + 1) % 3]
        grads[:, c] = np.cross(n2, e) / r2[:, None]
    u = U[F]  # m x 3(corner) x 3(dim)
    J = np.einsum("mka,mkb->mab", u, grads)
    S = J + np.transpose(J, (0, 2, 1))
    local = -area[:, None, None] * np.einsum("mca,mab,mdb->mcd", grads, S, grads)
    rows = np.repeat(F, 3, axis=1).ravel()
    cols = np.tile(F, (1, 3)).ravel()
    n = len(V)
    return sparse.coo_matrix((local.ravel(), (rows, cols)), shape=(n, n)).tocsc()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default=None)
    ap.add_argument("--shared", default=None)
    ap.add_argument("--workdir", default=None)
    args = ap.parse_args()
    wanted = {"5k", "50k"} if args.sizes is None else {s.strip() for s in args.sizes.split(",")}
    try:
        from scipy import sparse
    except ImportError as e:
        log(f"peers: skipping deform (scipy not importable: {e})")
        print("[]")
        return
    out = []

    def record(variant, compare, size, fn):
        median, runs = median_time(fn)
        log(f"peers: numpy/scipy {variant} {size}: {median * 1e3:.3f} ms ({runs} runs)")
        out.append(dict(peer="numpy/scipy", variant=variant, compare=compare, size=size,
                        median_ns=median * 1e9, runs=runs))

    for label, nu, nv in TORI:
        if label not in wanted:
            continue
        V, F = torus(RADII[0], RADII[1], nu, nv)
        U = field(V)
        # Checksums: symmetric, zero row sums.
        D = delta_u(V, F, U, sparse)
        assert abs(D - D.T).max() < 1e-9 * abs(D).max()
        assert np.abs(D @ np.ones(len(V))).max() < 1e-9 * abs(D).max()
        record("Delta_U (vectorised Jacobian form, COO->CSC)", "deform/delta_U", label,
               lambda: delta_u(V, F, U, sparse))
        rng = np.random.default_rng(1)
        for k in (30, 60):
            Phi = rng.standard_normal((len(V), k))
            record(f"Phi^T Delta_U Phi (k = {k})", f"deform/project_k{k}", label, lambda: Phi.T @ (D @ Phi))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
