"""SLURM jobs and wall time of the reduced grid through the cluster profile, grouped or not.

Brings up the single-node test cluster of ``tests/slurm_cluster.py`` (Debian's slurm-wlm
and munge, as root) and runs ``snakemake --profile workflow/profiles/slurm --configfile
config/ci.yaml`` twice from scratch, side by side in one run: with the profile as it is
(job groups: one SLURM job per lattice, one for the studies) and with its ``groups``,
``group-components`` and ``cores`` keys left out (one SLURM job per rule job). Prints the
SLURM jobs submitted (``SLURM jobid`` lines), the rule jobs, the wall time, and whether
the two runs' result files are byte-identical.

Usage: ``python benchmarks/slurm_jobs.py [--target all]`` (about 15 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import platform
import re
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import slurm_cluster  # noqa: E402
from snakerun import ENV, SNAKEMAKE, result_files  # noqa: E402

PROFILE = ROOT / "workflow/profiles/slurm"
UNGROUPED = ("groups", "group-components", "cores")


def run(workdir: Path, profile: Path, target: str) -> tuple[int, int, float]:
    """SLURM jobs, rule jobs and wall seconds of one run of ``target`` from scratch."""
    start = time.monotonic()
    proc = subprocess.run(
        [*SNAKEMAKE, "-d", str(workdir), "--profile", str(profile), "--configfile",
         str(ROOT / "config/ci.yaml"), "--slurm-status-command", "squeue",
         "--slurm-init-seconds-before-status-checks", "2", target],
        capture_output=True, text=True, env=ENV,
    )  # fmt: skip
    wall = time.monotonic() - start
    out = proc.stdout + proc.stderr
    if proc.returncode != 0:
        sys.exit(f"{profile.name}: snakemake failed\n{out[-3000:]}")
    jobs = len(set(re.findall(r"SLURM jobid (\d+)", out)))
    total = int(re.search(r"^total\s+(\d+)", out, flags=re.M).group(1))
    return jobs, total, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--target", default="all", help="Snakemake target (default: all)")
    args = parser.parse_args()
    reason = slurm_cluster.missing()
    if reason:
        sys.exit(reason)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ungrouped = tmp / "ungrouped"
        ungrouped.mkdir()
        config = yaml.safe_load((PROFILE / "config.yaml").read_text())
        (ungrouped / "config.yaml").write_text(
            yaml.safe_dump({k: v for k, v in config.items() if k not in UNGROUPED})
        )
        rows = []
        with slurm_cluster.cluster(tmp / "cluster"):
            for name, profile in (("grouped (the profile)", PROFILE), ("one job each", ungrouped)):
                workdir = tmp / name.split()[0]
                rows.append((name, workdir, *run(workdir, profile, args.target)))
        a, b = rows[0][1], rows[1][1]
        files = result_files(a)
        same = files == result_files(b) and all(
            (a / f).read_bytes() == (b / f).read_bytes() for f in files
        )
    print(f"# {platform.node()}, {date.today()}: target {args.target}, config/ci.yaml")
    print("| profile | SLURM jobs | rule jobs | wall time |")
    print("|---|---|---|---|")
    for name, _, jobs, total, wall in rows:
        print(f"| {name} | {jobs} | {total} | {wall / 60:.1f} min |")
    print(f"{len(files)} result files, byte-identical between the two: {same}")


if __name__ == "__main__":
    main()
