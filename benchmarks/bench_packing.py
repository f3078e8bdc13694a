"""Packing and DEM-step speed, side by side with LAMMPS (run by hand).

Measures, in one run on one machine:

1. the wall time to jam 500 and 5000 disks with ``make_packing`` (median over seeds),
   with its FIRE steps and particle-steps per second;
2. the throughput of one soft-disk DEM step (particle-steps per second) on the same jammed
   5000-disk packing: lemsim's compiled FIRE loop, a vectorized numpy step, and LAMMPS
   (``gran/hooke``, frictionless, ``nve/sphere``, same radii, stiffness, time step and
   neighbour skin), the ratio lemsim / LAMMPS recorded.

Usage::

    pip install lammps            # the PyPI wheel, GRANULAR package included
    apt-get install libmpich12    # LAMMPS's wheel imports only with an MPI runtime
    python benchmarks/bench_packing.py [--seeds 1 2 3] [--steps 2000]

The LAMMPS wheel loads ``libmpi.so.12``; the script points ``LD_LIBRARY_PATH`` at a
temporary link to Debian's ``libmpich.so.12`` for its LAMMPS subprocess.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lemsim import dem_kernel as dk
from lemsim.packing import make_packing
from lemsim.params import PACKING_SKIN, PackingParams

MPICH = Path("/usr/lib/x86_64-linux-gnu/libmpich.so.12")


def bench_jamming(n: int, seeds: list[int]) -> dict:
    make_packing(PackingParams(n_particles=50, seed=0))  # compile outside the timing
    times, steps = [], []
    for seed in seeds:
        t0 = time.perf_counter()
        pk = make_packing(PackingParams(n_particles=n, seed=seed))
        times.append(time.perf_counter() - t0)
        steps.append(pk.n_steps)
    t = statistics.median(times)
    s = statistics.median(steps)
    return {
        "n": n,
        "times_s": times,
        "median_s": t,
        "median_steps": s,
        "particle_steps_per_s": n * s / t,
    }


def _fire_throughput(pk, steps: int, repeats: int) -> list[float]:
    n = len(pk.radius)
    mass = np.full(n, np.pi * np.mean(pk.radius**2))
    inertia = 0.5 * mass * pk.radius**2
    rates = []
    for r in range(repeats):
        rng = np.random.default_rng(r)
        x = pk.x.copy()
        v = 1e-3 * rng.standard_normal((n, 2))
        w = np.zeros(n)
        state = np.zeros(dk.STATE_SIZE)
        state[dk.ST_DT] = 0.05
        state[dk.ST_ALPHA] = dk.FIRE_ALPHA0
        state[dk.ST_BOX] = pk.box
        state[dk.ST_BOX_BUILD] = pk.box
        pi, pj = dk.build_pairs(x, pk.radius, pk.box, PACKING_SKIN)
        xi = np.zeros(len(pi))
        xb = x / pk.box
        t0 = time.perf_counter()
        dk.fire_relax(
            x, v, w, pk.radius, mass, inertia, state, xb, pi, pj, xi, 1.0, 1.0, 0.0,
            0.0, 1.0, PACKING_SKIN, 0.05, -1.0, 1.0, steps,
        )  # fmt: skip
        rates.append(n * steps / (time.perf_counter() - t0))
    return rates


def _numpy_throughput(pk, steps: int, dt: float) -> float:
    """A plain vectorized soft-disk step with a fixed pair list (the lower bound)."""
    n = len(pk.radius)
    x = pk.x.copy()
    v = np.zeros((n, 2))
    pi, pj = dk.build_pairs(x, pk.radius, pk.box, PACKING_SKIN)
    rs = pk.radius[pi] + pk.radius[pj]
    mass = np.pi * pk.radius**2
    t0 = time.perf_counter()
    for _ in range(steps):
        d = x[pj] - x[pi]
        d -= pk.box * np.round(d / pk.box)
        dist = np.hypot(d[:, 0], d[:, 1])
        ov = np.maximum(rs - dist, 0.0)
        f = (ov / dist)[:, None] * d
        force = np.empty((n, 2))
        for a in range(2):
            force[:, a] = np.bincount(pj, f[:, a], minlength=n) - np.bincount(
                pi, f[:, a], minlength=n
            )
        v += dt * force / mass[:, None]
        x += dt * v
    return n * steps / (time.perf_counter() - t0)


LAMMPS_SCRIPT = """
import json, sys, time
from lammps import lammps
data, n, steps, repeats, dt, skin = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), \
    int(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6])
