"""Interrupted runs leave nothing partial; the pipeline resumes and is reproducible."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from snakerun import ONE_LATTICE, ONE_LATTICE_FILES, result_files

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_interrupted_pack_leaves_no_file(tmp_path, sig):
    out = tmp_path / "big.nc"
    # A job started in the background (``cmd &``) inherits SIGINT ignored; Ctrl-C in a
    # terminal reaches a foreground one, whose default disposition the child gets here.
    proc = subprocess.Popen(
        [sys.executable, "-m", "lemsim", "pack", "--n-particles", "4000", "--out", str(out)],
        stderr=subprocess.PIPE, text=True, env=ENV,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    # Wait for the first progress line: the compression is running.
    line = proc.stderr.readline()
    assert "pack: stage" in line, line
    proc.send_signal(sig)
    proc.wait(timeout=60)
    assert proc.returncode != 0
    assert list(tmp_path.iterdir()) == []


def _snakemake(workdir, *args):
    return subprocess.Popen(
        [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(workdir),
         "--configfile", str(ROOT / "config/ci.yaml"), *args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV,
    )  # fmt: skip


def _outputs(workdir):
    """The netCDF results of the target ``paper`` under ``workdir``, by relative path."""
    return {p: (workdir / p).read_bytes() for p in result_files(workdir, paper_only=True)
            if p.suffix == ".nc"}  # fmt: skip


@pytest.mark.xdist_group("cluster")
def test_killed_pipeline_resumes_and_outputs_do_not_depend_on_directory_or_cores(tmp_path, request):
    # The reference: the shared CI grid, run to the end on 2 cores in another directory
    # (asked for at the end: under xdist another worker builds it meanwhile).
    # Here, one core, one lattice's stress runs (tests/snakerun.py): kill the run once the
    # packing is written, then resume it.
    second = tmp_path / "b"
    second.mkdir()
    run = _snakemake(second, "-c1", *ONE_LATTICE)
    deadline = time.monotonic() + 300
    packings = second / "results/packings"
    while not (packings.exists() and any(packings.glob("*.nc"))):
        assert time.monotonic() < deadline and run.poll() is None
        time.sleep(0.05)
    run.send_signal(signal.SIGTERM)
    run.communicate(timeout=120)
    partial = _outputs(second)
    assert 0 < len(partial) < len(ONE_LATTICE_FILES)
    assert not [p for p in (second / "results").rglob("*") if p.name.startswith(".")]

    # The same command again: every output is written whole or not at all, so nothing is
    # incomplete and no flag is needed.
    resume = _snakemake(second, "-c1", *ONE_LATTICE)
    log = resume.communicate(timeout=600)[0]
    assert resume.returncode == 0, log[-3000:]
    a, b = _outputs(request.getfixturevalue("ci_grid")), _outputs(second)
    assert sorted(b) == ONE_LATTICE_FILES
    differing = [str(k) for k in b if a[k] != b[k]]
    assert differing == []


@pytest.mark.xdist_group("cluster")
def test_a_hard_kill_resumes_after_unlock_and_leaves_no_temporary_file(tmp_path, request):
    # kill -9 of the whole pipeline (Snakemake and its jobs, as a lost node or an OOM
    # killer does it) while a solve runs; a job killed while writing leaves its hidden
    # temporary beside the output, planted here for the solve that was running.
    workdir = tmp_path / "killed"
    workdir.mkdir()
    run = subprocess.Popen(
        [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(workdir),
         "--configfile", str(ROOT / "config/ci.yaml"), "-c1", *ONE_LATTICE],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV,
        start_new_session=True,
    )  # fmt: skip
    runs = workdir / "results/runs/n200_s1/nd10_rho_m0.05"
    logs = workdir / "logs/solve"
    deadline = time.monotonic() + 300
    while not (logs.exists() and any(logs.iterdir())):
        assert time.monotonic() < deadline and run.poll() is None
        time.sleep(0.05)
    os.killpg(run.pid, signal.SIGKILL)
    run.communicate(timeout=60)
    runs.mkdir(parents=True, exist_ok=True)
    target = next(p for p in (runs / Path(t).name for t in ONE_LATTICE) if not p.exists())
    stale = runs / f".{target.name}.k1lled_x{target.suffix}"
    stale.write_bytes(b"half a file")

    # The directory is still locked: Snakemake says so and what to do.
    again = _snakemake(workdir, "-c1", *ONE_LATTICE)
    log = again.communicate(timeout=120)[0]
    assert again.returncode != 0 and "--unlock" in log, log[-2000:]
    unlock = _snakemake(workdir, "--unlock", *ONE_LATTICE)
    assert unlock.communicate(timeout=120) and unlock.returncode == 0
    resume = _snakemake(workdir, "-c1", *ONE_LATTICE)
    log = resume.communicate(timeout=600)[0]
    assert resume.returncode == 0, log[-3000:]
    assert not [p for p in (workdir / "results").rglob("*") if p.name.startswith(".")]
    a, b = _outputs(request.getfixturevalue("ci_grid")), _outputs(workdir)
    assert sorted(b) == ONE_LATTICE_FILES
    assert [str(k) for k in b if a[k] != b[k]] == []
