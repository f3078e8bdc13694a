"""The memory guard: requests sized beyond the machine are refused before they allocate."""

import os
import subprocess
import sys

import pytest

from lemsim import linear, resources
from lemsim.cli import main

PACKING = "packings/n100_s1.nc"
LATTICE = "lattices/n100_s1/nd8_rho_m0.05.nc"
RUN = "runs/n200_s1/nd10_rho_m0.05/tension_kp25.nc"

#: A process that runs the lemsim command line, then prints its own peak resident memory.
PROBE = (
    "import sys\n"
    "from lemsim.cli import main\n"
    "rc = main(sys.argv[1:])\n"
    "hwm = [ln for ln in open('/proc/self/status') if ln.startswith('VmHWM:')][0]\n"
    "print('PEAK', int(hwm.split()[1]) * 1024, file=sys.stderr)\n"
    "sys.exit(rc)\n"
)


@pytest.fixture(scope="module")
def results(ci_grid):
    return ci_grid / "results"


def test_a_lattice_beyond_the_machine_is_refused_without_allocating_it(tmp_path, results):
    # A case beyond any machine: 3000 nodes per diameter, about 5e9 nodes and 2 TiB, on the
    # machine's own available memory (no override).
    out = tmp_path / "huge.nc"
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, "discretize", str(results / PACKING),
         "--nodes-per-diameter", "3000", "--out", str(out)],
        capture_output=True, text=True,
        env={k: v for k, v in os.environ.items() if k != resources.ENV_LIMIT},
    )  # fmt: skip
    err = [line for line in proc.stderr.splitlines() if not line.startswith("PEAK")]
    assert proc.returncode == 2, proc.stderr
    assert len(err) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "nodes_per_diameter=3000" in err[0] and "--nodes-per-diameter" in err[0]
    assert "GiB of memory, more than the" in err[0] and "available (" in err[0]
    peak = int(proc.stderr.split("PEAK")[-1].split()[0])
    assert peak < 2**30, f"the refused run still reached {peak / 2**20:.0f} MiB"
    assert not out.exists()


def _argv(results, tmp_path, case):
    out = str(tmp_path / "out.nc")
    return {
        "pack": ["pack", "--n-particles", "500", "--out", out],
        "discretize": ["discretize", str(results / PACKING), "--out", out],
        "solve": ["solve", str(results / LATTICE), "--out", out],
        "fracture": ["fracture", str(results / LATTICE), "--out", out],
        "dem": ["dem", str(results / PACKING), "--lattice", str(results / LATTICE),
                "--out", out],
        "figure": ["figure", "phases", str(results / LATTICE), "--out", out + ".png"],
        "read": ["summarize", str(results / RUN), "--out", out],
    }[case]  # fmt: skip


@pytest.mark.parametrize(
    ("case", "limit", "names"),
    [
        ("pack", "1M", "500 particles"),
        ("discretize", "1M", "lattice nodes at nodes_per_diameter=20"),
        ("solve", "20M", "dofs"),
        ("fracture", "20M", "dofs"),
        ("dem", "4M", "particles"),
        ("figure", "100M", "cells of"),
        ("read", "2M", "of variables"),
    ],
)
def test_each_command_checks_its_estimate_against_the_limit(
    tmp_path, capsys, monkeypatch, results, case, limit, names
):
    monkeypatch.setenv(resources.ENV_LIMIT, limit)
    argv = _argv(results, tmp_path, case)
    rc = main([argv[0], "-q", *argv[1:]])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert names in err and f"({resources.ENV_LIMIT})" in err, err
    assert not list(tmp_path.iterdir()), "an output was written"


def test_a_solve_refused_for_its_factor_names_the_iterative_path_that_fits(
    tmp_path, capsys, monkeypatch, results
):
    # Between the two estimates the factor is refused with the way out, which then runs.
    import xarray as xr

    with xr.open_dataset(results / LATTICE) as ds:
        dofs = 2 * int((ds["node_phase"].values != 0).sum())
    direct = resources.solve_estimate(dofs, linear.choose_backend("direct", dofs))
    iterative = resources.solve_estimate(dofs, "amg")
    assert iterative < 0.9 * direct
    monkeypatch.setenv(resources.ENV_LIMIT, str(int((iterative + direct) / 2)))
    argv = _argv(results, tmp_path, "solve")
    assert main([argv[0], "-q", *argv[1:]]) == 2
    err = capsys.readouterr().err
    assert "--nodes-per-diameter" in err and "--solver amg: about" in err, err
    assert main([argv[0], "-q", *argv[1:], "--solver", "amg"]) == 0, capsys.readouterr().err
    assert (tmp_path / "out.nc").is_file()


def test_below_the_limit_the_command_runs(tmp_path, capsys, monkeypatch, results):
    monkeypatch.setenv(resources.ENV_LIMIT, "64G")
    argv = _argv(results, tmp_path, "solve")
    assert main([argv[0], "-q", *argv[1:]]) == 0, capsys.readouterr().err
    assert (tmp_path / "out.nc").is_file()


def test_a_bad_limit_is_named(tmp_path, capsys, monkeypatch, results):
    monkeypatch.setenv(resources.ENV_LIMIT, "lots")
    rc = main(["pack", "-q", "--out", str(tmp_path / "p.nc")])
    err = capsys.readouterr().err
    assert rc == 2 and resources.ENV_LIMIT in err and "'lots'" in err


@pytest.mark.parametrize(("text", "value"), [("1.5G", 1.5 * 2**30), ("512M", 2**29),
                                             ("2048", 2048), ("3GiB", 3 * 2**30)])  # fmt: skip
def test_limit_sizes(monkeypatch, text, value):
    monkeypatch.setenv(resources.ENV_LIMIT, text)
    available, source = resources.available_memory()
    assert available <= value
    if source == resources.ENV_LIMIT:
        assert available == int(value)


def test_available_memory_is_at_most_the_machine(monkeypatch):
    monkeypatch.delenv(resources.ENV_LIMIT, raising=False)
    available, source = resources.available_memory()
    total = None
    with open("/proc/meminfo") as fh:
        for line in fh:
            if line.startswith("MemTotal:"):
                total = int(line.split()[1]) * 1024
    assert source in ("MemAvailable", "the cgroup limit")
    assert 0 < available <= total
