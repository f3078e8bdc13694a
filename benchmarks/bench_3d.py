"""3D solves: sphere packing, FCC discretization and one solve, timed, with peak memory.

Each measurement runs in a fresh process (``--one``) so that its peak resident memory is
its own. Prints one line per measurement: spheres, nodes per diameter, dofs, backend,
contact law, packing / discretization / solve seconds, solver counters and peak RSS.

    python benchmarks/bench_3d.py                      # the default ladder
    python benchmarks/bench_3d.py --spheres 300 --nd 10 --solver amg --law bilateral

Set ``MKL_NUM_THREADS`` and ``OMP_NUM_THREADS`` to pin the thread count.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

#: (spheres, nodes per diameter, backend, contact law) of the default ladder.
LADDER = (
    (100, 6, "pardiso", "bilateral"),
    (100, 6, "amg", "bilateral"),
    (100, 6, "pardiso", "unilateral"),
    (100, 6, "amg", "unilateral"),
    (300, 8, "pardiso", "bilateral"),
    (300, 8, "amg", "bilateral"),
    (300, 10, "amg", "bilateral"),
    (300, 10, "amg", "unilateral"),
)


def one(spheres: int, nd: int, solver: str, law: str, seed: int) -> dict:
    """Pack, discretize and solve once; the figures as a dict."""
    from lemsim.lattice import build_lattice
    from lemsim.packing import make_packing
    from lemsim.params import LatticeParams, PackingParams, SolveParams
    from lemsim.solver import solve

    t0 = time.perf_counter()
    pk = make_packing(PackingParams(n_particles=spheres, seed=seed, dimension=3))
    t1 = time.perf_counter()
    params = LatticeParams(nodes_per_diameter=nd, rho_m=0.05, contact_gap=0.05)
    lat = build_lattice(pk.x, pk.radius, pk.box, params)
    t2 = time.perf_counter()
    sol = solve(lat, SolveParams(kp_over_km=25.0, loading="compression", contact_law=law,
                                 solver=solver))  # fmt: skip
    t3 = time.perf_counter()
    return {
        "spheres": spheres, "nd": nd, "dofs": int(sol.loaded.sum()) * 3, "backend": sol.backend,
        "law": law, "pack_s": t1 - t0, "discretize_s": t2 - t1, "solve_s": t3 - t2,
        "newton": sol.newton_iterations, "factorizations": sol.factorizations,
        "cg_iterations": sol.cg_iterations, "solves": sol.linear_solves,
        "residual": sol.residual, "modulus": sol.f_top / (lat.width * lat.depth) / sol.strain,
        "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spheres", type=int)
    ap.add_argument("--nd", type=int)
    ap.add_argument("--solver", default="amg")
    ap.add_argument("--law", default="bilateral", choices=("bilateral", "unilateral"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--one", action="store_true", help="measure in this process (internal)")
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.spheres, args.nd, args.solver, args.law, args.seed)))
        return
    ladder = LADDER if args.spheres is None else ((args.spheres, args.nd, args.solver,
                                                   args.law),)  # fmt: skip
    for spheres, nd, solver, law in ladder:
        out = subprocess.run(
            [sys.executable, __file__, "--one", "--spheres", str(spheres), "--nd", str(nd),
             "--solver", solver, "--law", law, "--seed", str(args.seed)],
            capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
        r = json.loads(out.strip().splitlines()[-1])
        print(f"{r['spheres']:5d} spheres nd {r['nd']:3d} {r['dofs']:9d} dofs {r['backend']:8s} "
              f"{r['law']:10s} pack {r['pack_s']:6.1f} s  discretize {r['discretize_s']:5.1f} s  "
              f"solve {r['solve_s']:7.1f} s  Newton {r['newton']:3d}  setups "
              f"{r['factorizations']:3d}  CG {r['cg_iterations']:5d}  residual "
              f"{r['residual']:.1e}  E {r['modulus']:.4f}  peak {r['peak_rss_gib']:.2f} GiB",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
