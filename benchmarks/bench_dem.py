"""Cohesive DEM speed: throughput of the bonded-disk step, time to equilibrium, LAMMPS.

Run by hand (``python benchmarks/bench_dem.py``; LAMMPS needs ``pip install lammps`` and
Debian's ``libmpich12``, see bench_packing.py). On the 5000-disk DEM-comparison sample
(10 nodes per diameter, rho_m = 0.05) it measures, medians of ``--repeats``:

- particle-steps/s of ``dem_kernel.bonded_relax`` without damping (velocity Verlet on the
  bonded network: contact forces with rotations, Coulomb check, integration);
- LAMMPS ``gran/hooke/history`` (same disks, k_n = k_t = 1, mu = 0.4, same time step,
  ``nve/sphere``, serial) on the same packing;
- the time to equilibrium (unbalanced-force ratio 1e-6) of ``lemsim.dem.relax`` in
  compression and tension, and of the static solve.
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_packing import _lammps_throughput  # noqa: E402

from lemsim import dem  # noqa: E402
from lemsim import dem_kernel as dk  # noqa: E402
from lemsim.lattice import build_lattice  # noqa: E402
from lemsim.packing import make_packing  # noqa: E402
from lemsim.params import DemParams, LatticeParams, PackingParams  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=5000)
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    pk = make_packing(PackingParams(n_particles=args.n, seed=1))
    lat = build_lattice(pk.x, pk.radius, pk.box, LatticeParams(nodes_per_diameter=10,
                                                                 rho_m=0.05))  # fmt: skip
    net = dem.network(lat)
    n, m = net.radius.size, net.p.size
    mass = math.pi * net.radius**2
    inertia = 0.5 * mass * net.radius**2
    dt = 0.2 * math.sqrt(mass.min())
    print(f"# {platform.node()}: {n} disks, {m} bonded contacts, dt {dt:.4f}")
    rates = []
    for r in range(args.repeats + 1):  # the first call compiles (or loads the cache)
        rng = np.random.default_rng(r)
        u = rng.normal(0, 1e-4, (n, 2))
        theta = np.zeros(n)
        v, w = np.zeros((n, 2)), np.zeros(n)
        free = np.ones(n, dtype=bool)
        t0 = time.perf_counter()
        dk.bonded_relax(u, theta, v, w, free, free, free, mass, inertia, net.radius,
                        (net.p, net.q, net.normal, net.rp, net.rq),
                        (1.0, 1.0, 0.4, np.inf, np.inf),
                        (np.ones(m, dtype=bool), np.zeros(m), np.zeros(m, dtype=bool),
                         np.zeros(m), np.zeros(m)), dt, False, 1e-6, args.steps, 0,
                        np.zeros(1))  # fmt: skip
        if r:
            rates.append(n * args.steps / (time.perf_counter() - t0))
    lem = statistics.median(rates)
    lmp = _lammps_throughput(pk, args.steps, args.repeats, dt,
                             pair_style="gran/hooke/history 1.0 1.0 0.0 0.0 0.4 0")  # fmt: skip
    print("\n| implementation | particle-steps/s, median |")
    print("|---|---|")
    print(f"| lemsim bonded step (`dem_kernel.bonded_relax`, undamped) | {lem / 1e6:.1f} M |")
    if isinstance(lmp, str):
        print(f"| LAMMPS gran/hooke/history | {lmp} |")
    else:
        print(f"| LAMMPS gran/hooke/history, serial | {statistics.median(lmp) / 1e6:.1f} M |")
        print(f"\nratio lemsim / LAMMPS = {lem / statistics.median(lmp):.2f}")
    print("\n| run | time (s), median | steps | unbalanced-force ratio |")
    print("|---|---|---|---|")
    for loading in ("compression", "tension"):
        for method in ("md", "static"):
            times, res = [], None
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                res = dem.run(lat, DemParams(loading=loading, method=method))
                times.append(time.perf_counter() - t0)
            print(f"| {method} {loading} | {statistics.median(times):.2f} | {res.steps} | "
                  f"{res.ratio:.1e} |")  # fmt: skip


if __name__ == "__main__":
    main()