pair_style = sys.argv[7]
rates = []
for r in range(repeats):
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    for line in [
        "units lj", "dimension 2", "atom_style sphere", "boundary p p p",
        "comm_modify vel yes", f"read_data {data}",
        f"pair_style {pair_style}", "pair_coeff * *",
        f"neighbor {skin} bin", "neigh_modify delay 0 every 1 check yes",
        "fix 1 all nve/sphere", "fix 2 all enforce2d", f"timestep {dt}",
        f"velocity all create 1e-6 {r + 1} loop geom", "run 0",
    ]:
        lmp.command(line)
    t0 = time.perf_counter()
    lmp.command(f"run {steps}")
    rates.append(n * steps / (time.perf_counter() - t0))
    lmp.close()
print(json.dumps(rates))
"""


def _lammps_throughput(
    pk, steps: int, repeats: int, dt: float, pair_style: str = "gran/hooke 1.0 NULL 0.0 NULL 0.0 0"
) -> list[float] | str:
    """Particle-steps/s of LAMMPS (serial, nve/sphere) on the packing, or why it was skipped."""
    if not MPICH.exists():
        return f"skipped: {MPICH} missing (apt-get install libmpich12)"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "libmpi.so.12").symlink_to(MPICH)
        data = tmp / "packing.data"
        n = len(pk.radius)
        # 2D: LAMMPS's sphere density with dimension 2 is an areal density (mass = rho pi r^2).
        lines = [
            "lemsim packing", "", f"{n} atoms", "1 atom types", "",
            f"0 {pk.box!r} xlo xhi", f"0 {pk.box!r} ylo yhi", "-0.5 0.5 zlo zhi", "",
            "Atoms # sphere", "",
        ]  # fmt: skip
        lines += [
            f"{i + 1} 1 {float(2 * pk.radius[i])!r} 1.0 {float(pk.x[i, 0])!r} "
            f"{float(pk.x[i, 1])!r} 0.0"
            for i in range(n)
        ]
        data.write_text("\n".join(lines) + "\n")
        script = tmp / "run_lammps.py"
        script.write_text(LAMMPS_SCRIPT)
        env = {**os.environ, "LD_LIBRARY_PATH": f"{tmp}:{os.environ.get('LD_LIBRARY_PATH', '')}"}
        proc = subprocess.run(
            [sys.executable, str(script), str(data), str(n), str(steps), str(repeats),
             repr(float(dt)), repr(PACKING_SKIN), pair_style],
            capture_output=True, text=True, env=env,
        )  # fmt: skip
        if proc.returncode != 0:
            return f"failed: {(proc.stdout + proc.stderr).strip().splitlines()[-3:]}"
        return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    print(f"# {platform.node()} {platform.processor()} {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}")  # fmt: skip
    for n in (500, 5000):
        res = bench_jamming(n, args.seeds)
        print(
            f"jam n={n}: median {res['median_s']:.2f} s over seeds {args.seeds} "
            f"(each {', '.join(f'{t:.2f}' for t in res['times_s'])} s), "
            f"median {res['median_steps']:.0f} FIRE steps, "
            f"{res['particle_steps_per_s'] / 1e6:.1f} M particle-steps/s"
        )
    pk = make_packing(PackingParams(n_particles=5000, seed=args.seeds[0]))
    dt = 0.05 * math.sqrt(np.pi * np.min(pk.radius) ** 2)  # stable for the smallest disk
    fire = _fire_throughput(pk, args.steps, args.repeats)
    lmp = _lammps_throughput(pk, args.steps, args.repeats, dt)
    nump = _numpy_throughput(pk, max(args.steps // 10, 50), dt)
    f_med = statistics.median(fire)
    print(f"DEM step, 5000 jammed disks, {args.steps} steps x {args.repeats} repeats:")
    print(f"  lemsim FIRE (numba): median {f_med / 1e6:.2f} M particle-steps/s "
          f"(runs {', '.join(f'{r / 1e6:.2f}' for r in fire)})")  # fmt: skip
    print(f"  numpy vectorized  : {nump / 1e6:.2f} M particle-steps/s")
    if isinstance(lmp, str):
        print(f"  LAMMPS            : {lmp}")
    else:
        l_med = statistics.median(lmp)
        print(f"  LAMMPS gran/hooke : median {l_med / 1e6:.2f} M particle-steps/s "
              f"(runs {', '.join(f'{r / 1e6:.2f}' for r in lmp)})")  # fmt: skip
        print(f"  ratio lemsim / LAMMPS = {f_med / l_med:.2f}")


if __name__ == "__main__":
    main()
