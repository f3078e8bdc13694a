"""Fracture loop speed: events per second, where an event's time goes, against another commit.

Run by hand; it prints Markdown tables for docs/benchmarks.md::

    python benchmarks/bench_fracture.py --n 500 --nd 10 --events 400 --against /tmp/old
    python benchmarks/bench_fracture.py --dimension 3 --n 100 --nd 7 --events 30 \
        --solver amg --against-solver pardiso

On one lattice (a packing of ``--n`` disks, or spheres with ``--dimension 3``, ``--seed``, at
``--nd`` nodes per diameter,
ρ^m ``--rho``, contact zones 0.05), with the pipeline's bond law (the local criterion, 5
geometric teeth, crack strain 6e-3; ``config/config.yaml``), unilateral contacts, k_p = 25
k_m, one MKL thread as the pipeline's rules run it (``--threads``), ``--events`` events of
``lemsim.fracture.fracture``. Each measurement runs in a fresh process, this checkout's and
(``--against``, a checkout of another commit, e.g. ``git worktree add /tmp/old REV``) the
other's, alternating, ``--repeat`` times (``--solver`` and ``--against-solver`` pick each
side's backend: ``amg`` is the iterative path; an ``--against-solver`` alone compares two
backends of this checkout; ``--threads`` and ``--against-threads`` each side's MKL and
BLAS threads, and an ``--against-threads`` alone compares two thread counts); the tables
give medians over the repeats of:

- the time of one event (from the callback's timestamps, so the intact solve is left out):
  median and mean, and events per second (one over the mean);
- triangular-solve pairs (right-hand sides solved) and factorizations per event (on the
  iterative path: CG runs, AMG hierarchies, and CG iterations per event);
- the share of the event loop's time in the triangular solves, the numeric
  refactorizations, the low-rank (Woodbury) bookkeeping outside them, and everything else
  (the force scan, the Newton steps' vector work, Python), timed by wrapping
  ``Factorization.solve``, ``Factorization.factor`` and ``LowRankSolver``'s methods (on the
  iterative path: V-cycles, hierarchy builds, and CG's products and vector work);
- whether the two logs agree: the same bonds at the same teeth, and the largest relative
  difference of the load factors.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def measure(
    lattice_path: str,
    events: int,
    refactor_period: int | None,
    log_path: str,
    loading: str = "compression",
    solver: str = "auto",
) -> dict:
    """One run of the event loop, instrumented (in this process, on its ``sys.path``)."""
    from lemsim import linear, lowrank
    from lemsim.fracture import fracture
    from lemsim.params import FractureParams, SolveParams

    spent = {"solve": 0.0, "factor": 0.0, "lowrank": 0.0}
    depth = [0]

    def timed(cls, name, part):
        fn = getattr(cls, name)

        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            depth[0] += 1
            try:
                return fn(*args, **kwargs)
            finally:
                depth[0] -= 1
                dt = time.perf_counter() - t0
                if part != "lowrank" or depth[0] == 0:  # a nested low-rank call: counted
                    spent[part] += dt
                if part != "lowrank" and depth[0] > 0:
                    spent["lowrank"] -= dt  # inside a low-rank method: counted as a solve

        setattr(cls, name, wrapper)

    timed(linear.Factorization, "solve", "solve")
    timed(linear.Factorization, "factor", "factor")
    updates = [lowrank.LowRankSolver]
    if solver == "amg":
        from lemsim import krylov

        updates.append(krylov.KrylovSolver)
    for cls in updates:
        for name in ("add", "solve", "solve_columns", "reset"):
            timed(cls, name, "lowrank")
    with open(lattice_path, "rb") as f:
        lat = pickle.load(f)
    params = SolveParams(loading=loading, contact_law="unilateral", kp_over_km=25.0,
                         solver=solver)  # fmt: skip
    law = {"teeth": 5, "crack_strain": 6e-3, "tooth_spacing": "geometric"}
    if refactor_period:
        law["refactor_period"] = refactor_period
    fp = FractureParams(max_events=events, stop_fraction=0.0, **law)
    stamps: list[float] = []
    marks: list[dict] = []

    def tick(*args):
        stamps.append(time.perf_counter())
        if len(stamps) == 1:
            marks.append(dict(spent))

    result = fracture(lat, params, fp, callback=tick)
    loop = stamps[-1] - stamps[0]
    start = marks[0]
    parts = {k: spent[k] - start[k] for k in spent}
    parts["other"] = loop - sum(parts.values())
    per = np.diff(stamps)
    ne = result.bond.size
    np.savez(log_path, bond=result.bond, tooth=result.tooth, lam=result.load_factor)
    return {
        "median": float(np.median(per)),
        "mean": float(per.mean()),
        "pairs": result.triangular_solves / ne,
        "factorizations": result.factorizations / ne,
        "shares": {k: v / loop for k, v in parts.items()},
        "events": ne,
        "teeth": np.bincount(result.tooth).tolist(),
        "contacts": float(result.contacts_changed.mean()),
        "cg": float(getattr(result, "cg_iterations", np.zeros(1)).sum()) / ne,
        "backend": getattr(result, "backend", solver),
    }


def lattice_file(args: argparse.Namespace, where: Path) -> tuple[Path, int]:
    """The benchmark's lattice, pickled (both checkouts read the same one), and its dofs."""
    from lemsim.lattice import build_lattice
    from lemsim.packing import make_packing
    from lemsim.params import LatticeParams, PackingParams

    path = where / f"lattice_{args.dimension}d_n{args.n}_nd{args.nd}_s{args.seed}_rho{args.rho}.pkl"
    if not path.exists():
        pk = make_packing(PackingParams(n_particles=args.n, seed=args.seed,
                                        dimension=args.dimension))  # fmt: skip
        lp = LatticeParams(nodes_per_diameter=args.nd, rho_m=args.rho, contact_gap=0.05)
        with open(path, "wb") as f:
            pickle.dump(build_lattice(pk.x, pk.radius, pk.box, lp), f)
    with open(path, "rb") as f:
        lat = pickle.load(f)
    return path, lat.dimension * lat.node_x.size


