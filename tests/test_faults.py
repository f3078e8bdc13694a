"""Faults of the machine: a full disk and exhausted memory end with one line that says so.

Each fault is injected for real: a tmpfs of a few kilobytes mounted as the output directory
(the tests run as root in CI; elsewhere they are skipped, saying why, and under CI=true
they fail instead), and an address-space limit (``RLIMIT_AS``, as ``ulimit -v`` or SGE's
``h_vmem`` set it) in a subprocess. Every case asserts the message, the exit status, that
no partial or temporary output is left, and that the process ended by itself (no abort,
no core dump, no glibc report of a bad free).
"""

import os
import resource
import shutil
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest
from snakerun import ENV, ROOT, SNAKEMAKE, unavailable

from lemsim.cli import main

#: What a crash, rather than an error, leaves on stderr.
CRASH = ("Traceback", "invalid pointer", "double free", "Segmentation fault", "Aborted",
         "core dumped", "FATAL ERROR", "munmap_chunk")  # fmt: skip


def _lattice(base: Path, n: int, seed: int, nd: int) -> Path:
    assert main(["pack", "-q", "--n-particles", str(n), "--seed", str(seed),
                 "--out", str(base / "p.nc")]) == 0  # fmt: skip
    assert main(["discretize", "-q", str(base / "p.nc"), "--nodes-per-diameter", str(nd),
                 "--rho-m", "0.12", "--out", str(base / "l.nc")]) == 0  # fmt: skip
    return base / "l.nc"


@pytest.fixture(scope="module")
def lattice_file(tmp_path_factory):
    """A 100-disk lattice at 8 nodes per diameter (about 1.4e4 dofs)."""
    return _lattice(tmp_path_factory.mktemp("fault_lattice"), 100, 3, 8)


@pytest.fixture(scope="module")
def lattice_file_1e5(tmp_path_factory):
    """A 500-disk lattice at 10 nodes per diameter (about 1.1e5 dofs)."""
    return _lattice(tmp_path_factory.mktemp("fault_lattice_1e5"), 500, 1, 10)


@contextmanager
def full_disk(path: Path, size: str = "16k"):
    """``path`` as a fresh tmpfs of ``size`` bytes (root only), unmounted at the end."""
    if shutil.which("mount") is None or os.geteuid() != 0:
        unavailable("mounting a small tmpfs needs root and mount(8)")
    path.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True, text=True)  # fmt: skip
    if proc.returncode != 0:
        unavailable(f"mount -t tmpfs failed here: {proc.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=True)


def one_clean_line(err: str) -> str:
    """The single line of a refusal; no crash marker anywhere."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert not any(mark in err for mark in CRASH), err
    return lines[0]


# --- a full disk ---------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["solve", "figure"])
def test_a_full_disk_is_named_with_the_space_needed_and_nothing_is_left(
    tmp_path, lattice_file, command
):
    # In a process of its own: HDF5 keeps a failed file open (its space held) until exit.
    with full_disk(tmp_path / "full") as full:
        out = full / ("r.nc" if command == "solve" else "phases.png")
        argv = (["solve", "-q", str(lattice_file), "--out", str(out)] if command == "solve"
                else ["figure", "phases", str(lattice_file), "--out", str(out)])  # fmt: skip
        proc = subprocess.run([sys.executable, "-m", "lemsim", *argv], capture_output=True,
                              text=True, env=ENV)  # fmt: skip
        assert proc.returncode == 2, proc.stderr
        line = one_clean_line(proc.stderr)
        assert line.startswith(f"lemsim {command}: error: {out}: could not write the file: ")
        assert "No space left on device (ENOSPC)" in line and "nothing was written" in line
        assert "KiB free there when it began" in line
        if command == "solve":  # the dataset's size is known: at most its uncompressed bytes
            assert "it needed up to " in line
        assert list(full.iterdir()) == []  # neither the file nor its temporary


def test_a_rule_writing_to_a_full_disk_fails_with_the_cause_in_its_log(tmp_path):
    # The pipeline's figures on a full file system: the rule fails, its log holds the one
    # line, no figure or temporary file is left; the netCDF results beside are complete.
    work = tmp_path / "w"
    target = "results/figures/phases/n100_s1/nd8_rho_m0.05.png"
    with full_disk(work / "results/figures") as figures:
        proc = subprocess.run(
            [*SNAKEMAKE, "-d", str(work), "-c1", target, "--configfile",
             str(ROOT / "config/ci.yaml")], capture_output=True, text=True, env=ENV,
        )  # fmt: skip
        assert proc.returncode != 0
        assert "Error in rule phases_figure" in proc.stdout + proc.stderr
        log = (work / "logs/phases_figure/n100_s1_nd8_rho_m0.05.log").read_text()
        assert "No space left on device (ENOSPC)" in log and "nothing was written" in log, log
        assert not any(p.is_file() for p in figures.rglob("*"))
    assert (work / "results/lattices/n100_s1/nd8_rho_m0.05.nc").is_file()


# --- exhausted memory ----------------------------------------------------------------------


def _limited(limit: int, argv: list[str], cwd: Path, code: str = "") -> subprocess.CompletedProcess:
    """``lemsim ARGV`` in a process whose address space is limited to ``limit`` bytes from
    its start (``code`` runs first, inside the limit)."""
    script = (f"import sys\n{code}\nfrom lemsim.launch import main\nsys.argv[0] = 'lemsim'\n"
              "sys.exit(main())\n")  # fmt: skip
    return subprocess.run(
        [sys.executable, "-c", script, *argv], capture_output=True, text=True, cwd=cwd,
        env=ENV, timeout=300,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit)),
    )  # fmt: skip


def _mapped_after_imports(backend: str) -> int:
    """The address space a process maps once lemsim's CLI and ``backend`` are loaded."""
    code = ("from lemsim.cli import main\nfrom lemsim import linear, resources\n"
            f"linear.available({backend!r})\nprint(resources._mapped_bytes())")  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=ENV, check=True)  # fmt: skip
    return int(proc.stdout)


