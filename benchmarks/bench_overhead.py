"""The whole ``lemsim solve`` process against a bare factor + solve of the same matrix.

Side by side in one run, ``--repeat`` times each (medians), on one lattice (by default a
500-disk packing at 30 nodes per diameter, rho_m = 0.05: about 1e6 dofs):

- **bare**: the lattice's bilateral matrix (all contacts closed, eps-regularized, identity
  rows on the imposed dofs), assembled here once and saved; a fresh process loads it and
  times only ``pypardiso.PyPardisoSolver(mtype=2)`` factorize + solve (MKL PARDISO with
  pypardiso's defaults, upper triangle) or CHOLMOD (``cvxopt.cholmod`` symbolic + numeric
  + solve, lower triangle);
- **floor**: a process that does only what every solve process must besides the linear
  algebra: start, import the CLI's modules, read and validate the lattice, write the
  compressed run file (its contents loaded first, outside the time counted);
- **process**: the wall time of ``lemsim solve LATTICE --out RUN`` as a subprocess, from
  start to exit: imports, reading and validating the lattice, the system build, every
  factorization and solve, node stresses, pair forces, the written run file. Bilateral and
  unilateral, with ``auto`` (PARDISO here) and with PARDISO disabled
  (``LEMSIM_DISABLE_BACKENDS=pardiso``: CHOLMOD, the path of every machine without MKL).

    python benchmarks/bench_overhead.py [--n 500 --nd 30 --rho 0.05 --repeat 3]

Results in docs/benchmarks.md ("Time around the factorization", "Without MKL").
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BARE = r"""
import sys, time
import numpy as np
import scipy.sparse as sp
z = np.load(sys.argv[1])
u = sp.csr_matrix((z["data"], z["indices"], z["indptr"]), shape=tuple(z["shape"]))
b = z["b"]
if sys.argv[2] == "pardiso":
    import pypardiso
    t0 = time.perf_counter()
    s = pypardiso.PyPardisoSolver(mtype=2)
    s.factorize(u)
    x = s.solve(u, b)
else:
    from cvxopt import cholmod, matrix, spmatrix
    col = np.repeat(np.arange(u.shape[0]), np.diff(u.indptr))
    t0 = time.perf_counter()
    m = spmatrix(matrix(u.data), matrix(u.indices.astype(np.int64)), matrix(col), u.shape)
    f = cholmod.symbolic(m)
    cholmod.numeric(m, f)
    xb = matrix(b)
    cholmod.solve(f, xb)
    x = np.array(xb).ravel()
t = time.perf_counter() - t0
a = (u + sp.triu(u, k=1).T).tocsr()
print(t, np.linalg.norm(a @ x - b) / np.linalg.norm(b))
"""

# The floor of any solve process: start-up, the CLI's imports, reading and validating the
# lattice, writing the run file (its contents loaded first, outside the time counted).
FLOOR = r"""
import sys, time
import xarray as xr
t_run = time.perf_counter()
run = xr.load_dataset(sys.argv[2])
t_run = time.perf_counter() - t_run
t0 = time.perf_counter()
from lemsim import cli, io
ds, lattice, name = cli._read_lattice(sys.argv[1])
attrs = {k: v for k, v in run.attrs.items() if k not in ("Conventions", "source", "history",
         "lemsim_kind", "title")}
run.attrs = attrs
io.write_output(run, sys.argv[3], kind="run", title="floor", command="solve")
print(t_run, time.perf_counter() - t0)
"""


def median_of(fn, repeat: int) -> tuple[float, list[float]]:
    times = [fn() for _ in range(repeat)]
    return statistics.median(times), times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--nd", type=int, default=30)
    ap.add_argument("--rho", default="0.05")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from lemsim import io
    from lemsim.lattice import from_dataset
    from lemsim.params import SolveParams
    from lemsim.solver import LatticeSystem

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        pk, lat_path = tmp / "p.nc", tmp / "lat.nc"
        subprocess.run(["lemsim", "pack", "-q", "--n-particles", str(args.n), "--seed",
                        str(args.seed), "--out", str(pk)], check=True)  # fmt: skip
        subprocess.run(["lemsim", "discretize", "-q", str(pk), "--nodes-per-diameter",
                        str(args.nd), "--rho-m", args.rho, "--out", str(lat_path)],
                       check=True)  # fmt: skip
        lat = from_dataset(io.read(lat_path, "lattice"))
        params = SolveParams(loading="compression")
        k = params.class_stiffness()[lat.bond_class]
        system = LatticeSystem(lat, k, -params.strain, params.platens, "bench")
        data = system.values(k, params.regularization * float(k.min()))
        n = system.pattern.shape[0]
        np.savez(tmp / "m.npz", data=data, indices=system.pattern.indices,
                 indptr=system.pattern.indptr, shape=np.array(system.pattern.shape),
                 b=system.rhs(k))  # fmt: skip
        del system, data, lat

        def bare(backend: str) -> float:
            out = subprocess.run([sys.executable, "-c", BARE, str(tmp / "m.npz"), backend],
                                 check=True, capture_output=True, text=True)  # fmt: skip
            t, res = map(float, out.stdout.split())
            assert res < 1e-8, res
            return t

        def process(law: str, disabled: str) -> float:
            env = {**os.environ, "LEMSIM_DISABLE_BACKENDS": disabled}
            t0 = time.perf_counter()
            subprocess.run(["lemsim", "solve", "-q", str(lat_path), "--loading", "compression",
                            "--contact-law", law, "--out", str(tmp / "run.nc")], check=True,
                           env=env)  # fmt: skip
            return time.perf_counter() - t0

        def floor() -> float:
            subprocess.run(["lemsim", "solve", "-q", str(lat_path), "--loading", "compression",
                            "--contact-law", "bilateral", "--out", str(tmp / "run.nc")],
                           check=True)  # fmt: skip
            t0 = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", FLOOR, str(lat_path), str(tmp / "run.nc"),
                                  str(tmp / "floor.nc")], check=True, capture_output=True,
                                 text=True)  # fmt: skip
            t_run, _ = map(float, out.stdout.split())
            return time.perf_counter() - t0 - t_run

        rows = []
        for name, fn in [
            ("bare PARDISO factorize + solve (pypardiso)", lambda: bare("pardiso")),
            ("bare CHOLMOD symbolic + numeric + solve (cvxopt)", lambda: bare("cholmod")),
            ("`lemsim solve` process, bilateral, auto (PARDISO)", lambda: process("bilateral", "")),
            ("`lemsim solve` process, unilateral, auto (PARDISO)",
             lambda: process("unilateral", "")),
            ("`lemsim solve` process, bilateral, no MKL (CHOLMOD)",
             lambda: process("bilateral", "pardiso")),
            ("`lemsim solve` process, unilateral, no MKL (CHOLMOD)",
             lambda: process("unilateral", "pardiso")),
            ("floor: a process that only imports, reads the lattice and writes the run file",
             floor),
        ]:  # fmt: skip
            rows.append((name, *median_of(fn, args.repeat)))
    ref = rows[0][1]
    print(f"{platform.node()}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d')}: "
          f"{args.n} disks, {args.nd} nodes/d, rho_m {args.rho}, {n} dofs, "
          "compression\n")  # fmt: skip
    print("| what | median (s) | runs (s) | / bare PARDISO |\n|---|---|---|---|")
    for name, med, times in rows:
        runs = ", ".join(f"{t:.2f}" for t in times)
        print(f"| {name} | {med:.2f} | {runs} | {med / ref:.2f} |")


if __name__ == "__main__":
    main()
