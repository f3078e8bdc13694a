"""Fracture loop speed: one event with the held factorization against refactoring per event.

Run by hand (``python benchmarks/bench_fracture.py [--n 500 --nd 10 --events 200]``); it
prints Markdown tables for docs/benchmarks.md. On one lattice, side by side in one run:

- ``lemsim.fracture.fracture`` for ``--events`` events at each ``--periods`` value of
  ``refactor_period``: the median wall time of one event (from the callback's timestamps,
  so the intact solve is left out), the triangular-solve pairs and contact changes per event;
- refactoring per event, on the matrix of the final state: a numeric refactorization plus
  one solve (the pattern reused, the cheapest way to refactor), and a factorization from
  scratch (symbolic analysis, numeric factorization, solve), each ``--repeat`` times;
- one triangular-solve pair of the held factorization, the unit an event is counted in.

Set ``MKL_NUM_THREADS`` as the pipeline does (1) or not (all cores): PARDISO then needs
conditional numerical reproducibility, which slows its solves 3-4x.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from lemsim import linear
from lemsim.fracture import fracture
from lemsim.lattice import BOND_PP, build_lattice
from lemsim.packing import make_packing
from lemsim.params import FractureParams, LatticeParams, PackingParams, SolveParams
from lemsim.solver import LatticeSystem


def timed(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--nd", type=int, default=10)
    ap.add_argument("--rho", type=float, default=0.05)
    ap.add_argument("--loading", default="compression")
    ap.add_argument("--contact-law", default="unilateral")
    ap.add_argument("--events", type=int, default=200)
    ap.add_argument("--periods", type=int, nargs="+", default=[16, 32, 64, 128])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    pk = make_packing(PackingParams(n_particles=args.n, seed=1))
    lat = build_lattice(pk.x, pk.radius, pk.box,
                        LatticeParams(nodes_per_diameter=args.nd, rho_m=args.rho))  # fmt: skip
    params = SolveParams(loading=args.loading, contact_law=args.contact_law)
    dofs = 2 * lat.node_x.size
    threads = os.environ.get("MKL_NUM_THREADS", "all")
    print(f"{args.n} disks, {args.nd} nodes/d, rho_m {args.rho}: {dofs} dofs, "
          f"{args.loading}, {args.contact_law} contacts, {args.events} events, "
          f"{platform.processor() or platform.machine()},"
          f" MKL threads {threads}, backend {linear.choose_backend('direct', dofs)}\n")  # fmt: skip
    rows = []
    final = None
    for period in args.periods:
        stamps: list[float] = []
        fp = FractureParams(max_events=args.events, refactor_period=period, stop_fraction=0.0)

        def tick(event, force, broken, elongation, stiffness, stamps=stamps):
            stamps.append(time.perf_counter())

        t0 = time.perf_counter()
        result = fracture(lat, params, fp, callback=tick)
        total = time.perf_counter() - t0
        per = np.diff(stamps)
        ne = result.bond.size
        rows.append((period, statistics.median(per), float(np.mean(per)), total,
                     result.triangular_solves / ne, result.factorizations,
                     float(result.contacts_changed.mean())))  # fmt: skip
        final = result
    # The matrix of the last state, for the refactor-per-event baselines.
    k = params.class_stiffness()[lat.bond_class]
    keff = np.where(final.broken, 0.0, k)
    keff[(lat.bond_class == BOND_PP) & (final.bond_force == 0.0)] = 0.0
    system = LatticeSystem(lat, k, -params.strain, params.platens, "bench")
    data = system.values(keff, params.regularization * k.min())
    rhs = np.where(system.free, 1.0, 0.0)
    held = linear.Factorization(system.pattern, "direct")
    held.factor(data)
    t_pair = timed(lambda: held.solve(rhs), 5 * args.repeat)
    t_numeric = timed(lambda: (held.factor(data), held.solve(rhs)), args.repeat)

    def scratch():
        f = linear.Factorization(system.pattern, "direct")
        f.factor(data)
        f.solve(rhs)

    t_scratch = timed(scratch, args.repeat)
    print(
        "| refactor_period | event, median | event, mean | run (intact solve incl.) | "
        "pairs / event | factorizations | contact changes / event |"
    )
    print("|---|---|---|---|---|---|---|")
    for period, med, mean, total, pairs, facts, changes in rows:
        print(f"| {period} | {1e3 * med:.1f} ms | {1e3 * mean:.1f} ms | {total:.1f} s | "
              f"{pairs:.1f} | {facts} | {changes:.1f} |")  # fmt: skip
    best = min(rows, key=lambda r: r[2])
    print()
    print("| per event | time | ratio to the best mean event |")
    print("|---|---|---|")
    print(f"| low-rank, refactor_period {best[0]} (mean) | {1e3 * best[2]:.1f} ms | 1 |")
    print(f"| one triangular-solve pair | {1e3 * t_pair:.1f} ms | {t_pair / best[2]:.2f} |")
    print(f"| numeric refactorization + solve | {1e3 * t_numeric:.1f} ms | "
          f"{t_numeric / best[2]:.1f} |")  # fmt: skip
    print(f"| factorization from scratch + solve | {1e3 * t_scratch:.1f} ms | "
          f"{t_scratch / best[2]:.1f} |")  # fmt: skip


if __name__ == "__main__":
    main()
