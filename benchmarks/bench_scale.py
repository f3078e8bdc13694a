"""Peak memory and wall time of ``lemsim solve`` against the number of dofs, up to 1e7.

Each solve runs in a fresh process (the CLI, as a user runs it) whose peak resident set is
read from VmHWM at exit; the lattices are the 500-disk packing (seed 1) at 10 and 30 nodes
per diameter and the 5000-disk DEM-comparison packing (seed 1) at 20 and 30 nodes per
diameter, rho_m = 0.05, unilateral compression (``--contact-gap``: the discretization's
contact zones, none by default). ``--backends`` adds rows with PARDISO disabled (CHOLMOD)
up to ``--cholmod-max`` dofs, or on the iterative path (``amg``, with its CG iterations);
``--against``, a checkout of another commit (``git worktree add /tmp/old REV``), runs each
solve with that commit's ``lemsim`` too, alternating.

    python benchmarks/bench_scale.py [--sizes 500:10 500:30 5000:20 5000:30]
                                     [--backends auto cholmod amg] [--cholmod-max 5e6]
                                     [--contact-gap 0.05] [--against /tmp/old]

Results in docs/benchmarks.md ("Memory and time at scale").
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_memory import PROBE  # the CLI in a fresh process that prints its VmHWM


def run(argv: list[str], env: dict[str, str], cwd: str | None = None) -> tuple[float, int, str]:
    t0 = time.perf_counter()
    # In the code's own directory: ``python -c`` puts the working directory first on
    # sys.path, before PYTHONPATH.
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True,
                          text=True, env=env, cwd=cwd)  # fmt: skip
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"lemsim {' '.join(argv)} failed: {proc.stderr[-2000:]}")
    peak = int([ln for ln in proc.stderr.splitlines() if ln.startswith("PEAK")][-1].split()[1])
    return wall, peak, proc.stderr


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", nargs="+", default=["500:10", "500:30", "5000:20", "5000:30"])
    ap.add_argument("--backends", nargs="+", default=["auto", "cholmod"],
                    choices=["auto", "cholmod", "amg"])  # fmt: skip
    ap.add_argument("--cholmod-max", type=float, default=5e6)
    ap.add_argument("--contact-gap", default="0")
    ap.add_argument("--against", help="a checkout of another commit to compare with")
    args = ap.parse_args()
    here = str(Path(__file__).resolve().parent.parent)
    codes = [("this checkout", here)]
    if args.against:
        codes.append((f"against {args.against}", str(Path(args.against).resolve())))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        packings = {}
        for size in args.sizes:
            n, nd = size.split(":")
            if n not in packings:
                packings[n] = tmp / f"p{n}.nc"
                subprocess.run(["lemsim", "pack", "-q", "--n-particles", n, "--seed", "1",
                                "--out", str(packings[n])], check=True)  # fmt: skip
            lat = tmp / f"lat{n}_{nd}.nc"
            subprocess.run(["lemsim", "discretize", "-q", str(packings[n]),
                            "--nodes-per-diameter", nd, "--rho-m", "0.05",
                            "--contact-gap", args.contact_gap, "--out", str(lat)],
                           check=True)  # fmt: skip
            import xarray as xr

            with xr.open_dataset(lat) as ds:
                dofs = 2 * int((ds["node_phase"].values != 0).sum())
            for backend in args.backends:
                if backend == "cholmod" and dofs > args.cholmod_max:
                    continue
                for label, code in codes:
                    env = {
                        **os.environ,
                        "PYTHONPATH": code,
                        "LEMSIM_DISABLE_BACKENDS": "pardiso" if backend == "cholmod" else "",
                    }
                    out = tmp / "run.nc"
                    solver = ["--solver", "amg"] if backend == "amg" else []
                    wall, peak, _ = run(["solve", "-q", str(lat), "--loading", "compression",
                                         *solver, "--out", str(out)], env, code)  # fmt: skip
                    with xr.open_dataset(out) as ds:
                        cg = int(ds.attrs.get("cg_iterations", 0))
                    rows.append((n, nd, dofs, backend, label, wall, peak, cg,
                                 out.stat().st_size))  # fmt: skip
                    out.unlink()
            lat.unlink()
    print(
        f"{platform.node()}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d')}; "
        f"unilateral compression, rho_m 0.05, contact zones {args.contact_gap}\n"
    )
    print("| disks | nodes/d | dofs (non-void) | backend | code | wall (s) | peak RSS (GiB) "
          "| bytes/dof | CG iterations | run file (MB) |\n"
          "|---|---|---|---|---|---|---|---|---|---|")  # fmt: skip
    for n, nd, dofs, backend, label, wall, peak, cg, size in rows:
        print(
            f"| {n} | {nd} | {dofs:.3g} | {backend} | {label} | {wall:.1f} "
            f"| {peak / 2**30:.2f} | {peak / dofs:.0f} | {cg or '-'} | {size / 1e6:.1f} |"
        )


if __name__ == "__main__":
    main()
