"""Running the workflow from the tests: the Snakemake command of this environment."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CI_CONFIG = ROOT / "config/ci.yaml"
SNAKEMAKE = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile")]
# The rules call the `lemsim` entry point of the environment running the tests.
ENV = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}


def snakemake(workdir, *args, timeout=None, env=None):
    """``snakemake -d WORKDIR ARGS`` in a subprocess; the completed process."""
    return subprocess.run(
        [*SNAKEMAKE, "-d", str(workdir), *args],
        capture_output=True,
        text=True,
        env=ENV if env is None else env,
        timeout=timeout,
    )


#: What the resolution-convergence study writes under results/ (target ``convergence``).
CONVERGENCE_PARTS = ("convergence", "convergence.nc")
#: What the gravel photograph's pipeline writes under results/ (target ``gravel``).
GRAVEL_PARTS = ("gravel",)


def result_files(workdir, paper_only=False):
    """The pipeline's outputs under ``workdir/results``, relative paths, sorted.

    ``results/benchmarks`` (each job's wall time and memory) is left out: it is a
    measurement, not a result. ``paper_only=True`` leaves out the convergence study's and
    the gravel photograph's outputs too (what the target ``paper`` makes).
    """
    base = Path(workdir) / "results"
    files = []
    for p in base.rglob("*"):
        parts = p.relative_to(base).parts
        if not p.is_file() or parts[0] == "benchmarks":
            continue
        if paper_only and (
            parts[0] in CONVERGENCE_PARTS + GRAVEL_PARTS or parts[:2] == ("figures", "convergence")
        ):
            continue
        files.append(p.relative_to(workdir))
    return sorted(files)


#: One lattice of the CI grid and its stress runs, as targets: a packing, a lattice, four
#: solves (two loadings, k_p/k_m 1 and 25) and their four summaries, 10 jobs of the kinds
#: that make up the grid; what the cluster and kill-and-resume tests run, to compare with
#: the shared CI grid file by file.
ONE_LATTICE = [f"results/summaries/n200_s1/nd10_rho_m0.05/{loading}_kp{kp}.nc"
               for loading in ("tension", "compression") for kp in (1, 25)]  # fmt: skip
#: The files those targets make (under results/).
ONE_LATTICE_FILES = sorted(
    [Path("results/packings/n200_s1.nc"), Path("results/lattices/n200_s1/nd10_rho_m0.05.nc"),
     *(Path(t) for t in ONE_LATTICE),
     *(Path(t.replace("summaries", "runs")) for t in ONE_LATTICE)]
)  # fmt: skip


def unavailable(reason):
    """Skip a test whose tool is not installed here, saying so; in CI, fail instead.

    ``.ci/run`` installs every tool the tests need, so under CI a missing one is a broken
    set-up, never a pass.
    """
    import pytest

    if os.environ.get("CI"):
        pytest.fail(f"{reason} (.ci/run should have installed it)")
    pytest.skip(f"{reason}; .ci/run installs it")


def artifacts_dir():
    """Where tests keep files for a person to look at after the run (screenshots, logs)."""
    path = Path(os.environ.get("LEMSIM_ARTIFACTS", ROOT / "artifacts"))
    path.mkdir(parents=True, exist_ok=True)
    return path
