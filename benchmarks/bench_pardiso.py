"""PARDISO phase times under the iparm settings lemsim chooses between.

Run by hand (``MKL_NUM_THREADS=2 python benchmarks/bench_pardiso.py``, then with 1); it
prints a Markdown table for docs/benchmarks.md. On the stiffness matrix of one lattice (by
default the 5000-disk sample at 10 nodes per diameter, about 1.1e6 dofs, every contact
closed) it times lemsim's PARDISO wrapper, side by side and ``--repeat`` times each
(medians): the symbolic analysis (phase 11), a numeric factorization (22) and one solve
(33), with the classic or the two-level factorization (``iparm[23]`` 0 or 1) and with or
without conditional numerical reproducibility (``iparm[33]``), and the SHA-256 of the
solution's bytes (equal digests across runs: reproducible). With lemsim's settings it then
times the solve phase with several right-hand sides at once (``--nrhs``), per column: what a
batch of low-rank columns (the fracture loop's Woodbury updates) costs against one solve.
"""

from __future__ import annotations

import argparse
import hashlib
import statistics
import time

import numpy as np

from lemsim import linear
from lemsim.lattice import build_lattice
from lemsim.packing import make_packing
from lemsim.params import LatticeParams, PackingParams, SolveParams
from lemsim.solver import LatticeSystem


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=5000)
    ap.add_argument("--nd", type=int, default=10)
    ap.add_argument("--rho", type=float, default=0.05)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--nrhs", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64])
    args = ap.parse_args()
    pk = make_packing(PackingParams(n_particles=args.n, seed=1))
    lat = build_lattice(pk.x, pk.radius, pk.box,
                        LatticeParams(nodes_per_diameter=args.nd, rho_m=args.rho))  # fmt: skip
    params = SolveParams(loading="compression")
    k = params.class_stiffness()[lat.bond_class]
    system = LatticeSystem(lat, k, -params.strain, "frictionless", "bench")
    data = system.values(k, params.regularization * k.min())
    b = system.rhs(k)
    print(f"# {args.n} disks, {args.nd} nodes/d, rho_m {args.rho}: {b.size} dofs, "
          f"MKL threads {linear._mkl_threads()}, medians of {args.repeat}")  # fmt: skip
    print("\n| iparm[23] (two-level) | iparm[33] (CNR) | analysis (s) | numeric factor (s) "
          "| solve (s) | solution SHA-256 |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for two_level in (0, 1):
        for cnr in (0, 1):
            times: dict[str, list[float]] = {"11": [], "22": [], "33": []}
            digests = set()
            for _ in range(args.repeat):
                f = linear._Pardiso(system.pattern)
                f._iparm[23], f._iparm[33] = two_level, cnr
                f._a = np.ascontiguousarray(data)
                for phase in (11, 22, 33):
                    t0 = time.perf_counter()
                    x = f._call(phase, b if phase == 33 else None)
                    times[str(phase)].append(time.perf_counter() - t0)
                f._analysed = True
                digests.add(hashlib.sha256(x.tobytes()).hexdigest()[:12])
                del f
            med = {p: statistics.median(t) for p, t in times.items()}
            print(f"| {two_level} | {cnr} | {med['11']:.2f} | {med['22']:.2f} | {med['33']:.3f} "
                  f"| {', '.join(sorted(digests))} |")  # fmt: skip

    f = linear.Factorization(system.pattern, "pardiso")
    f.factor(data)
    f.solve(b)  # the first solve after a factorization pays for its own set-up
    rng = np.random.default_rng(0)
    print("\n| right-hand sides | solve (ms) | per column (ms) | per column / one solve |")
    print("|---|---|---|---|")
    one = None
    for m in sorted({1, *args.nrhs}):
        rhs = rng.standard_normal((b.size, m)) if m > 1 else rng.standard_normal(b.size)
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            f.solve(rhs)
            times.append(time.perf_counter() - t0)
        per = statistics.median(times) / m
        one = per if one is None else one  # m = 1 comes first
        print(f"| {m} | {per * m * 1e3:.1f} | {per * 1e3:.2f} | {per / one:.2f} |")


if __name__ == "__main__":
    main()
