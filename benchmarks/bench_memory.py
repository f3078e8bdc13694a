"""Peak resident memory of each lemsim command against its size, and the guard's estimate.

Calibrates the per-unit costs of lemsim.resources: each command runs in a fresh process
whose peak resident set (VmHWM; ru_maxrss would count the parent's at the fork) less that of
a process that only imports lemsim.cli is divided by the size the command's memory grows
with. The last column is the guard's estimate
over that measured peak (above 1: the guard errs on the safe side).

    python benchmarks/bench_memory.py [--quick]

Results in docs/benchmarks.md ("Memory guard").
"""

import argparse
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import xarray as xr

from lemsim import resources

PROBE = (
    "import sys\n"
    "from lemsim.cli import main\n"
    "rc = main(sys.argv[1:]) if len(sys.argv) > 1 else 0\n"
    "hwm = [ln for ln in open('/proc/self/status') if ln.startswith('VmHWM:')][0]\n"
    "print('PEAK', int(hwm.split()[1]) * 1024, file=sys.stderr)\n"
    "sys.exit(rc)\n"
)


def peak(*argv: str) -> int:
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True)
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("PEAK")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"lemsim {' '.join(argv)} failed: {proc.stderr[-2000:]}")
    return int(lines[-1].split()[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="the two smallest sizes only")
    args = parser.parse_args()
    nds = (20, 40) if args.quick else (20, 40, 80)
    base = peak()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for n in (500, 5000):
            pk = tmp / f"p{n}.nc"
            m = peak("pack", "-q", "--n-particles", str(n), "--seed", "3", "--out", str(pk))
            rows.append(("pack", f"{n} particles", n, m - base,
                         resources.particles_estimate(n)))  # fmt: skip
        pk = tmp / "p500.nc"
        for nd in nds:
            lat = tmp / f"lat{nd}.nc"
            m = peak("discretize", "-q", str(pk), "--nodes-per-diameter", str(nd), "--rho-m",
                     "0.05", "--out", str(lat))  # fmt: skip
            with xr.open_dataset(lat) as ds:
                nodes = ds.sizes["node"]
                dofs = 2 * int((ds["node_phase"] != 0).sum())
            rows.append(("discretize", f"{nodes:.3g} nodes", nodes, m - base,
                         resources.lattice_estimate(nodes)))  # fmt: skip
            m = peak("figure", "-q", "phases", str(lat), "--out", str(tmp / "ph.png"))
            rows.append(("figure phases", f"{nodes:.3g} nodes", nodes, m - base,
                         resources.figure_estimate(nodes)))  # fmt: skip
            for loading in ("compression", "tension"):
                m = peak("solve", "-q", str(lat), "--loading", loading, "--out",
                         str(tmp / "run.nc"))  # fmt: skip
                rows.append((f"solve {loading}", f"{dofs:.3g} dofs", dofs, m - base,
                             resources.solve_estimate(dofs)))  # fmt: skip
            if nd == nds[0]:
                m = peak("fracture", "-q", str(lat), "--loading", "compression",
                         "--max-events", "50", "--out", str(tmp / "frac.nc"))  # fmt: skip
                rows.append(("fracture (50 events)", f"{dofs:.3g} dofs", dofs, m - base,
                             resources.fracture_estimate(dofs, 64)))  # fmt: skip
    print(f"# {platform.node()}, {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}; baseline (imports) {base / 2**20:.0f} MiB")  # fmt: skip
    print("| command | size | peak above baseline | bytes per unit | estimate / peak |")
    print("|---|---|---|---|---|")
    for name, size, units, used, estimate in rows:
        print(f"| {name} | {size} | {resources.format_bytes(used)} | {used / units:.0f} | "
              f"{estimate / used:.2f} |")  # fmt: skip


if __name__ == "__main__":
    main()