def start(code: str, lattice: Path, events: int, period: int | None, log: Path,
          loading: str = "compression", threads: int = 1,
          solver: str = "auto") -> subprocess.Popen:  # fmt: skip
    """Start one measurement in a fresh process whose ``lemsim`` is the one under ``code``."""
    env = dict(os.environ, PYTHONPATH=code, MKL_NUM_THREADS=str(threads),
               OMP_NUM_THREADS=str(threads))  # fmt: skip
    call = (f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            f"from bench_fracture import measure; print(json.dumps(measure({str(lattice)!r}, "
            f"{events}, {period!r}, {str(log)!r}, {loading!r}, {solver!r})))")  # fmt: skip
    # Run in the code's own directory: ``python -c`` puts the working directory first on
    # sys.path, before PYTHONPATH, so from another checkout it would import that one.
    return subprocess.Popen([sys.executable, "-c", call], env=env, stdout=subprocess.PIPE,
                            text=True, cwd=code)  # fmt: skip


def result(proc: subprocess.Popen) -> dict:
    """The measurement a process started by :func:`start` printed."""
    out, _ = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"measurement failed with exit status {proc.returncode}")
    return json.loads(out.strip().splitlines()[-1])


def run_one(code: str, lattice: Path, args: argparse.Namespace, period: int | None,
            log: Path, solver: str = "auto", threads: int = 1) -> dict:  # fmt: skip
    """One measurement of ``args.events`` events, in a fresh process (:func:`start`)."""
    return result(start(code, lattice, args.events, period, log, solver=solver,
                        threads=threads))  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--dimension", type=int, choices=(2, 3), default=2)
    ap.add_argument("--nd", type=int, default=10)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--rho", type=float, default=0.05)
    ap.add_argument("--events", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--against", help="a checkout of another commit to compare with")
    ap.add_argument("--period", type=int, default=None,
                    help="refactor_period (default: the default)")  # fmt: skip
    ap.add_argument("--against-period", type=int, default=None,
                    help="its refactor_period (default: its own default)")  # fmt: skip
    ap.add_argument("--solver", default="auto", help="this side's backend (amg: iterative)")
    ap.add_argument("--against-solver", default=None,
                    help="the other side's backend (default: --solver)")  # fmt: skip
    ap.add_argument("--threads", type=int, default=1, help="this side's MKL and BLAS threads")
    ap.add_argument("--against-threads", type=int, default=None,
                    help="the other side's (default: --threads)")  # fmt: skip
    ap.add_argument("--cache", default=tempfile.gettempdir(), help="where the lattice is kept")
    args = ap.parse_args()
    here = str(Path(__file__).resolve().parents[1])
    lattice, dofs = lattice_file(args, Path(args.cache))

    def threads(n: int) -> str:
        return f"{n} thread{'s' * (n > 1)}"

    codes = [(f"this checkout, {args.solver}, {threads(args.threads)}", here, args.period,
              args.solver, args.threads)]  # fmt: skip
    if args.against or args.against_solver or args.against_threads:
        other = args.against_solver or args.solver
        n = args.against_threads or args.threads
        codes.append((f"{'against ' + args.against if args.against else 'this checkout'}, "
                      f"{other}, {threads(n)}", args.against or here, args.against_period,
                      other, n))  # fmt: skip
    runs: dict[str, list[dict]] = {label: [] for label, *_ in codes}
    logs: dict[str, Path] = {}
    for _ in range(args.repeat):
        for i, (label, code, period, solver, n) in enumerate(codes):
            logs[label] = Path(args.cache) / f"bench_fracture_log_{i}.npz"
            runs[label].append(run_one(code, lattice, args, period, logs[label], solver, n))
    kind = ("disks", "spheres")[args.dimension - 2]
    print(f"{args.n} {kind} (seed {args.seed}), {args.nd} nodes/d, rho_m {args.rho}, contact zones "
          f"0.05: {dofs} dofs; compression, unilateral, k_p = 25 k_m, 5 geometric teeth, "
          f"crack strain 6e-3; {args.events} events; {platform.machine()}, {os.cpu_count()} "
          f"cores; {time.strftime('%Y-%m-%d')}; medians of {args.repeat} "
          "runs each, alternating\n")  # fmt: skip
    print(
        "| code | event, median | event, mean | events/s | pairs / event | "
        "factorizations / event | CG iterations / event | solves | refactorizations | "
        "low-rank | other |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for label, rs in runs.items():

        def med(key, rs=rs):
            return statistics.median(r[key] for r in rs)

        share = {k: statistics.median(r["shares"][k] for r in rs) for k in rs[0]["shares"]}
        print(f"| {label} | {1e3 * med('median'):.1f} ms | {1e3 * med('mean'):.1f} ms | "
              f"{1 / med('mean'):.1f} | {med('pairs'):.2f} | {med('factorizations'):.3f} | "
              f"{med('cg'):.0f} | {100 * share['solve']:.0f} % | {100 * share['factor']:.0f} % | "
              f"{100 * share['lowrank']:.0f} % | {100 * share['other']:.0f} % |")  # fmt: skip
    first = runs[codes[0][0]][0]
    print(
        f"\nevents {first['events']}, teeth {first['teeth']}, contact changes / event "
        f"{first['contacts']:.2f}"
    )
    if len(codes) > 1:
        a, b = (np.load(logs[label]) for label, *_ in codes)
        same = np.array_equal(a["bond"], b["bond"]) and np.array_equal(a["tooth"], b["tooth"])
        n = min(a["lam"].size, b["lam"].size)
        rel = float(np.max(np.abs(a["lam"][:n] / b["lam"][:n] - 1.0))) if n else 0.0
        print(f"same bonds at the same teeth: {same}; load factors within {rel:.1e} relative")
        mean = {label: statistics.median(r["mean"] for r in rs) for label, rs in runs.items()}
        labels = list(mean)
        print(f"mean event, {labels[1]} over {labels[0]}: {mean[labels[1]] / mean[labels[0]]:.2f}")


if __name__ == "__main__":
    main()