def _check_outcome(proc, out: Path, cwd: Path) -> str:
    """``ok``, or ``refused``; anything else fails: rc 0 with the file, or rc 2 with one
    line that says memory, nothing written, no temporary file."""
    left = sorted(p.name for p in cwd.iterdir())
    assert not any(mark in proc.stdout for mark in CRASH), proc.stdout  # MKL writes there
    if proc.returncode == 0:
        assert out.is_file() and left == [out.name], left
        assert not any(mark in proc.stderr for mark in CRASH), proc.stderr
        out.unlink()
        return "ok"
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    line = one_clean_line(proc.stderr)
    assert "memory" in line or "address space" in line, line
    assert "singular" not in line and "positive definite" not in line, line
    assert left == [], left
    return "refused" if "would need" in line or "needs about" in line else "ran out"


@pytest.mark.parametrize("backend", ["pardiso", "cholmod"])
@pytest.mark.parametrize("command", ["solve", "fracture"])
def test_an_address_space_limit_is_read_by_the_guard_and_every_outcome_is_clean(
    tmp_path, lattice_file, backend, command
):
    if backend == "pardiso":
        from lemsim import linear

        if not linear.pardiso_available():
            unavailable("MKL PARDISO (pip install '.[fast]')")
    base = _mapped_after_imports(backend)
    out = tmp_path / "out.nc"
    argv = [command, "-q", str(lattice_file), "--solver", backend, "--out", out.name]
    if command == "fracture":
        argv[-2:-2] = ["--max-events", "20"]
    seen = []
    # From below the process's own start to well above what the run needs.
    for extra in (-200, 0, 100, 250, 400, 550, 700, 1000, 1500):
        proc = _limited(base + extra * 2**20, argv, tmp_path)
        if proc.returncode not in (0, 2) and "failed to map segment" in proc.stderr:
            # Below what Python needs to import the CLI: no lemsim code runs at all.
            assert extra <= 0, proc.stderr[-2000:]
            continue
        seen.append(_check_outcome(proc, out, tmp_path))
    assert "refused" in seen and seen[-1] == "ok", seen
    # Refused first, then run: the guard's answer moves with the limit, once.
    assert seen == sorted(seen, key=lambda s: s == "ok"), seen


def test_memory_running_out_after_the_guard_passed_says_memory_not_singular(
    tmp_path, lattice_file_1e5
):
    # The guard's address-space reserve set to 0 lets runs through that then meet the limit
    # inside the factorization or an array allocation (on this sample between about 200
    # and 280 MiB above the address space mapped once MKL is loaded): each must end with
    # one line naming memory, the guard's estimate beside it, and free PARDISO's memory
    # without a crash.
    from lemsim import linear

    if not linear.pardiso_available():
        unavailable("MKL PARDISO (pip install '.[fast]')")
    base = _mapped_after_imports("pardiso")
    out = tmp_path / "out.nc"
    code = "from lemsim import resources\nresources.ADDRESS_SPACE_RESERVE = 0"
    argv = ["solve", "-q", str(lattice_file_1e5), "--solver", "pardiso", "--out", out.name]
    messages = []
    for extra in range(100, 400, 25):
        proc = _limited(base + extra * 2**20, argv, tmp_path, code)
        outcome = _check_outcome(proc, out, tmp_path)
        if outcome == "ran out":
            line = proc.stderr.strip()
            assert "error: out of memory: " in line and "the guard estimated " in line, line
            messages.append(line)
    assert messages, "no limit fell between the guard's estimate and the run's need"
