"""Time to build a lattice of about 1e6 nodes (run by hand; target < 10 s on 2 cores).

Builds a 5000-disk packing, then discretizes it at 14 nodes per diameter (about 1.1e6
nodes) for several matrix fractions, reporting the median of the repeats of
``build_lattice`` and of the whole ``lemsim discretize`` step (reading, building and
writing the netCDF file).

Usage::

    python benchmarks/bench_lattice.py [--repeats 3] [--nodes-per-diameter 14]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from lemsim.cli import main as lemsim
from lemsim.lattice import build_lattice
from lemsim.packing import make_packing
from lemsim.params import LatticeParams, PackingParams


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--nodes-per-diameter", type=int, default=14)
    args = parser.parse_args()
    print(f"# {platform.node()} {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"{time.strftime('%Y-%m-%d')}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        packing = Path(tmp) / "packing.nc"
        assert lemsim(["pack", "-q", "--n-particles", "5000", "--seed", "1",
                       "--out", str(packing)]) == 0  # fmt: skip
        pk = make_packing(PackingParams(n_particles=5000, seed=1))
        for rho in (0.01, 0.12, "max"):
            params = LatticeParams(nodes_per_diameter=args.nodes_per_diameter, rho_m=rho)
            build, step = [], []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                lat = build_lattice(pk.x, pk.radius, pk.box, params)
                build.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                out = Path(tmp) / "lattice.nc"
                assert lemsim(["discretize", "-q", str(packing), "--rho-m", str(rho),
                               "--nodes-per-diameter", str(args.nodes_per_diameter),
                               "--out", str(out)]) == 0  # fmt: skip
                step.append(time.perf_counter() - t0)
            print(
                f"rho_m={rho}: {lat.node_x.size} nodes, {lat.bond_i.size} bonds; "
                f"build_lattice median {statistics.median(build):.2f} s "
                f"({', '.join(f'{t:.2f}' for t in build)}); lemsim discretize median "
                f"{statistics.median(step):.2f} s ({', '.join(f'{t:.2f}' for t in step)}); "
                f"file {out.stat().st_size / 1e6:.0f} MB"
            )


if __name__ == "__main__":
    main()
