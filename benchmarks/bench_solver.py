"""Lattice solver speed: the linear backends on one matrix, and the unilateral solve.

Run by hand (``python benchmarks/bench_solver.py [--n 5000 --nd 10 --rho 0.05]``); it
prints a Markdown table for docs/benchmarks.md. On one lattice (by default the 5000-disk
DEM-comparison sample at 10 nodes per diameter, about 1.1e6 dofs) it times, side by side
and ``--repeat`` times each (medians):

- the same SPD matrix (all contacts closed, eps-regularized) solved by each library route
  available: MKL PARDISO through ``pypardiso.spsolve``, SuperLU through
  ``scipy.sparse.linalg.spsolve`` (and ``splu``), pyamg smoothed aggregation + CG with the
  rigid-body modes; and lemsim's ``Factorization`` with ``solver=auto``;
- ``lemsim.solver.solve`` with unilateral contacts (all active-set iterations) in tension
  and compression, against one direct solve (factor + solve) of the same matrix by the
  backend ``auto`` picked, and against ``solve`` with bilateral contacts (the same code,
  system build and checks included, with one factorization).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np
import scipy.sparse.linalg as spla

from lemsim import linear
from lemsim.lattice import build_lattice
from lemsim.packing import make_packing
from lemsim.params import LatticeParams, PackingParams, SolveParams
from lemsim.solver import LatticeSystem, solve


def timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=5000)
    ap.add_argument("--nd", type=int, default=10)
    ap.add_argument("--rho", default="0.05")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-slow", action="store_true", help="leave out SuperLU and pyamg")
    args = ap.parse_args()
    rho = args.rho if args.rho == "max" else float(args.rho)
    pk = make_packing(PackingParams(n_particles=args.n, seed=1))
    lat = build_lattice(pk.x, pk.radius, pk.box, LatticeParams(nodes_per_diameter=args.nd,
                                                                 rho_m=rho))  # fmt: skip
    params = SolveParams(loading="compression")
    k = params.class_stiffness()[lat.bond_class]
    t_sys, system = timed(lambda: LatticeSystem(lat, k, -params.strain, "frictionless", "b"), 1)
    eps = params.regularization * k.min()
    data = system.values(k, eps)
    a = system.matrix(data)  # the whole symmetric matrix, for the library routes
    b = system.rhs(k)
    n = a.shape[0]
    print(f"# {platform.node()} {platform.processor() or platform.machine()}, "
          f"{args.n} disks, {args.nd} nodes/d, rho_m {args.rho}: {n} dofs, nnz {a.nnz}, "
          f"system build {t_sys:.2f} s")  # fmt: skip

    def check(x):
        return float(np.linalg.norm(a @ x - b) / np.linalg.norm(b))

    rows = []
    if linear.pardiso_available():
        import pypardiso

        def pardiso_plain():
            solver = pypardiso.PyPardisoSolver(mtype=2)
            import scipy.sparse as sp

            upper = sp.triu(a, format="csr")
            return solver.solve(upper, b)

        rows.append(
            ("pypardiso PyPardisoSolver(mtype=2).solve (upper)", *timed(pardiso_plain, args.repeat))
        )

        def pardiso_general():
            # A fresh solver each time: pypardiso.spsolve keeps the factorization of the
            # last matrix, so repeating it would time the solve phase only.
            return pypardiso.PyPardisoSolver().solve(a, b)

        rows.append(("pypardiso general LU (mtype 11)", *timed(pardiso_general, args.repeat)))
    if not args.skip_slow:
        rows.append(("scipy spsolve (SuperLU, COLAMD)",
                     *timed(lambda: spla.spsolve(a.tocsc(), b), 1)))  # fmt: skip
        import pyamg

        xy = np.column_stack([lat.node_x, lat.node_y]).ravel()
        nn = np.zeros((2 * lat.node_x.size, 3))
        nn[0::2, 0] = nn[1::2, 1] = 1.0
        nn[0::2, 2], nn[1::2, 2] = -xy[1::2], xy[0::2]
        near = nn

        def amg():
            ml = pyamg.smoothed_aggregation_solver(
                a, B=near, symmetry="symmetric", strength="symmetric", max_coarse=500
            )
            return ml.solve(b, tol=1e-10, accel="cg", maxiter=500)

        rows.append(("pyamg SA + CG, rigid-body modes (1e-10)", *timed(amg, 1)))

    def lemsim_backend(name):
        f = linear.Factorization(system.pattern, name)
        f.factor(data)
        return f.solve(b)

    for name in linear.EXACT_ORDER:
        if linear.available(name) and not (name == "superlu" and args.skip_slow):
            rows.append((f"lemsim Factorization {name}",
                         *timed(lambda name=name: lemsim_backend(name), args.repeat)))  # fmt: skip

    def lemsim_auto():
        return lemsim_backend("auto")

    t_auto, x_auto = timed(lemsim_auto, args.repeat)
    rows.append((f"lemsim Factorization auto ({linear.choose_backend('auto', n)})", t_auto,
                 x_auto))  # fmt: skip
    print("\n| route | median time (s) | relative residual |")
    print("|---|---|---|")
    for name, t, x in rows:
        print(f"| {name} | {t:.2f} | {check(x):.1e} |")
    fastest = min(t for name, t, _ in rows if not name.startswith("lemsim"))
    print(f"\nauto / fastest library route: {t_auto / fastest:.2f}")

    print("\n| loading | unilateral solve (s) | Newton steps | factorizations | solves "
          "| one direct solve (s) | ratio | bilateral `solve` (s) | ratio |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for loading in ("compression", "tension"):
        t_uni, sol = timed(lambda loading=loading: solve(lat, SolveParams(loading=loading)),
                           args.repeat)  # fmt: skip
        t_one, _ = timed(lemsim_auto, args.repeat)
        t_bil, _ = timed(lambda loading=loading: solve(lat, SolveParams(
            loading=loading, contact_law="bilateral")), args.repeat)  # fmt: skip
        print(f"| {loading} | {t_uni:.2f} | {sol.newton_iterations} | {sol.factorizations} | "
              f"{sol.linear_solves} | {t_one:.2f} | {t_uni / t_one:.2f} | {t_bil:.2f} | "
              f"{t_uni / t_bil:.2f} |")  # fmt: skip


if __name__ == "__main__":
    main()
