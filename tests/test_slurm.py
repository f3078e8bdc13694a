"""The cluster profile run for real: the CI grid through SLURM, byte for byte a local run.

A single-node SLURM cluster is brought up on this machine (tests/slurm_cluster.py), and
``snakemake --profile workflow/profiles/slurm`` runs the reduced grid through the executor
plugin, every job submitted with sbatch. Where SLURM cannot be brought up the test is
skipped, saying why; under CI (where .ci/run installs it) it fails instead.
"""

import re
import subprocess
import time

import pytest
import slurm_cluster
import xarray as xr
from snakerun import (
    CI_CONFIG,
    ENV,
    ONE_LATTICE,
    ONE_LATTICE_FILES,
    ROOT,
    SNAKEMAKE,
    artifacts_dir,
    result_files,
    snakemake,
    unavailable,
)

PROFILE = ROOT / "workflow/profiles/slurm"
#: A hang (a job state never seen) must fail the test, not stall CI.
TIMEOUT_S = 1200


@pytest.fixture(scope="module")
def test_cluster(tmp_path_factory):
    reason = slurm_cluster.missing()
    if reason:
        unavailable(reason)
    try:
        import snakemake_executor_plugin_slurm  # noqa: F401
    except ImportError:
        unavailable("snakemake-executor-plugin-slurm is not installed (the test extra)")
    with slurm_cluster.cluster(tmp_path_factory.mktemp("slurm")) as partition:
        yield partition


def profile_args(*targets):
    return (
        "--profile", str(PROFILE), "--configfile", str(CI_CONFIG),
        # No accounting database on the test cluster: job states from squeue, checked
        # every 2 s instead of after 40 s.
        "--slurm-status-command", "squeue", "--slurm-init-seconds-before-status-checks", "2",
        *targets,
    )  # fmt: skip


def profile_run(workdir, *targets):
    return snakemake(workdir, *profile_args(*targets), timeout=TIMEOUT_S)


@pytest.mark.xdist_group("cluster")
def test_the_ci_grid_through_slurm_is_byte_identical_to_a_local_run(tmp_path, request,
                                                                     test_cluster):  # fmt: skip
    workdir = tmp_path / "cluster_run"
    start = time.monotonic()
    # One lattice of the grid and its stress runs (packing, lattice, solves, summaries):
    # 10 rule jobs (tests/snakerun.py, ONE_LATTICE) in 2 SLURM jobs, the packing and the
    # profile's group of the lattice with everything made from it.
    proc = profile_run(workdir, *ONE_LATTICE)
    wall = time.monotonic() - start
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    submitted = set(re.findall(r"SLURM jobid (\d+)", out))
    total = int(re.search(r"^total\s+(\d+)", out, flags=re.M).group(1))
    assert total == len(ONE_LATTICE_FILES) and len(submitted) == 2, (len(submitted), total)
    states = subprocess.run(["squeue", "-h", "-t", "all", "-o", "%i %T"], capture_output=True,
                            text=True, check=True).stdout.split("\n")  # fmt: skip
    completed = {line.split()[0] for line in states if line.endswith("COMPLETED")}
    assert submitted <= completed, submitted - completed
    # The local run to compare with, asked for only now: under xdist another worker builds
    # it while the cluster runs (tests/conftest.py).
    ci_grid = request.getfixturevalue("ci_grid")
    files = result_files(workdir)
    assert files == ONE_LATTICE_FILES, files
    for rel in files:
        assert (workdir / rel).read_bytes() == (ci_grid / rel).read_bytes(), rel
    (artifacts_dir() / "slurm_run.txt").write_text(
        f"{len(submitted)} SLURM jobs, {wall:.0f} s wall, {len(files)} result files "
        f"byte-identical to the local run\n"
    )
    print(f"{len(submitted)} SLURM jobs in {wall:.0f} s, {len(files)} files identical")

    # A failing job: a corrupted lattice makes its solve fail on the cluster; snakemake
    # reports the rule, exits non-zero, keeps no output of that job and, the failure being
    # deterministic, does not submit it again (the profile's retries: 0).
    lattice = workdir / "results/lattices/n200_s1/nd10_rho_m0.05.nc"
    run = "results/runs/n200_s1/nd10_rho_m0.05/tension_kp25.nc"
    with xr.open_dataset(lattice) as ds:
        ds = ds.load()
    ds["bond_j"].values[0] = ds.sizes["node"]
    ds.to_netcdf(lattice)
    proc = profile_run(workdir, run)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "rule solve" in out and "Error in" in out, out[-3000:]
    assert len(set(re.findall(r"SLURM jobid (\d+)", out))) == 1, out[-3000:]
    log = (workdir / "logs/solve/n200_s1_nd10_rho_m0.05_tension_kp25.log").read_text()
    assert "bond_j" in log and "node indices" in log, log
    assert not (workdir / run).exists()


@pytest.mark.xdist_group("cluster")
def test_a_job_cancelled_on_the_cluster_resumes_with_the_same_command(tmp_path, request,
                                                                     test_cluster):  # fmt: skip
    # scancel of a running job, as a preemption or a user does it: the run ends (the
    # profile does not retry), nothing partial is left, and the same command then
    # completes the targets byte for byte as a local run.
    workdir = tmp_path / "cancelled"
    workdir.mkdir()
    run = subprocess.Popen([*SNAKEMAKE, "-d", str(workdir), *profile_args(*ONE_LATTICE)],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           env=ENV)  # fmt: skip
    deadline = time.monotonic() + TIMEOUT_S
    cancelled = None
    while cancelled is None:
        assert time.monotonic() < deadline and run.poll() is None, "no job to cancel"
        packed = any((workdir / "results/packings").glob("*.nc"))
        running = subprocess.run(["squeue", "-h", "-t", "RUNNING", "-o", "%i"],
                                 capture_output=True, text=True).stdout.split()  # fmt: skip
        if packed and running:
            cancelled = running[0]
            subprocess.run(["scancel", cancelled], check=True)
        time.sleep(0.2)
    first = run.communicate(timeout=TIMEOUT_S)[0]
    assert f"SLURM jobid {cancelled}" in first, first[-3000:]  # one of this run's jobs
    assert not any(mark in first for mark in ("invalid pointer", "core dumped"))
    assert not [p for p in (workdir / "results").rglob("*") if p.name.startswith(".")], first
    again = profile_run(workdir, *ONE_LATTICE)
    assert again.returncode == 0, (again.stdout + again.stderr)[-4000:]
    ci_grid = request.getfixturevalue("ci_grid")
    files = result_files(workdir)
    assert files == ONE_LATTICE_FILES, files
    for rel in files:
        assert (workdir / rel).read_bytes() == (ci_grid / rel).read_bytes(), rel
    assert not [p for p in (workdir / "results").rglob("*") if p.name.startswith(".")]
    states = subprocess.run(["squeue", "-h", "-t", "all", "-j", cancelled, "-o", "%T"],
                            capture_output=True, text=True).stdout.split()  # fmt: skip
    assert states in ([], ["CANCELLED"]), states  # gone from squeue after MinJobAge
